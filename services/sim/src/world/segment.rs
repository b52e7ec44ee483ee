//! Rooms for plans that come without them (ROS maps, IPA maps lacking ground truth).
//!
//! Distance-transform segmentation after Bormann et al. (ICRA 2016, §III-B):
//! 1. the exact Euclidean distance of every free cell to the nearest non-free cell (Felzenszwalb &
//!    Huttenlocher's separable transform; the plan's border counts as a wall);
//! 2. for each candidate doorway width `d` in [`SegmentConfig`]'s range, free cells farther than
//!    `d/2` from any wall are room *cores*: a doorway narrower than `d` has none, so cores stop short
//!    of it on both sides. The width giving the most cores of at least [`MIN_CORE_AREA_M2`] wins
//!    (the narrowest on ties), which adapts to buildings with wide doors. The cores are counted
//!    for every width in one union–find sweep over the cells in decreasing distance order, and
//!    only the winner's are labelled;
//! 3. 4-connected cores seed rooms, which grow back over all free space they reach (multi-source
//!    breadth-first search, so each cell joins the core fewest steps away); free areas no core
//!    reaches become rooms of their own;
//! 4. rooms smaller than [`SegmentConfig::min_room_area_m2`] merge into the neighbour they share
//!    the longest border with (isolated ones are dropped);
//! 5. where two rooms meet, each connected stretch of border is a [`Door`].
//!
//! Every free cell a room reaches carries its label, doorway cells included. Deterministic: the
//! same plan and config always give the same labels, in raster order from row 0. All steps run on
//! the [`FreeWindow`] around the free cells, so walls and unknown space around a building cost
//! nothing.

use std::collections::{BTreeMap, BTreeSet, HashSet};

use super::floorplan::{Cell, Door, FloorPlan, PlanWithRooms, RoomMap};

/// Cores smaller than this (m²) are clutter, not rooms.
pub const MIN_CORE_AREA_M2: f64 = 0.25;

/// Tuning of [`segment_rooms`].
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// Narrowest doorway width tried (m).
    pub door_width_min_m: f64,
    /// Widest doorway width tried (m).
    pub door_width_max_m: f64,
    /// Step between tried widths (m).
    pub door_width_step_m: f64,
    /// Rooms smaller than this merge into a neighbour (m²).
    pub min_room_area_m2: f64,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self {
            door_width_min_m: 0.8,
            door_width_max_m: 2.0,
            door_width_step_m: 0.1,
            min_room_area_m2: 2.0,
        }
    }
}

/// Splits the plan's free space into rooms and finds the doors between them.
///
/// Only the window around the free cells is worked on ([`FreeWindow`]): labels, distances and
/// doors are the same as over the whole plan, but a plan that is mostly wall or unknown (a robot
/// map with the building in the middle) costs what its building costs.
pub fn segment_rooms(plan: &FloorPlan, cfg: &SegmentConfig) -> PlanWithRooms {
    let (w, h) = (plan.width, plan.height);
    let mut labels = vec![0u16; w * h];
    let (mut count, mut doors, mut door_width_m) = (0, Vec::new(), 0.0);
    if let Some(win) = FreeWindow::of(w, h, |i| plan.cells[i] == Cell::Free) {
        let free = win.cells(|c, r| plan.get(c, r) == Cell::Free);
        let seg = segment_free(&free, win.width, win.height, plan.resolution_m, cfg);
        count = seg.count;
        door_width_m = seg.door_width_m;
        let room_labels: Vec<u16> = seg.labels.iter().map(|&l| l as u16).collect();
        win.scatter(&room_labels, w, &mut labels);
        doors = doors_between_rooms(plan, &seg.labels, win.width, win.height, win.offset());
    }
    tracing::debug!(
        rooms = count,
        doors = doors.len(),
        door_width_m,
        "segmented plan"
    );
    PlanWithRooms {
        plan: plan.clone(),
        rooms: RoomMap {
            width: w,
            height: h,
            labels,
            count: count as u16,
        },
        doors,
        room_kinds: vec![None; count],
    }
}

/// The bounding box of a grid's free cells grown by one cell on every side, so that its outer ring
/// holds no free cell (cells past the grid's edge count as not free): every free cell's 8
/// neighbours lie inside, and passes over the window need no bounds checks. A wall outside the
/// window is never nearer to a free cell than the ring (clamping a cell to the window moves it
/// towards every cell inside), so the distance transform over the window is exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FreeWindow {
    /// Grid column of the window's first column (−1 when the free space reaches column 0).
    pub col0: i64,
    /// Grid row of the window's first row (−1 when the free space reaches row 0).
    pub row0: i64,
    pub width: usize,
    pub height: usize,
}

