//! The service's typed settings (`[services.local_planner] settings`), validated into
//! [`PlannerParams`] together with the embodiment.

use std::path::Path;

use seeker_runtime::ConfigError;
use seeker_runtime::robot::Embodiment;
use serde::Deserialize;

use crate::astar::SnapParams;
use crate::controller::{Limits, TrackParams};
use crate::costmap::CostParams;
use crate::planner::PlannerParams;

/// Settings of the local planner.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Builtin robot name or path to a robot TOML (footprint and motion limits).
    pub robot: String,
    /// Control (and status) period on the run clock.
    pub control_period_ms: u64,
    /// Replan at least this often while driving.
    pub replan_period_ms: u64,
    /// Zero velocity when the newest map is older than this.
    pub max_map_age_ms: u64,
    /// Zero velocity when the newest pose is older than this.
    pub max_pose_age_ms: u64,
    /// Added to the footprint radius for the lethal inflation.
    pub inflation_margin_m: f64,
    /// Soft cost band beyond the inflation, and its cost at the inner edge.
    pub soft_band_m: f64,
    pub soft_cost: f64,
    /// Extra cost per metre through unknown cells.
    pub unknown_cost: f64,
    pub start_snap_m: f64,
    pub goal_snap_m: f64,
    pub lookahead_m: f64,
    pub rotate_in_place_deg: f64,
    /// Tolerance of waypoints that carry none.
    pub default_tolerance_m: f64,
    pub yaw_tolerance_deg: f64,
    /// Horizon of the swept collision check.
    pub collision_horizon_s: f64,
    pub stop_margin_m: f64,
    pub escape_speed_mps: f64,
    /// Blocked this long (a predicted contact within the stop margin), the robot backs off.
    pub recover_after_ms: u64,
    /// How far one back-off moves the robot away from what blocks it.
    pub escape_distance_m: f64,
    /// Back-offs per waypoint before the planner reports it unreachable (NO_PATH).
    pub max_escapes: u32,
    /// Commanded to move this long without moving, the robot marks a contact the map does not
    /// hold and backs off it (0 = off).
    pub stall_after_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            robot: "wheeled".into(),
            control_period_ms: 50,
            replan_period_ms: 1000,
            max_map_age_ms: 500,
            max_pose_age_ms: 200,
            inflation_margin_m: 0.02,
            soft_band_m: 0.3,
            soft_cost: 2.0,
            unknown_cost: 1.0,
            start_snap_m: 0.5,
            goal_snap_m: 1.5,
            lookahead_m: 0.6,
            rotate_in_place_deg: 50.0,
            default_tolerance_m: 0.3,
            yaw_tolerance_deg: 10.0,
            collision_horizon_s: 1.0,
            stop_margin_m: 0.05,
            escape_speed_mps: 0.1,
            recover_after_ms: 1000,
            escape_distance_m: 0.15,
            max_escapes: 3,
            stall_after_ms: 1500,
        }
    }
}

