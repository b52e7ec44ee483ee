//! IPA room-segmentation floor plans (Bormann et al., ICRA 2016 benchmark).
//!
//! `<map>.png` is the plain map at 0.05 m/px with origin (0, 0): grey ≥ 250 is free, everything
//! else occupied (furniture and the `*_scan` maps' unknown grey included). Beside it,
//! `<map>_gt_segmentation.png` is the same map with black lines closing every doorway: its rooms
//! are the 8-connected regions of grey ≥ 250 larger than 100 px, labelled 1..N in raster order
//! from row 0 (the image's last row). A door is a cluster of cells free in the plain map but not in
//! the ground truth, between the two rooms it touches most (slivers under [`MIN_DOOR_WIDTH_M`]
//! dropped); door cells carry room label 0. Without
//! a ground-truth file the rooms come from [`segment::segment_rooms`].

use std::path::{Path, PathBuf};

use super::floorplan::{Cell, FloorPlan, MapError, PlanWithRooms, RoomMap};
use super::ros_map::{GreyImage, read_grey};
use super::segment::{self, SegmentConfig, door_from_cells, label_components, neighbours};

/// Metres per pixel of every map in the benchmark.
pub const RESOLUTION_M: f64 = 0.05;
/// Greys at or above this are free.
pub const FREE_GREY: u8 = 250;
/// Ground-truth regions of at most this many pixels are not rooms.
pub const MIN_ROOM_PX: usize = 100;
/// Closed stretches narrower than this (m) are slivers where the ground truth's lines miss the
/// map's walls by a pixel, not doorways.
pub const MIN_DOOR_WIDTH_M: f64 = 0.3;

/// Loads an IPA map and its rooms (from the ground truth beside it, else by segmentation).
pub fn load(map_png: &Path) -> Result<PlanWithRooms, MapError> {
    let image = read_grey(map_png)?;
    let plan = plan_from(&image);
    let gt_path = ground_truth_path(map_png);
    if !gt_path.exists() {
        tracing::info!(
            map = %map_png.display(),
            "no ground-truth segmentation beside the map; segmenting it"
        );
        return Ok(segment::segment_rooms(&plan, &SegmentConfig::default()));
    }
    let gt = read_grey(&gt_path)?;
    if (gt.width, gt.height) != (image.width, image.height) {
        return Err(MapError::Invalid {
            path: gt_path.display().to_string(),
            message: format!(
                "ground truth is {} × {}, the map {} × {}",
                gt.width, gt.height, image.width, image.height
            ),
        });
    }
    let gt_free = free_mask(&gt);
    Ok(rooms_from_ground_truth(plan, &gt_free))
}

/// The plan of an IPA map alone (plain or furnished), without rooms.
pub fn load_plan(map_png: &Path) -> Result<FloorPlan, MapError> {
    Ok(plan_from(&read_grey(map_png)?))
}

/// `<dir>/<stem>_gt_segmentation.png` for `<dir>/<stem>.png`.
fn ground_truth_path(map_png: &Path) -> PathBuf {
    let stem = map_png
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    map_png.with_file_name(format!("{stem}_gt_segmentation.png"))
}

/// Which cells are free (grey ≥ 250), in plan order (row 0 = the image's last row).
fn free_mask(image: &GreyImage) -> Vec<bool> {
    let (w, h) = (image.width, image.height);
    let mut free = vec![false; w * h];
    for img_row in 0..h {
        let row = h - 1 - img_row;
        for col in 0..w {
            free[row * w + col] = image.grey8(img_row * w + col) >= FREE_GREY;
        }
    }
    free
}

/// The plain map as a plan: free or occupied, nothing unknown.
fn plan_from(image: &GreyImage) -> FloorPlan {
    let mut plan = FloorPlan::new(image.width, image.height, RESOLUTION_M, Cell::Occupied);
    for (cell, free) in plan.cells.iter_mut().zip(free_mask(image)) {
        if free {
            *cell = Cell::Free;
        }
    }
    plan
}

