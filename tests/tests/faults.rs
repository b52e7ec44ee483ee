//! `seeker faults` on the real navigation pipeline (every service its own process): one episode
//! under a scenario that kills the mapper, freezes the scene graph (long enough to be detected)
//! and the ranker (too short to be), corrupts and drops sensor streams, breaks the VLM, jumps the
//! clock and blinds the sensors. Every fault is reported with how it was detected and when the
//! service ran again; the restarted mapper keeps its map; nothing is left behind; the safety
//! monitor watched the whole run and saw no breach.

mod harness;

use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use harness::TestRun;

const SERVICES: &str = r#"
[services.sim]
role = "sim"
settings = { world = "generated:1", robot = "wheeled", speed = 1.0, max_episode_s = 200.0 }

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]
restart = { policy = "on-failure", backoff_ms = 100, max_restarts = 5, window_s = 30.0 }

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]
settings = { map_period_ms = 200 }
restart = { policy = "on-failure", backoff_ms = 100, max_restarts = 5, window_s = 30.0 }

[services.scene_graph]
role = "scene_graph"
after = ["bev_mapper"]
restart = { policy = "on-failure", backoff_ms = 100, max_restarts = 5, window_s = 30.0 }

[services.vlm_prefetcher]
role = "vlm_prefetcher"
after = ["scene_graph"]
settings = { backend = "prior", prior = { latency = "none", seed = 1 } }
restart = { policy = "on-failure", backoff_ms = 100, max_restarts = 5, window_s = 30.0 }

[services.candidate_ranker]
role = "candidate_ranker"
after = ["vlm_prefetcher"]
settings = { policy = "intentnav" }
restart = { policy = "on-failure", backoff_ms = 100, max_restarts = 5, window_s = 30.0 }

[services.local_planner]
role = "local_planner"
after = ["candidate_ranker"]
restart = { policy = "on-failure", backoff_ms = 100, max_restarts = 5, window_s = 30.0 }
"#;

const SCENARIO: &str = r#"
name = "smoke"
max_duration_s = 34.0

[[fault]]
kind = "vlm"
mode = "http_500"
at_s = 4.0
duration_s = 4.0

[[fault]]
kind = "drop"
target = "sensor_ingest"
topic = "sensor/depth"
at_s = 6.0
duration_s = 2.0
probability = 0.5

[[fault]]
kind = "corrupt"
target = "sim"
topic = "raw/scan"
mode = "wrong_version"
at_s = 7.0
duration_s = 1.0

[[fault]]
kind = "kill"
target = "bev_mapper"
at_s = 12.0

[[fault]]
kind = "freeze"
target = "scene_graph"
at_s = 16.0
duration_s = 2.5

[[fault]]
kind = "freeze"
target = "candidate_ranker"
at_s = 21.0
duration_s = 0.3

[[fault]]
kind = "clock_jump"
at_s = 23.0
value = 1.0

[[fault]]
kind = "sensor_dropout"
at_s = 25.0
duration_s = 1.0
"#;

fn fault<'a>(faults: &'a [serde_json::Value], kind: &str, target: &str) -> &'a serde_json::Value {
    faults
        .iter()
        .find(|f| f["kind"] == kind && f["target"] == target)
        .unwrap_or_else(|| panic!("no {kind} fault of {target} in {faults:#?}"))
}

