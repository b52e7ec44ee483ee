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
    /// Fault injection: run episodes under a scenario and report detection, recovery and safety.
    Faults(FaultsArgs),
    /// Replay a recording into a fresh pipeline (optionally several times, comparing decisions).
    Replay(crate::replay_cmd::ReplayArgs),
    /// Run one service in this process (what `seeker run` spawns).
    Service(ServiceCmd),
    /// List the roles a service process can play.
    Roles,
    /// Worlds: derive statistics, list sources, draw a world.
    World {
        #[command(subcommand)]
        what: WorldCmd,
    },
    /// MCAP recordings: inspect, recover.
    Mcap {
        #[command(subcommand)]
        what: McapCmd,
    },
    /// Per-service profile of a recording: report, latency/CPU/timeline plots, Perfetto trace.
    Profile {
        /// The recording (`sys/profile` and `sys/trace` are recorded by default).
        file: PathBuf,
        /// Output directory: profile.md, latency.png, cpu.png, timeline.png, trace.json.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Maps: build one from a laser log.
    Map {
        #[command(subcommand)]
        what: MapCmd,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
    /// Segment one floor plan image into rooms (16-bit label PNG, 0 = no room).
    Roomseg {
        /// Floor plan PNG (grey ≥ 250 free, as the IPA maps).
        #[arg(long)]
        map: PathBuf,
        /// Output label image.
        #[arg(long)]
        out: PathBuf,
    },
    /// Evaluations against ground truth.
    Eval {
        #[command(subcommand)]
        what: EvalCmd,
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
    #[command(flatten)]
    pub vlm: VlmArgs,
    #[command(flatten)]
    pub episode: crate::episode_args::EpisodeArgs,
    /// Inject the faults of this scenario (`configs/faults/*.toml`) during the run; the report
    /// gets a `faults` section with detection and recovery figures.
    #[arg(long, value_name = "SCENARIO")]
    pub faults: Option<PathBuf>,
    /// Seed of the scenario's random choices (default: the scenario's own).
    #[arg(long, value_name = "N")]
    pub fault_seed: Option<u64>,
}

/// `seeker faults`: episodes under a fault scenario, and what each fault did.
#[derive(Debug, clap::Args)]
pub struct FaultsArgs {
    /// The scenario (`configs/faults/*.toml`).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Episodes to run (seeds 1..=N; each draws its own random faults).
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    /// Output: faults.json, faults.md and every episode's run under episodes/.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Pipeline file (default: configs/pipeline.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Extra overrides for every episode.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Also run every seed without faults and report the success ratio side by side.
    #[arg(long)]
    pub baseline: bool,
}

/// VLM backend selection of `seeker run`: shorthands for `--set services.vlm_prefetcher.settings.…`.
#[derive(Debug, clap::Args, Default)]
pub struct VlmArgs {
    /// Which backend answers VLM queries.
    #[arg(long = "vlm", value_name = "BACKEND", value_parser = ["prior", "openai", "replay"])]
    pub backend: Option<String>,
    /// Base URL of the OpenAI-compatible server (`http://127.0.0.1:8000/v1`).
    #[arg(long = "vlm-url", value_name = "URL")]
    pub url: Option<String>,
    /// Model name sent to the server.
    #[arg(long = "vlm-model", value_name = "NAME")]
    pub model: Option<String>,
    /// What the replay backend answers from: an answer log (`vlm_answers.jsonl`) or a
    /// recording (`.mcap`) with a `vlm/log` channel.
    #[arg(long = "vlm-replay", value_name = "FILE")]
    pub replay: Option<PathBuf>,
}

impl VlmArgs {
    /// The `--set` overrides these flags stand for.
    pub fn overrides(&self) -> Vec<String> {
        let key = "services.vlm_prefetcher.settings";
        let mut out = Vec::new();
        if let Some(b) = &self.backend {
            out.push(format!("{key}.backend={b}"));
        }
        if let Some(u) = &self.url {
            out.push(format!("{key}.openai.base_url={u:?}"));
        }
        if let Some(m) = &self.model {
            out.push(format!("{key}.openai.model={m:?}"));
        }
        if let Some(f) = &self.replay {
            let f = std::path::absolute(f).unwrap_or_else(|_| f.clone());
            out.push(format!("{key}.replay.log={:?}", f.display().to_string()));
        }
        out
    }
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
pub enum WorldCmd {
    /// Derive the committed object–room table from the HM3D votes CSV.
    DeriveStats {
        /// `Per_Category_Region_Per_Cat_Votes.csv`.
        csv: PathBuf,
        /// Output file (default: stdout).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Region votes a category needs to be kept.
        #[arg(long, default_value_t = seeker_sim::world::stats::DEFAULT_MIN_VOTES)]
        min_votes: u64,
    },
    /// Draw a world as a PNG and print its rooms.
    Show {
        /// `generated:<seed>`, `ros:<map.yaml>`, `ipa:<map.png>`, or a saved world file (`*.json`).
        #[arg(long)]
        world: String,
        #[arg(long)]
        out: PathBuf,
        /// Seed of rooms and objects.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Image scale.
        #[arg(long, default_value_t = 40.0)]
        px_per_m: f64,
        /// Also save the world file here.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// List the floor-plan sources and the shared maps found beside the project.
    ListSources,
    /// Render what the robot's camera sees at the world's start pose (RGB and depth PNGs).
    Camera {
        #[arg(long)]
        world: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value = "wheeled")]
        robot: String,
        /// Output prefix: writes <out>_rgb.png and <out>_depth.png.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
pub enum McapCmd {
    /// Channels, schemas, message counts and time range of a recording.
    Info {
        file: PathBuf,
        /// Also read every message and check the summary's counts against them.
        #[arg(long)]
        validate: bool,
    },
    /// Turn a `.mcap.part` a crash left (or a damaged file) into a valid, indexed recording.
    Recover { file: PathBuf },
}

#[derive(Debug, Subcommand)]
pub enum MapCmd {
    /// Build a map from a CARMEN laser log with the bev_mapper scan update and write a PNG
    /// (free white, occupied black, unknown gray, north up, 0.05 m per pixel).
    Build {
        /// CARMEN log (`*.log` or `*.log.gz`), e.g. ../shared/data/carmen/intel-corrected.log.gz.
        #[arg(long)]
        carmen: PathBuf,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Ranges beyond this are no return.
        #[arg(long, default_value_t = crate::map_build::BuildOptions::default().range_max_m)]
        range_max_m: f32,
    },
}

#[derive(Debug, Subcommand)]
pub enum EvalCmd {
    /// Room segmentation on the IPA benchmark: per-map precision / recall and their means.
    Roomseg {
        /// Directory with `<map>.png`, `<map>_furnitures.png`, `<map>_gt_segmentation.png`.
        #[arg(long, default_value = "../shared/data/ipa_room_seg")]
        data: PathBuf,
        /// Segment the furnished variants.
        #[arg(long)]
        furnished: bool,
        /// Instead of the IPA maps: furnished simulated worlds (`generated:<seed>`, `ipa:<png>`,
        /// repeatable), segmented from 2D only and with the walls found in rendered depth frames.
        #[arg(long = "world")]
        worlds: Vec<String>,
        /// Robot whose camera renders the depth frames (builtin name or TOML path).
        #[arg(long, default_value = "wheeled")]
        robot: String,
        /// Distance between the rendered views over the free space (m).
        #[arg(long, default_value_t = 1.0)]
        spacing_m: f64,
    },
}

#[derive(Debug, Subcommand)]
pub enum BenchCmd {
    /// scene_graph cost: frame update, room segmentation, STRIVE JSON export.
    Graph {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "generated:1")]
        world: String,
        /// Measured frames.
        #[arg(long, default_value_t = 200)]
        frames: usize,
        /// A building floor plan (IPA PNG) whose middle 1344² cells are segmented too: a dense
        /// office rather than a home (skipped with a note when absent).
        #[arg(long, default_value = seeker_bench::graph::DEFAULT_DENSE_PLAN)]
        dense_plan: PathBuf,
    },
    /// Navigation episodes: every policy × robot × world × seed as a full `seeker run`, summarised.
    Nav {
        /// Episodes (seeds first-seed..first-seed + N) per world, policy and robot.
        #[arg(long, default_value_t = 1)]
        episodes: u64,
        /// The first episode seed.
        #[arg(long, default_value_t = 1)]
        first_seed: u64,
        /// World specs.
        #[arg(long, num_args = 1.., default_values_t = ["generated:1".to_string()])]
        worlds: Vec<String>,
        /// Ranker policies (`none` = the pipeline as it is, without `--policy`).
        #[arg(long, num_args = 1.., default_values_t = ["none".to_string()])]
        policies: Vec<String>,
        /// Robots.
        #[arg(long, num_args = 1.., default_values_t = ["wheeled".to_string()])]
        robots: Vec<String>,
        /// Pipeline file (default: as `seeker run`).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override a pipeline value in every run.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Output directory: summary.json, summary.md, episodes/<name>/.
        #[arg(long)]
        out: PathBuf,
    },
    /// Rendering cost of the simulated camera (depth + RGB + detector) and LiDAR.
    Sim {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "generated:1")]
        world: String,
        #[arg(long, default_value = "wheeled")]
        robot: String,
        #[arg(long, default_value_t = 200)]
        frames: usize,
    },
    /// bev_mapper cost: depth and scan updates, frontiers, crop, against a naive full-map pass.
    Mapping {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "generated:1")]
        world: String,
        /// Measured frames.
        #[arg(long, default_value_t = 100)]
        frames: usize,
        /// Beams per measured scan.
        #[arg(long, default_value_t = 20_000)]
        scan_beams: usize,
    },
    /// VLM layer: query build (20 rooms, 32 candidates, images), prior answers, robot wait under
    /// the SysNav latency model with and without prefetching.
    Vlm {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Measured builds and answers per series.
        #[arg(long, default_value_t = 200)]
        iterations: usize,
        /// Simulated decisions of the prefetching loop.
        #[arg(long, default_value_t = 20_000)]
        decisions: usize,
    },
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
    /// Recorder cost: every default topic at the default rates, as a share of one core.
    Record {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Seconds of robot time recorded.
        #[arg(long, default_value_t = 30)]
        seconds: u64,
        /// Depth decimation (as the recorder's `depth_decimation`).
        #[arg(long, default_value_t = 2)]
        depth_decimation: u32,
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
    // Everything a run creates — shared memory, recordings, checkpoints, reports — is its user's
    // alone (a robot is a shared machine); services inherit the mask.
    // SAFETY: umask only sets the process's file-creation mask.
    unsafe { libc::umask(0o077) };
    let cli = Cli::parse();
    let code = match cli.command.unwrap_or(Command::Run(RunArgs::default())) {
        Command::Run(args) => run(args),
        Command::Service(cmd) => service(cmd),
        Command::Faults(args) => faults(args),
        Command::Replay(args) => crate::replay_cmd::run(args),
        Command::Roles => {
            for (name, _) in registry::roles() {
                println!("{name}");
            }
            0
        }
        Command::World { what } => world(what),
        Command::Mcap { what } => mcap(what),
        Command::Profile { file, out } => profile(&file, &out),
        Command::Map { what } => map(what),
        Command::Bench { what } => bench(what),
        Command::Roomseg { map, out } => {
            let cfg = seeker_scene_graph::roomseg::RoomSegConfig::default();
            match seeker_scene_graph::eval::segment_png(&map, &out, &cfg) {
                Ok(n) => {
                    println!("{n} rooms -> {}", out.display());
                    0
                }
                Err(e) => {
                    eprintln!("seeker roomseg: {e}");
                    1
                }
            }
        }
        Command::Eval { what } => eval(what),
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
    let scenario = match args.faults.as_deref().map(crate::faults::Scenario::load) {
        None => None,
        Some(Ok(s)) => Some(s),
        Some(Err(e)) => {
            eprintln!("seeker: {e}");
            return 2;
        }
    };
    let mut overrides = Vec::new();
    if let Some(s) = &scenario {
        overrides.extend(s.set.iter().cloned());
        if let Some(d) = s.max_duration_s {
            overrides.push(format!("run.max_duration_s={d}"));
        }
    }
    overrides.extend(args.overrides.iter().cloned());
    if let Some(s) = args.max_duration {
        overrides.push(format!("run.max_duration_s={s}"));
    }
    overrides.extend(args.vlm.overrides());
    let mut pipeline = match Pipeline::load(file.as_deref(), &overrides) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("seeker: {e}");
            return 2;
        }
    };
    match args.episode.overrides(&pipeline) {
        Ok(extra) if !extra.is_empty() => {
            overrides.extend(extra);
            pipeline = match Pipeline::load(file.as_deref(), &overrides) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("seeker: {e}");
                    return 2;
                }
            };
        }
        Ok(_) => {}
        Err(e) => {
            eprintln!("seeker: {e}");
            return 2;
        }
    }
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
    let out = args.out.as_ref().map(|d| {
        // Services run in this working directory too, but an absolute path survives a `cd`.
        std::path::absolute(d).unwrap_or_else(|_| d.clone())
    });
    if let Some(dir) = &out {
        checkpoint_into(&mut pipeline, dir);
    }
    let faults = scenario.map(|s| {
        let seed = args.fault_seed.unwrap_or(s.seed);
        (s.plan(seed), seed)
    });
    match supervisor::run(supervisor::RunOptions {
        pipeline,
        exe,
        out,
        faults,
    }) {
        Ok(mut report) => {
            if let Some(dir) = &args.out {
                match crate::report::read_episode(dir) {
                    Ok(Some(e)) => report.add_episode(e),
                    Ok(None) => {}
                    Err(e) => eprintln!("seeker: episode not in the report: {e}"),
                }
                match report.write(dir) {
                    Ok(p) => tracing::info!(path = %p.display(), "report written"),
                    Err(e) => {
                        eprintln!("seeker: cannot write report to {}: {e}", dir.display());
                        return 2;
                    }
                }
            }
            eprint!("{}", crate::budget::table(&report.latency_budget));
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

/// Stateful services (bev_mapper: the map, every second; scene_graph: objects and viewpoints,
/// every 2 s; vlm_prefetcher: its answer cache, every 2 s) checkpoint into `DIR/state/` when the
/// run has an output directory and the pipeline names no checkpoint of its own; a checkpoint of
/// an earlier run there is removed, so a restart restores this run's state and a fresh run starts
/// empty.
fn checkpoint_into(pipeline: &mut Pipeline, dir: &std::path::Path) {
    let state = dir.join("state");
    let _ = std::fs::remove_dir_all(&state);
    for (name, spec) in pipeline.services.iter_mut() {
        let (period, table) = match spec.role.as_str() {
            "bev_mapper" => (1.0, None),
            "scene_graph" => (2.0, None),
            "vlm_prefetcher" => (2.0, Some("cache")),
            _ => continue,
        };
        // The settings table that holds the checkpoint keys.
        let settings = match table {
            None => &mut spec.settings,
            Some(t) => match spec
                .settings
                .entry(t)
                .or_insert_with(|| toml::Value::Table(Default::default()))
            {
                toml::Value::Table(tab) => tab,
                _ => continue,
            },
        };
        if settings.contains_key("checkpoint_path") {
            continue;
        }
        if let Err(e) = std::fs::create_dir_all(&state) {
            tracing::warn!(error = %e, "no checkpoint directory; restarts start empty");
            return;
        }
        let path = state.join(format!("{name}.ckpt"));
        settings.insert(
            "checkpoint_path".into(),
            toml::Value::String(path.display().to_string()),
        );
        settings
            .entry("checkpoint_period_s")
            .or_insert(toml::Value::Float(period));
    }
}

fn faults(args: FaultsArgs) -> i32 {
    let _span = seeker_runtime::logging::init("orchestrator");
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("seeker: cannot locate own executable: {e}");
            return 2;
        }
    };
    let opts = crate::fault_bench::Options {
        exe,
        scenario: args.scenario,
        episodes: args.episodes,
        out: args.out,
        config: args.config,
        overrides: args.overrides,
        baseline: args.baseline,
    };
    match crate::fault_bench::run(&opts) {
        Ok(s) => {
            print!("{}", crate::fault_bench::markdown(&s));
            i32::from(!s.passed())
        }
        Err(e) => {
            eprintln!("seeker: {e}");
            2
        }
    }
}

