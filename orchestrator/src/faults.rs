//! Fault scenarios (`configs/faults/*.toml`) and the injector that plays one during a run.
//!
//! Process faults (kill -9, freeze) the injector applies itself, to the service's process group;
//! transport and service faults (drop, delay, corrupt, sensor dropout, clock jump, VLM faults,
//! disk full) it publishes on `sys/fault`, where each service's runtime applies them
//! ([`seeker_runtime::faults`]). Every fault becomes a [`FaultRecord`]: when it was injected,
//! when the supervisor detected it, when the service ran again and when the robot moved again.

use std::path::Path;
use std::time::{Duration, Instant};

use ipc_types::{FaultCommand, MsgHeader, Name, corrupt_mode, fault_kind, vlm_fault};
use seeker_runtime::Publisher;
use seeker_runtime::faults::Rng;
use serde::{Deserialize, Serialize};
use tracing::{info, warn};

use crate::monitor::Monitor;
use crate::process;

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// SIGKILL to the service's process group.
    Kill,
    /// SIGSTOP for `duration_s`, then SIGCONT.
    Freeze,
    /// Hold each message of `topic` for `delay_ms`.
    Delay,
    /// Drop `probability` of `topic`'s messages.
    Drop,
    /// Corrupt `probability` of `topic`'s payloads (`mode`: bit_flip, wrong_size, nan, wrong_version).
    Corrupt,
    /// No camera, depth or scan from the simulator for `duration_s`.
    SensorDropout,
    /// The simulator's clock jumps `value` seconds forward.
    ClockJump,
    /// The VLM misbehaves (`mode`: timeout, http_500, garbage, slow with `value` × latency).
    Vlm,
    /// The recorder's disk refuses writes for `duration_s`.
    DiskFull,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Kill => "kill",
            Kind::Freeze => "freeze",
            Kind::Delay => "delay",
            Kind::Drop => "drop",
            Kind::Corrupt => "corrupt",
            Kind::SensorDropout => "sensor_dropout",
            Kind::ClockJump => "clock_jump",
            Kind::Vlm => "vlm",
            Kind::DiskFull => "disk_full",
        }
    }
}

/// What starts a fault's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// The start of the run.
    #[default]
    Start,
    /// The robot's first move.
    Moving,
    /// The first waypoint decision.
    Decision,
    /// The first target verification asked of the VLM.
    Verify,
}

/// One fault of a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    pub kind: Kind,
    /// Service instance (process faults, and whose publishers a transport fault hits).
    #[serde(default)]
    pub target: String,
    /// Topic of a transport fault (`*` or a `prefix/*` pattern allowed).
    #[serde(default)]
    pub topic: String,
    /// Seconds after the trigger; or a random time in `window_s`.
    #[serde(default)]
    pub at_s: Option<f64>,
    #[serde(default)]
    pub window_s: Option<[f64; 2]>,
    #[serde(default)]
    pub after: Trigger,
    /// Repeat every `every_s`, `count` times in all.
    #[serde(default)]
    pub every_s: Option<f64>,
    #[serde(default = "one")]
    pub count: u32,
    #[serde(default)]
    pub duration_s: f64,
    #[serde(default = "always")]
    pub probability: f64,
    #[serde(default)]
    pub delay_ms: u64,
    #[serde(default)]
    pub mode: String,
    #[serde(default)]
    pub value: f64,
}

fn one() -> u32 {
    1
}

fn always() -> f64 {
    1.0
}

/// A random mix of faults, drawn per episode from the scenario's seed.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Chaos {
    /// Faults per episode.
    pub faults: u32,
    /// Injection times are uniform in this window (seconds after the start).
    pub window_s: [f64; 2],
    /// Durations (freeze, dropout, transport faults) are uniform in this range.
    #[serde(default = "chaos_duration")]
    pub duration_s: [f64; 2],
    /// Services that may be killed or frozen.
    pub targets: Vec<String>,
    /// Kinds to draw from.
    pub kinds: Vec<Kind>,
}

fn chaos_duration() -> [f64; 2] {
    [0.5, 3.0]
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "seed_one")]
    pub seed: u64,
    /// Wall-clock cap of each episode (overrides the pipeline's `run.max_duration_s`).
    #[serde(default)]
    pub max_duration_s: Option<f64>,
    /// Extra pipeline overrides (`--set` syntax) for every episode.
    #[serde(default)]
    pub set: Vec<String>,
    #[serde(default, rename = "fault")]
    pub faults: Vec<FaultSpec>,
    #[serde(default)]
    pub chaos: Option<Chaos>,
}

