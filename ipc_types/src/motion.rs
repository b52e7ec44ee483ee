//! Odometry and velocity commands.

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::MsgHeader,
    impl_message,
    pose::{Pose3, Twist2},
};

/// Odometry of the robot base (`sensor/odom`).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Odometry.v1")]
pub struct Odometry {
    pub header: MsgHeader,
    pub pose_world_base: Pose3,
    pub twist_base: Twist2,
}
impl_message!(Odometry, 1);

/// A velocity command for the base (`cmd/velocity`); all zero means stop.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.VelocityCommand.v1")]
pub struct VelocityCommand {
    pub header: MsgHeader,
    pub twist_base: Twist2,
}
impl_message!(VelocityCommand, 1);
