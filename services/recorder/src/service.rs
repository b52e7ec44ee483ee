//! The process adapter: one zero-copy subscription per configured topic, encoding in the callback
//! (so the shared-memory sample is released at once) and a bounded queue to the writer thread.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use ipc_types::{
    ClockTick, DepthImage, Detections, FrontierList, GridMap, Heartbeat, LaserScan, LogRecord,
    MissionStatus, Odometry, PoseStamped, ProfileReport, RgbImage, SceneEvent, SceneGraph,
    SpanBatch, Task, VlmAnswer, VlmRequest, Waypoint,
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
use crate::read::recover_leftovers;
use crate::writer::{
    Record, RecordQueue, Recording, Stats, WriterOptions, free_path, spawn_writer,
};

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

fn subscribe(
    exec: &mut Executor<Recorder>,
    rt: &Runtime,
    channel: usize,
    topic: &str,
    kind: TopicKind,
    r: &Resolved,
) -> Result<(), seeker_runtime::ports::PortError> {
    let q = qos_of(topic);
    let w = WaitMode::Block;
    match kind {
        TopicKind::Depth => {
            let d = r.depth_decimation;
            exec.on_slice(
                rt.slice_subscriber::<DepthImage>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(
                        ctx,
                        channel,
                        h.header.stamp_ns,
                        encode::depth(h, x.payload(), d),
                    )
                },
            );
        }
        TopicKind::Rgb => {
            exec.on_slice(
                rt.slice_subscriber::<RgbImage>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(ctx, channel, h.header.stamp_ns, encode::rgb(h, x.payload()))
                },
            );
        }
        TopicKind::Scan => {
            exec.on_slice(
                rt.slice_subscriber::<LaserScan>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(
                        ctx,
                        channel,
                        h.header.stamp_ns,
                        encode::scan(h, x.payload()),
                    )
                },
            );
        }
        TopicKind::Grid => {
            exec.on_slice(
                rt.slice_subscriber::<GridMap>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(
                        ctx,
                        channel,
                        h.header.stamp_ns,
                        encode::grid(h, x.payload()),
                    )
                },
            );
        }
        TopicKind::Detections => {
            exec.on_slice(
                rt.slice_subscriber::<Detections>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(
                        ctx,
                        channel,
                        h.header.stamp_ns,
                        encode::detections(h, x.payload()),
                    )
                },
            );
        }
        TopicKind::Odometry => {
            let child = odom_child_frame(topic);
            exec.on_message(rt.subscriber::<Odometry>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode::odometry(m, child))
            });
        }
        TopicKind::Pose => {
            exec.on_message(rt.subscriber::<PoseStamped>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode::pose_stamped(m))
            });
        }
        TopicKind::Clock => {
            exec.on_message(rt.subscriber::<ClockTick>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode::clock(m))
            });
        }
        TopicKind::Profile => {
            exec.on_message(
                rt.subscriber::<ProfileReport>(topic, q)?,
                move |s, ctx, m| s.push(ctx, channel, m.header.stamp_ns, encode::profile(m)),
            );
        }
        TopicKind::Heartbeat => {
            exec.on_message(rt.subscriber::<Heartbeat>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode::heartbeat(m))
            });
        }
        TopicKind::Scene => {
            exec.on_slice(
                rt.slice_subscriber::<SceneGraph>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(
                        ctx,
                        channel,
                        h.header.stamp_ns,
                        encode_nav::scene(h, x.payload()),
                    )
                },
            );
        }
        TopicKind::Frontiers => {
            exec.on_slice(
                rt.slice_subscriber::<FrontierList>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    let bytes = encode_nav::frontiers(h, x.payload());
                    s.push(ctx, channel, h.header.stamp_ns, bytes)
                },
            );
        }
        TopicKind::VlmRequest => {
            exec.on_slice(
                rt.slice_subscriber::<VlmRequest>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    let bytes = encode_nav::vlm_request(h, x.payload());
                    s.push(ctx, channel, h.header.stamp_ns, bytes)
                },
            );
        }
        TopicKind::VlmAnswer => {
            exec.on_message(rt.subscriber::<VlmAnswer>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode_nav::vlm_answer(m))
            });
        }
        TopicKind::Waypoint => {
            exec.on_message(rt.subscriber::<Waypoint>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode_nav::waypoint(m))
            });
        }
        TopicKind::MissionStatus => {
            exec.on_message(
                rt.subscriber::<MissionStatus>(topic, q)?,
                move |s, ctx, m| {
                    s.push(
                        ctx,
                        channel,
                        m.header.stamp_ns,
                        encode_nav::mission_status(m),
                    )
                },
            );
        }
        TopicKind::Task => {
            exec.on_message(rt.subscriber::<Task>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode_nav::task(m))
            });
        }
        TopicKind::SceneEvent => {
            exec.on_message(rt.subscriber::<SceneEvent>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode_nav::scene_event(m))
            });
        }
        TopicKind::Log => {
            exec.on_message(rt.subscriber::<LogRecord>(topic, q)?, move |s, ctx, m| {
                s.push(ctx, channel, m.header.stamp_ns, encode_nav::log(m))
            });
        }
        TopicKind::Trace => {
            exec.on_slice(
                rt.slice_subscriber::<SpanBatch>(topic, q)?,
                w,
                move |s, ctx, x| {
                    let h = x.header();
                    s.push(
                        ctx,
                        channel,
                        h.header.stamp_ns,
                        encode::trace(h, x.payload()),
                    )
                },
            );
        }
    }
    Ok(())
}

/// Entry point of `seeker service recorder`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("<defaults>"));
    let mut r = cfg.resolve(&file)?;
    // A relative `out_dir` lives in the run's output directory when the run has one (`seeker run
    // --out DIR` → `DIR/recordings`), beside its report; otherwise in the working directory.
    if r.out_dir.is_relative()
        && let Some(base) = std::env::var_os(seeker_runtime::env::ENV_RUN_OUT)
    {
        r.out_dir = PathBuf::from(base).join(&r.out_dir);
    }

    for done in recover_leftovers(&r.out_dir) {
        info!(output = %done.output.display(), messages = done.messages, "recovered a recording an earlier crash left");
    }
    let specs: Vec<ChannelSpec> = r.topics.iter().map(|(t, k)| channel_spec(t, *k)).collect();
    let opts = WriterOptions {
        flush_period: r.flush_period,
        chunk_size_bytes: r.chunk_size_bytes,
        zstd_level: r.zstd_level,
        fsync: r.fsync,
    };
    let stats = Arc::new(Stats::default());
    let path = free_path(&r.out_dir, &r.name);
    let writer = match Recording::create(&path, &specs, &opts) {
        Ok(rec) => {
            info!(part = %rec.part().display(), topics = specs.len(), "recording");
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
    let dropped = s.dropped_queue_full + s.dropped_write_failed;
    if dropped > 0 || s.encode_errors > 0 {
        warn!(
            written = s.written,
            dropped_queue_full = s.dropped_queue_full,
            dropped_write_failed = s.dropped_write_failed,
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
