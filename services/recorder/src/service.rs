//! The process adapter: one zero-copy subscription per configured topic, encoding in the callback
//! (so the shared-memory sample is released at once) and a bounded queue to the writer thread.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use ipc_types::{
    ClockTick, DepthImage, Detections, FrontierList, GridMap, Heartbeat, InstanceMask, LaserScan,
    LogRecord, Message, MissionStatus, Odometry, PoseStamped, ProfileReport, RawBytes, RgbImage,
    SceneEvent, SceneGraph, SliceMessage, SpanBatch, Task, VlmAnswer, VlmRequest, Waypoint,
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
use crate::ipc_record::{self, IpcType, ReplaySlice};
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

/// An encoder of a fixed-size message into one channel's bytes.
type FixedEnc<M> = Box<dyn Fn(&M) -> Result<Vec<u8>, EncodeError>>;
/// An encoder of a header + slice message into one channel's bytes.
type SliceEnc<M> = Box<dyn Fn(&M, &[<M as SliceMessage>::Element]) -> Result<Vec<u8>, EncodeError>>;

/// Records every message of `topic` on each `(channel, encoder)`, stamped with its own time.
fn record_messages<M: Message>(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    topic: &str,
    encoders: Vec<(usize, FixedEnc<M>)>,
) -> Result<(), seeker_runtime::ports::PortError> {
    exec.on_message(
        rt.subscriber::<M>(topic, qos_of(topic))?,
        move |s, ctx, m| {
            let mut result = Ok(());
            for (c, enc) in &encoders {
                let r = s.push(ctx, *c, m.header().stamp_ns, enc(m));
                result = result.and(r);
            }
            result
        },
    );
    Ok(())
}

/// Records every header + slice sample of `topic` on each `(channel, encoder)`, read in place
/// from shared memory: one subscription however many channels the topic feeds.
fn record_slices<M: SliceMessage>(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    topic: &str,
    encoders: Vec<(usize, SliceEnc<M>)>,
) -> Result<(), seeker_runtime::ports::PortError> {
    exec.on_slice(
        rt.slice_subscriber::<M>(topic, qos_of(topic))?,
        WaitMode::Block,
        move |s, ctx, x| {
            let h = x.header();
            let mut result = Ok(());
            for (c, enc) in &encoders {
                let r = s.push(ctx, *c, h.header().stamp_ns, enc(h, x.payload()));
                result = result.and(r);
            }
            result
        },
    );
    Ok(())
}

fn fixed<M: Message>(
    c: usize,
    f: impl Fn(&M) -> Result<Vec<u8>, EncodeError> + 'static,
) -> Vec<(usize, FixedEnc<M>)> {
    vec![(c, Box::new(f))]
}

fn slices<M: SliceMessage>(
    c: usize,
    f: impl Fn(&M, &[M::Element]) -> Result<Vec<u8>, EncodeError> + 'static,
) -> Vec<(usize, SliceEnc<M>)> {
    vec![(c, Box::new(f))]
}

/// The replay channel's encoder of a fixed-size message, if the topic has one.
fn replay_fixed<M: Message>(replay: Option<usize>) -> Vec<(usize, FixedEnc<M>)> {
    replay
        .map(|c| {
            (
                c,
                Box::new(|m: &M| Ok(ipc_record::encode_fixed(m))) as FixedEnc<M>,
            )
        })
        .into_iter()
        .collect()
}

/// The replay channel's encoder of a header + slice message, if the topic has one.
fn replay_slices<M: ReplaySlice>(replay: Option<usize>, d: u32) -> Vec<(usize, SliceEnc<M>)> {
    replay
        .map(|c| {
            let f: SliceEnc<M> = Box::new(move |h: &M, p: &[M::Element]| h.replay_record(p, d));
            (c, f)
        })
        .into_iter()
        .collect()
}

