//! The process adapter: one zero-copy subscription per configured topic, encoding in the callback
//! (so the shared-memory sample is released at once) and a bounded queue to the writer thread.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use ipc_types::{
    ClockTick, DepthImage, Detections, FrontierList, GridMap, Heartbeat, LaserScan, LogRecord,
    Message, MissionStatus, Odometry, PoseStamped, ProfileReport, RgbImage, SceneEvent, SceneGraph,
    SliceMessage, SpanBatch, Task, VlmAnswer, VlmRequest, Waypoint,
};
use seeker_runtime::{
    CallbackResult, Ctx, Executor, Runtime, RuntimeOptions, ServiceArgs, ServiceResult, StopReason,
    WaitMode, load_config,
};
use tracing::{error, info, warn};

use crate::channels::{ChannelSpec, TopicKind, channel_spec, odom_child_frame, qos_of};
use crate::config::{Config, Resolved};
use crate::encode::{self, EncodeError};
use crate::encode_nav;
use crate::read::{leftovers, recover_all};
use crate::writer::{Record, RecordQueue, Rotating, Stats, WriterOptions, spawn_writer};

/// The recorder's state: the writer queue, or nothing once the output could not be opened (then
/// every message is dropped and counted, and the rest of the pipeline runs on).
pub struct Recorder {
    queue: Option<RecordQueue>,
    stats: Arc<Stats>,
}

impl Recorder {
    fn push(
        &mut self,
        ctx: &Ctx,
        channel: usize,
        stamp_ns: u64,
        encoded: Result<Vec<u8>, EncodeError>,
    ) -> CallbackResult {
        let data = match encoded {
            Ok(d) => d,
            Err(e) => {
                self.stats.encode_errors.fetch_add(1, Ordering::Relaxed);
                return Err(e.into());
            }
        };
        match &self.queue {
            Some(q) => {
                q.push(Record {
                    channel,
                    log_time_ns: ctx.now_ns(),
                    publish_time_ns: stamp_ns,
                    data,
                });
            }
            None => {
                self.stats
                    .dropped_write_failed
                    .fetch_add(1, Ordering::Relaxed);
            }
        }
        Ok(())
    }
}

/// Records every message of `topic` with `encode`, stamped with the message's own time.
fn record_messages<M: Message>(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    topic: &str,
    channel: usize,
    encode: impl Fn(&M) -> Result<Vec<u8>, EncodeError> + 'static,
) -> Result<(), seeker_runtime::ports::PortError> {
    exec.on_message(
        rt.subscriber::<M>(topic, qos_of(topic))?,
        move |s, ctx, m| s.push(ctx, channel, m.header().stamp_ns, encode(m)),
    );
    Ok(())
}

/// Records every header + slice sample of `topic` with `encode`, read in place from shared memory.
fn record_slices<M: SliceMessage>(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    topic: &str,
    channel: usize,
    encode: impl Fn(&M, &[M::Element]) -> Result<Vec<u8>, EncodeError> + 'static,
) -> Result<(), seeker_runtime::ports::PortError> {
    exec.on_slice(
        rt.slice_subscriber::<M>(topic, qos_of(topic))?,
        WaitMode::Block,
        move |s, ctx, x| {
            let h = x.header();
            s.push(ctx, channel, h.header().stamp_ns, encode(h, x.payload()))
        },
    );
    Ok(())
}

fn subscribe(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    channel: usize,
    topic: &str,
    kind: TopicKind,
    r: &Resolved,
) -> Result<(), seeker_runtime::ports::PortError> {
    use TopicKind as K;
    let (e, t, c) = (exec, topic, channel);
    match kind {
        K::Depth => {
            let d = r.depth_decimation;
            record_slices(e, rt, t, c, move |h: &DepthImage, p| encode::depth(h, p, d))
        }
        K::Rgb => record_slices::<RgbImage>(e, rt, t, c, encode::rgb),
        K::RgbPng => record_slices::<RgbImage>(e, rt, t, c, encode::rgb_png),
        K::Scan => record_slices::<LaserScan>(e, rt, t, c, encode::scan),
        K::Grid => record_slices::<GridMap>(e, rt, t, c, encode::grid),
        K::Detections => record_slices::<Detections>(e, rt, t, c, encode::detections),
        K::Odometry => {
            let child = odom_child_frame(topic);
            record_messages(e, rt, t, c, move |m: &Odometry| encode::odometry(m, child))
        }
        K::Pose => record_messages::<PoseStamped>(e, rt, t, c, encode::pose_stamped),
        K::Clock => record_messages::<ClockTick>(e, rt, t, c, encode::clock),
        K::Profile => record_messages::<ProfileReport>(e, rt, t, c, encode::profile),
        K::Heartbeat => record_messages::<Heartbeat>(e, rt, t, c, encode::heartbeat),
        K::Trace => record_slices::<SpanBatch>(e, rt, t, c, encode::trace),
        K::Log => record_messages::<LogRecord>(e, rt, t, c, encode_nav::log),
        K::Scene => record_slices::<SceneGraph>(e, rt, t, c, encode_nav::scene),
        K::Frontiers => record_slices::<FrontierList>(e, rt, t, c, encode_nav::frontiers),
        K::VlmRequest => record_slices::<VlmRequest>(e, rt, t, c, encode_nav::vlm_request),
        K::VlmAnswer => record_messages::<VlmAnswer>(e, rt, t, c, encode_nav::vlm_answer),
        K::Waypoint => record_messages::<Waypoint>(e, rt, t, c, encode_nav::waypoint),
        K::MissionStatus => {
            record_messages::<MissionStatus>(e, rt, t, c, encode_nav::mission_status)
        }
        K::Task => record_messages::<Task>(e, rt, t, c, encode_nav::task),
        K::SceneEvent => record_messages::<SceneEvent>(e, rt, t, c, encode_nav::scene_event),
    }
}

