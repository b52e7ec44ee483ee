//! scene_graph: the STRIVE / SysNav scene representation (STRIVE §3.3.1, SysNav §4.2.1, thesis
//! app. A.2–A.3, A.6, B.2) built online from posed camera frames, detections and the BEV map.
//!
//! Rooms (wall-based segmentation of the map with stable ids, categories from their objects,
//! true and inner frontiers), viewpoints (coverage rule) and objects (back-projected, merged
//! instances), connected by room–room, room–viewpoint, room–object, viewpoint–object, viewpoint
//! neighbourhood and task-driven object–object edges.
//!
//! Consumers of `graph/scene` decode it with [`SceneGraphView::from_elements`] and render the
//! STRIVE prompt with [`to_strive_json`] / [`strive_prompt_info`].
//!
//! # Layout
//! - [`objects`]: object reconstruction, merging, best view and missed-detection counts.
//! - [`rooms`]: room tracking over the growing map, doorways, frontier assignment (app. A.6).
//! - [`roomseg`]: room segmentation of an occupancy grid (app. A.2).
//! - [`category`]: naive-Bayes room categories from the HM3D object–room statistics.
//! - [`viewpoints`]: viewpoint nodes by coverage (app. B.2).
//! - [`graph`]: the assembled graph, its wire form and the decoder.
//! - [`json`]: the STRIVE JSON of Figure A.1 and the penalized distance (eq. 3.1).
//! - [`eval`]: the room segmentation benchmark (IPA maps) and label PNGs.
//! - [`checkpoint`]: the graph's memory saved to a file and restored after a restart.
//! - [`service`]: the thin process adapter ([`main`]), its config and topics.

pub mod category;
pub mod checkpoint;
pub mod eval;
pub mod graph;
pub mod json;
pub mod objects;
pub mod rooms;
pub mod roomseg;
pub mod service;
pub mod viewpoints;
pub mod walls;

pub use graph::{DecodeError, GraphEvent, GraphParams, SceneGraph, SceneGraphView, TaskInfo};
pub use json::{
    PromptContext, approx_tokens, penalized_distance, strive_prompt_info, to_strive_json,
};
pub use service::main;
