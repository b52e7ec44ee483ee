//! System topics: heartbeats (`sys/heartbeat`), control (`sys/control`), clock (`sys/clock`) and
//! profiles (`sys/profile`).

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
    name::{Name, Text},
};

/// Values of [`Heartbeat::state`].
pub mod service_state {
    /// Initialising: ports are being created.
    pub const STARTING: u32 = 1;
    /// Running its loop.
    pub const RUNNING: u32 = 2;
    /// Shutting down after a stop request.
    pub const STOPPING: u32 = 3;
}

/// Liveness signal every service sends every 100 ms on `sys/heartbeat`.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Heartbeat.v1")]
pub struct Heartbeat {
    pub header: MsgHeader,
    /// Service instance name as given in the pipeline.
    pub service: Name,
    pub pid: u32,
    /// A [`service_state`] value.
    pub state: u32,
    /// Time since the process started, wall clock.
    pub uptime_ns: u64,
}
impl_message!(Heartbeat, 1);

/// Values of [`Control::command`].
pub mod control_command {
    /// Orchestrator → service: stop cooperatively (finish the callback, release ports, exit 0).
    pub const SHUTDOWN: u32 = 1;
    /// Service → orchestrator: the mission is over; end the run with exit code [`super::Control::arg`].
    pub const END_RUN: u32 = 2;
}

/// A control request on `sys/control`.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Control.v1")]
pub struct Control {
    pub header: MsgHeader,
    /// A [`control_command`] value.
    pub command: u32,
    pub _reserved: u32,
    /// Service the request is for (`"*"` = every service) or, for `END_RUN`, the sender.
    pub target: Name,
    /// Command argument (exit code for `END_RUN`).
    pub arg: i64,
}
impl_message!(Control, 1);

/// Service → clock source on `sys/sync` (lock-step clock): the tick at run time `t_ns`
/// addressed to `service` is fully handled.
///
/// `next_due_ns` and the topic sets let the clock source skip steps that would do nothing: a
/// service whose next timer is later than a tick, and on whose input topics nothing was
/// published since its last step, handles that tick with no callback at all. Topic sets are
/// 64-bit sets of topic bits (the runtime's `topics::topic_bit`, a hash of the topic name).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.StepDone.v1")]
pub struct StepDone {
    pub header: MsgHeader,
    /// The service that stepped.
    pub service: Name,
    /// Run-clock time of the tick it handled.
    pub t_ns: u64,
    /// Run-clock time its next timer is due; 0 = unknown (step it on every tick), `u64::MAX`
    /// = it has no timers.
    pub next_due_ns: u64,
    /// Topics it published on since its previous acknowledgement.
    pub published_topics: u64,
    /// Topics it reads in its steps.
    pub input_topics: u64,
}
impl_message!(StepDone, 1);

/// The simulator's clock on `sys/clock`; services in simulation read time from it.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.ClockTick.v1")]
pub struct ClockTick {
    pub header: MsgHeader,
    /// Simulated time in nanoseconds since the start of the episode.
    pub sim_time_ns: u64,
    /// Simulated seconds per wall second the simulator aims for.
    pub real_time_factor: f64,
}
impl_message!(ClockTick, 1);

/// Most callbacks one [`ProfileReport`] describes.
pub const PROFILE_MAX_ENTRIES: usize = 16;

/// Statistics of one callback since the service started (nanoseconds).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.ProfileEntry.v2")]
pub struct ProfileEntry {
    /// Callback name: the input topic or timer name.
    pub name: Name,
    pub count: u64,
    /// Callbacks that returned an error (input dropped).
    pub errors: u64,
    /// Messages refused before the callback (wrong schema version or size).
    pub refused: u64,
    pub proc_p50_ns: u64,
    pub proc_p90_ns: u64,
    pub proc_p99_ns: u64,
    pub proc_max_ns: u64,
    /// Message age at receipt: run clock now − header stamp.
    pub age_p50_ns: u64,
    pub age_p90_ns: u64,
    pub age_p99_ns: u64,
    pub age_max_ns: u64,
    /// Messages that never reached the callback: gaps in their publisher's sequence numbers
    /// (the subscriber's queue overflowed, or the publisher dropped them).
    pub missed: u64,
}

/// A service's profile, published once a second on `sys/profile`; cumulative since start.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.ProfileReport.v2")]
pub struct ProfileReport {
    pub header: MsgHeader,
    pub service: Name,
    pub pid: u32,
    /// Entries used in `entries`.
    pub entry_count: u32,
    /// User + system CPU time of the process.
    pub cpu_time_ns: u64,
    /// Peak resident set size of the process.
    pub max_rss_kb: u64,
    /// All callbacks together.
    pub total: ProfileEntry,
    pub entries: [ProfileEntry; PROFILE_MAX_ENTRIES],
}
impl_message!(ProfileReport, 2);

/// An opaque byte payload (benchmarks, fixtures): `len` bytes.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.RawBytes.v1")]
pub struct RawBytes {
    pub header: MsgHeader,
    pub len: u64,
    /// Publisher's monotonic clock right before sending, for one-way latency measurements.
    pub sent_mono_ns: u64,
    /// Checksum of the payload as the publisher defines it (fixtures: sum of bytes).
    pub checksum: u64,
}
impl_message!(RawBytes, 1);

impl SliceMessage for RawBytes {
    type Element = u8;
    fn expected_len(&self) -> usize {
        self.len as usize
    }
}

/// Most spans one [`SpanBatch`] carries; a service running more callbacks per second drops the
/// excess and counts it in [`SpanBatch::dropped`].
pub const SPAN_BATCH_MAX: usize = 4096;