/// Entry point of `seeker service recorder`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args.config_file().to_owned();
    let mut r = cfg.resolve(&file)?;
    // A relative `out_dir` lives in the run's output directory when the run has one (`seeker run
    // --out DIR` → `DIR/recordings`), beside its report; otherwise in the working directory.
    if r.out_dir.is_relative()
        && let Some(base) = std::env::var_os(seeker_runtime::env::ENV_RUN_OUT)
    {
        r.out_dir = PathBuf::from(base).join(&r.out_dir);
    }

    // What a crash left is recovered beside the new recording, on a thread of its own: a
    // restarted recorder records again at once instead of after re-indexing its last file.
    let parts = leftovers(&r.out_dir);
    let recovery = (!parts.is_empty()).then(|| {
        std::thread::spawn(move || {
            for done in recover_all(parts) {
                info!(output = %done.output.display(), messages = done.messages, "recovered a recording an earlier crash left");
            }
        })
    });
    let specs: Vec<ChannelSpec> = r.topics.iter().map(|(t, k)| channel_spec(t, *k)).collect();
    let opts = WriterOptions {
        flush_period: r.flush_period,
        chunk_size_bytes: r.chunk_size_bytes,
        zstd_level: r.zstd_level,
        fsync: r.fsync,
    };
    let stats = Arc::new(Stats::default());
    let writer = match Rotating::create(&r.out_dir, &r.name, &specs, &opts, r.max_file_bytes) {
        Ok(rec) => {
            info!(part = %rec.part().display(), topics = specs.len(), max_file_bytes = r.max_file_bytes, "recording");
            Some(spawn_writer(
                rec,
                r.queue_capacity,
                r.flush_period,
                Arc::clone(&stats),
            )?)
        }
        Err(e) => {
            error!(error = %e, "cannot record; every message will be dropped and counted");
            None
        }
    };

    let rt = Runtime::new(RuntimeOptions::new(&args.name, args.env.clone()))?;
    let mut exec = Executor::new();
    for (i, (topic, kind)) in r.topics.iter().enumerate() {
        subscribe(&mut exec, &rt, i, topic, *kind, &r)?;
    }
    let (queue, handle) = match writer {
        Some(w) => (Some(w.queue), Some(w.handle)),
        None => (None, None),
    };
    let mut state = Recorder {
        queue,
        stats: Arc::clone(&stats),
    };
    let reason = exec.run(rt, &mut state)?;
    if let Some(h) = recovery {
        // A stop request waits for the recovery: the recovered file must be whole.
        let _ = h.join();
    }
    // Closing the queue ends the writer thread, which writes the summary and renames the file.
    drop(state);
    let mut result = Ok(reason);
    if let Some(h) = handle {
        match h.join() {
            Ok(Ok(path)) => info!(path = %path.display(), "recording saved"),
            Ok(Err(e)) => {
                error!(error = %e, "recording incomplete; its .part is recovered on the next start");
                result = Ok(StopReason::Failed(e.to_string()));
            }
            Err(_) => {
                error!("the writer thread panicked");
                result = Ok(StopReason::Failed("writer thread panicked".into()));
            }
        }
    }
    let s = stats.snapshot();
    let dropped = s.dropped_queue_full + s.dropped_write_failed + s.dropped_disk_full;
    if dropped > 0 || s.encode_errors > 0 {
        warn!(
            written = s.written,
            dropped_queue_full = s.dropped_queue_full,
            dropped_write_failed = s.dropped_write_failed,
            dropped_disk_full = s.dropped_disk_full,
            encode_errors = s.encode_errors,
            "recorder dropped messages"
        );
    } else {
        info!(
            written = s.written,
            bytes = s.bytes,
            flushes = s.flushes,
            "recorder done"
        );
    }
    result
}
