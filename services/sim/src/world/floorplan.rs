//! The occupancy floor plan every world is built on, its rooms and doors.
//!
//! Grid convention (same as ROS map_server and `ipc_types::GridMap`): cell (col, row) covers
//! `[origin_x + col·res, origin_x + (col+1)·res) × [origin_y + row·res, …)`, row 0 is the minimum-y
//! edge (an image's *last* row), cells are row-major.

use serde::{Deserialize, Serialize};

/// One cell of a floor plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Cell {
    Free = 0,
    Occupied = 1,
    Unknown = 2,
}

/// An occupancy floor plan in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorPlan {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    /// World position of the lower-left corner of cell (0, 0).
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// `width × height` cells, row-major, row 0 at minimum y.
    pub cells: Vec<Cell>,
}

impl FloorPlan {
    /// A plan of `width × height` cells, all `fill`.
    pub fn new(width: usize, height: usize, resolution_m: f64, fill: Cell) -> Self {
        Self {
            width,
            height,
            resolution_m,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
            cells: vec![fill; width * height],
        }
    }

    /// The cell at (col, row); `Unknown` outside the plan.
    pub fn get(&self, col: i64, row: i64) -> Cell {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return Cell::Unknown;
        }
        self.cells[row as usize * self.width + col as usize]
    }

    /// Sets the cell at (col, row); ignored outside the plan.
    pub fn set(&mut self, col: i64, row: i64, c: Cell) {
        if col >= 0 && row >= 0 && (col as usize) < self.width && (row as usize) < self.height {
            self.cells[row as usize * self.width + col as usize] = c;
        }
    }

    /// The cell containing world point (x, y), unbounded (may lie outside the plan).
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        (
            ((x_m - self.origin_x_m) / self.resolution_m).floor() as i64,
            ((y_m - self.origin_y_m) / self.resolution_m).floor() as i64,
        )
    }

    /// World position of the centre of cell (col, row).
    pub fn center_of(&self, col: i64, row: i64) -> (f64, f64) {
        (
            self.origin_x_m + (col as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (row as f64 + 0.5) * self.resolution_m,
        )
    }

    /// The cell at world point (x, y).
    pub fn at(&self, x_m: f64, y_m: f64) -> Cell {
        let (c, r) = self.cell_of(x_m, y_m);
        self.get(c, r)
    }

    /// Extent in metres (width, height).
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.width as f64 * self.resolution_m,
            self.height as f64 * self.resolution_m,
        )
    }

    /// Number of cells of each kind (free, occupied, unknown).
    pub fn counts(&self) -> (usize, usize, usize) {
        let mut n = (0, 0, 0);
        for c in &self.cells {
            match c {
                Cell::Free => n.0 += 1,
                Cell::Occupied => n.1 += 1,
                Cell::Unknown => n.2 += 1,
            }
        }
        n
    }
}

/// Room labels over a floor plan: 0 = no room, 1..=count a room.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RoomMap {
    pub width: usize,
    pub height: usize,
    /// Same layout as [`FloorPlan::cells`].
    pub labels: Vec<u16>,
    pub count: u16,
}

impl RoomMap {
    /// An unlabelled map of the plan's size.
    pub fn empty(plan: &FloorPlan) -> Self {
        Self {
            width: plan.width,
            height: plan.height,
            labels: vec![0; plan.width * plan.height],
            count: 0,
        }
    }

    /// The label at (col, row); 0 outside.
    pub fn get(&self, col: i64, row: i64) -> u16 {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return 0;
        }
        self.labels[row as usize * self.width + col as usize]
    }
}

/// A doorway between two rooms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Door {
    pub x_m: f64,
    pub y_m: f64,
    pub width_m: f64,
    /// Room labels on both sides.
    pub rooms: (u16, u16),
}

/// What a floor-plan source produces: the plan, its rooms and the doors between them.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanWithRooms {
    pub plan: FloorPlan,
    pub rooms: RoomMap,
    pub doors: Vec<Door>,
    /// The source's own hint of each room's use (the generator knows it), by label − 1.
    pub room_kinds: Vec<Option<String>>,
}

/// Why a floor plan could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapError {
    /// A file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The map YAML is malformed or misses a key.
    #[error("{path}: key `{key}`: {message}")]
    Yaml {
        path: String,
        key: String,
        message: String,
    },
    /// The image is not a readable PGM or PNG.
    #[error("{path}: image: {message}")]
    Image { path: String, message: String },
    /// Readable, but not a usable floor plan (no free space, mismatched sizes…).
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}
