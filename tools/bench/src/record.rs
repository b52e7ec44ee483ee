//! `seeker bench record`: the recorder's cost of recording every default topic at the default
//! rates (wheeled robot: 640×480 depth + RGB + detections at 10 Hz, 360-beam LiDAR at 3.35 Hz,
//! odometry, ground truth and clock at 50 Hz, heartbeats of 3 services at 10 Hz, profiles at
//! 1 Hz), as a share of one core (target ≤ 10 %). Encoding, zstd chunking, flushing and the file
//! writes are measured on one thread, the byte-exact replay channels (`replay/<topic>`) included, with rendered camera frames; the zero-copy receive is not
//! (one shared-memory hop per message, see `seeker bench ipc`).

use std::time::{Duration, Instant};

use ipc_types::{
    CameraIntrinsics, ClockTick, DepthImage, Detection, Detections, Heartbeat, InstanceMask,
    LaserScan, Name, Odometry, PoseStamped, ProfileReport, RgbImage, service_state,
};
use seeker_recorder::writer::{Record, Recording, WriterOptions};
use seeker_recorder::{encode, ipc_record};
use seeker_runtime::procstat::self_usage;
use seeker_runtime::robot;
use seeker_sim::render::{self, CameraFrame, CameraModel};
use seeker_sim::world::{World, WorldConfig, WorldSource};

use crate::report::{BenchReport, BenchResult, Ratio};

/// What the runtime adds to every callback: two clock reads, two HDR histogram records (the
/// callback's and the total) and one span. Samples are the mean of 1000 consecutive callbacks.
fn profiling_overhead_ns() -> Vec<u64> {
    use seeker_runtime::profile::Profiler;
    const BATCH: u64 = 1000;
    let mut p = Profiler::default();
    let ids: Vec<_> = (0..8).map(|i| p.register(&format!("cb{i}"))).collect();
    (0..300)
        .map(|k| {
            let t0 = Instant::now();
            for i in 0..BATCH {
                let started = Instant::now();
                let proc_ns = started.elapsed().as_nanos() as u64;
                p.record_span(
                    ids[(i % 8) as usize],
                    started,
                    proc_ns,
                    Some(1_000 + i),
                    false,
                );
            }
            let per = t0.elapsed().as_nanos() as u64 / BATCH;
            // A new span batch every 4 samples, as the runtime sends one every second.
            if k % 4 == 0 {
                p.drain_spans(|s, _| s.len());
            }
            per
        })
        .collect()
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    /// Seconds of robot time recorded.
    pub seconds: u64,
    /// Depth decimation, as the recorder's `depth_decimation`.
    pub depth_decimation: u32,
    pub world: String,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            seconds: 30,
            depth_decimation: 2,
            world: "generated:1".into(),
        }
    }
}

fn summarize(name: &str, samples_ns: &[u64], cpu_pct: Option<f64>) -> BenchResult {
    BenchResult {
        cpu_pct,
        ..BenchResult::from_ns(name, "ms", samples_ns)
    }
}

