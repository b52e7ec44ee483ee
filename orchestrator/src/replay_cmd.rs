//! `seeker replay <rec.mcap>`: a fresh pipeline of the chosen services fed from a recording's
//! `replay/<topic>` channels by the `replay` service (which is also the run's clock), with the
//! VLM answering from the recorded answer log. With `--repeat N` it replays N times and compares
//! the decision sequences (`decisions.jsonl` of each replay): a replay must be repeatable.

use std::path::{Path, PathBuf};

use seeker_recorder::replay::{DECISIONS_FILE, Decision, read_decisions};
use toml::{Table, Value};

use crate::pipeline::{Pipeline, RestartConfig, RestartPolicy, ServiceSpec};
use crate::supervisor;

/// `seeker replay` arguments.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (`DIR/recordings/*.mcap` of `seeker run --out DIR`).
    pub file: PathBuf,
    /// Services of the pipeline to run (instance names; default: every service but the
    /// simulator, sensor_ingest and the recorder).
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
    /// Replay speed, a multiple of real time (0: as fast as the file reads).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Answer log the VLM replays: a `vlm_answers.jsonl` or a recording with a `vlm/log`
    /// channel (default: `vlm_answers.jsonl` beside the recording or in the directory above it,
    /// else the recording's own `vlm/log`; without either the pipeline's own backend answers).
    #[arg(long = "vlm-replay", value_name = "FILE")]
    pub vlm_replay: Option<PathBuf>,
    /// Publish a recorded topic under another name: `--map sensor/depth=raw/depth`. A channel
    /// recorded by another tool (Foxglove schemas: RawImage, CameraCalibration, LaserScan,
    /// FrameTransform(s), PoseInFrame; ROS 1 `/tf`) mapped onto `raw/depth`, `raw/rgb`,
    /// `raw/scan` or `raw/odom` is decoded into seeker's messages and fed to sensor_ingest:
    /// `--map /camera/depth/image_raw=raw/depth --map /tf=raw/odom`.
    #[arg(long = "map", value_name = "FROM=TO")]
    pub remap: Vec<String>,
    /// Imported odometry: the transform PARENT → CHILD of the mapped transform channel.
    #[arg(long, value_name = "PARENT:CHILD", default_value = "odom:base_link")]
    pub odom_frames: String,
    /// Output directory: report.json and decisions.jsonl (per replay under 1/, 2/, … with
    /// `--repeat`). Default: `replay-<recording name>`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Lock-step clock: each tick is handed to the services one after another (pipeline order),
    /// each reading its inputs and firing its timers only then, so a replay repeats exactly what
    /// the services saw, at the cost of speed.
    #[arg(long)]
    pub lockstep: bool,
    /// Replay this many times and compare the decisions (exit code 4 when they differ).
    #[arg(long, default_value_t = 1)]
    pub repeat: u32,
    /// Pipeline file (default: configs/pipeline.toml, else the embedded default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override any config value of the pipeline.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

/// The roles a replay leaves out by default: the recording stands in for them (sensor_ingest
/// stays when the replay feeds its raw inputs).
const REPLACED_ROLES: &[&str] = &["sim", "sensor_ingest", "recorder"];

/// Whether a mapping feeds sensor_ingest's inputs (`raw/*`).
fn feeds_ingest(remap: &[(String, String)]) -> bool {
    remap.iter().any(|(_, to)| to.starts_with("raw/"))
}

/// Topics a service of the replayed pipeline produces itself, so the recording's copy is not
/// published beside it.
fn produced_by(role: &str) -> &'static [&'static str] {
    use seeker_sensor_ingest::topics as ingest;
    match role {
        "local_planner" => &[seeker_local_planner::service::MISSION_STATUS],
        "sensor_ingest" => &[
            ingest::SENSOR_DEPTH,
            ingest::SENSOR_RGB,
            ingest::SENSOR_INSTANCES,
            ingest::SENSOR_DETECTIONS,
            ingest::SENSOR_SCAN,
            ingest::SENSOR_ODOM,
        ],
        "sim" => &[seeker_runtime::topics::CLOCK, "mission/task"],
        _ => &[],
    }
}

/// The recording channel of the VLM's answer records.
const ANSWER_CHANNEL: &str = seeker_vlm_prefetcher::answer_log::MCAP_CHANNEL;

