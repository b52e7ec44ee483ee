//! Rooms for plans that come without them.

use super::floorplan::{Cell, FloorPlan, PlanWithRooms, RoomMap};

/// Segmentation settings.
#[derive(Debug, Clone, Default)]
pub struct SegmentConfig {}

/// One room of all free space (placeholder).
pub fn segment_rooms(plan: &FloorPlan, _cfg: &SegmentConfig) -> PlanWithRooms {
    let mut rooms = RoomMap::empty(plan);
    for (i, c) in plan.cells.iter().enumerate() {
        if *c == Cell::Free {
            rooms.labels[i] = 1;
        }
    }
    rooms.count = 1;
    PlanWithRooms { plan: plan.clone(), rooms, doors: Vec::new(), room_kinds: vec![None] }
}
