//! Every type that crosses seeker's shared memory, and nothing else.
//!
//! All types are `#[repr(C)]`, `Copy`, fixed-capacity and pointer-free so that a subscriber in another
//! process can read them in place. Each carries an iceoryx2 type name `seeker.<Name>.v<N>`; iceoryx2
//! refuses to connect ports whose type name, size or alignment differ, and the schema version in
//! [`MsgHeader`] catches a peer built from an older layout under the same name.
//!
//! # Layout
//! - [`header`]: the common [`MsgHeader`] and the [`Message`] / [`SliceMessage`] contracts.
//! - [`name`]: fixed-capacity names (frame ids, robot ids, service names).
//! - [`pose`]: poses and twists.
//! - [`image`]: depth (`f32` metres) and RGB (`u8`) images with their camera model.
//! - [`grid`]: multi-layer BEV grids (occupancy, explored) with origin and resolution.
//! - [`detection`]: object detections and instance masks of a camera frame.
//! - [`frontier`]: frontier candidate lists.
//! - [`scan`]: planar LiDAR scans.
//! - [`motion`]: odometry and velocity commands.
//! - [`graph`]: the scene graph (rooms, viewpoints, objects, edges) and its events.
//! - [`vlm`]: VLM queries and answers.
//! - [`mission`]: the task, waypoint decisions and the planner's state.
//! - [`system`]: heartbeats, control requests, the simulation clock, profiles, traces, logs and
//!   injected faults.
//!
//! Enumerations are carried as integer constants, never as Rust `enum`s: a corrupt or newer peer can
//! write any bit pattern into shared memory, and an out-of-range `enum` discriminant is undefined
//! behaviour while an unknown integer is just an unknown value.

pub mod detection;
pub mod frontier;
pub mod graph;
pub mod grid;
pub mod header;
pub mod image;
pub mod mission;
pub mod motion;
pub mod name;
pub mod pose;
pub mod scan;
pub mod system;
pub mod vlm;

pub use detection::{Detection, Detections, InstanceMask};
pub use frontier::{Frontier, FrontierList};
pub use graph::{
    SceneElement, SceneEvent, SceneGraph, edge_kind, scene_event, scene_flag, scene_kind,
};
pub use grid::{GridMap, layer_kind};
pub use header::{Message, MsgHeader, SliceMessage};
pub use image::{CameraIntrinsics, DepthImage, RgbImage};
pub use mission::{MissionStatus, Task, Waypoint, planner_state, waypoint_kind};
pub use motion::{Odometry, VelocityCommand};
pub use name::{Name, Text};
pub use pose::{Pose3, PoseStamped, Twist2};
pub use scan::LaserScan;
pub use system::{
    ClockTick, Control, FaultCommand, Heartbeat, LogRecord, PROFILE_MAX_ENTRIES, ProfileEntry,
    ProfileReport, RawBytes, SPAN_BATCH_MAX, Span, SpanBatch, StepDone, control_command,
    corrupt_mode, fault_kind, log_level, service_state, span_flag, vlm_fault,
};
pub use vlm::{
    VlmAnswer, VlmCandidate, VlmRequest, answer_status, candidate_flag, candidate_kind, vlm_flag,
    vlm_kind,
};

/// Implements [`Message`] for a struct whose first field is `header: MsgHeader`.
macro_rules! impl_message {
    ($ty:ty, $version:expr) => {
        impl $crate::header::Message for $ty {
            const SCHEMA_VERSION: u32 = $version;
            fn header(&self) -> &$crate::header::MsgHeader {
                &self.header
            }
            fn header_mut(&mut self) -> &mut $crate::header::MsgHeader {
                &mut self.header
            }
        }
    };
}
pub(crate) use impl_message;
