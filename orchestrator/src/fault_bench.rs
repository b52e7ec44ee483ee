//! `seeker faults`: episodes under a fault scenario, each a full `seeker run --faults` in its own
//! namespace, then per fault kind what was detected how fast, how fast services and the robot came
//! back, what was lost, and whether the run stayed safe and left nothing behind
//! (`faults.json`, `faults.md`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;
use serde_json::Value;

use crate::faults::Scenario;

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    pub exe: PathBuf,
    pub scenario: PathBuf,
    pub episodes: u64,
    pub out: PathBuf,
    pub config: Option<PathBuf>,
    pub overrides: Vec<String>,
    /// Also run every seed without faults (success ratio side by side).
    pub baseline: bool,
}

/// One episode's outcome.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EpisodeRow {
    pub name: String,
    pub seed: u64,
    pub exit_code: Option<i32>,
    pub outcome: String,
    /// The run did not end by itself and was killed.
    pub hung: bool,
    pub success: Option<bool>,
    pub collisions: u64,
    pub invariant_violations: u64,
    pub faults: usize,
    /// `/dev/shm` entries and processes of the run's namespace still there after it ended.
    pub leftover_shm: usize,
    pub leftover_processes: usize,
    pub wall_s: f64,
}

/// Figures of one fault kind on one target over every episode.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultGroup {
    pub kind: String,
    pub target: String,
    pub trials: usize,
    pub detected: usize,
    pub detect_ms: Stats,
    pub publishing_again_ms: Stats,
    /// Process faults: injection → replacement spawned, the supervisor's share of
    /// `publishing_again_ms` (the rest is the new process starting up).
    pub respawned_ms: Stats,
    pub robot_stopped: usize,
    pub robot_moving_again_ms: Stats,
    /// Mapper restarts: the smallest share of explored cells kept.
    pub min_cells_kept: Option<f64>,
    /// Recorder kills: the largest recording gap, seconds.
    pub max_recording_gap_s: Option<f64>,
}

/// p50 / p99 / max of a figure and how many trials had it.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Stats {
    pub n: usize,
    pub p50: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

impl Stats {
    pub fn of(mut v: Vec<f64>) -> Self {
        v.retain(|x| x.is_finite());
        v.sort_by(f64::total_cmp);
        let q = |p: f64| (!v.is_empty()).then(|| v[((v.len() - 1) as f64 * p).round() as usize]);
        Stats {
            n: v.len(),
            p50: q(0.5),
            p99: q(0.99),
            max: v.last().copied(),
        }
    }
}

/// `faults.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultSummary {
    pub scenario: String,
    pub episodes: Vec<EpisodeRow>,
    pub by_fault: Vec<FaultGroup>,
    pub success_rate: f64,
    pub collisions: u64,
    pub invariant_violations: u64,
    pub hangs: usize,
    pub leftover_shm: usize,
    pub leftover_processes: usize,
    /// Every fault of every episode as the runs reported them.
    pub faults: Vec<Value>,
    /// The targets beside the measured figures (filled by [`FaultSummary::judge`]).
    pub targets: Vec<TargetRow>,
    /// `--baseline`: the same seeds without faults, their success rate, and the ratio.
    pub baseline_success_rate: Option<f64>,
    pub success_ratio: Option<f64>,
    pub baseline_episodes: Vec<EpisodeRow>,
}

/// One target of the fault benchmark and whether the run met it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetRow {
    pub target: String,
    pub measured: String,
    /// `None` when this run has nothing to judge it by.
    pub met: Option<bool>,
}

