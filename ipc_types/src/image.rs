//! Camera images: depth in metres and RGB, each a header followed by a row-major pixel slice.

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
    pose::Pose3,
};

/// Pinhole intrinsics in pixels for an image of `width` × `height`.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.CameraIntrinsics.v1")]
pub struct CameraIntrinsics {
    pub width: u32,
    pub height: u32,
    pub fx_px: f64,
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
}

/// Depth image header (`raw/depth`, `sensor/frame` depth).
///
/// Payload: `width × height` `f32` depths along the optical axis in metres, row-major, row 0 at the
/// top. Invalid pixels are NaN or 0; consumers filter to `[min_range_m, max_range_m]`.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.DepthImage.v1")]
pub struct DepthImage {
    pub header: MsgHeader,
    pub camera: CameraIntrinsics,
    /// Camera pose in the world when the image was taken (optical frame: z forward, x right, y down).
    pub pose_world_camera: Pose3,
    pub min_range_m: f32,
    pub max_range_m: f32,
}
impl_message!(DepthImage, 1);

impl SliceMessage for DepthImage {
    type Element = f32;
    fn expected_len(&self) -> usize {
        self.camera.width as usize * self.camera.height as usize
    }
}

/// RGB image header (`raw/rgb`, `map/crop` BEV image).
///
/// Payload: `height` rows of `stride_bytes` bytes each, every row starting with `width` packed
/// `r, g, b` triples (`stride_bytes ≥ 3 · width`), row 0 at the top.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.RgbImage.v1")]
pub struct RgbImage {
    pub header: MsgHeader,
    pub camera: CameraIntrinsics,
    pub pose_world_camera: Pose3,
    pub stride_bytes: u32,
    pub _reserved: u32,
}
impl_message!(RgbImage, 1);

impl SliceMessage for RgbImage {
    type Element = u8;
    fn expected_len(&self) -> usize {
        self.stride_bytes as usize * self.camera.height as usize
    }
}
