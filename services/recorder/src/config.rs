//! The recorder's TOML configuration, validated once into [`Resolved`] values.

use std::path::{Path, PathBuf};
use std::time::Duration;

use seeker_runtime::ConfigError;
use serde::Deserialize;

use crate::channels::{TopicKind, kind_of};
use crate::ipc_record::{DEFAULT_REPLAY_TOPICS, IpcType};

/// Recorder configuration (`[services.recorder.settings]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Directory the recordings go to; created if missing. A relative path is inside the run's
    /// output directory (`seeker run --out`) when it has one, else in the working directory.
    pub out_dir: PathBuf,
    /// File name stem: the recording is `<out_dir>/<name>.mcap` (`<name>-1.mcap`, … if taken).
    pub name: String,
    /// Topics to record; each must be one the recorder knows a schema for (see `channels`).
    pub topics: Vec<String>,
    /// Topics also recorded byte for byte on `replay/<topic>` channels, for `seeker replay`
    /// (see `ipc_record`); empty: the recording cannot be replayed.
    pub replay_topics: Vec<String>,
    /// Depth images keep every n-th pixel of every n-th row (1 = full resolution).
    pub depth_decimation: u32,
    /// Longest time written data may sit in memory before it is flushed to the file.
    pub flush_period_ms: u64,
    /// Also `fsync` on every flush, so a power cut (not only a crash) loses at most one period.
    pub fsync: bool,
    /// Messages queued between the subscribers and the writer thread; beyond it they are dropped.
    pub queue_capacity: usize,
    /// Uncompressed size at which a chunk is closed even before the flush period.
    pub chunk_size_bytes: u64,
    /// zstd level (1 = fastest; the recorder must stay a small share of one core).
    pub zstd_level: u32,
    /// A file that reaches this size (MiB) is finished and the recording continues in the next
    /// (`<name>-1.mcap`, …); 0 keeps one file.
    pub max_file_mb: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            out_dir: PathBuf::from("recordings"),
            name: "seeker".into(),
            topics: DEFAULT_TOPICS.iter().map(|t| (*t).to_owned()).collect(),
            replay_topics: DEFAULT_REPLAY_TOPICS
                .iter()
                .map(|t| (*t).to_owned())
                .collect(),
            depth_decimation: 2,
            flush_period_ms: 500,
            fsync: false,
            queue_capacity: 256,
            chunk_size_bytes: 4 * 1024 * 1024,
            zstd_level: 1,
            max_file_mb: 0.0,
        }
    }
}

/// What the recorder records when its config names no topics: the validated sensor streams, the
/// simulator's ground truth, the clock and the system topics.
pub const DEFAULT_TOPICS: &[&str] = &[
    "sensor/depth",
    "sensor/rgb",
    "sensor/scan",
    "sensor/odom",
    "sensor/detections",
    "sim/truth_pose",
    "mission/task",
    "map/frontiers",
    "map/crop",
    "graph/scene",
    "graph/events",
    "vlm/request",
    "vlm/answer",
    "vlm/log",
    "decision/waypoint",
    "decision/goal",
    "mission/status",
    "sys/clock",
    "sys/profile",
    "sys/trace",
    "sys/log",
    "sys/heartbeat",
];

/// Each entry of the list `key` with what `lookup` says of it; an unknown or repeated entry is
/// an error naming its index.
fn resolve_list<T>(
    file: &Path,
    key: &str,
    list: &[String],
    lookup: impl Fn(&str) -> Option<T>,
    unknown: &str,
) -> Result<Vec<(String, T)>, ConfigError> {
    let mut out: Vec<(String, T)> = Vec::with_capacity(list.len());
    for (i, t) in list.iter().enumerate() {
        let invalid = |message: String| ConfigError::Invalid {
            file: file.to_owned(),
            key: format!("{key}.{i}"),
            message,
        };
        let Some(v) = lookup(t) else {
            return Err(invalid(format!("{t:?}: {unknown}")));
        };
        if out.iter().any(|(seen, _)| seen == t) {
            return Err(invalid(format!("{t:?}: listed twice")));
        }
        out.push((t.clone(), v));
    }
    Ok(out)
}