impl FreeWindow {
    /// The window around the cells of a `w × h` grid for which `free(index)` holds; `None` when
    /// there are none.
    pub fn of(w: usize, h: usize, free: impl Fn(usize) -> bool) -> Option<Self> {
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for row in 0..h {
            let base = row * w;
            let Some(first) = (0..w).find(|&c| free(base + c)) else {
                continue;
            };
            let last = (first..w).rev().find(|&c| free(base + c)).unwrap_or(first);
            c0 = c0.min(first);
            c1 = c1.max(last);
            r0 = r0.min(row);
            r1 = r1.max(row);
        }
        (c0 != usize::MAX).then(|| Self {
            col0: c0 as i64 - 1,
            row0: r0 as i64 - 1,
            width: c1 - c0 + 3,
            height: r1 - r0 + 3,
        })
    }

    /// Grid (column, row) of the window's first cell.
    pub fn offset(&self) -> (i64, i64) {
        (self.col0, self.row0)
    }

    /// `f(col, row)` in grid coordinates for every window cell, in raster order.
    pub fn cells<T>(&self, f: impl Fn(i64, i64) -> T) -> Vec<T> {
        let mut out = Vec::with_capacity(self.width * self.height);
        for r in 0..self.height as i64 {
            for c in 0..self.width as i64 {
                out.push(f(self.col0 + c, self.row0 + r));
            }
        }
        out
    }

    /// Writes the window's `labels` into the `grid_w`-wide `grid` it came from; the ring holds no
    /// label and is skipped, and the rest of the grid is left as it is.
    pub fn scatter<T: Copy>(&self, labels: &[T], grid_w: usize, grid: &mut [T]) {
        let (iw, ih) = (self.width - 2, self.height - 2);
        let (c0, r0) = ((self.col0 + 1) as usize, (self.row0 + 1) as usize);
        for r in 0..ih {
            grid[(r0 + r) * grid_w + c0..][..iw]
                .copy_from_slice(&labels[(r + 1) * self.width + 1..][..iw]);
        }
    }
}

/// Rooms of a window's free space: labels 1..=count per window cell (0 = none), in raster order.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeSegmentation {
    pub labels: Vec<u32>,
    pub count: usize,
    /// The doorway width whose cores seeded the rooms (m).
    pub door_width_m: f64,
}

/// Steps 1–4 of the module doc over a `w × h` free mask whose outer ring is not free (a
/// [`FreeWindow`]).
pub fn segment_free(
    free: &[bool],
    w: usize,
    h: usize,
    resolution_m: f64,
    cfg: &SegmentConfig,
) -> FreeSegmentation {
    let cell_m2 = resolution_m * resolution_m;
    let sq_dist = squared_distance_to_walls(free, w, h);
    let min_core_cells = (MIN_CORE_AREA_M2 / cell_m2).ceil() as usize;
    let widths = door_widths(cfg);
    let thresholds: Vec<f64> = widths
        .iter()
        .map(|&d| {
            let radius_cells = d / 2.0 / resolution_m;
            radius_cells * radius_cells
        })
        .collect();
    let cores = core_counts(&sq_dist, w, &thresholds, min_core_cells);
    // The most cores; the narrowest width on ties.
    let Some(best) = (0..cores.len()).reduce(|b, k| if cores[k] > cores[b] { k } else { b }) else {
        return FreeSegmentation {
            labels: vec![0; w * h],
            count: 0,
            door_width_m: 0.0,
        };
    };
    let core: Vec<bool> = sq_dist
        .iter()
        .map(|&d| f64::from(d) > thresholds[best])
        .collect();
    let (mut labels, sizes) = label_regions(&core, w);
    // Cores too small are clutter; the rest keep their raster order.
    let mut renumber = vec![0u32; sizes.len()];
    let mut core_count = 0;
    for (l, &s) in sizes.iter().enumerate().skip(1) {
        if s as usize >= min_core_cells {
            core_count += 1;
            renumber[l] = core_count;
        }
    }
    for l in labels.iter_mut() {
        *l = renumber[*l as usize];
    }

    grow_labels(&mut labels, free, w);

    // Free areas no core reached (narrow corridors, alcoves) become rooms of their own.
    let unreached: Vec<bool> = free
        .iter()
        .zip(&labels)
        .map(|(&f, &l)| f && l == 0)
        .collect();
    let (extra, _) = label_regions(&unreached, w);
    for (l, e) in labels.iter_mut().zip(&extra) {
        if *e != 0 {
            *l = core_count + e;
        }
    }

    merge_small_rooms(&mut labels, w, h, cfg.min_room_area_m2 / cell_m2);
    let count = relabel_compact(&mut labels);
    FreeSegmentation {
        labels,
        count,
        door_width_m: widths[best],
    }
}

