//! The `seeker` binary's library: the CLI, the pipeline config, the supervisor and its report.
//!
//! # Layout
//! - [`cli`]: `seeker run | service | bench | roles | map`.
//! - [`map_build`]: `seeker map build`, a map PNG from a CARMEN log.
//! - [`fault_bench`]: `seeker faults`, episodes under a scenario and the fault report.
//! - [`faults`]: fault scenarios and the injector that plays them during a run.
//! - [`monitor`]: the safety invariants, checked from outside in every run.
//! - [`episode_args`]: the episode flags of `seeker run` as pipeline overrides.
//! - [`bench_nav`]: `seeker bench nav`, many episodes and their summary.
//! - [`pipeline`]: typed `configs/pipeline.toml`.
//! - [`supervisor`]: bring-up, supervision, restarts, ordered shutdown.
//! - [`process`]: process groups, signals, reaping with resource usage.
//! - [`shm`]: the run's shared-memory footprint and its cleanup.
//! - [`report`]: the run's `report.json`.
//! - [`registry`]: the roles a service process can play.

pub mod bench_nav;
pub mod budget;
pub mod cli;
pub mod episode_args;
pub mod fault_bench;
pub mod faults;
pub mod map_build;
pub mod monitor;
pub mod pipeline;
pub mod process;
pub mod registry;
pub mod replay_cmd;
pub mod report;
pub mod shm;
pub mod supervisor;
