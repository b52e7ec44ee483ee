//! Channels of recordings made elsewhere decoded into seeker's raw sensor messages: Foxglove
//! images in their encodings, calibrations, scans, transforms and poses; ROS 1 `/tf` from the real
//! recordings of the shared data; bad sizes, encodings and bytes refused with the reason, never a
//! panic (fuzzed).

use foxglove::messages as fg;
use ipc_types::{DepthImage, LaserScan, Odometry, RgbImage};
use proptest::prelude::*;
use prost::Message as _;
use seeker_recorder::import::{self, ImportError, Importer, Source};
use seeker_recorder::ipc_record::{IpcType, decode_fixed, decode_slice};
use seeker_recorder::read;
use seeker_testkit::cdr::CdrWriter;

const SHARED_TF: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/mcap/mcap_crate_testdata/compressed.mcap"
);

fn ts(ns: u64) -> Option<fg::Timestamp> {
    Some(fg::Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn image(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>, stamp_ns: u64) -> Vec<u8> {
    fg::RawImage {
        timestamp: ts(stamp_ns),
        frame_id: "camera_depth_optical_frame".into(),
        width: w,
        height: h,
        encoding: encoding.into(),
        step,
        data: data.into(),
    }
    .encode_to_vec()
}

fn calibration(w: u32, h: u32, fx: f64, cx: f64) -> Vec<u8> {
    fg::CameraCalibration {
        timestamp: ts(1),
        frame_id: "camera".into(),
        width: w,
        height: h,
        distortion_model: "plumb_bob".into(),
        k: vec![fx, 0.0, cx, 0.0, fx, h as f64 / 2.0, 0.0, 0.0, 1.0],
        ..fg::CameraCalibration::default()
    }
    .encode_to_vec()
}

fn importer() -> Importer {
    Importer::new(import::Config::default(), None)
}

fn transform(parent: &str, child: &str, x: f64, stamp_ns: u64) -> fg::FrameTransform {
    fg::FrameTransform {
        timestamp: ts(stamp_ns),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(fg::Vector3 { x, y: 2.0, z: 0.0 }),
        rotation: Some(fg::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

#[test]
fn a_16_bit_depth_image_becomes_metres_with_its_calibration_and_no_return_as_nan() {
    let mut imp = importer();
    // No calibration yet and no robot: refused with the reason.
    let px: Vec<u8> = [1000u16, 0, 2500, 65535]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    // Rows padded to 6 bytes (4 bytes of pixels + 2 of padding).
    let mut padded = Vec::new();
    padded.extend_from_slice(&px[..4]);
    padded.extend_from_slice(&[0xAA, 0xAA]);
    padded.extend_from_slice(&px[4..]);
    padded.extend_from_slice(&[0xAA, 0xAA]);
    let msg = image("16UC1", 2, 2, 6, padded, 5_000_000_000);
    assert_eq!(
        imp.import(Source::RawImage, IpcType::Depth, &msg, 9),
        Err(ImportError::NoIntrinsics)
    );
    // A calibration of twice the resolution: scaled to the image.
    let cal = calibration(4, 4, 100.0, 2.0);
    assert_eq!(
        imp.import(Source::CameraCalibration, IpcType::Depth, &cal, 0),
        Ok(None)
    );
    let rec = imp
        .import(Source::RawImage, IpcType::Depth, &msg, 9)
        .unwrap()
        .expect("a depth record");
    let (h, d): (DepthImage, Vec<f32>) = decode_slice(&rec).unwrap();
    assert_eq!((h.camera.width, h.camera.height), (2, 2));
    assert_eq!((h.camera.fx_px, h.camera.cx_px), (50.0, 1.0));
    assert_eq!(h.header.stamp_ns, 5_000_000_000, "the message's own stamp");
    assert_eq!(h.header.schema_version, 1);
    assert_eq!(d[0], 1.0);
    assert!(d[1].is_nan(), "0 is no return");
    assert_eq!(d[2], 2.5);
    assert!((d[3] - 65.535).abs() < 1e-4);
}

#[test]
fn a_32_bit_depth_image_without_calibration_takes_the_robots_camera() {
    let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
    let mut imp = Importer::new(import::Config::default(), Some(&robot));
    let (w, h) = (robot.camera.width, robot.camera.height);
    let data: Vec<u8> = (0..w * h)
        .flat_map(|i| (i as f32 * 0.01).to_le_bytes())
        .collect();
    let msg = image("32FC1", w, h, w * 4, data, 0);
    // No stamp in the message: its log time.
    let rec = imp
        .import(Source::RawImage, IpcType::Depth, &msg, 42)
        .unwrap()
        .unwrap();
    let (hd, d): (DepthImage, Vec<f32>) = decode_slice(&rec).unwrap();
    assert_eq!(hd.header.stamp_ns, 42);
    assert_eq!(hd.camera, import::robot_intrinsics(&robot));
    assert_eq!(hd.max_range_m, robot.camera.max_depth_m as f32);
    assert_eq!(d[7], 0.07);
}

#[test]
fn colour_images_are_repacked_to_rgb8_and_join_their_depth_frame_by_stamp() {
    let mut imp = importer();
    for t in [IpcType::Depth, IpcType::Rgb] {
        let cal = calibration(2, 1, 10.0, 1.0);
        imp.import(Source::CameraCalibration, t, &cal, 0).unwrap();
    }
    let depth = |stamp| image("32FC1", 2, 1, 8, vec![0; 8], stamp);
    let seq_of = |rec: &[u8]| decode_slice::<DepthImage>(rec).unwrap().0.header.seq;
    let d0 = imp
        .import(Source::RawImage, IpcType::Depth, &depth(100), 0)
        .unwrap()
        .unwrap();
    let cases: [(&str, Vec<u8>); 5] = [
        ("rgb8", vec![1, 2, 3, 4, 5, 6]),
        ("bgr8", vec![3, 2, 1, 6, 5, 4]),
        ("rgba8", vec![1, 2, 3, 255, 4, 5, 6, 255]),
        ("bgra8", vec![3, 2, 1, 0, 6, 5, 4, 0]),
        ("mono8", vec![7, 9]),
    ];
    for (enc, data) in cases {
        let step = data.len() as u32;
        let msg = image(enc, 2, 1, step, data, 100);
        let rec = imp
            .import(Source::RawImage, IpcType::Rgb, &msg, 0)
            .unwrap()
            .unwrap();
        let (h, px): (RgbImage, Vec<u8>) = decode_slice(&rec).unwrap();
        assert_eq!(h.stride_bytes, 6, "{enc}");
        let want = if enc == "mono8" {
            vec![7, 7, 7, 9, 9, 9]
        } else {
            vec![1, 2, 3, 4, 5, 6]
        };
        assert_eq!(px, want, "{enc}");
        assert_eq!(h.header.seq, seq_of(&d0), "{enc}: same stamp, same frame");
    }
    let d1 = imp
        .import(Source::RawImage, IpcType::Depth, &depth(200), 0)
        .unwrap()
        .unwrap();
    assert_eq!(seq_of(&d1), seq_of(&d0) + 1);
}

fn compressed(format: &str, data: Vec<u8>) -> Vec<u8> {
    fg::CompressedImage {
        timestamp: ts(300),
        frame_id: "camera_color_optical_frame".into(),
        data: data.into(),
        format: format.into(),
    }
    .encode_to_vec()
}

/// A 16 × 8 image: red rising left to right, blue top to bottom, green constant.
fn gradient() -> Vec<u8> {
    (0..8u8)
        .flat_map(|y| (0..16u8).flat_map(move |x| [x * 16, 128, y * 32]))
        .collect()
}

#[test]
fn jpeg_and_png_colour_frames_decode_to_rgb8() {
    let mut imp = importer();
    imp.import(
        Source::CameraCalibration,
        IpcType::Rgb,
        &calibration(16, 8, 20.0, 8.0),
        0,
    )
    .unwrap();
    let want = gradient();
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 95)
        .encode(&want, 16, 8, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    let mut png_rgba = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_rgba, 16, 8);
        enc.set_color(png::ColorType::Rgba);
        let rgba: Vec<u8> = want
            .chunks(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect();
        enc.write_header().unwrap().write_image_data(&rgba).unwrap();
    }
    for (format, data, tolerance) in [("jpeg", jpeg.clone(), 12), ("png", png_rgba, 0)] {
        let rec = imp
            .import(
                Source::CompressedImage,
                IpcType::Rgb,
                &compressed(format, data),
                0,
            )
            .unwrap()
            .unwrap();
        let (h, px): (RgbImage, Vec<u8>) = decode_slice(&rec).unwrap();
        assert_eq!(
            (h.camera.width, h.camera.height, h.stride_bytes),
            (16, 8, 48)
        );
        assert_eq!(h.camera.fx_px, 20.0, "{format}");
        let worst = px
            .iter()
            .zip(&want)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= tolerance, "{format}: off by {worst}");
    }
    // Cut, garbage, an unknown format, a compressed frame for a depth topic: refused.
    let cut = compressed("jpeg", jpeg[..jpeg.len() / 3].to_vec());
    let e = imp
        .import(Source::CompressedImage, IpcType::Rgb, &cut, 0)
        .unwrap_err();
    assert!(matches!(e, ImportError::Compressed { .. }), "{e}");
    let e = imp
        .import(
            Source::CompressedImage,
            IpcType::Rgb,
            &compressed("png", vec![0x89, b'P', b'N', b'G', 0, 1]),
            0,
        )
        .unwrap_err();
    assert!(e.to_string().contains("png image does not decode"), "{e}");
    let e = imp
        .import(
            Source::CompressedImage,
            IpcType::Rgb,
            &compressed("webp", vec![1, 2]),
            0,
        )
        .unwrap_err();
    assert_eq!(e, ImportError::Encoding("webp".into()));
    assert!(
        !Source::CompressedImage.feeds(IpcType::Depth),
        "no compressed depth"
    );
}

#[test]
fn bad_images_are_refused_with_the_reason() {
    let mut imp = importer();
    imp.import(
        Source::CameraCalibration,
        IpcType::Depth,
        &calibration(2, 2, 10.0, 1.0),
        0,
    )
    .unwrap();
    let refused = |imp: &mut Importer, msg: Vec<u8>| {
        imp.import(Source::RawImage, IpcType::Depth, &msg, 0)
            .unwrap_err()
    };
    let e = refused(&mut imp, image("32FC1", 2, 2, 4, vec![0; 16], 1));
    assert!(e.to_string().contains("step shorter than a row"), "{e}");
    let e = refused(&mut imp, image("32FC1", 2, 2, 8, vec![0; 15], 1));
    assert!(e.to_string().contains("data shorter"), "{e}");
    let e = refused(&mut imp, image("32FC1", 0, 2, 8, vec![], 1));
    assert!(e.to_string().contains("empty image"), "{e}");
    let e = refused(&mut imp, image("yuv422", 2, 2, 8, vec![0; 16], 1));
    assert_eq!(e, ImportError::Encoding("yuv422".into()));
    // A colour encoding is not depth.
    let e = refused(&mut imp, image("rgb8", 2, 2, 6, vec![0; 12], 1));
    assert_eq!(e, ImportError::Encoding("rgb8".into()));
    let e = refused(&mut imp, vec![0xff, 0xff, 0xff]);
    assert!(matches!(e, ImportError::Protobuf(_)), "{e}");
    // A calibration with a short K or no focal length.
    let mut bad = fg::CameraCalibration::decode(&calibration(2, 2, 10.0, 1.0)[..]).unwrap();
    bad.k.truncate(4);
    let e = imp
        .import(
            Source::CameraCalibration,
            IpcType::Depth,
            &bad.encode_to_vec(),
            0,
        )
        .unwrap_err();
    assert!(e.to_string().contains("9 elements"), "{e}");
    let e = imp
        .import(
            Source::CameraCalibration,
            IpcType::Depth,
            &calibration(2, 2, 0.0, 1.0),
            0,
        )
        .unwrap_err();
    assert!(e.to_string().contains("positive"), "{e}");
    // A scan cannot feed a depth topic.
    let e = imp
        .import(Source::LaserScan, IpcType::Depth, &[], 0)
        .unwrap_err();
    assert!(matches!(e, ImportError::Mismatch { .. }), "{e}");
}

#[test]
fn a_scan_keeps_its_beams_and_spreads_them_from_the_first_to_the_last_angle() {
    let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
    let mut imp = Importer::new(import::Config::default(), Some(&robot));
    let scan = fg::LaserScan {
        timestamp: ts(7_000),
        frame_id: "laser".into(),
        start_angle: -1.0,
        end_angle: 1.0,
        ranges: vec![1.0, 2.0, f64::INFINITY, 4.0, 5.0],
        ..fg::LaserScan::default()
    };
    let rec = imp
        .import(Source::LaserScan, IpcType::Scan, &scan.encode_to_vec(), 0)
        .unwrap()
        .unwrap();
    let (h, r): (LaserScan, Vec<f32>) = decode_slice(&rec).unwrap();
    assert_eq!(h.count, 5);
    assert_eq!((h.angle_min_rad, h.angle_increment_rad), (-1.0, 0.5));
    assert_eq!(h.range_max_m, robot.lidar.max_range_m as f32);
    assert_eq!(h.header.stamp_ns, 7_000);
    assert!(r[2].is_infinite(), "sensor_ingest judges invalid ranges");
    let empty = fg::LaserScan {
        start_angle: f64::NAN,
        ..scan
    };
    assert_eq!(
        imp.import(Source::LaserScan, IpcType::Scan, &empty.encode_to_vec(), 0),
        Err(ImportError::BadScan)
    );
}

#[test]
fn odometry_is_the_configured_transform_among_others_or_a_pose() {
    let mut imp = importer();
    let many = fg::FrameTransforms {
        transforms: vec![
            transform("map", "odom", 9.0, 10),
            transform("/odom", "/base_link", 1.5, 20),
            transform("base_link", "camera", 0.2, 20),
        ],
    };
    let rec = imp
        .import(
            Source::FrameTransforms,
            IpcType::Odometry,
            &many.encode_to_vec(),
            0,
        )
        .unwrap()
        .expect("odom → base_link is there");
    let o: Odometry = decode_fixed(&rec).unwrap();
    assert_eq!(
        (
            o.pose_world_base.x_m,
            o.pose_world_base.y_m,
            o.header.stamp_ns
        ),
        (1.5, 2.0, 20)
    );
    // A static transform alone: nothing to publish.
    let other = transform("base_link", "camera", 0.2, 30).encode_to_vec();
    assert_eq!(
        imp.import(Source::FrameTransform, IpcType::Odometry, &other, 0),
        Ok(None)
    );
    let mut nan = transform("odom", "base_link", f64::NAN, 40);
    assert_eq!(
        imp.import(
            Source::FrameTransform,
            IpcType::Odometry,
            &nan.encode_to_vec(),
            0
        ),
        Err(ImportError::BadPose)
    );
    nan.translation = None;
    nan.rotation = Some(fg::Quaternion::default());
    assert_eq!(
        imp.import(
            Source::FrameTransform,
            IpcType::Odometry,
            &nan.encode_to_vec(),
            0
        ),
        Err(ImportError::BadPose),
        "a zero quaternion is no rotation"
    );
    let pose = fg::PoseInFrame {
        timestamp: ts(50),
        frame_id: "odom".into(),
        pose: Some(fg::Pose {
            position: Some(fg::Vector3 {
                x: 3.0,
                y: 4.0,
                z: 0.0,
            }),
            orientation: None,
        }),
    };
    let rec = imp
        .import(
            Source::PoseInFrame,
            IpcType::Odometry,
            &pose.encode_to_vec(),
            0,
        )
        .unwrap()
        .unwrap();
    let o2: Odometry = decode_fixed(&rec).unwrap();
    assert_eq!((o2.pose_world_base.x_m, o2.pose_world_base.qw), (3.0, 1.0));
    assert_eq!(o2.header.seq, o.header.seq + 1);
}

#[test]
fn odometry_through_a_chain_of_transforms_is_composed() {
    let mut imp = importer();
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let tf = |parent: &str, child: &str, x: f64, y: f64, q: [f64; 4], stamp: u64| {
        fg::FrameTransform {
            timestamp: ts(stamp),
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: Some(fg::Vector3 { x, y, z: 0.0 }),
            rotation: Some(fg::Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            }),
        }
        .encode_to_vec()
    };
    // The static link first (as /tf_static sends it once): no odometry yet.
    let static_link = tf(
        "base_footprint",
        "base_link",
        0.5,
        0.0,
        [0.0, 0.0, 0.0, 1.0],
        1,
    );
    assert_eq!(
        imp.import(Source::FrameTransform, IpcType::Odometry, &static_link, 0),
        Ok(None)
    );
    // odom → base_footprint, turned 90° left at (1, 0): base_link is 0.5 m ahead, at (1, 0.5).
    let moving = tf(
        "odom",
        "base_footprint",
        1.0,
        0.0,
        [0.0, 0.0, half, half],
        50,
    );
    let rec = imp
        .import(Source::FrameTransform, IpcType::Odometry, &moving, 0)
        .unwrap()
        .expect("the chain is complete");
    let o: Odometry = decode_fixed(&rec).unwrap();
    let p = o.pose_world_base;
    assert!(
        (p.x_m - 1.0).abs() < 1e-9 && (p.y_m - 0.5).abs() < 1e-9,
        "{p:?}"
    );
    assert!(
        (p.qz - half).abs() < 1e-9 && (p.qw - half).abs() < 1e-9,
        "{p:?}"
    );
    assert_eq!(o.header.stamp_ns, 50, "stamped by the moving link");
    // A chain with a missing link gives nothing.
    let mut other = Importer::new(
        import::Config {
            odom_child: "camera".into(),
            ..import::Config::default()
        },
        None,
    );
    assert_eq!(
        other.import(Source::FrameTransform, IpcType::Odometry, &moving, 0),
        Ok(None)
    );
}

#[test]
fn ros1_tf_of_a_real_recording_decodes_and_feeds_odometry_with_its_frames() {
    if !std::path::Path::new(SHARED_TF).is_file() {
        eprintln!("skipped: no shared MCAP data at {SHARED_TF}");
        return;
    }
    let cfg = import::Config {
        odom_parent: "base_link".into(),
        odom_child: "radar".into(),
        ..import::Config::default()
    };
    let mut imp = Importer::new(cfg, None);
    let (mut messages, mut poses) = (0, 0);
    read::for_each_record(std::path::Path::new(SHARED_TF), |m, data| {
        if m.topic != "/tf" {
            return true;
        }
        assert_eq!(
            Source::of(m.schema, m.message_encoding),
            Some(Source::Ros1Tf)
        );
        messages += 1;
        let tf = seeker_recorder::cdr::ros1_tf(data).unwrap();
        assert!(!tf.is_empty());
        if let Some(rec) = imp
            .import(Source::Ros1Tf, IpcType::Odometry, data, m.log_time_ns)
            .unwrap()
        {
            let o: Odometry = decode_fixed(&rec).unwrap();
            // The recording's one transform: the radar 3.835 m ahead of the base.
            assert!((o.pose_world_base.x_m - 3.835).abs() < 1e-9, "{o:?}");
            assert!(o.header.stamp_ns > 1_490_000_000_000_000_000);
            poses += 1;
        }
        true
    })
    .unwrap();
    assert_eq!((messages, poses), (774, 774));
    // Cut short or with an absurd count: refused, not read past the end.
    let mut data = Vec::new();
    read::for_each_record(std::path::Path::new(SHARED_TF), |m, d| {
        if m.topic == "/tf" {
            data = d.to_vec();
        }
        data.is_empty()
    })
    .unwrap();
    assert!(seeker_recorder::cdr::ros1_tf(&data[..data.len() - 3]).is_err());
    let mut huge = data.clone();
    huge[..4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(seeker_recorder::cdr::ros1_tf(&huge).is_err());
}

const SOURCES: [Source; 16] = [
    Source::Ros2Image,
    Source::Ros2CompressedImage,
    Source::Ros2CameraInfo,
    Source::Ros2LaserScan,
    Source::Ros2Tf,
    Source::Ros2Odometry,
    Source::Ros2PoseStamped,
    Source::RawImage,
    Source::CompressedImage,
    Source::CameraCalibration,
    Source::LaserScan,
    Source::FrameTransform,
    Source::FrameTransforms,
    Source::PoseInFrame,
    Source::PosesInFrame,
    Source::Ros1Tf,
];
const TARGETS: [IpcType; 4] = [
    IpcType::Depth,
    IpcType::Rgb,
    IpcType::Scan,
    IpcType::Odometry,
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Any bytes, any source, any target: a record, nothing, or an error; never a panic.
    #[test]
    fn hostile_bytes_never_panic_the_importer(
        bytes in proptest::collection::vec(any::<u8>(), 0..512),
        s in 0usize..SOURCES.len(),
        t in 0usize..TARGETS.len(),
    ) {
        let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
        let mut imp = Importer::new(import::Config::default(), Some(&robot));
        let _ = imp.import(SOURCES[s], TARGETS[t], &bytes, 1);
        let _ = seeker_recorder::cdr::ros1_tf(&bytes);
    }

    /// A real JPEG and PNG with bytes flipped, overwritten, inserted or cut: decoded or
    /// refused, never a panic.
    #[test]
    fn damaged_compressed_frames_never_panic(
        edits in seeker_testkit::byte_edits(&[], 6),
        png_frame in any::<bool>(),
    ) {
        let want = gradient();
        let (format, mut data) = if png_frame {
            let mut out = Vec::new();
            {
                let mut enc = png::Encoder::new(&mut out, 16, 8);
                enc.set_color(png::ColorType::Rgb);
                enc.write_header().unwrap().write_image_data(&want).unwrap();
            }
            ("png", out)
        } else {
            let mut out = Vec::new();
            jpeg_encoder::Encoder::new(&mut out, 80)
                .encode(&want, 16, 8, jpeg_encoder::ColorType::Rgb)
                .unwrap();
            ("jpeg", out)
        };
        data = seeker_testkit::apply(data, &edits);
        let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
        let mut imp = Importer::new(import::Config::default(), Some(&robot));
        if let Ok(Some(rec)) =
            imp.import(Source::CompressedImage, IpcType::Rgb, &compressed(format, data), 1)
        {
            let (h, px): (RgbImage, Vec<u8>) = decode_slice(&rec).unwrap();
            prop_assert_eq!(px.len(), (h.stride_bytes * h.camera.height) as usize);
        }
    }

    /// A well-formed image whose size fields lie about its data is refused, never read past.
    #[test]
    fn images_with_lying_sizes_are_refused_not_overread(
        w in 0u32..64, h in 0u32..64, step in 0u32..300, len in 0usize..4096,
        enc in prop::sample::select(vec!["32FC1", "16UC1", "rgb8", "bgra8", "mono8"]),
    ) {
        let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
        let mut imp = Importer::new(import::Config::default(), Some(&robot));
        let msg = image(enc, w, h, step, vec![1; len], 1);
        let target = if enc.ends_with("C1") { IpcType::Depth } else { IpcType::Rgb };
        if let Ok(Some(rec)) = imp.import(Source::RawImage, target, &msg, 1) {
            prop_assert!(w > 0 && h > 0 && len >= (step * h) as usize);
            prop_assert!(rec.len() > 4);
        }
    }
}

#[test]
fn ros2_sensor_messages_import_like_their_foxglove_counterparts() {
    let mut imp = importer();
    // CameraInfo: K of a 4 × 2 camera, with a 5-element distortion sequence before it.
    let mut info = CdrWriter::new(false);
    info.header(3_000_000_000, "camera")
        .u32(2)
        .u32(4)
        .string("plumb_bob");
    info.u32(5);
    for _ in 0..5 {
        info.f64(0.0);
    }
    for k in [40.0, 0.0, 2.0, 0.0, 40.0, 1.0, 0.0, 0.0, 1.0] {
        info.f64(k);
    }
    let info = info.finish();
    let src = |name| Source::of(name, "cdr").unwrap_or_else(|| panic!("{name}"));
    assert_eq!(
        imp.import(src("sensor_msgs/msg/CameraInfo"), IpcType::Depth, &info, 0),
        Ok(None)
    );
    // A big-endian 16-bit depth image (as some drivers publish): millimetres in network order.
    let mut depth = CdrWriter::new(true);
    depth
        .header(3_000_000_500, "camera")
        .u32(2)
        .u32(4)
        .string("16UC1")
        .u8(1)
        .u32(8);
    let px: Vec<u8> = [1000u16, 0, 2000, 3000, 4000, 5000, 6000, 7000]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    depth.bytes(&px);
    let rec = imp
        .import(
            src("sensor_msgs/msg/Image"),
            IpcType::Depth,
            &depth.finish(),
            0,
        )
        .unwrap()
        .unwrap();
    let (h, d): (DepthImage, Vec<f32>) = decode_slice(&rec).unwrap();
    assert_eq!(h.header.stamp_ns, 3_000_000_500);
    assert_eq!(
        (h.camera.width, h.camera.fx_px, h.camera.cx_px),
        (4, 40.0, 2.0)
    );
    assert!(
        (d[0] - 1.0).abs() < 1e-6 && (d[7] - 7.0).abs() < 1e-5,
        "{d:?}"
    );
    assert!(d[1].is_nan());
    // A JPEG in image_transport's format string.
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 95)
        .encode(&gradient(), 16, 8, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    let mut c = CdrWriter::new(false);
    c.header(4_000_000_000, "camera")
        .string("bgr8; jpeg compressed bgr8")
        .bytes(&jpeg);
    imp.import(
        Source::CameraCalibration,
        IpcType::Rgb,
        &calibration(16, 8, 20.0, 8.0),
        0,
    )
    .unwrap();
    let rec = imp
        .import(
            src("sensor_msgs/msg/CompressedImage"),
            IpcType::Rgb,
            &c.finish(),
            0,
        )
        .unwrap()
        .unwrap();
    let (h, _): (RgbImage, Vec<u8>) = decode_slice(&rec).unwrap();
    assert_eq!((h.camera.width, h.camera.height), (16, 8));
    // LaserScan: the last beam's angle from the increment.
    let mut scan = CdrWriter::new(false);
    scan.header(5_000_000_000, "laser");
    for v in [-1.0f32, 1.0, 0.5, 0.0, 0.1, 0.05, 20.0] {
        scan.f32(v);
    }
    scan.u32(5);
    for r in [1.0f32, 2.0, 3.0, 4.0, 5.0] {
        scan.f32(r);
    }
    scan.u32(0);
    let rec = imp
        .import(
            src("sensor_msgs/msg/LaserScan"),
            IpcType::Scan,
            &scan.finish(),
            0,
        )
        .unwrap()
        .unwrap();
    let (h, r): (LaserScan, Vec<f32>) = decode_slice(&rec).unwrap();
    assert_eq!(
        (h.count, h.angle_min_rad, h.angle_increment_rad),
        (5, -1.0, 0.5)
    );
    assert_eq!(r[4], 5.0);
    // TFMessage: odom → base_link among static transforms.
    let mut tf = CdrWriter::new(false);
    tf.u32(2);
    tf.header(6_000_000_000, "odom")
        .string("base_link")
        .pose([1.5, 2.5, 0.0], [0.0, 0.0, 0.0, 1.0]);
    tf.header(6_000_000_000, "base_link")
        .string("laser")
        .pose([0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
    let rec = imp
        .import(
            src("tf2_msgs/msg/TFMessage"),
            IpcType::Odometry,
            &tf.finish(),
            0,
        )
        .unwrap()
        .unwrap();
    let o: Odometry = decode_fixed(&rec).unwrap();
    assert_eq!((o.pose_world_base.x_m, o.pose_world_base.y_m), (1.5, 2.5));
    // nav_msgs/Odometry and geometry_msgs/PoseStamped: the pose.
    let mut odom = CdrWriter::new(false);
    odom.header(7_000_000_000, "odom")
        .string("base_link")
        .pose([3.0, 4.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
    for _ in 0..36 {
        odom.f64(0.0);
    }
    let mut ps = CdrWriter::new(false);
    ps.header(8_000_000_000, "map")
        .pose([5.0, 6.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
    for (name, msg, x) in [
        ("nav_msgs/msg/Odometry", odom.finish(), 3.0),
        ("geometry_msgs/msg/PoseStamped", ps.finish(), 5.0),
    ] {
        let rec = imp
            .import(src(name), IpcType::Odometry, &msg, 0)
            .unwrap()
            .unwrap();
        let o: Odometry = decode_fixed(&rec).unwrap();
        assert_eq!(o.pose_world_base.x_m, x, "{name}");
    }
    // Cut, a parameter-list encapsulation, a sequence longer than the payload: refused.
    let whole = info.clone();
    let e = imp
        .import(
            src("sensor_msgs/msg/CameraInfo"),
            IpcType::Depth,
            &whole[..whole.len() - 9],
            0,
        )
        .unwrap_err();
    assert!(matches!(e, ImportError::Ros2(_)), "{e}");
    let mut pl = whole.clone();
    pl[1] = 3;
    assert!(seeker_recorder::cdr::Cdr::new(&pl).is_err());
    let mut huge = CdrWriter::new(false);
    huge.u32(u32::MAX);
    assert!(seeker_recorder::cdr::tf(&huge.finish()).is_err());
}

const ROSBAG2: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/mcap/mcap_rosbag2/rosbag2_py/test/resources/mcap"
);

#[test]
fn the_cdr_reader_reads_real_rosbag2_messages() {
    let talker = std::path::Path::new(ROSBAG2).join("talker/talker.mcap");
    if !talker.is_file() {
        eprintln!("skipped: no shared rosbag2 data at {ROSBAG2}");
        return;
    }
    // rcl_interfaces/msg/Log: stamp, level (u8), then strings aligned after it.
    let mut logs = 0;
    read::for_each_record(&talker, |m, data| {
        if m.schema == "rcl_interfaces/msg/Log" {
            let mut r = seeker_recorder::cdr::Cdr::new(data).unwrap();
            let stamp = r.time().unwrap();
            assert!(stamp.sec() > 1_500_000_000, "{stamp:?}");
            assert_eq!(r.u8().unwrap(), 20, "INFO");
            assert_eq!(r.string().unwrap(), "minimal_publisher");
            let text = r.string().unwrap();
            assert!(text.starts_with("Publishing: 'Hello, world! "), "{text}");
            logs += 1;
        }
        true
    })
    .unwrap();
    assert!(logs > 0);
    // std_msgs/msg/String of a split bag.
    let split = std::path::Path::new(ROSBAG2)
        .join("reindex_test_bags/multiple_files/multiple_files_0.mcap");
    let mut strings = 0;
    read::for_each_record(&split, |m, data| {
        if m.schema == "std_msgs/msg/String" {
            let s = seeker_recorder::cdr::Cdr::new(data)
                .unwrap()
                .string()
                .unwrap();
            assert!(!s.is_empty() && s.is_ascii(), "{s:?}");
            strings += 1;
        }
        true
    })
    .unwrap();
    assert!(strings > 0);
}

#[test]
fn every_source_names_its_schema() {
    for s in SOURCES {
        assert_ne!(s.schema(), "?", "{s:?}");
    }
}
