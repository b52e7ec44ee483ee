//! The service loop: one WaitSet wakes the service for its inputs, timers fire on the run clock,
//! and the runtime sends heartbeats (every 100 ms), profiles (every second) and obeys stop requests.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use ipc_types::{
    ClockTick, Control, FaultCommand, Heartbeat, LogRecord, Message, MsgHeader, Name,
    ProfileReport, SliceMessage, SpanBatch, StepDone, control_command, service_state,
};
use tracing::{debug, info, warn};

use crate::clock::Clock;
use crate::env::{ClockMode, EnvError, RunEnv};
use crate::ports::{
    PortError, Publisher, Qos, ReceiveError, SlicePublisher, SliceSample, SliceSubscriber,
    Subscriber,
};
use crate::procstat::self_usage;
use crate::profile::{CallbackId, Profiler};
use crate::topics;

/// What a callback returns: an error drops the input (logged and counted) and the service goes on.
pub type CallbackResult = Result<(), Box<dyn std::error::Error + Send + Sync>>;

/// Heartbeat period (the orchestrator's timeout is a multiple of it).
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// Profile publication period.
pub const PROFILE_PERIOD: Duration = Duration::from_secs(1);
/// Most refused-message warnings per input per second; the rest are only counted.
const REFUSAL_WARNINGS_PER_SECOND: u32 = 5;

/// Why the service loop ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopReason {
    /// SIGTERM or SIGINT.
    Signal,
    /// The orchestrator asked on `sys/control`.
    ShutdownRequested,
    /// The service itself asked ([`Ctx::request_stop`] or [`Ctx::end_run`]).
    Requested,
    /// The service cannot do its job ([`Ctx::fail`]); the process should exit non-zero.
    Failed(String),
}

/// Errors of the runtime itself (not of a callback).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The run environment is invalid.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The service name is not a valid node name.
    #[error("invalid service name {0:?}")]
    InvalidName(String),
    /// The iceoryx2 node could not be created.
    #[error("cannot create node {name:?}: {detail}")]
    Node { name: String, detail: String },
    /// A port could not be created.
    #[error(transparent)]
    Port(#[from] PortError),
    /// The WaitSet failed.
    #[error("waitset: {0}")]
    WaitSet(String),
}

/// Options of [`Runtime::new`].
#[derive(Debug, Clone)]
pub struct RuntimeOptions {
    /// Instance name (node name, heartbeats, logs).
    pub name: String,
    /// The run's namespace.
    pub env: RunEnv,
    /// The robot this service serves.
    pub robot_id: String,
    /// Override of the clock mode of `env` (the simulator is its own clock source).
    pub clock: Option<ClockMode>,
}

impl RuntimeOptions {
    /// Options for service `name` in the run `env`.
    pub fn new(name: &str, env: RunEnv) -> Self {
        Self {
            name: name.to_owned(),
            env,
            robot_id: "robot0".to_owned(),
            clock: None,
        }
    }
}

/// What every callback gets: the clock, the service identity and stop requests.
pub struct Ctx {
    service: String,
    robot: Name,
    clock: Clock,
    stop: Option<StopReason>,
    control: Publisher<Control>,
    /// Stages timed inside the current callback, handed to the profiler after it returns.
    stages: Vec<(&'static str, Instant, u64)>,
}

impl Ctx {
    /// Times `f` as the stage `name` of the current callback. Stages are profiled like callbacks
    /// (`stage:<name>` in `sys/profile`, spans on `sys/trace`), so one callback that does several
    /// things — map update, frontier extraction, rendering (thesis Table 5.4) — reports each.
    pub fn stage<R>(&mut self, name: &'static str, f: impl FnOnce() -> R) -> R {
        let started = Instant::now();
        let r = f();
        self.record_stage(name, started);
        r
    }

