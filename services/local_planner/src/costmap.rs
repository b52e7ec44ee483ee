//! The planning costmap: the BEV occupancy layer cropped to the known area, obstacles inflated by
//! the footprint radius (lethal) plus a soft band that keeps paths off walls, and unknown cells
//! traversable at a cost so that paths may lead into unexplored space (exploration).

use crate::geometry::Point2;

/// A read-only view of a BEV map's occupancy and explored layers (`map/bev`, thesis §C.2).
///
/// Row 0 is the minimum-y edge; cell (0, 0) has its lower-left corner at the origin.
#[derive(Debug, Clone, Copy)]
pub struct GridView<'a> {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// 1 = obstacle, 0 = not; `width × height`, row-major.
    pub occupancy: &'a [u8],
    /// 1 = observed, 0 = never observed.
    pub explored: &'a [u8],
}

/// Why a grid cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GridError {
    /// A layer has another length than width × height.
    #[error("layer of {got} cells, the grid has {expected}")]
    LayerSize { got: usize, expected: usize },
    /// Resolution not positive or origin not finite.
    #[error("invalid grid geometry (resolution {resolution_m} m)")]
    Geometry { resolution_m: f64 },
}

impl GridView<'_> {
    /// Checks layer sizes and geometry.
    pub fn validate(&self) -> Result<(), GridError> {
        let n = self.width * self.height;
        for got in [self.occupancy.len(), self.explored.len()] {
            if got != n {
                return Err(GridError::LayerSize { got, expected: n });
            }
        }
        if !(self.resolution_m.is_finite()
            && self.resolution_m > 0.0
            && self.origin_x_m.is_finite()
            && self.origin_y_m.is_finite())
        {
            return Err(GridError::Geometry {
                resolution_m: self.resolution_m,
            });
        }
        Ok(())
    }
}

/// How cells cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostParams {
    /// Footprint radius (plus safety margin): a cell whose centre is closer than this to an
    /// obstacle cell is lethal.
    pub inflation_radius_m: f64,
    /// Width of the band beyond the inflation where cost falls linearly to zero.
    pub soft_band_m: f64,
    /// Extra cost per metre at the inner edge of the soft band (1 = twice the length).
    pub soft_cost: f64,
    /// Extra cost per metre through never-observed cells.
    pub unknown_cost: f64,
    /// Unknown cells kept around the known area and the requested points.
    pub margin_m: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            inflation_radius_m: 0.27,
            soft_band_m: 0.3,
            soft_cost: 2.0,
            unknown_cost: 1.0,
            margin_m: 3.0,
        }
    }
}

/// A cropped, inflated costmap.
#[derive(Debug, Clone)]
pub struct Costmap {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    /// Lower-left corner of cell (0, 0) in the world frame.
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// Cost multiplier of entering each cell (≥ 1), `f32::INFINITY` when lethal.
    mult: Vec<f32>,
    /// Raw obstacle cells (not inflated), for swept collision checks.
    occupied: Vec<bool>,
}

/// Offsets within `reach` cells with the distance from a cell centre to the offset cell's square.
pub(crate) fn disk_offsets(reach_m: f64, res: f64) -> Vec<(i64, i64, f64)> {
    let k = (reach_m / res).ceil() as i64 + 1;
    let mut out = Vec::new();
    for dr in -k..=k {
        for dc in -k..=k {
            let d = box_distance(dc, dr) * res;
            if d < reach_m {
                out.push((dc, dr, d));
            }
        }
    }
    out
}

/// Distance in cells from a cell centre to the square of the cell at offset (dc, dr).
fn box_distance(dc: i64, dr: i64) -> f64 {
    let ax = (dc.abs() as f64 - 0.5).max(0.0);
    let ay = (dr.abs() as f64 - 0.5).max(0.0);
    ax.hypot(ay)
}

