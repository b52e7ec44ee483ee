//! Rooms for plans that come without them (ROS maps, IPA maps lacking ground truth).
//!
//! Distance-transform segmentation after Bormann et al. (ICRA 2016, §III-B):
//! 1. the exact Euclidean distance of every free cell to the nearest non-free cell (Felzenszwalb &
//!    Huttenlocher's separable transform; the plan's border counts as a wall);
//! 2. for each candidate doorway width `d` in [`SegmentConfig`]'s range, free cells farther than
//!    `d/2` from any wall are room *cores*: a doorway narrower than `d` has none, so cores stop short
//!    of it on both sides. The width giving the most cores of at least [`MIN_CORE_AREA_M2`] wins
//!    (the narrowest on ties), which adapts to buildings with wide doors;
//! 3. 4-connected cores seed rooms, which grow back over all free space they reach (multi-source
//!    breadth-first search, so each cell joins the core fewest steps away); free areas no core
//!    reaches become rooms of their own;
//! 4. rooms smaller than [`SegmentConfig::min_room_area_m2`] merge into the neighbour they share
//!    the longest border with (isolated ones are dropped);
//! 5. where two rooms meet, each connected stretch of border is a [`Door`].
//!
//! Every free cell a room reaches carries its label, doorway cells included. Deterministic: the
//! same plan and config always give the same labels, in raster order from row 0.

use std::collections::{BTreeMap, BTreeSet, HashSet, VecDeque};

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
pub fn segment_rooms(plan: &FloorPlan, cfg: &SegmentConfig) -> PlanWithRooms {
    let (w, h) = (plan.width, plan.height);
    let free: Vec<bool> = plan.cells.iter().map(|c| *c == Cell::Free).collect();
    let cell_m2 = plan.resolution_m * plan.resolution_m;

    let sq_dist = squared_distance_to_walls(&free, w, h);
    let min_core_cells = (MIN_CORE_AREA_M2 / cell_m2).ceil() as usize;
    let mut best: Option<(usize, f64, Vec<u32>)> = None;
    for door_width_m in door_widths(cfg) {
        let radius_cells = door_width_m / 2.0 / plan.resolution_m;
        let core_sq = radius_cells * radius_cells;
        let core: Vec<bool> = sq_dist.iter().map(|&d| d > core_sq).collect();
        let (mut labels, count) = label_components(&core, w, h, false);
        let mut size = vec![0usize; count as usize + 1];
        for &l in &labels {
            size[l as usize] += 1;
        }
        for l in labels.iter_mut() {
            if size[*l as usize] < min_core_cells {
                *l = 0;
            }
        }
        let rooms = size[1..].iter().filter(|&&s| s >= min_core_cells).count();
        if best.as_ref().is_none_or(|(n, _, _)| rooms > *n) {
            best = Some((rooms, door_width_m, labels));
        }
    }
    let (_, door_width_m, mut labels) = best.unwrap_or_else(|| (0, 0.0, vec![0; w * h]));
    let core_count = relabel_compact(&mut labels) as u32;

    grow_labels(&mut labels, &free, w, h);

    // Free areas no core reached (narrow corridors, alcoves) become rooms of their own.
    let unreached: Vec<bool> = free
        .iter()
        .zip(&labels)
        .map(|(&f, &l)| f && l == 0)
        .collect();
    let (extra, _) = label_components(&unreached, w, h, false);
    for (l, e) in labels.iter_mut().zip(&extra) {
        if *e != 0 {
            *l = core_count + e;
        }
    }

    merge_small_rooms(&mut labels, w, h, cfg.min_room_area_m2 / cell_m2);
    let count = relabel_compact(&mut labels);

    let rooms = RoomMap {
        width: w,
        height: h,
        labels: labels.iter().map(|&l| l as u16).collect(),
        count: count as u16,
    };
    let doors = doors_between_rooms(plan, &rooms);
    tracing::debug!(
        rooms = count,
        doors = doors.len(),
        door_width_m,
        "segmented plan"
    );
    PlanWithRooms {
        plan: plan.clone(),
        rooms,
        doors,
        room_kinds: vec![None; count],
    }
}

