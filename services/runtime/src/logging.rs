//! `tracing` set-up: one line per event on stderr, the service name on every line; and events at
//! INFO and above queued for `sys/log`, so recordings carry every service's log (`foxglove.Log`).
//!
//! Level policy: ERROR the service cannot do its job; WARN a recovered fault (bad input dropped);
//! INFO lifecycle; DEBUG decisions. The filter comes from `SEEKER_LOG` (default `info`).

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::sync::Mutex;

use ipc_types::{LogRecord, Name, Text, log_level};
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// Log records waiting for the executor to publish them; beyond this the oldest are dropped (a
/// log storm must not grow memory or stall a callback).
const QUEUE_CAPACITY: usize = 256;

struct Queue {
    records: VecDeque<LogRecord>,
    dropped: u64,
}

static QUEUE: Mutex<Queue> = Mutex::new(Queue {
    records: VecDeque::new(),
    dropped: 0,
});

/// Hands every queued record (oldest first) and the number dropped since the last call to `f`.
pub fn drain_records(mut f: impl FnMut(LogRecord)) -> u64 {
    let (records, dropped) = {
        let Ok(mut q) = QUEUE.lock() else {
            return 0;
        };
        (
            std::mem::take(&mut q.records),
            std::mem::take(&mut q.dropped),
        )
    };
    for r in records {
        f(r);
    }
    dropped
}

fn push(record: LogRecord) {
    if let Ok(mut q) = QUEUE.lock() {
        if q.records.len() >= QUEUE_CAPACITY {
            q.records.pop_front();
            q.dropped += 1;
        }
        q.records.push_back(record);
    }
}

/// Collects an event's message and fields as `message k=v k=v`.
#[derive(Default)]
struct Text256(String);

impl Visit for Text256 {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let rest = std::mem::take(&mut self.0);
            let _ = write!(self.0, "{value:?}");
            self.0.push_str(&rest);
        } else {
            let _ = write!(self.0, " {}={value:?}", field.name());
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0.insert_str(0, value);
        } else {
            let _ = write!(self.0, " {}={value}", field.name());
        }
    }
}

/// The layer that queues events for `sys/log`.
struct LogCapture {
    service: Name,
}

impl<S: Subscriber> Layer<S> for LogCapture {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        let level = match *meta.level() {
            Level::ERROR => log_level::ERROR,
            Level::WARN => log_level::WARN,
            Level::INFO => log_level::INFO,
            // DEBUG and TRACE stay on stderr: they are for a developer at the terminal.
            _ => return,
        };
        let mut text = Text256::default();
        event.record(&mut text);
        let target = meta.target();
        // Keep the end of long module paths: `seeker_bev_mapper::service` is more telling than
        // its first 32 bytes.
        let target = &target[target.len().saturating_sub(Name::CAPACITY)..];
        push(LogRecord {
            level,
            line: meta.line().unwrap_or(0),
            service: self.service,
            target: Name::new(target.trim_start_matches(':')),
            message: Text::new(&text.0),
            ..LogRecord::default()
        });
    }
}

/// Installs the global subscriber; later calls are no-ops. Returns a guard of the process span
/// that tags every line with `service=<name>`.
pub fn init(service: &str) -> tracing::span::EnteredSpan {
    let filter = EnvFilter::try_from_env("SEEKER_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        // Colours only on a terminal; log files and CI get plain text.
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false);
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(fmt)
        .with(LogCapture {
            service: Name::new(service),
        })
        .try_init();
    // iceoryx2 logs through its own logger; keep it to warnings so expected probes stay quiet.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    tracing::info_span!("svc", service = %service).entered()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_are_queued_with_their_fields_and_a_storm_drops_the_oldest() {
        let _guard = init("logtest");
        drain_records(|_| {});
        tracing::warn!(reason = "NaN depth", frames = 3, "frame dropped");
        tracing::debug!("not queued");
        let mut got = Vec::new();
        assert_eq!(drain_records(|r| got.push(r)), 0);
        let r = got
            .iter()
            .find(|r| r.message.as_str().starts_with("frame dropped"))
            .expect("the warning was queued");
        assert_eq!(r.level, log_level::WARN);
        assert_eq!(r.service.as_str(), "logtest");
        assert_eq!(
            r.message.as_str(),
            "frame dropped reason=NaN depth frames=3"
        );
        assert!(r.line > 0);
        assert!(!got.iter().any(|r| r.message.as_str() == "not queued"));

        for i in 0..QUEUE_CAPACITY + 10 {
            tracing::info!(i, "storm");
        }
        let mut n = 0;
        let dropped = drain_records(|_| n += 1);
        assert_eq!(n, QUEUE_CAPACITY);
        assert!(dropped >= 10);
    }
}