fn subscribe(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    topic: &str,
    ch: &TopicChannels,
    r: &Resolved,
) -> Result<(), seeker_runtime::ports::PortError> {
    use TopicKind as K;
    let (e, t) = (exec, topic);
    let d = r.depth_decimation;
    let rp = ch.replay.map(|(c, _)| c);
    let Some((c, kind)) = ch.viewer else {
        // Recorded for replay only.
        return match ch.replay.map(|(_, ty)| ty) {
            Some(IpcType::Depth) => record_slices(e, rt, t, replay_slices::<DepthImage>(rp, d)),
            Some(IpcType::Rgb) => record_slices(e, rt, t, replay_slices::<RgbImage>(rp, d)),
            Some(IpcType::Instances) => {
                record_slices(e, rt, t, replay_slices::<InstanceMask>(rp, d))
            }
            Some(IpcType::Detections) => {
                record_slices(e, rt, t, replay_slices::<Detections>(rp, d))
            }
            Some(IpcType::Scan) => record_slices(e, rt, t, replay_slices::<LaserScan>(rp, d)),
            Some(IpcType::Odometry) => record_messages(e, rt, t, replay_fixed::<Odometry>(rp)),
            Some(IpcType::Task) => record_messages(e, rt, t, replay_fixed::<Task>(rp)),
            Some(IpcType::MissionStatus) => {
                record_messages(e, rt, t, replay_fixed::<MissionStatus>(rp))
            }
            Some(IpcType::Clock) => record_messages(e, rt, t, replay_fixed::<ClockTick>(rp)),
            None => Ok(()),
        };
    };
    // A topic's viewer kind and replay type name the same message type (`topic_types_agree`).
    match kind {
        K::Depth => {
            let mut v = slices(c, move |h: &DepthImage, p| encode::depth(h, p, d));
            v.extend(replay_slices(rp, d));
            record_slices(e, rt, t, v)
        }
        K::Rgb => {
            let mut v = slices::<RgbImage>(c, encode::rgb);
            v.extend(replay_slices(rp, d));
            record_slices(e, rt, t, v)
        }
        K::RgbPng => record_slices(e, rt, t, slices::<RgbImage>(c, encode::rgb_png)),
        K::Scan => {
            let mut v = slices::<LaserScan>(c, encode::scan);
            v.extend(replay_slices(rp, d));
            record_slices(e, rt, t, v)
        }
        K::Grid => record_slices(e, rt, t, slices::<GridMap>(c, encode::grid)),
        K::Detections => {
            let mut v = slices::<Detections>(c, encode::detections);
            v.extend(replay_slices(rp, d));
            record_slices(e, rt, t, v)
        }
        K::Odometry => {
            let child = odom_child_frame(topic);
            let mut v = fixed(c, move |m: &Odometry| encode::odometry(m, child));
            v.extend(replay_fixed(rp));
            record_messages(e, rt, t, v)
        }
        K::Pose => record_messages(e, rt, t, fixed::<PoseStamped>(c, encode::pose_stamped)),
        K::Clock => {
            let mut v = fixed::<ClockTick>(c, encode::clock);
            v.extend(replay_fixed(rp));
            record_messages(e, rt, t, v)
        }
        K::Profile => record_messages(e, rt, t, fixed::<ProfileReport>(c, encode::profile)),
        K::Heartbeat => record_messages(e, rt, t, fixed::<Heartbeat>(c, encode::heartbeat)),
        K::Trace => record_slices(e, rt, t, slices::<SpanBatch>(c, encode::trace)),
        K::Log => record_messages(e, rt, t, fixed::<LogRecord>(c, encode_nav::log)),
        K::Scene => record_slices(e, rt, t, slices::<SceneGraph>(c, encode_nav::scene)),
        K::Frontiers => record_slices(e, rt, t, slices::<FrontierList>(c, encode_nav::frontiers)),
        K::VlmRequest => record_slices(e, rt, t, slices::<VlmRequest>(c, encode_nav::vlm_request)),
        K::VlmAnswer => record_messages(e, rt, t, fixed::<VlmAnswer>(c, encode_nav::vlm_answer)),
        K::VlmLog => record_slices(e, rt, t, slices::<RawBytes>(c, encode_nav::vlm_log)),
        K::Waypoint => record_messages(e, rt, t, fixed::<Waypoint>(c, encode_nav::waypoint)),
        K::MissionStatus => {
            let mut v = fixed::<MissionStatus>(c, encode_nav::mission_status);
            v.extend(replay_fixed(rp));
            record_messages(e, rt, t, v)
        }
        K::Task => {
            let mut v = fixed::<Task>(c, encode_nav::task);
            v.extend(replay_fixed(rp));
            record_messages(e, rt, t, v)
        }
        K::SceneEvent => record_messages(e, rt, t, fixed::<SceneEvent>(c, encode_nav::scene_event)),
    }
}

/// Channel specs (viewer channels first, then `replay/<topic>`) and each topic's channels.
pub fn plan_channels(r: &Resolved) -> (Vec<ChannelSpec>, Vec<(String, TopicChannels)>) {
    let mut specs: Vec<ChannelSpec> = r.topics.iter().map(|(t, k)| channel_spec(t, *k)).collect();
    let mut topics: Vec<(String, TopicChannels)> = r
        .topics
        .iter()
        .enumerate()
        .map(|(i, (t, k))| {
            (
                t.clone(),
                TopicChannels {
                    viewer: Some((i, *k)),
                    replay: None,
                },
            )
        })
        .collect();
    for (t, ty) in &r.replay_topics {
        let c = specs.len();
        specs.push(ChannelSpec {
            topic: format!("{}{t}", ipc_record::TOPIC_PREFIX),
            message_encoding: ipc_record::ENCODING,
            schema: ty.schema(),
        });
        match topics.iter_mut().find(|(seen, _)| seen == t) {
            Some((_, ch)) => ch.replay = Some((c, *ty)),
            None => topics.push((
                t.clone(),
                TopicChannels {
                    viewer: None,
                    replay: Some((c, *ty)),
                },
            )),
        }
    }
    (specs, topics)
}

/// What one topic is recorded on: its viewer channel, its replay channel, or both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicChannels {
    pub viewer: Option<(usize, TopicKind)>,
    pub replay: Option<(usize, IpcType)>,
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
    // restarted recorder records again at once instead of after re-indexing its last file. The
    // leftovers are listed before the new `.part` exists; the thread starts once every
    // subscription is open (below), since recompressing a file is seconds of CPU that would
    // otherwise slow the port set-up and so lengthen the recording gap.
    let parts = leftovers(&r.out_dir);
    let (specs, topics) = plan_channels(&r);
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
    for (topic, ch) in &topics {
        subscribe(&mut exec, &rt, topic, ch, &r)?;
    }
    let (queue, handle) = match writer {
        Some(w) => (Some(w.queue), Some(w.handle)),
        None => (None, None),
    };
    let recovery = (!parts.is_empty()).then(|| {
        std::thread::spawn(move || {
            for done in recover_all(parts) {
                info!(output = %done.output.display(), messages = done.messages, "recovered a recording an earlier crash left");
            }
        })
    });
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
