//! Where a service process's start-up goes: process start → node → every port it opens → first
//! heartbeat. A restart is only as fast as this path, so the runtime measures it on every start
//! and reports it once, on the "running" line (and per port at DEBUG).

use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use tracing::debug;

static PROCESS_START: OnceLock<Instant> = OnceLock::new();
static NODE_TIME: OnceLock<Duration> = OnceLock::new();

/// Ports opened so far by this process and what they cost.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PortTimes {
    pub count: u32,
    pub total: Duration,
    pub slowest: Duration,
    pub slowest_topic: String,
}

static PORTS: Mutex<PortTimes> = Mutex::new(PortTimes {
    count: 0,
    total: Duration::ZERO,
    slowest: Duration::ZERO,
    slowest_topic: String::new(),
});

/// Marks now as the start of the process (first call wins); `seeker service` calls it first thing.
pub fn mark_process_start() {
    PROCESS_START.get_or_init(Instant::now);
}

/// Time since [`mark_process_start`] (or since the first call of this, if it was never marked).
pub fn since_process_start() -> Duration {
    PROCESS_START.get_or_init(Instant::now).elapsed()
}

/// Records that creating the process's iceoryx2 node took since `started`.
pub(crate) fn node_created(started: Instant) {
    let took = started.elapsed();
    NODE_TIME.get_or_init(|| took);
    debug!(ms = ms(took), "node created");
}

/// How long creating the node took (zero before it exists).
pub fn node_time() -> Duration {
    NODE_TIME.get().copied().unwrap_or_default()
}

/// Records that opening a port of `topic` (`what`: publisher, subscriber) took since `started`.
pub(crate) fn port_opened(topic: &str, what: &'static str, started: Instant) {
    let took = started.elapsed();
    debug!(topic, what, ms = ms(took), "port open");
    if let Ok(mut p) = PORTS.lock() {
        p.count += 1;
        p.total += took;
        if took > p.slowest {
            p.slowest = took;
            p.slowest_topic = topic.to_owned();
        }
    }
}

/// The ports opened so far.
pub fn port_times() -> PortTimes {
    PORTS.lock().map(|p| p.clone()).unwrap_or_default()
}

/// Milliseconds with one decimal, for log fields.
pub(crate) fn ms(d: Duration) -> String {
    format!("{:.1}", d.as_secs_f64() * 1e3)
}
