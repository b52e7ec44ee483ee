//! The replay service (`seeker service replay`, started by `seeker replay`): publishes the
//! `replay/<topic>` channels of a recording (see [`crate::ipc_record`]) into a fresh pipeline,
//! in the order the recorder received them and paced by their recorded run-clock time, and is
//! the run's clock (`sys/clock`) while it does. Every decision the pipeline takes meanwhile
//! (`decision/waypoint`, each decision once) goes to `decisions.jsonl` in the run's output
//! directory, so two replays of one recording can be compared decision by decision.
//!
//! The file is read on a thread of its own (decompression off the publishing loop) through a
//! bounded queue. A damaged record, or a channel whose layout version this build does not know,
//! is logged and skipped; a file damaged part-way is replayed up to the damage.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::time::{Duration, Instant};

use ipc_types::{
    ClockTick, DepthImage, Detections, InstanceMask, LaserScan, MissionStatus, Name, Odometry,
    RgbImage, SliceMessage, StepDone, Task, Waypoint,
};
use seeker_runtime::ports::{PortError, Publisher, SlicePublisher, Subscriber};
use seeker_runtime::{
    CallbackResult, ClockMode, Ctx, Executor, Qos, Runtime, RuntimeOptions, ServiceArgs,
    ServiceResult, StopReason, load_config, topics,
};
use serde::Deserialize;
use tracing::{info, warn};

use crate::channels::qos_of;
use crate::import::{self, Importer, Source};
use crate::ipc_record::{self, DecodeError, IpcType};
use crate::read::{self, ReadError};

/// Replay settings (`[services.replay.settings]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The recording (`.mcap`) to replay.
    pub file: PathBuf,
    /// Multiple of real time; 0 publishes as fast as the queue delivers.
    pub speed: f64,
    /// Recorded topics not to publish (those a service of the pipeline produces itself).
    pub skip: Vec<String>,
    /// Recorded topic → topic to publish it on (e.g. `"sensor/depth" = "raw/depth"`).
    pub remap: BTreeMap<String, String>,
    /// End the run (exit code 0) once the recording is replayed and `drain_ms` has passed.
    pub end_run_at_eof: bool,
    /// Wall time left for the pipeline's last decisions after the last message.
    pub drain_ms: u64,
    /// Write `decisions.jsonl`.
    pub decisions: bool,
    /// Services to step one after another under the lock-step clock (`run.clock = "lockstep"`),
    /// in pipeline order; empty: every tick goes to every service at once.
    pub lockstep: Vec<String>,
    /// Lock-step: how long to wait for a service's acknowledgement before going on without it
    /// (below the run's heartbeat timeout, which the replay's own loop must meet).
    pub step_timeout_ms: u64,
    /// Decoding of channels recorded by other tools (Foxglove schemas, ROS 1 `/tf`) that
    /// `remap` maps onto seeker's raw sensor topics (see [`crate::import`]).
    pub import: import::Config,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            file: PathBuf::new(),
            speed: 1.0,
            skip: Vec::new(),
            remap: BTreeMap::new(),
            end_run_at_eof: true,
            drain_ms: 1_000,
            decisions: true,
            lockstep: Vec::new(),
            step_timeout_ms: 1_000,
            import: import::Config::default(),
        }
    }
}

/// Where a channel's messages go.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Channel<'a> {
    /// A `replay/<topic>` channel: published byte for byte on (the remapping of) `<topic>`.
    Replay(&'a str),
    /// A channel of another tool, remapped onto the raw sensor topic `target` of type `ty`:
    /// decoded by the importer.
    Import {
        source: Source,
        target: String,
        ty: IpcType,
    },
}

