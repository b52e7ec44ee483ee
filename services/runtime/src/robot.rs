//! The robot's description every service reads (`configs/robots/*.toml`): footprint, motion limits,
//! sensor extrinsics and what terrain it crosses (thesis §B.1, §B.3). The simulator uses all of it,
//! sensor_ingest the extrinsics, the planner the footprint and limits.

use std::path::Path;

use serde::Deserialize;

use crate::config::{ConfigError, load_config};

/// Locomotion kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Locomotion {
    /// Differential drive: no lateral velocity.
    Wheeled,
    /// Legged, holonomic in the plane.
    Quadruped,
    /// Bipedal, holonomic in the plane, slow.
    Humanoid,
}

/// One robot.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Embodiment {
    pub name: String,
    pub locomotion: Locomotion,
    /// Radius of the circle that bounds the footprint.
    pub footprint_radius_m: f64,
    pub body_height_m: f64,
    pub max_speed_mps: f64,
    /// Lateral speed limit (0 for wheeled robots).
    pub max_lateral_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    pub max_accel_mps2: f64,
    pub max_yaw_accel_radps2: f64,
    /// Highest threshold or step it crosses (§B.1: the wheeled robot 2 cm).
    pub max_step_height_m: f64,
    pub climbs_stairs: bool,
    pub camera: CameraMount,
    pub lidar: LidarMount,
}

/// A pinhole camera rigidly mounted on the base.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMount {
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    /// Position of the optical centre in the base frame (x forward, y left, z up).
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    /// Downward tilt of the optical axis.
    pub pitch_down_deg: f64,
    pub min_depth_m: f64,
    pub max_depth_m: f64,
    pub rate_hz: f64,
}

/// A planar LiDAR rigidly mounted on the base.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarMount {
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub beams: u32,
    /// Angular coverage centred on forward (360 = full circle).
    pub fov_deg: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub rate_hz: f64,
}

impl CameraMount {
    /// Focal length in pixels from the horizontal field of view (square pixels).
    pub fn focal_px(&self) -> f64 {
        self.width as f64 / 2.0 / (self.hfov_deg.to_radians() / 2.0).tan()
    }
}

impl Embodiment {
    /// Loads and validates a robot file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let e: Self = load_config(Some(path), &[])?;
        e.validate(path)?;
        Ok(e)
    }

    /// Parses and validates robot TOML text (`file` names it in errors).
    pub fn parse(file: &Path, text: &str) -> Result<Self, ConfigError> {
        let e: Self = crate::config::parse_config(file, text, &[])?;
        e.validate(file)?;
        Ok(e)
    }

    fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let bad = |key: &str, message: &str| ConfigError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message: message.to_owned(),
        };
        // TOML reads `nan` and `inf` as numbers; a pose or a limit made of them poisons every
        // transform and check downstream without an error, so none is accepted.
        let finite = [
            ("body_height_m", self.body_height_m),
            ("max_lateral_speed_mps", self.max_lateral_speed_mps),
            ("max_step_height_m", self.max_step_height_m),
            ("camera.x_m", self.camera.x_m),
            ("camera.y_m", self.camera.y_m),
            ("camera.z_m", self.camera.z_m),
            ("camera.pitch_down_deg", self.camera.pitch_down_deg),
            ("camera.min_depth_m", self.camera.min_depth_m),
            ("lidar.x_m", self.lidar.x_m),
            ("lidar.y_m", self.lidar.y_m),
            ("lidar.z_m", self.lidar.z_m),
            ("lidar.fov_deg", self.lidar.fov_deg),
            ("lidar.min_range_m", self.lidar.min_range_m),
        ];
        for (key, v) in finite {
            if !v.is_finite() {
                return Err(bad(key, "must be a finite number"));
            }
        }
        let positive = [
            ("footprint_radius_m", self.footprint_radius_m),
            ("max_speed_mps", self.max_speed_mps),
            ("max_yaw_rate_radps", self.max_yaw_rate_radps),
            ("max_accel_mps2", self.max_accel_mps2),
            ("max_yaw_accel_radps2", self.max_yaw_accel_radps2),
            ("camera.hfov_deg", self.camera.hfov_deg),
            ("camera.rate_hz", self.camera.rate_hz),
            ("lidar.rate_hz", self.lidar.rate_hz),
            ("lidar.max_range_m", self.lidar.max_range_m),
            ("camera.max_depth_m", self.camera.max_depth_m),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, "must be a positive number"));
            }
        }
        if self.camera.hfov_deg >= 180.0 {
            return Err(bad("camera.hfov_deg", "must be below 180"));
        }
        // A subnormal field of view passes as positive but gives an infinite focal length.
        if !self.camera.focal_px().is_finite() {
            return Err(bad(
                "camera.hfov_deg",
                "too small: the focal length is infinite",
            ));
        }
        if self.camera.min_depth_m >= self.camera.max_depth_m {
            return Err(bad(
                "camera.min_depth_m",
                "must be below camera.max_depth_m",
            ));
        }
        if self.camera.width == 0 || self.camera.height == 0 || self.lidar.beams == 0 {
            return Err(bad("camera.width", "image and scan sizes must be non-zero"));
        }
        if self.locomotion == Locomotion::Wheeled && self.max_lateral_speed_mps != 0.0 {
            return Err(bad(
                "max_lateral_speed_mps",
                "a wheeled (differential drive) robot has none",
            ));
        }
        Ok(())
    }
}

/// The robots shipped in `configs/robots/`, embedded so that a run works from any directory.
pub const BUILTIN_ROBOTS: &[(&str, &str)] = &[
    (
        "wheeled",
        include_str!("../../../configs/robots/wheeled.toml"),
    ),
    (
        "quadruped",
        include_str!("../../../configs/robots/quadruped.toml"),
    ),
    (
        "humanoid",
        include_str!("../../../configs/robots/humanoid.toml"),
    ),
];

/// A robot by builtin name (`wheeled`) or by path to a TOML file.
pub fn resolve(spec: &str) -> Result<Embodiment, ConfigError> {
    if let Some((name, text)) = BUILTIN_ROBOTS.iter().find(|(n, _)| *n == spec) {
        return Embodiment::parse(Path::new(&format!("configs/robots/{name}.toml")), text);
    }
    Embodiment::load(Path::new(spec))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_robot_is_valid_and_the_wheeled_one_carries_the_thesis_camera() {
        for (name, _) in BUILTIN_ROBOTS {
            resolve(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let w = resolve("wheeled").unwrap();
        assert_eq!((w.camera.width, w.camera.height), (640, 480));
        assert_eq!(w.camera.hfov_deg, 79.0);
        assert_eq!(w.camera.z_m, 0.88);
        assert_eq!((w.camera.min_depth_m, w.camera.max_depth_m), (0.5, 5.0));
        assert!(
            (w.camera.focal_px() - 388.2).abs() < 0.5,
            "{}",
            w.camera.focal_px()
        );
        let h = resolve("humanoid").unwrap();
        assert!(h.camera.z_m > w.camera.z_m && h.max_speed_mps < w.max_speed_mps);
        let q = resolve("quadruped").unwrap();
        assert!(q.camera.z_m < w.camera.z_m && q.climbs_stairs);
    }

    #[test]
    fn a_wheeled_robot_with_lateral_speed_is_refused() {
        let text = BUILTIN_ROBOTS[0]
            .1
            .replace("max_lateral_speed_mps = 0.0", "max_lateral_speed_mps = 0.3");
        let err = Embodiment::parse(Path::new("w.toml"), &text).unwrap_err();
        assert!(err.to_string().contains("max_lateral_speed_mps"), "{err}");
    }
}