/// A validated configuration.
#[derive(Debug, Clone)]
pub struct Resolved {
    pub out_dir: PathBuf,
    pub name: String,
    pub topics: Vec<(String, TopicKind)>,
    pub replay_topics: Vec<(String, IpcType)>,
    pub depth_decimation: u32,
    pub flush_period: Duration,
    pub fsync: bool,
    pub queue_capacity: usize,
    pub chunk_size_bytes: u64,
    pub zstd_level: u32,
    /// Rotation size in bytes (0 = never).
    pub max_file_bytes: u64,
}

impl Config {
    /// Checks every rule; errors name `file` and the key.
    pub fn resolve(&self, file: &Path) -> Result<Resolved, ConfigError> {
        let invalid = |key: &str, message: String| ConfigError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message,
        };
        if self.name.is_empty() || self.name.contains('/') {
            return Err(invalid(
                "name",
                format!("{:?}: must be a non-empty file name without `/`", self.name),
            ));
        }
        let topics = resolve_list(
            file,
            "topics",
            &self.topics,
            kind_of,
            "no schema known for this topic",
        )?;
        let replay_topics = resolve_list(
            file,
            "replay_topics",
            &self.replay_topics,
            IpcType::of_topic,
            "not a topic a replay publishes",
        )?;
        if self.depth_decimation == 0 {
            return Err(invalid("depth_decimation", "must be at least 1".into()));
        }
        // A flush period over a second would break the promise of losing at most one second.
        if !(10..=1000).contains(&self.flush_period_ms) {
            return Err(invalid(
                "flush_period_ms",
                format!("{}: must be within 10..=1000", self.flush_period_ms),
            ));
        }
        if self.queue_capacity == 0 {
            return Err(invalid("queue_capacity", "must be at least 1".into()));
        }
        if !(1..=22).contains(&self.zstd_level) {
            return Err(invalid(
                "zstd_level",
                format!("{}: must be within 1..=22", self.zstd_level),
            ));
        }
        // A file smaller than a chunk would rotate on every flush.
        let min_mb = (self.chunk_size_bytes.max(1024) as f64) / (1024.0 * 1024.0);
        if !(self.max_file_mb == 0.0
            || (self.max_file_mb.is_finite() && self.max_file_mb >= min_mb))
        {
            return Err(invalid(
                "max_file_mb",
                format!(
                    "{}: must be 0 (one file) or at least one chunk ({min_mb:.2} MiB)",
                    self.max_file_mb
                ),
            ));
        }
        Ok(Resolved {
            out_dir: self.out_dir.clone(),
            name: self.name.clone(),
            topics,
            replay_topics,
            depth_decimation: self.depth_decimation,
            flush_period: Duration::from_millis(self.flush_period_ms),
            fsync: self.fsync,
            queue_capacity: self.queue_capacity,
            chunk_size_bytes: self.chunk_size_bytes.max(1024),
            zstd_level: self.zstd_level,
            max_file_bytes: (self.max_file_mb * 1024.0 * 1024.0) as u64,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_runtime::config::parse_config;

    #[test]
    fn the_default_config_resolves_to_the_default_topics() {
        let r = Config::default().resolve(Path::new("x.toml")).unwrap();
        assert_eq!(r.topics.len(), DEFAULT_TOPICS.len());
    }

    #[test]
    fn an_unknown_topic_is_refused_naming_its_key() {
        let cfg: Config = parse_config(
            Path::new("rec.toml"),
            "topics = [\"sensor/odom\", \"no/such\"]",
            &[],
        )
        .unwrap();
        let msg = cfg.resolve(Path::new("rec.toml")).unwrap_err().to_string();
        assert!(msg.contains("topics.1") && msg.contains("no/such"), "{msg}");
    }

    #[test]
    fn a_flush_period_over_a_second_is_refused() {
        let cfg = Config {
            flush_period_ms: 5000,
            ..Config::default()
        };
        assert!(cfg.resolve(Path::new("rec.toml")).is_err());
    }
}