/// Rooms from the ground truth's free regions; doors from the cells it closes.
fn rooms_from_ground_truth(plan: FloorPlan, gt_free: &[bool]) -> PlanWithRooms {
    let (w, h) = (plan.width, plan.height);
    let (regions, region_count) = label_components(gt_free, w, h, true);
    let mut size = vec![0usize; region_count as usize + 1];
    for &r in &regions {
        size[r as usize] += 1;
    }
    let mut room_of_region = vec![0u16; region_count as usize + 1];
    let mut count = 0u16;
    for r in 1..=region_count as usize {
        if size[r] > MIN_ROOM_PX {
            count += 1;
            room_of_region[r] = count;
        }
    }
    let labels: Vec<u16> = regions
        .iter()
        .map(|&r| room_of_region[r as usize])
        .collect();
    let rooms = RoomMap {
        width: w,
        height: h,
        labels,
        count,
    };

    let closed: Vec<bool> = plan
        .cells
        .iter()
        .zip(gt_free)
        .map(|(c, &g)| *c == Cell::Free && !g)
        .collect();
    let (clusters, cluster_count) = label_components(&closed, w, h, true);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); cluster_count as usize + 1];
    for (i, &c) in clusters.iter().enumerate() {
        if c != 0 {
            members[c as usize].push(i);
        }
    }
    let mut doors = Vec::new();
    for cells in members.iter().skip(1) {
        // How many cell contacts the cluster has with each room.
        let mut touches: Vec<(u16, usize)> = Vec::new();
        for &i in cells {
            for j in neighbours(i, w, h, true) {
                let l = rooms.labels[j];
                if l == 0 {
                    continue;
                }
                match touches.iter_mut().find(|(r, _)| *r == l) {
                    Some((_, n)) => *n += 1,
                    None => touches.push((l, 1)),
                }
            }
        }
        touches.sort_by_key(|&(r, n)| (std::cmp::Reverse(n), r));
        if touches.len() < 2 {
            // Closed cells beside at most one room: a cut-off corner, not a doorway.
            continue;
        }
        let (a, b) = (touches[0].0, touches[1].0);
        let xy: Vec<(i64, i64)> = cells
            .iter()
            .map(|&i| ((i % w) as i64, (i / w) as i64))
            .collect();
        let door = door_from_cells(&plan, &xy, (a.min(b), a.max(b)));
        if door.width_m >= MIN_DOOR_WIDTH_M {
            doors.push(door);
        }
    }
    tracing::debug!(rooms = count, doors = doors.len(), "IPA ground truth read");
    PlanWithRooms {
        plan,
        rooms,
        doors,
        room_kinds: vec![None; count as usize],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 30 × 12 plan: two 13 × 10 rooms split by a wall at columns 14–15 with an 8-cell doorway.
    fn two_rooms() -> (FloorPlan, Vec<bool>) {
        let (w, h) = (30, 12);
        let mut plan = FloorPlan::new(w, h, RESOLUTION_M, Cell::Occupied);
        for row in 1..11 {
            for col in 1..29 {
                if !(col == 14 || col == 15) || (2..10).contains(&row) {
                    plan.set(col, row, Cell::Free);
                }
            }
        }
        let gt: Vec<bool> = (0..w * h)
            .map(|i| {
                let col = i % w;
                plan.cells[i] == Cell::Free && col != 14 && col != 15
            })
            .collect();
        (plan, gt)
    }

    #[test]
    fn ground_truth_lines_become_one_door_between_two_rooms() {
        let (plan, gt) = two_rooms();
        let p = rooms_from_ground_truth(plan, &gt);
        assert_eq!(p.rooms.count, 2);
        assert_eq!(p.doors.len(), 1);
        let d = p.doors[0];
        assert_eq!(d.rooms, (1, 2));
        assert!((d.width_m - 0.4).abs() < 1e-9, "{}", d.width_m);
        assert!(
            (d.x_m - 0.75).abs() < 1e-9 && (d.y_m - 0.3).abs() < 1e-9,
            "{d:?}"
        );
        assert_eq!(p.room_kinds, vec![None, None]);
    }

    #[test]
    fn regions_of_100_px_or_less_are_not_rooms() {
        let (mut plan, mut gt) = two_rooms();
        // Shrink the right room to 10 × 10 = 100 px.
        for row in 1..11 {
            for col in 16..19 {
                plan.set(col, row, Cell::Occupied);
                gt[row as usize * 30 + col as usize] = false;
            }
        }
        let p = rooms_from_ground_truth(plan, &gt);
        assert_eq!(p.rooms.count, 1);
        assert!(p.doors.is_empty(), "a door needs two rooms");
    }

    #[test]
    fn the_ground_truth_sits_beside_the_map() {
        assert_eq!(
            ground_truth_path(Path::new("maps/lab_a_scan.png")),
            Path::new("maps/lab_a_scan_gt_segmentation.png")
        );
    }
}
