//! The service config (`[services.candidate_ranker] settings`), validated once into
//! [`RankerParams`] and a policy.

use std::path::Path;

use seeker_runtime::ConfigError;
use serde::Deserialize;

use crate::coverage::CoverageParams;
use crate::grid::FieldParams;
use crate::policy::{IntentNav, NearestFrontier, Policy, RandomFrontier, Strive, SysNav};
use crate::ranker::RankerParams;
use crate::targets::TargetParams;

/// Which policy decides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyKind {
    /// Classical frontier exploration: the nearest frontier by path distance.
    NearestFrontier,
    /// A seeded random frontier.
    RandomFrontier,
    /// IntentNav: the VLM picks a candidate id (§5.2).
    Intentnav,
    /// SysNav: rooms as decision units, in-room coverage (§4.2.2).
    Sysnav,
    /// STRIVE: room selection with penalized distance, viewpoint exploration (§3.3.2).
    Strive,
}

/// SysNav in-room coverage settings (§4.2.2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SysNavConfig {
    /// Pose candidates sampled per room.
    pub samples: usize,
    /// A pose candidate is kept while it would uncover at least this many cells (δ).
    pub min_gain_cells: u32,
    /// Sensor range and field of view the coverage score ray-casts with.
    pub view_range_m: f32,
    pub hfov_deg: f32,
    /// Stochastic sampling + TSP restarts, the shortest tour kept (§4.2.2: K = 5).
    pub restarts: usize,
    /// Keep a NEXT_ROOM prefetch in hand (asked again when the rooms on offer change) once at
    /// most this many viewpoints remain in the room (§B.4).
    pub prefetch_below_viewpoints: usize,
}

impl Default for SysNavConfig {
    fn default() -> Self {
        Self {
            samples: 60,
            min_gain_cells: 40,
            view_range_m: 3.0,
            hfov_deg: 79.0,
            restarts: 5,
            prefetch_below_viewpoints: 1,
        }
    }
}

/// STRIVE settings (§3.3.2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StriveConfig {
    /// T_max of eq. 3.1 when the task has no time budget, seconds.
    pub default_budget_s: f32,
    /// A viewpoint this close to the path counts as crossed (n_j of eq. 3.1): d_cover / 2.
    pub path_viewpoint_radius_m: f32,
}

impl Default for StriveConfig {
    fn default() -> Self {
        Self {
            default_budget_s: 300.0,
            path_viewpoint_radius_m: 0.75,
        }
    }
}

/// The candidate_ranker config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub policy: PolicyKind,
    /// Seed of the random policies and of SysNav's sampling.
    pub seed: u64,
    /// Robot description (footprint radius dilates obstacles for path distances).
    pub robot: String,
    pub trigger_remaining_m: f32,
    pub requery_period_s: f32,
    /// The trigger grows with the VLM's latency up to this distance (0 = fixed trigger).
    pub trigger_lead_max_m: f32,
    pub vlm_timeout_ms: u64,
    pub max_idle_wait_ms: u64,
    /// Drive the geometric fallback while a question asked with nothing to drive is in flight.
    pub drive_while_asking: bool,
    pub vlm_absent_after: u32,
    pub explore_tolerance_m: f32,
    pub approach_tolerance_m: f32,
    /// Nearest-frontier hysteresis: the current frontier is kept while at most this much farther.
    pub hysteresis_m: f32,
    /// Path distances: period, window edge around the robot, cost of unknown cells.
    pub distance_period_ms: u64,
    pub distance_window_m: f32,
    /// Cell size of the distance field (map cells are merged up to it).
    pub distance_cell_m: f32,
    pub unknown_cost: f32,
    pub unreachable_block_s: f32,
    /// A frontier beside an enclosed unknown pocket of at most this area (m²) is offered to the
    /// VLM as an inner frontier (unseen floor behind furniture, app. A.6); 0 marks none.
    pub inner_pocket_max_m2: f32,
    /// An EXPLORE waypoint the robot drives towards without getting 0.3 m closer for this long
    /// is given up like an unreachable one (the robot is stuck or circling).
    pub stuck_s: f32,
    /// Decide only once a task arrived on `mission/task`; false explores from the start.
    pub wait_for_task: bool,
    /// Turns of the panoramic sweep in place that opens every episode (§5.3's opening sweep);
    /// 0 = none.
    pub opening_sweep_turns: u32,
    /// Detection buffer (§C.4: 2 of 3), persistence (N_miss), fallback commit confidence.
    pub detection_window: usize,
    pub detection_required: usize,
    pub max_missed: u32,
    pub fallback_confidence: f32,
    /// How far inside the 1 m success radius of the mapped box a stop ends (the box's error).
    pub stop_margin_m: f32,
    /// Period of the decision timer (deadlines, the 5 s trigger).
    pub tick_ms: u64,
    pub sysnav: SysNavConfig,
    pub strive: StriveConfig,
}