fn service(cmd: ServiceCmd) -> i32 {
    seeker_runtime::startup::mark_process_start();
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

fn world(what: WorldCmd) -> i32 {
    use seeker_sim::world::{World, WorldConfig, WorldSource, draw};
    match what {
        WorldCmd::Show {
            world,
            out,
            seed,
            px_per_m,
            save,
        } => {
            let built = if world.ends_with(".json") {
                World::load(std::path::Path::new(&world))
            } else {
                world.parse::<WorldSource>().and_then(|src| {
                    World::build(
                        &src,
                        &WorldConfig {
                            seed,
                            ..WorldConfig::default()
                        },
                    )
                })
            };
            let w = match built {
                Ok(w) => w,
                Err(e) => {
                    eprintln!("seeker: {e}");
                    return 2;
                }
            };
            let (iw, ih, rgb) = draw::render(&w, px_per_m.clamp(1.0, 200.0));
            if let Err(e) = draw::write_png(&out, iw, ih, &rgb) {
                eprintln!("seeker: {e}");
                return 2;
            }
            if let Some(path) = save
                && let Err(e) = w.save(&path)
            {
                eprintln!("seeker: {e}");
                return 2;
            }
            print!("{}", draw::legend(&w));
            println!("wrote {} ({iw}x{ih})", out.display());
            0
        }
        WorldCmd::Camera {
            world,
            seed,
            robot,
            out,
        } => {
            use seeker_sim::render::{CameraFrame, CameraModel, render_camera};
            let built = world.parse::<WorldSource>().and_then(|src| {
                World::build(
                    &src,
                    &WorldConfig {
                        seed,
                        ..WorldConfig::default()
                    },
                )
            });
            let (w, r) = match (built, seeker_runtime::robot::resolve(&robot)) {
                (Ok(w), Ok(r)) => (w, r),
                (Err(e), _) => {
                    eprintln!("seeker: {e}");
                    return 2;
                }
                (_, Err(e)) => {
                    eprintln!("seeker: {e}");
                    return 2;
                }
            };
            let cam = CameraModel::from_mount(&r.camera);
            let mut f = CameraFrame::new(&cam);
            render_camera(&w, w.start.x_m, w.start.y_m, w.start.yaw_rad, &cam, &mut f);
            let grey: Vec<u8> = f
                .depth_m
                .iter()
                .flat_map(|d| {
                    let g = if d.is_finite() {
                        (255.0 - d / cam.max_depth_m as f32 * 255.0) as u8
                    } else {
                        0
                    };
                    [g, g, g]
                })
                .collect();
            let (wi, hi) = (cam.width as u32, cam.height as u32);
            let rgb_path = PathBuf::from(format!("{}_rgb.png", out.display()));
            let depth_path = PathBuf::from(format!("{}_depth.png", out.display()));
            for (path, data) in [(&rgb_path, &f.rgb), (&depth_path, &grey)] {
                if let Err(e) = draw::write_png(path, wi, hi, data) {
                    eprintln!("seeker: {e}");
                    return 2;
                }
            }
            println!("wrote {} and {}", rgb_path.display(), depth_path.display());
            0
        }
        WorldCmd::ListSources => {
            println!(
                "generated:<seed>   procedural homes and offices (3-20 rooms), the default world"
            );
            println!(
                "ros:<map.yaml>     ROS map_server maps (PGM/PNG), rooms segmented from the map"
            );
            println!(
                "ipa:<map.png>      IPA room-segmentation floor plans, rooms from <map>_gt_segmentation.png"
            );
            for (dir, kind) in [
                ("../shared/data/ros_maps", "ros"),
                ("../shared/data/ipa_room_seg", "ipa"),
            ] {
                let Ok(rd) = std::fs::read_dir(dir) else {
                    continue;
                };
                let mut found: Vec<String> = Vec::new();
                for e in rd.filter_map(Result::ok) {
                    let p = e.path();
                    if kind == "ros" && p.is_dir() {
                        if let Ok(inner) = std::fs::read_dir(&p) {
                            found.extend(
                                inner
                                    .filter_map(Result::ok)
                                    .map(|f| f.path())
                                    .filter(|f| f.extension().is_some_and(|x| x == "yaml"))
                                    .map(|f| format!("ros:{}", f.display())),
                            );
                        }
                    } else if kind == "ipa" {
                        let name = p
                            .file_name()
                            .and_then(|n| n.to_str())
                            .unwrap_or("")
                            .to_owned();
                        if name.ends_with(".png")
                            && !name.contains("_furnitures")
                            && !name.contains("_gt_segmentation")
                        {
                            found.push(format!("ipa:{}", p.display()));
                        }
                    }
                }
                found.sort();
                for f in found {
                    println!("  {f}");
                }
            }
            0
        }
        WorldCmd::DeriveStats {
            csv,
            out,
            min_votes,
        } => {
            let text = match std::fs::read_to_string(&csv) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("seeker: {}: {e}", csv.display());
                    return 2;
                }
            };
            let table = match seeker_sim::world::stats::derive(&text, min_votes) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("seeker: {}: {e}", csv.display());
                    return 2;
                }
            };
            match out {
                Some(path) => match std::fs::write(&path, table) {
                    Ok(()) => 0,
                    Err(e) => {
                        eprintln!("seeker: {}: {e}", path.display());
                        2
                    }
                },
                None => {
                    print!("{table}");
                    0
                }
            }
        }
    }
}

