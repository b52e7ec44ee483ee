//! The candidate ranker as a real process, alone: the test plays the mapper, odometry and the
//! episode (`map/frontiers`, `sensor/odom`, `mission/task`) and no VLM answers. A waypoint to the
//! nearest frontier must arrive (IntentNav degrades to its geometric fallback), and the run's
//! `ranker.json` must count it.

mod harness;

use std::time::{Duration, Instant};

use harness::{TestRun, wait_until};
use ipc_types::{
    Frontier, FrontierList, Name, Odometry, Pose3, Task, Text, VlmRequest, Waypoint, waypoint_kind,
};
use seeker_runtime::{Qos, Runtime, RuntimeOptions};

const SERVICES: &str = r#"
[services.candidate_ranker]
role = "candidate_ranker"
# No planner here to turn the robot: the opening sweep is left out (its own tests cover it).
settings = { policy = "intentnav", max_idle_wait_ms = 800, opening_sweep_turns = 0 }
restart = { policy = "never" }
"#;

fn frontier(id: u32, x: f64, y: f64) -> Frontier {
    Frontier {
        id,
        size_cells: 40,
        center_x_m: x,
        center_y_m: y,
        birth_frame_seq: u64::from(id),
    }
}

#[test]
fn the_ranker_alone_sends_the_robot_to_the_nearest_frontier_when_no_vlm_answers() {
    let t = TestRun::new("itrk");
    t.pipeline("max_duration_s = 60.0", SERVICES);
    let mut run = t.run(&[]);
    assert!(
        wait_until(Duration::from_secs(30), || t
            .log()
            .contains("service is up")),
        "{}",
        t.log()
    );

    let rt = Runtime::new(RuntimeOptions::new("episode", t.iso.env.clone())).unwrap();
    let mut odom = rt
        .publisher::<Odometry>("sensor/odom", seeker_runtime::topics::odometry())
        .unwrap();
    let mut task = rt
        .publisher::<Task>("mission/task", Qos::default())
        .unwrap();
    let mut frontiers = rt
        .slice_publisher::<FrontierList>("map/frontiers", Qos::sized(32))
        .unwrap();
    let waypoints = rt
        .subscriber::<Waypoint>("decision/waypoint", Qos::default())
        .unwrap();
    let requests = rt
        .slice_subscriber::<VlmRequest>("vlm/request", Qos::sized(32))
        .unwrap();

    let list = [
        frontier(3, 6.0, 2.0),
        frontier(8, 1.0, -2.0),
        frontier(5, -4.0, 4.0),
    ];
    let mut got: Option<Waypoint> = None;
    let mut asked = false;
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until && got.is_none() {
        task.send(Task {
            episode_id: 1,
            target: Name::new("chair"),
            instruction: Text::new("find a chair"),
            ..Task::default()
        })
        .unwrap();
        odom.send(Odometry {
            pose_world_base: Pose3 {
                x_m: 0.5,
                y_m: 0.0,
                ..Pose3::default()
            },
            ..Odometry::default()
        })
        .unwrap();
        frontiers
            .send_slice(
                FrontierList {
                    count: list.len() as u32,
                    ..FrontierList::default()
                },
                &list,
            )
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
        while let Ok(Some(r)) = requests.receive() {
            assert_eq!(r.header().target.as_str(), "chair");
            assert_eq!(r.payload().len(), 3, "every frontier offered");
            asked = true;
        }
        while let Ok(Some(w)) = waypoints.receive() {
            if w.kind == waypoint_kind::EXPLORE {
                got = Some(w);
            }
        }
    }
    let w = got.unwrap_or_else(|| panic!("no EXPLORE waypoint arrived: {}", t.log()));
    assert!(asked, "the VLM was asked first");
    assert_eq!(w.ref_id, 8, "frontier 8 is the nearest: {w:?}");
    assert_eq!((w.x_m, w.y_m), (1.0, -2.0));
    assert_eq!(w.source.as_str(), "fallback");
    assert_eq!(w.policy.as_str(), "intentnav");
    // A planner that subscribes only now (started late, or restarted) still gets the decision in
    // force: the ranker repeats it every second.
    let late = rt
        .subscriber::<Waypoint>("decision/waypoint", Qos::default())
        .unwrap();
    let mut repeated = None;
    assert!(
        wait_until(Duration::from_secs(5), || {
            while let Ok(Some(x)) = late.receive() {
                repeated = Some(x);
            }
            repeated.is_some()
        }),
        "no repeat of the decision for a late subscriber: {}",
        t.log()
    );
    let r = repeated.unwrap();
    assert_eq!((r.decision_id, r.ref_id), (w.decision_id, w.ref_id));
    drop((odom, task, frontiers, waypoints, requests, late, rt));

    run.signal(libc::SIGINT);
    assert!(
        run.wait_timeout(Duration::from_secs(20)).is_some(),
        "{}",
        t.log()
    );
    let path = t.dir.join("out/ranker.json");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e}\n{}", path.display(), t.log())),
    )
    .unwrap();
    assert_eq!(summary["policy"], "intentnav");
    assert!(summary["decisions"].as_u64().unwrap() >= 1, "{summary}");
    assert!(summary["fallbacks"].as_u64().unwrap() >= 1, "{summary}");
    assert!(
        summary["vlm_requests"]["select_candidate"]
            .as_u64()
            .unwrap()
            >= 1
    );
    assert!(
        summary["waits_over_100ms"].as_u64().unwrap() >= 1,
        "the first decision waited"
    );
    let report = t.report();
    assert_eq!(
        report["decisions"]["decisions"], summary["decisions"],
        "report.json carries the ranker's summary"
    );
    assert!(report["decisions"]["vlm_wait_s"].as_f64().unwrap() > 0.0);
    t.assert_nothing_left();
}
