//! Poses and twists.

use iceoryx2::prelude::ZeroCopySend;

use crate::{header::MsgHeader, impl_message};

/// A rigid transform: translation in metres and a unit quaternion (w, x, y, z).
///
/// Named by convention `pose_<target>_<source>`, e.g. `pose_world_base` maps base coordinates into
/// the world frame.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Pose3.v1")]
pub struct Pose3 {
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub qw: f64,
    pub qx: f64,
    pub qy: f64,
    pub qz: f64,
}

impl Default for Pose3 {
    /// The identity transform.
    fn default() -> Self {
        Self {
            x_m: 0.0,
            y_m: 0.0,
            z_m: 0.0,
            qw: 1.0,
            qx: 0.0,
            qy: 0.0,
            qz: 0.0,
        }
    }
}

/// A planar velocity in the robot base frame.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Twist2.v1")]
pub struct Twist2 {
    pub vx_mps: f64,
    pub vy_mps: f64,
    pub wz_radps: f64,
}

/// A stamped pose of the robot base in the world (`sensor/pose`, planned goals).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.PoseStamped.v1")]
pub struct PoseStamped {
    pub header: MsgHeader,
    pub pose_world_base: Pose3,
}
impl_message!(PoseStamped, 1);
