//! `seeker replay` fed by a recording made elsewhere: a short episode's sensor streams rewritten
//! the way another robot records them — in Foxglove's schemas (a 16-bit depth camera with its
//! calibration, a BGR colour camera with padded rows, a LiDAR in its own frame, odometry in `/tf`
//! among static transforms) and as a rosbag2 of ROS 2 messages (`sensor_msgs` images, camera info
//! and scans, `nav_msgs/Odometry`, CDR) — mapped onto `raw/*`, go through sensor_ingest and the
//! mapper as live data would: the frames accepted, posed as in the original run, depths within the
//! 16-bit quantisation, colour byte-identical, a map built. A mapping the channels cannot feed is
//! refused before anything runs.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use foxglove::Encode;
use foxglove::messages as fg;
use ipc_types::{DepthImage, LaserScan, Odometry, RgbImage};
use mcap::records::MessageHeader;
use seeker_recorder::ipc_record::{decode_fixed, decode_slice};
use seeker_recorder::read;
use seeker_testkit::cdr::CdrWriter;

mod harness;

use harness::TestRun;

/// A short nearest-frontier episode recorded at full depth resolution.
const EPISODE: &str = r#"
[services.sim]
role = "sim"
settings = { world = "generated:2", robot = "wheeled", speed = 2.0, max_episode_s = 6.0 }

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]
settings = { robot = "wheeled" }

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]

[services.candidate_ranker]
role = "candidate_ranker"
after = ["bev_mapper"]
settings = { policy = "nearest_frontier" }

[services.local_planner]
role = "local_planner"
after = ["candidate_ranker"]

[services.recorder]
role = "recorder"
after = ["local_planner"]
settings = { name = "episode", depth_decimation = 1 }
"#;

/// The pipeline the external recording is replayed into: ingest, mapper, a recorder of what they
/// publish.
const IMPORT: &str = r#"
[services.sensor_ingest]
role = "sensor_ingest"
settings = { robot = "wheeled" }

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]

[services.recorder]
role = "recorder"
after = ["bev_mapper"]
settings = { name = "imported", depth_decimation = 1, topics = ["map/bev"] }
"#;

const DEPTH: &str = "/camera/depth/image_rect_raw";
const INFO: &str = "/camera/depth/camera_info";
const COLOR: &str = "/camera/color/image_raw";
const SCAN: &str = "/scan";
const TF: &str = "/tf";
/// The rosbag2 recording's odometry (`nav_msgs/msg/Odometry`).
const ODOM: &str = "/odom";

/// How the external robot records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    /// Foxglove's protobuf schemas.
    Foxglove,
    /// rosbag2: ROS 2 messages, CDR.
    Ros2,
}