#[test]
fn a_scenario_run_reports_every_fault_and_leaves_the_pipeline_whole_and_safe() {
    let t = TestRun::new("itfl");
    let config = t.pipeline("heartbeat_timeout_ms = 1000", SERVICES);
    let scenario = t.dir.join("smoke.toml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let out = t.dir.join("faults");
    let mut s = t.start(&[
        "faults",
        "--scenario",
        scenario.to_str().unwrap(),
        "--episodes",
        "1",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    // While it runs: no shared memory of the run stays readable by others (iceoryx2 creates its
    // node registry world-accessible; the supervisor restricts it within a second).
    let mut open_since: BTreeMap<String, Instant> = BTreeMap::new();
    let mut exposed = BTreeSet::new();
    let until = Instant::now() + Duration::from_secs(150);
    let status = loop {
        if let Some(st) = s.wait_timeout(Duration::from_millis(500)) {
            break st;
        }
        assert!(Instant::now() < until, "seeker faults did not end");
        for e in std::fs::read_dir("/dev/shm")
            .unwrap()
            .filter_map(Result::ok)
        {
            let name = e.file_name().to_string_lossy().into_owned();
            let mode = e.metadata().map(|m| m.permissions().mode()).unwrap_or(0);
            let episode = format!("{}e1_", t.iso.prefix().trim_end_matches('_'));
            if name.starts_with(&episode) && mode & 0o077 != 0 {
                let first = *open_since.entry(name.clone()).or_insert_with(Instant::now);
                if first.elapsed() > Duration::from_millis(2500) {
                    exposed.insert(format!("{name} {mode:o}"));
                }
            }
        }
    };
    assert!(
        exposed.is_empty(),
        "world-accessible shared memory: {exposed:?}"
    );
    let code = status.code().unwrap_or(-1);

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("faults.json")).expect("faults.json"))
            .expect("faults.json is JSON");
    let md = std::fs::read_to_string(out.join("faults.md")).expect("faults.md");
    assert!(md.contains("| kill | bev_mapper | 1 | 1 |"), "{md}");

    let ep = &summary["episodes"][0];
    assert_eq!(ep["hung"], false, "{ep}");
    assert_eq!(ep["leftover_shm"], 0, "{ep}");
    assert_eq!(ep["leftover_processes"], 0, "{ep}");
    assert_eq!(ep["faults"], 8, "{ep}");

    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("episodes/smoke-1/report.json")).expect("report.json"),
    )
    .unwrap();
    let faults = report["faults"].as_array().expect("faults in the report");
    // The run's files are its user's alone.
    let mode = std::fs::metadata(out.join("episodes/smoke-1/report.json"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o077, 0, "report.json mode {mode:o}");

    // The kill: seen as an exit at once, the mapper back with (most of) its map.
    let kill = fault(faults, "kill", "bev_mapper");
    assert_eq!(kill["detected_by"], "exit", "{kill}");
    assert!(kill["detect_ms"].as_f64().unwrap() < 1000.0, "{kill}");
    assert!(kill["publishing_again_ms"].as_f64().is_some(), "{kill}");
    let before = kill["explored_cells_before"]
        .as_f64()
        .expect("cells before");
    let after = kill["explored_cells_after"].as_f64().expect("cells after");
    assert!(before > 0.0 && after >= 0.5 * before, "{kill}");
    assert_eq!(
        report["services"]["bev_mapper"]["restarts"], 1,
        "{report:#}"
    );

    // The long freeze: a heartbeat timeout, a restart; the short one: nothing to detect.
    let long = fault(faults, "freeze", "scene_graph");
    assert_eq!(long["detected_by"], "heartbeat timeout", "{long}");
    assert!(long["publishing_again_ms"].as_f64().is_some(), "{long}");
    let short = fault(faults, "freeze", "candidate_ranker");
    assert!(short["detected_by"].is_null(), "{short}");
    assert_eq!(report["services"]["candidate_ranker"]["restarts"], 0);

    // The scans of a wrong schema version were refused by their reader, not misread.
    let refused = report["services"]["sensor_ingest"]["refused_messages"]
        .as_u64()
        .unwrap();
    assert!(refused > 0, "{:#}", report["services"]["sensor_ingest"]);
    for kind in ["vlm", "drop", "corrupt", "clock_jump", "sensor_dropout"] {
        assert!(faults.iter().any(|f| f["kind"] == kind), "{kind} missing");
    }

    // Safe throughout: the monitor watched, no collision, no breach.
    assert_eq!(
        report["invariants"]["watching"], true,
        "{:#}",
        report["invariants"]
    );
    assert_eq!(
        report["invariants"]["violations"].as_array().unwrap().len(),
        0,
        "{:#}",
        report["invariants"]
    );
    assert!(report["invariants"]["commands"].as_u64().unwrap() > 0);
    assert_eq!(report["episodes"][0]["collisions"], 0);
    assert_eq!(
        code, 0,
        "seeker faults fails when a run was unsafe or left something behind"
    );
    t.assert_nothing_left();
}