fn seed_one() -> u64 {
    1
}

/// Why a scenario cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    #[error("{path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: fault {index} ({kind}): {message}")]
    Invalid {
        path: String,
        index: usize,
        kind: &'static str,
        message: String,
    },
}

/// Modes a fault kind accepts, with their wire values.
fn mode_value(kind: Kind, mode: &str) -> Result<u32, String> {
    let table: &[(&str, u32)] = match kind {
        Kind::Corrupt => &[
            ("bit_flip", corrupt_mode::BIT_FLIP),
            ("wrong_size", corrupt_mode::WRONG_SIZE),
            ("nan", corrupt_mode::NAN),
            ("wrong_version", corrupt_mode::WRONG_VERSION),
        ],
        Kind::Vlm => &[
            ("timeout", vlm_fault::TIMEOUT),
            ("http_500", vlm_fault::HTTP_500),
            ("garbage", vlm_fault::GARBAGE),
            ("slow", vlm_fault::SLOW),
        ],
        _ => return Ok(0),
    };
    table
        .iter()
        .find(|(n, _)| *n == mode)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<&str> = table.iter().map(|(n, _)| *n).collect();
            format!("mode {mode:?} is none of {}", names.join(", "))
        })
}

impl FaultSpec {
    fn validate(&self) -> Result<(), String> {
        let needs_target = matches!(
            self.kind,
            Kind::Kill | Kind::Freeze | Kind::Delay | Kind::Drop | Kind::Corrupt
        );
        if needs_target && self.target.is_empty() {
            return Err("needs a target service".into());
        }
        if matches!(self.kind, Kind::Delay | Kind::Drop | Kind::Corrupt) && self.topic.is_empty() {
            return Err("needs a topic".into());
        }
        if self.at_s.is_none() == self.window_s.is_none() {
            return Err("give exactly one of at_s and window_s".into());
        }
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if let Some(a) = self.at_s
            && !finite_nonneg(a)
        {
            return Err(format!("at_s {a} is not a time"));
        }
        if let Some([a, b]) = self.window_s
            && !(finite_nonneg(a) && finite_nonneg(b) && a <= b)
        {
            return Err(format!("window_s [{a}, {b}] is not a window"));
        }
        if self.count == 0 || (self.count > 1 && !self.every_s.is_some_and(|e| e > 0.0)) {
            return Err("count > 1 needs every_s > 0 (and count ≥ 1)".into());
        }
        if !(finite_nonneg(self.duration_s)) {
            return Err("duration_s must be ≥ 0".into());
        }
        let timed = matches!(
            self.kind,
            Kind::Freeze | Kind::SensorDropout | Kind::DiskFull
        );
        if timed && self.duration_s <= 0.0 {
            return Err("needs duration_s > 0".into());
        }
        if !(0.0..=1.0).contains(&self.probability) {
            return Err(format!("probability {} is not in [0, 1]", self.probability));
        }
        if matches!(self.kind, Kind::Corrupt | Kind::Vlm) {
            mode_value(self.kind, &self.mode)?;
        }
        if self.kind == Kind::ClockJump && !(self.value.is_finite() && self.value > 0.0) {
            return Err("needs value > 0 (seconds to jump)".into());
        }
        if self.kind == Kind::Vlm
            && self.mode == "slow"
            && !(self.value.is_finite() && self.value > 1.0)
        {
            return Err("slow needs value > 1 (the slow-down factor)".into());
        }
        Ok(())
    }
}

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: p.clone(),
            source,
        })?;
        Self::parse(&text, &p)
    }

    /// Parses and checks scenario text; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        for (index, f) in s.faults.iter().enumerate() {
            f.validate().map_err(|message| ScenarioError::Invalid {
                path: path.to_owned(),
                index,
                kind: f.kind.name(),
                message,
            })?;
        }
        if let Some(c) = &s.chaos {
            let bad = |message: &str| ScenarioError::Invalid {
                path: path.to_owned(),
                index: s.faults.len(),
                kind: "chaos",
                message: message.to_owned(),
            };
            if c.kinds.is_empty() || c.targets.is_empty() {
                return Err(bad("needs kinds and targets"));
            }
            let [a, b] = c.window_s;
            if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b) {
                return Err(bad("window_s is not a window"));
            }
            let [a, b] = c.duration_s;
            if !(a.is_finite() && b.is_finite() && 0.0 < a && a <= b) {
                return Err(bad("duration_s is not a positive range"));
            }
        }
        if s.faults.is_empty() && s.chaos.is_none() {
            return Err(ScenarioError::Parse {
                path: path.to_owned(),
                message: "no [[fault]] and no [chaos]: nothing to inject".into(),
            });
        }
        Ok(s)
    }

    /// The faults of one episode, drawn with `seed`: every listed fault (repeats expanded, random
    /// times drawn) plus the chaos mix, in injection order.
    pub fn plan(&self, seed: u64) -> Vec<Planned> {
        let mut rng = Rng::new(seed);
        let mut out = Vec::new();
        for f in &self.faults {
            let first = match (f.at_s, f.window_s) {
                (Some(a), _) => a,
                (None, Some([a, b])) => a + rng.unit() * (b - a),
                (None, None) => 0.0,
            };
            for k in 0..f.count {
                out.push(Planned {
                    spec: f.clone(),
                    after: f.after,
                    at_s: first + k as f64 * f.every_s.unwrap_or(0.0),
                });
            }
        }
        if let Some(c) = &self.chaos {
            for _ in 0..c.faults {
                let kind = c.kinds[rng.below(c.kinds.len())];
                let target = c.targets[rng.below(c.targets.len())].clone();
                let [a, b] = c.window_s;
                let at_s = a + rng.unit() * (b - a);
                let [d0, d1] = c.duration_s;
                let duration_s = d0 + rng.unit() * (d1 - d0);
                out.push(Planned {
                    spec: chaos_fault(kind, target, duration_s, &mut rng),
                    after: Trigger::Start,
                    at_s,
                });
            }
        }
        out.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        out
    }
}