/// The recorded answer log next to `file`, if there is one.
fn answer_log_near(file: &Path) -> Option<PathBuf> {
    let dir = file.parent()?;
    [
        dir.join("vlm_answers.jsonl"),
        dir.parent()?.join("vlm_answers.jsonl"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

/// Turns `pipeline` into the replay pipeline: the chosen services (their `after` lists cut to
/// what is kept), no checkpoints (a replay starts from nothing, as the recorded run did), and the
/// `replay` service after all of them.
pub fn replay_pipeline(
    pipeline: &mut Pipeline,
    file: &Path,
    speed: f64,
    services: &[String],
    remap: &[(String, String)],
    odom_frames: Option<(&str, &str)>,
    lockstep: bool,
) -> Result<(), String> {
    let names: Vec<String> = pipeline.services.iter().map(|(n, _)| n.clone()).collect();
    for s in services {
        if !names.contains(s) {
            return Err(format!(
                "--services: no service {s:?} in the pipeline ({names:?})"
            ));
        }
    }
    let keep_ingest = feeds_ingest(remap);
    // The robot whose camera stands in for a missing calibration of imported images: the one
    // sensor_ingest checks them against.
    let ingest_robot = pipeline
        .services
        .iter()
        .find(|(_, spec)| spec.role == "sensor_ingest")
        .and_then(|(_, spec)| spec.settings.get("robot"))
        .and_then(|v| v.as_str())
        .map(str::to_owned);
    pipeline.services.retain(|(n, spec)| {
        if services.is_empty() {
            let role = spec.role.as_str();
            !REPLACED_ROLES.contains(&role) || (keep_ingest && role == "sensor_ingest")
        } else {
            services.contains(n)
        }
    });
    let kept: Vec<String> = pipeline.services.iter().map(|(n, _)| n.clone()).collect();
    let mut skip: Vec<String> = Vec::new();
    for (_, spec) in &mut pipeline.services {
        spec.after.retain(|a| kept.contains(a));
        spec.settings.remove("checkpoint_path");
        // Nor the answer cache the recorded run left: a replay starts as the run did.
        if let Some(Value::Table(cache)) = spec.settings.get_mut("cache") {
            cache.remove("checkpoint_path");
        }
        skip.extend(produced_by(&spec.role).iter().map(|t| (*t).to_owned()));
    }
    // A topic remapped onto one a kept service produces is published (that is the point of the
    // mapping: `sensor/*` → `raw/*` into sensor_ingest), the recorded original is not.
    skip.retain(|t| !remap.iter().any(|(from, _)| from == t));
    let mut settings = Table::new();
    settings.insert(
        "file".into(),
        Value::String(
            std::path::absolute(file)
                .unwrap_or_else(|_| file.to_owned())
                .display()
                .to_string(),
        ),
    );
    settings.insert("speed".into(), Value::Float(speed));
    settings.insert(
        "skip".into(),
        Value::Array(skip.into_iter().map(Value::String).collect()),
    );
    let mut map = Table::new();
    for (from, to) in remap {
        map.insert(from.clone(), Value::String(to.clone()));
    }
    settings.insert("remap".into(), Value::Table(map));
    let mut import = Table::new();
    if let Some((parent, child)) = odom_frames {
        import.insert("odom_parent".into(), Value::String(parent.into()));
        import.insert("odom_child".into(), Value::String(child.into()));
    }
    if let Some(robot) = ingest_robot {
        import.insert("robot".into(), Value::String(robot));
    }
    settings.insert("import".into(), Value::Table(import));
    if lockstep {
        pipeline.run.clock = seeker_runtime::ClockMode::Lockstep;
        settings.insert(
            "lockstep".into(),
            Value::Array(kept.iter().cloned().map(Value::String).collect()),
        );
    }
    pipeline.services.push((
        "replay".into(),
        ServiceSpec {
            role: "replay".into(),
            config: None,
            settings,
            after: kept,
            restart: RestartConfig {
                policy: RestartPolicy::Never,
                ..RestartConfig::default()
            },
        },
    ));
    Ok(())
}

/// The first place two decision sequences differ (stamps aside), if they do.
pub fn first_difference(a: &[Decision], b: &[Decision]) -> Option<String> {
    let same = |x: &Decision, y: &Decision| {
        x.decision_id == y.decision_id
            && x.kind == y.kind
            && x.ref_id == y.ref_id
            && x.x_m == y.x_m
            && x.y_m == y.y_m
            && x.policy == y.policy
            && x.source == y.source
    };
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        if !same(x, y) {
            return Some(format!("decision {}: {x:?} vs {y:?}", i + 1));
        }
    }
    (a.len() != b.len()).then(|| format!("{} decisions vs {}", a.len(), b.len()))
}

/// Runs `seeker replay`; the process exit code.
pub fn run(args: ReplayArgs) -> i32 {
    let _span = seeker_runtime::logging::init("orchestrator");
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        eprintln!(
            "seeker replay: --speed {} must be finite and ≥ 0",
            args.speed
        );
        return 2;
    }
    // A damaged file (no summary) is still replayed up to the damage by the replay service.
    let info = match seeker_recorder::read::info(&args.file) {
        Ok(i) => Some(i),
        Err(e @ seeker_recorder::read::ReadError::Malformed { .. }) => {
            eprintln!("seeker replay: {e}; replaying what can be read");
            None
        }
        Err(e) => {
            eprintln!("seeker replay: {e}");
            return 2;
        }
    };
    let mut remap = Vec::new();
    for m in &args.remap {
        match m.split_once('=') {
            Some((a, b)) if !a.is_empty() && !b.is_empty() => {
                remap.push((a.to_owned(), b.to_owned()))
            }
            _ => {
                eprintln!("seeker replay: --map {m:?}: expected FROM=TO");
                return 2;
            }
        }
    }
    let odom_frames = match args.odom_frames.split_once(':') {
        Some((p, c)) if !p.is_empty() && !c.is_empty() => (p, c),
        _ => {
            eprintln!(
                "seeker replay: --odom-frames {:?}: expected PARENT:CHILD",
                args.odom_frames
            );
            return 2;
        }
    };
    // Refuse a recording with nothing to replay, or a mapping its channels cannot feed, before
    // starting any process.
    let probe = seeker_recorder::replay::Config {
        file: args.file.clone(),
        remap: remap.iter().cloned().collect(),
        ..seeker_recorder::replay::Config::default()
    };
    if let Err(e) = seeker_recorder::replay::plan(&probe) {
        eprintln!("seeker replay: {e}");
        return 2;
    }
    let file = args.config.clone().or_else(|| {
        let p = PathBuf::from("configs/pipeline.toml");
        p.exists().then_some(p)
    });
    let mut overrides = args.overrides.clone();
    let log = args.vlm_replay.clone().or_else(|| {
        answer_log_near(&args.file).or_else(|| {
            // A recording made with `vlm/log` carries its own answers.
            let own = info.as_ref().is_some_and(|i| {
                i.channels
                    .iter()
                    .any(|c| c.topic == ANSWER_CHANNEL && c.messages > 0)
            });
            own.then(|| args.file.clone())
        })
    });
    match &log {
        Some(l) => {
            let vlm = crate::cli::VlmArgs {
                backend: Some("replay".into()),
                replay: Some(l.clone()),
                ..crate::cli::VlmArgs::default()
            };
            overrides.extend(vlm.overrides());
        }
        None => tracing::warn!("no recorded answer log found; the pipeline's VLM backend answers"),
    }
    // Long enough for the whole recording at this speed, plus start-up and the drain.
    let span_s = info
        .as_ref()
        .and_then(|i| i.time_range_ns)
        .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 / 1e9);
    if args.speed > 0.0
        && info.is_some()
        && !args
            .overrides
            .iter()
            .any(|o| o.starts_with("run.max_duration_s="))
    {
        overrides.push(format!("run.max_duration_s={}", span_s / args.speed + 60.0));
    }
    // Under the lock-step clock the replay's loop waits on the services' steps (up to
    // `step_timeout_ms` each); its heartbeat must not be judged by a live run's 1 s.
    if args.lockstep
        && !args
            .overrides
            .iter()
            .any(|o| o.starts_with("run.heartbeat_timeout_ms="))
    {
        overrides.push("run.heartbeat_timeout_ms=10000".into());
    }
    let stem = args
        .file
        .file_stem()
        .map_or("recording".into(), |s| s.to_string_lossy().into_owned());
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("replay-{stem}")));
    let out = std::path::absolute(&out).unwrap_or(out);
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("seeker replay: cannot locate own executable: {e}");
            return 2;
        }
    };
    let repeat = args.repeat.max(1);
    let mut sequences: Vec<(PathBuf, Vec<Decision>)> = Vec::new();
    for i in 1..=repeat {
        let mut pipeline = match Pipeline::load(file.as_deref(), &overrides) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("seeker replay: {e}");
                return 2;
            }
        };
        if let Err(e) = replay_pipeline(
            &mut pipeline,
            &args.file,
            args.speed,
            &args.services,
            &remap,
            Some(odom_frames),
            args.lockstep,
        ) {
            eprintln!("seeker replay: {e}");
            return 2;
        }
        let dir = if repeat > 1 {
            out.join(i.to_string())
        } else {
            out.clone()
        };
        if let Err(e) = std::fs::create_dir_all(&dir) {
            eprintln!("seeker replay: {}: {e}", dir.display());
            return 2;
        }
        let report = match supervisor::run(supervisor::RunOptions {
            pipeline,
            exe: exe.clone(),
            out: Some(dir.clone()),
            faults: None,
        }) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("seeker replay: {e}");
                return 2;
            }
        };
        if let Err(e) = report.write(&dir) {
            eprintln!(
                "seeker replay: cannot write the report to {}: {e}",
                dir.display()
            );
            return 2;
        }
        if report.run.exit_code != 0 {
            eprintln!(
                "seeker replay: replay {i} ended {:?}: {}",
                report.run.outcome, report.run.reason
            );
            return report.run.exit_code;
        }
        let path = dir.join(DECISIONS_FILE);
        match read_decisions(&path) {
            Ok(d) => {
                eprintln!(
                    "seeker replay: replay {i}: {} decisions in {} ({:.1} s of recording)",
                    d.len(),
                    path.display(),
                    span_s
                );
                sequences.push((path, d));
            }
            Err(e) => {
                eprintln!("seeker replay: {e}");
                return 2;
            }
        }
    }
    let (first_path, first) = &sequences[0];
    for (path, seq) in &sequences[1..] {
        if let Some(diff) = first_difference(first, seq) {
            eprintln!(
                "seeker replay: {} and {} differ: {diff}",
                first_path.display(),
                path.display()
            );
            return 4;
        }
    }
    if sequences.len() > 1 {
        eprintln!(
            "seeker replay: {} replays took the same {} decisions",
            sequences.len(),
            first.len()
        );
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decision(id: u64, x: f64) -> Decision {
        Decision {
            stamp_ns: id * 1_000,
            decision_id: id,
            kind: 1,
            ref_id: 3,
            x_m: x,
            y_m: 0.0,
            policy: "intentnav".into(),
            source: "vlm".into(),
        }
    }

    #[test]
    fn decision_sequences_compare_by_content_not_stamp() {
        let a = vec![decision(1, 1.0), decision(2, 2.0)];
        let mut b = a.clone();
        b[1].stamp_ns += 5;
        assert_eq!(first_difference(&a, &b), None);
        b[1].x_m = 2.5;
        assert!(first_difference(&a, &b).unwrap().starts_with("decision 2"));
        assert!(
            first_difference(&a, &a[..1])
                .unwrap()
                .contains("2 decisions vs 1")
        );
    }

    #[test]
    fn the_replay_pipeline_drops_what_the_recording_replaces() {
        let mut p = Pipeline::load(None, &[]).unwrap();
        replay_pipeline(&mut p, Path::new("r.mcap"), 2.0, &[], &[], None, true).unwrap();
        assert_eq!(p.run.clock, seeker_runtime::ClockMode::Lockstep);
        let roles: Vec<&str> = p.services.iter().map(|(_, s)| s.role.as_str()).collect();
        for gone in REPLACED_ROLES {
            assert!(!roles.contains(gone), "{roles:?}");
        }
        let (name, replay) = p.services.last().unwrap();
        assert_eq!(name, "replay");
        assert_eq!(replay.after.len(), p.services.len() - 1);
        let skip = replay.settings["skip"].as_array().unwrap();
        // The planner runs, so its status is not replayed beside it.
        assert!(skip.iter().any(|t| t.as_str() == Some("mission/status")));
        for (_, s) in &p.services {
            for a in &s.after {
                assert!(p.services.iter().any(|(n, _)| n == a), "{a}");
            }
        }
    }

    #[test]
    fn an_unknown_service_is_refused_by_name() {
        let mut p = Pipeline::load(None, &[]).unwrap();
        let e = replay_pipeline(
            &mut p,
            Path::new("r.mcap"),
            1.0,
            &["nope".into()],
            &[],
            None,
            false,
        )
        .unwrap_err();
        assert!(e.contains("nope"), "{e}");
    }

    #[test]
    fn a_mapping_onto_raw_topics_keeps_sensor_ingest_and_passes_its_robot_to_the_importer() {
        let mut p = Pipeline::load(None, &[]).unwrap();
        let remap = [("/camera/depth".to_owned(), "raw/depth".to_owned())];
        replay_pipeline(
            &mut p,
            Path::new("r.mcap"),
            1.0,
            &[],
            &remap,
            Some(("map", "base")),
            false,
        )
        .unwrap();
        let roles: Vec<&str> = p.services.iter().map(|(_, s)| s.role.as_str()).collect();
        assert!(roles.contains(&"sensor_ingest"), "{roles:?}");
        assert!(!roles.contains(&"sim"), "{roles:?}");
        let (_, replay) = p.services.last().unwrap();
        let import = replay.settings["import"].as_table().unwrap();
        assert_eq!(import["odom_parent"].as_str(), Some("map"));
        assert_eq!(import["odom_child"].as_str(), Some("base"));
        assert_eq!(import["robot"].as_str(), Some("wheeled"));
        // sensor_ingest's own outputs are not replayed beside it.
        let skip = replay.settings["skip"].as_array().unwrap();
        assert!(skip.iter().any(|t| t.as_str() == Some("sensor/depth")));
    }
}
