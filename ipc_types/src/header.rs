//! The header every seeker message starts with, and the contracts the runtime checks on receipt.

use core::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;

use crate::name::Name;

/// Common header of every message: who measured what, when, in which frame.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.MsgHeader.v1")]
pub struct MsgHeader {
    /// Layout version of the enclosing message; must equal its [`Message::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Reserved for per-message flags; zero today.
    pub flags: u32,
    /// Per-publisher sequence number, starting at 0 and increasing by one per send.
    pub seq: u64,
    /// When the data was measured, in nanoseconds of the run's clock (wall or simulated).
    pub stamp_ns: u64,
    /// Coordinate frame the payload is expressed in (`"world"`, `"base"`, `"camera"`).
    pub frame_id: Name,
    /// Robot this message belongs to, for multi-robot runs.
    pub robot_id: Name,
}

/// A fixed-size message with a [`MsgHeader`].
pub trait Message: ZeroCopySend + Copy + Default + Debug + Send + 'static {
    /// Layout version written into [`MsgHeader::schema_version`] and checked by every subscriber.
    const SCHEMA_VERSION: u32;
    /// The common header.
    fn header(&self) -> &MsgHeader;
    /// The common header, to fill before sending.
    fn header_mut(&mut self) -> &mut MsgHeader;
}

/// A message that travels as a header followed by a slice of elements (images, grids, lists).
pub trait SliceMessage: Message {
    /// Element type of the trailing slice.
    type Element: ZeroCopySend + Copy + Default + Debug + Send + 'static;
    /// Number of elements the header's layout fields promise; a payload of any other length is
    /// refused by the subscriber instead of being misread.
    fn expected_len(&self) -> usize;
}