    /// Records the stage `name` that ran from `started` until now, for stages whose code needs
    /// the context itself.
    pub fn record_stage(&mut self, name: &'static str, started: Instant) {
        let dur = started.elapsed().as_nanos() as u64;
        self.stages.push((name, started, dur));
    }

    /// Service instance name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Now on the run clock (wall or simulated), in nanoseconds.
    pub fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// The run clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// A header stamped now in `frame_id`; the publisher fills version and sequence.
    pub fn header(&self, frame_id: &str) -> MsgHeader {
        MsgHeader {
            stamp_ns: self.now_ns(),
            frame_id: Name::new(frame_id),
            robot_id: self.robot,
            ..MsgHeader::default()
        }
    }

    /// Ends this service's loop after the current callback.
    pub fn request_stop(&mut self) {
        self.stop.get_or_insert(StopReason::Requested);
    }

    /// Ends this service's loop with a failure (non-zero exit, restarted per policy).
    pub fn fail(&mut self, reason: impl Into<String>) {
        self.stop = Some(StopReason::Failed(reason.into()));
    }

    /// Tells the orchestrator that the mission is over (run exit code `code`) and stops.
    pub fn end_run(&mut self, code: i32) {
        let msg = Control {
            header: self.header("none"),
            command: control_command::END_RUN,
            target: Name::new(&self.service),
            arg: code as i64,
            ..Control::default()
        };
        if let Err(e) = self.control.send(msg) {
            warn!(error = %e, "could not announce the end of the run");
        }
        self.request_stop();
    }

    /// True once a stop was requested.
    pub fn stopping(&self) -> bool {
        self.stop.is_some()
    }
}

/// A service process's runtime: its node and the system ports.
pub struct Runtime {
    node: Node<ipc::Service>,
    started: Instant,
    ctx: Ctx,
    heartbeat: Publisher<Heartbeat>,
    profile: Publisher<ProfileReport>,
    trace: SlicePublisher<SpanBatch>,
    log: Publisher<LogRecord>,
    /// Log records dropped because the queue or the topic was full, reported once per burst.
    logs_dropped: u64,
    control: Subscriber<Control>,
    clock: Option<Subscriber<ClockTick>>,
    /// Faults to inject (`sys/fault`), read with the heartbeat.
    faults: Subscriber<FaultCommand>,
    /// Lock-step clock: the acknowledgement publisher and the addressed tick not yet handled.
    sync: Option<Publisher<StepDone>>,
    step_due: Option<u64>,
}

impl Runtime {
    /// Creates the node in the run's namespace and the system ports.
    pub fn new(opts: RuntimeOptions) -> Result<Self, RuntimeError> {
        let mut cfg = opts.env.ipc_config()?;
        // By default every service open first scans that service's nodes for dead ones, reading
        // each node's details file and parsing the full iceoryx2 config stored in it: a process
        // with 30 ports (the recorder) parsed hundreds of configs on every start. A dead node is
        // already cleaned up by whoever sees it first: the orchestrator when it reaps the process
        // (before it restarts anything) and every new process once, when its node is created
        // (`cleanup_dead_nodes_on_creation`, kept on), so the per-open scans find nothing to do.
        cfg.global.service.cleanup_dead_nodes_on_open = false;
        let node_name =
            NodeName::new(&opts.name).map_err(|_| RuntimeError::InvalidName(opts.name.clone()))?;
        let node_started = Instant::now();
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| RuntimeError::Node {
                name: opts.name.clone(),
                detail: format!("{e:?}"),
            })?;
        crate::startup::node_created(node_started);
        let heartbeat = Publisher::create(&node, topics::HEARTBEAT, topics::many_to_few())?;
        let profile = Publisher::create(&node, topics::PROFILE, topics::many_to_few())?;
        let trace = SlicePublisher::create(&node, topics::TRACE, topics::trace())?;
        let log = Publisher::create(&node, topics::LOG, topics::many_to_few())?;
        let control = Subscriber::create(&node, topics::CONTROL, topics::many_to_many())?;
        let control_pub = Publisher::create(&node, topics::CONTROL, topics::many_to_many())?;
        let faults = Subscriber::create(&node, topics::FAULT, topics::many_to_many())?;
        let mode = opts.clock.unwrap_or(opts.env.clock);
        let (clock, clock_sub) = match mode {
            ClockMode::Wall => (Clock::Wall, None),
            ClockMode::Sim | ClockMode::Lockstep => (
                Clock::Sim { latest_ns: 0 },
                Some(Subscriber::create(&node, topics::CLOCK, topics::clock())?),
            ),
        };
        let sync = match mode {
            ClockMode::Lockstep => {
                Some(Publisher::create(&node, topics::SYNC, topics::many_to_many())?.unrecorded())
            }
            _ => None,
        };
        let ctx = Ctx {
            service: opts.name.clone(),
            robot: Name::new(&opts.robot_id),
            clock,
            stop: None,
            control: control_pub,
            stages: Vec::new(),
        };
        Ok(Self {
            node,
            started: Instant::now(),
            ctx,
            heartbeat,
            profile,
            trace,
            log,
            logs_dropped: 0,
            control,
            clock: clock_sub,
            faults,
            sync,
            step_due: None,
        })
    }