fn profile(file: &std::path::Path, out: &std::path::Path) -> i32 {
    let written = seeker_profile::load(file).and_then(|rec| {
        let w = seeker_profile::write_all(&rec, out)?;
        let spans = rec.spans().count();
        println!(
            "{} services, {spans} callback runs from {}",
            rec.services.len(),
            file.display()
        );
        Ok(w)
    });
    match written {
        Ok(paths) => {
            for p in paths {
                println!("wrote {}", p.display());
            }
            0
        }
        Err(e) => {
            eprintln!("seeker profile: {e}");
            1
        }
    }
}

fn map(what: MapCmd) -> i32 {
    use crate::map_build::{self, BuildOptions};
    match what {
        MapCmd::Build {
            carmen,
            out,
            range_max_m,
        } => {
            let opts = BuildOptions { range_max_m };
            let built = match map_build::build_file(&carmen, &opts) {
                Ok(b) => b,
                Err(e) => {
                    eprintln!("seeker map build: {e}");
                    return 1;
                }
            };
            let whole = match map_build::whole_map(&built) {
                Ok(w) => w,
                Err(e) => {
                    eprintln!("seeker map build: {e}");
                    return 1;
                }
            };
            if let Err(e) = map_build::write_png(&whole, &out) {
                eprintln!("seeker map build: {e}");
                return 1;
            }
            let res = whole.resolution_m;
            println!(
                "{}: {} scans ({} refused), {}x{} cells ({:.1} x {:.1} m), {} free, {} occupied, {} window recentres",
                out.display(),
                built.scans,
                built.refused,
                whole.width,
                whole.height,
                whole.width as f64 * res,
                whole.height as f64 * res,
                whole.count(seeker_bev_mapper::WholeMap::FREE),
                whole.count(seeker_bev_mapper::WholeMap::OCCUPIED),
                built.mapper.counters.recentres,
            );
            0
        }
    }
}

