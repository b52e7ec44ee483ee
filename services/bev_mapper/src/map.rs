//! The global two-layer grid (§C.2) with a derived inflated-obstacle layer, dirty-region tracking
//! for incremental consumers, and a tile archive so that a robot leaving the 67.2 m window moves
//! the window instead of losing data.

use std::collections::HashMap;

use crate::params::MapParams;

/// Farthest from the world origin a position may lie and still move the window: tile indices of
/// positions beyond it overflow the window arithmetic, and no building is a million km across.
pub const MAX_POSITION_M: f64 = 1e9;

/// Inclusive cell rectangle `[c0, c1] × [r0, r1]` in window coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellBox {
    pub c0: usize,
    pub r0: usize,
    pub c1: usize,
    pub r1: usize,
}

impl CellBox {
    /// The box covering one cell.
    pub fn cell(c: usize, r: usize) -> Self {
        Self {
            c0: c,
            r0: r,
            c1: c,
            r1: r,
        }
    }

    /// The smallest box covering both.
    pub fn union(self, o: Self) -> Self {
        Self {
            c0: self.c0.min(o.c0),
            r0: self.r0.min(o.r0),
            c1: self.c1.max(o.c1),
            r1: self.r1.max(o.r1),
        }
    }

    /// Grown by `m` cells on every side, clipped to a `w × h` grid.
    pub fn grown(self, m: usize, w: usize, h: usize) -> Self {
        Self {
            c0: self.c0.saturating_sub(m),
            r0: self.r0.saturating_sub(m),
            c1: (self.c1 + m).min(w - 1),
            r1: (self.r1 + m).min(h - 1),
        }
    }
}

/// One archived tile: occupancy then explored, `tile × tile` each, row-major.
type Tile = Box<[u8]>;

/// The window and every archived tile as one grid: everything the map ever saw.
#[derive(Debug, Clone, PartialEq)]
pub struct WholeMap {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    /// World position of the lower-left corner of cell (0, 0).
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// [`WholeMap::UNKNOWN`], [`WholeMap::FREE`] or [`WholeMap::OCCUPIED`]; row 0 = minimum y.
    pub cells: Vec<u8>,
}

impl WholeMap {
    /// Never observed.
    pub const UNKNOWN: u8 = 0;
    /// Explored and not occupied.
    pub const FREE: u8 = 1;
    /// Occupied.
    pub const OCCUPIED: u8 = 2;

    /// Cells in state `state`.
    pub fn count(&self, state: u8) -> usize {
        self.cells.iter().filter(|&&v| v == state).count()
    }
}

/// The global map window.
#[derive(Debug, Clone)]
pub struct GlobalMap {
    params: MapParams,
    n: usize,
    /// World tile index of the window's lower-left tile (tile edge = `tile_cells` cells).
    tile_x0: i64,
    tile_y0: i64,
    placed: bool,
    occupancy: Vec<u8>,
    explored: Vec<u8>,
    /// Number of occupied cells within the robot radius of each cell (derived, §C.7 dilation).
    inflated: Vec<u16>,
    /// The dilation disc as row spans: half-width in cells of rows −r..=r.
    disc_half: Vec<isize>,
    archive: HashMap<(i64, i64), Tile>,
    dirty: Option<CellBox>,
    /// Bumped whenever cell indices change meaning (recentre, restore): incremental state resets.
    epoch: u64,
    occupied_count: usize,
}

