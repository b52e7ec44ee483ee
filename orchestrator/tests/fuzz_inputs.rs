//! Hostile inputs of the `seeker` binary: a pipeline file (and `--set` overrides) and the CARMEN log
//! of `seeker map build`. Whatever the bytes, the pipeline is a validated [`Pipeline`] or a
//! [`ConfigError`], and a map is built from whatever scans of the log are usable; neither panics.

use std::path::Path;

use proptest::prelude::*;
use proptest::sample::Index;
use seeker_orchestrator::map_build::{
    BuildOptions, MAX_MAP_CELLS, MapBuildError, build, whole_map,
};
use seeker_orchestrator::pipeline::{DEFAULT_PIPELINE, Pipeline, settings_overrides};
use seeker_runtime::config::{ConfigError, apply_override};
use seeker_sensor_ingest::carmen;
use seeker_testkit::{TomlEdit, apply_toml, toml_edits};
use toml::Table;

/// Values that are valid TOML but wrong for many keys.
const HOSTILE_VALUES: &[&str] = &[
    "nan",
    "+inf",
    "-inf",
    "-1",
    "0",
    "1e308",
    "18446744073709551615",
    "9223372036854775807",
    "\"\"",
    "\"a_\"",
    "\"UPPER_\"",
    "\"x/y\"",
    "true",
    "[]",
    "[\"sim\"]",
    "[\"nope\"]",
    "{}",
    "{ policy = \"always\", window_s = 0.0 }",
    "{ \"a.b\" = 1, \"c=d\" = 2, \"\" = 3 }",
];

fn edits() -> impl Strategy<Value = Vec<TomlEdit>> {
    toml_edits(HOSTILE_VALUES, 5)
}

fn apply(text: &str, edits: &[TomlEdit]) -> String {
    apply_toml(text, edits)
}

/// What a validated pipeline promises.
fn check_pipeline(p: &Pipeline) {
    let prefix = &p.run.ipc_prefix;
    let body = prefix.strip_suffix('_').expect("prefix ends in _");
    assert!(!body.is_empty() && prefix.len() <= 24, "{prefix:?}");
    assert!(
        body.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
    );
    assert!(p.run.heartbeat_timeout_ms >= 200);
    assert!(p.run.max_duration_s >= 0.0, "{}", p.run.max_duration_s);
    for (i, (name, spec)) in p.services.iter().enumerate() {
        assert!(!name.is_empty() && name.len() <= 32, "{name:?}");
        assert!(spec.restart.window_s > 0.0, "{name}");
        // Dependencies start first.
        for dep in &spec.after {
            let at = p.services.iter().position(|(n, _)| n == dep);
            assert!(at.is_some_and(|at| at < i), "{name} after {dep}");
        }
        // The inline settings reach the service process as overrides it can apply.
        let mut table = Table::new();
        for ov in settings_overrides(&spec.settings) {
            apply_override(&mut table, &ov).unwrap_or_else(|e| panic!("{name}: {ov:?}: {e}"));
        }
        // Compared as text: `nan` is a value too, and NaN != NaN.
        assert_eq!(
            table.to_string(),
            spec.settings.to_string(),
            "{name}: settings do not survive as overrides"
        );
    }
    let _ = p.env();
}

fn load_pipeline(text: &str, overrides: &[String]) {
    match Pipeline::parse(Path::new("pipeline.toml"), text, overrides) {
        Ok(p) => check_pipeline(&p),
        Err(
            ConfigError::Syntax { .. }
            | ConfigError::Key { .. }
            | ConfigError::Invalid { .. }
            | ConfigError::BadOverride(_)
            | ConfigError::OverrideNotTable(..),
        ) => {}
        Err(other) => panic!("unexpected error kind {other:?}"),
    }
}

/// A few valid CARMEN lines: the laser offset, odometry and short scans.
fn carmen_lines() -> Vec<String> {
    let mut lines = vec![
        "# message formats defined: PARAM SYNC ODOM FLASER".to_owned(),
        "PARAM robot_frontlaser_offset 0.12 nohost 0".to_owned(),
    ];
    for i in 0..4 {
        let t = 0.5 + 0.1 * f64::from(i);
        let x = 0.05 * f64::from(i);
        lines.push(format!("ODOM {x} 0 0.1 0.3 0.1 0 {t} pippo {t}"));
        let ranges: Vec<String> = (0..12)
            .map(|k| format!("{}", 1.0 + 0.1 * k as f64))
            .collect();
        lines.push(format!(
            "FLASER 12 {} {x} 0 0.1 {x} 0 0.1 {t} pippo {t}",
            ranges.join(" ")
        ));
    }
    lines
}

/// Numbers that are finite (so the CARMEN parser takes them) but hostile as a pose, a range or
/// a stamp.
const HOSTILE_NUMBERS: &[&str] = &[
    "1e300", "-1e300", "1e18", "-1e18", "1e9", "5e-324", "-0", "0", "-1", "81.9", "1e39", "3.4e38",
    "100000",
];