    /// True under the lock-step clock.
    fn lockstep(&self) -> bool {
        self.sync.is_some()
    }

    /// Lock-step clock: tells the clock source the tick at `t_ns` is handled (inputs read,
    /// timers fired, outputs sent), when the next timer is due (0 = not known yet), which topics
    /// it sent on since the previous acknowledgement and which it reads.
    fn send_step_done(&mut self, t_ns: u64, next_due_ns: u64, input_topics: u64) {
        let msg = StepDone {
            header: self.ctx.header("none"),
            service: Name::new(&self.ctx.service),
            t_ns,
            next_due_ns,
            published_topics: crate::ports::take_sent_topics(),
            input_topics,
        };
        if let Some(p) = &mut self.sync
            && let Err(e) = p.send(msg)
        {
            warn!(error = %e, "step acknowledgement not sent");
        }
    }

    /// The iceoryx2 node, to create the service's own ports.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// True under the lock-step clock: every step waits for this service's acknowledgement, so
    /// a service may wait inside a step for work that must land in it (repeatable replays).
    pub fn is_lockstep(&self) -> bool {
        self.sync.is_some()
    }

    /// The context callbacks will get (clock, identity).
    pub fn ctx(&self) -> &Ctx {
        &self.ctx
    }

    /// A publisher of fixed messages on `topic`.
    pub fn publisher<M: Message>(&self, topic: &str, qos: Qos) -> Result<Publisher<M>, PortError> {
        Publisher::create(&self.node, topic, qos)
    }

    /// A publisher of header + slice messages on `topic`.
    pub fn slice_publisher<M: SliceMessage>(
        &self,
        topic: &str,
        qos: Qos,
    ) -> Result<crate::ports::SlicePublisher<M>, PortError> {
        crate::ports::SlicePublisher::create(&self.node, topic, qos)
    }

    /// A subscriber of fixed messages on `topic`.
    pub fn subscriber<M: Message>(
        &self,
        topic: &str,
        qos: Qos,
    ) -> Result<Subscriber<M>, PortError> {
        Subscriber::create(&self.node, topic, qos)
    }

    /// A subscriber of header + slice messages on `topic`.
    pub fn slice_subscriber<M: SliceMessage>(
        &self,
        topic: &str,
        qos: Qos,
    ) -> Result<SliceSubscriber<M>, PortError> {
        SliceSubscriber::create(&self.node, topic, qos)
    }

    fn send_heartbeat(&mut self, state: u32) {
        let hb = Heartbeat {
            header: self.ctx.header("none"),
            service: Name::new(&self.ctx.service),
            pid: std::process::id(),
            state,
            uptime_ns: self.started.elapsed().as_nanos() as u64,
        };
        if let Err(e) = self.heartbeat.send(hb) {
            debug!(error = %e, "heartbeat not sent");
        }
    }