impl GlobalMap {
    /// An empty map; it is placed around the first pose it is asked to contain.
    pub fn new(params: MapParams) -> Self {
        let n = params.size_cells;
        let r = (params.robot_radius_m / params.resolution_m).round() as isize;
        // Row dr of the disc {dr² + dc² ≤ r²} spans |dc| ≤ ⌊√(r² − dr²)⌋.
        let disc_half = (-r..=r)
            .map(|dr| {
                let mut h = 0;
                while (h + 1) * (h + 1) + dr * dr <= r * r {
                    h += 1;
                }
                h
            })
            .collect();
        Self {
            params,
            n,
            tile_x0: 0,
            tile_y0: 0,
            placed: false,
            occupancy: vec![0; n * n],
            explored: vec![0; n * n],
            inflated: vec![0; n * n],
            disc_half,
            archive: HashMap::new(),
            dirty: None,
            epoch: 0,
            occupied_count: 0,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &MapParams {
        &self.params
    }

    /// Cells per side.
    pub fn size(&self) -> usize {
        self.n
    }

    /// Cell edge in metres.
    pub fn resolution_m(&self) -> f64 {
        self.params.resolution_m
    }

    /// World position of the lower-left corner of cell (0, 0).
    pub fn origin_m(&self) -> (f64, f64) {
        let t = self.params.tile_cells as f64 * self.params.resolution_m;
        (self.tile_x0 as f64 * t, self.tile_y0 as f64 * t)
    }

    /// Occupancy layer (1 = obstacle), row 0 = minimum y.
    pub fn occupancy(&self) -> &[u8] {
        &self.occupancy
    }

    /// Explored layer (1 = observed).
    pub fn explored(&self) -> &[u8] {
        &self.explored
    }

    /// True where an obstacle lies within the robot radius.
    #[inline]
    pub fn is_inflated(&self, i: usize) -> bool {
        self.inflated[i] > 0
    }

    /// Occupied cells in the window.
    pub fn occupied_count(&self) -> usize {
        self.occupied_count
    }

    /// Archived tiles outside the window.
    pub fn archived_tiles(&self) -> usize {
        self.archive.len()
    }

    /// Changes whenever cell indices change meaning.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Cells written since the last call (None when nothing changed).
    pub fn take_dirty(&mut self) -> Option<CellBox> {
        self.dirty.take()
    }

    /// Cell (col, row) of a world point, if inside the window.
    #[inline]
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        let (ox, oy) = self.origin_m();
        let c = ((x_m - ox) / self.params.resolution_m).floor();
        let r = ((y_m - oy) / self.params.resolution_m).floor();
        let n = self.n as f64;
        (c >= 0.0 && r >= 0.0 && c < n && r < n).then_some((c as usize, r as usize))
    }

    /// World centre of cell (col, row).
    pub fn center_of(&self, c: usize, r: usize) -> (f64, f64) {
        let (ox, oy) = self.origin_m();
        let res = self.params.resolution_m;
        (ox + (c as f64 + 0.5) * res, oy + (r as f64 + 0.5) * res)
    }

    #[inline]
    fn touch(&mut self, c: usize, r: usize) {
        let b = CellBox::cell(c, r);
        self.dirty = Some(self.dirty.map_or(b, |d| d.union(b)));
    }

    /// Marks a box dirty (writers that track their own bounds report them once).
    pub(crate) fn touch_box(&mut self, b: CellBox) {
        self.dirty = Some(self.dirty.map_or(b, |d| d.union(b)));
    }

    /// Marks cell `i` explored; returns whether it changed. Does not update the dirty box.
    #[inline]
    pub(crate) fn set_explored_raw(&mut self, i: usize) -> bool {
        let was = self.explored[i];
        self.explored[i] = 1;
        was == 0
    }

    /// Occupancy (read-only) and explored (writable) layers at once, for writers that mark
    /// explored cells in bulk and report their bounds with [`GlobalMap::touch_box`].
    #[inline]
    pub(crate) fn layers_mut(&mut self) -> (&[u8], &mut [u8]) {
        (&self.occupancy, &mut self.explored)
    }

    /// Marks cell (c, r) explored.
    #[inline]
    pub fn mark_explored(&mut self, c: usize, r: usize) {
        if self.set_explored_raw(r * self.n + c) {
            self.touch(c, r);
        }
    }

    /// Marks cell (c, r) occupied (and explored), dilating it into the inflated layer.
    pub fn mark_occupied(&mut self, c: usize, r: usize) {
        let i = r * self.n + c;
        self.explored[i] = 1;
        if self.occupancy[i] != 0 {
            return;
        }
        self.occupancy[i] = 1;
        self.occupied_count += 1;
        self.stamp(c, r, true);
        let m = self.disc_radius();
        self.touch_box(CellBox::cell(c, r).grown(m, self.n, self.n));
    }

    /// Radius of the dilation disc in cells.
    pub fn disc_radius(&self) -> usize {
        (self.params.robot_radius_m / self.params.resolution_m).round() as usize
    }

    fn stamp(&mut self, c: usize, r: usize, add: bool) {
        // Span by span: a new obstacle cell is the mapper's most frequent write, and contiguous
        // runs without per-cell bounds checks vectorise.
        let n = self.n as isize;
        let rad = (self.disc_half.len() / 2) as isize;
        let (c, r) = (c as isize, r as isize);
        for (k, &hw) in self.disc_half.iter().enumerate() {
            let rr = r + k as isize - rad;
            let (c0, c1) = ((c - hw).max(0), (c + hw).min(n - 1));
            if rr < 0 || rr >= n || c0 > c1 {
                continue;
            }
            let base = (rr * n) as usize;
            let span = &mut self.inflated[base + c0 as usize..=base + c1 as usize];
            if add {
                span.iter_mut().for_each(|v| *v = v.saturating_add(1));
            } else {
                span.iter_mut().for_each(|v| *v = v.saturating_sub(1));
            }
        }
    }

    /// Rebuilds the inflated layer from occupancy (after recentre / restore).
    fn rebuild_inflated(&mut self) {
        self.inflated.iter_mut().for_each(|v| *v = 0);
        self.occupied_count = 0;
        for i in 0..self.occupancy.len() {
            if self.occupancy[i] != 0 {
                self.occupied_count += 1;
                self.stamp(i % self.n, i / self.n, true);
            }
        }
    }

    /// Makes sure `(x, y)` lies at least `margin_m` inside the window, moving the window by
    /// whole tiles (archiving what leaves, restoring what returns) when it does not. Returns
    /// whether the window moved. Non-finite positions and positions farther than
    /// [`MAX_POSITION_M`] from the origin (a corrupt pose) are ignored.
    pub fn ensure_contains(&mut self, x_m: f64, y_m: f64, margin_m: f64) -> bool {
        if !(x_m.abs() <= MAX_POSITION_M && y_m.abs() <= MAX_POSITION_M) {
            return false;
        }
        let t_m = self.params.tile_cells as f64 * self.params.resolution_m;
        let tiles = (self.n / self.params.tile_cells) as i64;
        // Window placement that puts the point in the middle tile(s).
        let want = |p: f64| (p / t_m).floor() as i64 - tiles / 2;
        if !self.placed {
            self.placed = true;
            self.tile_x0 = want(x_m);
            self.tile_y0 = want(y_m);
            self.epoch += 1;
            return true;
        }
        let (ox, oy) = self.origin_m();
        let size = self.params.size_m();
        let inside = x_m - ox >= margin_m
            && y_m - oy >= margin_m
            && ox + size - x_m >= margin_m
            && oy + size - y_m >= margin_m;
        if inside {
            return false;
        }
        self.shift_to(want(x_m), want(y_m));
        true
    }

    /// Moves the window so its lower-left tile is `(tx0, ty0)`.
    fn shift_to(&mut self, tx0: i64, ty0: i64) {
        let t = self.params.tile_cells;
        let tiles = (self.n / t) as i64;
        let n = self.n;
        // Archive every current tile that leaves the window.
        for ty in 0..tiles {
            for tx in 0..tiles {
                let (gx, gy) = (self.tile_x0 + tx, self.tile_y0 + ty);
                let stays = gx >= tx0 && gx < tx0 + tiles && gy >= ty0 && gy < ty0 + tiles;
                if stays {
                    continue;
                }
                let mut tile = vec![0u8; 2 * t * t];
                let mut any = false;
                for r in 0..t {
                    let src = (ty as usize * t + r) * n + tx as usize * t;
                    tile[r * t..(r + 1) * t].copy_from_slice(&self.occupancy[src..src + t]);
                    tile[t * t + r * t..t * t + (r + 1) * t]
                        .copy_from_slice(&self.explored[src..src + t]);
                    any |= self.explored[src..src + t].iter().any(|&v| v != 0);
                }
                if any {
                    self.archive.insert((gx, gy), tile.into_boxed_slice());
                }
            }
        }
        let mut occ = vec![0u8; n * n];
        let mut exp = vec![0u8; n * n];
        for ty in 0..tiles {
            for tx in 0..tiles {
                let (gx, gy) = (tx0 + tx, ty0 + ty);
                let (ox, oy) = (gx - self.tile_x0, gy - self.tile_y0);
                let from_window = ox >= 0 && ox < tiles && oy >= 0 && oy < tiles;
                for r in 0..t {
                    let dst = (ty as usize * t + r) * n + tx as usize * t;
                    if from_window {
                        let src = (oy as usize * t + r) * n + ox as usize * t;
                        occ[dst..dst + t].copy_from_slice(&self.occupancy[src..src + t]);
                        exp[dst..dst + t].copy_from_slice(&self.explored[src..src + t]);
                    } else if let Some(tile) = self.archive.get(&(gx, gy)) {
                        occ[dst..dst + t].copy_from_slice(&tile[r * t..(r + 1) * t]);
                        exp[dst..dst + t]
                            .copy_from_slice(&tile[t * t + r * t..t * t + (r + 1) * t]);
                    }
                }
                if !from_window {
                    self.archive.remove(&(gx, gy));
                }
            }
        }
        self.occupancy = occ;
        self.explored = exp;
        self.tile_x0 = tx0;
        self.tile_y0 = ty0;
        self.rebuild_inflated();
        self.epoch += 1;
        self.dirty = Some(CellBox {
            c0: 0,
            r0: 0,
            c1: n - 1,
            r1: n - 1,
        });
    }

    /// Tile range `(gx0, gy0, gx1, gy1)`, inclusive, of [`GlobalMap::whole`].
    fn whole_tiles(&self) -> (i64, i64, i64, i64) {
        let tiles = (self.n / self.params.tile_cells) as i64;
        let (mut gx0, mut gy0) = (self.tile_x0, self.tile_y0);
        let (mut gx1, mut gy1) = (self.tile_x0 + tiles - 1, self.tile_y0 + tiles - 1);
        for &(gx, gy) in self.archive.keys() {
            (gx0, gy0, gx1, gy1) = (gx0.min(gx), gy0.min(gy), gx1.max(gx), gy1.max(gy));
        }
        (gx0, gy0, gx1, gy1)
    }

    /// Width and height in cells of [`GlobalMap::whole`], without building it: data far apart
    /// makes a grid too large to allocate.
    pub fn whole_size(&self) -> (usize, usize) {
        let t = self.params.tile_cells;
        let (gx0, gy0, gx1, gy1) = self.whole_tiles();
        ((gx1 - gx0 + 1) as usize * t, (gy1 - gy0 + 1) as usize * t)
    }

    /// The window and the archive stitched into one grid over the tiles that hold data (the
    /// window's tiles always count). A map that outgrew the window loses nothing here.
    pub fn whole(&self) -> WholeMap {
        let t = self.params.tile_cells;
        let tiles = (self.n / t) as i64;
        let (gx0, gy0, gx1, gy1) = self.whole_tiles();
        let (width, height) = self.whole_size();
        let mut cells = vec![WholeMap::UNKNOWN; width * height];
        let state = |o: u8, e: u8| {
            if o != 0 {
                WholeMap::OCCUPIED
            } else if e != 0 {
                WholeMap::FREE
            } else {
                WholeMap::UNKNOWN
            }
        };
        for gy in gy0..=gy1 {
            for gx in gx0..=gx1 {
                let (wx, wy) = (gx - self.tile_x0, gy - self.tile_y0);
                let in_window = wx >= 0 && wx < tiles && wy >= 0 && wy < tiles;
                let tile = self.archive.get(&(gx, gy));
                if !in_window && tile.is_none() {
                    continue;
                }
                for r in 0..t {
                    let dst = ((gy - gy0) as usize * t + r) * width + (gx - gx0) as usize * t;
                    let out = &mut cells[dst..dst + t];
                    if in_window {
                        let src = (wy as usize * t + r) * self.n + wx as usize * t;
                        let (o, e) = (&self.occupancy[src..src + t], &self.explored[src..src + t]);
                        for ((c, &o), &e) in out.iter_mut().zip(o).zip(e) {
                            *c = state(o, e);
                        }
                    } else if let Some(tile) = tile {
                        let (o, e) = (
                            &tile[r * t..(r + 1) * t],
                            &tile[t * t + r * t..t * t + (r + 1) * t],
                        );
                        for ((c, &o), &e) in out.iter_mut().zip(o).zip(e) {
                            *c = state(o, e);
                        }
                    }
                }
            }
        }
        let tm = t as f64 * self.params.resolution_m;
        WholeMap {
            width,
            height,
            resolution_m: self.params.resolution_m,
            origin_x_m: gx0 as f64 * tm,
            origin_y_m: gy0 as f64 * tm,
            cells,
        }
    }

    /// World tile index of the lower-left tile and whether the window was placed (checkpoints).
    pub(crate) fn placement(&self) -> (i64, i64, bool) {
        (self.tile_x0, self.tile_y0, self.placed)
    }

    /// The archive (checkpoints).
    pub(crate) fn archive(&self) -> &HashMap<(i64, i64), Tile> {
        &self.archive
    }

    /// Replaces the whole state (checkpoint restore); sizes were checked by the caller.
    pub(crate) fn restore(
        &mut self,
        placement: (i64, i64, bool),
        occupancy: Vec<u8>,
        explored: Vec<u8>,
        archive: HashMap<(i64, i64), Tile>,
    ) {
        (self.tile_x0, self.tile_y0, self.placed) = placement;
        self.occupancy = occupancy;
        self.explored = explored;
        self.archive = archive;
        self.rebuild_inflated();
        self.epoch += 1;
        let n = self.n;
        self.dirty = Some(CellBox {
            c0: 0,
            r0: 0,
            c1: n - 1,
            r1: n - 1,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> MapParams {
        MapParams {
            size_cells: 40,
            tile_cells: 10,
            ..MapParams::default()
        }
    }

    #[test]
    fn the_first_pose_places_the_window_around_it() {
        let mut m = GlobalMap::new(MapParams::default());
        m.ensure_contains(3.0, -2.0, 12.0);
        let (c, r) = m.cell_of(3.0, -2.0).unwrap();
        assert!((c as i64 - 672).abs() <= 224 && (r as i64 - 672).abs() <= 224);
    }

    #[test]
    fn an_occupied_cell_inflates_its_robot_radius_disc() {
        let mut m = GlobalMap::new(MapParams::default());
        m.ensure_contains(0.0, 0.0, 1.0);
        m.mark_occupied(600, 600);
        let n = m.size();
        assert!(m.is_inflated(600 * n + 604));
        assert!(!m.is_inflated(600 * n + 605));
        assert_eq!(m.explored()[600 * n + 600], 1);
    }

    #[test]
    fn leaving_the_window_archives_the_old_tiles_and_returning_restores_them() {
        let mut m = GlobalMap::new(small());
        m.ensure_contains(0.0, 0.0, 0.5);
        let (c, r) = m.cell_of(0.1, 0.1).unwrap();
        m.mark_occupied(c, r);
        m.mark_explored(c + 1, r);
        // 40 cells = 2 m window; drive 5 m away, then come back.
        assert!(m.ensure_contains(5.0, 0.0, 0.5));
        assert!(m.cell_of(0.1, 0.1).is_none());
        assert!(m.archived_tiles() >= 1);
        assert!(m.ensure_contains(0.0, 0.0, 0.5));
        let (c, r) = m.cell_of(0.1, 0.1).unwrap();
        let n = m.size();
        assert_eq!(m.occupancy()[r * n + c], 1);
        assert_eq!(m.explored()[r * n + c + 1], 1);
    }

    #[test]
    fn a_position_beyond_any_building_leaves_the_window_where_it_is() {
        let mut m = GlobalMap::new(small());
        m.ensure_contains(0.0, 0.0, 0.5);
        let before = (m.origin_m(), m.epoch());
        for (x, y) in [(1e39, 0.0), (0.0, -1e300), (f64::NAN, 0.0)] {
            assert!(!m.ensure_contains(x, y, 0.5), "({x}, {y})");
        }
        assert_eq!((m.origin_m(), m.epoch()), before);
    }

    #[test]
    fn the_whole_map_stitches_archived_tiles_beside_the_window() {
        let mut m = GlobalMap::new(small());
        m.ensure_contains(0.0, 0.0, 0.5);
        let (c, r) = m.cell_of(0.1, 0.1).unwrap();
        m.mark_occupied(c, r);
        m.ensure_contains(5.0, 0.0, 0.5);
        let (c, r) = m.cell_of(5.0, 0.1).unwrap();
        m.mark_explored(c, r);
        let w = m.whole();
        // 2 m window now around x = 5 m plus the archived tile at the origin.
        assert!(w.width as f64 * w.resolution_m >= 5.5);
        let at = |x: f64, y: f64| {
            let c = ((x - w.origin_x_m) / w.resolution_m).floor() as usize;
            let r = ((y - w.origin_y_m) / w.resolution_m).floor() as usize;
            w.cells[r * w.width + c]
        };
        assert_eq!(at(0.1, 0.1), WholeMap::OCCUPIED);
        assert_eq!(at(5.0, 0.1), WholeMap::FREE);
        assert_eq!(
            (w.count(WholeMap::OCCUPIED), w.count(WholeMap::FREE)),
            (1, 1)
        );
    }
}
