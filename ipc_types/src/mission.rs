//! The mission: the task given to the robot (`mission/task`), the waypoint decisions of the
//! candidate ranker (`decision/waypoint`) and the state of the local planner (`mission/status`).

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::MsgHeader,
    impl_message,
    name::{Name, Text},
};

/// An object-navigation task (`mission/task`), published by whoever sets the episode (the
/// simulator's episode definition, an operator).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Task.v1")]
pub struct Task {
    pub header: MsgHeader,
    /// Increases with every new task; consumers reset their state when it changes.
    pub episode_id: u64,
    /// Target category (`"chair"`).
    pub target: Name,
    /// Optional constraints (SysNav): attribute (`"red"`), relation (`"on"`) + reference (`"table"`).
    pub attribute: Name,
    pub relation: Name,
    pub relation_object: Name,
    /// The task in words.
    pub instruction: Text,
    /// Budgets: the episode fails when either is spent (0 = unlimited).
    pub max_time_s: f32,
    pub max_steps: u32,
}
impl_message!(Task, 1);

/// Values of [`Waypoint::kind`].
pub mod waypoint_kind {
    /// Explore: drive to a frontier candidate or a coverage viewpoint.
    pub const EXPLORE: u32 = 1;
    /// Approach a target hypothesis to see it better; not yet verified, never stop there.
    pub const APPROACH_TARGET: u32 = 2;
    /// Drive to a verified target and stop there: the episode's stop action.
    pub const STOP_AT_TARGET: u32 = 3;
    /// Hold position (no candidate left, or the mission gave up).
    pub const HOLD: u32 = 4;
}

/// A decision of the candidate ranker (`decision/waypoint`): where the robot goes next.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Waypoint.v1")]
pub struct Waypoint {
    pub header: MsgHeader,
    /// Increases with every new decision.
    pub decision_id: u64,
    /// A [`waypoint_kind`] value.
    pub kind: u32,
    /// Frontier id, object id or room id the waypoint stands for (0 = none).
    pub ref_id: u32,
    /// Goal in the world frame.
    pub x_m: f64,
    pub y_m: f64,
    /// Reached when within this distance.
    pub tolerance_m: f32,
    /// Face this heading at the goal; NaN = any.
    pub yaw_rad: f32,
    /// Policy that decided (`"intentnav"`, `"nearest_frontier"`), for recordings.
    pub policy: Name,
    /// How it was decided: `"vlm"`, `"fallback"`, `"geometric"`, `"prefetch"`.
    pub source: Name,
}
impl_message!(Waypoint, 1);

/// Values of [`MissionStatus::state`].
pub mod planner_state {
    /// No waypoint yet.
    pub const IDLE: u32 = 1;
    /// Following a path to the waypoint.
    pub const DRIVING: u32 = 2;
    /// Within tolerance of an EXPLORE or APPROACH_TARGET waypoint; waiting for the next decision.
    pub const ARRIVED: u32 = 3;
    /// Stopped at a verified target: the episode's stop action was taken.
    pub const STOPPED_AT_TARGET: u32 = 4;
    /// Zero velocity because the map or pose input is older than its limit.
    pub const STALE_INPUT: u32 = 5;
    /// No collision-free path to the waypoint.
    pub const NO_PATH: u32 = 6;
}

/// State of the local planner (`mission/status`), at its control rate and on every change.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.MissionStatus.v1")]
pub struct MissionStatus {
    pub header: MsgHeader,
    /// A [`planner_state`] value.
    pub state: u32,
    pub _reserved: u32,
    /// The decision being executed.
    pub decision_id: u64,
    /// Remaining path length to the waypoint, metres (NaN when there is no path).
    pub remaining_m: f32,
    /// Path length driven since the episode started, metres.
    pub travelled_m: f32,
    /// Age of the newest map and pose when this status was sent.
    pub map_age_ms: f32,
    pub pose_age_ms: f32,
}
impl_message!(MissionStatus, 1);
