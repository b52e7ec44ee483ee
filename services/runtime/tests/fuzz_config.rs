//! Hostile config files and `--set` overrides: whatever the text, loading a typed TOML config gives
//! the config or a [`ConfigError`] naming what is wrong, never a panic; a config that loads has
//! passed its validation; a config written out reads back equal.

use std::path::Path;

use proptest::prelude::*;
use proptest::sample::Index;
use seeker_runtime::config::{ConfigError, apply_override, parse_config};
use seeker_runtime::robot::{BUILTIN_ROBOTS, Embodiment, Locomotion};
use seeker_testkit::{TomlEdit, apply_toml, toml_edits};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

/// A config of the shape services use: defaults, nested tables, enums, lists, units in names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ServiceConfig {
    name: String,
    rate_hz: f64,
    retries: u32,
    policy: Policy,
    topics: Vec<String>,
    limits: Limits,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Policy {
    #[default]
    Never,
    OnFailure,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Limits {
    timeout_ms: u64,
    max_speed_mps: f32,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            name: "svc".into(),
            rate_hz: 10.0,
            retries: 1,
            policy: Policy::Never,
            topics: vec!["sensor/depth".into()],
            limits: Limits::default(),
        }
    }
}

fn service_config() -> impl Strategy<Value = ServiceConfig> {
    (
        any::<String>(),
        prop::num::f64::NORMAL | prop::num::f64::ZERO,
        any::<u32>(),
        prop_oneof![Just(Policy::Never), Just(Policy::OnFailure)],
        prop::collection::vec(any::<String>(), 0..4),
        // TOML integers are i64.
        0..=i64::MAX as u64,
        prop::num::f32::NORMAL | prop::num::f32::ZERO,
    )
        .prop_map(
            |(name, rate_hz, retries, policy, topics, timeout_ms, max_speed_mps)| ServiceConfig {
                name,
                rate_hz,
                retries,
                policy,
                topics,
                limits: Limits {
                    timeout_ms,
                    max_speed_mps,
                },
            },
        )
}

/// Values that are valid TOML but wrong for many keys.
const HOSTILE_VALUES: &[&str] = &[
    "nan",
    "+inf",
    "-inf",
    "-1",
    "0",
    "-0.0",
    "1e308",
    "1e-320",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "\"\"",
    "\"x\"",
    "true",
    "[]",
    "[1, \"a\"]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
];

fn edits() -> impl Strategy<Value = Vec<TomlEdit>> {
    toml_edits(HOSTILE_VALUES, 5)
}

fn apply(text: &str, edits: &[TomlEdit]) -> String {
    apply_toml(text, edits)
}

fn is_typed_config_error(e: &ConfigError) -> bool {
    matches!(
        e,
        ConfigError::Syntax { .. }
            | ConfigError::Key { .. }
            | ConfigError::Invalid { .. }
            | ConfigError::BadOverride(_)
            | ConfigError::OverrideNotTable(..)
    )
}

/// What [`Embodiment`]'s validation promises about a robot that loads.
fn check_robot(r: &Embodiment) {
    let numbers = [
        r.footprint_radius_m,
        r.body_height_m,
        r.max_speed_mps,
        r.max_lateral_speed_mps,
        r.max_yaw_rate_radps,
        r.max_accel_mps2,
        r.max_yaw_accel_radps2,
        r.max_step_height_m,
        r.camera.hfov_deg,
        r.camera.x_m,
        r.camera.y_m,
        r.camera.z_m,
        r.camera.pitch_down_deg,
        r.camera.min_depth_m,
        r.camera.max_depth_m,
        r.camera.rate_hz,
        r.lidar.x_m,
        r.lidar.y_m,
        r.lidar.z_m,
        r.lidar.fov_deg,
        r.lidar.min_range_m,
        r.lidar.max_range_m,
        r.lidar.rate_hz,
    ];
    assert!(numbers.iter().all(|v| v.is_finite()), "{r:?}");
    assert!(
        r.camera.hfov_deg > 0.0 && r.camera.hfov_deg < 180.0,
        "{r:?}"
    );
    assert!(r.camera.min_depth_m < r.camera.max_depth_m, "{r:?}");
    assert!(r.camera.width > 0 && r.camera.height > 0 && r.lidar.beams > 0);
    assert!(r.locomotion != Locomotion::Wheeled || r.max_lateral_speed_mps == 0.0);
    // Derived values the services compute from it stay finite.
    assert!(r.camera.focal_px().is_finite(), "{r:?}");
}

fn load_robot(text: &str) {
    match Embodiment::parse(Path::new("robot.toml"), text) {
        Ok(r) => check_robot(&r),
        Err(e) => assert!(is_typed_config_error(&e), "{e:?}"),
    }
}

fn load_service_config(text: &str, overrides: &[String]) {
    if let Err(e) = parse_config::<ServiceConfig>(Path::new("svc.toml"), text, overrides) {
        assert!(is_typed_config_error(&e), "{e:?}");
        // Errors name the file they are about (overrides name themselves).
        let msg = e.to_string();
        assert!(
            msg.contains("svc.toml") || msg.starts_with("override"),
            "{msg}"
        );
    }
}