/// Bits of [`Span::flags`].
pub mod span_flag {
    /// The callback returned an error.
    pub const FAILED: u16 = 1;
}

/// One callback run: when it started and how long it took (for traces and exact histograms).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Span.v1")]
pub struct Span {
    /// Start, wall clock, nanoseconds since the Unix epoch (comparable across processes).
    pub start_ns: u64,
    pub dur_ns: u32,
    /// Index of the callback in the service's [`ProfileReport::entries`] (timers and inputs in
    /// registration order).
    pub entry: u16,
    /// [`span_flag`] bits.
    pub flags: u16,
}

/// The spans of one service since its previous batch (`sys/trace`, once a second); payload:
/// `count` [`Span`]s.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.SpanBatch.v1")]
pub struct SpanBatch {
    pub header: MsgHeader,
    pub service: Name,
    pub pid: u32,
    pub count: u32,
    /// Spans not carried because the batch was full.
    pub dropped: u32,
    pub _reserved: u32,
}
impl_message!(SpanBatch, 1);

impl SliceMessage for SpanBatch {
    type Element = Span;
    fn expected_len(&self) -> usize {
        self.count as usize
    }
}

/// Values of [`LogRecord::level`] (the `foxglove.Log` levels).
pub mod log_level {
    pub const DEBUG: u32 = 1;
    pub const INFO: u32 = 2;
    pub const WARN: u32 = 3;
    pub const ERROR: u32 = 4;
}

/// One log event of a service (`sys/log`), for recordings and remote viewers; the service's
/// stderr keeps the full text.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.LogRecord.v1")]
pub struct LogRecord {
    pub header: MsgHeader,
    /// A [`log_level`] value.
    pub level: u32,
    /// Source line of the event (0 = unknown).
    pub line: u32,
    pub service: Name,
    /// Module that logged, truncated to 32 bytes.
    pub target: Name,
    /// Message and fields (`"frame dropped reason=NaN depth"`), truncated to 256 bytes.
    pub message: Text,
}
impl_message!(LogRecord, 1);

/// Values of [`FaultCommand::kind`].
pub mod fault_kind {
    /// Drop [`super::FaultCommand::probability`] of the topic's messages at the publisher.
    pub const DROP: u32 = 1;
    /// Hold each message for [`super::FaultCommand::delay_ms`] before sending it.
    pub const DELAY: u32 = 2;
    /// Corrupt a fraction of the payloads as [`super::FaultCommand::mode`] says ([`super::corrupt_mode`]).
    pub const CORRUPT: u32 = 3;
    /// Make the VLM backend misbehave as [`super::FaultCommand::mode`] says ([`super::vlm_fault`]).
    pub const VLM: u32 = 4;
    /// The recorder's disk refuses writes (as if full).
    pub const DISK_FULL: u32 = 5;
    /// The simulator's clock jumps forward by [`super::FaultCommand::value`] seconds, once.
    pub const CLOCK_JUMP: u32 = 6;
    /// End every fault with this [`super::FaultCommand::fault_id`] early (0: every fault).
    pub const CLEAR: u32 = 7;
}

/// Values of [`FaultCommand::mode`] for [`fault_kind::CORRUPT`].
pub mod corrupt_mode {
    /// Flip one random bit in every 64 bytes of the message (header included).
    pub const BIT_FLIP: u32 = 1;
    /// Send a payload one element shorter than the header promises (slice messages).
    pub const WRONG_SIZE: u32 = 2;
    /// Write NaN into a random tenth of a float payload (depth images, scans); bit flips elsewhere.
    pub const NAN: u32 = 3;
    /// Send with a schema version this build does not read.
    pub const WRONG_VERSION: u32 = 4;
}

/// Values of [`FaultCommand::mode`] for [`fault_kind::VLM`].
pub mod vlm_fault {
    /// The backend does not answer within the request's deadline.
    pub const TIMEOUT: u32 = 1;
    /// The server answers HTTP 500.
    pub const HTTP_500: u32 = 2;
    /// The model answers text that is no answer.
    pub const GARBAGE: u32 = 3;
    /// The backend answers [`super::FaultCommand::value`] times slower.
    pub const SLOW: u32 = 4;
}

/// A transport or service fault to inject (`sys/fault`, orchestrator → services); each service's
/// runtime applies the ones addressed to it from receipt until `duration_ms` has passed.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.FaultCommand.v1")]
pub struct FaultCommand {
    pub header: MsgHeader,
    /// Identifies the fault in the scenario and the report.
    pub fault_id: u32,
    /// A [`fault_kind`] value.
    pub kind: u32,
    /// Service instance the fault is for (`"*"` = every service).
    pub target: Name,
    /// Topic the fault applies to (`"*"` = every topic the service publishes); unused by VLM,
    /// disk and clock faults.
    pub topic: Name,
    /// A [`corrupt_mode`] or [`vlm_fault`] value.
    pub mode: u32,
    pub _reserved: u32,
    /// Fraction of messages (or VLM calls) affected, 0–1.
    pub probability: f64,
    /// `DELAY`: how long each message is held.
    pub delay_ms: u64,
    /// How long the fault lasts from receipt (0 = until cleared).
    pub duration_ms: u64,
    /// `SLOW`: the slow-down factor; `CLOCK_JUMP`: seconds.
    pub value: f64,
    /// Seed of the fault's random choices, so a scenario repeats exactly.
    pub seed: u64,
}
impl_message!(FaultCommand, 1);
