//! bev_mapper's map checkpoint across a crash: the pipeline (sim, sensor_ingest, bev_mapper) runs,
//! bev_mapper is killed with SIGKILL, the supervisor restarts it, and its first published map
//! after the restart keeps at least 95 % of the explored cells it had (restored from the
//! checkpoint, not rebuilt from the few frames since).

mod harness;

use std::time::{Duration, Instant};

use harness::{TestRun, wait_until};
use ipc_types::GridMap;
use seeker_runtime::{Qos, Runtime, RuntimeOptions, SliceSubscriber};

const CELLS: usize = 1344 * 1344;

fn pipeline(checkpoint: &str) -> String {
    format!(
        r#"
[services.sim]
role = "sim"
settings = {{ world = "generated:3", robot = "wheeled", speed = 2.0, max_episode_s = 120.0 }}

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]
# The robot stands still (no planner): every LiDAR beam explores, so the map fills quickly.
settings = {{ robot = "wheeled", map_period_ms = 200, checkpoint_path = "{checkpoint}", checkpoint_period_s = 0.5, scan_explore_sector_deg = 0.0 }}
restart = {{ policy = "on-failure", backoff_ms = 100, max_restarts = 3, window_s = 60.0 }}
"#
    )
}

/// Explored cells of the newest map received, if any.
fn latest_explored(sub: &SliceSubscriber<GridMap>) -> Option<usize> {
    let mut last = None;
    while let Ok(Some(m)) = sub.receive() {
        let p = m.payload();
        if p.len() == 2 * CELLS {
            last = Some(p[CELLS..].iter().filter(|&&v| v != 0).count());
        }
    }
    last
}

#[test]
fn a_killed_mapper_restarts_from_its_checkpoint_and_keeps_its_explored_cells() {
    let t = TestRun::new("itc");
    let ckpt = t.dir.join("bev.ckpt");
    t.pipeline(
        "clock = \"sim\"\nmax_duration_s = 90.0",
        &pipeline(ckpt.to_str().unwrap()),
    );
    let mut s = t.run(&[]);
    let up = wait_until(Duration::from_secs(30), || {
        t.log().matches("service is up").count() == 3
    });
    assert!(up, "{}", t.log());
    let rt = Runtime::new(RuntimeOptions::new("observer", t.iso.env.clone())).unwrap();
    let sub = rt
        .slice_subscriber::<GridMap>("map/bev", Qos::sized(2 * CELLS))
        .unwrap();

    // Map for a while, then give the checkpoint one more period to hold it.
    let mut before = 0;
    let until = Instant::now() + Duration::from_secs(60);
    while Instant::now() < until && before < 10_000 {
        if let Some(e) = latest_explored(&sub) {
            before = e;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        before >= 10_000,
        "explored only {before} cells: {}",
        t.log()
    );
    std::thread::sleep(Duration::from_millis(1200));
    before = latest_explored(&sub).unwrap_or(before).max(before);
    assert!(ckpt.exists(), "no checkpoint written");

    let old = t.pid_of("bev_mapper").expect("bev_mapper runs");
    // SAFETY: signalling a pid has no memory preconditions.
    unsafe { libc::kill(old, libc::SIGKILL) };
    // Maps already queued came from the killed process.
    let _ = latest_explored(&sub);
    let restarted = wait_until(Duration::from_secs(20), || {
        t.pid_of("bev_mapper").is_some_and(|p| p != old)
    });
    assert!(restarted, "bev_mapper was not restarted: {}", t.log());
    let mut after = None;
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until && after.is_none() {
        after = latest_explored(&sub);
        std::thread::sleep(Duration::from_millis(20));
    }
    let after = after.expect("the restarted mapper publishes its map");
    eprintln!("explored before the kill {before}, first map after the restart {after}");
    assert!(
        after * 100 >= before * 95,
        "after restart {after} of {before} explored cells: {}",
        t.log()
    );
    assert!(
        t.log().contains("map restored from checkpoint"),
        "{}",
        t.log()
    );
    drop((sub, rt));
    s.signal(libc::SIGINT);
    s.exit_code(Duration::from_secs(30));
}
