//! Multi-layer bird's-eye-view grids (thesis §C.2: occupancy and explored layers).

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
};

/// Meaning of one layer of a [`GridMap`], as stored in [`GridMap::layer_kinds`].
pub mod layer_kind {
    /// Slot not used.
    pub const UNUSED: u8 = 0;
    /// 1 = obstacle observed in the obstacle height band, 0 = not.
    pub const OCCUPANCY: u8 = 1;
    /// 1 = floor observed or seen free, 0 = never observed.
    pub const EXPLORED: u8 = 2;
    /// Any other 8-bit cost or label layer (e.g. room ids), meaning given by the topic.
    pub const LABELS: u8 = 3;
    /// 1 = under the robot's footprint (thesis §C.2 crop channel 3).
    pub const FOOTPRINT: u8 = 4;
    /// 1 = on the robot's past path (thesis §C.2 crop channel 4).
    pub const TRAJECTORY: u8 = 5;
}

/// Most layers one grid message carries.
pub const GRID_MAX_LAYERS: usize = 8;

/// Header of a grid message (`map/bev`).
///
/// Payload: `layer_count` layers of `width × height` `u8` cells, layer-major then row-major: cell
/// (col, row) of layer l is at `l·width·height + row·width + col`. Row 0 is the minimum-y edge; cell
/// (0, 0) has its lower-left corner at (`origin_x_m`, `origin_y_m`) in the world frame.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.GridMap.v1")]
pub struct GridMap {
    pub header: MsgHeader,
    pub width: u32,
    pub height: u32,
    pub layer_count: u32,
    pub _reserved: u32,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// [`layer_kind`] of each layer, first `layer_count` entries used.
    pub layer_kinds: [u8; GRID_MAX_LAYERS],
}
impl_message!(GridMap, 1);

impl SliceMessage for GridMap {
    type Element = u8;
    fn expected_len(&self) -> usize {
        self.width as usize * self.height as usize * self.layer_count as usize
    }
}
