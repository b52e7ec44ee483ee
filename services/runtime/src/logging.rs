//! `tracing` set-up: one line per event on stderr, the service name on every line.
//!
//! Level policy: ERROR the service cannot do its job; WARN a recovered fault (bad input dropped);
//! INFO lifecycle; DEBUG decisions. The filter comes from `SEEKER_LOG` (default `info`).

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber; later calls are no-ops. Returns a guard of the process span
/// that tags every line with `service=<name>`.
pub fn init(service: &str) -> tracing::span::EnteredSpan {
    let filter = EnvFilter::try_from_env("SEEKER_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        // Colours only on a terminal; log files and CI get plain text.
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
    // iceoryx2 logs through its own logger; keep it to warnings so expected probes stay quiet.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    tracing::info_span!("svc", service = %service).entered()
}
