//! The navigation grid the ranker reasons on (a window of `map/bev` around the robot) and the
//! path-distance field over it, so choices use path distance rather than straight lines.
//!
//! Cells are free (explored floor), occupied (an obstacle, dilated by the robot radius) or unknown.
//! The distance field is Dijkstra over 8-connected cells from the robot: unknown cells are
//! traversable at a higher cost (a frontier lies at the edge of the unknown), occupied ones never.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// State of one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Cell {
    Free = 0,
    Occupied = 1,
    Unknown = 2,
}

/// A rectangular occupancy window in the world frame. Row 0 is the minimum-y edge; cell (c, r)
/// has its lower-left corner at `origin + (c, r)·resolution`.
#[derive(Debug, Clone, PartialEq)]
pub struct NavGrid {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f32,
    pub origin_x_m: f32,
    pub origin_y_m: f32,
    cells: Vec<Cell>,
}

impl NavGrid {
    /// A grid of `width × height` unknown cells.
    pub fn unknown(width: usize, height: usize, resolution_m: f32, origin: (f32, f32)) -> Self {
        Self {
            width,
            height,
            resolution_m,
            origin_x_m: origin.0,
            origin_y_m: origin.1,
            cells: vec![Cell::Unknown; width * height],
        }
    }

    /// Builds the window `[c0, c0 + w) × [r0, r0 + h)` (map cells) of a `map/bev` occupancy +
    /// explored pair (`full_width` columns each), `coarsen × coarsen` map cells per grid cell (an
    /// obstacle in any makes it occupied, else any floor makes it free), then dilates obstacles by
    /// `inflate_cells` grid cells.
    #[allow(clippy::too_many_arguments)]
    pub fn from_layers(
        occupancy: &[u8],
        explored: &[u8],
        full_width: usize,
        window: (usize, usize, usize, usize),
        resolution_m: f32,
        map_origin: (f32, f32),
        coarsen: usize,
        inflate_cells: usize,
    ) -> Self {
        let (c0, r0, w, h) = window;
        let k = coarsen.max(1);
        let (gw, gh) = (w / k, h / k);
        let res = resolution_m * k as f32;
        let mut g = Self::unknown(
            gw,
            gh,
            res,
            (
                map_origin.0 + c0 as f32 * resolution_m,
                map_origin.1 + r0 as f32 * resolution_m,
            ),
        );
        let mut obstacles = Vec::new();
        for gr in 0..gh {
            for gc in 0..gw {
                let (mut occ, mut free) = (false, false);
                for r in r0 + gr * k..r0 + (gr + 1) * k {
                    for c in c0 + gc * k..c0 + (gc + 1) * k {
                        let i = r * full_width + c;
                        occ |= occupancy.get(i).is_some_and(|v| *v != 0);
                        free |= explored.get(i).is_some_and(|v| *v != 0);
                    }
                }
                let cell = if occ {
                    obstacles.push((gc, gr));
                    Cell::Occupied
                } else if free {
                    Cell::Free
                } else {
                    Cell::Unknown
                };
                g.cells[gr * gw + gc] = cell;
            }
        }
        g.inflate(&obstacles, inflate_cells);
        g
    }

    fn inflate(&mut self, obstacles: &[(usize, usize)], radius: usize) {
        if radius == 0 {
            return;
        }
        let rad = radius as isize;
        for &(c, r) in obstacles {
            for dr in -rad..=rad {
                for dc in -rad..=rad {
                    if dr * dr + dc * dc > rad * rad {
                        continue;
                    }
                    let (cc, rr) = (c as isize + dc, r as isize + dr);
                    if cc >= 0
                        && rr >= 0
                        && (cc as usize) < self.width
                        && (rr as usize) < self.height
                    {
                        self.cells[rr as usize * self.width + cc as usize] = Cell::Occupied;
                    }
                }
            }
        }
    }

    /// Sets one cell (tests and synthetic maps).
    pub fn set(&mut self, c: usize, r: usize, cell: Cell) {
        if c < self.width && r < self.height {
            self.cells[r * self.width + c] = cell;
        }
    }

    /// The cell at column `c`, row `r`.
    pub fn get(&self, c: usize, r: usize) -> Cell {
        self.cells[r * self.width + c]
    }