    /// Takes the fault commands that arrived and ends the faults whose time is up.
    fn refresh_faults(&mut self) {
        let now = Instant::now();
        loop {
            match self.faults.receive() {
                Ok(Some(cmd)) => {
                    crate::faults::apply(&cmd, &self.ctx.service, now);
                }
                Ok(None) => break,
                Err(e) => {
                    warn!(error = %e, "fault command refused");
                }
            }
        }
        crate::faults::expire(now);
    }

    /// Takes every clock tick that arrived (simulated clock only). Under the lock-step clock only
    /// ticks addressed to this service (or to every service: empty `frame_id`) count, and the
    /// newest becomes the step to handle.
    fn refresh_clock(&mut self) {
        if let Some(sub) = &self.clock {
            let lockstep = self.sync.is_some();
            while let Ok(Some(tick)) = sub.receive() {
                if lockstep {
                    let to = tick.header.frame_id.as_str();
                    if !(to.is_empty() || to == self.ctx.service) {
                        continue;
                    }
                    self.step_due = Some(tick.sim_time_ns.max(self.step_due.unwrap_or(0)));
                }
                self.ctx.clock.observe_tick(tick.sim_time_ns);
            }
        }
    }

    /// Publishes the log records queued since the last call on `sys/log`.
    fn send_logs(&mut self) {
        let header = self.ctx.header("none");
        let log = &mut self.log;
        let mut failed = 0;
        let dropped = crate::logging::drain_records(|mut r| {
            r.header = header;
            if log.send(r).is_err() {
                failed += 1;
            }
        });
        if dropped + failed > 0 {
            self.logs_dropped += dropped + failed;
            debug!(total = self.logs_dropped, "log records dropped");
        }
    }

    fn send_profile(&mut self, profiler: &mut Profiler) {
        let usage = self_usage();
        let mut report = ProfileReport {
            header: self.ctx.header("none"),
            service: Name::new(&self.ctx.service),
            pid: std::process::id(),
            cpu_time_ns: usage.cpu_time_ns,
            max_rss_kb: usage.max_rss_kb,
            ..ProfileReport::default()
        };
        profiler.fill(&mut report);
        if let Err(e) = self.profile.send(report) {
            debug!(error = %e, "profile not sent");
        }
        let batch = SpanBatch {
            header: self.ctx.header("none"),
            service: Name::new(&self.ctx.service),
            pid: std::process::id(),
            ..SpanBatch::default()
        };
        let trace = &mut self.trace;
        profiler.drain_spans(|spans, dropped| {
            let batch = SpanBatch {
                count: spans.len() as u32,
                dropped,
                ..batch
            };
            if let Err(e) = trace.send_slice(batch, spans) {
                debug!(error = %e, "trace not sent");
            }
        });
    }
}

/// How a subscription waits for its next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Sleep in the WaitSet until the publisher's notification (≈ 30 µs wake-up on a VM).
    #[default]
    Block,
    /// For inputs whose next message is due soon: learn the message period, sleep until `lead`
    /// before the next message is due, then poll for at most `max_spin` before sleeping again.
    /// Trades a bounded share of a core (≈ (lead + jitter) / period) for a wake-up in ~1 µs.
    LowLatency { lead: Duration, max_spin: Duration },
}

impl WaitMode {
    /// Low latency with a 300 µs lead and a 2 ms spin bound.
    pub fn low_latency() -> Self {
        WaitMode::LowLatency {
            lead: Duration::from_micros(300),
            max_spin: Duration::from_millis(2),
        }
    }
}

type Drain<S> = Box<dyn FnMut(&mut S, &mut Ctx, &mut Profiler) -> usize>;
type TimerFn<S> = Box<dyn FnMut(&mut S, &mut Ctx) -> CallbackResult>;