impl Costmap {
    /// Builds the costmap of `grid` over the bounding box of its known cells and `include`
    /// (start, goal), extended by the margin and clipped to the grid.
    pub fn build(
        grid: &GridView<'_>,
        p: &CostParams,
        include: &[Point2],
    ) -> Result<Self, GridError> {
        grid.validate()?;
        let res = grid.resolution_m;
        let (w, h) = (grid.width, grid.height);
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0usize, 0usize);
        for row in 0..h {
            let base = row * w;
            let occ = &grid.occupancy[base..base + w];
            let exp = &grid.explored[base..base + w];
            let first = (0..w).find(|&c| occ[c] != 0 || exp[c] != 0);
            if let Some(f) = first {
                let last = (0..w)
                    .rev()
                    .find(|&c| occ[c] != 0 || exp[c] != 0)
                    .unwrap_or(f);
                c0 = c0.min(f);
                c1 = c1.max(last);
                r0 = r0.min(row);
                r1 = r1.max(row);
            }
        }
        for pt in include {
            let c = ((pt.x - grid.origin_x_m) / res).floor();
            let r = ((pt.y - grid.origin_y_m) / res).floor();
            if c.is_finite() && r.is_finite() {
                let c = c.clamp(0.0, (w.max(1) - 1) as f64) as usize;
                let r = r.clamp(0.0, (h.max(1) - 1) as f64) as usize;
                c0 = c0.min(c);
                c1 = c1.max(c);
                r0 = r0.min(r);
                r1 = r1.max(r);
            }
        }
        if c0 == usize::MAX || w == 0 || h == 0 {
            // Nothing known and nothing requested: an empty map of one unknown cell.
            (c0, r0, c1, r1) = (0, 0, 0, 0);
        }
        let m = (p.margin_m / res).ceil() as usize;
        let (c0, r0) = (c0.saturating_sub(m), r0.saturating_sub(m));
        let c1 = (c1 + m).min(w.saturating_sub(1));
        let r1 = (r1 + m).min(h.saturating_sub(1));
        let (cw, ch) = (c1 + 1 - c0, r1 + 1 - r0);

