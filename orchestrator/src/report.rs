//! `DIR/report.json`: what a run did, per service.

use std::collections::BTreeMap;
use std::time::Duration;

use ipc_types::{ProfileEntry, ProfileReport};
use seeker_sim::episode::{EndReason, EpisodeRecord};
use seeker_sim::metrics::{EpisodeMetrics, Summary};
use serde::Serialize;

use crate::pipeline::Pipeline;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The mission ended (a service sent END_RUN with code 0) or every service ended cleanly.
    Completed,
    /// `--max-duration` was reached.
    MaxDuration,
    /// SIGINT or SIGTERM.
    Interrupted,
    /// A service was given up on, or the mission ended with a non-zero code.
    Failed,
}

/// Percentiles in milliseconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
}

/// One service's figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ServiceReport {
    pub role: String,
    pub restarts: u32,
    /// How its last incarnation ended (`exit 0`, `signal 9 (SIGKILL)`, `killed after heartbeat timeout`).
    pub exit_status: Option<String>,
    pub cpu_s: f64,
    pub max_rss_mb: f64,
    /// Processing time per callback, all callbacks, of the last incarnation.
    pub latency_ms: Percentiles,
    /// Message age at receipt (sensor stamp → callback start).
    pub age_ms: Percentiles,
    pub callbacks: u64,
    pub callback_errors: u64,
    pub refused_messages: u64,
    /// Input messages that never reached a callback (gaps in their publishers' sequence
    /// numbers: a queue that overflowed, or messages the publisher dropped).
    pub missed_messages: u64,
    pub heartbeat_timeouts: u32,
    /// For every restart: time from detecting the failure to the new process's first heartbeat.
    pub recovery_ms: Vec<f64>,
    /// Per-callback figures by callback name.
    pub callbacks_by_name: BTreeMap<String, CallbackReport>,
}

/// One callback's figures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CallbackReport {
    pub count: u64,
    pub missed: u64,
    pub latency_ms: Percentiles,
    pub age_ms: Percentiles,
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

fn proc_pct(e: &ProfileEntry) -> Percentiles {
    Percentiles {
        p50: ms(e.proc_p50_ns),
        p90: ms(e.proc_p90_ns),
        p99: ms(e.proc_p99_ns),
        max: ms(e.proc_max_ns),
    }
}

fn age_pct(e: &ProfileEntry) -> Percentiles {
    Percentiles {
        p50: ms(e.age_p50_ns),
        p90: ms(e.age_p90_ns),
        p99: ms(e.age_p99_ns),
        max: ms(e.age_max_ns),
    }
}

impl ServiceReport {
    pub fn new(role: &str) -> Self {
        Self {
            role: role.to_owned(),
            ..Self::default()
        }
    }

    /// Takes the latency figures from a profile.
    pub fn set_profile(&mut self, p: &ProfileReport) {
        self.latency_ms = proc_pct(&p.total);
        self.age_ms = age_pct(&p.total);
        self.callbacks = p.total.count;
        self.callback_errors = p.total.errors;
        self.refused_messages = p.total.refused;
        self.missed_messages = p.total.missed;
        let n = (p.entry_count as usize).min(p.entries.len());
        self.callbacks_by_name = p.entries[..n]
            .iter()
            .map(|e| {
                (
                    e.name.as_str().to_owned(),
                    CallbackReport {
                        count: e.count,
                        missed: e.missed,
                        latency_ms: proc_pct(e),
                        age_ms: age_pct(e),
                    },
                )
            })
            .collect();
    }
}

/// The run as a whole.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub name: String,
    pub pipeline: String,
    pub ipc_prefix: String,
    pub outcome: Option<Outcome>,
    pub reason: String,
    pub exit_code: i32,
    pub duration_s: f64,
}

/// One judged episode of the run (from the simulator's `episode.json` and the VLM's `vlm.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeReport {
    pub world: String,
    pub robot: String,
    pub seed: u64,
    pub target: String,
    pub end_reason: EndReason,
    #[serde(flatten)]
    pub metrics: EpisodeMetrics,
    /// Breaches of the safety invariants during the episode (collisions are in `metrics`).
    pub invariant_violations: u64,
}

/// Why the episode files could not be merged.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EpisodeFileError {
    /// The file exists but cannot be read.
    #[error("{path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The file is not what the simulator or VLM service writes.
    #[error("{path}: not an episode file: {message}")]
    Format { path: String, message: String },
}

/// VLM usage of the run, as the VLM service reports it in `vlm.json`: `calls_by_kind` (or a plain
/// `calls` total) and the time the pipeline waited for answers (`wait_s`).
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct VlmUsage {
    pub calls: u64,
    pub calls_by_kind: BTreeMap<String, u64>,
    pub wait_s: f64,
}