impl FaultSummary {
    /// Judges the figures against the targets (heartbeat timeout of the pipeline for freezes).
    pub fn judge(&mut self, heartbeat_timeout_ms: f64) {
        let mut rows = Vec::new();
        let mut row = |target: String, measured: String, met: Option<bool>| {
            rows.push(TargetRow {
                target,
                measured,
                met,
            })
        };
        for g in self.by_fault.iter().filter(|g| g.kind == "kill") {
            let enough = g.trials >= 20;
            row(
                format!("kill {}: detected ≤ 200 ms (p99, ≥ 20 trials)", g.target),
                format!("{} ms p99 over {} trials", ms(g.detect_ms.p99), g.trials),
                g.detect_ms.p99.map(|p| p <= 200.0 && enough),
            );
            row(
                format!(
                    "kill {}: publishing again ≤ 1 s (p99, ≥ 20 trials)",
                    g.target
                ),
                format!("{} ms p99", ms(g.publishing_again_ms.p99)),
                g.publishing_again_ms.p99.map(|p| p <= 1000.0 && enough),
            );
            if let Some(k) = g.min_cells_kept {
                row(
                    format!("kill {}: ≥ 95 % of explored cells kept", g.target),
                    format!("{:.1} % (worst)", 100.0 * k),
                    Some(k >= 0.95),
                );
            }
            if let Some(gap) = g.max_recording_gap_s {
                row(
                    format!("kill {}: ≤ 1 s of recording lost", g.target),
                    format!("{gap:.2} s (worst gap)"),
                    Some(gap <= 1.0),
                );
            }
        }
        for g in self.by_fault.iter().filter(|g| g.kind == "freeze") {
            let limit = heartbeat_timeout_ms + 100.0;
            row(
                format!(
                    "freeze {}: detected within the heartbeat timeout + 100 ms",
                    g.target
                ),
                format!(
                    "{} ms max over {} detected (limit {limit:.0} ms)",
                    ms(g.detect_ms.max),
                    g.detected
                ),
                g.detect_ms.max.map(|m| m <= limit),
            );
        }
        row(
            "success ≥ 90 % of the fault-free success rate".into(),
            match (self.baseline_success_rate, self.success_ratio) {
                (Some(b), Some(r)) => format!(
                    "{:.0} % vs {:.0} % (ratio {r:.2})",
                    100.0 * self.success_rate,
                    100.0 * b
                ),
                (Some(_), None) => "no fault-free success to compare with".into(),
                _ => "not measured (run with --baseline)".into(),
            },
            self.success_ratio.map(|r| r >= 0.9),
        );
        row(
            "0 collisions, 0 invariant violations".into(),
            format!(
                "{} collisions, {} violations",
                self.collisions, self.invariant_violations
            ),
            Some(self.collisions == 0 && self.invariant_violations == 0),
        );
        row(
            "no hang, no leftover process or shared memory".into(),
            format!(
                "{} hangs, {} processes, {} shm entries",
                self.hangs, self.leftover_processes, self.leftover_shm
            ),
            Some(self.hangs == 0 && self.leftover_processes == 0 && self.leftover_shm == 0),
        );
        self.targets = rows;
    }

    /// No hang, nothing left behind, no collision, no invariant breach.
    pub fn passed(&self) -> bool {
        self.hangs == 0
            && self.leftover_shm == 0
            && self.leftover_processes == 0
            && self.collisions == 0
            && self.invariant_violations == 0
    }
}