impl Config {
    /// The recorded topic a channel replays, if it is a replay channel not skipped.
    fn source<'a>(&self, channel_topic: &'a str, encoding: &str) -> Option<&'a str> {
        let src = channel_topic.strip_prefix(ipc_record::TOPIC_PREFIX)?;
        (encoding == ipc_record::ENCODING && !self.skip.iter().any(|s| s == src)).then_some(src)
    }

    /// What becomes of a channel: replayed, imported (a remapped channel of another tool whose
    /// schema feeds its target), or nothing; a remapped channel that cannot feed its target is
    /// an error naming the schemas that can.
    fn channel<'a>(
        &self,
        topic: &'a str,
        encoding: &str,
        schema: &str,
    ) -> Result<Option<Channel<'a>>, ReplayError> {
        if let Some(src) = self.source(topic, encoding) {
            return Ok(Some(Channel::Replay(src)));
        }
        if topic.starts_with(ipc_record::TOPIC_PREFIX) || !self.remap.contains_key(topic) {
            return Ok(None);
        }
        let target = self.target(topic);
        let import_error = |why: String| ReplayError::Import {
            topic: topic.to_owned(),
            target: target.clone(),
            why,
        };
        let Some(ty) = IpcType::of_topic(&target).filter(|t| {
            matches!(
                t,
                IpcType::Depth | IpcType::Rgb | IpcType::Scan | IpcType::Odometry
            )
        }) else {
            return Err(import_error(
                "only raw/depth, raw/rgb, raw/scan and raw/odom (or their sensor/ topics) take \
                 imported channels"
                    .into(),
            ));
        };
        match Source::of(schema, encoding) {
            Some(source) if source.feeds(ty) => Ok(Some(Channel::Import { source, target, ty })),
            _ => Err(import_error(format!(
                "schema {schema:?} ({encoding}) cannot be imported onto it; it takes {}",
                import::sources_for(ty)
            ))),
        }
    }

    /// The topic a recorded topic is published on.
    fn target(&self, src: &str) -> String {
        self.remap
            .get(src)
            .cloned()
            .unwrap_or_else(|| src.to_owned())
    }
}

/// The decisions file in the run's output directory.
pub const DECISIONS_FILE: &str = "decisions.jsonl";
/// Records read ahead of the publishing loop.
const READ_AHEAD: usize = 64;
/// The publishing loop's period: fine enough for 10 ms message spacing at 10× real time.
const TICK: Duration = Duration::from_millis(1);
/// Most records one tick publishes, and the most time it spends, so heartbeats and stop requests
/// get through however far behind the replay is.
const BATCH: usize = 256;
const BATCH_TIME: Duration = Duration::from_millis(50);
/// Without a recorded clock, a tick is synthesised whenever recorded time advanced this far.
const SYNTH_CLOCK_NS: u64 = 10_000_000;

/// Why a replay cannot start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReplayError {
    #[error("replay: no file given (settings.file)")]
    NoFile,
    #[error("replay: speed {0} must be finite and ≥ 0")]
    Speed(f64),
    #[error("{0}")]
    Read(#[from] ReadError),
    #[error(
        "{file}: no replay channels (recorded with `replay_topics = []`, or by another tool: \
         map its sensor channels onto raw/* topics to import them{}); nothing to replay",
        importable_hint(importable)
    )]
    NoReplayChannels {
        file: PathBuf,
        /// Channels the importer could take, as `topic (schema) → targets`.
        importable: Vec<String>,
    },
    #[error("--map {topic}={target}: {why}")]
    Import {
        topic: String,
        target: String,
        why: String,
    },
    #[error("import.robot: {0}")]
    Robot(#[from] seeker_runtime::ConfigError),
}

