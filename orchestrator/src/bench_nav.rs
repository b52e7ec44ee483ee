//! `seeker bench nav`: many episodes, each a full `seeker run` pipeline in its own namespace, one
//! after the other, summarised by policy (`summary.json`, `summary.md`), with every episode's
//! report, log and picture kept under `episodes/<name>/`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use seeker_sim::metrics::{EpisodeMetrics, Summary};
use serde::Serialize;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// The `seeker` executable.
    pub exe: PathBuf,
    /// Pipeline file (`None` = the default).
    pub config: Option<PathBuf>,
    /// Extra `--set` overrides for every run.
    pub overrides: Vec<String>,
    /// Episodes (seeds first_seed..first_seed + N) per world, policy and robot.
    pub episodes: u64,
    /// The first episode seed (a sample can go on where another stopped).
    pub first_seed: u64,
    pub worlds: Vec<String>,
    /// Policies; `none` runs without `--policy` (pipelines without a ranker).
    pub policies: Vec<String>,
    pub robots: Vec<String>,
    pub out: PathBuf,
}

/// One planned episode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Planned {
    pub name: String,
    pub policy: String,
    pub robot: String,
    pub world: String,
    pub seed: u64,
    /// iceoryx2 prefix of its run.
    pub prefix: String,
}

/// Every (policy, robot, world, seed) combination in run order, with unique names and prefixes.
pub fn plan(o: &Options) -> Vec<Planned> {
    let mut out = Vec::new();
    for policy in &o.policies {
        for robot in &o.robots {
            for (wi, world) in o.worlds.iter().enumerate() {
                for seed in o.first_seed..o.first_seed.saturating_add(o.episodes) {
                    let k = out.len();
                    out.push(Planned {
                        name: format!("{policy}-{robot}-w{wi}-s{seed}"),
                        policy: policy.clone(),
                        robot: robot.clone(),
                        world: world.clone(),
                        seed,
                        prefix: format!("nav{}x{k}_", std::process::id() % 100_000),
                    });
                }
            }
        }
    }
    out
}

/// One finished episode in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRow {
    pub name: String,
    pub policy: String,
    pub robot: String,
    pub world: String,
    pub seed: u64,
    pub target: String,
    pub end_reason: String,
    pub wall_s: f64,
    #[serde(flatten)]
    pub metrics: EpisodeMetrics,
}

/// A run that produced no judged episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailedRun {
    pub name: String,
    pub exit_code: Option<i32>,
    pub reason: String,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchSummary {
    pub by_policy: BTreeMap<String, Summary>,
    pub episodes: Vec<EpisodeRow>,
    pub failed_runs: Vec<FailedRun>,
}

/// Groups the rows by policy into means.
pub fn summarise(rows: Vec<EpisodeRow>, failed: Vec<FailedRun>) -> BenchSummary {
    let mut groups: BTreeMap<String, Vec<EpisodeMetrics>> = BTreeMap::new();
    for r in &rows {
        groups
            .entry(r.policy.clone())
            .or_default()
            .push(r.metrics.clone());
    }
    BenchSummary {
        by_policy: groups
            .into_iter()
            .map(|(p, m)| (p, Summary::of(&m)))
            .collect(),
        episodes: rows,
        failed_runs: failed,
    }
}

/// Rates as whole percent, `/`-separated.
fn rates(r: &BTreeMap<u32, f64>) -> String {
    r.values()
        .map(|r| format!("{:.0}", 100.0 * r))
        .collect::<Vec<_>>()
        .join("/")
}