/// Why `seeker faults` could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FaultBenchError {
    #[error(transparent)]
    Scenario(#[from] crate::faults::ScenarioError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("--episodes must be at least 1")]
    NoEpisodes,
    #[error("{0}")]
    Pipeline(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> FaultBenchError + '_ {
    move |source| FaultBenchError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Live processes whose environment names this namespace (only this user's are readable).
pub fn processes_of(prefix: &str) -> usize {
    let needle = format!("{}={prefix}", seeker_runtime::env::ENV_PREFIX);
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return 0;
    };
    rd.filter_map(Result::ok)
        .filter(|e| {
            e.file_name()
                .to_str()
                .is_some_and(|n| n.bytes().all(|b| b.is_ascii_digit()))
        })
        .filter(|e| {
            std::fs::read(e.path().join("environ"))
                .map(|env| env.split(|&b| b == 0).any(|kv| kv == needle.as_bytes()))
                .unwrap_or(false)
        })
        .count()
}

/// Recording gaps around recorder restarts: the time between the end of one recording and the
/// start of the next, in recording (run clock) seconds.
pub fn recording_gaps(dir: &Path) -> Vec<f64> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut ranges: Vec<(u64, u64)> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .filter_map(|p| seeker_recorder::read::info(&p).ok()?.time_range_ns)
        .collect();
    ranges.sort();
    ranges
        .windows(2)
        .map(|w| w[1].0.saturating_sub(w[0].1) as f64 / 1e9)
        .collect()
}

/// Runs the episodes and writes `faults.json` and `faults.md` into `out`.
pub fn run(o: &Options) -> Result<FaultSummary, FaultBenchError> {
    let scenario = Scenario::load(&o.scenario)?;
    if o.episodes == 0 {
        return Err(FaultBenchError::NoEpisodes);
    }
    std::fs::create_dir_all(&o.out).map_err(io_err(&o.out))?;
    let config = o.config.clone().or_else(|| {
        let p = PathBuf::from("configs/pipeline.toml");
        p.exists().then_some(p)
    });
    let pipeline = crate::pipeline::Pipeline::load(config.as_deref(), &o.overrides)
        .map_err(|e| FaultBenchError::Pipeline(e.to_string()))?;
    let cap = scenario
        .max_duration_s
        .unwrap_or(pipeline.run.max_duration_s);
    // Each episode gets a namespace of its own under the pipeline's (a test's isolated prefix
    // stays its own), or under this process's id for the shared default.
    let base = pipeline.run.ipc_prefix.trim_end_matches('_').to_owned();
    let episode_prefix = |k: u64| {
        let own = format!("{base}e{k}_");
        if base == "seeker" || own.len() > 24 {
            format!("flt{}x{k}_", std::process::id() % 100_000)
        } else {
            own
        }
    };
    let mut rows = Vec::new();
    let mut baseline = Vec::new();
    let mut records: Vec<Value> = Vec::new();
    for k in 1..=o.episodes {
        let name = format!("{}-{k}", scenario.name);
        eprintln!("seeker faults: episode {k}/{} ({name})", o.episodes);
        let fault_seed = scenario.seed.wrapping_add(k - 1);
        let (row, report) = episode(
            o,
            &scenario,
            &name,
            k,
            Some(fault_seed),
            &episode_prefix(k),
            cap,
        )?;
        let dir = o.out.join("episodes").join(&name);
        let mut gaps = recording_gaps(&dir.join("recordings")).into_iter();
        if let Some(fs) = report["faults"].as_array() {
            for f in fs {
                let mut f = f.clone();
                if f["kind"] == "kill"
                    && f["target"].as_str().is_some_and(|t| t.contains("recorder"))
                    && let Some(g) = gaps.next()
                {
                    f["recording_gap_s"] = g.into();
                }
                f["episode"] = name.clone().into();
                records.push(f);
            }
        }
        rows.push(row);
        if o.baseline {
            // The same seed without faults, for the success ratio side by side.
            let name = format!("{name}-baseline");
            let (row, _) = episode(o, &scenario, &name, k, None, &episode_prefix(k), cap)?;
            baseline.push(row);
        }
    }
    let mut summary = summarise(&scenario.name, rows, records);
    if o.baseline {
        summary.set_baseline(baseline);
    }
    summary.judge(pipeline.run.heartbeat_timeout_ms as f64);
    let json_path = o.out.join("faults.json");
    let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
    std::fs::write(&json_path, json + "\n").map_err(io_err(&json_path))?;
    let md_path = o.out.join("faults.md");
    std::fs::write(&md_path, markdown(&summary)).map_err(io_err(&md_path))?;
    Ok(summary)
}

/// Runs one episode (`fault_seed: None` = without faults) and reads what it left.
fn episode(
    o: &Options,
    scenario: &Scenario,
    name: &str,
    k: u64,
    fault_seed: Option<u64>,
    prefix: &str,
    cap: f64,
) -> Result<(EpisodeRow, Value), FaultBenchError> {
    let dir = o.out.join("episodes").join(name);
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let log = std::fs::File::create(dir.join("seeker.log")).map_err(io_err(&dir))?;
    let err = log.try_clone().map_err(io_err(&dir))?;
    let mut cmd = Command::new(&o.exe);
    cmd.arg("run");
    if let Some(c) = &o.config {
        cmd.arg("--config").arg(c);
    }
    cmd.arg("--out").arg(&dir);
    if let Some(seed) = fault_seed {
        cmd.arg("--faults")
            .arg(&o.scenario)
            .args(["--fault-seed", &seed.to_string()]);
    } else {
        // The baseline runs under the scenario's cap and overrides too, only without faults.
        if let Some(d) = scenario.max_duration_s {
            cmd.args(["--max-duration", &d.to_string()]);
        }
        for ov in &scenario.set {
            cmd.args(["--set", ov]);
        }
    }
    cmd.args(["--seed", &k.to_string()])
        .args(["--set", &format!("run.ipc_prefix=\"{prefix}\"")]);
    for ov in &o.overrides {
        cmd.args(["--set", ov]);
    }
    let started = Instant::now();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(io_err(&o.exe))?;
    // A run that outlives its own cap by a minute hangs.
    let deadline = started + Duration::from_secs_f64(cap + 60.0);
    let mut hung = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if Instant::now() >= deadline => {
                hung = true;
                let _ = child.kill();
                break child.wait().ok();
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(100)),
            Err(_) => break None,
        }
    };
    let mut row = EpisodeRow {
        name: name.to_owned(),
        seed: k,
        exit_code: status.and_then(|s| s.code()),
        hung,
        leftover_shm: crate::shm::shm_entries(&seeker_runtime::RunEnv::with_prefix(prefix)).len(),
        leftover_processes: processes_of(prefix),
        wall_s: started.elapsed().as_secs_f64(),
        ..EpisodeRow::default()
    };
    let report: Value = std::fs::read(dir.join("report.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or(Value::Null);
    row.outcome = report["run"]["outcome"]
        .as_str()
        .unwrap_or("none")
        .to_owned();
    if let Some(e) = report["episodes"].get(0) {
        row.success = e["success"].as_bool();
        row.collisions = e["collisions"].as_u64().unwrap_or(0);
        row.invariant_violations = e["invariant_violations"].as_u64().unwrap_or(0);
    } else {
        row.invariant_violations = report["invariants"]["violations"]
            .as_array()
            .map_or(0, |v| v.len() as u64);
    }
    row.faults = report["faults"].as_array().map_or(0, Vec::len);
    Ok((row, report))
}

fn success_rate(rows: &[EpisodeRow]) -> f64 {
    let judged: Vec<bool> = rows.iter().filter_map(|e| e.success).collect();
    if judged.is_empty() {
        0.0
    } else {
        judged.iter().filter(|s| **s).count() as f64 / judged.len() as f64
    }
}

impl FaultSummary {
    /// Adds the fault-free runs of the same seeds and the success ratio.
    pub fn set_baseline(&mut self, rows: Vec<EpisodeRow>) {
        let sr = success_rate(&rows);
        self.baseline_success_rate = Some(sr);
        self.success_ratio = (sr > 0.0).then(|| self.success_rate / sr);
        self.baseline_episodes = rows;
    }
}

/// Groups the fault records by kind and target.
pub fn summarise(scenario: &str, episodes: Vec<EpisodeRow>, faults: Vec<Value>) -> FaultSummary {
    let mut groups: BTreeMap<(String, String), Vec<&Value>> = BTreeMap::new();
    for f in &faults {
        let key = (
            f["kind"].as_str().unwrap_or("?").to_owned(),
            f["target"].as_str().unwrap_or("").to_owned(),
        );
        groups.entry(key).or_default().push(f);
    }
    let nums =
        |fs: &[&Value], k: &str| -> Vec<f64> { fs.iter().filter_map(|f| f[k].as_f64()).collect() };
    let by_fault = groups
        .into_iter()
        .map(|((kind, target), fs)| {
            let kept: Vec<f64> = fs
                .iter()
                .filter_map(|f| {
                    let b = f["explored_cells_before"].as_f64()?;
                    let a = f["explored_cells_after"].as_f64()?;
                    (b > 0.0).then(|| a / b)
                })
                .collect();
            FaultGroup {
                trials: fs.len(),
                detected: fs.iter().filter(|f| f["detect_ms"].is_number()).count(),
                detect_ms: Stats::of(nums(&fs, "detect_ms")),
                publishing_again_ms: Stats::of(nums(&fs, "publishing_again_ms")),
                respawned_ms: Stats::of(nums(&fs, "respawned_ms")),
                robot_stopped: fs.iter().filter(|f| f["robot_stopped"] == true).count(),
                robot_moving_again_ms: Stats::of(nums(&fs, "robot_moving_again_ms")),
                min_cells_kept: kept.iter().copied().reduce(f64::min),
                max_recording_gap_s: nums(&fs, "recording_gap_s").into_iter().reduce(f64::max),
                kind,
                target,
            }
        })
        .collect();
    FaultSummary {
        scenario: scenario.to_owned(),
        success_rate: success_rate(&episodes),
        collisions: episodes.iter().map(|e| e.collisions).sum(),
        invariant_violations: episodes.iter().map(|e| e.invariant_violations).sum(),
        hangs: episodes.iter().filter(|e| e.hung).count(),
        leftover_shm: episodes.iter().map(|e| e.leftover_shm).sum(),
        leftover_processes: episodes.iter().map(|e| e.leftover_processes).sum(),
        by_fault,
        episodes,
        faults,
        ..FaultSummary::default()
    }
}

fn ms(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.0}"))
}