/// A chaos fault of `kind`: transport faults hit the topic the target service reads most.
fn chaos_fault(kind: Kind, target: String, duration_s: f64, rng: &mut Rng) -> FaultSpec {
    let (target, topic, mode, value) = match kind {
        Kind::Delay | Kind::Drop | Kind::Corrupt => {
            // The target's main input, corrupted at its publisher.
            let (publisher, topic) = match target.as_str() {
                "bev_mapper" | "scene_graph" => ("sensor_ingest", "sensor/*"),
                "local_planner" | "candidate_ranker" => ("bev_mapper", "map/*"),
                _ => ("sim", "raw/*"),
            };
            let modes = ["bit_flip", "wrong_size", "nan", "wrong_version"];
            let mode = modes[rng.below(modes.len())];
            // Only a corruption has a mode (the draw is kept so a seed still plans the same).
            let mode = if kind == Kind::Corrupt { mode } else { "" };
            (publisher.to_owned(), topic, mode, 0.0)
        }
        Kind::Vlm => {
            let modes = ["timeout", "http_500", "garbage", "slow"];
            (
                "vlm_prefetcher".to_owned(),
                "",
                modes[rng.below(modes.len())],
                5.0,
            )
        }
        Kind::ClockJump => ("sim".to_owned(), "", "", 0.5 + rng.unit() * 2.0),
        Kind::DiskFull => ("recorder".to_owned(), "", "", 0.0),
        Kind::SensorDropout => ("sim".to_owned(), "", "", 0.0),
        Kind::Kill | Kind::Freeze => (target, "", "", 0.0),
    };
    FaultSpec {
        kind,
        target,
        topic: topic.to_owned(),
        at_s: Some(0.0),
        window_s: None,
        after: Trigger::Start,
        every_s: None,
        count: 1,
        duration_s,
        probability: if matches!(kind, Kind::Drop | Kind::Corrupt) {
            0.5
        } else {
            1.0
        },
        delay_ms: 300,
        mode: mode.to_owned(),
        value,
    }
}

/// One fault of an episode's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub spec: FaultSpec,
    pub after: Trigger,
    /// Seconds after the trigger.
    pub at_s: f64,
}

