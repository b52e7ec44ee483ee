//! Room segmentation of a 2D occupancy grid (STRIVE app. A.2, SysNav §4.2.1): walls are dilated
//! step by step until the free space falls apart into components; components large enough are
//! rooms, and the remaining free cells join the nearest room (watershed-like growth).
//!
//! The algorithm itself is the simulator's floor-plan segmentation
//! ([`seeker_sim::world::segment::segment_rooms`]): dilating walls by r is thresholding the
//! distance transform at r, so one Euclidean distance transform serves every dilation step. This
//! module adapts grids to it and keeps one config for the live graph and the benchmark.
//!
//! Only the window around the free cells ([`FreeWindow`]) is copied out and segmented: a full map
//! is mostly walls and unknown space around the building, and nothing outside the window can
//! change a label (see [`segment_plan`]).

use seeker_sim::world::segment::{FreeWindow, SegmentConfig, segment_rooms};
use seeker_sim::world::{Cell, FloorPlan};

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

/// Turns obstacle blobs of at most `max_cells` (8-connected) into free space.
fn remove_clutter(plan: &mut FloorPlan, max_cells: usize, max_len_cells: usize) {
    if max_cells == 0 {
        return;
    }
    let (w, h) = (plan.width, plan.height);
    let mut seen = vec![false; w * h];
    let mut stack = Vec::new();
    let mut blob = Vec::new();
    for start in 0..w * h {
        if seen[start] || plan.cells[start] != Cell::Occupied {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        blob.clear();
        while let Some(i) = stack.pop() {
            blob.push(i);
            let (c, r) = (i % w, i / w);
            for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                    let j = rr * w + cc;
                    if !seen[j] && plan.cells[j] == Cell::Occupied {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        // Walls: too large to be clutter, whatever their shape.
        if blob.len() > max_cells {
            continue;
        }
        // Blobs touching unknown space may be walls seen only in part; keep them.
        let touches_unknown = blob.iter().any(|&i| {
            let (c, r) = ((i % w) as i64, (i / w) as i64);
            [(-1, 0), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|(dc, dr)| plan.get(c + dc, r + dr) == Cell::Unknown)
        });
        let span = |f: &dyn Fn(usize) -> usize| {
            let (lo, hi) = blob
                .iter()
                .fold((usize::MAX, 0), |(lo, hi), &i| (lo.min(f(i)), hi.max(f(i))));
            hi - lo + 1
        };
        let long = span(&|i| i % w).max(span(&|i| i / w));
        if long <= max_len_cells && !touches_unknown {
            for &i in &blob {
                plan.cells[i] = Cell::Free;
            }
        }
    }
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
/// exact over a window ([`segment_rooms`]).
pub fn segment_plan(plan: &FloorPlan, cfg: &RoomSegConfig) -> Segmentation {
    let window = FreeWindow::of(plan.width, plan.height, |i| plan.cells[i] == Cell::Free);
    segment_window(
        plan.width,
        plan.height,
        plan.resolution_m,
        window,
        |c, r| plan.get(c, r),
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
    remove_clutter(&mut crop, max_clutter, max_len);
    let pwr = segment_rooms(&crop, &cfg.segment());
    win.scatter(&pwr.rooms.labels, width, &mut labels);
    let mut doors: Vec<(u16, u16)> = pwr
        .doors
        .iter()
        .map(|d| (d.rooms.0.min(d.rooms.1), d.rooms.0.max(d.rooms.1)))
        .filter(|(a, b)| a != b && *a != 0)
        .collect();
    doors.sort_unstable();
    doors.dedup();
    Segmentation {
        width,
        height,
        labels,
        count: pwr.rooms.count,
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
    let window = FreeWindow::of(width, height, |i| cell(i) == Cell::Free);
    let at = |c: i64, r: i64| {
        if c < 0 || r < 0 || c as usize >= width || r as usize >= height {
            Cell::Unknown
        } else {
            cell(r as usize * width + c as usize)
        }
    };
    segment_window(width, height, resolution_m, window, at, cfg)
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
