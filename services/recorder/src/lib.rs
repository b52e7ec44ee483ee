//! The recorder service: subscribes zero-copy to the topics named in its config and writes them
//! into MCAP files that Foxglove and Lichtblick open (chunked, zstd, indexed, with a summary),
//! crash-tolerant: at most one flush period (≤ 1 s) is lost to a `kill -9`, and the `.part` file
//! it leaves is turned into a valid recording on the next start or by `seeker mcap recover`.
//!
//! # Layout
//! - [`config`]: the TOML settings and their validation.
//! - [`channels`]: which topics are known, their QoS, and the MCAP channel + schema of each.
//! - [`encode`]: seeker messages → Foxglove protobuf or JSON bytes (pure).
//! - [`writer`]: the MCAP writer, the `.part` → rename lifecycle and the bounded writer thread.
//! - [`read`]: `seeker mcap info`, full validation, and recovery of a crashed recording.
//! - [`ipc_record`]: the byte-exact `replay/<topic>` channels.
//! - [`service`]: the process adapter (`seeker service recorder`).
//! - [`replay`]: `seeker service replay`, which publishes a recording into a fresh pipeline.
//! - [`import`]: Foxglove-schema (and ROS 1 `/tf`) channels of recordings made elsewhere →
//!   seeker's raw sensor messages, for the replay; [`cdr`]: the ROS 2 (rosbag2) messages it
//!   takes.

pub mod cdr;
pub mod channels;
pub mod config;
pub mod encode;
pub mod encode_nav;
pub mod import;
pub mod ipc_record;
pub mod read;
pub mod replay;
pub mod service;
pub mod writer;

pub use config::Config;
pub use service::main;