proptest! {
    #![proptest_config(seeker_testkit::config())]

    #[test]
    fn any_text_as_a_config_is_a_config_or_a_typed_error(text in any::<String>()) {
        load_service_config(&text, &[]);
        load_robot(&text);
    }

    #[test]
    fn text_made_of_toml_characters_is_a_config_or_a_typed_error(
        text in "[a-z_.\\[\\]{}=\"', 0-9#\n+-]{0,120}"
    ) {
        load_service_config(&text, &[]);
        load_robot(&text);
    }

    #[test]
    fn mutated_robot_files_are_valid_robots_or_typed_errors(
        which in any::<Index>(),
        edits in edits(),
    ) {
        let (_, text) = BUILTIN_ROBOTS[which.index(BUILTIN_ROBOTS.len())];
        load_robot(&apply(text, &edits));
    }

    #[test]
    fn a_robot_file_with_one_hostile_value_is_a_valid_robot_or_a_typed_error(
        which in any::<Index>(),
        line in any::<Index>(),
        value in prop::sample::select(HOSTILE_VALUES),
    ) {
        // Byte edits mostly break the syntax; a well-formed wrong value tests the validation.
        let (_, text) = BUILTIN_ROBOTS[which.index(BUILTIN_ROBOTS.len())];
        load_robot(&apply(text, &[TomlEdit::Value(line, value)]));
    }

    #[test]
    fn mutated_service_configs_are_configs_or_typed_errors(
        cfg in service_config(),
        edits in edits(),
    ) {
        let text = toml::to_string(&cfg).unwrap();
        load_service_config(&apply(&text, &edits), &[]);
    }

    #[test]
    fn a_config_written_as_toml_reads_back_equal(cfg in service_config()) {
        let text = toml::to_string(&cfg).unwrap();
        let back: ServiceConfig = parse_config(Path::new("svc.toml"), &text, &[]).unwrap();
        prop_assert_eq!(back, cfg);
    }

    #[test]
    fn any_override_is_applied_or_refused_with_a_typed_error(
        overrides in prop::collection::vec(any::<String>(), 0..4),
        shaped in prop::collection::vec("[a-z_.]{0,12}=[a-z0-9\\[\\]{}\"., =-]{0,12}", 0..4),
    ) {
        let all: Vec<String> = overrides.into_iter().chain(shaped).collect();
        load_service_config("name = \"x\"\n[limits]\ntimeout_ms = 5\n", &all);
        let mut table = Table::new();
        for ov in &all {
            if let Err(e) = apply_override(&mut table, ov) {
                prop_assert!(is_typed_config_error(&e), "{:?}", e);
            }
        }
    }

    #[test]
    fn an_override_sets_the_value_at_its_dotted_key(
        path in prop::collection::vec("[a-z_][a-z0-9_]{0,7}", 1..4),
        value in any::<i64>(),
    ) {
        let key = path.join(".");
        let t: Table = parse_config(Path::new("x.toml"), "", &[format!("{key}={value}")]).unwrap();
        let mut cur = &t;
        for part in &path[..path.len() - 1] {
            cur = cur[part.as_str()].as_table().unwrap();
        }
        prop_assert_eq!(&cur[path[path.len() - 1].as_str()], &Value::Integer(value));
    }
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    fn invalid_key(robot: usize, from: &str, to: &str) -> String {
        let text = BUILTIN_ROBOTS[robot].1.replace(from, to);
        assert_ne!(text, BUILTIN_ROBOTS[robot].1, "{from:?} not in the file");
        match Embodiment::parse(Path::new("robot.toml"), &text) {
            Err(ConfigError::Invalid { key, .. }) => key,
            other => panic!("expected an Invalid error, got {other:?}"),
        }
    }

    /// Only the limits that had to be positive were checked; `inf` and `nan` elsewhere loaded.
    #[test]
    fn a_robot_with_an_infinite_lateral_speed_is_refused_naming_the_key() {
        let (i, _) = BUILTIN_ROBOTS
            .iter()
            .enumerate()
            .find(|(_, (n, _))| *n == "quadruped")
            .unwrap();
        assert_eq!(
            invalid_key(
                i,
                "max_lateral_speed_mps = 0.4",
                "max_lateral_speed_mps = inf"
            ),
            "max_lateral_speed_mps"
        );
    }

    #[test]
    fn a_robot_with_a_subnormal_field_of_view_is_refused_naming_the_key() {
        assert_eq!(
            invalid_key(0, "hfov_deg = 79.0", "hfov_deg = 1e-320"),
            "camera.hfov_deg"
        );
    }

    #[test]
    fn a_robot_with_a_nan_camera_position_is_refused_naming_the_key() {
        assert_eq!(invalid_key(0, "x_m = 0.1", "x_m = nan"), "camera.x_m");
    }
}
