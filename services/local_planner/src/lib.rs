//! local_planner: drives the robot to the candidate ranker's waypoints on the BEV map.
//!
//! A global path is searched with A* (8-connected, octile heuristic) on the occupancy layer of
//! `map/bev` inflated by the embodiment's footprint radius; never-observed cells are traversable
//! at a cost (paths may lead into unexplored space), observed obstacles never. A pure-pursuit
//! controller follows the path within the robot's speed, yaw-rate and acceleration limits and
//! turns on the spot when the heading error is large; every command is swept a short horizon
//! ahead against the latest map (parry) and slowed or stopped before contact. Old map or pose
//! input stops the robot (thesis §B.3: the local level keeps the robot safe whatever the upper
//! levels do).
//!
//! # Layout
//! - [`geometry`]: planar points, poses, angles.
//! - [`costmap`]: cropping and inflating the BEV map into a costmap.
//! - [`astar`]: the path search, start/goal snapping, [`astar::PlanError`].
//! - [`controller`]: pure pursuit, rotation in place and the motion limits.
//! - [`collision`]: the swept footprint check.
//! - [`planner`]: the state machine with injected time (`mission/status` states).
//! - [`config`]: typed settings resolved with the embodiment.
//! - [`service`]: the process adapter.

pub mod astar;
pub mod collision;
pub mod config;
pub mod controller;
pub mod costmap;
pub mod geometry;
pub mod planner;
pub mod service;

pub use service::main;
