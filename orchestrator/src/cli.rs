//! The `seeker` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use seeker_runtime::{RunEnv, ServiceArgs};

use crate::pipeline::Pipeline;
use crate::{registry, supervisor};

/// seeker: onboard runtime for VLM-guided robot navigation.
#[derive(Debug, Parser)]
#[command(name = "seeker", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the pipeline: start every service as its own process and supervise it (the default).
    Run(RunArgs),
    /// Run one service in this process (what `seeker run` spawns).
    Service(ServiceCmd),
    /// List the roles a service process can play.
    Roles,
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
    /// Receiving side of `seeker bench ipc` (spawned by it).
    #[command(name = "__bench-peer", hide = true)]
    BenchPeer {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

#[derive(Debug, clap::Args, Default)]
pub struct RunArgs {
    /// Pipeline file (default: configs/pipeline.toml, else the embedded default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override any config value: `--set run.max_duration_s=5 --set services.x.restart.policy=never`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Write DIR/report.json when the run ends.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// End the run after this many seconds (it still shuts down cleanly and writes its report).
    #[arg(long, value_name = "SECONDS")]
    pub max_duration: Option<f64>,
}

#[derive(Debug, clap::Args)]
pub struct ServiceCmd {
    /// Role to play (`seeker roles`).
    pub role: String,
    /// Instance name (defaults to the role).
    #[arg(long)]
    pub name: Option<String>,
    /// The service's TOML config.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

#[derive(Debug, Subcommand)]
pub enum BenchCmd {
    /// One-way latency between two processes: zero-copy vs low-latency vs Unix socket.
    Ipc {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Measured messages per size and mode.
        #[arg(long, default_value_t = 1000)]
        count: usize,
        /// Microseconds between messages.
        #[arg(long, default_value_t = 2000)]
        period_us: u64,
        /// Payload sizes in bytes (default: 921600 1806336 3612672 8388608).
        #[arg(long, value_delimiter = ',')]
        sizes: Vec<usize>,
    },
    /// sensor_ingest cost: per 640x480 depth + RGB frame, and CARMEN log replay speed.
    Ingest {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Measured camera frames.
        #[arg(long, default_value_t = 500)]
        frames: usize,
        /// CARMEN log to replay (skipped with a note when absent).
        #[arg(long, default_value = seeker_bench::ingest::DEFAULT_CARMEN_LOG)]
        carmen: PathBuf,
        /// Measured replays of the log.
        #[arg(long, default_value_t = 5)]
        carmen_runs: usize,
    },
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let code = match cli.command.unwrap_or(Command::Run(RunArgs::default())) {
        Command::Run(args) => run(args),
        Command::Service(cmd) => service(cmd),
        Command::Roles => {
            for (name, _) in registry::roles() {
                println!("{name}");
            }
            0
        }
        Command::Bench { what } => bench(what),
        Command::BenchPeer { args } => match seeker_bench::ipc::peer_main(&args) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("bench peer: {e}");
                1
            }
        },
    };
    ExitCode::from(code.clamp(0, 255) as u8)
}

fn run(args: RunArgs) -> i32 {
    let _span = seeker_runtime::logging::init("orchestrator");
    let file = args.config.clone().or_else(|| {
        let p = PathBuf::from("configs/pipeline.toml");
        p.exists().then_some(p)
    });
    let mut overrides = args.overrides.clone();
    if let Some(s) = args.max_duration {
        overrides.push(format!("run.max_duration_s={s}"));
    }
    let pipeline = match Pipeline::load(file.as_deref(), &overrides) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("seeker: {e}");
            return 2;
        }
    };
    for (_, spec) in &pipeline.services {
        if registry::find(&spec.role).is_none() {
            eprintln!(
                "seeker: {}: unknown role {:?} (see `seeker roles`)",
                pipeline.source.display(),
                spec.role
            );
            return 2;
        }
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("seeker: cannot locate own executable: {e}");
            return 2;
        }
    };
    match supervisor::run(supervisor::RunOptions { pipeline, exe }) {
        Ok(report) => {
            if let Some(dir) = &args.out {
                match report.write(dir) {
                    Ok(p) => tracing::info!(path = %p.display(), "report written"),
                    Err(e) => {
                        eprintln!("seeker: cannot write report to {}: {e}", dir.display());
                        return 2;
                    }
                }
            }
            eprintln!(
                "seeker: run {:?}: {}",
                report.run.outcome.expect("finished"),
                report.run.reason
            );
            report.run.exit_code
        }
        Err(e) => {
            eprintln!("seeker: {e}");
            2
        }
    }
}

fn service(cmd: ServiceCmd) -> i32 {
    let name = cmd
        .name
        .clone()
        .unwrap_or_else(|| cmd.role.replace('.', "_"));
    let _span = seeker_runtime::logging::init(&name);
    let Some(main) = registry::find(&cmd.role) else {
        eprintln!("seeker: unknown role {:?} (see `seeker roles`)", cmd.role);
        return 2;
    };
    let env = match RunEnv::from_env() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("seeker: {e}");
            return 2;
        }
    };
    let args = ServiceArgs {
        name,
        config: cmd.config,
        overrides: cmd.overrides,
        env,
    };
    let result = main(args);
    seeker_runtime::exit_code(&result)
}

fn bench(what: BenchCmd) -> i32 {
    match what {
        BenchCmd::Ipc {
            json,
            count,
            period_us,
            sizes,
        } => {
            let exe = match std::env::current_exe() {
                Ok(e) => e,
                Err(e) => {
                    eprintln!("seeker: {e}");
                    return 2;
                }
            };
            let opts = seeker_bench::ipc::Options {
                exe,
                sizes: if sizes.is_empty() {
                    seeker_bench::ipc::DEFAULT_SIZES.to_vec()
                } else {
                    sizes
                },
                count: count.max(1),
                period: Duration::from_micros(period_us.max(10)),
                warmup: 50,
            };
            match seeker_bench::ipc::run(&opts) {
                Ok(r) => {
                    if json {
                        println!("{}", serde_json::to_string(&r).expect("report serializes"));
                    } else {
                        print!("{}", r.table());
                    }
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench ipc: {e}");
                    1
                }
            }
        }
        BenchCmd::Ingest {
            json,
            frames,
            carmen,
            carmen_runs,
        } => {
            let opts = seeker_bench::ingest::Options {
                frames: frames.max(1),
                carmen_log: carmen,
                carmen_runs: carmen_runs.max(1),
                ..seeker_bench::ingest::Options::default()
            };
            match seeker_bench::ingest::run(&opts) {
                Ok(r) => {
                    if json {
                        println!("{}", serde_json::to_string(&r).expect("report serializes"));
                    } else {
                        print!("{}", r.table());
                    }
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench ingest: {e}");
                    1
                }
            }
        }
    }
}