fn mcap(what: McapCmd) -> i32 {
    use seeker_recorder::read;
    match what {
        McapCmd::Info { file, validate } => {
            let r = if validate {
                read::validate(&file)
            } else {
                read::info(&file)
            };
            match r {
                Ok(info) => {
                    print!("{}", info.table());
                    0
                }
                Err(e) => {
                    eprintln!("seeker mcap info: {e}");
                    1
                }
            }
        }
        McapCmd::Recover { file } => match read::recover(&file) {
            Ok(r) => {
                println!(
                    "recovered {} messages on {} channels into {}",
                    r.messages,
                    r.channels,
                    r.output.display()
                );
                if let Some(why) = &r.truncated {
                    println!("the input ended in a damaged record (dropped): {why}");
                }
                0
            }
            Err(e) => {
                eprintln!("seeker mcap recover: {e}");
                1
            }
        },
    }
}

fn print_report(r: &seeker_bench::report::BenchReport, json: bool) {
    if json {
        println!("{}", serde_json::to_string(r).expect("report serializes"));
    } else {
        print!("{}", r.table());
    }
}

fn eval(what: EvalCmd) -> i32 {
    match what {
        EvalCmd::Roomseg {
            worlds,
            robot,
            spacing_m,
            ..
        } if !worlds.is_empty() => eval_roomseg_worlds(&worlds, &robot, spacing_m),
        EvalCmd::Roomseg {
            data, furnished, ..
        } => {
            use seeker_scene_graph::eval::{evaluate_dir, mean};
            let cfg = seeker_scene_graph::roomseg::RoomSegConfig::default();
            let scores = match evaluate_dir(&data, furnished, &cfg) {
                Ok(s) if !s.is_empty() => s,
                Ok(_) => {
                    eprintln!("seeker eval roomseg: no maps in {}", data.display());
                    return 1;
                }
                Err(e) => {
                    eprintln!("seeker eval roomseg: {e}");
                    return 1;
                }
            };
            let pct = |v: f64| format!("{:.1}", 100.0 * v);
            println!(
                "{:<24} {:>6} {:>6} {:>8} {:>8} {:>5} {:>5} {:>8}",
                "map", "prec%", "rec%", "prec_px%", "rec_px%", "segs", "rooms", "ms"
            );
            for s in &scores {
                let c = &s.scores;
                println!(
                    "{:<24} {:>6} {:>6} {:>8} {:>8} {:>5} {:>5} {:>8.1}",
                    s.map,
                    pct(c.precision),
                    pct(c.recall),
                    pct(c.precision_px),
                    pct(c.recall_px),
                    c.segments,
                    c.rooms,
                    s.millis
                );
            }
            let m = mean(&scores);
            println!(
                "{:<24} {:>6} {:>6} {:>8} {:>8} {:>5} {:>5}",
                "mean",
                pct(m.precision),
                pct(m.recall),
                pct(m.precision_px),
                pct(m.recall_px),
                m.segments,
                m.rooms
            );
            0
        }
    }
}

