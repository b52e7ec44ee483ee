//! Planar LiDAR scans.

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
    pose::Pose3,
};

/// Header of a planar scan (`raw/scan`, `sensor/scan`).
///
/// Payload: `count` `f32` ranges in metres; beam i points at `angle_min_rad + i·angle_increment_rad`
/// in the sensor frame. Ranges outside `[range_min_m, range_max_m]` or NaN mean no return.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.LaserScan.v1")]
pub struct LaserScan {
    pub header: MsgHeader,
    pub pose_world_sensor: Pose3,
    pub angle_min_rad: f32,
    pub angle_increment_rad: f32,
    pub range_min_m: f32,
    pub range_max_m: f32,
    pub count: u32,
    pub _reserved: u32,
}
impl_message!(LaserScan, 1);

impl SliceMessage for LaserScan {
    type Element = f32;
    fn expected_len(&self) -> usize {
        self.count as usize
    }
}
