//! sensor_ingest's cost, without IPC: the per-frame work on a 640×480 depth + RGB frame
//! (validation, pose interpolation, writing the output payloads; target ≤ 1 ms median), and a
//! CARMEN log replayed through parse + validation + pose path as fast as possible, against the
//! log's real duration (target ≥ 50× real time).

use std::hint::black_box;
use std::mem::MaybeUninit;
use std::path::PathBuf;
use std::time::Instant;

use hdrhistogram::Histogram;
use ipc_types::{CameraIntrinsics, DepthImage, MsgHeader, Odometry, RgbImage};
use seeker_runtime::ConfigError;
use seeker_sensor_ingest::carmen::{self, CarmenError, Record};
use seeker_sensor_ingest::frames::{planar, to_pose3};
use seeker_sensor_ingest::{Config, Ingest, Stream, replay};

use crate::report::{BenchReport, BenchResult, Ratio};

/// The Intel Research Lab log, relative to the repository root.
pub const DEFAULT_CARMEN_LOG: &str = "../shared/data/carmen/intel-corrected.log.gz";

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    /// Measured camera frames.
    pub frames: usize,
    /// Unmeasured frames first (caches, page faults of the output buffers).
    pub warmup: usize,
    /// The CARMEN log to replay; skipped with a note when absent.
    pub carmen_log: PathBuf,
    /// Replays of the log measured.
    pub carmen_runs: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            frames: 500,
            warmup: 50,
            carmen_log: PathBuf::from(DEFAULT_CARMEN_LOG),
            carmen_runs: 5,
        }
    }
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IngestBenchError {
    /// The robot description is invalid.
    #[error(transparent)]
    Robot(#[from] ConfigError),
    /// The CARMEN log exists but could not be read.
    #[error(transparent)]
    Carmen(#[from] CarmenError),
    /// The pipeline refused a frame the benchmark builds as valid.
    #[error("benchmark frame dropped: {0}")]
    Dropped(#[from] seeker_sensor_ingest::DropReason),
}

const MS: u64 = 1_000_000;

fn histogram() -> Histogram<u64> {
    Histogram::<u64>::new_with_bounds(1, 600_000_000_000, 3).expect("static bounds")
}

/// Runs both parts.
pub fn run(opts: &Options) -> Result<BenchReport, IngestBenchError> {
    let robot = seeker_runtime::robot::resolve("wheeled")?;
    let mut report = BenchReport {
        bench: "ingest".into(),
        results: Vec::new(),
        ratios: Vec::new(),
        notes: Vec::new(),
    };
    report.results.push(frames(opts, &robot)?);
    report.notes.push(format!(
        "frame: {}x{} depth (2% NaN) + RGB, validation + pose interpolation + output payload writes",
        robot.camera.width, robot.camera.height
    ));
    if opts.carmen_log.exists() {
        carmen_replay(opts, &mut report)?;
    } else {
        report.notes.push(format!(
            "CARMEN part skipped: {} not found",
            opts.carmen_log.display()
        ));
    }
    Ok(report)
}

fn frames(
    opts: &Options,
    robot: &seeker_runtime::robot::Embodiment,
) -> Result<BenchResult, IngestBenchError> {
    let (w, h) = (robot.camera.width, robot.camera.height);
    let pixels = (w * h) as usize;
    let mut ing = Ingest::new(Config::default(), robot);
    let camera = CameraIntrinsics {
        width: w,
        height: h,
        ..CameraIntrinsics::default()
    };
    let depth_src: Vec<f32> = (0..pixels)
        .map(|i| {
            if i % 50 == 0 {
                f32::NAN
            } else {
                0.5 + (i % 450) as f32 * 0.01
            }
        })
        .collect();
    let rgb_src: Vec<u8> = (0..pixels * 3).map(|i| (i % 251) as u8).collect();
    let mut depth_dst = vec![MaybeUninit::<f32>::uninit(); pixels];
    let mut rgb_dst = vec![MaybeUninit::<u8>::uninit(); pixels * 3];
    let mut hist = histogram();
    let odom = |stamp_ns: u64, x_m: f64, yaw_rad: f64| Odometry {
        header: MsgHeader {
            stamp_ns,
            ..MsgHeader::default()
        },
        pose_world_base: to_pose3(&planar(x_m, 0.0, yaw_rad)),
        ..Odometry::default()
    };
    // A pose before the first frame, so that every frame lies between two odometry poses.
    ing.odom(100 * MS, &odom(50 * MS, -0.015, -0.005))?;
    for i in 0..(opts.warmup + opts.frames) as u64 {
        let stamp_ns = (i + 1) * 100 * MS;
        // Odometry ahead of the frame, so its pose is interpolated between two odometry poses.
        let next = odom(stamp_ns + 20 * MS, i as f64 * 0.03, i as f64 * 0.01);
        ing.odom(stamp_ns + 50 * MS, &next)?;
        let header = MsgHeader {
            seq: i,
            stamp_ns,
            ..MsgHeader::default()
        };
        let depth = DepthImage {
            header,
            camera,
            ..DepthImage::default()
        };
        let rgb = RgbImage {
            header,
            camera,
            stride_bytes: 3 * w,
            ..RgbImage::default()
        };
        let now_ns = stamp_ns + 50 * MS;
        let started = Instant::now();
        let d = ing.admit_depth(now_ns, &depth)?;
        ing.fill_depth(&d, &depth_src, &mut depth_dst)?;
        let c = ing.admit_rgb(now_ns, &rgb)?;
        ing.fill_rgb(&c, &rgb_src, &mut rgb_dst)?;
        let ns = started.elapsed().as_nanos() as u64;
        black_box((&depth_dst, &rgb_dst, d, c));
        if i >= opts.warmup as u64 {
            hist.saturating_record(ns.max(1));
        }
    }
    Ok(BenchResult::from_histogram(
        "frame 640x480 depth+rgb",
        "us",
        &hist,
    ))
}

fn carmen_replay(opts: &Options, report: &mut BenchReport) -> Result<(), IngestBenchError> {
    let robot = seeker_runtime::robot::resolve("wheeled")?;
    let bytes = std::fs::read(&opts.carmen_log).map_err(|source| CarmenError::Open {
        path: opts.carmen_log.clone(),
        source,
    })?;
    let cfg = Config::default();
    let mut hist = histogram();
    let mut duration_s = 0.0;
    let mut last: Option<Ingest> = None;
    let mut records = 0;
    for _ in 0..opts.carmen_runs.max(1) {
        let started = Instant::now();
        let log = carmen::read_bytes(&bytes);
        if let Some(e) = log.error {
            return Err(e.into());
        }
        duration_s = log.duration_s();
        records = log.records.len();
        let mut ing = Ingest::new(cfg.clone(), &robot)
            .with_log_lidar(log.front_laser_offset_m.unwrap_or(0.0));
        let mut dst = Vec::new();
        let mut rp = replay::Replay::new(log);
        while let Some((rec, now_ns)) = rp.next_due(std::time::Duration::ZERO, 0.0) {
            match rec {
                Record::Laser(l) => {
                    let raw = replay::scan_header(l, cfg.carmen_range_max_m);
                    if let Ok(out) = ing.admit_scan(now_ns, &raw) {
                        dst.resize(l.ranges_m.len(), MaybeUninit::uninit());
                        let _ = ing.fill_scan(&out, &l.ranges_m, &mut dst);
                        black_box((&dst, out));
                    }
                }
                Record::Odom(o) => {
                    let _ = black_box(ing.odom(now_ns, &replay::odometry(o)));
                }
            }
        }
        hist.saturating_record((started.elapsed().as_nanos() as u64).max(1));
        last = Some(ing);
    }
    let r = BenchResult::from_histogram("carmen_intel replay", "ms", &hist);
    let factor = if r.p50 > 0.0 {
        duration_s / (r.p50 / 1e3)
    } else {
        0.0
    };
    report.results.push(r);
    report.ratios.push(Ratio {
        name: "carmen_intel realtime_factor".into(),
        value: factor,
    });
    if let Some(ing) = last {
        let drops: Vec<String> = ing
            .counters()
            .nonzero()
            .map(|(r, n)| format!("{}={n}", r.as_str()))
            .collect();
        report.notes.push(format!(
            "carmen: {} ({records} records, {duration_s:.0} s of log): gunzip + parse + validation + pose; \
             accepted scans {} odom {}; drops {}",
            opts.carmen_log.display(),
            ing.accepted(Stream::Scan),
            ing.accepted(Stream::Odom),
            drops.join(" ")
        ));
    }
    Ok(())
}