    /// The cell containing a world point, if inside the window.
    pub fn cell_of(&self, x_m: f32, y_m: f32) -> Option<(usize, usize)> {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return None;
        }
        let c = ((x_m - self.origin_x_m) / self.resolution_m).floor();
        let r = ((y_m - self.origin_y_m) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// World coordinates of a cell's centre.
    pub fn center_of(&self, c: usize, r: usize) -> (f32, f32) {
        (
            self.origin_x_m + (c as f32 + 0.5) * self.resolution_m,
            self.origin_y_m + (r as f32 + 0.5) * self.resolution_m,
        )
    }

    /// The cell state at a world point; outside the window is unknown.
    pub fn at(&self, x_m: f32, y_m: f32) -> Cell {
        self.cell_of(x_m, y_m)
            .map_or(Cell::Unknown, |(c, r)| self.get(c, r))
    }

    /// True when the straight segment a → b crosses no occupied cell (sampled at half a cell).
    pub fn line_of_sight(&self, a: (f32, f32), b: (f32, f32)) -> bool {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let steps = (len / (0.5 * self.resolution_m)).ceil().max(1.0) as usize;
        (0..=steps).all(|i| {
            let t = i as f32 / steps as f32;
            self.at(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)) != Cell::Occupied
        })
    }

    /// The nearest free cell centre within `radius_m` of a point.
    pub fn nearest_free(&self, x_m: f32, y_m: f32, radius_m: f32) -> Option<(f32, f32)> {
        let (c, r) = self.cell_of(x_m, y_m)?;
        let rad = (radius_m / self.resolution_m).ceil() as isize;
        let mut best: Option<(isize, (usize, usize))> = None;
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                let d2 = dr * dr + dc * dc;
                if d2 > rad * rad || best.is_some_and(|(b, _)| b <= d2) {
                    continue;
                }
                let (cc, rr) = (c as isize + dc, r as isize + dr);
                if cc < 0 || rr < 0 || cc as usize >= self.width || rr as usize >= self.height {
                    continue;
                }
                if self.get(cc as usize, rr as usize) == Cell::Free {
                    best = Some((d2, (cc as usize, rr as usize)));
                }
            }
        }
        best.map(|(_, (c, r))| self.center_of(c, r))
    }

    /// The size in cells of the unknown space beside a point when it is a small enclosed pocket
    /// — unseen floor behind furniture, not a way out of the room: the 4-connected unknown cells
    /// reached from every unknown cell within `seek_cells` of it number at most `max_cells` and
    /// none lies on the window's edge. It is the inner-frontier test of thesis app. A.6 (the
    /// scene graph applies it to its rooms), here for one frontier at a time; the search stops
    /// at `max_cells`. `None` when the space is not enclosed, no unknown cell is near or the
    /// point lies outside the window.
    pub fn enclosed_unknown_pocket(
        &self,
        x_m: f32,
        y_m: f32,
        seek_cells: usize,
        max_cells: usize,
    ) -> Option<usize> {
        let (c, r) = self.cell_of(x_m, y_m)?;
        let (w, h) = (self.width, self.height);
        let k = seek_cells as isize;
        let mut seen: std::collections::HashSet<usize> = std::collections::HashSet::new();
        let mut stack = Vec::new();
        for dr in -k..=k {
            for dc in -k..=k {
                let (cc, rr) = (c as isize + dc, r as isize + dr);
                if cc < 0 || rr < 0 || cc as usize >= w || rr as usize >= h {
                    continue;
                }
                let i = rr as usize * w + cc as usize;
                if self.cells[i] == Cell::Unknown && seen.insert(i) {
                    stack.push(i);
                }
            }
        }
        if stack.is_empty() {
            return None;
        }
        while let Some(i) = stack.pop() {
            let (cc, rr) = (i % w, i / w);
            if cc == 0 || rr == 0 || cc == w - 1 || rr == h - 1 || seen.len() > max_cells {
                return None;
            }
            for j in [i - 1, i + 1, i - w, i + w] {
                if self.cells[j] == Cell::Unknown && seen.insert(j) {
                    stack.push(j);
                }
            }
        }
        Some(seen.len())
    }
}

