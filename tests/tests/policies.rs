//! Every candidate_ranker policy closes the loop on the real pipeline (sim → sensor_ingest →
//! bev_mapper → scene_graph → vlm_prefetcher (prior) → candidate_ranker → local_planner, each its
//! own process): on a small generated home whose target (a toilet, named) stands in the next
//! room's view, the robot finds it, has it verified and stops within the success distance,
//! without a collision or a safety-monitor breach.

mod harness;

use std::time::Duration;

use harness::TestRun;

const SERVICES: &str = r#"
[services.sim]
role = "sim"
settings = { world = "generated:4", robot = "wheeled", speed = 1.0, max_episode_s = 60.0 }

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]
settings = { map_period_ms = 200 }

[services.scene_graph]
role = "scene_graph"
after = ["bev_mapper"]

[services.vlm_prefetcher]
role = "vlm_prefetcher"
after = ["scene_graph"]
settings = { backend = "prior", prior = { latency = "none", seed = 1 } }

[services.candidate_ranker]
role = "candidate_ranker"
after = ["vlm_prefetcher"]
settings = { policy = "intentnav" }

[services.local_planner]
role = "local_planner"
after = ["candidate_ranker"]
"#;

#[test]
fn every_policy_finds_the_target_of_a_small_home_and_stops_there() {
    let mut failures = Vec::new();
    for policy in [
        "nearest_frontier",
        "random_frontier",
        "intentnav",
        "sysnav",
        "strive",
    ] {
        let mut t = TestRun::new(&format!("itpo{}", &policy[..2]));
        t.pipeline("clock = \"sim\"\nmax_duration_s = 90.0", SERVICES);
        let mut s = t.run(&["--seed", "1", "--target", "toilet", "--policy", policy]);
        assert_eq!(
            s.exit_code(Duration::from_secs(120)),
            0,
            "{policy}: {}",
            t.log()
        );
        let r = t.report();
        let e = &r["episodes"][0];
        let ok = e["success"] == true && e["collisions"] == 0 && e["invariant_violations"] == 0;
        if !ok {
            t.print_log();
            failures.push(format!(
                "{policy}: success {} end {} collisions {} invariant violations {}",
                e["success"], e["end_reason"], e["collisions"], r["invariants"]["violations"]
            ));
        }
        assert_eq!(e["target"], "toilet", "{policy}: the named target");
        t.assert_nothing_left();
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
