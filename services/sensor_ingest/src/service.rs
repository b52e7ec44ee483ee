//! The process adapter: `raw/*` subscriptions (or a CARMEN replay timer) in, `sensor/*` publishers
//! out, every decision delegated to [`Ingest`].
//!
//! Drops are not returned as callback errors: the runtime would log each one unthrottled. They
//! are counted per reason in [`Ingest::counters`], warned about at a bounded rate, and summarised
//! at INFO every few seconds (when something changed) and at exit.

use std::path::Path;
use std::time::{Duration, Instant};

use ipc_types::{DepthImage, Detections, InstanceMask, LaserScan, Odometry, RgbImage};
use seeker_runtime::ports::PortError;
use seeker_runtime::robot::{self, Embodiment};
use seeker_runtime::{
    CallbackResult, ConfigError, Ctx, Executor, Publisher, Runtime, RuntimeError, RuntimeOptions,
    ServiceArgs, ServiceResult, SlicePublisher, SliceSample, StopReason, WaitMode, load_config,
};
use tracing::{info, warn};

use crate::carmen::{self, CarmenError, Record};
use crate::config::{Config, Source};
use crate::ingest::Ingest;
use crate::replay::{self, Replay};
use crate::topics;

/// Replay timer period: short enough for sub-millisecond pacing at real time.
const REPLAY_TICK: Duration = Duration::from_millis(1);
/// Most records one replay tick handles at speed 0, so heartbeats and stop requests get through.
const REPLAY_BATCH: usize = 2_000;
/// Period of the INFO summary of accepted frames and drops.
const SUMMARY_PERIOD: Duration = Duration::from_secs(5);

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// The service config or the robot description is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The runtime could not start.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// A port could not be created.
    #[error(transparent)]
    Port(#[from] PortError),
    /// The CARMEN log could not be opened.
    #[error(transparent)]
    Carmen(#[from] CarmenError),
}

/// What a finished run leaves: why it stopped and the final ingest state (counters).
#[derive(Debug)]
pub struct Outcome {
    pub reason: StopReason,
    pub ingest: Ingest,
}

struct CarmenSource {
    replay: Replay,
    started: Option<Instant>,
    speed: f64,
    range_max_m: f32,
    end_run_at_eof: bool,
}

/// The service state: ingest plus the output ports.
struct Service {
    ingest: Ingest,
    depth: SlicePublisher<DepthImage>,
    rgb: SlicePublisher<RgbImage>,
    instances: SlicePublisher<InstanceMask>,
    detections: SlicePublisher<Detections>,
    scan: SlicePublisher<LaserScan>,
    odom: Publisher<Odometry>,
    carmen: Option<CarmenSource>,
    summarised_total: Option<u64>,
}

impl Service {
    fn on_depth(&mut self, ctx: &mut Ctx, s: &SliceSample<DepthImage>) -> CallbackResult {
        let Ok(out) = self.ingest.admit_depth(ctx.now_ns(), s.header()) else {
            return Ok(());
        };
        let mut loan = self.depth.loan(out)?;
        loan.header_mut().header.seq = out.header.seq;
        if self
            .ingest
            .fill_depth(&out, s.payload(), loan.payload_uninit_mut())
            .is_ok()
        {
            loan.send()?;
        }
        Ok(())
    }

    fn on_rgb(&mut self, ctx: &mut Ctx, s: &SliceSample<RgbImage>) -> CallbackResult {
        let Ok(out) = self.ingest.admit_rgb(ctx.now_ns(), s.header()) else {
            return Ok(());
        };
        let mut loan = self.rgb.loan(out)?;
        loan.header_mut().header.seq = out.header.seq;
        if self
            .ingest
            .fill_rgb(&out, s.payload(), loan.payload_uninit_mut())
            .is_ok()
        {
            loan.send()?;
        }
        Ok(())
    }

    fn on_instances(&mut self, ctx: &mut Ctx, s: &SliceSample<InstanceMask>) -> CallbackResult {
        let Ok(out) = self.ingest.admit_instances(ctx.now_ns(), s.header()) else {
            return Ok(());
        };
        let mut loan = self.instances.loan(out)?;
        loan.header_mut().header.seq = out.header.seq;
        if self
            .ingest
            .fill_instances(&out, s.payload(), loan.payload_uninit_mut())
            .is_ok()
        {
            loan.send()?;
        }
        Ok(())
    }

    fn on_detections(&mut self, ctx: &mut Ctx, s: &SliceSample<Detections>) -> CallbackResult {
        let Ok((out, kept)) = self
            .ingest
            .detections(ctx.now_ns(), s.header(), s.payload())
        else {
            return Ok(());
        };
        let mut loan = self.detections.loan(out)?;
        loan.header_mut().header.seq = out.header.seq;
        loan.write_from_slice(kept);
        loan.send()?;
        Ok(())
    }

    fn publish_scan(&mut self, now_ns: u64, raw: &LaserScan, src: &[f32]) -> CallbackResult {
        let Ok(out) = self.ingest.admit_scan(now_ns, raw) else {
            return Ok(());
        };
        let mut loan = self.scan.loan(out)?;
        loan.header_mut().header.seq = out.header.seq;
        if self
            .ingest
            .fill_scan(&out, src, loan.payload_uninit_mut())
            .is_ok()
        {
            loan.send()?;
        }
        Ok(())
    }

    fn on_scan(&mut self, ctx: &mut Ctx, s: &SliceSample<LaserScan>) -> CallbackResult {
        self.publish_scan(ctx.now_ns(), s.header(), s.payload())
    }

    fn on_odom(&mut self, ctx: &mut Ctx, raw: &Odometry) -> CallbackResult {
        self.publish_odom(ctx.now_ns(), raw)
    }

    fn publish_odom(&mut self, now_ns: u64, raw: &Odometry) -> CallbackResult {
        if let Ok(out) = self.ingest.odom(now_ns, raw) {
            self.odom.send(out)?;
        }
        Ok(())
    }

    /// Replays the records due now (at most a batch) through the same path as live data.
    fn on_replay_tick(&mut self, ctx: &mut Ctx) -> CallbackResult {
        let Some(mut src) = self.carmen.take() else {
            return Ok(());
        };
        let started = *src.started.get_or_insert_with(Instant::now);
        let elapsed = started.elapsed();
        let mut result = Ok(());
        for _ in 0..REPLAY_BATCH {
            let Some((rec, now_ns)) = src.replay.next_due(elapsed, src.speed) else {
                break;
            };
            result = match rec {
                Record::Laser(l) => {
                    let raw = replay::scan_header(l, src.range_max_m);
                    self.publish_scan(now_ns, &raw, &l.ranges_m)
                }
                Record::Odom(o) => self.publish_odom(now_ns, &replay::odometry(o)),
            };
            if result.is_err() {
                break;
            }
        }
        if src.replay.done() && !ctx.stopping() {
            info!(
                records = src.replay.position(),
                wall_s = elapsed.as_secs_f64(),
                "CARMEN log replayed"
            );
            self.ingest.log_summary();
            if src.end_run_at_eof {
                ctx.end_run(0);
            }
        } else {
            self.carmen = Some(src);
        }
        result
    }

    fn on_summary(&mut self, _ctx: &mut Ctx) -> CallbackResult {
        let total = self.ingest.counters().total();
        if self.summarised_total != Some(total) {
            self.ingest.log_summary();
            self.summarised_total = Some(total);
        }
        Ok(())
    }
}

/// Runs sensor_ingest on `rt` until it is stopped (or, replaying a log, until the log ends).
pub fn run(rt: Runtime, cfg: Config, robot: &Embodiment) -> Result<Outcome, ServiceError> {
    let cam = &robot.camera;
    let pixels = cam.width as usize * cam.height as usize;
    let log = match cfg.source {
        Source::Topics => None,
        Source::Carmen => {
            let log = carmen::open(Path::new(&cfg.carmen_log))?;
            if let Some(e) = &log.error {
                warn!(
                    error = %e,
                    records = log.records.len(),
                    "CARMEN log read partly; replaying what was read"
                );
            }
            info!(
                log = cfg.carmen_log,
                records = log.records.len(),
                malformed_lines = log.malformed_lines,
                duration_s = log.duration_s(),
                speed = cfg.replay_speed,
                "replaying CARMEN log"
            );
            Some(log)
        }
    };
    let mut ingest = Ingest::new(cfg.clone(), robot);
    if let Some(log) = &log {
        // The log's laser, not the robot's: its offset from PARAM, its own beam count.
        ingest = ingest.with_log_lidar(log.front_laser_offset_m.unwrap_or(0.0));
    }
    let carmen = log.map(|log| CarmenSource {
        replay: Replay::new(log),
        started: None,
        speed: cfg.replay_speed,
        range_max_m: cfg.carmen_range_max_m,
        end_run_at_eof: cfg.end_run_at_eof,
    });
    let mut state = Service {
        ingest,
        depth: rt.slice_publisher(topics::SENSOR_DEPTH, topics::qos(pixels))?,
        rgb: rt.slice_publisher(topics::SENSOR_RGB, topics::qos(pixels * 3))?,
        instances: rt.slice_publisher(topics::SENSOR_INSTANCES, topics::qos(pixels))?,
        detections: rt.slice_publisher(topics::SENSOR_DETECTIONS, topics::qos(64))?,
        scan: rt.slice_publisher(topics::SENSOR_SCAN, topics::qos(robot.lidar.beams as usize))?,
        odom: rt.publisher(topics::SENSOR_ODOM, seeker_runtime::topics::odometry())?,
        carmen: None,
        summarised_total: None,
    };
    let mut exec = Executor::new();
    match carmen {
        None => {
            let q = topics::qos(1);
            exec.on_message(
                rt.subscriber(topics::RAW_ODOM, seeker_runtime::topics::odometry())?,
                Service::on_odom,
            )
            .on_slice(
                rt.slice_subscriber(topics::RAW_DEPTH, q)?,
                WaitMode::Block,
                Service::on_depth,
            )
            .on_slice(
                rt.slice_subscriber(topics::RAW_RGB, q)?,
                WaitMode::Block,
                Service::on_rgb,
            )
            .on_slice(
                rt.slice_subscriber(topics::RAW_INSTANCES, q)?,
                WaitMode::Block,
                Service::on_instances,
            )
            .on_slice(
                rt.slice_subscriber(topics::RAW_DETECTIONS, q)?,
                WaitMode::Block,
                Service::on_detections,
            )
            .on_slice(
                rt.slice_subscriber(topics::RAW_SCAN, q)?,
                WaitMode::Block,
                Service::on_scan,
            );
        }
        Some(src) => {
            state.carmen = Some(src);
            exec.every("carmen_replay", REPLAY_TICK, Service::on_replay_tick);
        }
    }
    exec.every("summary", SUMMARY_PERIOD, Service::on_summary);
    info!(robot = robot.name, source = ?cfg.source, "sensor_ingest starting");
    let reason = exec.run(rt, &mut state)?;
    state.ingest.log_summary();
    Ok(Outcome {
        reason,
        ingest: state.ingest,
    })
}

/// Loads and validates the config named by `args`.
pub fn load(args: &ServiceArgs) -> Result<Config, ConfigError> {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args.config_file();
    cfg.validate(file)?;
    Ok(cfg)
}

/// Entry point of `seeker service sensor_ingest`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg = load(&args)?;
    let robot = robot::resolve(&cfg.robot)?;
    let rt = Runtime::new(RuntimeOptions::new(&args.name, args.env.clone()))?;
    Ok(run(rt, cfg, &robot)?.reason)
}