/// Costs of the distance field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldParams {
    /// Cost multiplier of crossing an unknown cell (free = 1).
    pub unknown_cost: f32,
    /// A query point on an occupied cell takes the best distance within this radius.
    pub snap_radius_m: f32,
    /// Cells farther (in cost) than this stay unreachable: bounds the work in large unknown areas.
    pub max_distance_m: f32,
}

impl Default for FieldParams {
    fn default() -> Self {
        Self {
            unknown_cost: 2.0,
            snap_radius_m: 0.5,
            max_distance_m: 40.0,
        }
    }
}

/// Path distances from the robot to every reachable cell of a [`NavGrid`].
#[derive(Debug, Clone)]
pub struct DistanceField {
    grid: NavGrid,
    params: FieldParams,
    /// Cost in units of 1/1000 cell; `u32::MAX` = unreachable.
    cost: Vec<u32>,
}

const STRAIGHT: u32 = 1000;
const DIAGONAL: u32 = 1414;

impl DistanceField {
    /// Dijkstra from the robot at (`x_m`, `y_m`); a robot inside an obstacle (dilation) starts
    /// from the nearest free cell within the snap radius.
    pub fn compute(grid: NavGrid, params: FieldParams, x_m: f32, y_m: f32) -> Self {
        let n = grid.width * grid.height;
        let mut cost = vec![u32::MAX; n];
        let start = match grid.cell_of(x_m, y_m) {
            Some((c, r)) if grid.get(c, r) != Cell::Occupied => Some((c, r)),
            _ => grid
                .nearest_free(x_m, y_m, params.snap_radius_m)
                .and_then(|(x, y)| grid.cell_of(x, y)),
        };
        let unknown = (params.unknown_cost.max(1.0) * 1000.0) as u32;
        let max_cost = (params.max_distance_m.max(0.0) / grid.resolution_m * 1000.0)
            .min(u32::MAX as f32) as u32;
        if let Some((c, r)) = start {
            let w = grid.width;
            let mut heap = BinaryHeap::new();
            cost[r * w + c] = 0;
            heap.push(Reverse((0u32, r * w + c)));
            while let Some(Reverse((d, i))) = heap.pop() {
                if d > cost[i] {
                    continue;
                }
                let (c, r) = ((i % w) as isize, (i / w) as isize);
                for (dc, dr) in [
                    (1, 0),
                    (-1, 0),
                    (0, 1),
                    (0, -1),
                    (1, 1),
                    (1, -1),
                    (-1, 1),
                    (-1, -1),
                ] {
                    let (cc, rr) = (c + dc, r + dr);
                    if cc < 0 || rr < 0 || cc as usize >= w || rr as usize >= grid.height {
                        continue;
                    }
                    let j = rr as usize * w + cc as usize;
                    let step = if dc != 0 && dr != 0 {
                        DIAGONAL
                    } else {
                        STRAIGHT
                    };
                    let factor = match grid.cells[j] {
                        Cell::Occupied => continue,
                        Cell::Free => 1000,
                        Cell::Unknown => unknown,
                    };
                    let nd = d.saturating_add(step * factor / 1000);
                    if nd < cost[j] && nd <= max_cost {
                        cost[j] = nd;
                        heap.push(Reverse((nd, j)));
                    }
                }
            }
        }
        Self { grid, params, cost }
    }

    /// The grid the field was computed on.
    pub fn grid(&self) -> &NavGrid {
        &self.grid
    }

    fn cost_at_cell(&self, c: usize, r: usize) -> Option<u32> {
        let v = self.cost[r * self.grid.width + c];
        (v != u32::MAX).then_some(v)
    }

