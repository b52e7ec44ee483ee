//! Worlds: a floor plan from one of three sources, its rooms, and the objects in them.
//!
//! # Layout
//! - [`floorplan`]: the occupancy grid, room labels and doors every source produces.
//! - [`ros_map`]: ROS map_server maps (`.yaml` + PGM/PNG).
//! - [`ipa`]: IPA room-segmentation floor plans (`<map>.png` + `<map>_gt_segmentation.png`).
//! - [`generate`]: seeded procedural homes and offices.
//! - [`segment`]: rooms for plans that come without them.
//! - [`stats`]: the HM3D object–room statistics; [`catalogue`]: object kinds.
//! - [`populate`]: room categories and object placement; [`model`]: the assembled [`World`].

pub mod catalogue;
pub mod draw;
pub mod floorplan;
pub mod generate;
pub mod ipa;
pub mod model;
pub mod populate;
pub mod ros_map;
pub mod segment;
pub mod stats;

pub use floorplan::{Cell, Door, FloorPlan, MapError, PlanWithRooms, RoomMap};
pub use model::{StartPose, World, WorldConfig, WorldError, WorldSource};
pub use populate::{Object, RoomInfo};
