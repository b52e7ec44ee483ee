//! Hostile sensor input: CARMEN logs (garbage, near-misses of valid lines, cut or corrupt gzip)
//! and raw frames (wrong sizes, NaN depths, impossible stamps and poses). The CARMEN reader keeps
//! what it can and counts the rest; ingest accepts a frame or names why it dropped it; neither
//! panics, and what is accepted is clean.

use core::mem::MaybeUninit;
use std::io::Write;

use ipc_types::{
    CameraIntrinsics, DepthImage, Detection, Detections, InstanceMask, LaserScan, MsgHeader,
    Odometry, Pose3, RgbImage,
};
use proptest::prelude::*;
use proptest::sample::Index;
use seeker_runtime::robot::{BUILTIN_ROBOTS, Embodiment};
use seeker_sensor_ingest::carmen::{self, Line, LineError, Record};
use seeker_sensor_ingest::frames::{planar, to_pose3};
use seeker_sensor_ingest::{Config, DropReason, Ingest, Stream};
use seeker_testkit::{ByteEdit as Edit, apply, byte_edits};

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    byte_edits(b" \n\t-.e0123456789naif", 6)
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn flaser(ranges: &[f32], x: f64, y: f64, theta: f64, t: f64) -> String {
    let r: Vec<String> = ranges.iter().map(f32::to_string).collect();
    format!(
        "FLASER {} {} {x} {y} {theta} {x} {y} {theta} {t} pippo {t}",
        ranges.len(),
        r.join(" ")
    )
}

/// A small valid log: a comment, the laser offset, odometry and scans, a skipped message.
fn small_log() -> String {
    let mut lines = vec![
        "# message formats defined: PARAM SYNC ODOM FLASER".to_owned(),
        "PARAM robot_frontlaser_offset 0.12 nohost 0".to_owned(),
    ];
    for i in 0..4 {
        let t = 0.5 + 0.1 * f64::from(i);
        lines.push(format!("ODOM {i} 0 0.25 0.3 0.1 0 {t} pippo {t}"));
        lines.push(flaser(
            &[1.5, 2.0, 81.9, 0.0],
            f64::from(i),
            0.0,
            0.5,
            t + 0.05,
        ));
        lines.push("SYNC 1 2 3".to_owned());
    }
    lines.join("\n") + "\n"
}

/// What the reader promises about every record it returns.
fn check_record(r: &Record) {
    match r {
        Record::Laser(l) => {
            assert!(l.ranges_m.len() <= 100_000);
            assert!(l.ranges_m.iter().all(|v| v.is_finite()), "{:?}", l.ranges_m);
            assert!(
                [l.x_m, l.y_m, l.theta_rad, l.stamp_s]
                    .iter()
                    .all(|v| v.is_finite())
            );
            assert!(l.angle_increment_rad().is_finite());
        }
        Record::Odom(o) => {
            let v = [o.x_m, o.y_m, o.theta_rad, o.tv_mps, o.rv_radps, o.stamp_s];
            assert!(v.iter().all(|v| v.is_finite()), "{o:?}");
        }
    }
}

fn read_log(bytes: &[u8]) -> carmen::CarmenLog {
    let log = carmen::read_bytes(bytes);
    log.records.iter().for_each(check_record);
    assert!(log.front_laser_offset_m.is_none_or(f64::is_finite));
    let _ = log.duration_s();
    log
}

/// A wheeled robot with an 8 × 6 camera and 16 LiDAR beams, so that frames are small.
fn small_robot() -> Embodiment {
    let text = BUILTIN_ROBOTS[0]
        .1
        .replace("width = 640", "width = 8")
        .replace("height = 480", "height = 6")
        .replace("beams = 360", "beams = 16");
    Embodiment::parse(std::path::Path::new("small.toml"), &text).unwrap()
}

const MS: u64 = 1_000_000;
const NOW: u64 = 10_000 * MS;

fn header(seq: u64, stamp_ns: u64) -> MsgHeader {
    MsgHeader {
        seq,
        stamp_ns,
        ..MsgHeader::default()
    }
}