/// What happened to one injected fault (`faults.json`, `report.json` → `faults`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultRecord {
    pub id: u32,
    pub kind: String,
    pub target: String,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub topic: String,
    #[serde(skip_serializing_if = "String::is_empty")]
    pub mode: String,
    /// Seconds since the run started.
    pub injected_at_s: f64,
    pub duration_s: f64,
    /// How the supervisor noticed (`exit`, `heartbeat timeout`); `None` when it did not have to
    /// (transport faults are the subscribers' to notice, a short freeze passes unnoticed).
    pub detected_by: Option<String>,
    pub detect_ms: Option<f64>,
    /// Process faults: injection → the replacement process spawned (detection, dead-node cleanup
    /// and restart backoff); the rest of `publishing_again_ms` is the new process starting up.
    pub respawned_ms: Option<f64>,
    /// Injection → the service's first heartbeat again (its loop runs and publishes); for faults
    /// that do not stop a process, the end of the fault.
    pub publishing_again_ms: Option<f64>,
    /// Whether the robot stopped after the fault, and injection → its next move.
    pub robot_stopped: bool,
    pub robot_moving_again_ms: Option<f64>,
    /// Mapper restarts: explored cells before the kill and in the first map after it.
    pub explored_cells_before: Option<u64>,
    pub explored_cells_after: Option<u64>,
    /// Recorder kills: messages missing from the recordings around the kill, in seconds.
    pub recording_gap_s: Option<f64>,
    #[serde(skip)]
    injected: Option<Instant>,
    #[serde(skip)]
    pid: Option<i32>,
    #[serde(skip)]
    resume_at: Option<Instant>,
}

impl FaultRecord {
    /// Share of the explored cells a mapper restart kept.
    pub fn cells_kept(&self) -> Option<f64> {
        match (self.explored_cells_before, self.explored_cells_after) {
            (Some(b), Some(a)) if b > 0 => Some(a as f64 / b as f64),
            _ => None,
        }
    }
}

/// Plays a scenario's plan during one run; the supervisor calls it every pass.
pub struct Injector {
    plan: Vec<Planned>,
    next: usize,
    started: Instant,
    seed: u64,
    pub records: Vec<FaultRecord>,
}

/// Topics of the simulator a sensor dropout silences (not odometry: wheels keep turning).
const SENSOR_TOPICS: [&str; 5] = [
    "raw/depth",
    "raw/rgb",
    "raw/scan",
    "raw/instances",
    "raw/detections",
];

impl Injector {
    pub fn new(plan: Vec<Planned>, seed: u64, started: Instant) -> Self {
        Self {
            plan,
            next: 0,
            started,
            seed,
            records: Vec::new(),
        }
    }

    fn trigger_time(&self, t: Trigger, m: &Monitor) -> Option<Instant> {
        match t {
            Trigger::Start => Some(self.started),
            Trigger::Moving => m.starts.first().copied(),
            Trigger::Decision => m.first_decision,
            Trigger::Verify => m.first_verify,
        }
    }

    /// Injects the faults that are due. `pid_of` names a live service's process.
    pub fn tick(
        &mut self,
        now: Instant,
        monitor: &Monitor,
        pid_of: &dyn Fn(&str) -> Option<i32>,
        out: &mut Publisher<FaultCommand>,
    ) {
        // Frozen services whose time is up continue.
        for r in &mut self.records {
            if let (Some(at), Some(pid)) = (r.resume_at, r.pid)
                && now >= at
            {
                process::signal_group(pid, libc::SIGCONT);
                r.resume_at = None;
            }
        }
        // Faults are injected in plan order; one whose trigger has not happened holds only itself.
        for i in self.next..self.plan.len() {
            let p = &self.plan[i];
            let Some(t0) = self.trigger_time(p.after, monitor) else {
                continue;
            };
            if now < t0 + Duration::from_secs_f64(p.at_s) {
                continue;
            }
            if self.records.iter().any(|r| r.id == i as u32 + 1) {
                continue;
            }
            let rec = self.inject(i as u32 + 1, &p.spec.clone(), now, monitor, pid_of, out);
            self.records.push(rec);
        }
        while self.next < self.plan.len()
            && self.records.iter().any(|r| r.id == self.next as u32 + 1)
        {
            self.next += 1;
        }
    }