/// For each threshold (ascending), how many 4-connected components of at least `min_cells` cells
/// the cells with a squared distance above it form. One sweep serves every doorway width: cells
/// join band by band from the farthest inwards and merge with their neighbours by union–find (the
/// component tree of the distance map), the count of large components kept up to date as they
/// merge, instead of one labelling pass over the grid per width. `sq_dist` is a window's (no free
/// cell on the outer ring).
fn core_counts(sq_dist: &[u32], w: usize, thresholds: &[f64], min_cells: usize) -> Vec<usize> {
    let n = thresholds.len();
    // A cell's band: how many thresholds its distance exceeds, i.e. how many widths' cores hold it.
    // Squared distances are whole numbers of cells², so a table over them answers in one lookup.
    let top = sq_dist.iter().copied().max().unwrap_or(0) as usize;
    let table: Vec<u16> = (0..=top)
        .map(|d| thresholds.partition_point(|&t| d as f64 > t) as u16)
        .collect();
    let band = |d: u32| usize::from(table[d as usize]);
    // Cells of band b (≥ 1) at order[first[b]..first[b + 1]], raster order within a band.
    let mut first = vec![0usize; n + 2];
    for &d in sq_dist {
        let b = band(d);
        if b > 0 {
            first[b + 1] += 1;
        }
    }
    for b in 1..first.len() {
        first[b] += first[b - 1];
    }
    let mut next = first.clone();
    let mut order = vec![0u32; first[n + 1]];
    for (i, &d) in sq_dist.iter().enumerate() {
        let b = band(d);
        if b > 0 {
            order[next[b]] = i as u32;
            next[b] += 1;
        }
    }

    const OUT: u32 = u32::MAX;
    let mut parent = vec![OUT; sq_dist.len()];
    let mut size = vec![0u32; sq_dist.len()];
    let large = |s: u32| usize::from(s as usize >= min_cells);
    let mut count = 0usize;
    let mut counts = vec![0usize; n];
    for b in (1..=n).rev() {
        for &i in &order[first[b]..first[b + 1]] {
            parent[i as usize] = i;
            size[i as usize] = 1;
            count += large(1);
            let i = i as usize;
            for j in [i + 1, i - 1, i + w, i - w] {
                if parent[j] == OUT {
                    continue;
                }
                let (a, c) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
                if a == c {
                    continue;
                }
                let (sa, sc) = (size[a as usize], size[c as usize]);
                let (root, child) = if sa >= sc { (a, c) } else { (c, a) };
                parent[child as usize] = root;
                size[root as usize] = sa + sc;
                count = count + large(sa + sc) - large(sa) - large(sc);
            }
        }
        counts[b - 1] = count;
    }
    counts
}

/// The root of `x` in a union–find forest, halving the path on the way.
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[parent[x as usize] as usize];
        parent[x as usize] = p;
        x = p;
    }
    x
}

/// Labels the 4-connected regions of `mask` 1..=count in raster order of their first cell, and
/// returns each label's size (index 0 unused). The outer ring of the `w`-wide grid must be false
/// (a [`FreeWindow`]), so neighbours need no bounds checks.
fn label_regions(mask: &[bool], w: usize) -> (Vec<u32>, Vec<u32>) {
    let mut labels = vec![0u32; mask.len()];
    let mut sizes = vec![0u32];
    let mut stack: Vec<u32> = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || labels[start] != 0 {
            continue;
        }
        let l = sizes.len() as u32;
        let mut size = 0;
        labels[start] = l;
        stack.push(start as u32);
        while let Some(i) = stack.pop() {
            size += 1;
            let i = i as usize;
            for j in [i + 1, i - 1, i + w, i - w] {
                if mask[j] && labels[j] == 0 {
                    labels[j] = l;
                    stack.push(j as u32);
                }
            }
        }
        sizes.push(size);
    }
    (labels, sizes)
}

/// The doorway widths to try, narrowest first; at least the minimum.
fn door_widths(cfg: &SegmentConfig) -> Vec<f64> {
    let lo = cfg.door_width_min_m.max(0.0);
    let step = cfg.door_width_step_m.max(0.01);
    let steps = ((cfg.door_width_max_m - lo) / step + 1e-9).floor().max(0.0) as usize;
    (0..=steps).map(|i| lo + i as f64 * step).collect()
}

/// The size and width of one room of a label grid: enough to tell a corridor from a room.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RoomShape {
    /// Floor area (m²).
    pub area_m2: f64,
    /// Mean distance of the room's cells to its walls (m).
    pub mean_clearance_m: f64,
    /// The distance to its walls that 99 % of the room's cells are within (m): high when some
    /// part of it is a room's width across, however narrow the rest.
    pub p99_clearance_m: f64,
}

impl RoomShape {
    /// The room's typical width (m): four times its mean clearance, since across a strip of width
    /// W the distance to the nearer wall runs evenly from 0 to W/2. Unlike the widest inscribed
    /// disc, it is not thrown by a hall where corridors meet.
    pub fn width_m(&self) -> f64 {
        4.0 * self.mean_clearance_m
    }

