//! bev_mapper: the occupancy / explored bird's-eye-view map of thesis §C.2 built from depth
//! frames and LiDAR scans (§C.7), its frontier candidates, and the BEV crop image of §C.6.
//!
//! Everything but [`service`] is pure: it takes plain values and slices, never ports, so it is
//! unit-tested and benchmarked alone.
//!
//! # Layout
//! - [`params`]: the §C.2 / §C.7 constants.
//! - [`map`]: the 1344² two-layer window, the inflated-obstacle layer, dirty tracking, tiles.
//! - [`pose`]: wire poses as rotations, and the pose-jump gate.
//! - [`depth`]: depth frames (range filter, column completion, bands, near-field completion).
//! - [`scan`]: LiDAR scans (height band, hierarchical ray casting).
//! - [`mapper`]: input checks and the robot pose / trajectory around the map.
//! - [`frontiers`]: incremental and full frontier extraction and filtering.
//! - [`crop`]: the 448×448 BEV crop image.
//! - [`counters`]: drop reasons and counts.
//! - [`service`]: the thin process adapter ([`main`]), its config and topics.
//! - [`checkpoint`]: saving and restoring the map.
//! - [`reference`]: straightforward per-pixel / per-sample updates, the baseline of tests and benches.

pub mod checkpoint;
pub mod counters;
pub mod crop;
pub mod depth;
pub mod frontiers;
pub mod map;
pub mod mapper;
pub mod params;
pub mod pose;
pub mod reference;
pub mod scan;
pub mod service;

pub use counters::{Counters, FrameError};
pub use frontiers::{FrontierParams, Frontiers};
pub use map::{GlobalMap, WholeMap};
pub use mapper::{Mapper, RobotPose};
pub use params::MapParams;
pub use service::main;
