//! Room segmentation of a 2D occupancy grid (STRIVE app. A.2, SysNav §4.2.1): walls are dilated
//! step by step until the free space falls apart into components; components large enough are
//! rooms, and the remaining free cells join the nearest room (watershed-like growth).
//!
//! Three steps: small compact obstacle blobs become free space (furniture is no wall); doorways are
//! closed from the ends of walls straight on to the next wall ([`close_doorways`]), as a person
//! draws them on a plan; then the simulator's free-space segmentation
//! ([`seeker_sim::world::segment::segment_free`]) runs, where dilating walls by r is thresholding
//! the distance transform at r, so one Euclidean distance transform serves every dilation step.
//! The closing lines go back to the rooms on either side at the end. One config serves the live
//! graph and the benchmark.
//!
//! Only the window around the free cells ([`FreeWindow`]) is copied out and segmented: a full map
//! is mostly walls and unknown space around the building, and nothing outside the window can
//! change a label (see [`segment_plan`]); wall directions at the window's edge are judged from the
//! window's cells, which only cuts off walls behind the outermost ones.

use seeker_sim::world::segment::{FreeWindow, SegmentConfig, segment_free};
use seeker_sim::world::{Cell, FloorPlan};

use crate::walls::Evidence;

/// The segmentation parameters: one set for the live graph and the benchmark.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoomSegConfig {
    /// Narrowest doorway width tried (m).
    pub door_width_min_m: f64,
    /// Widest doorway width tried (m).
    pub door_width_max_m: f64,
    /// Step between tried widths (m).
    pub door_width_step_m: f64,
    /// Rooms smaller than this merge into a neighbour (m²).
    pub min_room_area_m2: f64,
    /// Obstacle blobs (8-connected) up to this area are clutter (furniture, pillars), not walls:
    /// they neither narrow doorways nor split rooms, and they belong to the room around them (m²).
    pub clutter_max_area_m2: f64,
    /// ... and whose bounding box is at most this long: longer blobs are wall pieces (m).
    pub clutter_max_length_m: f64,
    /// A wall's direction at one of its cells comes from the wall cells within this radius (m):
    /// long enough to tell a wall from its end, short enough to see the end of a door jamb.
    pub wall_end_window_m: f64,
    /// An opening from the end of a wall straight on to the next wall at least this wide ...
    pub doorway_min_m: f64,
    /// ... and at most this wide is closed while rooms are found (m; 0 closes none). See
    /// [`close_doorways`].
    pub doorway_max_m: f64,
}

impl Default for RoomSegConfig {
    fn default() -> Self {
        let s = SegmentConfig::default();
        // Fixed for every map (benchmark and live graph): 0.7 m admits the narrow doors of the
        // IPA lab maps; the clutter bounds cover furniture of the furnished maps.
        Self {
            door_width_min_m: 0.7,
            door_width_max_m: s.door_width_max_m,
            door_width_step_m: s.door_width_step_m,
            min_room_area_m2: s.min_room_area_m2,
            clutter_max_area_m2: 1.0,
            clutter_max_length_m: 2.0,
            wall_end_window_m: 0.6,
            doorway_min_m: 0.5,
            doorway_max_m: 2.0,
        }
    }
}

impl RoomSegConfig {
    /// The wall-dilation parameters.
    pub fn segment(&self) -> SegmentConfig {
        SegmentConfig {
            door_width_min_m: self.door_width_min_m,
            door_width_max_m: self.door_width_max_m,
            door_width_step_m: self.door_width_step_m,
            min_room_area_m2: self.min_room_area_m2,
        }
    }
}

/// A free-standing obstacle blob is furniture when at least this fraction of its boundary cells
/// (those beside free space) were seen low in 3D: a low camera sees only the sides of furniture
/// taller than itself, never the cells inside.
const LOW_BOUNDARY_FRACTION: f64 = 0.5;