    /// Floor area over the square of the width: about length over width for a corridor, near 2
    /// for a square room.
    pub fn elongation(&self) -> f64 {
        self.area_m2 / self.width_m().powi(2).max(1e-9)
    }

    /// Whether the room is a corridor: at most [`CORRIDOR_MAX_WIDTH_M`] wide, at least
    /// [`CORRIDOR_MIN_ELONGATION`] times as long as wide, and nowhere more than
    /// [`CORRIDOR_MAX_SPAN_M`] across (twice the 99th percentile of clearance; a strip's is
    /// 0.99 W): a room the segmentation has not yet closed off from its corridor leaves the
    /// region long and, on average, narrow, but not narrow throughout.
    pub fn is_corridor(&self) -> bool {
        self.width_m() <= CORRIDOR_MAX_WIDTH_M
            && self.elongation() >= CORRIDOR_MIN_ELONGATION
            && 2.0 * self.p99_clearance_m <= CORRIDOR_MAX_SPAN_M
    }
}

/// Widest corridor (m).
pub const CORRIDOR_MAX_WIDTH_M: f64 = 3.5;
/// Least length-to-width ratio of a corridor.
pub const CORRIDOR_MIN_ELONGATION: f64 = 5.0;
/// Widest span of any part of a corridor (m): where corridors meet, a hall may be wider.
pub const CORRIDOR_MAX_SPAN_M: f64 = 4.0;

/// The [`RoomShape`] of every label of a `w × h` label grid (index = label; 0 = no room). A cell
/// beside another room counts as that room's wall, so a doorway does not widen either room;
/// unlabelled cells are walls unless `open` says they are not (space not seen yet, which may
/// widen the room).
pub fn room_shapes<L: Copy + Into<u32>>(
    labels: &[L],
    w: usize,
    h: usize,
    resolution_m: f64,
    open: impl Fn(usize) -> bool,
) -> Vec<RoomShape> {
    let lab = |i: usize| labels[i].into();
    let count = labels.iter().map(|&l| l.into()).max().unwrap_or(0) as usize;
    let free: Vec<bool> = (0..w * h)
        .map(|i| {
            let l = lab(i);
            if l == 0 {
                return open(i);
            }
            let (col, row) = (i % w, i / w);
            let same = |j: usize| {
                let m = lab(j);
                m == 0 || m == l
            };
            (col == 0 || same(i - 1))
                && (col + 1 == w || same(i + 1))
                && (row == 0 || same(i - w))
                && (row + 1 == h || same(i + w))
        })
        .collect();
    let sq = squared_distance_to_walls(&free, w, h);
    // Clearances in cells, per room.
    let mut clear: Vec<Vec<f32>> = vec![Vec::new(); count + 1];
    for (i, &d) in sq.iter().enumerate() {
        let l = lab(i) as usize;
        if l != 0 {
            // A cell's distance is to the nearest wall cell's centre; its edge is half a cell nearer.
            clear[l].push((f64::from(d).sqrt() - 0.5).max(0.0) as f32);
        }
    }
    let cell_m2 = resolution_m * resolution_m;
    clear
        .into_iter()
        .map(|mut c| {
            let n = c.len();
            let mean = c.iter().map(|&x| f64::from(x)).sum::<f64>() / n.max(1) as f64;
            let p99 = if n == 0 {
                0.0
            } else {
                let k = (n * 99 / 100).min(n - 1);
                f64::from(*c.select_nth_unstable_by(k, f32::total_cmp).1)
            };
            RoomShape {
                area_m2: n as f64 * cell_m2,
                mean_clearance_m: mean * resolution_m,
                p99_clearance_m: p99 * resolution_m,
            }
        })
        .collect()
}

/// Squared Euclidean distance (in cells²) of each cell to the nearest non-free cell or the border.
///
/// The first pass of the separable transform is a binary one (distance to the nearest wall in the
/// same column), done with two row-order scans that walk memory in order; only the second pass
/// needs the lower envelope of parabolas ([`edt_1d`]), one row at a time.
fn squared_distance_to_walls(free: &[bool], w: usize, h: usize) -> Vec<u32> {
    // Column distances (cells); the border counts as a wall one cell outside the plan.
    let mut g = vec![0u32; w * h];
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            if free[i] {
                g[i] = if row == 0 { 1 } else { g[i - w] + 1 };
            }
        }
    }
    for row in (0..h).rev() {
        for col in 0..w {
            let i = row * w + col;
            let below = if row + 1 == h { 1 } else { g[i + w] + 1 };
            if g[i] > below {
                g[i] = below;
            }
        }
    }
    // Rows, with a wall cell at both ends.
    let pw = w + 2;
    let (mut f, mut d) = (vec![0.0; pw], vec![0.0; pw]);
    let (mut v, mut z) = (vec![0usize; pw], vec![0.0; pw + 1]);
    // The column distances become the row pass's output in place: whole numbers of cells², exact
    // in f64 and in u32 for any plan that fits in memory.
    for row in 0..h {
        let g_row = &mut g[row * w..(row + 1) * w];
        for (fc, &gc) in f[1..=w].iter_mut().zip(g_row.iter()) {
            *fc = f64::from(gc) * f64::from(gc);
        }
        edt_1d(&f, &mut d, &mut v, &mut z);
        for (o, &dc) in g_row.iter_mut().zip(&d[1..=w]) {
            *o = dc as u32;
        }
    }
    g
}