/// `seeker eval roomseg --world …`: 2D against 3D wall finding on furnished simulated worlds.
fn eval_roomseg_worlds(worlds: &[String], robot: &str, spacing_m: f64) -> i32 {
    use seeker_scene_graph::eval::evaluate_world;
    use seeker_sim::render::camera::CameraModel;
    use seeker_sim::world::{World, WorldConfig, WorldSource};
    let body = match seeker_runtime::robot::resolve(robot) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("seeker eval roomseg: {e}");
            return 1;
        }
    };
    // A quarter of the camera's resolution, same field of view: the walls need heights, not
    // detail, and rendering dominates the cost.
    let cam = CameraModel::from_mount(&body.camera).reduced(4);
    let walls = seeker_scene_graph::walls::WallParams {
        decimate_px: 1,
        ..Default::default()
    };
    let cfg = seeker_scene_graph::roomseg::RoomSegConfig::default();
    let pct = |v: f64| format!("{:.1}", 100.0 * v);
    println!(
        "{:<22} {:>13} {:>13} {:>13} {:>13} {:>6} {:>7} {:>7} {:>6} {:>6}",
        "world",
        "prec% 2D/3D",
        "rec% 2D/3D",
        "prec_px%",
        "rec_px%",
        "views",
        "wall",
        "low",
        "f→w",
        "w→l"
    );
    let mut sums = [0.0f64; 8];
    for spec in worlds {
        let world = match spec
            .parse::<WorldSource>()
            .and_then(|src| World::build(&src, &WorldConfig::default()))
        {
            Ok(w) => w,
            Err(e) => {
                eprintln!("seeker eval roomseg: {spec}: {e}");
                return 1;
            }
        };
        let s = evaluate_world(&world, &cam, spacing_m, &cfg, &walls);
        let (a, b) = (&s.plain, &s.walls3d);
        // `ipa:…/office_a.png` prints as `ipa:office_a`.
        let name = match spec.split_once(':') {
            Some((kind, path)) if path.contains('/') || path.ends_with(".png") => {
                let stem = std::path::Path::new(path).file_stem();
                format!("{kind}:{}", stem.and_then(|s| s.to_str()).unwrap_or(path))
            }
            _ => s.world.clone(),
        };
        let pair = |x: f64, y: f64| format!("{}/{}", pct(x), pct(y));
        println!(
            "{:<22} {:>13} {:>13} {:>13} {:>13} {:>6} {:>7} {:>7} {:>6} {:>6}",
            name,
            pair(a.precision, b.precision),
            pair(a.recall, b.recall),
            pair(a.precision_px, b.precision_px),
            pair(a.recall_px, b.recall_px),
            s.views,
            s.wall_cells,
            s.low_cells,
            s.furniture_as_wall,
            s.wall_as_low
        );
        for (acc, v) in sums.iter_mut().zip([
            a.precision,
            b.precision,
            a.recall,
            b.recall,
            a.precision_px,
            b.precision_px,
            a.recall_px,
            b.recall_px,
        ]) {
            *acc += v / worlds.len() as f64;
        }
    }
    let pair = |i: usize| format!("{}/{}", pct(sums[i]), pct(sums[i + 1]));
    println!(
        "{:<22} {:>13} {:>13} {:>13} {:>13}",
        "mean",
        pair(0),
        pair(2),
        pair(4),
        pair(6)
    );
    0
}

