//! The simulated robot and world: what a real robot's drivers replace.
//!
//! # Layout
//! - [`world`]: floor plans (procedural, ROS map_server, IPA benchmark), rooms and objects; a world
//!   is reproducible from (source, seed) and saved as a file.
//! - [`motion`]: kinematics under the embodiment limits and collisions (parry).
//! - [`render`]: depth, RGB, instance images, LiDAR scans and the simulated detector.
//! - [`episode`]: the task (target category), ground truth (geodesic distances, reachable area)
//!   and the judge; [`metrics`]: SR, SPL, SoftSPL, DTG, SPT, AT and the search metrics.
//! - [`rng`]: the seeded random generator every world and noise model draws from.
//! - [`service`]: the `sim` process: clock, motion, raw sensor topics.

pub mod episode;
pub mod metrics;
pub mod motion;
pub mod render;
pub mod rng;
pub mod service;
pub mod world;
