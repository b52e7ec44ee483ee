//! Object detections of one camera frame and their instance masks (the simulated detector, later a
//! real one such as YOLOE, thesis §C.3).

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
    name::Name,
};

/// One detected object instance in image coordinates.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Detection.v1")]
pub struct Detection {
    /// Category label, e.g. `"chair"`.
    pub label: Name,
    /// Instance id in the frame's mask (1-based; 0 = no mask pixels).
    pub instance_id: u32,
    /// Detector confidence in [0, 1].
    pub confidence: f32,
    /// Bounding box in pixels: left, top (inclusive), right, bottom (exclusive).
    pub x0_px: u32,
    pub y0_px: u32,
    pub x1_px: u32,
    pub y1_px: u32,
    /// Pixels of the instance in the mask.
    pub mask_pixels: u32,
    pub _reserved: u32,
}

/// Header of a detection list (`raw/detections`, `sensor/detections`); payload: `count`
/// [`Detection`]s. `image_seq` names the camera frame they were computed on.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Detections.v1")]
pub struct Detections {
    pub header: MsgHeader,
    /// Sequence number of the RGB frame the detections belong to.
    pub image_seq: u64,
    pub count: u32,
    pub _reserved: u32,
}
impl_message!(Detections, 1);

impl SliceMessage for Detections {
    type Element = Detection;
    fn expected_len(&self) -> usize {
        self.count as usize
    }
}

/// Header of an instance mask (`raw/instances`, `sensor/instances`); payload: `width × height` `u16`
/// instance ids, row-major, row 0 at the top; 0 = background.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.InstanceMask.v1")]
pub struct InstanceMask {
    pub header: MsgHeader,
    /// Sequence number of the RGB frame the mask belongs to.
    pub image_seq: u64,
    pub width: u32,
    pub height: u32,
}
impl_message!(InstanceMask, 1);

impl SliceMessage for InstanceMask {
    type Element = u16;
    fn expected_len(&self) -> usize {
        self.width as usize * self.height as usize
    }
}