/// The doorway widths to try, narrowest first; at least the minimum.
fn door_widths(cfg: &SegmentConfig) -> Vec<f64> {
    let lo = cfg.door_width_min_m.max(0.0);
    let step = cfg.door_width_step_m.max(0.01);
    let steps = ((cfg.door_width_max_m - lo) / step + 1e-9).floor().max(0.0) as usize;
    (0..=steps).map(|i| lo + i as f64 * step).collect()
}

/// Squared Euclidean distance (in cells²) of each cell to the nearest non-free cell or the border.
fn squared_distance_to_walls(free: &[bool], w: usize, h: usize) -> Vec<f64> {
    // One cell of wall around the plan, so the border counts as a wall.
    let (pw, ph) = (w + 2, h + 2);
    const INF: f64 = 1e18;
    let mut grid = vec![0.0; pw * ph];
    for row in 0..h {
        for col in 0..w {
            if free[row * w + col] {
                grid[(row + 1) * pw + col + 1] = INF;
            }
        }
    }
    let n = pw.max(ph);
    let (mut f, mut d) = (vec![0.0; n], vec![0.0; n]);
    let (mut v, mut z) = (vec![0usize; n], vec![0.0; n + 1]);
    for col in 0..pw {
        for row in 0..ph {
            f[row] = grid[row * pw + col];
        }
        edt_1d(&f[..ph], &mut d[..ph], &mut v, &mut z);
        for row in 0..ph {
            grid[row * pw + col] = d[row];
        }
    }
    for row in 0..ph {
        f[..pw].copy_from_slice(&grid[row * pw..(row + 1) * pw]);
        edt_1d(&f[..pw], &mut d[..pw], &mut v, &mut z);
        grid[row * pw..(row + 1) * pw].copy_from_slice(&d[..pw]);
    }
    let mut out = Vec::with_capacity(w * h);
    for row in 0..h {
        out.extend_from_slice(&grid[(row + 1) * pw + 1..(row + 1) * pw + 1 + w]);
    }
    out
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

/// Grows non-zero labels over 4-connected free cells, nearest seed first (ties: raster order).
fn grow_labels(labels: &mut [u32], free: &[bool], w: usize, h: usize) {
    let mut queue: VecDeque<usize> = (0..w * h).filter(|&i| labels[i] != 0).collect();
    while let Some(i) = queue.pop_front() {
        let l = labels[i];
        for j in neighbours(i, w, h, false) {
            if free[j] && labels[j] == 0 {
                labels[j] = l;
                queue.push_back(j);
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
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let a = labels[i];
            if a == 0 {
                continue;
            }
            let right = (col + 1 < w).then(|| labels[i + 1]);
            let up = (row + 1 < h).then(|| labels[i + w]);
            for b in [right, up].into_iter().flatten() {
                if b != 0 && b != a {
                    *contact[a as usize].entry(b).or_default() += 1;
                    *contact[b as usize].entry(a).or_default() += 1;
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

/// One door per 8-connected stretch of cells where two rooms touch (4-neighbours, distinct labels).
pub(crate) fn doors_between_rooms(plan: &FloorPlan, rooms: &RoomMap) -> Vec<Door> {
    let (w, h) = (rooms.width, rooms.height);
    let mut border: Vec<((u16, u16), usize)> = Vec::new();
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let a = rooms.labels[i];
            if a == 0 {
                continue;
            }
            let right = (col + 1 < w).then_some(i + 1);
            let up = (row + 1 < h).then_some(i + w);
            for j in [right, up].into_iter().flatten() {
                let b = rooms.labels[j];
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
                .map(|&i| ((i % w) as i64, (i / w) as i64))
                .collect();
            doors.push(door_from_cells(plan, &cells, pair));
        }
    }
    doors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_transform_is_euclidean() {
        // A 7 × 5 free block: the border counts as a wall one cell outside.
        let free = vec![true; 35];
        let d = squared_distance_to_walls(&free, 7, 5);
        assert_eq!(d[0], 1.0);
        assert_eq!(d[2 * 7 + 3], 9.0);
        let mut free = vec![true; 25];
        free[12] = false;
        let d = squared_distance_to_walls(&free, 5, 5);
        assert_eq!(d[12], 0.0);
        assert_eq!(d[13], 1.0);
        assert_eq!(d[18], 2.0);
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
