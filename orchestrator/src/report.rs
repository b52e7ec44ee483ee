//! `DIR/report.json`: what a run did, per service.

use std::collections::BTreeMap;
use std::time::Duration;

use ipc_types::{ProfileEntry, ProfileReport};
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
        let n = (p.entry_count as usize).min(p.entries.len());
        self.callbacks_by_name = p.entries[..n]
            .iter()
            .map(|e| {
                (
                    e.name.as_str().to_owned(),
                    CallbackReport {
                        count: e.count,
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

/// The report written to `DIR/report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub run: RunSummary,
    pub services: BTreeMap<String, ServiceReport>,
    /// Table 5.4 of the thesis beside this run's figures (filled when the run finishes).
    pub latency_budget: Vec<crate::budget::BudgetRow>,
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
        }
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