/// One recorded message for the publishing loop.
#[derive(Debug)]
pub struct Item {
    /// Target topic (after remapping).
    pub topic: String,
    pub ty: IpcType,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// What the reader thread sends: messages, then the end (and why it ended early, if it did).
#[derive(Debug)]
pub enum Feed {
    Item(Item),
    /// A message of an imported channel that could not be decoded: counted as damaged.
    Skipped {
        topic: String,
        why: String,
    },
    End(Option<String>),
}

fn importable_hint(importable: &[String]) -> String {
    if importable.is_empty() {
        String::new()
    } else {
        format!("; it has {}", importable.join(", "))
    }
}

/// The replay channels of `file` as (target topic, type), in channel order: from the summary,
/// or for a file without one (truncated, not recovered) from the messages up to the damage.
pub fn plan(cfg: &Config) -> Result<Vec<(String, IpcType)>, ReplayError> {
    let mut channels: Vec<(String, String, String)> = Vec::new();
    match read::info(&cfg.file) {
        Ok(info) => {
            for c in info.channels {
                let schema = c.schema.map(|(n, _)| n).unwrap_or_default();
                channels.push((c.topic, c.message_encoding, schema));
            }
        }
        Err(e @ ReadError::Malformed { .. }) => {
            warn!(error = %e, "recording damaged; replaying what can be read");
            let _ = read::for_each_record(&cfg.file, |m, _| {
                if !channels.iter().any(|(t, _, _)| t == m.topic) {
                    channels.push((m.topic.into(), m.message_encoding.into(), m.schema.into()));
                }
                true
            });
        }
        Err(e) => return Err(e.into()),
    }
    let mut found: Vec<(String, IpcType)> = Vec::new();
    for (topic, encoding, schema) in &channels {
        let src = match cfg.channel(topic, encoding, schema)? {
            None => continue,
            Some(Channel::Replay(src)) => src,
            Some(Channel::Import { target, ty, .. }) => {
                if !found.iter().any(|(t, _)| *t == target) {
                    found.push((target, ty));
                }
                continue;
            }
        };
        let Some(ty) = IpcType::of_schema(schema) else {
            warn!(
                topic,
                schema, "replay channel skipped: its layout is not one this build reads"
            );
            continue;
        };
        let dst = cfg.target(src);
        if !found.iter().any(|(t, _)| *t == dst) {
            found.push((dst, ty));
        }
    }
    if found.is_empty() {
        let importable = channels
            .iter()
            .filter_map(|(topic, encoding, schema)| {
                let source = Source::of(schema, encoding)?;
                let targets: Vec<&str> = [
                    (IpcType::Depth, "raw/depth"),
                    (IpcType::Rgb, "raw/rgb"),
                    (IpcType::Scan, "raw/scan"),
                    (IpcType::Odometry, "raw/odom"),
                ]
                .into_iter()
                .filter(|(t, _)| source.feeds(*t))
                .map(|(_, name)| name)
                .collect();
                Some(format!("{topic} ({schema}) → {}", targets.join(" or ")))
            })
            .collect();
        return Err(ReplayError::NoReplayChannels {
            file: cfg.file.clone(),
            importable,
        });
    }
    Ok(found)
}

/// The importer of `cfg`, with its robot resolved.
pub fn importer(cfg: &Config) -> Result<Importer, ReplayError> {
    let robot = if cfg.import.robot.is_empty() {
        None
    } else {
        Some(seeker_runtime::robot::resolve(&cfg.import.robot)?)
    };
    Ok(Importer::new(cfg.import.clone(), robot.as_ref()))
}

/// Reads `cfg.file` into `tx` (blocking when the loop is behind); ends with [`Feed::End`].
/// Imported channels are decoded here, off the publishing loop.
pub fn spawn_reader(
    cfg: &Config,
    mut importer: Importer,
    tx: SyncSender<Feed>,
) -> std::thread::JoinHandle<()> {
    let cfg = cfg.clone();
    std::thread::spawn(move || {
        let result = read::for_each_record(&cfg.file, |m, data| {
            let (topic, ty, data) = match cfg.channel(m.topic, m.message_encoding, m.schema) {
                Ok(Some(Channel::Replay(src))) => {
                    let Some(ty) = IpcType::of_schema(m.schema) else {
                        return true;
                    };
                    (cfg.target(src), ty, data.to_vec())
                }
                Ok(Some(Channel::Import { source, target, ty })) => {
                    match importer.import(source, ty, data, m.log_time_ns) {
                        Ok(Some(rec)) => (target, ty, rec),
                        Ok(None) => return true,
                        Err(e) => {
                            let skipped = Feed::Skipped {
                                topic: m.topic.to_owned(),
                                why: e.to_string(),
                            };
                            return tx.send(skipped).is_ok();
                        }
                    }
                }
                // Refused by `plan` before the reader starts.
                Ok(None) | Err(_) => return true,
            };
            tx.send(Feed::Item(Item {
                topic,
                ty,
                log_time_ns: m.log_time_ns,
                data,
            }))
            .is_ok()
        });
        let _ = tx.send(Feed::End(result.err().map(|e| e.to_string())));
    })
}

/// A publisher of one replayed topic.
enum Port {
    Depth(SlicePublisher<DepthImage>),
    Rgb(SlicePublisher<RgbImage>),
    Instances(SlicePublisher<InstanceMask>),
    Detections(SlicePublisher<Detections>),
    Scan(SlicePublisher<LaserScan>),
    Odometry(Publisher<Odometry>),
    Task(Publisher<Task>),
    MissionStatus(Publisher<MissionStatus>),
}

/// Why one record was not published.
#[derive(Debug, thiserror::Error)]
enum PublishError {
    #[error("damaged record: {0}")]
    Decode(#[from] DecodeError),
    #[error("{0}")]
    Send(#[from] seeker_runtime::ports::SendError),
}

fn slice_port<M: SliceMessage>(rt: &Runtime, topic: &str) -> Result<SlicePublisher<M>, PortError> {
    // The subscribers' QoS, so that whoever opens the topic first fixes the same one.
    rt.slice_publisher::<M>(topic, qos_of(topic))
}

impl Port {
    /// The publisher of `topic`; `None` for the clock, which the replay publishes itself.
    fn open(rt: &Runtime, topic: &str, ty: IpcType) -> Result<Option<Self>, PortError> {
        let fixed_qos = qos_of(topic);
        Ok(Some(match ty {
            IpcType::Depth => Port::Depth(slice_port(rt, topic)?),
            IpcType::Rgb => Port::Rgb(slice_port(rt, topic)?),
            IpcType::Instances => Port::Instances(slice_port(rt, topic)?),
            IpcType::Detections => Port::Detections(slice_port(rt, topic)?),
            IpcType::Scan => Port::Scan(slice_port(rt, topic)?),
            IpcType::Odometry => Port::Odometry(rt.publisher(topic, fixed_qos)?),
            IpcType::Task => Port::Task(rt.publisher(topic, fixed_qos)?),
            IpcType::MissionStatus => Port::MissionStatus(rt.publisher(topic, fixed_qos)?),
            IpcType::Clock => return Ok(None),
        }))
    }

    /// Publishes a record exactly as recorded (header, sequence number and stamp included), so
    /// that joins by sequence (depth ↔ mask ↔ detections) and stamps hold as they did.
    fn publish(&mut self, rec: &[u8]) -> Result<(), PublishError> {
        use ipc_record::decode_fixed;
        match self {
            Port::Depth(p) => send_slice(p, rec),
            Port::Rgb(p) => send_slice(p, rec),
            Port::Instances(p) => send_slice(p, rec),
            Port::Detections(p) => send_slice(p, rec),
            Port::Scan(p) => send_slice(p, rec),
            Port::Odometry(p) => Ok(p.send_unvalidated(decode_fixed(rec)?).map(drop)?),
            Port::Task(p) => Ok(p.send_unvalidated(decode_fixed(rec)?).map(drop)?),
            Port::MissionStatus(p) => Ok(p.send_unvalidated(decode_fixed(rec)?).map(drop)?),
        }
    }
}

/// Copies the recorded payload straight into a loaned shared-memory sample (no intermediate
/// buffer) and sends it with the recorded header.
fn send_slice<M: SliceMessage>(p: &mut SlicePublisher<M>, rec: &[u8]) -> Result<(), PublishError> {
    let (h, body) = ipc_record::split_slice::<M>(rec)?;
    let mut loan = p.loan(h)?;
    // `loan` numbered the header; the recorded one goes out as it was (sequence numbers join
    // depth, masks and detections).
    *loan.header_mut() = h;
    ipc_record::copy_payload(body, loan.payload_uninit_mut())?;
    loan.send()?;
    Ok(())
}

/// One decision as `decisions.jsonl` holds it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Decision {
    pub stamp_ns: u64,
    pub decision_id: u64,
    pub kind: u32,
    pub ref_id: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub policy: String,
    pub source: String,
}

impl From<&Waypoint> for Decision {
    fn from(w: &Waypoint) -> Self {
        Self {
            stamp_ns: w.header.stamp_ns,
            decision_id: w.decision_id,
            kind: w.kind,
            ref_id: w.ref_id,
            x_m: w.x_m,
            y_m: w.y_m,
            policy: w.policy.as_str().to_owned(),
            source: w.source.as_str().to_owned(),
        }
    }
}

/// Reads a `decisions.jsonl`; lines that do not parse are an error naming the line.
pub fn read_decisions(path: &std::path::Path) -> Result<Vec<Decision>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| format!("{}:{}: {e}", path.display(), i + 1))
        })
        .collect()
}