        let mut occupied = vec![false; cw * ch];
        let mut known = vec![false; cw * ch];
        if w > 0 && h > 0 {
            for row in 0..ch {
                let src = (r0 + row) * w + c0;
                for col in 0..cw {
                    occupied[row * cw + col] = grid.occupancy[src + col] != 0;
                    known[row * cw + col] = grid.explored[src + col] != 0;
                }
            }
        }
        let mut cm = Self {
            width: cw,
            height: ch,
            resolution_m: res,
            origin_x_m: grid.origin_x_m + c0 as f64 * res,
            origin_y_m: grid.origin_y_m + r0 as f64 * res,
            mult: vec![1.0; cw * ch],
            occupied,
        };
        cm.inflate(p, &known);
        Ok(cm)
    }

    /// Builds a costmap straight from an occupancy layer (every cell known); for tests and tools.
    pub fn from_occupancy(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin: Point2,
        occupied: Vec<bool>,
        p: &CostParams,
    ) -> Self {
        assert_eq!(occupied.len(), width * height, "occupancy size");
        let mut cm = Self {
            width,
            height,
            resolution_m,
            origin_x_m: origin.x,
            origin_y_m: origin.y,
            mult: vec![1.0; width * height],
            occupied,
        };
        let known = vec![true; width * height];
        cm.inflate(p, &known);
        cm
    }

    fn inflate(&mut self, p: &CostParams, known: &[bool]) {
        let res = self.resolution_m;
        let reach = p.inflation_radius_m + p.soft_band_m.max(0.0);
        let offsets = disk_offsets(reach, res);
        let (w, h) = (self.width as i64, self.height as i64);
        let mut dist = vec![f32::INFINITY; self.mult.len()];
        for row in 0..h {
            for col in 0..w {
                if !self.occupied[(row * w + col) as usize] {
                    continue;
                }
                for &(dc, dr, d) in &offsets {
                    let (c, r) = (col + dc, row + dr);
                    if c >= 0 && r >= 0 && c < w && r < h {
                        let i = (r * w + c) as usize;
                        if (d as f32) < dist[i] {
                            dist[i] = d as f32;
                        }
                    }
                }
            }
        }
        for i in 0..self.mult.len() {
            let d = dist[i] as f64;
            self.mult[i] = if self.occupied[i] || d < p.inflation_radius_m {
                f32::INFINITY
            } else {
                let mut m = 1.0;
                if p.soft_band_m > 0.0 && d < reach {
                    m += p.soft_cost * (1.0 - (d - p.inflation_radius_m) / p.soft_band_m);
                }
                if !known[i] {
                    m += p.unknown_cost;
                }
                m as f32
            };
        }
    }

    /// Makes the cells along the polyline `points` traversable at cost multiplier `mult` where
    /// the inflation made them lethal; a cell holding an observed obstacle stays lethal.
    ///
    /// The opened cells are 4-connected: the search never cuts a lethal corner, and a segment
    /// that only clips the corner of a cell between two diagonal ones (a few millimetres of it,
    /// between two samples) would leave a diagonal step the search refuses. Both cells beside
    /// such a step are opened: the footprint that drove there covered them.
    pub fn open(&mut self, points: impl Iterator<Item = Point2>, mult: f64) {
        let res = self.resolution_m;
        let mut prev: Option<(i64, i64)> = None;
        let mut last: Option<Point2> = None;
        for pt in points {
            // A jump (an odometry reset) is no segment driven.
            let from = match last {
                Some(l) if l.dist(pt) <= 4.0 * res => l,
                _ => {
                    prev = None;
                    pt
                }
            };
            // Every quarter cell along the segment, so that no cell of it is skipped.
            let steps = (from.dist(pt) / (0.25 * res)).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let f = k as f64 / steps as f64;
                let q = Point2::new(from.x + (pt.x - from.x) * f, from.y + (pt.y - from.y) * f);
                let (c, r) = self.cell_of(q);
                if let Some((pc, pr)) = prev
                    && (pc - c).abs() == 1
                    && (pr - r).abs() == 1
                {
                    self.open_cell(pc, r, mult);
                    self.open_cell(c, pr, mult);
                }
                self.open_cell(c, r, mult);
                prev = Some((c, r));
            }
            last = Some(pt);
        }
    }

    /// Makes cell (col, row) traversable at `mult` if the inflation made it lethal (not an
    /// observed obstacle, not outside the map).
    fn open_cell(&mut self, col: i64, row: i64, mult: f64) {
        if self.contains(col, row) {
            let i = row as usize * self.width + col as usize;
            if !self.occupied[i] && !self.mult[i].is_finite() {
                self.mult[i] = mult as f32;
            }
        }
    }

    /// Cell (col, row) containing world point `pt` (may lie outside the map).
    pub fn cell_of(&self, pt: Point2) -> (i64, i64) {
        (
            ((pt.x - self.origin_x_m) / self.resolution_m).floor() as i64,
            ((pt.y - self.origin_y_m) / self.resolution_m).floor() as i64,
        )
    }

    /// World centre of cell (col, row).
    pub fn center_of(&self, col: i64, row: i64) -> Point2 {
        Point2::new(
            self.origin_x_m + (col as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (row as f64 + 0.5) * self.resolution_m,
        )
    }

    /// Whether (col, row) lies in the map.
    pub fn contains(&self, col: i64, row: i64) -> bool {
        col >= 0 && row >= 0 && (col as usize) < self.width && (row as usize) < self.height
    }

    /// Cost multiplier of a cell; lethal (infinite) outside the map.
    pub fn mult(&self, col: i64, row: i64) -> f32 {
        if self.contains(col, row) {
            self.mult[row as usize * self.width + col as usize]
        } else {
            f32::INFINITY
        }
    }

    /// Whether a cell is lethal (an obstacle, too close to one, or outside the map).
    pub fn lethal(&self, col: i64, row: i64) -> bool {
        !self.mult(col, row).is_finite()
    }

    /// Whether a cell holds an observed obstacle (false outside the map).
    pub fn occupied(&self, col: i64, row: i64) -> bool {
        self.contains(col, row) && self.occupied[row as usize * self.width + col as usize]
    }

    /// The nearest non-lethal cell to (col, row) within `max_m`, by Euclidean distance.
    pub fn nearest_free(&self, col: i64, row: i64, max_m: f64) -> Option<(i64, i64)> {
        if !self.lethal(col, row) {
            return Some((col, row));
        }
        let k = (max_m / self.resolution_m).ceil() as i64;
        let mut best: Option<(i64, (i64, i64))> = None;
        for dr in -k..=k {
            for dc in -k..=k {
                let d2 = dc * dc + dr * dr;
                if d2 as f64 > (max_m / self.resolution_m).powi(2)
                    || best.is_some_and(|(b, _)| d2 >= b)
                {
                    continue;
                }
                if !self.lethal(col + dc, row + dr) {
                    best = Some((d2, (col + dc, row + dr)));
                }
            }
        }
        best.map(|(_, c)| c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(r: f64) -> CostParams {
        CostParams {
            inflation_radius_m: r,
            soft_band_m: 0.0,
            ..CostParams::default()
        }
    }

    #[test]
    fn cells_closer_than_the_radius_to_an_obstacle_are_lethal_and_farther_ones_are_not() {
        let (w, h) = (21, 21);
        let mut occ = vec![false; w * h];
        occ[10 * w + 10] = true;
        let cm = Costmap::from_occupancy(w, h, 0.05, Point2::new(0.0, 0.0), occ, &params(0.25));
        // Centre-to-square distance: 4 cells away = 0.175 m (lethal), 5 cells = 0.225 m (lethal),
        // 6 cells = 0.275 m (free).
        assert!(cm.lethal(10, 10));
        assert!(cm.lethal(15, 10));
        assert!(!cm.lethal(16, 10));
        assert!(!cm.lethal(0, 0));
        assert!(cm.lethal(-1, 0), "outside the map is lethal");
    }

    #[test]
    fn unknown_cells_cost_more_but_stay_traversable() {
        let (w, h) = (4, 1);
        let occ = [0u8; 4];
        let exp = [1u8, 1, 0, 0];
        let view = GridView {
            width: w,
            height: h,
            resolution_m: 0.1,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
            occupancy: &occ,
            explored: &exp,
        };
        let p = CostParams {
            margin_m: 0.0,
            ..params(0.05)
        };
        let cm = Costmap::build(&view, &p, &[Point2::new(0.35, 0.05)]).unwrap();
        assert_eq!(cm.width, 4);
        assert_eq!(cm.mult(0, 0), 1.0);
        assert_eq!(cm.mult(3, 0), 2.0);
    }

    #[test]
    fn the_crop_covers_the_known_area_and_the_requested_points_only() {
        let (w, h) = (100, 100);
        let occ = vec![0u8; w * h];
        let mut exp = vec![0u8; w * h];
        exp[50 * w + 50] = 1;
        let view = GridView {
            width: w,
            height: h,
            resolution_m: 0.1,
            origin_x_m: -5.0,
            origin_y_m: -5.0,
            occupancy: &occ,
            explored: &exp,
        };
        let p = CostParams {
            margin_m: 0.5,
            ..params(0.2)
        };
        let cm = Costmap::build(&view, &p, &[Point2::new(-4.95, 0.05)]).unwrap();
        assert_eq!((cm.width, cm.height), (56, 11));
        assert!((cm.origin_x_m + 5.0).abs() < 1e-9 && (cm.origin_y_m + 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_grid_whose_layers_do_not_match_its_size_is_refused() {
        let occ = [0u8; 3];
        let exp = [0u8; 4];
        let view = GridView {
            width: 2,
            height: 2,
            resolution_m: 0.1,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
            occupancy: &occ,
            explored: &exp,
        };
        assert_eq!(
            Costmap::build(&view, &CostParams::default(), &[]).unwrap_err(),
            GridError::LayerSize {
                got: 3,
                expected: 4
            }
        );
        let bad = GridView {
            resolution_m: 0.0,
            occupancy: &exp,
            ..view
        };
        assert!(matches!(
            Costmap::build(&bad, &CostParams::default(), &[]),
            Err(GridError::Geometry { .. })
        ));
    }

    #[test]
    fn an_opened_trail_is_4_connected_where_it_clips_a_cells_corner() {
        // A 0.5 m corridor (walls at rows 5 and 16 of 0.05 m cells): the 0.27 m inflation makes
        // all of it lethal. The trail along it steps up a row at (0.80, 0.55), where the segment
        // (0.763, 0.535)–(0.810, 0.556) crosses 3 mm of cell (15, 11) between two samples (a
        // stretch driven through a door, from a recorded episode).
        let (w, h) = (40, 22);
        let occ: Vec<bool> = (0..w * h).map(|i| matches!(i / w, 5 | 16)).collect();
        let mut cm = Costmap::from_occupancy(
            w,
            h,
            0.05,
            Point2::new(0.0, 0.0),
            occ,
            &CostParams::default(),
        );
        let (a, b) = (Point2::new(0.2, 0.535), Point2::new(1.6, 0.556));
        assert!((6..16).all(|r| cm.lethal(20, r)), "the corridor is sealed");
        let snap = crate::astar::SnapParams {
            start_snap_m: 0.0,
            goal_snap_m: 0.0,
        };
        assert!(crate::astar::plan(&cm, a, b, &snap).is_err());
        let trail: Vec<Point2> = (0..12)
            .map(|k| Point2::new(0.2 + 0.05 * k as f64, 0.535))
            .chain([Point2::new(0.763, 0.535), Point2::new(0.810, 0.556)])
            .chain((1..=16).map(|k| Point2::new(0.81 + 0.05 * k as f64, 0.556)))
            .collect();
        cm.open(trail.into_iter(), 3.0);
        let path = crate::astar::plan(&cm, a, b, &snap).expect("along the trail");
        assert!(
            path.points.iter().all(|p| (0.5..0.6).contains(&p.y)),
            "{path:?}"
        );
    }

    #[test]
    fn nearest_free_finds_the_closest_cell_outside_the_inflation() {
        let (w, h) = (30, 30);
        let mut occ = vec![false; w * h];
        occ[15 * w + 15] = true;
        let cm = Costmap::from_occupancy(w, h, 0.05, Point2::new(0.0, 0.0), occ, &params(0.25));
        let (c, r) = cm.nearest_free(15, 15, 0.5).unwrap();
        assert!(!cm.lethal(c, r));
        // Offset (3, 5): 0.257 m from the obstacle's square, closer than the straight 6 cells.
        assert_eq!((c - 15).pow(2) + (r - 15).pow(2), 34, "({c}, {r})");
        assert!(cm.nearest_free(15, 15, 0.1).is_none());
    }
}
