//! Frontier candidate lists (thesis §C.2: at most 32 candidates, each with its birth view).

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
};

/// One frontier candidate: a piece of boundary between explored free space and unknown.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Frontier.v1")]
pub struct Frontier {
    /// Stable id while the frontier persists.
    pub id: u32,
    /// Number of grid cells in the frontier.
    pub size_cells: u32,
    pub center_x_m: f64,
    pub center_y_m: f64,
    /// Sequence number of the frame in which this frontier was first seen (its birth view).
    pub birth_frame_seq: u64,
}

/// Header of a frontier list (`map/frontiers`). Payload: `count` [`Frontier`]s.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.FrontierList.v1")]
pub struct FrontierList {
    pub header: MsgHeader,
    pub count: u32,
    pub _reserved: u32,
}
impl_message!(FrontierList, 1);

impl SliceMessage for FrontierList {
    type Element = Frontier;
    fn expected_len(&self) -> usize {
        self.count as usize
    }
}
