//! Room segmentation of a 2D occupancy grid (STRIVE app. A.2, SysNav §4.2.1): walls are dilated
//! step by step until the free space falls apart into components; components large enough are
//! rooms, and the remaining free cells join the nearest room (watershed-like growth).
//!
//! The algorithm itself is the simulator's floor-plan segmentation
//! ([`seeker_sim::world::segment::segment_rooms`]): dilating walls by r is thresholding the
//! distance transform at r, so one Euclidean distance transform serves every dilation step. This
//! module adapts grids to it and keeps one config for the live graph and the benchmark.

use seeker_sim::world::segment::{SegmentConfig, segment_rooms};
use seeker_sim::world::{Cell, FloorPlan};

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
pub fn segment_plan(plan: &FloorPlan, cfg: &SegmentConfig) -> Segmentation {
    let pwr = segment_rooms(plan, cfg);
    let mut doors: Vec<(u16, u16)> = pwr
        .doors
        .iter()
        .map(|d| (d.rooms.0.min(d.rooms.1), d.rooms.0.max(d.rooms.1)))
        .filter(|(a, b)| a != b && *a != 0)
        .collect();
    doors.sort_unstable();
    doors.dedup();
    Segmentation {
        width: plan.width,
        height: plan.height,
        labels: pwr.rooms.labels,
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
    cfg: &SegmentConfig,
) -> Segmentation {
    let mut plan = FloorPlan::new(width, height, resolution_m, Cell::Unknown);
    for (i, c) in plan.cells.iter_mut().enumerate() {
        *c = cell(i);
    }
    segment_plan(&plan, cfg)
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
        let s = segment_cells(w, h, 0.05, |i| cells[i], &SegmentConfig::default());
        assert_eq!(s.count, 2);
        assert_eq!(s.doors, vec![(1, 2)]);
        let left = s.labels[(h / 2) * w + w / 4];
        let right = s.labels[(h / 2) * w + 3 * w / 4];
        assert!(left != 0 && right != 0 && left != right);
        assert_eq!(s.labels[0], 0, "walls carry no room");
    }
}
