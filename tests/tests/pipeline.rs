//! The simulated robot through sensor_ingest, as separate processes: posed, validated frames come
//! out on the `sensor/*` topics, and the episode's time limit ends the run cleanly.

mod harness;

use std::time::{Duration, Instant};

use harness::{TestRun, wait_until};
use ipc_types::{DepthImage, LaserScan, Pose3};
use seeker_runtime::{Qos, Runtime, RuntimeOptions};

const PIPELINE: &str = r#"
[services.sim]
role = "sim"
settings = { world = "generated:3", robot = "wheeled", speed = 2.0, max_episode_s = 12.0 }

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]
"#;

#[test]
fn the_sim_feeds_sensor_ingest_which_publishes_posed_depth_and_scans_until_the_episode_ends() {
    let t = TestRun::new("itp");
    t.pipeline("clock = \"sim\"\nmax_duration_s = 60.0", PIPELINE);
    let mut s = t.run(&[]);
    let up = wait_until(Duration::from_secs(20), || {
        t.log().matches("service is up").count() == 2
    });
    assert!(up, "{}", t.log());

    // An observer in the run's namespace, as any downstream service would be.
    let rt = Runtime::new(RuntimeOptions::new("observer", t.iso.env.clone())).unwrap();
    let depth = rt
        .slice_subscriber::<DepthImage>("sensor/depth", Qos::sized(640 * 480))
        .unwrap();
    let scans = rt
        .slice_subscriber::<LaserScan>("sensor/scan", Qos::sized(360))
        .unwrap();
    let (mut frames, mut scan_count, mut last_stamp) = (0, 0, 0u64);
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until && (frames < 5 || scan_count < 2) {
        while let Ok(Some(f)) = depth.receive() {
            let h = f.header();
            assert_eq!((h.camera.width, h.camera.height), (640, 480));
            assert_eq!(f.payload().len(), 640 * 480);
            assert_ne!(
                h.pose_world_camera,
                Pose3::default(),
                "ingest attaches the camera pose"
            );
            assert!(
                (h.pose_world_camera.z_m - 0.88).abs() < 1e-6,
                "camera height of the wheeled robot"
            );
            assert!(h.header.stamp_ns > last_stamp, "stamps increase");
            last_stamp = h.header.stamp_ns;
            let valid: Vec<f32> = f
                .payload()
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .collect();
            assert!(!valid.is_empty() && valid.iter().all(|d| (0.5..=5.0).contains(d)));
            frames += 1;
        }
        while let Ok(Some(sc)) = scans.receive() {
            assert_ne!(sc.header().pose_world_sensor, Pose3::default());
            assert_eq!(sc.payload().len(), 360);
            scan_count += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    drop((depth, scans, rt));
    assert!(
        frames >= 5 && scan_count >= 2,
        "frames {frames}, scans {scan_count}: {}",
        t.log()
    );

    assert_eq!(s.exit_code(Duration::from_secs(30)), 0, "{}", t.log());
    let r = t.report();
    assert_eq!(r["run"]["outcome"], "completed");
    assert!(
        r["run"]["reason"]
            .as_str()
            .unwrap()
            .contains("sim ended the run")
    );
    assert!(
        r["services"]["sensor_ingest"]["callbacks"]
            .as_u64()
            .unwrap()
            > 50,
        "{}",
        r["services"]["sensor_ingest"]
    );
    assert_eq!(r["services"]["sensor_ingest"]["refused_messages"], 0);
    t.assert_nothing_left();
}