impl Default for Config {
    fn default() -> Self {
        let r = RankerParams::default();
        let t = TargetParams::default();
        Self {
            policy: PolicyKind::Intentnav,
            seed: 1,
            robot: "wheeled".into(),
            trigger_remaining_m: r.trigger_remaining_m,
            requery_period_s: r.requery_period_s,
            trigger_lead_max_m: r.trigger_lead_max_m,
            vlm_timeout_ms: r.vlm_timeout_ms,
            max_idle_wait_ms: r.max_idle_wait_ms,
            drive_while_asking: r.drive_while_asking,
            vlm_absent_after: r.vlm_absent_after,
            explore_tolerance_m: r.explore_tolerance_m,
            approach_tolerance_m: r.approach_tolerance_m,
            hysteresis_m: 1.0,
            distance_period_ms: r.distance_period_ms,
            distance_window_m: 24.0,
            distance_cell_m: 0.1,
            unknown_cost: r.field.unknown_cost,
            unreachable_block_s: r.unreachable_block_s,
            inner_pocket_max_m2: r.inner_pocket_max_m2,
            stuck_s: r.stuck_s,
            wait_for_task: r.wait_for_task,
            opening_sweep_turns: r.opening_sweep_turns,
            detection_window: t.window,
            detection_required: t.required,
            max_missed: t.max_missed,
            fallback_confidence: t.fallback_confidence,
            stop_margin_m: t.stop_margin_m,
            tick_ms: 100,
            sysnav: SysNavConfig::default(),
            strive: StriveConfig::default(),
        }
    }
}