/// The 1-D squared distance transform of sampled function `f` (Felzenszwalb & Huttenlocher 2012,
/// Algorithm 1): the lower envelope of parabolas rooted at each sample.
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
    }
    k = 0;
    for (q, out) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let dq = q as f64 - v[k] as f64;
        *out = dq * dq + f[v[k]];
    }
}

/// Labels connected regions of `mask` 1..=count in raster order (4- or 8-connected).
pub(crate) fn label_components(mask: &[bool], w: usize, h: usize, eight: bool) -> (Vec<u32>, u32) {
    let mut labels = vec![0u32; w * h];
    let mut count = 0;
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !mask[start] || labels[start] != 0 {
            continue;
        }
        count += 1;
        labels[start] = count;
        stack.push(start);
        while let Some(i) = stack.pop() {
            for j in neighbours(i, w, h, eight) {
                if mask[j] && labels[j] == 0 {
                    labels[j] = count;
                    stack.push(j);
                }
            }
        }
    }
    (labels, count)
}

/// Indices of the 4- or 8-neighbours of cell `i` inside a `w × h` grid.
pub(crate) fn neighbours(i: usize, w: usize, h: usize, eight: bool) -> impl Iterator<Item = usize> {
    const OFFSETS: [(i64, i64); 8] = [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (-1, 1),
        (1, -1),
        (-1, -1),
    ];
    let (col, row) = ((i % w) as i64, (i / w) as i64);
    let n = if eight { 8 } else { 4 };
    OFFSETS[..n].iter().filter_map(move |&(dc, dr)| {
        let (c, r) = (col + dc, row + dr);
        (c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h)
            .then(|| r as usize * w + c as usize)
    })
}

/// Grows non-zero labels over 4-connected free cells, nearest seed first (ties: raster order):
/// one breadth-first wavefront from every seed at once, neighbours in the order right, left,
/// down, up. The outer ring of the `w`-wide grid must not be free (a [`FreeWindow`]).
fn grow_labels(labels: &mut [u32], free: &[bool], w: usize) {
    let mut queue: Vec<u32> = Vec::with_capacity(free.iter().filter(|&&f| f).count());
    queue.extend(
        (0..labels.len())
            .filter(|&i| labels[i] != 0)
            .map(|i| i as u32),
    );
    let mut head = 0;
    while let Some(&i) = queue.get(head) {
        head += 1;
        let i = i as usize;
        let l = labels[i];
        for j in [i + 1, i - 1, i + w, i - w] {
            if free[j] && labels[j] == 0 {
                labels[j] = l;
                queue.push(j as u32);
            }
        }
    }
}

/// Merges rooms under `min_cells` into the neighbour with the longest shared border, smallest
/// first; drops those with no neighbour.
fn merge_small_rooms(labels: &mut [u32], w: usize, h: usize, min_cells: f64) {
    let count = labels.iter().copied().max().unwrap_or(0) as usize;
    let mut area = vec![0usize; count + 1];
    for &l in labels.iter() {
        area[l as usize] += 1;
    }
    let mut contact: Vec<BTreeMap<u32, usize>> = vec![BTreeMap::new(); count + 1];
    let mut touch = |a: u32, b: u32| {
        if a != b && a != 0 && b != 0 {
            *contact[a as usize].entry(b).or_default() += 1;
            *contact[b as usize].entry(a).or_default() += 1;
        }
    };
    // Row by row over slices: the pairs that differ are few (doorways), the scan is the cost.
    for row in 0..h {
        let cur = &labels[row * w..(row + 1) * w];
        for pair in cur.windows(2) {
            if pair[0] != pair[1] {
                touch(pair[0], pair[1]);
            }
        }
        if row + 1 < h {
            let next = &labels[(row + 1) * w..(row + 2) * w];
            for (&a, &b) in cur.iter().zip(next) {
                if a != b {
                    touch(a, b);
                }
            }
        }
    }
    // Where each label ends up: itself, another label, or 0 (dropped).
    let mut target: Vec<u32> = (0..=count as u32).collect();
    let mut queue: BTreeSet<(usize, u32)> = (1..=count as u32)
        .filter(|&l| (area[l as usize] as f64) < min_cells)
        .map(|l| (area[l as usize], l))
        .collect();
    while let Some((_, a)) = queue.pop_first() {
        let neighbours = std::mem::take(&mut contact[a as usize]);
        let best = neighbours
            .iter()
            .max_by_key(|&(&l, &n)| (n, std::cmp::Reverse(l)))
            .map(|(&l, _)| l);
        let Some(b) = best else {
            target[a as usize] = 0;
            continue;
        };
        target[a as usize] = b;
        let b_small = queue.remove(&(area[b as usize], b));
        area[b as usize] += area[a as usize];
        for (&c, &n) in &neighbours {
            let of_c = &mut contact[c as usize];
            of_c.remove(&a);
            if c != b {
                *of_c.entry(b).or_default() += n;
                *contact[b as usize].entry(c).or_default() += n;
            }
        }
        contact[b as usize].remove(&a);
        if b_small && (area[b as usize] as f64) < min_cells {
            queue.insert((area[b as usize], b));
        }
    }
    for l in labels.iter_mut() {
        let mut t = *l;
        while t != 0 && target[t as usize] != t {
            t = target[t as usize];
        }
        *l = t;
    }
}