impl Config {
    /// Checks ranges and combines the settings with the robot into planner parameters.
    pub fn resolve(&self, robot: &Embodiment, file: &Path) -> Result<PlannerParams, ConfigError> {
        let bad = |key: &str, message: &str| ConfigError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message: message.to_owned(),
        };
        for (key, v) in [
            ("control_period_ms", self.control_period_ms),
            ("replan_period_ms", self.replan_period_ms),
            ("max_map_age_ms", self.max_map_age_ms),
            ("max_pose_age_ms", self.max_pose_age_ms),
        ] {
            if v == 0 {
                return Err(bad(key, "must be positive"));
            }
        }
        if self.control_period_ms > 200 {
            return Err(bad(
                "control_period_ms",
                "must be at most 200 (a stale input must stop the robot within 200 ms)",
            ));
        }
        for (key, v) in [
            ("lookahead_m", self.lookahead_m),
            ("default_tolerance_m", self.default_tolerance_m),
            ("collision_horizon_s", self.collision_horizon_s),
            ("rotate_in_place_deg", self.rotate_in_place_deg),
            ("yaw_tolerance_deg", self.yaw_tolerance_deg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, "must be a positive number"));
            }
        }
        for (key, v) in [
            ("inflation_margin_m", self.inflation_margin_m),
            ("soft_band_m", self.soft_band_m),
            ("soft_cost", self.soft_cost),
            ("unknown_cost", self.unknown_cost),
            ("start_snap_m", self.start_snap_m),
            ("goal_snap_m", self.goal_snap_m),
            ("stop_margin_m", self.stop_margin_m),
            ("escape_speed_mps", self.escape_speed_mps),
            ("escape_distance_m", self.escape_distance_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, "must be a non-negative number"));
            }
        }
        let ms = 1_000_000u64;
        Ok(PlannerParams {
            cost: CostParams {
                inflation_radius_m: robot.footprint_radius_m + self.inflation_margin_m,
                soft_band_m: self.soft_band_m,
                soft_cost: self.soft_cost,
                unknown_cost: self.unknown_cost,
                ..CostParams::default()
            },
            snap: SnapParams {
                start_snap_m: self.start_snap_m,
                goal_snap_m: self.goal_snap_m,
            },
            track: TrackParams {
                lookahead_m: self.lookahead_m,
                rotate_in_place_rad: self.rotate_in_place_deg.to_radians(),
                ..TrackParams::default()
            },
            limits: Limits {
                max_speed_mps: robot.max_speed_mps,
                max_yaw_rate_radps: robot.max_yaw_rate_radps,
                max_accel_mps2: robot.max_accel_mps2,
                max_yaw_accel_radps2: robot.max_yaw_accel_radps2,
            },
            footprint_radius_m: robot.footprint_radius_m,
            max_map_age_ns: self.max_map_age_ms * ms,
            max_pose_age_ns: self.max_pose_age_ms * ms,
            replan_period_ns: self.replan_period_ms * ms,
            default_tolerance_m: self.default_tolerance_m,
            yaw_tolerance_rad: self.yaw_tolerance_deg.to_radians(),
            collision_horizon_s: self.collision_horizon_s,
            stop_margin_m: self.stop_margin_m,
            escape_speed_mps: self.escape_speed_mps,
            recover_after_ns: self.recover_after_ms * ms,
            escape_distance_m: self.escape_distance_m,
            max_escapes: self.max_escapes,
            stall_after_ns: self.stall_after_ms * ms,
            control_dt_s: self.control_period_ms as f64 / 1e3,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_runtime::config::parse_config;
    use seeker_runtime::robot;

    fn resolve(text: &str) -> Result<PlannerParams, ConfigError> {
        let c: Config = parse_config(Path::new("lp.toml"), text, &[])?;
        c.resolve(&robot::resolve("wheeled").unwrap(), Path::new("lp.toml"))
    }

    #[test]
    fn defaults_take_footprint_and_limits_from_the_robot() {
        let r = robot::resolve("wheeled").unwrap();
        let p = resolve("").unwrap();
        assert!((p.cost.inflation_radius_m - r.footprint_radius_m - 0.02).abs() < 1e-12);
        assert_eq!(p.limits.max_speed_mps, r.max_speed_mps);
        assert_eq!(p.max_pose_age_ns, 200_000_000);
        assert_eq!(p.max_map_age_ns, 500_000_000);
    }

    #[test]
    fn bad_values_and_unknown_keys_name_their_key() {
        for (text, key) in [
            ("max_pose_age_ms = 0", "max_pose_age_ms"),
            ("control_period_ms = 500", "control_period_ms"),
            ("lookahead_m = -1.0", "lookahead_m"),
            ("goal_snap_m = nan", "goal_snap_m"),
        ] {
            match resolve(text) {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        assert!(matches!(
            resolve("max_age_ms = 5"),
            Err(ConfigError::Key { .. })
        ));
    }
}