/// VLM usage from `vlm.json`: the VLM service's summary (`kinds.<kind>.calls`) or the plain
/// `{calls_by_kind, calls, wait_s}` form.
fn vlm_usage(text: &str) -> Result<VlmUsage, String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    if let Some(kinds) = v.get("kinds").and_then(serde_json::Value::as_object) {
        let calls_by_kind: BTreeMap<String, u64> = kinds
            .iter()
            .filter_map(|(k, x)| Some((k.clone(), x.get("calls")?.as_u64()?)))
            .filter(|(_, n)| *n > 0)
            .collect();
        return Ok(VlmUsage {
            calls: calls_by_kind.values().sum(),
            calls_by_kind,
            wait_s: 0.0,
        });
    }
    serde_json::from_value(v).map_err(|e| e.to_string())
}

/// Reads `dir/episode.json` (none when the run was not judged) and merges `dir/vlm.json` into it.
pub fn read_episode(dir: &std::path::Path) -> Result<Option<EpisodeReport>, EpisodeFileError> {
    let path = dir.join("episode.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(EpisodeFileError::Read {
                path: path.display().to_string(),
                source,
            });
        }
    };
    let rec: EpisodeRecord = serde_json::from_str(&text).map_err(|e| EpisodeFileError::Format {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let mut metrics = rec.metrics;
    let vlm_path = dir.join("vlm.json");
    if let Ok(text) = std::fs::read_to_string(&vlm_path) {
        let usage = vlm_usage(&text).map_err(|message| EpisodeFileError::Format {
            path: vlm_path.display().to_string(),
            message,
        })?;
        let by_kind: u64 = usage.calls_by_kind.values().sum();
        metrics.vlm_calls = usage.calls.max(by_kind);
        metrics.vlm_calls_by_kind = usage.calls_by_kind;
        metrics.vlm_wait_s = usage.wait_s;
    }
    // The time the robot stood waiting for a decision is the ranker's to measure.
    if let Ok(text) = std::fs::read_to_string(dir.join("ranker.json"))
        && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        && let Some(w) = v.get("vlm_wait_s").and_then(serde_json::Value::as_f64)
    {
        metrics.vlm_wait_s = w;
    }
    Ok(Some(EpisodeReport {
        world: rec.world,
        robot: rec.robot,
        seed: rec.seed,
        target: rec.target,
        end_reason: rec.end_reason,
        metrics,
        invariant_violations: 0,
    }))
}

/// The report written to `DIR/report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub run: RunSummary,
    pub services: BTreeMap<String, ServiceReport>,
    /// Table 5.4 of the thesis beside this run's figures (filled when the run finishes).
    pub latency_budget: Vec<crate::budget::BudgetRow>,
    /// The run's judged episodes (one per `seeker run`; empty when nothing judged it).
    pub episodes: Vec<EpisodeReport>,
    /// Means over `episodes`.
    pub summary: Summary,
    /// What the safety monitor saw (every breach of an invariant).
    pub invariants: crate::monitor::InvariantReport,
    /// The faults a scenario injected (`seeker run --faults`), with their recovery figures.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<crate::faults::FaultRecord>,
}

impl Report {
    pub fn new(p: &Pipeline) -> Self {
        Self {
            run: RunSummary {
                name: p.run.name.clone(),
                pipeline: p.source.display().to_string(),
                ipc_prefix: p.run.ipc_prefix.clone(),
                outcome: None,
                reason: String::new(),
                exit_code: 0,
                duration_s: 0.0,
            },
            services: BTreeMap::new(),
            latency_budget: Vec::new(),
            episodes: Vec::new(),
            summary: Summary::default(),
            invariants: Default::default(),
            faults: Vec::new(),
        }
    }

    /// Adds a judged episode and recomputes the summary.
    pub fn add_episode(&mut self, mut e: EpisodeReport) {
        // One run judges one episode: the run's breaches are the episode's.
        e.invariant_violations = self.invariants.count();
        self.episodes.push(e);
        let m: Vec<EpisodeMetrics> = self.episodes.iter().map(|e| e.metrics.clone()).collect();
        self.summary = Summary::of(&m);
    }

    pub fn finish(&mut self, outcome: Outcome, reason: String, exit_code: i32, took: Duration) {
        self.run.outcome = Some(outcome);
        self.run.reason = reason;
        self.run.exit_code = exit_code;
        self.run.duration_s = took.as_secs_f64();
        self.latency_budget = crate::budget::budget(&self.services);
    }