struct Input<S> {
    drain: Drain<S>,
    mode: WaitMode,
    last_arrival: Option<Instant>,
    period: Option<Duration>,
}

impl<S> Input<S> {
    /// When to start polling for the next message, if this input spins and its period is known.
    fn spin_from(&self) -> Option<Instant> {
        match (self.mode, self.last_arrival, self.period) {
            (WaitMode::LowLatency { lead, .. }, Some(last), Some(period)) => {
                Some(last + period.saturating_sub(lead))
            }
            _ => None,
        }
    }

    fn note_arrival(&mut self, at: Instant) {
        if let Some(last) = self.last_arrival {
            let dt = at.saturating_duration_since(last);
            // EWMA of the inter-arrival time, 1/8 weight: robust to one late message.
            self.period = Some(match self.period {
                Some(p) => (p * 7 + dt) / 8,
                None => dt,
            });
        }
        self.last_arrival = Some(at);
    }
}

struct Timer<S> {
    id: CallbackId,
    period_ns: u64,
    next_ns: u64,
    f: TimerFn<S>,
}

/// Warns about refused messages at a bounded rate and counts them all.
struct RefusalLog {
    window_start: Instant,
    in_window: u32,
}

impl RefusalLog {
    fn note(&mut self, e: &ReceiveError) {
        if self.window_start.elapsed() >= Duration::from_secs(1) {
            self.window_start = Instant::now();
            self.in_window = 0;
        }
        self.in_window += 1;
        if self.in_window <= REFUSAL_WARNINGS_PER_SECOND {
            warn!(error = %e, "input dropped");
        }
    }
}

/// The handlers and timers of one service; [`Executor::run`] drives them.
pub struct Executor<S> {
    profiler: Profiler,
    inputs: Vec<(Listener<ipc::Service>, Input<S>)>,
    timers: Vec<Timer<S>>,
    /// The inputs' topics as a lock-step topic set ([`crate::topics::topic_bit`]).
    input_topics: u64,
}

impl<S> Default for Executor<S> {
    fn default() -> Self {
        Self {
            profiler: Profiler::default(),
            inputs: Vec::new(),
            timers: Vec::new(),
            input_topics: 0,
        }
    }
}

fn age_of(now_ns: u64, stamp_ns: u64) -> Option<u64> {
    (stamp_ns != 0 && now_ns >= stamp_ns).then(|| now_ns - stamp_ns)
}

fn record(
    profiler: &mut Profiler,
    ctx: &mut Ctx,
    id: CallbackId,
    started: Instant,
    age: Option<u64>,
    result: &CallbackResult,
    topic: &str,
) {
    if let Err(e) = result {
        warn!(topic, error = %e, "callback failed; input dropped");
    }
    profiler.record_span(
        id,
        started,
        started.elapsed().as_nanos() as u64,
        age,
        result.is_err(),
    );
    for (name, at, dur) in ctx.stages.drain(..) {
        let sid = profiler.stage(name);
        profiler.record_span(sid, at, dur, None, false);
    }
}