    /// Path distance in metres to a world point; a point on an obstacle or unreachable cell takes
    /// the best reachable cell within the snap radius (plus the offset). `None` = unreachable.
    pub fn distance_m(&self, x_m: f32, y_m: f32) -> Option<f32> {
        let (c, r) = self.grid.cell_of(x_m, y_m)?;
        let res = self.grid.resolution_m;
        if let Some(v) = self.cost_at_cell(c, r) {
            return Some(v as f32 / 1000.0 * res);
        }
        let rad = (self.params.snap_radius_m / res).ceil() as isize;
        let mut best: Option<f32> = None;
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                let (cc, rr) = (c as isize + dc, r as isize + dr);
                if cc < 0
                    || rr < 0
                    || cc as usize >= self.grid.width
                    || rr as usize >= self.grid.height
                {
                    continue;
                }
                let off = ((dr * dr + dc * dc) as f32).sqrt();
                if off > rad as f32 {
                    continue;
                }
                if let Some(v) = self.cost_at_cell(cc as usize, rr as usize) {
                    let d = (v as f32 / 1000.0 + off) * res;
                    best = Some(best.map_or(d, |b: f32| b.min(d)));
                }
            }
        }
        best
    }

    /// The path from the robot to a point as cell centres (goal first), by steepest descent.
    pub fn path_to(&self, x_m: f32, y_m: f32) -> Vec<(f32, f32)> {
        let Some((mut c, mut r)) = self.grid.cell_of(x_m, y_m) else {
            return Vec::new();
        };
        let Some(mut d) = self.cost_at_cell(c, r) else {
            return Vec::new();
        };
        let mut out = vec![self.grid.center_of(c, r)];
        while d > 0 {
            let mut next = None;
            for dr in -1isize..=1 {
                for dc in -1isize..=1 {
                    let (cc, rr) = (c as isize + dc, r as isize + dr);
                    if cc < 0
                        || rr < 0
                        || cc as usize >= self.grid.width
                        || rr as usize >= self.grid.height
                    {
                        continue;
                    }
                    if let Some(v) = self.cost_at_cell(cc as usize, rr as usize)
                        && v < next.map_or(d, |(b, _, _)| b)
                    {
                        next = Some((v, cc as usize, rr as usize));
                    }
                }
            }
            let Some((v, cc, rr)) = next else { break };
            (d, c, r) = (v, cc, rr);
            out.push(self.grid.center_of(c, r));
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 10 m × 10 m free room (0.1 m cells) with a wall along x = 5 m from y = 0 to y = 8 m:
    /// the way round is at the top.
    pub fn walled_room() -> NavGrid {
        let mut g = NavGrid::unknown(100, 100, 0.1, (0.0, 0.0));
        for r in 0..100 {
            for c in 0..100 {
                g.set(c, r, Cell::Free);
            }
        }
        for r in 0..80 {
            g.set(50, r, Cell::Occupied);
        }
        g
    }

    /// 0.1 m cells over [0, 6] × [−3, 3], free but for a wall at x in [2.75, 3.25] (dilated)
    /// and a sink against its far side, x in [3.25, 3.75], |y| < 0.5: the two merge.
    pub fn sink_behind_wall() -> NavGrid {
        let mut g = NavGrid::unknown(60, 60, 0.1, (0.0, -3.0));
        for r in 0..60 {
            for c in 0..60 {
                let (x, y) = g.center_of(c, r);
                let wall = (2.75..3.25).contains(&x);
                let sink = (3.25..3.75).contains(&x) && (-0.5..0.5).contains(&y);
                g.set(
                    c,
                    r,
                    if wall || sink {
                        Cell::Occupied
                    } else {
                        Cell::Free
                    },
                );
            }
        }
        g
    }

    #[test]
    fn a_pocket_behind_furniture_is_enclosed_and_a_doorway_is_not() {
        // A 4 m × 4 m room (0.05 m cells) seen but for a 0.5 m × 0.5 m pocket behind a sofa in
        // its middle, walled all round but for a doorway onto unknown space on the east.
        let mut g = NavGrid::unknown(120, 80, 0.05, (0.0, 0.0));
        for r in 0..80 {
            for c in 0..80 {
                g.set(c, r, Cell::Free);
            }
        }
        for i in 0..80 {
            g.set(i, 0, Cell::Occupied);
            g.set(i, 79, Cell::Occupied);
            g.set(0, i, Cell::Occupied);
            if !(30..40).contains(&i) {
                g.set(79, i, Cell::Occupied);
            }
        }
        for r in 36..46 {
            for c in 36..46 {
                g.set(c, r, Cell::Unknown);
            }
        }
        for c in 34..48 {
            g.set(c, 34, Cell::Occupied); // the sofa, seen from the south
        }
        // The pocket's edge (its frontier) at (1.75, 1.9): 100 unknown cells, enclosed.
        assert_eq!(g.enclosed_unknown_pocket(1.75, 1.9, 3, 1600), Some(100));
        assert_eq!(
            g.enclosed_unknown_pocket(1.75, 1.9, 3, 50),
            None,
            "larger than the bound"
        );
        // The doorway's frontier at (3.98, 1.75): unknown to the window's edge.
        assert_eq!(None, g.enclosed_unknown_pocket(3.98, 1.75, 3, 1600));
        // Nothing unknown near, or outside the window.
        assert_eq!(None, g.enclosed_unknown_pocket(0.5, 0.5, 3, 1600));
        assert_eq!(None, g.enclosed_unknown_pocket(-1.0, 0.5, 3, 1600));
    }

    #[test]
    fn distances_go_round_a_wall_not_through_it() {
        let f = DistanceField::compute(walled_room(), FieldParams::default(), 4.0, 1.0);
        let d = f.distance_m(6.0, 1.0).unwrap();
        // Up to the wall's end at y = 8 and back down: ≈ 2 · 7 + 2 m.
        assert!(d > 14.0 && d < 17.5, "{d}");
        let straight = f.distance_m(1.0, 1.0).unwrap();
        assert!((straight - 3.0).abs() < 0.15, "{straight}");
    }

    #[test]
    fn unknown_space_costs_more_and_obstacles_are_unreachable() {
        let mut g = NavGrid::unknown(50, 10, 0.1, (0.0, 0.0));
        for c in 0..25 {
            for r in 0..10 {
                g.set(c, r, Cell::Free);
            }
        }
        let f = DistanceField::compute(g.clone(), FieldParams::default(), 0.05, 0.55);
        let d = f.distance_m(4.05, 0.55).unwrap();
        // 2.5 m free at cost 1 plus 1.5 m unknown at cost 2.
        assert!((d - 5.5).abs() < 0.2, "{d}");
        let mut walled = g;
        for r in 0..10 {
            walled.set(30, r, Cell::Occupied);
        }
        let f = DistanceField::compute(walled, FieldParams::default(), 0.05, 0.55);
        assert!(f.distance_m(4.05, 0.55).is_none());
        assert!(f.distance_m(f32::NAN, 0.5).is_none());
        let bounded = FieldParams {
            max_distance_m: 1.0,
            ..FieldParams::default()
        };
        let f = DistanceField::compute(walled_room(), bounded, 4.0, 1.0);
        assert!(f.distance_m(4.5, 1.0).is_some());
        assert!(f.distance_m(1.0, 1.0).is_none(), "beyond the bound");
    }

    #[test]
    fn a_path_leads_from_the_goal_back_to_the_robot() {
        let f = DistanceField::compute(walled_room(), FieldParams::default(), 4.0, 1.0);
        let p = f.path_to(6.0, 1.0);
        let last = *p.last().unwrap();
        assert!(
            (last.0 - 4.05).abs() < 0.11 && (last.1 - 1.05).abs() < 0.11,
            "{last:?}"
        );
        assert!(
            p.iter().any(|&(_, y)| y > 7.9),
            "the path passes the wall's end"
        );
    }

    #[test]
    fn layers_become_cells_and_obstacles_are_dilated() {
        let (w, h) = (20, 20);
        let mut occ = vec![0u8; w * h];
        let exp = vec![1u8; w * h];
        occ[10 * w + 10] = 1;
        let g = NavGrid::from_layers(&occ, &exp, w, (5, 5, 10, 10), 0.05, (0.0, 0.0), 1, 1);
        assert_eq!(g.get(5, 5), Cell::Occupied);
        assert_eq!(g.get(6, 5), Cell::Occupied);
        assert_eq!(g.get(7, 5), Cell::Free);
        assert!((g.origin_x_m - 0.25).abs() < 1e-6);
        assert!(!g.line_of_sight((0.26, 0.53), (0.6, 0.53)));
        assert!(g.line_of_sight((0.26, 0.30), (0.6, 0.30)));
        // Two by two: 5 × 5 cells of 0.1 m; the obstacle's block is occupied, no dilation.
        let c = NavGrid::from_layers(&occ, &exp, w, (5, 5, 10, 10), 0.05, (0.0, 0.0), 2, 0);
        assert_eq!((c.width, c.resolution_m), (5, 0.1));
        assert_eq!(c.at(0.5, 0.5), Cell::Occupied);
        assert_eq!(c.at(0.65, 0.5), Cell::Free);
    }
}
