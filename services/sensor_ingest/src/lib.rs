//! sensor_ingest: raw sensor streams in, validated, time-aligned, posed frames out.
//!
//! Each camera frame, scan and odometry message is checked (size, stamp order, stamps in the
//! future, invalid samples, pose jumps, detection boxes and confidences), posed by interpolating
//! the odometry history at its capture time and composing with the robot's sensor extrinsics
//! (thesis §C.7), and republished under `sensor/*`. Drops are counted per reason and warned about
//! at a bounded rate. Besides the live `raw/*` topics, a CARMEN laser log can be replayed through
//! the same path.
//!
//! # Layout
//! - [`config`]: the typed, validated TOML config.
//! - [`frames`]: frame conventions and the camera / LiDAR extrinsics.
//! - [`pose_history`]: the bounded, interpolating odometry pose history.
//! - [`validate`]: pure checks and the drop reasons and counters.
//! - [`ingest`]: the per-stream pipeline (validate, pose, write the output payload).
//! - [`carmen`]: the CARMEN log parser.
//! - [`replay`]: pacing a CARMEN log and turning its records into raw messages.
//! - [`topics`]: topic names and QoS.
//! - [`service`]: the thin process adapter ([`main`]).

pub mod carmen;
pub mod config;
pub mod frames;
pub mod ingest;
pub mod pose_history;
pub mod replay;
pub mod service;
pub mod topics;
pub mod validate;

pub use config::{Config, Source};
pub use ingest::{Ingest, Stream};
pub use service::{Outcome, ServiceError, main, run};
pub use validate::{DropCounters, DropReason};
