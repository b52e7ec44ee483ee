//! Benchmarks behind `seeker bench <what>`. Each prints a readable table and, with `--json`, one
//! object `{"bench", "results": [{name, unit, p50, p99, max, …}], "ratios": [{name, value}]}`.
//!
//! # Layout
//! - [`ipc`]: one-way latency of large payloads between two real processes, zero-copy (WaitSet
//!   wake-up and low-latency spin) against a Unix domain socket, side by side.
//! - [`ingest`]: sensor_ingest's per-frame cost and CARMEN replay speed, without IPC.
//! - [`record`]: the recorder's cost of recording the default topics, as a share of one core.
//! - [`mapping`]: bev_mapper update, frontier and crop costs against the thesis and a naive baseline.
//! - [`graph`]: scene_graph frame update, room segmentation and STRIVE JSON export costs.
//! - [`sim`]: rendering cost of the simulated camera, detector and LiDAR.
//! - [`vlm`]: VLM query build and prior answer costs, and the robot's wait under the SysNav latency
//!   model with and without prefetching.
//! - [`report`]: the common result shape.

pub mod graph;
pub mod ingest;
pub mod ipc;
pub mod mapping;
pub mod record;
pub mod report;
pub mod sim;
pub mod vlm;