/// The replay's state.
struct Replay {
    rx: Receiver<Feed>,
    /// Publishers by recorded topic, with their lock-step topic bit.
    ports: HashMap<String, (Port, u64)>,
    speed: f64,
    start: Option<Instant>,
    t0_ns: Option<u64>,
    last_ns: u64,
    /// Wall time from the first to the last message published.
    replay_wall: Duration,
    /// A message read but not yet due.
    pending: Option<Item>,
    ended: Option<Instant>,
    end_run: bool,
    drain: Duration,
    published: u64,
    damaged: u64,
    /// The run's clock.
    clock: Publisher<ClockTick>,
    /// True when the recording has no clock: ticks are synthesised from the messages' times.
    synth_clock: bool,
    last_tick_ns: u64,
    /// Lock-step clock (`None`: free-running).
    stepper: Option<Stepper>,
    /// `decision/waypoint`, read by [`Replay::take_decisions`].
    waypoints: Subscriber<Waypoint>,
    decisions: Option<(std::fs::File, PathBuf)>,
    last_decision: Option<u64>,
    decisions_seen: u64,
}

/// One service under the lock-step clock, as its acknowledgements describe it.
#[derive(Debug, Clone)]
struct Stepped {
    name: String,
    /// Run-clock time its next timer is due (0: not known, step it on every tick).
    next_due_ns: u64,
    /// Topics it reads (a topic-bit set; known from its first acknowledgement).
    inputs: u64,
    /// Topics published on since its last step.
    pending: u64,
    /// It missed a step: still ticked, not waited for until it acknowledges again.
    lagging: bool,
}

