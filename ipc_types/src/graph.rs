//! The scene graph on the wire (`graph/scene`, `graph/events`): rooms, viewpoints, objects and the
//! edges between them (STRIVE §3.3.1, SysNav §4.2.1, thesis app. A.2–A.3).
//!
//! The compact form is a flat list of fixed-size [`SceneElement`]s, nodes first, then edges, so a
//! consumer reads it in place without a decoder. Room masks travel separately as a
//! [`crate::GridMap`] with a [`crate::layer_kind::LABELS`] layer on `graph/rooms` (cell value = room
//! id, 0 = no room). The prompt form (the STRIVE JSON of Figure A.1) is generated from this list.

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
    name::Name,
};

/// Values of [`SceneElement::kind`].
pub mod scene_kind {
    pub const ROOM: u32 = 1;
    pub const VIEWPOINT: u32 = 2;
    pub const OBJECT: u32 = 3;
    /// An edge from node `id` to node `parent`; its kind in [`super::SceneElement::edge_kind`].
    pub const EDGE: u32 = 4;
}

/// Bits of [`SceneElement::flags`].
pub mod scene_flag {
    /// Room: finished (explored, no true frontier left). Viewpoint: its region is covered.
    pub const EXPLORED: u32 = 1;
    /// Room or viewpoint: the robot has been there.
    pub const VISITED: u32 = 1 << 1;
    /// Room or viewpoint: has at least one frontier in its region.
    pub const HAS_FRONTIER: u32 = 1 << 2;
    /// Room: the robot is in it now.
    pub const CURRENT: u32 = 1 << 3;
    /// Object: its category matches the task's target.
    pub const TARGET: u32 = 1 << 4;
    /// Object: a VLM verification accepted it as the target.
    pub const VERIFIED: u32 = 1 << 5;
    /// Object: a VLM verification rejected it.
    pub const REJECTED: u32 = 1 << 6;
    /// Room: has a true frontier (on its boundary, leading out of the room, §A.6).
    pub const TRUE_FRONTIER: u32 = 1 << 7;
    /// Room: has an inner frontier (unexplored space inside the room, §A.6).
    pub const INNER_FRONTIER: u32 = 1 << 8;
    /// Object: its box is also that of a node of another category seen far more often: most
    /// likely the detector confused the two (§C.3) and this label is the rare one.
    pub const CONTESTED: u32 = 1 << 9;
}

/// Values of [`SceneElement::edge_kind`] (the five edge types of §4.2.1, plus viewpoint
/// neighbourhood).
pub mod edge_kind {
    /// Rooms connected through a doorway.
    pub const ROOM_ROOM: u32 = 1;
    pub const ROOM_VIEWPOINT: u32 = 2;
    pub const ROOM_OBJECT: u32 = 3;
    /// The object is visible from the viewpoint.
    pub const VIEWPOINT_OBJECT: u32 = 4;
    /// A spatial relation, named in `label` (`"on"`, `"near"`, `"under"`); only built when a task's
    /// constraint needs it.
    pub const OBJECT_OBJECT: u32 = 5;
    /// Viewpoints the robot can drive between directly (the `neighbors` of app. A.3).
    pub const VIEWPOINT_VIEWPOINT: u32 = 6;
}

/// One node or edge of the scene graph. Positions are in the world frame, metres.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.SceneElement.v1")]
pub struct SceneElement {
    /// A [`scene_kind`] value.
    pub kind: u32,
    /// [`scene_flag`] bits.
    pub flags: u32,
    /// Node id, unique within its kind and stable across updates (rooms keep their id as they
    /// grow); for edges the source node id.
    pub id: u32,
    /// Objects and viewpoints: the id of the room they are in (0 = none); edges: the target node id.
    pub parent: u32,
    /// Edges: an [`edge_kind`] value; nodes: 0.
    pub edge_kind: u32,
    /// Objects: number of merged observations; rooms and viewpoints: covered cells.
    pub count: u32,
    /// Room category (`"bedroom"`, `"unknown"`), object category, or edge relation.
    pub label: Name,
    /// Objects: accumulated detector confidence in [0, 1]; rooms: confidence of the category.
    pub confidence: f32,
    /// Rooms and viewpoints: area in m²; objects: footprint of the 3D box in m².
    pub area_m2: f32,
    /// Centre (objects: of the 3D box; rooms: of the mask; viewpoints: the viewpoint position).
    pub center_m: [f32; 3],
    /// Axis-aligned bounds: objects in 3D, rooms and viewpoints in 2D (z = 0).
    pub min_m: [f32; 3],
    pub max_m: [f32; 3],
    /// Objects: frames in which it should have been visible (in view, not occluded) but was not
    /// detected since it was last seen (the persistence check of §C.4).
    pub missed: u32,
    /// Objects: camera frame of the best view (largest visible box); rooms: representative image;
    /// viewpoints: the frame taken there. 0 = none.
    pub best_view_seq: u64,
    /// Run time the node was first observed.
    pub first_seen_ns: u64,
    /// Run time of the latest observation (objects: latest detection).
    pub last_seen_ns: u64,
}

/// Header of the compact scene graph (`graph/scene`); payload: `count` [`SceneElement`]s, all
/// nodes before all edges.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.SceneGraph.v1")]
pub struct SceneGraph {
    pub header: MsgHeader,
    /// Increases whenever the graph changes; VLM answers computed on an older revision are stale.
    pub revision: u64,
    pub count: u32,
    pub room_count: u32,
    pub viewpoint_count: u32,
    pub object_count: u32,
    pub edge_count: u32,
    /// Room the robot is in (0 = none).
    pub current_room: u32,
}
impl_message!(SceneGraph, 1);

impl SliceMessage for SceneGraph {
    type Element = SceneElement;
    fn expected_len(&self) -> usize {
        self.count as usize
    }
}

/// Values of [`SceneEvent::kind`].
pub mod scene_event {
    /// A room is finished: no true or inner frontier left in it.
    pub const ROOM_FINISHED: u32 = 1;
    /// A room was discovered.
    pub const NEW_ROOM: u32 = 2;
    /// An object of the target category was seen (node `id`).
    pub const TARGET_CANDIDATE: u32 = 3;
}

/// A discrete scene-graph event (`graph/events`).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.SceneEvent.v1")]
pub struct SceneEvent {
    pub header: MsgHeader,
    /// A [`scene_event`] value.
    pub kind: u32,
    /// The room or object the event is about.
    pub id: u32,
    pub label: Name,
    pub position_m: [f32; 3],
    pub confidence: f32,
    /// Graph revision the event belongs to.
    pub revision: u64,
}
impl_message!(SceneEvent, 1);