/// Turns obstacle blobs (8-connected) into free space when they are clutter: at most `max_cells`
/// and `max_len_cells` long, or, with 3D evidence (`seen`, one per cell, empty for none), mostly
/// seen low around their boundary and holding no cell seen to be wall. A blob touching unknown
/// space stays; of the blobs that stay, the cells seen low become free one by one.
fn remove_clutter(plan: &mut FloorPlan, max_cells: usize, max_len_cells: usize, seen: &[Evidence]) {
    if max_cells == 0 && seen.is_empty() {
        return;
    }
    let (w, h) = (plan.width, plan.height);
    let mut visited = vec![false; w * h];
    let mut stack = Vec::new();
    let mut blob = Vec::new();
    for start in 0..w * h {
        if visited[start] || plan.cells[start] != Cell::Occupied {
            continue;
        }
        visited[start] = true;
        stack.push(start);
        blob.clear();
        while let Some(i) = stack.pop() {
            blob.push(i);
            let (c, r) = (i % w, i / w);
            for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                    let j = rr * w + cc;
                    if !visited[j] && plan.cells[j] == Cell::Occupied {
                        visited[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        // Walls: too large to be clutter, whatever their shape (unless seen low in 3D).
        if blob.len() > max_cells && seen.is_empty() {
            continue;
        }
        // Blobs touching unknown space may be walls seen only in part; keep them.
        let touches_unknown = blob.iter().any(|&i| beside(plan, i, Cell::Unknown));
        let span = |f: &dyn Fn(usize) -> usize| {
            let (lo, hi) = blob
                .iter()
                .fold((usize::MAX, 0), |(lo, hi), &i| (lo.min(f(i)), hi.max(f(i))));
            hi - lo + 1
        };
        let long = span(&|i| i % w).max(span(&|i| i / w));
        let small = blob.len() <= max_cells && long <= max_len_cells;
        let (mut has_wall, mut boundary, mut low) = (false, 0usize, 0usize);
        if !seen.is_empty() {
            for &i in &blob {
                has_wall |= seen[i] == Evidence::Wall;
                if beside(plan, i, Cell::Free) {
                    boundary += 1;
                    low += (seen[i] == Evidence::Low) as usize;
                }
            }
        }
        let furniture = low > 0 && low as f64 >= LOW_BOUNDARY_FRACTION * boundary as f64;
        // A pillar or a stub of wall is tall, but no room boundary: size decides clutter, as in
        // 2D; the wall evidence only keeps a blob from passing for furniture.
        let clear = !touches_unknown && (small || (furniture && !has_wall));
        for &i in &blob {
            // A low cell beside unknown space stays, as its blob would: the crop's outer ring
            // must stay non-free for the segmentation. (Freeing a cell makes it free, never
            // unknown, so the test is the same before and after its neighbours go.)
            let low_cell = !seen.is_empty() && seen[i] == Evidence::Low;
            if clear || (low_cell && !beside(plan, i, Cell::Unknown)) {
                plan.cells[i] = Cell::Free;
            }
        }
    }
}

/// Whether a 4-neighbour of cell `i` of `plan` is `what` (past the plan's edge: unknown).
fn beside(plan: &FloorPlan, i: usize, what: Cell) -> bool {
    let (c, r) = ((i % plan.width) as i64, (i / plan.width) as i64);
    [(-1, 0), (1, 0), (0, -1), (0, 1)]
        .iter()
        .any(|(dc, dr)| plan.get(c + dc, r + dr) == what)
}

/// A wall ends at a cell when the wall cells around it are elongated (the smaller principal
/// variance below this fraction of the larger) ...
const WALL_END_ELONGATION: f64 = 0.15;
/// ... and their centroid lies off the cell along the wall by more than this fraction of the
/// window radius: the wall goes on to one side only.
const WALL_END_OFFSET: f64 = 1.0 / 3.0;

/// Whether the wall cells of the window of radius `rad` around cell (`col`, `row`) of a `w × h`
/// grid end there, and if so the direction out of the wall's end (unit, cells). `sums(dr, lo,
/// hi)` gives the count, Σ col and Σ col² of the wall cells of row `row + dr` between columns
/// `lo..=hi`.
fn wall_end(
    (col, row): (i64, i64),
    rad: i64,
    (w, h): (i64, i64),
    sums: &impl Fn(i64, i64, i64) -> [i64; 3],
) -> Option<(f64, f64)> {
    if rad < 1 {
        return None;
    }
    let (lo, hi) = ((col - rad).max(0), (col + rad).min(w - 1));
    // Moments of the window's wall cells about this one.
    let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0i64, 0i64, 0, 0, 0, 0);
    for dr in (-rad).max(-row)..=rad.min(h - 1 - row) {
        let [m, sc, qc] = sums(dr, lo, hi);
        // Σ (c − col) and Σ (c − col)² over the row's wall cells.
        let (d1, d2) = (sc - m * col, qc - 2 * col * sc + m * col * col);
        n += m;
        sx += d1;
        sy += m * dr;
        sxx += d2;
        syy += m * dr * dr;
        sxy += d1 * dr;
    }
    let nf = n as f64;
    let (mx, my) = (sx as f64 / nf, sy as f64 / nf);
    let cxx = sxx as f64 / nf - mx * mx;
    let cyy = syy as f64 / nf - my * my;
    let cxy = sxy as f64 / nf - mx * my;
    let (half, disc) = (
        (cxx + cyy) / 2.0,
        ((cxx - cyy).powi(2) / 4.0 + cxy * cxy).sqrt(),
    );
    let (l1, l2) = (half + disc, half - disc);
    if l1 <= 0.0 || l2 >= WALL_END_ELONGATION * l1 {
        return None;
    }
    // The principal axis (eigenvector of l1), then the side the wall lies on.
    let (vx, vy) = if cxy.abs() > 1e-12 {
        (cxy, l1 - cxx)
    } else if cxx >= cyy {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let norm = vx.hypot(vy);
    let (vx, vy) = (vx / norm, vy / norm);
    let along = mx * vx + my * vy;
    if along.abs() <= WALL_END_OFFSET * rad as f64 {
        return None;
    }
    let s = -along.signum();
    Some((s * vx, s * vy))
}

/// Closes doorways the way a person draws them on a floor plan: from each end of a wall, straight
/// on along the wall's direction, to the next wall if that lies [`RoomSegConfig::doorway_min_m`]
/// to [`RoomSegConfig::doorway_max_m`] away over free cells only. The distance transform alone
/// cannot see such doorways where the opening is about as wide as the room behind it (open office
/// bays, partition walls with wide gaps): the free space never narrows there. Returns the free
/// cells turned into wall; the caller gives them back to the rooms afterwards.
///
/// A wall's direction at a cell is the principal axis of the occupied cells within
/// [`RoomSegConfig::wall_end_window_m`] (cells of the window only; unknown cells are no wall), and
/// only cells with a free 4-neighbour are tried. Rays stop at unknown cells without closing
/// anything: a gap towards space not yet seen is no doorway.
fn close_doorways(plan: &mut FloorPlan, cfg: &RoomSegConfig) -> Vec<usize> {
    let res = plan.resolution_m;
    let r = (cfg.wall_end_window_m / res).round() as i64;
    let (gap_min, gap_max) = (cfg.doorway_min_m / res, cfg.doorway_max_m / res);
    if r < 1 || gap_max <= 0.0 || gap_max < gap_min {
        return Vec::new();
    }
    let (w, h) = (plan.width as i64, plan.height as i64);
    let wu = plan.width;
    // Per-row prefix sums of wall cells (count, Σ col, Σ col²) for the 2r + 1 rows around the
    // current one: a window's moments cost one lookup per row instead of one per cell.
    let k = (2 * r + 1) as usize;
    let mut ring = vec![[0i64; 3]; k * (wu + 1)];
    let mut filled = 0i64;
    let mut rays: Vec<(f64, f64, f64, f64)> = Vec::new();
    for row in 0..h {
        while filled < h && filled <= row + r {
            let base = (filled as usize % k) * (wu + 1);
            let mut acc = [0i64; 3];
            ring[base] = acc;
            for col in 0..wu {
                if plan.cells[filled as usize * wu + col] == Cell::Occupied {
                    let c = col as i64;
                    acc = [acc[0] + 1, acc[1] + c, acc[2] + c * c];
                }
                ring[base + col + 1] = acc;
            }
            filled += 1;
        }
        let cells = &plan.cells[row as usize * wu..(row as usize + 1) * wu];
        for col in 0..w {
            if cells[col as usize] != Cell::Occupied
                || ![(1, 0), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|(dc, dr)| plan.get(col + dc, row + dr) == Cell::Free)
            {
                continue;
            }
            // A door jamb next to a corner is a short stub on a perpendicular wall: the full
            // window sees an L, half of it the stub alone.
            let sums = |dr: i64, lo: i64, hi: i64| {
                let base = ((row + dr) as usize % k) * (wu + 1);
                let (a, b) = (ring[base + lo as usize], ring[base + hi as usize + 1]);
                [b[0] - a[0], b[1] - a[1], b[2] - a[2]]
            };
            let end = [r, r / 2]
                .into_iter()
                .find_map(|rad| wall_end((col, row), rad, (w, h), &sums));
            if let Some((ux, uy)) = end {
                rays.push((col as f64, row as f64, ux, uy));
            }
        }
    }
    // Rays see the plan as it was: a closing line is no wall for another ray to end on.
    let mut lines: Vec<(i64, i64)> = Vec::new();
    let mut path: Vec<(i64, i64)> = Vec::new();
    for (x, y, ux, uy) in rays {
        path.clear();
        let (mut last, mut t, mut hit) = ((x as i64, y as i64), 0.25, false);
        while t <= gap_max {
            let cell = ((x + ux * t).round() as i64, (y + uy * t).round() as i64);
            t += 0.25;
            if cell == last {
                continue;
            }
            match plan.get(cell.0, cell.1) {
                Cell::Occupied => {
                    hit = t - 0.25 >= gap_min;
                    break;
                }
                Cell::Unknown => break,
                Cell::Free => {}
            }
            // A diagonal step also takes the cell beside it: the line stays 4-connected, so
            // no room leaks through it.
            if cell.0 != last.0 && cell.1 != last.1 && plan.get(cell.0, last.1) == Cell::Free {
                path.push((cell.0, last.1));
            }
            path.push(cell);
            last = cell;
        }
        if hit {
            lines.extend_from_slice(&path);
        }
    }
    let mut closed = Vec::new();
    for (c, r) in lines {
        let i = (r * w + c) as usize;
        if plan.cells[i] == Cell::Free {
            plan.cells[i] = Cell::Occupied;
            closed.push(i);
        }
    }
    closed
}

/// Gives the `closed` cells back to the rooms: each joins the room nearest along 4-connected
/// closed cells (breadth-first from the labelled cells around them).
fn reopen(labels: &mut [u16], closed: &[usize], w: usize) {
    let mut pending = vec![false; labels.len()];
    for &i in closed {
        pending[i] = true;
    }
    let mut queue: Vec<usize> = Vec::new();
    for &i in closed {
        for j in [i + 1, i.wrapping_sub(1), i + w, i.wrapping_sub(w)] {
            if j < labels.len() && !pending[j] && labels[j] != 0 {
                queue.push(j);
            }
        }
    }
    queue.sort_unstable();
    queue.dedup();
    let mut head = 0;
    while let Some(&i) = queue.get(head) {
        head += 1;
        for j in [i + 1, i.wrapping_sub(1), i + w, i.wrapping_sub(w)] {
            if j < labels.len() && pending[j] {
                pending[j] = false;
                labels[j] = labels[i];
                queue.push(j);
            }
        }
    }
}

/// The pairs of rooms (smaller first) whose cells touch (4-neighbours), each once.
fn touching_rooms(labels: &[u16], w: usize) -> Vec<(u16, u16)> {
    let mut pairs = Vec::new();
    for (i, &a) in labels.iter().enumerate() {
        if a == 0 {
            continue;
        }
        let right = (i % w + 1 < w).then(|| labels[i + 1]);
        let down = labels.get(i + w).copied();
        for b in [right, down].into_iter().flatten() {
            if b != 0 && b != a {
                pairs.push((a.min(b), a.max(b)));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

/// A segmentation: one label per cell (0 = no room, rooms 1..=count) and the doorways between
/// rooms as label pairs (smaller first).
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    pub width: usize,
    pub height: usize,
    pub labels: Vec<u16>,
    pub count: u16,
    pub doors: Vec<(u16, u16)>,
}

/// Segments `plan` with `cfg`.
///
/// Only the window around the free cells is copied out (cells past the plan's edge unknown, as
/// [`FloorPlan::get`] has them), and the labels are the same as over the whole plan: a blob can
/// only be clutter when every cell around it is free (an unknown neighbour or the plan's edge keeps
/// it), so clutter lies inside the free cells' bounding box, and a blob reaching the window's ring
/// is kept there too, as it touches the unknown space past the window. The segmentation proper is
/// exact over a window ([`segment_free`]).
pub fn segment_plan(plan: &FloorPlan, cfg: &RoomSegConfig) -> Segmentation {
    let window = FreeWindow::of(plan.width, plan.height, |i| plan.cells[i] == Cell::Free);
    segment_window(
        plan.width,
        plan.height,
        plan.resolution_m,
        window,
        |c, r| plan.get(c, r),
        None::<fn(i64, i64) -> Evidence>,
        cfg,
    )
}

/// Segments the `window` (if any free cell) of a `width × height` grid given cell by cell as
/// `cell(col, row)`.
fn segment_window(
    width: usize,
    height: usize,
    resolution_m: f64,
    window: Option<FreeWindow>,
    cell: impl Fn(i64, i64) -> Cell,
    seen: Option<impl Fn(i64, i64) -> Evidence>,
    cfg: &RoomSegConfig,
) -> Segmentation {
    let mut labels = vec![0u16; width * height];
    let Some(win) = window else {
        return Segmentation {
            width,
            height,
            labels,
            count: 0,
            doors: Vec::new(),
        };
    };
    let mut crop = FloorPlan::new(win.width, win.height, resolution_m, Cell::Unknown);
    crop.cells = win.cells(cell);
    let cell_m2 = resolution_m * resolution_m;
    let max_clutter = (cfg.clutter_max_area_m2.max(0.0) / cell_m2) as usize;
    let max_len = (cfg.clutter_max_length_m.max(0.0) / resolution_m) as usize;
    let seen = seen.map(|f| win.cells(f)).unwrap_or_default();
    remove_clutter(&mut crop, max_clutter, max_len, &seen);
    let closed = close_doorways(&mut crop, cfg);
    // The crop is a free window (its outer ring stays non-free: clutter there touches the unknown
    // space past the crop), so the free-space segmentation runs on it directly.
    let free: Vec<bool> = crop.cells.iter().map(|&c| c == Cell::Free).collect();
    let seg = segment_free(&free, win.width, win.height, resolution_m, &cfg.segment());
    let mut crop_labels: Vec<u16> = seg.labels.iter().map(|&l| l as u16).collect();
    reopen(&mut crop_labels, &closed, win.width);
    let doors = touching_rooms(&crop_labels, win.width);
    win.scatter(&crop_labels, width, &mut labels);
    Segmentation {
        width,
        height,
        labels,
        count: seg.count as u16,
        doors,
    }
}

/// Segments a grid given as per-cell free / occupied flags (neither = unknown).
pub fn segment_cells(
    width: usize,
    height: usize,
    resolution_m: f64,
    cell: impl Fn(usize) -> Cell,
    cfg: &RoomSegConfig,
) -> Segmentation {
    segment_cells_with_walls(
        width,
        height,
        resolution_m,
        cell,
        None::<fn(usize) -> Evidence>,
        cfg,
    )
}

/// [`segment_cells`] with what the point cloud says about each occupied cell (found in 3D,
/// [`crate::walls`]): obstacles seen low are furniture, free space for the rooms (a free-standing
/// blob whose boundary was mostly seen low goes whole, unless a cell of it was seen to be wall).
pub fn segment_cells_with_walls(
    width: usize,
    height: usize,
    resolution_m: f64,
    cell: impl Fn(usize) -> Cell,
    seen: Option<impl Fn(usize) -> Evidence>,
    cfg: &RoomSegConfig,
) -> Segmentation {
    let window = FreeWindow::of(width, height, |i| cell(i) == Cell::Free);
    let inside = |c: i64, r: i64| c >= 0 && r >= 0 && (c as usize) < width && (r as usize) < height;
    let at = |c: i64, r: i64| {
        if inside(c, r) {
            cell(r as usize * width + c as usize)
        } else {
            Cell::Unknown
        }
    };
    let seen_at = seen.map(|f| {
        move |c: i64, r: i64| {
            if inside(c, r) {
                f(r as usize * width + c as usize)
            } else {
                Evidence::Unknown
            }
        }
    });
    segment_window(width, height, resolution_m, window, at, seen_at, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 3 m × 3 m rooms side by side, a 0.9 m doorway in the wall between them.
    pub(crate) fn two_rooms(res: f64) -> (usize, usize, Vec<Cell>) {
        let (w, h) = ((6.6 / res) as usize, (3.4 / res) as usize);
        let mut cells = vec![Cell::Occupied; w * h];
        let wall_col = w / 2;
        let door = (
            (h as f64 / 2.0 - 0.45 / res) as usize,
            (h as f64 / 2.0 + 0.45 / res) as usize,
        );
        for row in 2..h - 2 {
            for col in 2..w - 2 {
                let in_wall = col.abs_diff(wall_col) <= 1;
                if !in_wall || (door.0..door.1).contains(&row) {
                    cells[row * w + col] = Cell::Free;
                }
            }
        }
        (w, h, cells)
    }

    #[test]
    fn obstacles_seen_low_at_the_edge_of_the_known_space_stay() {
        // Every obstacle judged low, the outer walls too (they border the unknown space beyond
        // the grid): the outer walls stay, so the free window keeps its non-free ring.
        let (w, h, cells) = two_rooms(0.05);
        let seen = |i: usize| {
            if cells[i] == Cell::Occupied {
                Evidence::Low
            } else {
                Evidence::Unknown
            }
        };
        let s = segment_cells_with_walls(
            w,
            h,
            0.05,
            |i| cells[i],
            Some(seen),
            &RoomSegConfig::default(),
        );
        assert_eq!(s.count, 1, "the inner wall seen low joins the two rooms");
        assert_eq!(s.labels[0], 0);
    }

    #[test]
    fn a_large_blob_seen_low_around_its_sides_is_furniture() {
        // A 1.5 m × 2 m bed in a free room: no clutter by size; a low camera saw its sides only.
        let (w, h) = (80, 80);
        let mut plan = FloorPlan::new(w, h, 0.05, Cell::Free);
        let bed = |c: usize, r: usize| (20..50).contains(&c) && (20..60).contains(&r);
        let mut seen = vec![Evidence::Unknown; w * h];
        for r in 0..h {
            for c in 0..w {
                if bed(c, r) {
                    plan.cells[r * w + c] = Cell::Occupied;
                    // Three sides seen, the fourth (c = 49) not.
                    if c == 20 || r == 20 || r == 59 {
                        seen[r * w + c] = Evidence::Low;
                    }
                }
            }
        }
        let mut kept = plan.clone();
        remove_clutter(&mut kept, 100, 40, &[]);
        assert_eq!(kept, plan, "too large for clutter in 2D");
        let mut cleared = plan.clone();
        remove_clutter(&mut cleared, 100, 40, &seen);
        assert!(cleared.cells.iter().all(|&c| c == Cell::Free));
        // One cell of it seen to be a tall vertical plane: no furniture; only the low cells go.
        let mut walled = seen.clone();
        walled[40 * w + 49] = Evidence::Wall;
        let mut kept = plan.clone();
        remove_clutter(&mut kept, 100, 40, &walled);
        assert_eq!(kept.cells[20 * w + 30], Cell::Free);
        assert_eq!(kept.cells[40 * w + 30], Cell::Occupied);
        // Seen on one side only: the seen cells go, the rest stays.
        let one_side: Vec<Evidence> = (0..w * h)
            .map(|i| {
                if i % w == 20 {
                    seen[i]
                } else {
                    Evidence::Unknown
                }
            })
            .collect();
        let mut part = plan.clone();
        remove_clutter(&mut part, 100, 40, &one_side);
        assert_eq!(part.cells[30 * w + 20], Cell::Free);
        assert_eq!(part.cells[30 * w + 30], Cell::Occupied);
    }

    #[test]
    fn two_rooms_joined_by_a_doorway_are_two_rooms_with_one_door() {
        let (w, h, cells) = two_rooms(0.05);
        let s = segment_cells(w, h, 0.05, |i| cells[i], &RoomSegConfig::default());
        assert_eq!(s.count, 2);
        assert_eq!(s.doors, vec![(1, 2)]);
        let left = s.labels[(h / 2) * w + w / 4];
        let right = s.labels[(h / 2) * w + 3 * w / 4];
        assert!(left != 0 && right != 0 && left != right);
        assert_eq!(s.labels[0], 0, "walls carry no room");
    }

    #[test]
    fn a_building_amid_walls_and_unknown_space_segments_as_on_its_own() {
        let (w, h, mut cells) = two_rooms(0.05);
        // A cabinet (clutter) and a pillar touching the outer wall (not clutter).
        for row in (h / 2 - 15)..(h / 2 + 15) {
            for col in (w / 4 - 5)..(w / 4 + 5) {
                cells[row * w + col] = Cell::Occupied;
            }
        }
        for row in 2..6 {
            cells[row * w + 3 * w / 4] = Cell::Occupied;
        }
        let cfg = RoomSegConfig::default();
        let alone = segment_cells(w, h, 0.05, |i| cells[i], &cfg);
        let (bw, bh, dc, dr) = (w + 300, h + 200, 120, 50);
        let big = |i: usize| {
            let (c, r) = (i % bw, i / bw);
            if (dc..dc + w).contains(&c) && (dr..dr + h).contains(&r) {
                cells[(r - dr) * w + c - dc]
            } else if c < dc {
                Cell::Occupied
            } else {
                Cell::Unknown
            }
        };
        let amid = segment_cells(bw, bh, 0.05, big, &cfg);
        assert_eq!((amid.count, &amid.doors), (alone.count, &alone.doors));
        for (i, &l) in amid.labels.iter().enumerate() {
            let (c, r) = (i % bw, i / bw);
            let inside = (dc..dc + w).contains(&c) && (dr..dr + h).contains(&r);
            let expected = if inside {
                alone.labels[(r - dr) * w + c - dc]
            } else {
                0
            };
            assert_eq!(l, expected, "({c}, {r})");
        }
    }

    /// A 1.5 m corridor along the top of three 2.9 m × 2.0 m office bays, each open to it
    /// between two 0.5 m wall stubs (a 1.9 m opening about as wide as the bay: the free space
    /// never narrows there). Cells `(w, h, cells)` at 0.05 m; the bays' centres.
    fn corridor_with_bays() -> (usize, usize, Vec<Cell>, Vec<usize>) {
        let res = 0.05;
        let cells_of = |m: f64| (m / res).round() as usize;
        let (bay_w, wall) = (cells_of(2.9), cells_of(0.1));
        let w = 2 * wall + 3 * bay_w + 2 * wall;
        let (corridor, bay_h) = (cells_of(1.5), cells_of(2.0));
        let h = 2 * wall + corridor + bay_h;
        let mut cells = vec![Cell::Free; w * h];
        let mut wall_at = |c: usize, r: usize| cells[r * w + c] = Cell::Occupied;
        for r in 0..h {
            for c in 0..w {
                if r < wall || r >= h - wall || c < wall || c >= w - wall {
                    wall_at(c, r);
                }
            }
        }
        let top = wall + corridor;
        let mut centres = Vec::new();
        for b in 0..3 {
            let x0 = wall + b * (bay_w + wall);
            let x1 = x0 + bay_w;
            // The partition on the bay's right (the last bay has the outer wall).
            if b < 2 {
                for r in top..h - wall {
                    for c in x1..x1 + wall {
                        wall_at(c, r);
                    }
                }
            }
            // The stubs either side of the opening.
            for c in (x0..x0 + cells_of(0.5)).chain(x1 - cells_of(0.5)..x1) {
                for r in top..top + wall {
                    wall_at(c, r);
                }
            }
            centres.push((top + wall + bay_h / 2) * w + (x0 + x1) / 2);
        }
        (w, h, cells, centres)
    }

    #[test]
    fn open_bays_off_a_corridor_are_rooms_of_their_own_with_a_door_each() {
        let (w, h, cells, bays) = corridor_with_bays();
        let s = segment_cells(w, h, 0.05, |i| cells[i], &RoomSegConfig::default());
        let corridor = s.labels[w * 10 + w / 2];
        let labels: Vec<u16> = bays.iter().map(|&i| s.labels[i]).collect();
        assert_eq!(s.count, 4, "a corridor and three bays");
        assert_ne!(corridor, 0);
        let mut distinct = labels.clone();
        distinct.push(corridor);
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), 4, "bays {labels:?}, corridor {corridor}");
        let doors: Vec<(u16, u16)> = labels
            .iter()
            .map(|&b| (b.min(corridor), b.max(corridor)))
            .collect();
        let mut expected = doors.clone();
        expected.sort_unstable();
        assert_eq!(s.doors, expected, "one door from each bay to the corridor");
        // The closing lines go back to the rooms: every free cell is labelled.
        for (i, c) in cells.iter().enumerate() {
            assert_eq!(*c == Cell::Free, s.labels[i] != 0, "cell {i}");
        }
        // Without closing doorways the distance transform cannot tell the bays apart from the
        // corridor.
        let open = RoomSegConfig {
            doorway_max_m: 0.0,
            ..RoomSegConfig::default()
        };
        let s = segment_cells(w, h, 0.05, |i| cells[i], &open);
        assert!(s.count < 4, "{} rooms without closing", s.count);
    }

    #[test]
    fn a_wall_end_far_from_the_next_wall_or_facing_unknown_space_closes_nothing() {
        // A 6 m × 6 m room with a 1.5 m wall stub standing out of its bottom wall: 4.4 m of
        // free space in front of the stub's end.
        let res = 0.05;
        let n = 124;
        let mut plan = FloorPlan::new(n, n, res, Cell::Free);
        for r in 0..n {
            for c in 0..n {
                if r < 2 || r >= n - 2 || c < 2 || c >= n - 2 || (c.abs_diff(n / 2) <= 1 && r < 32)
                {
                    plan.cells[r * n + c] = Cell::Occupied;
                }
            }
        }
        let cfg = RoomSegConfig::default();
        assert!(close_doorways(&mut plan.clone(), &cfg).is_empty());
        let s = segment_plan(&plan, &cfg);
        assert_eq!(s.count, 1);
        // The same stub 1 m from the edge of the known map: no doorway towards space not seen.
        for r in 52..n {
            for c in 0..n {
                plan.cells[r * n + c] = Cell::Unknown;
            }
        }
        assert!(close_doorways(&mut plan, &cfg).is_empty());
    }

    #[test]
    fn furniture_blobs_neither_split_rooms_nor_stay_unlabelled() {
        let (w, h, mut cells) = two_rooms(0.05);
        // A 0.5 m × 1.5 m cabinet in the middle of the left room leaves two 0.6 m gaps: a wall
        // there would make it look like three rooms.
        for row in (h / 2 - 15)..(h / 2 + 15) {
            for col in (w / 4 - 5)..(w / 4 + 5) {
                cells[row * w + col] = Cell::Occupied;
            }
        }
        let s = segment_cells(w, h, 0.05, |i| cells[i], &RoomSegConfig::default());
        assert_eq!(s.count, 2);
        assert_ne!(
            s.labels[(h / 2) * w + w / 4],
            0,
            "the cabinet joins its room"
        );
        let none = RoomSegConfig {
            clutter_max_area_m2: 0.0,
            ..RoomSegConfig::default()
        };
        let s = segment_cells(w, h, 0.05, |i| cells[i], &none);
        assert_eq!(s.labels[(h / 2) * w + w / 4], 0);
    }
}