/// The markdown table of `faults.md`.
pub fn markdown(s: &FaultSummary) -> String {
    let mut t = format!(
        "# Faults: {}\n\n{} episodes · success {:.0} % · collisions {} · invariant violations {} · \
         hangs {} · leftover shm {} · leftover processes {}\n\n",
        s.scenario,
        s.episodes.len(),
        100.0 * s.success_rate,
        s.collisions,
        s.invariant_violations,
        s.hangs,
        s.leftover_shm,
        s.leftover_processes
    );
    if let Some(b) = s.baseline_success_rate {
        t += &format!(
            "Without faults (same seeds): success {:.0} % · ratio {}\n\n",
            100.0 * b,
            s.success_ratio
                .map_or("– (no fault-free success)".into(), |r| format!("{r:.2}"))
        );
    }
    if !s.targets.is_empty() {
        t += "| target | measured | met |\n|---|---|---|\n";
        for r in &s.targets {
            let met = match r.met {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "–",
            };
            t += &format!("| {} | {} | {met} |\n", r.target, r.measured);
        }
        t += "\n";
    }
    t += "| fault | target | trials | detected | detect ms p50 / p99 / max | respawned ms p50 / p99 | publishing again ms p50 / p99 / max | robot stopped | moving again ms p50 / max | cells kept | recording gap s |\n\
          |---|---|---|---|---|---|---|---|---|---|---|\n";
    for g in &s.by_fault {
        t += &format!(
            "| {} | {} | {} | {} | {} / {} / {} | {} / {} | {} / {} / {} | {} | {} / {} | {} | {} |\n",
            g.kind,
            g.target,
            g.trials,
            g.detected,
            ms(g.detect_ms.p50),
            ms(g.detect_ms.p99),
            ms(g.detect_ms.max),
            ms(g.respawned_ms.p50),
            ms(g.respawned_ms.p99),
            ms(g.publishing_again_ms.p50),
            ms(g.publishing_again_ms.p99),
            ms(g.publishing_again_ms.max),
            g.robot_stopped,
            ms(g.robot_moving_again_ms.p50),
            ms(g.robot_moving_again_ms.max),
            g.min_cells_kept
                .map_or("–".into(), |k| format!("{:.1} %", 100.0 * k)),
            g.max_recording_gap_s
                .map_or("–".into(), |g| format!("{g:.2}")),
        );
    }
    t += "\n| episode | outcome | success | collisions | violations | faults | hung | leftovers | wall s |\n|---|---|---|---|---|---|---|---|---|\n";
    for e in &s.episodes {
        t += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} shm, {} proc | {:.0} |\n",
            e.name,
            e.outcome,
            e.success.map_or("–".into(), |s| s.to_string()),
            e.collisions,
            e.invariant_violations,
            e.faults,
            e.hung,
            e.leftover_shm,
            e.leftover_processes,
            e.wall_s
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn faults_group_by_kind_and_target_with_percentiles_and_losses() {
        let faults = vec![
            json!({"kind": "kill", "target": "bev_mapper", "detect_ms": 6.0, "publishing_again_ms": 400.0,
                   "robot_stopped": true, "robot_moving_again_ms": 900.0,
                   "explored_cells_before": 1000, "explored_cells_after": 980}),
            json!({"kind": "kill", "target": "bev_mapper", "detect_ms": 8.0, "publishing_again_ms": 600.0,
                   "robot_stopped": false, "robot_moving_again_ms": 0.0,
                   "explored_cells_before": 2000, "explored_cells_after": 1900}),
            json!({"kind": "freeze", "target": "scene_graph", "detect_ms": null, "publishing_again_ms": 500.0}),
        ];
        let eps = vec![
            EpisodeRow {
                success: Some(true),
                ..EpisodeRow::default()
            },
            EpisodeRow {
                success: Some(false),
                collisions: 1,
                ..EpisodeRow::default()
            },
        ];
        let mut s = summarise("x", eps, faults);
        s.judge(1000.0);
        let t = |name: &str| {
            s.targets
                .iter()
                .find(|r| r.target.starts_with(name))
                .unwrap()
        };
        assert_eq!(
            t("kill bev_mapper: detected").met,
            Some(false),
            "2 trials are too few"
        );
        assert_eq!(t("kill bev_mapper: ≥ 95 %").met, Some(true));
        assert_eq!(t("success").met, None);
        assert_eq!(t("0 collisions").met, Some(false));
        assert_eq!(s.by_fault.len(), 2);
        let kill = &s.by_fault[1];
        assert_eq!(
            (kill.kind.as_str(), kill.trials, kill.detected),
            ("kill", 2, 2)
        );
        assert_eq!(kill.detect_ms.max, Some(8.0));
        assert_eq!(kill.robot_stopped, 1);
        assert_eq!(kill.min_cells_kept, Some(0.95));
        assert_eq!(s.by_fault[0].detected, 0);
        assert_eq!(s.success_rate, 0.5);
        assert!(!s.passed(), "a collision fails the scenario");
        let md = markdown(&s);
        assert!(
            md.contains("| kill | bev_mapper | 2 | 2 | 8 / 8 / 8 |"),
            "{md}"
        );
    }
}