/// The markdown table of `summary.md` (rates in percent, distances in metres, times in seconds).
pub fn markdown(s: &BenchSummary) -> String {
    let mut t = String::from(
        "| policy | episodes | SR % | SPL % | SoftSPL % | DTG m | SPT % | AT s | ECR | LSR | PMR | RRR | collisions | VLM calls/min | SR % by 60/90/120 s | SR % by 500 steps |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (p, m) in &s.by_policy {
        t += &format!(
            "| {p} | {} | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} | {:.1} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.1} | {} | {} |\n",
            m.episodes,
            100.0 * m.sr,
            100.0 * m.spl,
            100.0 * m.soft_spl,
            m.dtg_m,
            100.0 * m.spt,
            m.at_s,
            m.ecr,
            m.lsr,
            m.pmr,
            m.rrr,
            m.collisions,
            m.vlm_calls_per_min,
            rates(&m.sr_within),
            rates(&m.sr_within_steps),
        );
    }
    if !s.failed_runs.is_empty() {
        t += &format!(
            "\n{} runs produced no judged episode:\n",
            s.failed_runs.len()
        );
        for f in &s.failed_runs {
            t += &format!("- {}: {}\n", f.name, f.reason);
        }
    }
    t
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchNavError {
    /// Nothing to run.
    #[error("nothing to run: give at least one world, policy and robot, and --episodes ≥ 1")]
    Empty,
    /// The output directory or a summary file cannot be written.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BenchNavError + '_ {
    move |source| BenchNavError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn progress(done: usize, total: usize, rows: &[EpisodeRow], current: &str) {
    let width = 30;
    let filled = (done * width).checked_div(total).unwrap_or(width);
    let sr = if rows.is_empty() {
        0.0
    } else {
        rows.iter().filter(|r| r.metrics.success).count() as f64 / rows.len() as f64
    };
    eprint!(
        "\r[{}{}] {done}/{total} SR {:.0}% {current:<40}",
        "#".repeat(filled),
        "-".repeat(width - filled),
        100.0 * sr
    );
    let _ = std::io::stderr().flush();
}

/// Runs every planned episode and writes `summary.json` and `summary.md` into `out`.
pub fn run(o: &Options) -> Result<BenchSummary, BenchNavError> {
    let planned = plan(o);
    if planned.is_empty() {
        return Err(BenchNavError::Empty);
    }
    std::fs::create_dir_all(&o.out).map_err(io_err(&o.out))?;
    let mut rows = Vec::new();
    let mut failed = Vec::new();
    for (i, p) in planned.iter().enumerate() {
        progress(i, planned.len(), &rows, &p.name);
        let dir = o.out.join("episodes").join(&p.name);
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let log = std::fs::File::create(dir.join("seeker.log")).map_err(io_err(&dir))?;
        let err = log.try_clone().map_err(io_err(&dir))?;
        let mut cmd = Command::new(&o.exe);
        cmd.arg("run");
        if let Some(c) = &o.config {
            cmd.arg("--config").arg(c);
        }
        cmd.arg("--out")
            .arg(&dir)
            .args(["--world", &p.world, "--robot", &p.robot])
            .args(["--seed", &p.seed.to_string()])
            .args(["--set", &format!("run.ipc_prefix=\"{}\"", p.prefix)]);
        if p.policy != "none" {
            cmd.args(["--policy", &p.policy]);
        }
        for ov in &o.overrides {
            cmd.args(["--set", ov]);
        }
        let started = Instant::now();
        let status = cmd.stdin(Stdio::null()).stdout(log).stderr(err).status();
        let wall_s = started.elapsed().as_secs_f64();
        let code = status.as_ref().ok().and_then(|s| s.code());
        match crate::report::read_episode(&dir) {
            Ok(Some(e)) => rows.push(EpisodeRow {
                name: p.name.clone(),
                policy: p.policy.clone(),
                robot: p.robot.clone(),
                world: p.world.clone(),
                seed: p.seed,
                target: e.target,
                end_reason: format!("{:?}", e.end_reason),
                wall_s,
                metrics: e.metrics,
            }),
            Ok(None) => failed.push(FailedRun {
                name: p.name.clone(),
                exit_code: code,
                reason: match &status {
                    Ok(s) => format!(
                        "no episode.json (run {s}); see episodes/{}/seeker.log",
                        p.name
                    ),
                    Err(e) => format!("could not start: {e}"),
                },
            }),
            Err(e) => failed.push(FailedRun {
                name: p.name.clone(),
                exit_code: code,
                reason: e.to_string(),
            }),
        }
    }
    progress(planned.len(), planned.len(), &rows, "done");
    eprintln!();
    let summary = summarise(rows, failed);
    let json_path = o.out.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
    std::fs::write(&json_path, json + "\n").map_err(io_err(&json_path))?;
    let md_path = o.out.join("summary.md");
    std::fs::write(&md_path, markdown(&summary)).map_err(io_err(&md_path))?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> Options {
        Options {
            exe: PathBuf::from("seeker"),
            config: None,
            overrides: Vec::new(),
            episodes: 2,
            first_seed: 1,
            worlds: vec!["generated:1".into(), "generated:2".into()],
            policies: vec!["nearest_frontier".into(), "intentnav".into()],
            robots: vec!["wheeled".into()],
            out: PathBuf::from("out"),
        }
    }

    fn row(policy: &str, success: bool, spl: f64) -> EpisodeRow {
        EpisodeRow {
            name: format!("{policy}-x"),
            policy: policy.into(),
            robot: "wheeled".into(),
            world: "generated:1".into(),
            seed: 1,
            target: "chair".into(),
            end_reason: "StoppedAtTarget".into(),
            wall_s: 1.0,
            metrics: EpisodeMetrics {
                success,
                spl,
                time_s: 60.0,
                ..EpisodeMetrics::default()
            },
        }
    }

    #[test]
    fn the_plan_covers_every_combination_with_unique_names_and_prefixes() {
        let p = plan(&opts());
        assert_eq!(p.len(), 8);
        let names: std::collections::BTreeSet<_> = p.iter().map(|x| &x.name).collect();
        let prefixes: std::collections::BTreeSet<_> = p.iter().map(|x| &x.prefix).collect();
        assert_eq!((names.len(), prefixes.len()), (8, 8));
        assert!(
            p.iter()
                .all(|x| x.prefix.len() <= 24 && x.prefix.ends_with('_'))
        );
        assert_eq!(p[0].name, "nearest_frontier-wheeled-w0-s1");
        let later = plan(&Options {
            first_seed: 4,
            ..opts()
        });
        assert_eq!(
            later.iter().map(|x| x.seed).take(2).collect::<Vec<_>>(),
            vec![4, 5]
        );
        assert_eq!(later[1].name, "nearest_frontier-wheeled-w0-s5");
        assert!(
            plan(&Options {
                episodes: 0,
                ..opts()
            })
            .is_empty()
        );
    }

    #[test]
    fn the_summary_groups_by_policy_and_the_table_shows_percentages() {
        let s = summarise(
            vec![
                row("a", true, 0.5),
                row("a", false, 0.0),
                row("b", true, 1.0),
            ],
            vec![FailedRun {
                name: "b-y".into(),
                exit_code: Some(3),
                reason: "crashed".into(),
            }],
        );
        assert_eq!(s.by_policy["a"].episodes, 2);
        assert!((s.by_policy["a"].sr - 0.5).abs() < 1e-12);
        assert!((s.by_policy["a"].spl - 0.25).abs() < 1e-12);
        let v = serde_json::to_value(&s).unwrap();
        assert_eq!(v["by_policy"]["b"]["sr"], 1.0);
        assert_eq!(v["episodes"][0]["success"], true);
        let md = markdown(&s);
        assert!(md.contains("| a | 2 | 50.0 | 25.0 |"), "{md}");
        assert!(md.contains("b-y: crashed"), "{md}");
        // Row "a": one success (its time is within every budget), one failure.
        assert!(md.contains("| 50/50/50 | 50 |"), "{md}");
        assert_eq!(v["by_policy"]["a"]["sr_within"]["90"], 0.5);
        assert_eq!(v["by_policy"]["a"]["sr_within_steps"]["500"], 0.5);
    }
}