/// Ingest with odometry from 0 to 2 s, so frames in between can be posed.
fn posed_ingest() -> Ingest {
    let mut ing = Ingest::new(Config::default(), &small_robot());
    for k in 0..=20u64 {
        let odom = Odometry {
            header: header(k, k * 100 * MS),
            pose_world_base: to_pose3(&planar(0.01 * k as f64, 0.0, 0.0)),
            ..Odometry::default()
        };
        ing.odom(NOW, &odom).unwrap();
    }
    ing
}

fn hostile_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::MAX),
        -10.0..10.0f64,
    ]
}

fn hostile_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.0f32..10.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => -10.0f32..0.0,
        1 => any::<f32>(),
    ]
}

fn stamp() -> impl Strategy<Value = u64> {
    prop_oneof![0..3000 * MS, any::<u64>(), Just(u64::MAX), Just(0)]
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
    "\"\"",
    "\"carmen\"",
    "true",
    "[]",
    "{}",
];

/// The shipped config with the value of one `key = value` line replaced.
fn ingest_config_with(line: Index, value: &str) -> String {
    let text = include_str!("../../../configs/services/sensor_ingest.toml");
    seeker_testkit::with_value(text, &line, value)
}

proptest! {
    #![proptest_config(seeker_testkit::config())]

    #[test]
    fn the_ingest_config_with_one_hostile_value_is_valid_or_a_typed_error(
        line in any::<Index>(),
        value in prop::sample::select(HOSTILE_VALUES),
    ) {
        let path = std::path::Path::new("sensor_ingest.toml");
        let text = ingest_config_with(line, value);
        let Ok(c) = seeker_runtime::config::parse_config::<Config>(path, &text, &[]) else {
            return Ok(());
        };
        if c.validate(path).is_err() {
            return Ok(());
        }
        prop_assert!(c.replay_speed.is_finite() && c.replay_speed >= 0.0);
        prop_assert!((0.0..=1.0).contains(&c.max_invalid_fraction));
        prop_assert!(c.odom_max_speed_mps.is_finite() && c.odom_max_speed_mps > 0.0);
        prop_assert!(c.carmen_range_max_m.is_finite() && c.carmen_range_max_m > 0.0);
        prop_assert!(c.pose_history_len >= 2);
        // The derived tolerances are usable durations.
        let _ = (c.future_tolerance_ns(), c.pose_tolerance_ns());
        Ingest::new(c, &small_robot());
    }

    #[test]
    fn any_line_is_a_record_a_skip_or_a_line_error(line in any::<String>()) {
        match carmen::parse_line(&line) {
            Ok(Line::Record(r)) => check_record(&r),
            Ok(Line::FrontLaserOffset(m)) => prop_assert!(m.is_finite()),
            Ok(Line::Skipped) | Err(LineError::MissingFields | LineError::BadNumber(_)) => {}
            Err(other) => panic!("unexpected error {other:?}"),
        }
    }

    #[test]
    fn lines_that_look_like_carmen_messages_are_records_skips_or_line_errors(
        kind in prop::sample::select(vec!["FLASER", "ODOM", "PARAM robot_frontlaser_offset"]),
        fields in prop::collection::vec(
            prop_oneof![
                "-?[0-9]{1,6}(\\.[0-9]{0,4})?(e-?[0-9]{1,3})?",
                Just("nan".to_owned()),
                Just("inf".to_owned()),
                Just("100001".to_owned()),
                "[a-z]{1,5}",
            ],
            0..24,
        ),
    ) {
        let line = format!("{kind} {}", fields.join(" "));
        if let Ok(Line::Record(r)) = carmen::parse_line(&line) {
            check_record(&r);
        }
    }

    #[test]
    fn a_valid_scan_line_with_one_hostile_number_is_a_clean_record_or_a_line_error(
        field in any::<Index>(),
        value in prop::sample::select(vec![
            "nan", "inf", "-inf", "1e39", "-1e39", "3.5e38", "1e308", "1e-50", "-0", "-1",
            "100001", "0x10", "1_0", "",
        ]),
    ) {
        let line = flaser(&[1.0, 2.0, 3.0], 0.5, 0.25, 0.1, 12.5);
        let mut words: Vec<&str> = line.split(' ').collect();
        let f = 1 + field.index(words.len() - 1);
        words[f] = value;
        match carmen::parse_line(&words.join(" ")) {
            Ok(Line::Record(r)) => check_record(&r),
            Ok(other) => panic!("{other:?}"),
            Err(_) => {}
        }
    }

    #[test]
    fn a_formatted_scan_and_odometry_line_parse_back_to_their_values(
        ranges in prop::collection::vec(0.0f32..100.0, 0..40),
        pose in prop::array::uniform3(-1e6..1e6f64),
        t in 0.0..2e9f64,
    ) {
        let l = carmen::parse_line(&flaser(&ranges, pose[0], pose[1], pose[2], t)).unwrap();
        let Line::Record(Record::Laser(l)) = l else { panic!("{l:?}") };
        prop_assert_eq!(&l.ranges_m, &ranges);
        prop_assert_eq!((l.x_m, l.y_m, l.theta_rad, l.stamp_s), (pose[0], pose[1], pose[2], t));
        let o = format!("ODOM {} {} {} 0.5 -0.25 0 {t} h {t}", pose[0], pose[1], pose[2]);
        let Line::Record(Record::Odom(o)) = carmen::parse_line(&o).unwrap() else { panic!() };
        prop_assert_eq!((o.x_m, o.y_m, o.theta_rad, o.stamp_s), (pose[0], pose[1], pose[2], t));
        prop_assert_eq!((o.tv_mps, o.rv_radps), (0.5, -0.25));
    }

    #[test]
    fn any_bytes_plain_or_behind_a_gzip_magic_are_read_without_panicking(
        bytes in prop::collection::vec(any::<u8>(), 0..500),
    ) {
        read_log(&bytes);
        let mut gz = vec![0x1f, 0x8b];
        gz.extend(&bytes);
        read_log(&gz);
    }

    #[test]
    fn a_mutated_log_counts_every_line_as_a_record_a_skip_or_malformed(edits in edits()) {
        let bytes = apply(small_log().into_bytes(), &edits);
        let log = read_log(&bytes);
        // Every line ends up somewhere; the laser offset is the one line kept outside records.
        // Lines as the reader splits them: at every newline, plus an unterminated last line.
        let newlines = bytes.iter().filter(|&&b| b == b'\n').count();
        let lines = (newlines + usize::from(!bytes.is_empty() && !bytes.ends_with(b"\n"))) as u64;
        let counted = log.records.len() as u64 + log.skipped_lines + log.malformed_lines;
        prop_assert!(counted == lines || counted + 1 == lines, "{counted} of {lines} lines");
        prop_assert!(log.error.is_none(), "plain text has no read error");
    }

    #[test]
    fn a_mutated_gzip_log_yields_only_clean_records(edits in edits()) {
        // Corrupt deflate data can decode to anything before the checksum catches it; what
        // matters is that every record read is a clean one (checked in `read_log`).
        read_log(&apply(gzip(small_log().as_bytes()), &edits));
    }

    #[test]
    fn a_gzip_log_cut_anywhere_keeps_a_prefix_of_its_records(cut in any::<Index>()) {
        let full = read_log(small_log().as_bytes());
        let gz = gzip(small_log().as_bytes());
        let at = cut.index(gz.len() + 1);
        let log = read_log(&gz[..at]);
        // A line the cut ends inside is discarded with the read error, never parsed half.
        prop_assert!(log.records.len() <= full.records.len());
        prop_assert_eq!(&log.records[..], &full.records[..log.records.len()]);
        // Under two bytes there is no gzip magic left and the bytes are read as text.
        if at >= 2 && log.error.is_none() {
            prop_assert_eq!(log.records.len(), full.records.len());
        }
    }

    #[test]
    fn odometry_with_any_pose_and_stamp_is_accepted_or_dropped_with_a_reason(
        steps in prop::collection::vec((stamp(), prop::array::uniform7(hostile_f64())), 1..12),
        now in stamp(),
    ) {
        let mut ing = Ingest::new(Config::default(), &small_robot());
        for (stamp_ns, p) in &steps {
            let raw = Odometry {
                header: header(0, *stamp_ns),
                pose_world_base: Pose3 {
                    x_m: p[0], y_m: p[1], z_m: p[2], qw: p[3], qx: p[4], qy: p[5], qz: p[6],
                },
                ..Odometry::default()
            };
            if let Ok(out) = ing.odom(now, &raw) {
                let q = out.pose_world_base;
                prop_assert!([q.x_m, q.y_m, q.z_m].iter().all(|v| v.is_finite()));
            }
        }
        let total = ing.accepted(Stream::Odom) + ing.counters().total();
        prop_assert_eq!(total, steps.len() as u64);
    }

    #[test]
    fn a_depth_frame_with_any_size_stamp_and_depths_is_dropped_or_has_its_invalid_pixels_marked(
        width in prop_oneof![Just(8u32), 0..20u32, any::<u32>()],
        height in prop_oneof![Just(6u32), 0..20u32],
        stamp_ns in prop_oneof![50 * MS..2500 * MS, stamp()],
        depths in prop::collection::vec(hostile_f32(), 0..60),
        payload_len in prop_oneof![Just(None), (0..60usize).prop_map(Some)],
    ) {
        let mut ing = posed_ingest();
        let raw = DepthImage {
            header: header(1, stamp_ns),
            camera: CameraIntrinsics { width, height, ..CameraIntrinsics::default() },
            ..DepthImage::default()
        };
        let Ok(out) = ing.admit_depth(2000 * MS, &raw) else { return Ok(()) };
        prop_assert_eq!((width, height), (8, 6), "only the configured size is admitted");
        let mut dst = vec![MaybeUninit::new(-7.0f32); payload_len.unwrap_or(depths.len())];
        match ing.fill_depth(&out, &depths, &mut dst) {
            Ok(()) => {
                let invalid = depths.iter().filter(|v| !(v.is_finite() && **v >= 0.0)).count();
                prop_assert!(!depths.is_empty());
                prop_assert!(invalid as f64 <= 0.5 * depths.len() as f64);
                for (d, s) in dst.iter().zip(&depths) {
                    // SAFETY: dst was initialised when it was made.
                    let d = unsafe { d.assume_init() };
                    if s.is_finite() && *s >= 0.0 {
                        prop_assert_eq!(d, *s);
                    } else {
                        prop_assert!(d.is_nan(), "{s} became {d}");
                    }
                }
            }
            Err(DropReason::WrongSize) => prop_assert_ne!(dst.len(), depths.len()),
            Err(DropReason::TooManyInvalid) => {}
            Err(other) => panic!("unexpected drop {other:?}"),
        }
    }

    #[test]
    fn rgb_and_instance_payloads_of_the_wrong_length_are_dropped_as_wrong_size(
        stride in prop_oneof![Just(24u32), 0..40u32],
        src_len in 0..200usize,
        dst_len in 0..200usize,
    ) {
        let mut ing = posed_ingest();
        let camera = CameraIntrinsics { width: 8, height: 6, ..CameraIntrinsics::default() };
        let raw = RgbImage { header: header(1, 500 * MS), camera, stride_bytes: stride, ..RgbImage::default() };
        if let Ok(out) = ing.admit_rgb(2000 * MS, &raw) {
            prop_assert!(stride >= 24);
            let mut dst = vec![MaybeUninit::uninit(); dst_len];
            let r = ing.fill_rgb(&out, &vec![7u8; src_len], &mut dst);
            prop_assert_eq!(r.is_ok(), src_len == dst_len);
        }
        let raw = InstanceMask { header: header(1, 500 * MS), width: 8, height: 6, ..InstanceMask::default() };
        let out = ing.admit_instances(2000 * MS, &raw).unwrap();
        let mut dst = vec![MaybeUninit::uninit(); dst_len];
        let r = ing.fill_instances(&out, &vec![3u16; src_len], &mut dst);
        prop_assert_eq!(r.is_ok(), src_len == dst_len);
    }

    #[test]
    fn a_scan_with_any_geometry_and_ranges_is_dropped_or_keeps_only_valid_ranges(
        count in prop_oneof![Just(16u32), 0..40u32],
        angle_min in hostile_f32(),
        increment in hostile_f32(),
        ranges in prop::collection::vec(hostile_f32(), 0..40),
        sector_only in any::<bool>(),
    ) {
        let cfg = Config { scan_camera_sector_only: sector_only, ..Config::default() };
        let mut ing = Ingest::new(cfg, &small_robot());
        ing.odom(NOW, &Odometry { header: header(0, 0), ..Odometry::default() }).unwrap();
        let raw = LaserScan {
            header: header(1, 10 * MS),
            angle_min_rad: angle_min,
            angle_increment_rad: increment,
            range_min_m: 0.1,
            range_max_m: 12.0,
            count,
            ..LaserScan::default()
        };
        let Ok(out) = ing.admit_scan(10 * MS, &raw) else { return Ok(()) };
        let mut dst = vec![MaybeUninit::uninit(); count as usize];
        if ing.fill_scan(&out, &ranges, &mut dst).is_ok() {
            prop_assert_eq!(ranges.len(), count as usize);
            for (d, s) in dst.iter().zip(&ranges) {
                // SAFETY: fill_scan wrote every element.
                let d = unsafe { d.assume_init() };
                prop_assert!(d.is_nan() || d == *s, "{s} became {d}");
            }
        }
    }

    #[test]
    fn detections_with_any_boxes_and_confidences_keep_only_valid_ones(
        dets in prop::collection::vec(
            (hostile_f32(), 0..12u32, 0..9u32, 0..12u32, 0..9u32, any::<u32>()),
            0..12,
        ),
    ) {
        let mut ing = Ingest::new(Config::default(), &small_robot());
        let src: Vec<Detection> = dets
            .iter()
            .map(|&(confidence, x0_px, y0_px, x1_px, y1_px, far)| Detection {
                confidence: if far % 7 == 0 { confidence * 1e30 } else { confidence / 10.0 },
                x0_px,
                y0_px,
                x1_px: if far % 5 == 0 { far } else { x1_px },
                y1_px,
                ..Detection::default()
            })
            .collect();
        let raw = Detections { header: header(1, 5 * MS), image_seq: 1, count: src.len() as u32, _reserved: 0 };
        let (out, kept) = ing.detections(10 * MS, &raw, &src).unwrap();
        prop_assert_eq!(out.count as usize, kept.len());
        for d in kept {
            prop_assert!((0.0..=1.0).contains(&d.confidence));
            prop_assert!(d.x0_px < d.x1_px && d.x1_px <= 8 && d.y0_px < d.y1_px && d.y1_px <= 6);
        }
        prop_assert_eq!(kept.len() as u64 + ing.counters().total(), src.len() as u64);
    }
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    /// Ranges were checked finite as f64, then stored as f32: 1e39 became an infinite range.
    #[test]
    fn a_range_beyond_f32_is_a_bad_number() {
        assert_eq!(
            carmen::parse_line("FLASER 3 1.0 1e39 3.0 0.5 0.25 0.1 0.5 0.25 0.1 12.5 pippo 12.5"),
            Err(LineError::BadNumber(3))
        );
    }

    /// Only a lower bound was checked; the history is allocated up front, so a huge length
    /// passed validation and panicked with a capacity overflow when ingest started.
    #[test]
    fn an_absurd_pose_history_length_is_refused_naming_the_key() {
        let path = std::path::Path::new("sensor_ingest.toml");
        let text = "pose_history_len = 9223372036854775807";
        let c: Config = seeker_runtime::config::parse_config(path, text, &[]).unwrap();
        match c.validate(path) {
            Err(seeker_runtime::ConfigError::Invalid { key, .. }) => {
                assert_eq!(key, "pose_history_len")
            }
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    /// The copy into the loaned sample only debug-asserted equal lengths: a short payload left
    /// part of the sample uninitialised in a release build and panicked in a debug one.
    #[test]
    fn an_rgb_payload_shorter_than_its_sample_is_dropped_as_wrong_size() {
        let mut ing = posed_ingest();
        let camera = CameraIntrinsics {
            width: 8,
            height: 6,
            ..CameraIntrinsics::default()
        };
        let raw = RgbImage {
            header: header(1, 500 * MS),
            camera,
            stride_bytes: 24,
            ..RgbImage::default()
        };
        let out = ing.admit_rgb(2000 * MS, &raw).unwrap();
        let mut dst = vec![MaybeUninit::uninit(); 24 * 6];
        assert_eq!(
            ing.fill_rgb(&out, &[0u8; 10], &mut dst),
            Err(DropReason::WrongSize)
        );
        assert_eq!(ing.accepted(Stream::Rgb), 0);
        assert_eq!(ing.counters().get(DropReason::WrongSize), 1);
    }
}
