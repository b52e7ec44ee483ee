//! The local planner in the real pipeline (sim → sensor_ingest → bev_mapper → local_planner, each
//! its own process): a waypoint publisher in the test plays the candidate ranker. The robot
//! drives to a reachable free point without colliding; freezing sensor_ingest (SIGSTOP) stops
//! the robot within the staleness bound; a STOP_AT_TARGET waypoint ends the episode, which the
//! simulator judges into `episode.json` and the report.

mod harness;

use std::time::{Duration, Instant};

use harness::{TestRun, wait_until};
use ipc_types::{
    MissionStatus, Name, PoseStamped, VelocityCommand, Waypoint, planner_state, waypoint_kind,
};
use seeker_runtime::{Qos, Runtime, RuntimeOptions};
use seeker_sim::episode::Truth;
use seeker_sim::world::{World, WorldConfig, WorldSource};

const WORLD: &str = "generated:3";
const SEED: u64 = 1;

fn pipeline() -> String {
    format!(
        r#"
[services.sim]
role = "sim"
settings = {{ world = "{WORLD}", robot = "wheeled", speed = 1.0, seed = {SEED}, max_episode_s = 200.0, world_config = {{ seed = {SEED} }} }}

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]
restart = {{ policy = "never" }}

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]
settings = {{ map_period_ms = 200 }}

[services.local_planner]
role = "local_planner"
after = ["bev_mapper"]
"#
    )
}

/// A reachable free point 2–3.5 m (straight line) from the start, deep in free space.
fn goal_point() -> (f64, f64, f64, f64) {
    let cfg = WorldConfig {
        seed: SEED,
        ..WorldConfig::default()
    };
    let world = World::build(&WORLD.parse::<WorldSource>().unwrap(), &cfg).unwrap();
    let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
    let truth = Truth::new(&world, &robot).unwrap();
    let plan = &world.plan;
    let clear = |c: i64, r: i64| {
        (-6..=6).all(|dr| {
            (-6..=6).all(|dc| {
                let (cc, rr) = (c + dc, r + dr);
                cc >= 0
                    && rr >= 0
                    && (cc as usize) < plan.width
                    && (rr as usize) < plan.height
                    && truth.reachable[rr as usize * plan.width + cc as usize]
            })
        })
    };
    let (sx, sy) = (world.start.x_m, world.start.y_m);
    let mut best = None;
    for r in 0..plan.height as i64 {
        for c in 0..plan.width as i64 {
            let (x, y) = plan.center_of(c, r);
            let d = (x - sx).hypot(y - sy);
            if (2.0..3.5).contains(&d) && clear(c, r) {
                best = Some((x, y));
            }
        }
    }
    let (gx, gy) = best.expect("a free point 2-3.5 m from the start");
    (sx, sy, gx, gy)
}

