//! Seeded procedural floor plans.

use serde::Deserialize;

use super::floorplan::{Cell, Door, FloorPlan, PlanWithRooms, RoomMap};

/// Kind of building.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BuildingKind {
    #[default]
    Home,
    Office,
}

/// Generator settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GenConfig {
    pub kind: BuildingKind,
    pub rooms_min: usize,
    pub rooms_max: usize,
    pub resolution_m: f64,
}

impl Default for GenConfig {
    fn default() -> Self {
        Self { kind: BuildingKind::Home, rooms_min: 5, rooms_max: 9, resolution_m: 0.05 }
    }
}

/// Two rooms side by side with one door (placeholder layout).
pub fn generate(_seed: u64, cfg: &GenConfig) -> PlanWithRooms {
    let res = cfg.resolution_m;
    let (w, h) = ((10.0 / res) as usize, (6.0 / res) as usize);
    let mut plan = FloorPlan::new(w, h, res, Cell::Free);
    let mut rooms = RoomMap::empty(&plan);
    for r in 0..h as i64 {
        for c in 0..w as i64 {
            let wall = r < 2 || c < 2 || r >= h as i64 - 2 || c >= w as i64 - 2 || (c == 100 || c == 101);
            if wall {
                plan.set(c, r, Cell::Occupied);
            }
        }
    }
    for r in 50..68 {
        plan.set(100, r, Cell::Free);
        plan.set(101, r, Cell::Free);
    }
    for r in 0..h {
        for c in 0..w {
            if plan.cells[r * w + c] == Cell::Free {
                rooms.labels[r * w + c] = if c < 100 { 1 } else { 2 };
            }
        }
    }
    rooms.count = 2;
    PlanWithRooms {
        plan,
        rooms,
        doors: vec![Door { x_m: 5.05, y_m: 2.95, width_m: 0.9, rooms: (1, 2) }],
        room_kinds: vec![None, None],
    }
}