/// Renumbers the labels present 1..=count in raster order; returns count.
pub(crate) fn relabel_compact(labels: &mut [u32]) -> usize {
    let max = labels.iter().copied().max().unwrap_or(0) as usize;
    let mut map = vec![0u32; max + 1];
    let mut count = 0;
    for l in labels.iter_mut() {
        if *l == 0 {
            continue;
        }
        if map[*l as usize] == 0 {
            count += 1;
            map[*l as usize] = count;
        }
        *l = map[*l as usize];
    }
    count as usize
}

/// A door through cells `(col, row)`: centred on their mean, as wide as their extent along their
/// principal axis.
pub(crate) fn door_from_cells(plan: &FloorPlan, cells: &[(i64, i64)], rooms: (u16, u16)) -> Door {
    let n = cells.len().max(1) as f64;
    let (mc, mr) = cells.iter().fold((0.0, 0.0), |(a, b), &(c, r)| {
        (a + c as f64 / n, b + r as f64 / n)
    });
    let (mut scc, mut srr, mut scr) = (0.0, 0.0, 0.0);
    for &(c, r) in cells {
        let (dc, dr) = (c as f64 - mc, r as f64 - mr);
        scc += dc * dc;
        srr += dr * dr;
        scr += dc * dr;
    }
    // Major eigenvector of the 2×2 covariance.
    let angle = 0.5 * (2.0 * scr).atan2(scc - srr);
    let (ax, ay) = (angle.cos(), angle.sin());
    let (lo, hi) = cells
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &(c, r)| {
            let p = (c as f64 - mc) * ax + (r as f64 - mr) * ay;
            (lo.min(p), hi.max(p))
        });
    let extent_cells = if cells.is_empty() { 0.0 } else { hi - lo + 1.0 };
    Door {
        x_m: plan.origin_x_m + (mc + 0.5) * plan.resolution_m,
        y_m: plan.origin_y_m + (mr + 0.5) * plan.resolution_m,
        width_m: extent_cells * plan.resolution_m,
        rooms,
    }
}