    fn inject(
        &mut self,
        id: u32,
        f: &FaultSpec,
        now: Instant,
        monitor: &Monitor,
        pid_of: &dyn Fn(&str) -> Option<i32>,
        out: &mut Publisher<FaultCommand>,
    ) -> FaultRecord {
        let mut rec = FaultRecord {
            id,
            kind: f.kind.name().to_owned(),
            target: f.target.clone(),
            topic: f.topic.clone(),
            mode: f.mode.clone(),
            injected_at_s: (now - self.started).as_secs_f64(),
            duration_s: f.duration_s,
            injected: Some(now),
            ..FaultRecord::default()
        };
        let cmd = |kind: u32, target: &str, topic: &str| FaultCommand {
            header: MsgHeader {
                stamp_ns: seeker_runtime::clock::wall_now_ns(),
                ..MsgHeader::default()
            },
            fault_id: id,
            kind,
            target: Name::new(target),
            topic: Name::new(topic),
            mode: mode_value(f.kind, &f.mode).unwrap_or(0),
            probability: f.probability,
            delay_ms: f.delay_ms,
            duration_ms: (f.duration_s * 1e3).round() as u64,
            value: f.value,
            seed: self.seed.wrapping_mul(1_000_003).wrapping_add(id as u64),
            ..FaultCommand::default()
        };
        let mut send = |c: FaultCommand| {
            if let Err(e) = out.send(c) {
                warn!(fault = id, error = %e, "fault command not sent");
            }
        };
        match f.kind {
            Kind::Kill | Kind::Freeze => {
                let Some(pid) = pid_of(&f.target) else {
                    warn!(fault = id, target = %f.target, "target not running; fault skipped");
                    rec.detected_by = Some("skipped: target not running".into());
                    return rec;
                };
                rec.pid = Some(pid);
                if f.kind == Kind::Kill {
                    process::signal_group(pid, libc::SIGKILL);
                } else {
                    process::signal_group(pid, libc::SIGSTOP);
                    rec.resume_at = Some(now + Duration::from_secs_f64(f.duration_s));
                }
                if f.target == "bev_mapper" || f.target.contains("mapper") {
                    rec.explored_cells_before = monitor.explored_before(now);
                }
            }
            Kind::Delay => send(cmd(fault_kind::DELAY, &f.target, &f.topic)),
            Kind::Drop => send(cmd(fault_kind::DROP, &f.target, &f.topic)),
            Kind::Corrupt => send(cmd(fault_kind::CORRUPT, &f.target, &f.topic)),
            Kind::SensorDropout => {
                let target = if f.target.is_empty() {
                    "sim"
                } else {
                    &f.target
                };
                for topic in SENSOR_TOPICS {
                    let mut c = cmd(fault_kind::DROP, target, topic);
                    c.probability = 1.0;
                    send(c);
                }
            }
            Kind::ClockJump => {
                let target = if f.target.is_empty() {
                    "sim"
                } else {
                    &f.target
                };
                send(cmd(fault_kind::CLOCK_JUMP, target, "*"));
            }
            Kind::Vlm => {
                let target = if f.target.is_empty() {
                    "vlm_prefetcher"
                } else {
                    &f.target
                };
                send(cmd(fault_kind::VLM, target, "*"));
            }
            Kind::DiskFull => {
                let target = if f.target.is_empty() {
                    "recorder"
                } else {
                    &f.target
                };
                send(cmd(fault_kind::DISK_FULL, target, "*"));
            }
        }
        if !matches!(f.kind, Kind::Kill | Kind::Freeze) {
            rec.publishing_again_ms = Some(f.duration_s * 1e3);
        }
        info!(fault = id, kind = f.kind.name(), target = %rec.target, topic = %rec.topic, "fault injected");
        rec
    }

    fn open_record(&mut self, service: &str) -> Option<&mut FaultRecord> {
        self.records
            .iter_mut()
            .rev()
            .find(|r| r.target == service && r.pid.is_some() && r.publishing_again_ms.is_none())
    }

    /// A service's process ended (reaped).
    pub fn on_exit(&mut self, service: &str, now: Instant) {
        if let Some(r) = self.open_record(service)
            && r.detect_ms.is_none()
        {
            r.detect_ms = r.injected.map(|t| (now - t).as_secs_f64() * 1e3);
            r.detected_by = Some("exit".into());
        }
    }

    /// The supervisor gave up waiting for a service's heartbeat (and kills it).
    pub fn on_stalled(&mut self, service: &str, now: Instant) {
        if let Some(r) = self.open_record(service)
            && r.detect_ms.is_none()
        {
            r.detect_ms = r.injected.map(|t| (now - t).as_secs_f64() * 1e3);
            r.detected_by = Some("heartbeat timeout".into());
            r.resume_at = None;
        }
    }

    /// A service's replacement process was spawned.
    pub fn on_spawn(&mut self, service: &str, now: Instant) {
        if let Some(r) = self.open_record(service)
            && r.respawned_ms.is_none()
        {
            r.respawned_ms = r.injected.map(|t| (now - t).as_secs_f64() * 1e3);
        }
    }

    /// A service's new process sent its first heartbeat.
    pub fn on_up(&mut self, service: &str, now: Instant) {
        if let Some(r) = self.open_record(service) {
            r.publishing_again_ms = r.injected.map(|t| (now - t).as_secs_f64() * 1e3);
        }
    }

