//! Names and QoS of the system topics every process shares. Every opener of a topic must ask for
//! the same QoS (iceoryx2 treats QoS on open as minimum requirements), so they are defined once here.

use crate::ports::Qos;

/// Liveness signals, one per service every 100 ms.
pub const HEARTBEAT: &str = "sys/heartbeat";
/// Control requests (orchestrator → services: shutdown; services → orchestrator: end of run).
pub const CONTROL: &str = "sys/control";
/// Per-service profiles, once a second.
pub const PROFILE: &str = "sys/profile";
/// The simulator's clock.
pub const CLOCK: &str = "sys/clock";

/// Every callback run of every service as spans, once a second (`SpanBatch`).
pub const TRACE: &str = "sys/trace";

/// Every service's log events at INFO and above (`LogRecord`), published every 100 ms.
pub const LOG: &str = "sys/log";

/// Faults to inject (`FaultCommand`, orchestrator → services; see [`crate::faults`]).
pub const FAULT: &str = "sys/fault";
/// Step acknowledgements of the lock-step clock (`StepDone`): services → replay.
pub const SYNC: &str = "sys/sync";

/// Most processes in one run (services plus orchestrator and tools).
pub const MAX_PROCESSES: usize = 48;

/// QoS of `sys/heartbeat` and `sys/profile`: every process publishes, the orchestrator listens.
pub fn many_to_few() -> Qos {
    Qos {
        max_publishers: MAX_PROCESSES,
        max_subscribers: 4,
        buffer: 256,
        history: 0,
        max_nodes: MAX_PROCESSES + 4,
        ..Qos::default()
    }
}

/// QoS of `sys/control`: everyone may publish and everyone listens.
pub fn many_to_many() -> Qos {
    Qos {
        max_publishers: MAX_PROCESSES,
        max_subscribers: MAX_PROCESSES,
        buffer: 16,
        history: 0,
        max_nodes: MAX_PROCESSES + 4,
        ..Qos::default()
    }
}

/// QoS of `sys/clock`: the simulator publishes, every service listens; the last tick is kept so a
/// late joiner knows the time at once.
pub fn clock() -> Qos {
    Qos {
        max_publishers: 2,
        max_subscribers: MAX_PROCESSES,
        buffer: 4,
        history: 1,
        max_nodes: MAX_PROCESSES + 4,
        ..Qos::default()
    }
}

/// QoS of the odometry topics (`raw/odom`, `sensor/odom`): odometry comes several times per
/// camera frame and in bursts (a replay, a restarted publisher, a reader the scheduler left out
/// for a while), so each reader holds 16. Every port of these topics uses it, so that whichever
/// process opens one first, the others can join it.
pub fn odometry() -> Qos {
    Qos {
        buffer: 16,
        ..Qos::default()
    }
}

/// QoS of `sys/trace`: every process publishes a batch of spans once a second, the recorder and
/// tools listen. A short queue: a batch is up to 64 KiB and a slow reader only loses old batches.
pub fn trace() -> Qos {
    Qos {
        max_publishers: MAX_PROCESSES,
        max_subscribers: 4,
        buffer: 4,
        history: 0,
        max_nodes: MAX_PROCESSES + 4,
        initial_max_len: 512,
        ..Qos::default()
    }
}

/// The bit of `topic` in the 64-bit topic sets of the lock-step clock (FNV-1a of the name, mod
/// 64). Two topics may share a bit; that only costs a step that finds nothing to read.
pub fn topic_bit(topic: &str) -> u64 {
    let mut h = crate::checksum::Fnv1a::default();
    h.bytes(topic.as_bytes());
    1 << (h.0 % 64)
}