/// What the lock-step clock knows of its services: which must be stepped at a tick.
///
/// A service is skipped at a tick when the step would run no callback: its next timer is later
/// and nothing was published on its input topics since its last step (by the replay or by any
/// stepped service), so none of its queues can hold anything new. Skipping changes no result,
/// only the number of round trips.
#[derive(Debug)]
struct StepBook {
    services: Vec<Stepped>,
}

impl StepBook {
    fn new(names: &[String]) -> Self {
        Self {
            services: names
                .iter()
                .map(|name| Stepped {
                    name: name.clone(),
                    next_due_ns: 0,
                    inputs: u64::MAX,
                    pending: 0,
                    lagging: false,
                })
                .collect(),
        }
    }

    /// Whether service `i` must get the tick at `t_ns`.
    fn needs_step(&self, i: usize, t_ns: u64) -> bool {
        let s = &self.services[i];
        s.lagging || s.next_due_ns == 0 || t_ns >= s.next_due_ns || s.pending & s.inputs != 0
    }

    /// Service `i` is handed a tick: it will read everything published so far.
    fn stepping(&mut self, i: usize) {
        self.services[i].pending = 0;
    }

    /// Notes messages on the topics `bits`, sent by service `by` (`None`: the replay).
    fn published_on(&mut self, bits: u64, by: Option<usize>) {
        for (k, s) in self.services.iter_mut().enumerate() {
            if Some(k) != by {
                s.pending |= bits;
            }
        }
    }

    /// Books an acknowledgement; true when it is service `i`'s of the tick at `t_ns`.
    fn acknowledged(&mut self, ack: &StepDone, i: usize, t_ns: u64) -> bool {
        let who = ack.service.as_str();
        let Some(k) = self.services.iter().position(|s| s.name == who) else {
            return false;
        };
        self.published_on(ack.published_topics, Some(k));
        let s = &mut self.services[k];
        if s.lagging {
            s.lagging = false;
            info!(service = who, "acknowledging steps again");
        }
        s.inputs = ack.input_topics;
        if k == i && ack.t_ns >= t_ns {
            // The step just handed out read every input; what the service sent itself is news
            // to it only on topics it also reads.
            s.next_due_ns = ack.next_due_ns;
            s.pending |= ack.published_topics;
            true
        } else {
            // A late acknowledgement of an earlier step says nothing about what the service has
            // read since: step it on every tick until it answers one in turn.
            s.next_due_ns = 0;
            false
        }
    }

    /// Service `i` missed its step.
    fn missed(&mut self, i: usize) {
        let s = &mut self.services[i];
        s.lagging = true;
        s.next_due_ns = 0;
    }
}

/// The lock-step clock: hands each tick to the services in pipeline order and waits for each
/// acknowledgement before the next service gets it (skipping steps that would do nothing, see
/// [`StepBook`]).
struct Stepper {
    book: StepBook,
    sync: Subscriber<StepDone>,
    timeout: Duration,
    timeouts: u64,
    steps: u64,
    skipped: u64,
}

impl Stepper {
    fn new(names: &[String], sync: Subscriber<StepDone>, timeout: Duration) -> Self {
        Self {
            book: StepBook::new(names),
            sync,
            timeout,
            timeouts: 0,
            steps: 0,
            skipped: 0,
        }
    }