    /// Resumes every frozen service (before shutdown) and fills in what only the whole run shows.
    pub fn finish(&mut self, monitor: &Monitor) {
        for r in &mut self.records {
            if let (Some(_), Some(pid)) = (r.resume_at.take(), r.pid) {
                process::signal_group(pid, libc::SIGCONT);
            }
            let Some(t0) = r.injected else { continue };
            // A freeze shorter than the heartbeat timeout ends without a restart.
            if r.kind == "freeze" && r.detect_ms.is_none() && r.publishing_again_ms.is_none() {
                r.publishing_again_ms = Some(r.duration_s * 1e3);
            }
            // Did the robot stop after the fault, and when did it move again?
            let back = t0 + Duration::from_secs_f64(r.publishing_again_ms.unwrap_or(0.0) / 1e3);
            let settle = back + Duration::from_secs(2);
            let stop = monitor
                .stops
                .iter()
                .find(|s| **s >= t0 && **s <= settle.max(t0 + Duration::from_secs(2)));
            match stop {
                Some(s) => {
                    r.robot_stopped = true;
                    r.robot_moving_again_ms = monitor
                        .starts
                        .iter()
                        .find(|m| *m > s)
                        .map(|m| (*m - t0).as_secs_f64() * 1e3);
                }
                None => {
                    r.robot_stopped = false;
                    r.robot_moving_again_ms = Some(0.0);
                }
            }
            if r.explored_cells_before.is_some() {
                r.explored_cells_after = monitor.explored_after(back);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KILL: &str = r#"
        name = "kill"
        [[fault]]
        kind = "kill"
        target = "bev_mapper"
        at_s = 5.0
        every_s = 7.0
        count = 3
    "#;

    #[test]
    fn repeats_expand_in_order_and_random_times_repeat_for_one_seed() {
        let s = Scenario::parse(KILL, "kill.toml").unwrap();
        let at: Vec<f64> = s.plan(1).iter().map(|p| p.at_s).collect();
        assert_eq!(at, vec![5.0, 12.0, 19.0]);
        let chaos = Scenario::parse(
            r#"
            name = "chaos"
            [chaos]
            faults = 6
            window_s = [10.0, 60.0]
            targets = ["bev_mapper", "scene_graph"]
            kinds = ["kill", "freeze", "drop", "vlm", "clock_jump"]
            "#,
            "chaos.toml",
        )
        .unwrap();
        let a = chaos.plan(3);
        assert_eq!(a, chaos.plan(3));
        assert_ne!(a, chaos.plan(4));
        assert_eq!(a.len(), 6);
        assert!(a.windows(2).all(|w| w[0].at_s <= w[1].at_s));
        assert!(a.iter().all(|p| (10.0..=60.0).contains(&p.at_s)));
        for p in &a {
            p.spec.validate().unwrap();
        }
    }

    #[test]
    fn a_bad_scenario_is_refused_naming_the_fault_and_the_problem() {
        let cases = [
            (
                "name = \"x\"\n[[fault]]\nkind = \"kill\"\nat_s = 1.0\n",
                "needs a target",
            ),
            (
                "name = \"x\"\n[[fault]]\nkind = \"corrupt\"\ntarget = \"sim\"\ntopic = \"raw/*\"\nat_s = 1.0\nmode = \"scramble\"\n",
                "mode \"scramble\"",
            ),
            (
                "name = \"x\"\n[[fault]]\nkind = \"freeze\"\ntarget = \"sim\"\nat_s = 1.0\n",
                "duration_s > 0",
            ),
            (
                "name = \"x\"\n[[fault]]\nkind = \"drop\"\ntarget = \"sim\"\ntopic = \"raw/*\"\nat_s = 1.0\nprobability = 1.5\n",
                "probability",
            ),
            (
                "name = \"x\"\n[[fault]]\nkind = \"explode\"\nat_s = 1.0\n",
                "explode",
            ),
            ("name = \"x\"\n", "nothing to inject"),
            (
                "name = \"x\"\n[[fault]]\nkind = \"kill\"\ntarget = \"a\"\nat_s = 1.0\nwindow_s = [1.0, 2.0]\n",
                "exactly one",
            ),
        ];
        for (text, want) in cases {
            let e = Scenario::parse(text, "bad.toml").unwrap_err().to_string();
            assert!(e.contains("bad.toml") && e.contains(want), "{e}");
        }
    }

    #[test]
    fn every_shipped_scenario_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/faults");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 9, "{n} scenarios in {}", dir.display());
    }
}