impl Config {
    /// Checks ranges and relations; `file` names the config in errors.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let bad = |key: &str, message: &str| {
            Err(ConfigError::Invalid {
                file: file.to_owned(),
                key: key.to_owned(),
                message: message.to_owned(),
            })
        };
        let positive = |v: f32| v.is_finite() && v > 0.0;
        for (key, v) in [
            ("trigger_remaining_m", self.trigger_remaining_m),
            ("requery_period_s", self.requery_period_s),
            ("explore_tolerance_m", self.explore_tolerance_m),
            ("approach_tolerance_m", self.approach_tolerance_m),
            ("distance_window_m", self.distance_window_m),
            ("distance_cell_m", self.distance_cell_m),
            ("stuck_s", self.stuck_s),
            ("sysnav.view_range_m", self.sysnav.view_range_m),
            ("strive.default_budget_s", self.strive.default_budget_s),
        ] {
            if !positive(v) {
                return bad(key, "must be a positive number");
            }
        }
        if !(self.hysteresis_m.is_finite() && self.hysteresis_m >= 0.0) {
            return bad("hysteresis_m", "must be zero or positive");
        }
        if !(self.trigger_lead_max_m.is_finite() && self.trigger_lead_max_m >= 0.0) {
            return bad("trigger_lead_max_m", "must be zero (off) or positive");
        }
        if !(self.unknown_cost.is_finite() && self.unknown_cost >= 1.0) {
            return bad(
                "unknown_cost",
                "must be at least 1 (the cost of a free cell)",
            );
        }
        if self.vlm_timeout_ms == 0 || self.tick_ms == 0 || self.distance_period_ms == 0 {
            return bad(
                "vlm_timeout_ms",
                "vlm_timeout_ms, tick_ms and distance_period_ms must be positive",
            );
        }
        if self.detection_window == 0
            || self.detection_required == 0
            || self.detection_required > self.detection_window
        {
            return bad("detection_required", "must lie in 1..=detection_window");
        }
        if !(0.0..=1.0).contains(&self.fallback_confidence) {
            return bad("fallback_confidence", "must lie in [0, 1]");
        }
        // The stop needs at least 0.1 m of tolerance inside the success radius.
        if !(0.0..=0.8).contains(&self.stop_margin_m) {
            return bad("stop_margin_m", "must lie in [0, 0.8] m");
        }
        if self.opening_sweep_turns == 1 || self.opening_sweep_turns > 36 {
            return bad(
                "opening_sweep_turns",
                "must be 0 (no sweep) or lie in 2..=36",
            );
        }
        if self.max_missed == 0 {
            return bad("max_missed", "must be at least 1");
        }
        if !(self.sysnav.hfov_deg > 0.0 && self.sysnav.hfov_deg <= 360.0) {
            return bad("sysnav.hfov_deg", "must lie in (0, 360]");
        }
        if self.sysnav.restarts == 0 || self.sysnav.samples == 0 {
            return bad(
                "sysnav.restarts",
                "sysnav.restarts and sysnav.samples must be at least 1",
            );
        }
        Ok(())
    }

    /// The decision-cycle parameters.
    pub fn params(&self) -> RankerParams {
        RankerParams {
            trigger_remaining_m: self.trigger_remaining_m,
            requery_period_s: self.requery_period_s,
            trigger_lead_max_m: self.trigger_lead_max_m,
            vlm_timeout_ms: self.vlm_timeout_ms,
            max_idle_wait_ms: self.max_idle_wait_ms,
            drive_while_asking: self.drive_while_asking,
            vlm_absent_after: self.vlm_absent_after,
            explore_tolerance_m: self.explore_tolerance_m,
            approach_tolerance_m: self.approach_tolerance_m,
            distance_period_ms: self.distance_period_ms,
            unreachable_block_s: self.unreachable_block_s,
            inner_pocket_max_m2: self.inner_pocket_max_m2,
            stuck_s: self.stuck_s,
            wait_for_task: self.wait_for_task,
            opening_sweep_turns: self.opening_sweep_turns,
            field: FieldParams {
                unknown_cost: self.unknown_cost,
                ..FieldParams::default()
            },
            target: TargetParams {
                window: self.detection_window,
                required: self.detection_required,
                max_missed: self.max_missed,
                fallback_confidence: self.fallback_confidence,
                stop_margin_m: self.stop_margin_m,
                ..TargetParams::default()
            },
            ..RankerParams::default()
        }
    }

    /// The configured policy.
    pub fn build_policy(&self) -> Box<dyn Policy> {
        match self.policy {
            PolicyKind::NearestFrontier => Box::new(NearestFrontier::new(self.hysteresis_m)),
            PolicyKind::RandomFrontier => Box::new(RandomFrontier::new(self.seed)),
            PolicyKind::Intentnav => Box::new(IntentNav::new(self.hysteresis_m)),
            PolicyKind::Sysnav => Box::new(SysNav::new(
                CoverageParams {
                    samples: self.sysnav.samples,
                    min_gain_cells: self.sysnav.min_gain_cells,
                    range_m: self.sysnav.view_range_m,
                    hfov_rad: self.sysnav.hfov_deg.to_radians(),
                    restarts: self.sysnav.restarts,
                },
                self.sysnav.prefetch_below_viewpoints,
                self.seed,
                self.hysteresis_m,
            )),
            PolicyKind::Strive => Box::new(Strive::new(
                self.strive.default_budget_s,
                self.strive.path_viewpoint_radius_m,
                self.hysteresis_m,
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_runtime::config::parse_config;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        let c: Config = parse_config(Path::new("ranker.toml"), text, &[])?;
        c.validate(Path::new("ranker.toml"))?;
        Ok(c)
    }

    #[test]
    fn an_empty_config_is_intentnav_with_the_seed_parameters() {
        let c = parse("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.policy, PolicyKind::Intentnav);
        assert_eq!((c.trigger_remaining_m, c.requery_period_s), (0.5, 5.0));
        assert_eq!((c.detection_window, c.detection_required), (3, 2));
        assert_eq!(c.build_policy().name(), "intentnav");
    }

    #[test]
    fn every_policy_name_parses_and_unknown_ones_and_keys_are_refused() {
        for (name, kind) in [
            ("nearest_frontier", PolicyKind::NearestFrontier),
            ("random_frontier", PolicyKind::RandomFrontier),
            ("sysnav", PolicyKind::Sysnav),
            ("strive", PolicyKind::Strive),
        ] {
            let c = parse(&format!("policy = \"{name}\"")).unwrap();
            assert_eq!(c.policy, kind);
            assert_eq!(c.build_policy().name(), name);
        }
        assert!(matches!(
            parse("policy = \"greedy\""),
            Err(ConfigError::Key { .. })
        ));
        assert!(matches!(
            parse("trigger_m = 0.5"),
            Err(ConfigError::Key { .. })
        ));
        assert!(matches!(
            parse("[sysnav]\nk = 5"),
            Err(ConfigError::Key { .. })
        ));
    }

    #[test]
    fn out_of_range_values_are_refused_naming_the_key() {
        for (text, key) in [
            ("trigger_remaining_m = 0.0", "trigger_remaining_m"),
            ("trigger_lead_max_m = -1.0", "trigger_lead_max_m"),
            ("unknown_cost = 0.5", "unknown_cost"),
            ("detection_required = 4", "detection_required"),
            ("fallback_confidence = 1.5", "fallback_confidence"),
            ("stop_margin_m = 0.9", "stop_margin_m"),
            ("stop_margin_m = -0.1", "stop_margin_m"),
            ("opening_sweep_turns = 1", "opening_sweep_turns"),
            ("opening_sweep_turns = 99", "opening_sweep_turns"),
            ("[sysnav]\nhfov_deg = 0.0", "sysnav.hfov_deg"),
        ] {
            match parse(text) {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: expected Invalid, got {other:?}"),
            }
        }
    }
}