fn bench(what: BenchCmd) -> i32 {
    match what {
        BenchCmd::Graph {
            json,
            world,
            frames,
            dense_plan,
        } => {
            let opts = seeker_bench::graph::Options {
                world,
                frames: frames.max(10),
                dense_plan,
            };
            match seeker_bench::graph::run(&opts) {
                Ok(r) => {
                    print_report(&r, json);
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench graph: {e}");
                    1
                }
            }
        }
        BenchCmd::Nav {
            episodes,
            first_seed,
            worlds,
            policies,
            robots,
            config,
            overrides,
            out,
        } => {
            let exe = match std::env::current_exe() {
                Ok(e) => e,
                Err(e) => {
                    eprintln!("seeker: {e}");
                    return 2;
                }
            };
            let config = config.or_else(|| {
                let p = PathBuf::from("configs/pipeline.toml");
                p.exists().then_some(p)
            });
            let opts = crate::bench_nav::Options {
                exe,
                config,
                overrides,
                episodes,
                first_seed,
                worlds,
                policies,
                robots,
                out: out.clone(),
            };
            match crate::bench_nav::run(&opts) {
                Ok(s) => {
                    print!("{}", crate::bench_nav::markdown(&s));
                    println!("wrote {}", out.join("summary.json").display());
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench nav: {e}");
                    1
                }
            }
        }
        BenchCmd::Sim {
            json,
            world,
            robot,
            frames,
        } => {
            let opts = seeker_bench::sim::Options {
                world,
                robot,
                frames: frames.max(1),
            };
            match seeker_bench::sim::run(&opts) {
                Ok(r) => {
                    print_report(&r, json);
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench sim: {e}");
                    1
                }
            }
        }
        BenchCmd::Vlm {
            json,
            iterations,
            decisions,
        } => {
            let opts = seeker_bench::vlm::Options {
                iterations,
                decisions,
            };
            print_report(&seeker_bench::vlm::run(&opts), json);
            0
        }
        BenchCmd::Mapping {
            json,
            world,
            frames,
            scan_beams,
        } => {
            let opts = seeker_bench::mapping::Options {
                world,
                frames: frames.max(1),
                scan_beams: scan_beams.max(1),
            };
            match seeker_bench::mapping::run(&opts) {
                Ok(r) => {
                    print_report(&r, json);
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench mapping: {e}");
                    1
                }
            }
        }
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
        BenchCmd::Record {
            json,
            seconds,
            depth_decimation,
        } => {
            let opts = seeker_bench::record::Options {
                seconds: seconds.max(1),
                depth_decimation: depth_decimation.max(1),
                ..seeker_bench::record::Options::default()
            };
            match seeker_bench::record::run(&opts) {
                Ok(r) => {
                    print_report(&r, json);
                    0
                }
                Err(e) => {
                    eprintln!("seeker bench record: {e}");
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vlm_flags_become_overrides_the_default_pipeline_accepts() {
        let cli = Cli::try_parse_from([
            "seeker",
            "run",
            "--vlm",
            "openai",
            "--vlm-url",
            "http://10.0.0.2:8000/v1",
            "--vlm-model",
            "qwen-vl",
        ])
        .unwrap();
        let Some(Command::Run(args)) = cli.command else {
            panic!("not a run")
        };
        let ov = args.vlm.overrides();
        assert_eq!(ov[0], "services.vlm_prefetcher.settings.backend=openai");
        let p = Pipeline::load(None, &ov).unwrap();
        let settings = p
            .services
            .iter()
            .find(|(n, _)| n.as_str() == "vlm_prefetcher")
            .unwrap()
            .1
            .settings
            .to_string();
        assert!(
            settings.contains("http://10.0.0.2:8000/v1") && settings.contains("qwen-vl"),
            "{settings}"
        );
        assert!(Cli::try_parse_from(["seeker", "run", "--vlm", "gpt"]).is_err());
    }
}