    fn step_all(
        &mut self,
        clock: &mut Publisher<ClockTick>,
        tick: ClockTick,
        t_ns: u64,
    ) -> CallbackResult {
        for i in 0..self.book.services.len() {
            if !self.book.needs_step(i, t_ns) {
                self.skipped += 1;
                continue;
            }
            let mut addressed = tick;
            addressed.header.frame_id = Name::new(&self.book.services[i].name);
            self.book.stepping(i);
            clock.send(addressed)?;
            self.steps += 1;
            // A service that missed a step (crashed, restarting, frozen) still gets every tick
            // but is not waited for until it acknowledges one again.
            if self.book.services[i].lagging {
                continue;
            }
            let deadline = Instant::now() + self.timeout;
            loop {
                let mut done = false;
                while let Ok(Some(ack)) = self.sync.receive() {
                    done |= self.book.acknowledged(&ack, i, t_ns);
                }
                if done {
                    break;
                }
                if Instant::now() >= deadline {
                    self.timeouts += 1;
                    warn!(
                        service = self.book.services[i].name,
                        t_s = t_ns as f64 / 1e9,
                        "no step acknowledgement; not waited for until it acknowledges again"
                    );
                    self.book.missed(i);
                    break;
                }
                // Woken by the acknowledgement's notification (a notification that came before
                // the wait still wakes it); the bound only re-checks the deadline.
                let left = deadline.saturating_duration_since(Instant::now());
                match self.sync.listener() {
                    Some(l) => {
                        let _ = l.timed_wait(|_| {}, left.min(Duration::from_millis(10)));
                    }
                    None => std::thread::sleep(Duration::from_micros(50)),
                }
            }
        }
        Ok(())
    }
}

impl Replay {
    fn on_tick(&mut self, ctx: &mut Ctx) -> CallbackResult {
        let start = *self.start.get_or_insert_with(Instant::now);
        self.take_decisions()?;
        if let Some(at) = self.ended {
            if self.end_run && at.elapsed() >= self.drain && !ctx.stopping() {
                let span_s = self.last_ns.saturating_sub(self.t0_ns.unwrap_or(0)) as f64 / 1e9;
                let wall_s = self.replay_wall.as_secs_f64();
                info!(
                    published = self.published,
                    damaged = self.damaged,
                    decisions = self.decisions_seen,
                    step_timeouts = self.stepper.as_ref().map_or(0, |s| s.timeouts),
                    steps = self.stepper.as_ref().map_or(0, |s| s.steps),
                    steps_skipped = self.stepper.as_ref().map_or(0, |s| s.skipped),
                    recorded_s = span_s,
                    wall_s,
                    real_time_factor = span_s / wall_s.max(1e-9),
                    "recording replayed"
                );
                ctx.end_run(0);
            }
            return Ok(());
        }
        let tick_start = Instant::now();
        for _ in 0..BATCH {
            self.take_decisions()?;
            if tick_start.elapsed() >= BATCH_TIME {
                return Ok(());
            }
            let item = match self.pending.take() {
                Some(i) => i,
                None => match self.rx.try_recv() {
                    Ok(Feed::Item(i)) => i,
                    Ok(Feed::Skipped { topic, why }) => {
                        self.damaged += 1;
                        // The first few in full, then a reminder now and then: a channel in an
                        // unsupported encoding would otherwise log every frame.
                        if self.damaged <= 5 || self.damaged.is_multiple_of(100) {
                            warn!(
                                topic,
                                why,
                                skipped = self.damaged,
                                "imported message skipped"
                            );
                        }
                        continue;
                    }
                    Ok(Feed::End(why)) => {
                        if let Some(why) = why {
                            warn!(why, "recording damaged; replayed up to the damage");
                        }
                        self.ended = Some(Instant::now());
                        self.replay_wall = start.elapsed();
                        return Ok(());
                    }
                    Err(TryRecvError::Empty) => return Ok(()),
                    Err(TryRecvError::Disconnected) => {
                        self.ended = Some(Instant::now());
                        self.replay_wall = start.elapsed();
                        return Ok(());
                    }
                },
            };
            let t0 = *self.t0_ns.get_or_insert(item.log_time_ns);
            if self.speed > 0.0 {
                let due_s = item.log_time_ns.saturating_sub(t0) as f64 / 1e9 / self.speed;
                if due_s > start.elapsed().as_secs_f64() {
                    self.pending = Some(item);
                    return Ok(());
                }
            }
            self.last_ns = self.last_ns.max(item.log_time_ns);
            if item.ty == IpcType::Clock {
                match ipc_record::decode_fixed::<ClockTick>(&item.data) {
                    Ok(tick) => self.tick(Some(tick), tick.sim_time_ns)?,
                    Err(e) => {
                        self.damaged += 1;
                        warn!(error = %e, "recorded clock tick skipped");
                    }
                }
                continue;
            }
            if self.synth_clock && item.log_time_ns >= self.last_tick_ns + SYNTH_CLOCK_NS {
                self.tick(None, item.log_time_ns)?;
            }
            let Some((port, bit)) = self.ports.get_mut(&item.topic) else {
                continue;
            };
            match port.publish(&item.data) {
                Ok(()) => {
                    self.published += 1;
                    if let Some(st) = &mut self.stepper {
                        st.book.published_on(*bit, None);
                    }
                }
                Err(PublishError::Decode(e)) => {
                    self.damaged += 1;
                    warn!(topic = item.topic, error = %e, "recorded message skipped");
                }
                Err(PublishError::Send(e)) => return Err(e.into()),
            }
        }
        Ok(())
    }

