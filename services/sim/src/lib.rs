//! The simulated robot and world: what a real robot's drivers replace.
//!
//! # Layout
//! - [`world`]: floor plans (procedural, ROS map_server, IPA benchmark), rooms and objects; a world
//!   is reproducible from (source, seed) and saved as a file.
//! - [`rng`]: the seeded random generator every world and noise model draws from.

pub mod rng;
pub mod world;