fn ts(ns: u64) -> Option<fg::Timestamp> {
    Some(fg::Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn quat(x: f64, y: f64, z: f64, w: f64) -> Option<fg::Quaternion> {
    Some(fg::Quaternion { x, y, z, w })
}

/// An MCAP writer with one channel per topic, in Foxglove's protobuf schemas or as rosbag2
/// records ROS 2 messages.
struct External {
    w: mcap::Writer<std::io::BufWriter<std::fs::File>>,
    ids: BTreeMap<&'static str, u16>,
    /// Messages by (stamp, odometry first, arrival): written in stamp order at the end, each
    /// logged at its stamp, as a recorder on the robot that logs sensor time would (the pose of
    /// an instant before the images taken at it, as a driver publishes them).
    queued: BTreeMap<(u64, bool, u32), (&'static str, Vec<u8>)>,
    seq: u32,
}

impl External {
    fn new(path: &Path, format: Format) -> Self {
        let f = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
        let mut w = mcap::WriteOptions::new()
            .library("an external robot's recorder")
            .create(f)
            .expect("mcap writer");
        let mut ids = BTreeMap::new();
        let mut channel = |topic: &'static str, s: foxglove::Schema, encoding: &str| {
            let schema = w.add_schema(&s.name, &s.encoding, &s.data).expect("schema");
            let id = w
                .add_channel(schema, topic, encoding, &BTreeMap::new())
                .expect("channel");
            ids.insert(topic, id);
        };
        match format {
            Format::Foxglove => {
                channel(DEPTH, fg::RawImage::get_schema().unwrap(), "protobuf");
                channel(
                    INFO,
                    fg::CameraCalibration::get_schema().unwrap(),
                    "protobuf",
                );
                channel(COLOR, fg::RawImage::get_schema().unwrap(), "protobuf");
                channel(SCAN, fg::LaserScan::get_schema().unwrap(), "protobuf");
                channel(TF, fg::FrameTransforms::get_schema().unwrap(), "protobuf");
            }
            Format::Ros2 => {
                // rosbag2 stores each type's message definition; the importer goes by name.
                let ros2 = |name: &str| foxglove::Schema {
                    name: name.into(),
                    encoding: "ros2msg".into(),
                    data: format!("# {name}\n").into_bytes().into(),
                };
                channel(DEPTH, ros2("sensor_msgs/msg/Image"), "cdr");
                channel(INFO, ros2("sensor_msgs/msg/CameraInfo"), "cdr");
                channel(COLOR, ros2("sensor_msgs/msg/Image"), "cdr");
                channel(SCAN, ros2("sensor_msgs/msg/LaserScan"), "cdr");
                channel(ODOM, ros2("nav_msgs/msg/Odometry"), "cdr");
            }
        }
        Self {
            w,
            ids,
            queued: BTreeMap::new(),
            seq: 0,
        }
    }

    fn write(&mut self, topic: &'static str, stamp_ns: u64, msg: &impl prost::Message) {
        self.write_bytes(topic, stamp_ns, msg.encode_to_vec());
    }

    fn write_bytes(&mut self, topic: &'static str, stamp_ns: u64, data: Vec<u8>) {
        self.seq += 1;
        let odometry = topic == TF || topic == ODOM;
        self.queued
            .insert((stamp_ns, !odometry, self.seq), (topic, data));
    }

    fn finish(mut self) {
        for (i, ((t, _, _), (topic, data))) in
            std::mem::take(&mut self.queued).into_iter().enumerate()
        {
            let header = MessageHeader {
                channel_id: self.ids[topic],
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            };
            self.w
                .write_to_known_channel(&header, &data)
                .expect("write");
        }
        self.w.finish().expect("finish");
    }
}

/// What the external recording holds, to compare the replay against.
#[derive(Default)]
struct Written {
    depth: BTreeMap<u64, (DepthImage, Vec<f32>)>,
    rgb: u64,
    /// Fingerprint of each colour frame's packed `r, g, b` pixels, by stamp.
    rgb_prints: BTreeMap<u64, u64>,
    scans: u64,
    odom: u64,
    /// Stamps of the odometry, the colour frames and the scans.
    odom_stamps: Vec<u64>,
    rgb_stamps: Vec<u64>,
    scan_stamps: Vec<u64>,
}

/// FNV-1a over the packed `r, g, b` triples of an image (row padding left out).
fn fingerprint(h: &RgbImage, px: &[u8]) -> u64 {
    let w = 3 * h.camera.width as usize;
    px.chunks(h.stride_bytes as usize)
        .take(h.camera.height as usize)
        .flat_map(|row| &row[..w])
        .fold(0xcbf2_9ce4_8422_2325, |acc, &b| {
            (acc ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
}

/// Rewrites the episode's `replay/sensor/*` channels as an external robot would record them.
fn externalise(src: &Path, dst: &Path, format: Format) -> Written {
    let mut out = External::new(dst, format);
    let ros2 = format == Format::Ros2;
    let mut written = Written::default();
    let mut calibrated = false;
    read::for_each_record(src, |m, data| {
        match m.topic {
            "replay/sensor/depth" => {
                let (h, px): (DepthImage, Vec<f32>) = decode_slice(data).expect("depth");
                let c = h.camera;
                if !calibrated {
                    let k = vec![c.fx_px, 0.0, c.cx_px, 0.0, c.fy_px, c.cy_px, 0.0, 0.0, 1.0];
                    let cal = fg::CameraCalibration {
                        timestamp: ts(h.header.stamp_ns),
                        frame_id: "camera_depth_optical_frame".into(),
                        width: c.width,
                        height: c.height,
                        distortion_model: "plumb_bob".into(),
                        d: vec![0.0; 5],
                        k,
                        ..fg::CameraCalibration::default()
                    };
                    if ros2 {
                        let mut w = CdrWriter::new(false);
                        w.header(h.header.stamp_ns, "camera_depth_optical_frame")
                            .u32(c.height)
                            .u32(c.width)
                            .string("plumb_bob")
                            .u32(5);
                        for v in [0.0; 5].iter().chain(&cal.k) {
                            w.f64(*v);
                        }
                        out.write_bytes(INFO, h.header.stamp_ns, w.finish());
                    } else {
                        out.write(INFO, h.header.stamp_ns, &cal);
                    }
                    calibrated = true;
                }
                // Millimetres, 0 for no return, as a ROS depth camera publishes.
                let data: Vec<u8> = px
                    .iter()
                    .map(|&d| {
                        if d.is_finite() && d > 0.0 {
                            (d * 1000.0).round().min(65_535.0) as u16
                        } else {
                            0
                        }
                    })
                    .flat_map(u16::to_le_bytes)
                    .collect();
                let img = fg::RawImage {
                    timestamp: ts(h.header.stamp_ns),
                    frame_id: "camera_depth_optical_frame".into(),
                    width: c.width,
                    height: c.height,
                    encoding: "16UC1".into(),
                    step: c.width * 2,
                    data: data.into(),
                };
                if ros2 {
                    out.write_bytes(DEPTH, h.header.stamp_ns, ros2_image(&img));
                } else {
                    out.write(DEPTH, h.header.stamp_ns, &img);
                }
                written.depth.insert(h.header.stamp_ns, (h, px));
            }
            "replay/sensor/rgb" => {
                let (h, px): (RgbImage, Vec<u8>) = decode_slice(data).expect("rgb");
                let (w, ht) = (h.camera.width as usize, h.camera.height as usize);
                // BGR, rows padded to a multiple of 64 bytes.
                let step = (3 * w).div_ceil(64) * 64;
                let mut data = vec![0u8; step * ht];
                for y in 0..ht {
                    for x in 0..w {
                        let s = y * h.stride_bytes as usize + 3 * x;
                        let d = y * step + 3 * x;
                        data[d..d + 3].copy_from_slice(&[px[s + 2], px[s + 1], px[s]]);
                    }
                }
                let img = fg::RawImage {
                    timestamp: ts(h.header.stamp_ns),
                    frame_id: "camera_color_optical_frame".into(),
                    width: w as u32,
                    height: ht as u32,
                    encoding: "bgr8".into(),
                    step: step as u32,
                    data: data.into(),
                };
                if ros2 {
                    out.write_bytes(COLOR, h.header.stamp_ns, ros2_image(&img));
                } else {
                    out.write(COLOR, h.header.stamp_ns, &img);
                }
                written.rgb += 1;
                written.rgb_stamps.push(h.header.stamp_ns);
                written
                    .rgb_prints
                    .insert(h.header.stamp_ns, fingerprint(&h, &px));
            }
            "replay/sensor/scan" => {
                let (h, r): (LaserScan, Vec<f32>) = decode_slice(data).expect("scan");
                let n = h.count as f64;
                let scan = fg::LaserScan {
                    timestamp: ts(h.header.stamp_ns),
                    frame_id: "laser".into(),
                    pose: None,
                    start_angle: h.angle_min_rad as f64,
                    end_angle: h.angle_min_rad as f64 + h.angle_increment_rad as f64 * (n - 1.0),
                    ranges: r.iter().map(|&v| v as f64).collect(),
                    intensities: Vec::new(),
                };
                if ros2 {
                    let mut w = CdrWriter::new(false);
                    w.header(h.header.stamp_ns, "laser");
                    let angle_max = h.angle_min_rad + h.angle_increment_rad * (n as f32 - 1.0);
                    for v in [
                        h.angle_min_rad,
                        angle_max,
                        h.angle_increment_rad,
                        0.0,
                        0.1,
                        h.range_min_m,
                        h.range_max_m,
                    ] {
                        w.f32(v);
                    }
                    w.u32(r.len() as u32);
                    for v in &r {
                        w.f32(*v);
                    }
                    w.u32(0);
                    out.write_bytes(SCAN, h.header.stamp_ns, w.finish());
                } else {
                    out.write(SCAN, h.header.stamp_ns, &scan);
                }
                written.scans += 1;
                written.scan_stamps.push(h.header.stamp_ns);
            }
            "replay/sensor/odom" => {
                let o: Odometry = decode_fixed(data).expect("odom");
                let p = o.pose_world_base;
                let tf = |parent: &str, child: &str, x, y, q| fg::FrameTransform {
                    timestamp: ts(o.header.stamp_ns),
                    parent_frame_id: parent.into(),
                    child_frame_id: child.into(),
                    translation: Some(fg::Vector3 { x, y, z: p.z_m }),
                    rotation: q,
                };
                // tf2 style: no leading slash; the static transforms beside the odometry.
                let msg = fg::FrameTransforms {
                    transforms: vec![
                        tf("map", "odom", 0.0, 0.0, quat(0.0, 0.0, 0.0, 1.0)),
                        tf(
                            "odom",
                            "base_link",
                            p.x_m,
                            p.y_m,
                            quat(p.qx, p.qy, p.qz, p.qw),
                        ),
                        tf("base_link", "laser", 0.1, 0.0, quat(0.0, 0.0, 0.0, 1.0)),
                    ],
                };
                if ros2 {
                    let mut w = CdrWriter::new(false);
                    w.header(o.header.stamp_ns, "odom")
                        .string("base_link")
                        .pose([p.x_m, p.y_m, p.z_m], [p.qx, p.qy, p.qz, p.qw]);
                    for _ in 0..36 + 6 + 36 {
                        w.f64(0.0);
                    }
                    out.write_bytes(ODOM, o.header.stamp_ns, w.finish());
                } else {
                    out.write(TF, o.header.stamp_ns, &msg);
                }
                written.odom += 1;
                written.odom_stamps.push(o.header.stamp_ns);
            }
            _ => {}
        }
        true
    })
    .expect("read the episode");
    out.finish();
    written
}

/// A Foxglove raw image as `sensor_msgs/msg/Image` (little-endian).
fn ros2_image(img: &fg::RawImage) -> Vec<u8> {
    let mut w = CdrWriter::new(false);
    w.header(
        img.timestamp.map_or(0, |t| {
            u64::from(t.sec()) * 1_000_000_000 + u64::from(t.nsec())
        }),
        &img.frame_id,
    )
    .u32(img.height)
    .u32(img.width)
    .string(&img.encoding)
    .u8(0)
    .u32(img.step)
    .bytes(&img.data);
    w.finish()
}

const MAPS: [&str; 5] = [
    "--map",
    "/camera/depth/image_rect_raw=raw/depth",
    "--map",
    "/camera/depth/camera_info=raw/depth",
    "--map",
];

/// Writes the episode as `format` into `external`, replays it through ingest, mapper and a
/// recorder, and checks what ingest made of it against the original run.
fn import_and_check(t: &TestRun, episode: &Path, external: &Path, format: Format) {
    let written = externalise(episode, external, format);
    assert!(
        written.depth.len() >= 5,
        "{} depth frames",
        written.depth.len()
    );
    assert!(written.rgb > 0 && written.scans > 0 && written.odom > 0);
    // The external file has no seeker channels at all.
    let info = read::validate(external).unwrap_or_else(|e| panic!("{e}"));
    let encoding = match format {
        Format::Foxglove => "protobuf",
        Format::Ros2 => "cdr",
    };
    assert!(info.channels.iter().all(|c| c.message_encoding == encoding));

    t.pipeline("max_duration_s = 40.0", IMPORT);
    let out = format!("imported-{format:?}");
    let mut args: Vec<&str> = MAPS.to_vec();
    args.extend([
        "/camera/color/image_raw=raw/rgb",
        "--map",
        "/scan=raw/scan",
        "--map",
        match format {
            Format::Foxglove => "/tf=raw/odom",
            Format::Ros2 => "/odom=raw/odom",
        },
        "--services",
        "sensor_ingest,bev_mapper,recorder",
        "--speed",
        "0",
        "--lockstep",
        "--out",
        &out,
    ]);
    let (code, text) = t.replay(external, &args);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("damaged=0"), "{text}");
    t.assert_nothing_left();

    // What sensor_ingest published from the imported streams, as the replay's recorder saw it.
    let rec = t.dir.join(format!("{out}/recordings/imported.mcap"));
    let (mut depth, mut rgb, mut scans, mut odom, mut maps) = (0u64, 0u64, 0u64, 0u64, 0u64);
    // Per frame, how far the camera is posed from where the original run posed it.
    let mut pose_errors: Vec<f64> = Vec::new();
    let mut worst_depth = 0.0f32;
    read::for_each_record(&rec, |m, data| {
        match m.topic {
            "replay/sensor/depth" => {
                let (h, px): (DepthImage, Vec<f32>) = decode_slice(data).expect("depth");
                let (orig, opx) = &written.depth[&h.header.stamp_ns];
                let (a, b) = (h.pose_world_camera, orig.pose_world_camera);
                let err = [
                    a.x_m - b.x_m,
                    a.y_m - b.y_m,
                    a.z_m - b.z_m,
                    a.qx.abs() - b.qx.abs(),
                    a.qw.abs() - b.qw.abs(),
                ]
                .iter()
                .fold(0.0f64, |m, d| m.max(d.abs()));
                pose_errors.push(err);
                assert_eq!(h.camera, orig.camera);
                for (x, y) in px.iter().zip(opx) {
                    if y.is_finite() && *y > 0.0 && *y < 65.0 {
                        worst_depth = worst_depth.max((x - y).abs());
                    }
                }
                depth += 1;
            }
            "replay/sensor/rgb" => {
                let (h, px): (RgbImage, Vec<u8>) = decode_slice(data).expect("rgb");
                // The BGR, padded frame comes back as the original RGB pixels.
                assert_eq!(
                    Some(&fingerprint(&h, &px)),
                    written.rgb_prints.get(&h.header.stamp_ns),
                    "colour frame at {} ns",
                    h.header.stamp_ns
                );
                rgb += 1;
            }
            "replay/sensor/scan" => scans += 1,
            "replay/sensor/odom" => odom += 1,
            "map/bev" => maps += 1,
            _ => {}
        }
        true
    })
    .unwrap_or_else(|e| panic!("{}: {e}", rec.display()));
    // Nearly every imported message comes through ingest into the replay's recording. A frame
    // can be posed when an odometry message lies at most `pose_tolerance_ms` (100 ms) before it
    // (the episode's own recorder may have dropped odometry under load: those frames cannot).
    let posable = |stamps: &mut dyn Iterator<Item = u64>| -> u64 {
        stamps
            .filter(|&s| {
                written
                    .odom_stamps
                    .iter()
                    .any(|&o| o <= s && s - o <= 100_000_000)
            })
            .count() as u64
    };
    let most = |n: u64| n * 95 / 100;
    let frames = posable(&mut written.depth.keys().copied());
    let colour = posable(&mut written.rgb_stamps.iter().copied());
    let beams = posable(&mut written.scan_stamps.iter().copied());
    assert!(frames >= 5, "{frames} depth frames with odometry");
    assert!(
        odom >= most(written.odom),
        "{odom} of {}: {text}",
        written.odom
    );
    assert!(depth >= most(frames), "{depth} of {frames}: {text}");
    assert!(rgb >= most(colour), "{rgb} of {colour}: {text}");
    assert!(scans >= most(beams), "{scans} of {beams}: {text}");
    // Posed from the same odometry by the same mounts: most frames exactly where the original
    // run posed them. A frame the live ingest posed before the odometry of its stamp had arrived
    // (held at the previous pose), or one between odometry the episode's recorder dropped, lies
    // up to a few odometry steps away.
    let exact = pose_errors.iter().filter(|e| **e < 1e-6).count();
    let worst = pose_errors.iter().fold(0.0f64, |m, e| m.max(*e));
    eprintln!(
        "{format:?}: {exact} of {} frames posed as in the original run, worst {worst:.4} m; depth within \
         {worst_depth} m; accepted {odom} of {} odometry, {depth} of {frames} depth, {rgb} of \
         {colour} colour, {scans} of {beams} scans (those with odometry)",
        pose_errors.len(),
        written.odom,
    );
    assert!(
        exact * 2 > pose_errors.len(),
        "{format:?}: {exact} of {} frames posed as in the original run: {pose_errors:?}",
        pose_errors.len()
    );
    assert!(
        worst < 0.05,
        "a camera posed {worst} away from the original run"
    );
    assert!(
        worst_depth <= 0.0006,
        "depth off by {worst_depth} m after 16-bit mm"
    );
    assert!(maps > 0, "the mapper published no map: {text}");
    t.assert_nothing_left();
}

#[test]
fn a_recording_made_elsewhere_feeds_sensor_ingest_and_the_mapper_through_a_topic_mapping() {
    let t = TestRun::new("itimport");
    t.pipeline("max_duration_s = 40.0\nclock = \"sim\"", EPISODE);
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(90)), 0, "{}", t.log());
    let episode = t.dir.join("out/recordings/episode.mcap");
    t.assert_nothing_left();
    import_and_check(&t, &episode, &t.dir.join("ros2.mcap"), Format::Ros2);
    let external = t.dir.join("external.mcap");
    import_and_check(&t, &episode, &external, Format::Foxglove);

    // A mapping the channel cannot feed is refused before any process starts, naming what fits.
    let (code, text) = t.replay(&external, &["--map", "/tf=raw/depth", "--out", "refused"]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("foxglove.RawImage"), "{text}");
    let (code, text) = t.replay(&external, &["--out", "nothing"]);
    assert_eq!(code, 2, "{text}");
    assert!(
        text.contains("map its sensor channels onto raw/*"),
        "{text}"
    );
    // … naming the channels it could import and where.
    assert!(
        text.contains("/tf (foxglove.FrameTransforms) → raw/odom")
            && text.contains("/camera/color/image_raw (foxglove.RawImage) → raw/depth or raw/rgb"),
        "{text}"
    );
    t.assert_nothing_left();
}
