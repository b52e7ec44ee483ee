//! The runtime every seeker service runs on.
//!
//! A service is a state struct with typed port fields plus handlers registered on an [`Executor`];
//! the runtime owns the node, the wait loop, heartbeats, profiling, the clock and shutdown, so a
//! service only says what it does with an input (`fn on_frame(&mut self, ctx, frame)`).
//!
//! # Layout
//! - [`env`]: the run's iceoryx2 prefix, root path and clock mode, handed down by the orchestrator.
//! - [`config`]: typed TOML loading with `--set key=value` overrides and errors naming file and key.
//! - [`ports`]: typed publishers and subscribers for fixed and header + slice messages, each paired
//!   with an event service so that subscribers sleep in a WaitSet instead of polling.
//! - [`executor`]: [`Runtime`] (node + system ports), [`Executor`] (handlers, timers, the loop) and
//!   the per-callback [`Ctx`].
//! - [`faults`]: the fault hook — drops, delays and corruption injected from `sys/fault`.
//! - [`clock`]: wall time on a robot, `sys/clock` in simulation.
//! - [`profile`]: per-callback processing time and message age histograms (`sys/profile`).
//! - [`topics`]: names and QoS of the system topics.
//! - [`logging`]: `tracing` set-up with the service name on every line.
//! - [`startup`]: where a process's start-up time goes (node, ports, first heartbeat).

pub mod checksum;
pub mod clock;
pub mod config;
pub mod env;
pub mod executor;
pub mod faults;
pub mod logging;
pub mod ports;
pub mod procstat;
pub mod profile;
pub mod robot;
pub mod startup;
pub mod testing;
pub mod topics;

pub use clock::Clock;
pub use config::{ConfigError, load_config};
pub use env::{ClockMode, RunEnv, ServiceArgs};
pub use executor::{
    CallbackResult, Ctx, Executor, Runtime, RuntimeError, RuntimeOptions, StopReason, WaitMode,
};
pub use ports::{
    Publisher, Qos, ReceiveError, Refusal, SlicePublisher, SliceSample, SliceSubscriber, Subscriber,
};

/// What a service's entry point returns: why its loop ended, or why it could not run.
pub type ServiceResult = Result<StopReason, Box<dyn std::error::Error + Send + Sync>>;

/// A service's entry point, as the `seeker service <role>` registry holds it.
pub type ServiceMain = fn(ServiceArgs) -> ServiceResult;

/// Process exit code for a service's result: 0 after a requested stop, 1 otherwise.
pub fn exit_code(result: &ServiceResult) -> i32 {
    match result {
        Ok(StopReason::Failed(reason)) => {
            tracing::error!(reason, "service failed");
            1
        }
        Ok(_) => 0,
        Err(e) => {
            tracing::error!(error = %e, "service could not run");
            1
        }
    }
}