/// Runs the benchmark.
pub fn run(opts: &Options) -> Result<BenchReport, String> {
    let source: WorldSource = opts.world.parse().map_err(|e| format!("{e}"))?;
    let world = World::build(&source, &WorldConfig::default()).map_err(|e| e.to_string())?;
    let robot = robot::resolve("wheeled").map_err(|e| e.to_string())?;
    let cam = CameraModel::from_mount(&robot.camera);
    // Frames along a straight drive from the start pose at 0.27 m/s, 10 Hz: consecutive frames
    // look alike, as on a robot, which is what chunk compression sees.
    let mut frames = Vec::new();
    let (mut x, mut y, mut yaw) = (world.start.x_m, world.start.y_m, world.start.yaw_rad);
    for _ in 0..20 {
        let mut f = CameraFrame::new(&cam);
        render::render_camera(&world, x, y, yaw, &cam, &mut f);
        frames.push(f);
        x += 0.027 * yaw.cos();
        y += 0.027 * yaw.sin();
        yaw += 0.01;
    }
    let (w, h) = (cam.width as u32, cam.height as u32);
    let intr = CameraIntrinsics {
        width: w,
        height: h,
        ..CameraIntrinsics::default()
    };

    // The channels the recorder opens on its defaults: viewer channels, then the replay channels.
    let defaults = seeker_recorder::Config {
        depth_decimation: opts.depth_decimation,
        ..seeker_recorder::Config::default()
    };
    let resolved = defaults
        .resolve(std::path::Path::new("<defaults>"))
        .map_err(|e| e.to_string())?;
    let (topics, _) = seeker_recorder::service::plan_channels(&resolved);
    let names: Vec<String> = topics.iter().map(|c| c.topic.clone()).collect();
    let idx = |t: &str| names.iter().position(|d| d == t).expect("default topic");
    let rp = |t: &str| idx(&format!("{}{t}", ipc_record::TOPIC_PREFIX));
    let dir = std::env::temp_dir().join(format!("seeker-bench-record-{}", std::process::id()));
    let path = dir.join("bench.mcap");
    let wopts = WriterOptions::default();
    let mut rec = Recording::create(&path, &topics, &wopts).map_err(|e| e.to_string())?;

    let services = ["sim", "sensor_ingest", "recorder"];
    let (mut depth_ns, mut rgb_ns, mut flush_ns) = (Vec::new(), Vec::new(), Vec::new());
    let mut replay_ns = Vec::new();
    let mut messages = 0u64;
    let mut raw_bytes = 0u64;
    let cpu0 = self_usage().cpu_time_ns;
    let wall0 = Instant::now();
    let tick_ns = 20_000_000u64; // 50 Hz base tick
    let end_ns = opts.seconds * 1_000_000_000;
    let flush_every = wopts.flush_period.as_nanos() as u64;
    let mut next_flush = flush_every;
    let mut next_scan = 0u64;
    let mut t = 0u64;
    let mut frame_no = 0usize;
    let mut put = |rec: &mut Recording, ch: usize, t: u64, data: Vec<u8>| -> Result<(), String> {
        messages += 1;
        raw_bytes += data.len() as u64;
        rec.write(&Record {
            channel: ch,
            log_time_ns: t,
            publish_time_ns: t,
            data,
        })
        .map_err(|e| e.to_string())
    };
    let err = |e: encode::EncodeError| e.to_string();
    while t < end_ns {
        let mut header = ipc_types::MsgHeader {
            stamp_ns: t,
            ..Default::default()
        };
        let odom = Odometry {
            header,
            ..Odometry::default()
        };
        put(
            &mut rec,
            idx("sensor/odom"),
            t,
            encode::odometry(&odom, "base").map_err(err)?,
        )?;
        put(
            &mut rec,
            rp("sensor/odom"),
            t,
            ipc_record::encode_fixed(&odom),
        )?;
        let truth = PoseStamped {
            header,
            ..PoseStamped::default()
        };
        put(
            &mut rec,
            idx("sim/truth_pose"),
            t,
            encode::pose_stamped(&truth).map_err(err)?,
        )?;
        let tick = ClockTick {
            header,
            sim_time_ns: t,
            real_time_factor: 1.0,
        };
        put(
            &mut rec,
            idx("sys/clock"),
            t,
            encode::clock(&tick).map_err(err)?,
        )?;
        put(
            &mut rec,
            rp("sys/clock"),
            t,
            ipc_record::encode_fixed(&tick),
        )?;
        if t.is_multiple_of(100_000_000) {
            let f = &frames[frame_no % frames.len()];
            frame_no += 1;
            header.seq = frame_no as u64;
            let s = Instant::now();
            let d = DepthImage {
                header,
                camera: intr,
                ..DepthImage::default()
            };
            let bytes = encode::depth(&d, &f.depth_m, opts.depth_decimation).map_err(err)?;
            put(&mut rec, idx("sensor/depth"), t, bytes)?;
            depth_ns.push(s.elapsed().as_nanos() as u64);
            let s = Instant::now();
            let r = RgbImage {
                header,
                camera: intr,
                stride_bytes: w * 3,
                ..RgbImage::default()
            };
            put(
                &mut rec,
                idx("sensor/rgb"),
                t,
                encode::rgb(&r, &f.rgb).map_err(err)?,
            )?;
            rgb_ns.push(s.elapsed().as_nanos() as u64);
            let dets = vec![
                Detection {
                    label: Name::new("chair"),
                    confidence: 0.8,
                    ..Detection::default()
                };
                4
            ];
            let dh = Detections {
                header,
                image_seq: frame_no as u64,
                count: dets.len() as u32,
                ..Detections::default()
            };
            put(
                &mut rec,
                idx("sensor/detections"),
                t,
                encode::detections(&dh, &dets).map_err(err)?,
            )?;
            // The replay channels of the same frame: depth and mask decimated, RGB whole.
            let s = Instant::now();
            let dec = opts.depth_decimation;
            put(
                &mut rec,
                rp("sensor/depth"),
                t,
                ipc_record::encode_depth(&d, &f.depth_m, dec).map_err(err)?,
            )?;
            put(
                &mut rec,
                rp("sensor/rgb"),
                t,
                ipc_record::encode_slice(&r, &f.rgb).map_err(err)?,
            )?;
            let mask = InstanceMask {
                header,
                image_seq: frame_no as u64,
                width: w,
                height: h,
            };
            put(
                &mut rec,
                rp("sensor/instances"),
                t,
                ipc_record::encode_instances(&mask, &f.instances, dec).map_err(err)?,
            )?;
            put(
                &mut rec,
                rp("sensor/detections"),
                t,
                ipc_record::encode_slice(&dh, &dets).map_err(err)?,
            )?;
            replay_ns.push(s.elapsed().as_nanos() as u64);
            for s in services {
                let hb = Heartbeat {
                    header,
                    service: Name::new(s),
                    state: service_state::RUNNING,
                    ..Heartbeat::default()
                };
                put(
                    &mut rec,
                    idx("sys/heartbeat"),
                    t,
                    encode::heartbeat(&hb).map_err(err)?,
                )?;
            }
        }
        if t >= next_scan {
            next_scan += (1e9 / 3.35) as u64;
            let ranges: Vec<f32> = (0..360).map(|i| 2.0 + (i as f32 * 0.1).sin()).collect();
            let sh = LaserScan {
                header,
                angle_increment_rad: std::f32::consts::TAU / 360.0,
                range_max_m: 12.0,
                count: 360,
                ..LaserScan::default()
            };
            put(
                &mut rec,
                idx("sensor/scan"),
                t,
                encode::scan(&sh, &ranges).map_err(err)?,
            )?;
            put(
                &mut rec,
                rp("sensor/scan"),
                t,
                ipc_record::encode_slice(&sh, &ranges).map_err(err)?,
            )?;
        }
        if t.is_multiple_of(1_000_000_000) {
            for s in services {
                let p = ProfileReport {
                    header,
                    service: Name::new(s),
                    entry_count: 4,
                    ..ProfileReport::default()
                };
                put(
                    &mut rec,
                    idx("sys/profile"),
                    t,
                    encode::profile(&p).map_err(err)?,
                )?;
            }
        }
        if t >= next_flush {
            next_flush += flush_every;
            let s = Instant::now();
            rec.flush().map_err(|e| e.to_string())?;
            flush_ns.push(s.elapsed().as_nanos() as u64);
        }
        t += tick_ns;
    }
    let done = rec.finish().map_err(|e| e.to_string())?;
    let wall = wall0.elapsed();
    let cpu_ns = self_usage().cpu_time_ns.saturating_sub(cpu0);
    let file_bytes = std::fs::metadata(&done).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_dir_all(&dir);
    let recorded = Duration::from_nanos(end_ns);
    let cpu_pct = cpu_ns as f64 / recorded.as_nanos() as f64 * 100.0;
    let profiling_ns = profiling_overhead_ns();
    Ok(BenchReport {
        bench: "record".into(),
        results: vec![
            BenchResult::from_ns(
                "profiling per callback (timing + histograms + span)",
                "us",
                &profiling_ns,
            ),
            summarize(
                &format!("depth {w}x{h}/{} encode+write", opts.depth_decimation),
                &depth_ns,
                None,
            ),
            summarize(&format!("rgb {w}x{h} encode+write"), &rgb_ns, None),
            summarize(
                "replay records of one camera frame (depth, rgb, mask, detections)",
                &replay_ns,
                None,
            ),
            summarize("flush (zstd chunk + write)", &flush_ns, Some(cpu_pct)),
        ],
        ratios: vec![
            Ratio {
                name: "cpu % of one core at default rates".into(),
                value: cpu_pct,
            },
            Ratio {
                name: "recorded s per wall s".into(),
                value: recorded.as_secs_f64() / wall.as_secs_f64().max(1e-9),
            },
            Ratio {
                name: "zstd ratio (payload / file)".into(),
                value: raw_bytes as f64 / file_bytes.max(1) as f64,
            },
        ],
        notes: vec![
            format!(
                "{} s of default topics: {messages} messages, {:.1} MB payload, {:.1} MB file",
                opts.seconds,
                raw_bytes as f64 / 1e6,
                file_bytes as f64 / 1e6
            ),
            "one thread: encode + zstd level 1 + file writes; excludes the shared-memory receive"
                .into(),
        ],
    })
}