    /// Advances the run's clock to `t_ns`: the recorded tick as it was (or a synthesised one),
    /// or, under the lock-step clock, the tick handed to each service in turn, each step waited
    /// for until the service acknowledges it.
    fn tick(&mut self, recorded: Option<ClockTick>, t_ns: u64) -> CallbackResult {
        self.last_tick_ns = t_ns;
        let tick = recorded.unwrap_or(ClockTick {
            sim_time_ns: t_ns,
            real_time_factor: self.speed,
            ..ClockTick::default()
        });
        let Some(stepper) = &mut self.stepper else {
            self.clock.send_unvalidated(tick)?;
            self.published += 1;
            return Ok(());
        };
        stepper.step_all(&mut self.clock, tick, t_ns)?;
        self.published += 1;
        Ok(())
    }

    /// Reads the decisions taken since the last call. Polled after every replayed record rather
    /// than left to the executor: the replay's batches run for up to [`BATCH_TIME`], and at many
    /// times real time the topic's two-sample queue would drop decisions meanwhile.
    fn take_decisions(&mut self) -> CallbackResult {
        loop {
            match self.waypoints.receive() {
                Ok(Some(w)) => self.note_decision(&w)?,
                Ok(None) => return Ok(()),
                Err(e @ seeker_runtime::ports::ReceiveError::Transport { .. }) => {
                    return Err(e.into());
                }
                Err(e) => warn!(error = %e, "decision refused"),
            }
        }
    }

    fn note_decision(&mut self, w: &Waypoint) -> CallbackResult {
        // The ranker repeats the decision in force; each decision is written once.
        if self.last_decision == Some(w.decision_id) {
            return Ok(());
        }
        self.last_decision = Some(w.decision_id);
        self.decisions_seen += 1;
        if let Some((f, path)) = &mut self.decisions {
            let line = serde_json::to_string(&Decision::from(w)).map_err(std::io::Error::other)?;
            if let Err(e) = writeln!(f, "{line}") {
                warn!(error = %e, path = %path.display(), "decision not written");
            }
        }
        Ok(())
    }
}

