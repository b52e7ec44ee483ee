//! sensor_ingest through real shared-memory ports in one process: raw odometry and depth frames in
//! (a good one, an all-NaN one, one with a backward stamp, another good one), and only the good
//! frames come out on `sensor/depth`, posed at their stamps.

use std::thread;
use std::time::{Duration, Instant};

use ipc_types::{
    CameraIntrinsics, Control, DepthImage, Heartbeat, MsgHeader, Name, Odometry, control_command,
};
use seeker_runtime::clock::wall_now_ns;
use seeker_runtime::testing::IsolatedEnv;
use seeker_runtime::{Runtime, RuntimeOptions, StopReason, topics as sys};
use seeker_sensor_ingest::frames::{from_pose3, planar, to_pose3};
use seeker_sensor_ingest::{Config, DropReason, Stream, topics};

const MS: u64 = 1_000_000;
const W: u32 = 640;
const H: u32 = 480;

fn odom(stamp_ns: u64, x_m: f64) -> Odometry {
    Odometry {
        header: MsgHeader {
            stamp_ns,
            ..MsgHeader::default()
        },
        pose_world_base: to_pose3(&planar(x_m, 0.0, 0.0)),
        ..Odometry::default()
    }
}

fn depth(stamp_ns: u64) -> DepthImage {
    DepthImage {
        header: MsgHeader {
            stamp_ns,
            ..MsgHeader::default()
        },
        camera: CameraIntrinsics {
            width: W,
            height: H,
            ..CameraIntrinsics::default()
        },
        min_range_m: 0.5,
        max_range_m: 5.0,
        ..DepthImage::default()
    }
}

#[test]
fn only_good_depth_frames_come_out_posed_at_their_stamps() {
    let iso = IsolatedEnv::new("sia");
    let driver = Runtime::new(RuntimeOptions::new("driver", iso.env.clone())).unwrap();
    let mut odom_in = driver
        .publisher::<Odometry>(topics::RAW_ODOM, seeker_runtime::topics::odometry())
        .unwrap();
    let pixels = (W * H) as usize;
    let mut depth_in = driver
        .slice_publisher::<DepthImage>(topics::RAW_DEPTH, topics::qos(pixels))
        .unwrap();
    let depth_out = driver
        .slice_subscriber::<DepthImage>(topics::SENSOR_DEPTH, topics::qos(1))
        .unwrap();
    let beats = driver
        .subscriber::<Heartbeat>(sys::HEARTBEAT, sys::many_to_few())
        .unwrap();
    let mut control = driver
        .publisher::<Control>(sys::CONTROL, sys::many_to_many())
        .unwrap();

    let env = iso.env.clone();
    let service = thread::spawn(move || {
        let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
        let rt = Runtime::new(RuntimeOptions::new("sensor_ingest", env)).unwrap();
        seeker_sensor_ingest::run(rt, Config::default(), &robot).unwrap()
    });
    // The first heartbeat comes from inside the loop, after every port exists.
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut running = false;
    while !running && Instant::now() < deadline {
        while let Ok(Some(b)) = beats.receive() {
            running |= b.service.as_str() == "sensor_ingest";
        }
        thread::sleep(Duration::from_millis(5));
    }
    assert!(running, "sensor_ingest did not start");

    let t0 = wall_now_ns() - 1_000 * MS;
    let mut outputs: Vec<(u64, u64, f64, bool)> = Vec::new();
    let drain = |outputs: &mut Vec<(u64, u64, f64, bool)>| {
        thread::sleep(Duration::from_millis(40));
        while let Ok(Some(s)) = depth_out.receive() {
            let h = s.header();
            let pose = from_pose3(&h.pose_world_camera).unwrap();
            let all_finite = s.payload().iter().all(|d| d.is_finite());
            outputs.push((
                h.header.seq,
                h.header.stamp_ns,
                pose.translation.x,
                all_finite,
            ));
        }
    };
    odom_in.send(odom(t0, 0.0)).unwrap();
    odom_in.send(odom(t0 + 400 * MS, 0.4)).unwrap();
    drain(&mut outputs);
    let good = vec![2.0f32; pixels];
    let nan = vec![f32::NAN; pixels];
    for (stamp, data) in [
        (t0 + 100 * MS, &good),
        (t0 + 200 * MS, &nan),
        (t0 + 50 * MS, &good),
        (t0 + 300 * MS, &good),
    ] {
        depth_in.send_slice(depth(stamp), data).unwrap();
        drain(&mut outputs);
    }

    control
        .send(Control {
            command: control_command::SHUTDOWN,
            target: Name::new("*"),
            ..Control::default()
        })
        .unwrap();
    let outcome = service.join().unwrap();
    assert_eq!(outcome.reason, StopReason::ShutdownRequested);

    let cam_x = seeker_runtime::robot::resolve("wheeled")
        .unwrap()
        .camera
        .x_m;
    assert_eq!(outputs.len(), 2, "{outputs:?}");
    for ((seq, stamp, x, finite), (want_seq, want_ms)) in outputs.iter().zip([(0, 100), (3, 300)]) {
        assert_eq!(*seq, want_seq, "the raw frame counter is kept");
        assert_eq!(*stamp, t0 + want_ms * MS);
        // Odometry moves 0.4 m in 400 ms: the base is at want_ms / 1000 m, the camera ahead of it.
        let expected = want_ms as f64 / 1000.0 + cam_x;
        assert!((x - expected).abs() < 1e-6, "x {x} != {expected}");
        assert!(finite);
    }
    let c = outcome.ingest.counters();
    assert_eq!(c.get(DropReason::TooManyInvalid), 1);
    assert_eq!(c.get(DropReason::NonMonotonic), 1);
    assert_eq!(c.total(), 2);
    assert_eq!(outcome.ingest.accepted(Stream::Odom), 2);
}