/// One door per 8-connected stretch of cells where two rooms touch (4-neighbours, distinct labels),
/// over the `labels` of a `w × h` window whose first cell is plan cell `offset` (column, row).
pub(crate) fn doors_between_rooms(
    plan: &FloorPlan,
    labels: &[u32],
    w: usize,
    h: usize,
    offset: (i64, i64),
) -> Vec<Door> {
    let mut border: Vec<((u16, u16), usize)> = Vec::new();
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let a = labels[i] as u16;
            if a == 0 {
                continue;
            }
            let right = (col + 1 < w).then_some(i + 1);
            let up = (row + 1 < h).then_some(i + w);
            for j in [right, up].into_iter().flatten() {
                let b = labels[j] as u16;
                if b != 0 && b != a {
                    let pair = (a.min(b), a.max(b));
                    border.push((pair, i));
                    border.push((pair, j));
                }
            }
        }
    }
    border.sort_unstable();
    border.dedup();
    let mut doors = Vec::new();
    for group in border.chunk_by(|x, y| x.0 == y.0) {
        let pair = group[0].0;
        let mut left: HashSet<usize> = group.iter().map(|&(_, i)| i).collect();
        // Seeds in sorted order keep the door order deterministic.
        for &(_, seed) in group {
            if !left.remove(&seed) {
                continue;
            }
            let mut cluster = vec![seed];
            let mut k = 0;
            while k < cluster.len() {
                for j in neighbours(cluster[k], w, h, true) {
                    if left.remove(&j) {
                        cluster.push(j);
                    }
                }
                k += 1;
            }
            let cells: Vec<(i64, i64)> = cluster
                .iter()
                .map(|&i| ((i % w) as i64 + offset.0, (i / w) as i64 + offset.1))
                .collect();
            doors.push(door_from_cells(plan, &cells, pair));
        }
    }
    doors
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 m × 20 m corridor (label 1) with a 5 m × 5 m room (label 2) off its middle, walls
    /// (label 0) around both, at 0.1 m cells.
    fn corridor_and_room() -> (usize, usize, Vec<u16>) {
        let (w, h) = (220, 90);
        let mut labels = vec![0u16; w * h];
        for row in 10..30 {
            for col in 10..210 {
                labels[row * w + col] = 1;
            }
        }
        for row in 31..81 {
            for col in 85..135 {
                labels[row * w + col] = 2;
            }
        }
        // The doorway: 1 m of the wall row between them is the room's.
        for col in 105..115 {
            labels[30 * w + col] = 2;
        }
        (w, h, labels)
    }

    #[test]
    fn a_corridor_is_narrow_and_long_and_a_room_is_neither() {
        let (w, h, labels) = corridor_and_room();
        let shapes = room_shapes(&labels, w, h, 0.1, |_| false);
        assert_eq!(shapes.len(), 3);
        let (hall, room) = (shapes[1], shapes[2]);
        assert!((hall.area_m2 - 40.0).abs() < 1e-6, "{hall:?}");
        assert!((hall.width_m() - 2.0).abs() < 0.15, "{hall:?}");
        assert!(hall.elongation() > 8.0 && hall.is_corridor(), "{hall:?}");
        // The doorway does not widen the corridor, and the room's width is about 2/3 of its side.
        assert!((room.width_m() - 10.0 / 3.0).abs() < 0.3, "{room:?}");
        assert!(room.elongation() < 3.0 && !room.is_corridor(), "{room:?}");
    }

    #[test]
    fn a_corridor_with_a_room_not_yet_closed_off_is_no_corridor() {
        // The corridor and the room of `corridor_and_room` as one region: long and, on average,
        // narrow (2.5 m, 10:1), but a part of it is 5 m across.
        let (w, h, mut labels) = corridor_and_room();
        for l in labels.iter_mut() {
            if *l == 2 {
                *l = 1;
            }
        }
        let s = room_shapes(&labels, w, h, 0.1, |_| false)[1];
        assert!(s.width_m() < 3.5 && s.elongation() > 5.0, "{s:?}");
        assert!(2.0 * s.p99_clearance_m > 4.0 && !s.is_corridor(), "{s:?}");
    }

    #[test]
    fn a_strip_seen_of_a_large_hall_is_no_corridor_while_the_rest_is_unseen() {
        // A 2 m × 12 m strip (label 1) along the wall of a 12 m × 12 m hall; the hall's other
        // 10 m are not seen yet. Taken for walls, the unseen part makes the strip a corridor.
        let (w, h) = (140, 140);
        let mut labels = vec![0u16; w * h];
        for row in 10..30 {
            for col in 10..130 {
                labels[row * w + col] = 1;
            }
        }
        let unseen = |i: usize| (10..130).contains(&(i % w)) && (30..130).contains(&(i / w));
        let walled = room_shapes(&labels, w, h, 0.1, |_| false)[1];
        assert!(walled.is_corridor(), "{walled:?}");
        let open = room_shapes(&labels, w, h, 0.1, unseen)[1];
        assert!(open.width_m() > 3.5 && !open.is_corridor(), "{open:?}");
        assert_eq!(open.area_m2, walled.area_m2);
    }

    #[test]
    fn the_distance_transform_is_euclidean() {
        // A 7 × 5 free block: the border counts as a wall one cell outside.
        let free = vec![true; 35];
        let d = squared_distance_to_walls(&free, 7, 5);
        assert_eq!(d[0], 1);
        assert_eq!(d[2 * 7 + 3], 9);
        let mut free = vec![true; 25];
        free[12] = false;
        let d = squared_distance_to_walls(&free, 5, 5);
        assert_eq!(d[12], 0);
        assert_eq!(d[13], 1);
        assert_eq!(d[18], 2);
    }

    #[test]
    fn the_default_sweep_tries_every_tenth_of_a_metre_from_0_8_to_2_0() {
        let widths = door_widths(&SegmentConfig::default());
        assert_eq!(widths.len(), 13);
        assert!((widths[12] - 2.0).abs() < 1e-9);
    }

    #[test]
    fn components_follow_the_chosen_connectivity() {
        // Two cells touching only diagonally.
        let mask = [true, false, false, true];
        assert_eq!(label_components(&mask, 2, 2, false).1, 2);
        assert_eq!(label_components(&mask, 2, 2, true).1, 1);
    }

    /// A plan of four rooms of different sizes joined by doorways of 0.8 to 1.6 m, so the core
    /// count changes across the tried widths.
    fn four_rooms() -> FloorPlan {
        let mut plan = FloorPlan::new(120, 90, 0.05, Cell::Occupied);
        for r in 2..88 {
            for c in 2..118 {
                let wall = (c == 60 && !(20..36).contains(&r))
                    || (r == 40 && c < 60 && !(10..26).contains(&c))
                    || (r == 50 && c > 60 && !(80..88).contains(&c));
                if !wall {
                    plan.cells[r * 120 + c] = Cell::Free;
                }
            }
        }
        plan
    }

    #[test]
    fn one_sweep_counts_the_cores_of_every_width() {
        let plan = four_rooms();
        let win = FreeWindow::of(plan.width, plan.height, |i| plan.cells[i] == Cell::Free).unwrap();
        let free = win.cells(|c, r| plan.get(c, r) == Cell::Free);
        let sq = squared_distance_to_walls(&free, win.width, win.height);
        let thresholds: Vec<f64> = (0..30).map(|k| k as f64 * 4.0).collect();
        let min_cells = 20;
        let swept = core_counts(&sq, win.width, &thresholds, min_cells);
        let per_width: Vec<usize> = thresholds
            .iter()
            .map(|&t| {
                let core: Vec<bool> = sq.iter().map(|&d| f64::from(d) > t).collect();
                let (labels, n) = label_components(&core, win.width, win.height, false);
                let mut size = vec![0usize; n as usize + 1];
                for &l in &labels {
                    size[l as usize] += 1;
                }
                size[1..].iter().filter(|&&s| s >= min_cells).count()
            })
            .collect();
        assert_eq!(swept, per_width);
        assert!(swept.iter().any(|&n| n != swept[0]), "{swept:?}");
    }

    #[test]
    fn walls_and_unknown_around_the_free_space_change_nothing() {
        let plan = four_rooms();
        let inner = segment_rooms(&plan, &SegmentConfig::default());
        assert!(inner.rooms.count >= 3, "{}", inner.rooms.count);
        // The same building in the middle of a larger map, walls left and above, unknown below.
        let (w, h, dc, dr) = (300, 250, 70, 40);
        let mut big = FloorPlan::new(w, h, 0.05, Cell::Unknown);
        for r in 0..h {
            for c in 0..w {
                if r < dr || c < dc {
                    big.cells[r * w + c] = Cell::Occupied;
                }
            }
        }
        for r in 0..plan.height {
            for c in 0..plan.width {
                big.cells[(r + dr) * w + c + dc] = plan.cells[r * plan.width + c];
            }
        }
        let outer = segment_rooms(&big, &SegmentConfig::default());
        assert_eq!(outer.rooms.count, inner.rooms.count);
        for r in 0..h {
            for c in 0..w {
                let inside =
                    (dr..dr + plan.height).contains(&r) && (dc..dc + plan.width).contains(&c);
                let expected = if inside {
                    inner.rooms.labels[(r - dr) * plan.width + c - dc]
                } else {
                    0
                };
                assert_eq!(big_label(&outer, c, r), expected, "({c}, {r})");
            }
        }
        assert_eq!(outer.doors.len(), inner.doors.len());
        for (a, b) in outer.doors.iter().zip(&inner.doors) {
            assert_eq!(a.rooms, b.rooms);
            assert!((a.x_m - b.x_m - dc as f64 * 0.05).abs() < 1e-9);
            assert!((a.y_m - b.y_m - dr as f64 * 0.05).abs() < 1e-9);
        }
        // Free space up to the plan's edge: the edge is a wall.
        let mut open = FloorPlan::new(40, 30, 0.05, Cell::Free);
        open.cells[15 * 40 + 20] = Cell::Occupied;
        let p = segment_rooms(&open, &SegmentConfig::default());
        assert_eq!(p.rooms.count, 1);
        assert!(
            p.rooms
                .labels
                .iter()
                .enumerate()
                .all(|(i, &l)| (l == 0) == (i == 15 * 40 + 20))
        );
    }

    fn big_label(p: &PlanWithRooms, c: usize, r: usize) -> u16 {
        p.rooms.labels[r * p.rooms.width + c]
    }

    #[test]
    fn a_small_room_merges_into_its_longest_neighbour() {
        // Labels 1 | 2 | 3 in a 6 × 2 strip; 2 is small and borders 1 over 2 cells, 3 over 2 cells.
        let mut labels = vec![1, 1, 2, 3, 3, 3, 1, 1, 2, 3, 3, 3];
        merge_small_rooms(&mut labels, 6, 2, 3.0);
        assert!(labels.iter().all(|&l| l == 1 || l == 3));
        assert_eq!(labels[2], 1, "ties go to the lower label");
    }

    #[test]
    fn a_straight_door_is_as_wide_as_its_cells() {
        let plan = FloorPlan::new(20, 20, 0.1, Cell::Free);
        let cells: Vec<(i64, i64)> = (5..14).map(|r| (10, r)).collect();
        let d = door_from_cells(&plan, &cells, (1, 2));
        assert!((d.width_m - 0.9).abs() < 1e-9, "{}", d.width_m);
        assert!((d.x_m - 1.05).abs() < 1e-9 && (d.y_m - 0.95).abs() < 1e-9);
    }
}