    /// Writes `dir/report.json`, creating `dir`. The candidate ranker's own summary
    /// (`dir/ranker.json`: decisions, VLM waits, fallbacks), when the run left one, goes in as
    /// `decisions`.
    pub fn write(&self, dir: &std::path::Path) -> std::io::Result<std::path::PathBuf> {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("report.json");
        let mut value = serde_json::to_value(self).map_err(std::io::Error::other)?;
        if let Ok(text) = std::fs::read_to_string(dir.join("ranker.json"))
            && let Ok(decisions) = serde_json::from_str::<serde_json::Value>(&text)
            && let Some(obj) = value.as_object_mut()
        {
            obj.insert("decisions".into(), decisions);
        }
        // The VLM service's summary (calls, latency, tokens per kind), written into the run
        // directory when it stopped, joins the report as `vlm`.
        if let Ok(bytes) = std::fs::read(dir.join("vlm.json"))
            && let Ok(vlm) = serde_json::from_slice::<serde_json::Value>(&bytes)
        {
            value["vlm"] = vlm;
        }
        let json = serde_json::to_string_pretty(&value).map_err(std::io::Error::other)?;
        std::fs::write(&path, json + "\n")?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> EpisodeRecord {
        EpisodeRecord {
            world: "generated:1".into(),
            robot: "wheeled".into(),
            seed: 4,
            target: "chair".into(),
            end_reason: EndReason::StoppedAtTarget,
            stop_distance_m: 0.6,
            success_distance_m: 1.0,
            start: [0.0, 0.0, 0.0],
            targets: vec![(3, [1.0, 2.0])],
            metrics: EpisodeMetrics {
                success: true,
                spl: 0.8,
                time_s: 60.0,
                ..EpisodeMetrics::default()
            },
            trajectory: vec![[0.0, 0.0, 0.0]],
        }
    }

    fn dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("seeker-report-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_episode_and_vlm_usage_merge_into_snake_case_keys_and_a_summary() {
        let d = dir("merge");
        std::fs::write(
            d.join("episode.json"),
            serde_json::to_string(&record()).unwrap(),
        )
        .unwrap();
        std::fs::write(
            d.join("vlm.json"),
            r#"{"calls_by_kind": {"room": 2, "candidate": 5}, "wait_s": 3.5}"#,
        )
        .unwrap();
        let e = read_episode(&d).unwrap().unwrap();
        assert_eq!((e.metrics.vlm_calls, e.metrics.vlm_wait_s), (7, 3.5));
        let v = serde_json::to_value(&e).unwrap();
        for key in [
            "success",
            "spl",
            "soft_spl",
            "dtg_m",
            "path_length_m",
            "geodesic_m",
            "time_s",
            "spt",
            "collisions",
            "vlm_calls",
            "vlm_wait_s",
            "ecr",
            "lsr",
            "pmr",
            "rrr",
            "target",
        ] {
            assert!(v.get(key).is_some(), "missing {key}: {v}");
        }
        let mut r = Report {
            run: RunSummary {
                name: "t".into(),
                pipeline: "p".into(),
                ipc_prefix: "x_".into(),
                outcome: None,
                reason: String::new(),
                exit_code: 0,
                duration_s: 0.0,
            },
            services: BTreeMap::new(),
            latency_budget: Vec::new(),
            episodes: Vec::new(),
            summary: Summary::default(),
            invariants: Default::default(),
            faults: Vec::new(),
        };
        r.add_episode(e);
        assert_eq!((r.summary.episodes, r.summary.sr), (1, 1.0));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn no_episode_file_is_no_episode_and_a_broken_one_is_an_error() {
        let d = dir("none");
        assert!(read_episode(&d).unwrap().is_none());
        std::fs::write(d.join("episode.json"), "{ nope").unwrap();
        assert!(matches!(
            read_episode(&d),
            Err(EpisodeFileError::Format { .. })
        ));
        std::fs::write(
            d.join("episode.json"),
            serde_json::to_string(&record()).unwrap(),
        )
        .unwrap();
        // The VLM service's own summary form, and the ranker's wait time.
        std::fs::write(
            d.join("vlm.json"),
            r#"{"backend": "prior", "kinds": {"next_room": {"calls": 3}, "select_candidate": {"calls": 4}, "pixel_goal": {"calls": 0}}}"#,
        )
        .unwrap();
        std::fs::write(d.join("ranker.json"), r#"{"vlm_wait_s": 1.25}"#).unwrap();
        let e = read_episode(&d).unwrap().unwrap();
        assert_eq!((e.metrics.vlm_calls, e.metrics.vlm_wait_s), (7, 1.25));
        assert_eq!(e.metrics.vlm_calls_by_kind.len(), 2);
        std::fs::remove_file(d.join("ranker.json")).unwrap();
        std::fs::remove_file(d.join("vlm.json")).unwrap();
        // Without vlm.json the VLM fields stay zero.
        let e = read_episode(&d).unwrap().unwrap();
        assert_eq!((e.metrics.vlm_calls, e.metrics.vlm_wait_s), (0, 0.0));
        let _ = std::fs::remove_dir_all(&d);
    }
}