/// Entry point of `seeker service replay`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    if cfg.file.as_os_str().is_empty() {
        return Err(ReplayError::NoFile.into());
    }
    if !(cfg.speed.is_finite() && cfg.speed >= 0.0) {
        return Err(ReplayError::Speed(cfg.speed).into());
    }
    let channels = plan(&cfg)?;
    let importer = importer(&cfg)?;
    info!(file = %cfg.file.display(), speed = cfg.speed, channels = channels.len(), "replaying");
    // The replay is the run's clock: it never waits for `sys/clock` itself.
    let mut opts = RuntimeOptions::new(&args.name, args.env.clone());
    opts.clock = Some(ClockMode::Wall);
    let rt = Runtime::new(opts)?;
    let mut ports = HashMap::new();
    for (topic, ty) in &channels {
        if let Some(port) = Port::open(&rt, topic, *ty)? {
            ports.insert(topic.clone(), (port, topics::topic_bit(topic)));
        }
    }
    let synth_clock = !channels.iter().any(|(_, ty)| *ty == IpcType::Clock);
    let clock = rt.publisher(topics::CLOCK, topics::clock())?;
    let stepper = if cfg.lockstep.is_empty() {
        None
    } else {
        info!(services = ?cfg.lockstep, "lock-step clock");
        let sync = rt.subscriber::<StepDone>(topics::SYNC, topics::many_to_many())?;
        Some(Stepper::new(
            &cfg.lockstep,
            sync,
            Duration::from_millis(cfg.step_timeout_ms),
        ))
    };
    let decisions = if cfg.decisions {
        let dir = std::env::var_os(seeker_runtime::env::ENV_RUN_OUT)
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("."));
        let path = dir.join(DECISIONS_FILE);
        match std::fs::File::create(&path) {
            Ok(f) => Some((f, path)),
            Err(e) => {
                warn!(error = %e, path = %path.display(), "decisions will not be written");
                None
            }
        }
    } else {
        None
    };
    let (tx, rx) = sync_channel(READ_AHEAD);
    let reader = spawn_reader(&cfg, importer, tx);
    let mut state = Replay {
        waypoints: rt.subscriber::<Waypoint>("decision/waypoint", Qos::default())?,
        rx,
        ports,
        speed: cfg.speed,
        start: None,
        t0_ns: None,
        last_ns: 0,
        replay_wall: Duration::ZERO,
        pending: None,
        ended: None,
        end_run: cfg.end_run_at_eof,
        drain: Duration::from_millis(cfg.drain_ms),
        published: 0,
        damaged: 0,
        clock,
        synth_clock,
        last_tick_ns: 0,
        stepper,
        decisions,
        last_decision: None,
        decisions_seen: 0,
    };
    let mut exec = Executor::new();
    exec.every("replay", TICK, Replay::on_tick);
    let reason = exec.run(rt, &mut state)?;
    // Unblock and end the reader, which may be waiting on a full queue.
    drop(state);
    let _ = reader.join();
    Ok(match reason {
        StopReason::Failed(why) => StopReason::Failed(why),
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ack(service: &str, t_ns: u64, next_due_ns: u64, published: u64, inputs: u64) -> StepDone {
        StepDone {
            service: Name::new(service),
            t_ns,
            next_due_ns,
            published_topics: published,
            input_topics: inputs,
            ..StepDone::default()
        }
    }

    #[test]
    fn a_service_is_stepped_only_for_news_on_its_inputs_or_a_due_timer() {
        let (odom, map, status) = (1u64 << 3, 1u64 << 9, 1u64 << 20);
        let mut b = StepBook::new(&["mapper".into(), "planner".into()]);
        // Unknown until the first acknowledgement: stepped on every tick.
        assert!(b.needs_step(0, 10) && b.needs_step(1, 10));
        b.stepping(0);
        assert!(b.acknowledged(&ack("mapper", 10, 200, 0, odom), 0, 10));
        b.stepping(1);
        assert!(b.acknowledged(&ack("planner", 10, 50, status, odom | map), 1, 10));
        // Nobody reads the planner's status and no timer is due.
        assert!(!b.needs_step(0, 20) && !b.needs_step(1, 20));
        // The replay publishes odometry: both read it.
        b.published_on(odom, None);
        assert!(b.needs_step(0, 30) && b.needs_step(1, 30));
        b.stepping(0);
        assert!(b.acknowledged(&ack("mapper", 30, 200, map, odom), 0, 30));
        // Its map is news to the planner (stepped after it in the same tick), not to itself.
        assert!(!b.needs_step(0, 40));
        assert!(b.services[1].pending & map != 0);
        b.stepping(1);
        assert!(b.acknowledged(&ack("planner", 30, 50, 0, odom | map), 1, 30));
        assert!(!b.needs_step(1, 40));
        // The planner's timer falls due.
        assert!(b.needs_step(1, 50) && !b.needs_step(0, 50));
    }

    #[test]
    fn late_or_foreign_acknowledgements_make_a_service_stepped_every_tick() {
        let mut b = StepBook::new(&["a".into(), "b".into()]);
        b.stepping(0);
        assert!(b.acknowledged(&ack("a", 10, 1_000, 0, 1), 0, 10));
        assert!(!b.needs_step(0, 20));
        // An acknowledgement of an older tick, or from a service not being waited for, is not the
        // one awaited and leaves the sender's state unknown.
        assert!(!b.acknowledged(&ack("a", 5, 1_000, 0, 1), 1, 20));
        assert!(b.needs_step(0, 30));
        assert!(!b.acknowledged(&ack("stranger", 30, 0, u64::MAX, 0), 0, 30));
        // A missed step: ticked, and known again after its next acknowledgement in turn.
        b.missed(1);
        assert!(b.needs_step(1, 40));
        b.stepping(1);
        assert!(b.acknowledged(&ack("b", 40, 1_000, 0, 2), 1, 40));
        assert!(!b.services[1].lagging && !b.needs_step(1, 50));
    }
}
