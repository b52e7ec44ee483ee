//! The service's typed configuration (`configs/services/sensor_ingest.toml`), validated once.

use std::path::Path;

use seeker_runtime::ConfigError;
use serde::Deserialize;

/// Where raw sensor data comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The live `raw/*` topics of the simulator or the robot's drivers.
    #[default]
    Topics,
    /// A CARMEN laser log replayed into `sensor/scan` and `sensor/odom`.
    Carmen,
}

/// Most odometry poses `pose_history_len` may keep.
pub const MAX_POSE_HISTORY_LEN: usize = 100_000;

/// sensor_ingest configuration; every key has a default, units are in the names.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Robot description: a builtin name (`wheeled`) or a path to a robot TOML.
    pub robot: String,
    /// Where raw data comes from.
    pub source: Source,
    /// CARMEN log (`*.log.gz` or plain text) for `source = "carmen"`.
    pub carmen_log: String,
    /// Replay speed as a multiple of real time; 0 replays as fast as possible.
    pub replay_speed: f64,
    /// End the run (exit code 0) once the CARMEN log is replayed.
    pub end_run_at_eof: bool,
    /// Ranges at or above this are "no return" in CARMEN logs (SICK LMS: 81.9 m).
    pub carmen_range_max_m: f32,
    /// Largest share of invalid (NaN, infinite, negative) depths or ranges a frame may carry.
    pub max_invalid_fraction: f64,
    /// How far a stamp may lie ahead of the run clock before the frame is dropped as "future".
    pub future_tolerance_ms: f64,
    /// Odometry implying a speed above this is a pose jump and is dropped.
    pub odom_max_speed_mps: f64,
    /// Distance added to `odom_max_speed_mps · dt` before a step counts as a jump: absorbs
    /// timestamp jitter between closely spaced odometry messages (CARMEN logs: ~1 ms apart).
    pub odom_jump_slack_m: f64,
    /// After this many consecutive jumps the new pose is believed (relocalisation) and the history
    /// restarts from it; 0 never believes a jump.
    pub odom_jump_reset_after: u32,
    /// Odometry poses kept for interpolation.
    pub pose_history_len: usize,
    /// A frame stamped after the newest odometry by at most this much takes the newest pose;
    /// later than that it is dropped as "no pose".
    pub pose_tolerance_ms: f64,
    /// Keep only LiDAR beams inside the camera's horizontal field of view (others become NaN).
    pub scan_camera_sector_only: bool,
    /// Most drop warnings per reason per second; the rest are only counted.
    pub warnings_per_second: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            robot: "wheeled".into(),
            source: Source::Topics,
            carmen_log: String::new(),
            replay_speed: 1.0,
            end_run_at_eof: true,
            carmen_range_max_m: 81.0,
            max_invalid_fraction: 0.5,
            future_tolerance_ms: 50.0,
            odom_max_speed_mps: 3.0,
            odom_jump_slack_m: 0.1,
            odom_jump_reset_after: 10,
            pose_history_len: 256,
            pose_tolerance_ms: 100.0,
            scan_camera_sector_only: false,
            warnings_per_second: 2,
        }
    }
}

impl Config {
    /// Checks ranges and relations between keys; `file` names the config in errors.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let bad = |key: &str, message: &str| ConfigError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message: message.to_owned(),
        };
        if !(self.replay_speed.is_finite() && self.replay_speed >= 0.0) {
            return Err(bad(
                "replay_speed",
                "must be a number ≥ 0 (0 = as fast as possible)",
            ));
        }
        if !(0.0..=1.0).contains(&self.max_invalid_fraction) {
            return Err(bad("max_invalid_fraction", "must lie in [0, 1]"));
        }
        let non_negative = [
            ("future_tolerance_ms", self.future_tolerance_ms),
            ("odom_jump_slack_m", self.odom_jump_slack_m),
            ("pose_tolerance_ms", self.pose_tolerance_ms),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, "must be a finite number ≥ 0"));
            }
        }
        if !(self.odom_max_speed_mps.is_finite() && self.odom_max_speed_mps > 0.0) {
            return Err(bad("odom_max_speed_mps", "must be a positive number"));
        }
        if !(self.carmen_range_max_m.is_finite() && self.carmen_range_max_m > 0.0) {
            return Err(bad("carmen_range_max_m", "must be a positive number"));
        }
        if self.pose_history_len < 2 {
            return Err(bad("pose_history_len", "must be at least 2 to interpolate"));
        }
        // The history is allocated up front: an absurd length fails the allocation at start.
        if self.pose_history_len > MAX_POSE_HISTORY_LEN {
            return Err(bad(
                "pose_history_len",
                "must be at most 100000 (over 15 min of odometry at 100 Hz)",
            ));
        }
        if self.source == Source::Carmen && self.carmen_log.is_empty() {
            return Err(bad("carmen_log", "required when source = \"carmen\""));
        }
        Ok(())
    }

    /// `future_tolerance_ms` in nanoseconds.
    pub fn future_tolerance_ns(&self) -> u64 {
        ms_to_ns(self.future_tolerance_ms)
    }

    /// `pose_tolerance_ms` in nanoseconds.
    pub fn pose_tolerance_ns(&self) -> u64 {
        ms_to_ns(self.pose_tolerance_ms)
    }
}

fn ms_to_ns(ms: f64) -> u64 {
    (ms * 1e6).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_runtime::config::parse_config;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        let c: Config = parse_config(Path::new("ingest.toml"), text, &[])?;
        c.validate(Path::new("ingest.toml"))?;
        Ok(c)
    }

    #[test]
    fn an_empty_file_gives_valid_defaults() {
        assert_eq!(parse("").unwrap(), Config::default());
    }

    #[test]
    fn the_shipped_config_file_parses_to_the_defaults() {
        let text = include_str!("../../../configs/services/sensor_ingest.toml");
        assert_eq!(parse(text).unwrap(), Config::default());
    }

    #[test]
    fn out_of_range_values_are_refused_naming_the_key() {
        for (text, key) in [
            ("max_invalid_fraction = 1.5", "max_invalid_fraction"),
            ("replay_speed = -1.0", "replay_speed"),
            ("odom_max_speed_mps = 0.0", "odom_max_speed_mps"),
            ("pose_history_len = 1", "pose_history_len"),
            ("future_tolerance_ms = nan", "future_tolerance_ms"),
            ("source = \"carmen\"", "carmen_log"),
        ] {
            match parse(text) {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: expected Invalid, got {other:?}"),
            }
        }
    }

    #[test]
    fn an_unknown_key_is_refused() {
        assert!(matches!(
            parse("max_invalid = 0.2"),
            Err(ConfigError::Key { .. })
        ));
    }
}