impl<S: 'static> Executor<S> {
    /// An executor with no handlers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Calls `f` for every message on `sub`.
    pub fn on_message<M: Message>(
        &mut self,
        mut sub: Subscriber<M>,
        mut f: impl FnMut(&mut S, &mut Ctx, &M) -> CallbackResult + 'static,
    ) -> &mut Self {
        let id = self.profiler.register(sub.topic());
        self.input_topics |= crate::topics::topic_bit(sub.topic());
        let listener = sub
            .take_listener()
            .expect("a fresh subscriber has its listener");
        let mut refusals = RefusalLog {
            window_start: Instant::now(),
            in_window: 0,
        };
        let drain: Drain<S> = Box::new(move |state, ctx, profiler| {
            let mut handled = 0;
            loop {
                match sub.receive() {
                    Ok(Some(msg)) => {
                        let started = Instant::now();
                        let age = age_of(ctx.now_ns(), msg.header().stamp_ns);
                        let r = f(state, ctx, &msg);
                        record(profiler, ctx, id, started, age, &r, sub.topic());
                        handled += 1;
                    }
                    Ok(None) => break,
                    Err(e) => {
                        refusals.note(&e);
                        profiler.record_refused(id);
                        if matches!(e, ReceiveError::Transport { .. }) {
                            break;
                        }
                    }
                }
                if ctx.stopping() {
                    break;
                }
            }
            profiler.record_missed(id, sub.take_missed());
            handled
        });
        let input = Input {
            drain,
            mode: WaitMode::Block,
            last_arrival: None,
            period: None,
        };
        self.inputs.push((listener, input));
        self
    }

    /// Calls `f` for every header + slice sample on `sub`, read in place from shared memory.
    pub fn on_slice<M: SliceMessage>(
        &mut self,
        mut sub: SliceSubscriber<M>,
        mode: WaitMode,
        mut f: impl FnMut(&mut S, &mut Ctx, &SliceSample<M>) -> CallbackResult + 'static,
    ) -> &mut Self {
        let id = self.profiler.register(sub.topic());
        self.input_topics |= crate::topics::topic_bit(sub.topic());
        let listener = sub
            .take_listener()
            .expect("a fresh subscriber has its listener");
        let mut refusals = RefusalLog {
            window_start: Instant::now(),
            in_window: 0,
        };
        let drain: Drain<S> = Box::new(move |state, ctx, profiler| {
            let mut handled = 0;
            loop {
                match sub.receive() {
                    Ok(Some(sample)) => {
                        let started = Instant::now();
                        let age = age_of(ctx.now_ns(), sample.header().header().stamp_ns);
                        let r = f(state, ctx, &sample);
                        drop(sample);
                        record(profiler, ctx, id, started, age, &r, sub.topic());
                        handled += 1;
                    }
                    Ok(None) => break,
                    Err(e) => {
                        refusals.note(&e);
                        profiler.record_refused(id);
                        if matches!(e, ReceiveError::Transport { .. }) {
                            break;
                        }
                    }
                }
                if ctx.stopping() {
                    break;
                }
            }
            profiler.record_missed(id, sub.take_missed());
            handled
        });
        let input = Input {
            drain,
            mode,
            last_arrival: None,
            period: None,
        };
        self.inputs.push((listener, input));
        self
    }

    /// Calls `f` every `period` of the run clock (simulated time in simulation), first after one
    /// period.
    pub fn every(
        &mut self,
        name: &str,
        period: Duration,
        f: impl FnMut(&mut S, &mut Ctx) -> CallbackResult + 'static,
    ) -> &mut Self {
        let id = self.profiler.register(name);
        let period_ns = (period.as_nanos() as u64).max(1);
        // Deadlines are set on the first loop iteration, when the clock is known.
        self.timers.push(Timer {
            id,
            period_ns,
            next_ns: u64::MAX,
            f: Box::new(f),
        });
        self
    }

    /// Runs the loop until a signal, an orchestrator request or the service stops it.
    pub fn run(self, mut rt: Runtime, state: &mut S) -> Result<StopReason, RuntimeError> {
        let Executor {
            mut profiler,
            inputs,
            mut timers,
            input_topics,
        } = self;
        let (listeners, mut inputs): (Vec<_>, Vec<_>) = inputs.into_iter().unzip();
        let control_listener = rt
            .control
            .take_listener()
            .expect("fresh control subscriber");
        let clock_listener = rt.clock.as_mut().and_then(Subscriber::take_listener);

        let ws_err = |e: &dyn core::fmt::Debug| RuntimeError::WaitSet(format!("{e:?}"));
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| ws_err(&e))?;
        let mut guards = Vec::with_capacity(listeners.len());
        for l in &listeners {
            guards.push(waitset.attach_notification(l).map_err(|e| ws_err(&e))?);
        }
        let control_guard = waitset
            .attach_notification(&control_listener)
            .map_err(|e| ws_err(&e))?;
        let clock_guard = match &clock_listener {
            Some(l) => Some(waitset.attach_notification(l).map_err(|e| ws_err(&e))?),
            None => None,
        };

        let ports = crate::startup::port_times();
        info!(
            inputs = inputs.len(),
            timers = timers.len(),
            startup_ms = crate::startup::ms(crate::startup::since_process_start()),
            cpu_ms = crate::startup::ms(Duration::from_nanos(self_usage().cpu_time_ns)),
            node_ms = crate::startup::ms(crate::startup::node_time()),
            ports = ports.count,
            ports_ms = crate::startup::ms(ports.total),
            slowest_port = %ports.slowest_topic,
            slowest_port_ms = crate::startup::ms(ports.slowest),
            "running"
        );
        rt.send_heartbeat(service_state::RUNNING);
        let mut next_heartbeat = Instant::now() + HEARTBEAT_PERIOD;
        let mut next_profile = Instant::now() + PROFILE_PERIOD;
        let mut fired: Vec<usize> = Vec::with_capacity(inputs.len());
        let mut control_fired;
        let mut clock_fired;
        let mut timers_armed = false;

        let reason = loop {
            let now = Instant::now();
            // Timers are armed once the run clock has a value (a sim clock starts at its first tick).
            // Simulated timers are phase-aligned to the episode clock (multiples of their period),
            // so a replay fires them at the same simulated instants however late the service starts.
            if !timers_armed && (!rt.ctx.clock.is_sim() || rt.ctx.now_ns() > 0) {
                let t0 = rt.ctx.now_ns();
                for t in &mut timers {
                    t.next_ns = if rt.ctx.clock.is_sim() {
                        (t0 / t.period_ns + 1) * t.period_ns
                    } else {
                        t0.saturating_add(t.period_ns)
                    };
                }
                timers_armed = true;
            }

            // Low-latency inputs whose next message is due: poll instead of sleeping (not under
            // the lock-step clock, where inputs are read on steps only).
            for (i, input) in inputs.iter_mut().enumerate() {
                if rt.lockstep() {
                    break;
                }
                let (Some(from), WaitMode::LowLatency { max_spin, .. }) =
                    (input.spin_from(), input.mode)
                else {
                    continue;
                };
                if now < from {
                    continue;
                }
                let until = now + max_spin;
                loop {
                    // Arrival is when the poll starts, not after the callback ran.
                    let polled_at = Instant::now();
                    let n = (input.drain)(state, &mut rt.ctx, &mut profiler);
                    if n > 0 {
                        input.note_arrival(polled_at);
                        let _ = listeners[i].try_wait(|_| {});
                        break;
                    }
                    if Instant::now() >= until {
                        // The message is late: forget the phase and wait for it normally.
                        input.last_arrival = None;
                        break;
                    }
                    core::hint::spin_loop();
                }
            }

            let now = Instant::now();
            let mut timeout = next_heartbeat
                .min(next_profile)
                .saturating_duration_since(now);
            if !rt.ctx.clock.is_sim() && timers_armed {
                let now_ns = rt.ctx.now_ns();
                for t in &timers {
                    timeout = timeout.min(Duration::from_nanos(t.next_ns.saturating_sub(now_ns)));
                }
            }
            // The WaitSet sleeps in whole milliseconds, rounded up (epoll), which would overshoot a
            // spin start; wake at the last whole millisecond before it and sleep the rest precisely.
            let spin_start = inputs
                .iter()
                .filter_map(Input::spin_from)
                .min()
                .map(|f| f.saturating_duration_since(now));
            if let Some(until) = spin_start
                && until < timeout
            {
                let whole_ms = Duration::from_millis(until.as_millis() as u64);
                if whole_ms.is_zero() {
                    std::thread::sleep(until);
                    continue;
                }
                timeout = whole_ms;
            }

            fired.clear();
            control_fired = false;
            clock_fired = false;
            let result = waitset.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&control_guard) {
                        control_fired = true;
                    }
                    if clock_guard.as_ref().is_some_and(|g| id.has_event_from(g)) {
                        clock_fired = true;
                    }
                    for (i, g) in guards.iter().enumerate() {
                        if id.has_event_from(g) {
                            fired.push(i);
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            );
            match result {
                Ok(WaitSetRunResult::TerminationRequest) => break StopReason::Signal,
                // EINTR: a stop/continue or another signal; SIGTERM/SIGINT show up as a
                // termination request on the next wait.
                Ok(WaitSetRunResult::Interrupt) => continue,
                Ok(_) => {}
                Err(e) => return Err(ws_err(&e)),
            }

            if control_fired {
                let _ = control_listener.try_wait(|_| {});
                while let Ok(Some(msg)) = rt.control.receive() {
                    let target = msg.target.as_str();
                    if msg.command == control_command::SHUTDOWN
                        && (target == "*" || target == rt.ctx.service)
                    {
                        rt.ctx.stop.get_or_insert(StopReason::ShutdownRequested);
                    }
                }
            }
            if clock_fired && let Some(l) = &clock_listener {
                let _ = l.try_wait(|_| {});
            }
            let woke = Instant::now();
            let mut step = None;
            if rt.lockstep() {
                // Inputs wait in their queues for the next step addressed to this service; then
                // every input is read in registration order, so what a step sees does not depend
                // on when messages arrived within it.
                for &i in &fired {
                    let _ = listeners[i].try_wait(|_| {});
                }
                rt.refresh_clock();
                step = rt.step_due.take();
                if step.is_some() {
                    for input in inputs.iter_mut() {
                        (input.drain)(state, &mut rt.ctx, &mut profiler);
                    }
                }
            } else {
                for &i in &fired {
                    let _ = listeners[i].try_wait(|_| {});
                    // Catch up with the simulator's clock before every input: while an earlier
                    // callback ran, the simulator may have stepped and published data stamped at
                    // its new time; judged against the old time that data would look like the
                    // future.
                    rt.refresh_clock();
                    let n = (inputs[i].drain)(state, &mut rt.ctx, &mut profiler);
                    if n > 0 {
                        inputs[i].note_arrival(woke);
                    }
                }
                rt.refresh_clock();
            }
            if timers_armed && rt.ctx.stop.is_none() {
                let now_ns = rt.ctx.now_ns();
                for t in &mut timers {
                    if now_ns >= t.next_ns {
                        let started = Instant::now();
                        let r = (t.f)(state, &mut rt.ctx);
                        record(&mut profiler, &mut rt.ctx, t.id, started, None, &r, "timer");
                        // Skip missed periods instead of bursting to catch up.
                        let missed = (now_ns - t.next_ns) / t.period_ns;
                        t.next_ns += (missed + 1) * t.period_ns;
                    }
                }
            }
            if let Some(t) = step {
                let next_due = if !timers_armed {
                    0
                } else {
                    timers.iter().map(|t| t.next_ns).min().unwrap_or(u64::MAX)
                };
                rt.send_step_done(t, next_due, input_topics);
            }

            let now = Instant::now();
            if now >= next_heartbeat {
                rt.refresh_faults();
                rt.send_logs();
                rt.send_heartbeat(service_state::RUNNING);
                next_heartbeat = now + HEARTBEAT_PERIOD;
            }
            if now >= next_profile {
                rt.send_profile(&mut profiler);
                next_profile = now + PROFILE_PERIOD;
            }
            if let Some(reason) = rt.ctx.stop.take() {
                break reason;
            }
        };

        rt.send_profile(&mut profiler);
        rt.send_heartbeat(service_state::STOPPING);
        info!(?reason, "stopped");
        rt.send_logs();
        Ok(reason)
    }
}