proptest! {
    #![proptest_config(seeker_testkit::config())]

    #[test]
    fn any_text_as_a_pipeline_is_a_validated_pipeline_or_a_typed_error(text in any::<String>()) {
        load_pipeline(&text, &[]);
    }

    #[test]
    fn mutated_default_pipelines_are_validated_pipelines_or_typed_errors(edits in edits()) {
        load_pipeline(&apply(DEFAULT_PIPELINE, &edits), &[]);
    }

    #[test]
    fn any_override_of_the_default_pipeline_is_applied_or_a_typed_error(
        overrides in prop::collection::vec(
            prop_oneof![
                any::<String>(),
                "(run|services\\.sim|services\\.sim\\.restart|services\\.x)\\.[a-z_]{1,20}=.{0,12}",
            ],
            0..4,
        ),
    ) {
        load_pipeline(DEFAULT_PIPELINE, &overrides);
    }

    #[test]
    fn any_bytes_as_a_carmen_log_build_a_map_without_panicking(
        bytes in prop::collection::vec(any::<u8>(), 0..600)
    ) {
        let log = carmen::read_bytes(&bytes);
        let built = build(&log, &BuildOptions::default());
        prop_assert_eq!(built.scans + built.refused, log.lasers().count());
        prop_assert!(whole_map(&built).is_ok());
    }

    #[test]
    fn a_carmen_log_with_hostile_numbers_builds_a_map_without_panicking(
        fields in prop::collection::vec(
            (any::<Index>(), any::<Index>(), prop::sample::select(HOSTILE_NUMBERS)),
            1..4,
        ),
    ) {
        let mut lines = carmen_lines();
        for (line, field, value) in &fields {
            let k = 2 + line.index(lines.len() - 2);
            let mut words: Vec<&str> = lines[k].split(' ').collect();
            // Keep the message type; every other field may turn hostile.
            let f = 1 + field.index(words.len() - 1);
            words[f] = value;
            lines[k] = words.join(" ");
        }
        let log = carmen::read_bytes(lines.join("\n").as_bytes());
        let built = build(&log, &BuildOptions::default());
        prop_assert_eq!(built.scans + built.refused, log.lasers().count());
        match whole_map(&built) {
            Ok(whole) => prop_assert_eq!(whole.cells.len(), whole.width * whole.height),
            Err(MapBuildError::TooLarge { width, height }) => {
                prop_assert!(width.saturating_mul(height) > MAX_MAP_CELLS)
            }
            Err(other) => panic!("unexpected error {other:?}"),
        }
    }
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    fn flaser(x: &str, stamp: &str) -> String {
        format!("FLASER 3 1.0 1.5 2.0 {x} 0 0 {x} 0 0 {stamp} pippo {stamp}")
    }

    /// Settings keys reach the service as `dotted.key=value`, so a quoted key with a dot, an `=`
    /// or nothing in it validated but then failed the service's start or set another key.
    #[test]
    fn a_settings_key_that_is_not_a_bare_key_is_refused_naming_it() {
        for key in [
            "\"a.b\"",
            "\"c=d\"",
            "\"\"",
            "\"two words\"",
            "nested.\"x.y\"",
        ] {
            let text = format!("[services.a]\nrole = \"r\"\nsettings = {{ {key} = 1 }}\n");
            match Pipeline::parse(Path::new("p.toml"), &text, &[]) {
                Err(ConfigError::Invalid { key, .. }) => assert_eq!(key, "services.a.settings"),
                other => panic!("{text}: expected Invalid, got {other:?}"),
            }
        }
    }

    #[test]
    fn empty_and_nested_settings_tables_survive_as_overrides() {
        let text = "[services.a]\nrole = \"r\"\nsettings = { prior = {}, b = { c = 1, d-e = [1.5, nan] } }\n";
        let p = Pipeline::parse(Path::new("p.toml"), text, &[]).unwrap();
        check_pipeline(&p);
    }

    /// A finite but huge pose put the window's tile index at `i64::MAX`, and moving the window
    /// overflowed.
    #[test]
    fn a_scan_posed_beyond_any_building_leaves_the_window_without_overflowing() {
        let text = [
            flaser("0", "0.5"),
            flaser("1e39", "0.6"),
            flaser("0", "0.7"),
        ]
        .join("\n");
        let log = carmen::read_bytes(text.as_bytes());
        let built = build(&log, &BuildOptions::default());
        assert_eq!(built.scans + built.refused, 3);
        assert!(whole_map(&built).is_ok());
    }

    /// Scans a million km apart (stamps far enough apart to pass the speed gate) asked for a
    /// grid of terabytes, and the allocation aborted the process.
    #[test]
    fn scans_a_million_km_apart_are_refused_as_too_large_a_map() {
        let text = [flaser("0", "0.5"), flaser("1e9", "1e9")].join("\n");
        let log = carmen::read_bytes(text.as_bytes());
        let built = build(&log, &BuildOptions::default());
        assert_eq!(built.scans, 2, "both scans pass the speed gate");
        assert!(matches!(
            whole_map(&built),
            Err(MapBuildError::TooLarge { .. })
        ));
    }
}