#[test]
fn the_planner_drives_to_a_waypoint_stops_on_stale_input_and_its_stop_ends_the_episode() {
    let (sx, sy, gx, gy) = goal_point();
    let t = TestRun::new("itm");
    t.pipeline(
        "clock = \"sim\"\nmax_duration_s = 150.0\nheartbeat_timeout_ms = 3000",
        &pipeline(),
    );
    let mut s = t.run(&[]);
    assert!(
        wait_until(Duration::from_secs(60), || t
            .log()
            .matches("service is up")
            .count()
            == 4),
        "{}",
        t.log()
    );

    let rt = Runtime::new(RuntimeOptions::new("ranker_stub", t.iso.env.clone())).unwrap();
    let mut waypoints = rt
        .publisher::<Waypoint>("decision/waypoint", Qos::default())
        .unwrap();
    let status = rt
        .subscriber::<MissionStatus>("mission/status", Qos::default())
        .unwrap();
    let truth = rt
        .subscriber::<PoseStamped>(
            "sim/truth_pose",
            Qos {
                buffer: 16,
                ..Qos::default()
            },
        )
        .unwrap();
    let cmds = rt
        .subscriber::<VelocityCommand>(
            "cmd/velocity",
            Qos {
                buffer: 4,
                ..Qos::default()
            },
        )
        .unwrap();
    let send = |w: &mut ipc_types::Waypoint, p: &mut seeker_runtime::Publisher<Waypoint>| {
        p.send(*w).expect("waypoint sent");
    };
    let mut wp = Waypoint {
        decision_id: 1,
        kind: waypoint_kind::EXPLORE,
        x_m: gx,
        y_m: gy,
        tolerance_m: 0.3,
        yaw_rad: f32::NAN,
        policy: Name::new("test"),
        source: Name::new("geometric"),
        ..Waypoint::default()
    };

    // 1. Drive to the goal.
    let mut last_truth = (sx, sy);
    let mut last_state = 0;
    let mut drove = false;
    let until = Instant::now() + Duration::from_secs(90);
    let mut next_send = Instant::now();
    while Instant::now() < until && last_state != planner_state::ARRIVED {
        if Instant::now() >= next_send {
            send(&mut wp, &mut waypoints);
            next_send = Instant::now() + Duration::from_millis(300);
        }
        while let Ok(Some(p)) = truth.receive() {
            last_truth = (p.pose_world_base.x_m, p.pose_world_base.y_m);
        }
        while let Ok(Some(st)) = status.receive() {
            last_state = st.state;
            drove |= st.state == planner_state::DRIVING;
        }
        while let Ok(Some(_)) = cmds.receive() {}
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        last_state,
        planner_state::ARRIVED,
        "never arrived; at {last_truth:?} for ({gx}, {gy}): {}",
        t.log()
    );
    assert!(drove);
    std::thread::sleep(Duration::from_millis(200));
    while let Ok(Some(p)) = truth.receive() {
        last_truth = (p.pose_world_base.x_m, p.pose_world_base.y_m);
    }
    let err = (last_truth.0 - gx).hypot(last_truth.1 - gy);
    // Tolerance plus odometry drift over a few metres.
    assert!(
        err < 0.5,
        "true pose {last_truth:?} is {err} m from the goal ({gx}, {gy})"
    );

    // 2. Drive back towards the start; freeze sensor_ingest while moving.
    wp.decision_id = 2;
    wp.x_m = sx;
    wp.y_m = sy;
    let moving = wait_until(Duration::from_secs(20), || {
        send(&mut wp, &mut waypoints);
        let mut fast = false;
        while let Ok(Some(c)) = cmds.receive() {
            fast = c.twist_base.vx_mps.abs() > 0.05;
        }
        fast
    });
    assert!(
        moving,
        "the robot did not drive to the second waypoint: {}",
        t.log()
    );
    let ingest = t.pid_of("sensor_ingest").expect("sensor_ingest pid");
    // SAFETY: signalling a child process of this test run.
    unsafe { libc::kill(ingest, libc::SIGSTOP) };
    let frozen_at = Instant::now();
    let mut zero_after = None;
    let mut stale_seen = false;
    while frozen_at.elapsed() < Duration::from_secs(2) && !(zero_after.is_some() && stale_seen) {
        while let Ok(Some(c)) = cmds.receive() {
            let zero = c.twist_base.vx_mps == 0.0 && c.twist_base.wz_radps == 0.0;
            if zero && zero_after.is_none() {
                zero_after = Some(frozen_at.elapsed());
            }
        }
        while let Ok(Some(st)) = status.receive() {
            stale_seen |= st.state == planner_state::STALE_INPUT;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: as above.
    unsafe { libc::kill(ingest, libc::SIGCONT) };
    let zero_after = zero_after.expect("no zero command after freezing the pose input");
    // The last pose may be up to one odometry period old when frozen; 200 ms to go stale, then
    // at most 200 ms to command zero (the planner's contract), plus wake-up slack.
    assert!(
        zero_after <= Duration::from_millis(450),
        "zero velocity only after {zero_after:?}"
    );
    assert!(stale_seen, "status never said STALE_INPUT");

    // 3. The stop action ends the episode; the simulator judges it.
    wp.decision_id = 3;
    wp.kind = waypoint_kind::STOP_AT_TARGET;
    wp.x_m = last_truth.0;
    wp.y_m = last_truth.1;
    wp.tolerance_m = 2.0;
    let ended = wait_until(Duration::from_secs(30), || {
        let _ = waypoints.send(wp);
        s.child.try_wait().ok().flatten().is_some()
    });
    assert!(ended, "the run did not end after the stop: {}", t.log());
    drop((waypoints, status, truth, cmds, rt));
    assert_eq!(s.exit_code(Duration::from_secs(30)), 0, "{}", t.log());
    let r = t.report();
    let e = &r["episodes"][0];
    assert_eq!(e["collisions"], 0, "{e}");
    assert!(e["path_length_m"].as_f64().unwrap() > 2.0, "{e}");
    assert!(e["geodesic_m"].as_f64().unwrap() > 0.0, "{e}");
    assert!(
        ["stopped_at_target", "stopped_away"].contains(&e["end_reason"].as_str().unwrap()),
        "{e}"
    );
    assert_eq!(r["summary"]["episodes"], 1);
    assert!(t.dir.join("out/episode.json").exists() && t.dir.join("out/episode.png").exists());
    t.assert_nothing_left();
}
