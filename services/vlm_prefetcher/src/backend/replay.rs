//! The replay backend: answers from an answer log ([`crate::answer_log`]) instead of a model.
//! Each kind's worker replays that kind's records in order; with `match_fingerprint` it takes
//! the next record whose request fingerprint matches (skipping others), else the next in order.
//! A recorded failure replays as a failure, so a replay repeats the run's statuses too. With
//! `latency = "recorded"` (the default) each answer takes the recorded call's run-clock latency,
//! so a replay sees the VLM's timing as the run did; under the lock-step clock that timing is
//! repeatable too (the service waits for answers due at each tick).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use serde::Deserialize;

use super::{Backend, BackendError, RawAnswer};
use crate::answer_log::{LogError, Record, read};
use crate::latency::RunClock;
use crate::query::{Kind, Query};

/// Settings of the replay backend (`[settings.replay]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// The answer log to replay (`vlm_answers.jsonl` of an earlier run).
    pub log: PathBuf,
    /// Match records by request fingerprint (else strictly by order).
    pub match_fingerprint: bool,
    /// How long an answer takes: the recorded call's latency, or none.
    pub latency: ReplayLatency,
}

/// The latency of replayed answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplayLatency {
    /// Each answer after the recorded call's latency, in run time.
    #[default]
    Recorded,
    /// Every answer at once.
    None,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            log: PathBuf::from("vlm_answers.jsonl"),
            match_fingerprint: true,
            latency: ReplayLatency::Recorded,
        }
    }
}

/// A loaded log, shared by the workers.
pub fn load(cfg: &ReplayConfig) -> Result<Arc<Vec<Record>>, LogError> {
    read(&cfg.log).map(Arc::new)
}

/// The replay backend of one kind.
#[derive(Debug)]
pub struct ReplayBackend {
    kind: Kind,
    records: Vec<Record>,
    next: usize,
    match_fingerprint: bool,
    /// The run clock to sleep the recorded latency on, and the stop flag that ends a sleep.
    timing: Option<(RunClock, Arc<AtomicBool>)>,
}

impl ReplayBackend {
    /// Replays the records of `kind` from `log`.
    pub fn new(log: &[Record], kind: Kind, match_fingerprint: bool) -> Self {
        Self {
            kind,
            records: log
                .iter()
                .filter(|r| r.kind == kind.name())
                .cloned()
                .collect(),
            next: 0,
            match_fingerprint,
            timing: None,
        }
    }
}

impl ReplayBackend {
    /// The same backend taking each record's latency on `clock` before it answers.
    pub fn with_recorded_latency(mut self, clock: RunClock, stop: Arc<AtomicBool>) -> Self {
        self.timing = Some((clock, stop));
        self
    }
}

impl Backend for ReplayBackend {
    fn name(&self) -> String {
        "replay".into()
    }

    fn answer(&mut self, q: &Query) -> Result<RawAnswer, BackendError> {
        let fp = format!("{:016x}", q.request.fingerprint());
        let rest = &self.records[self.next.min(self.records.len())..];
        let at = if self.match_fingerprint {
            rest.iter()
                .position(|r| r.fingerprint == fp)
                .or(if rest.is_empty() { None } else { Some(0) })
        } else if rest.is_empty() {
            None
        } else {
            Some(0)
        };
        let Some(i) = at else {
            return Err(BackendError::ReplayExhausted(self.kind.name()));
        };
        let r = rest[i].clone();
        self.next += i + 1;
        if let Some((clock, stop)) = &self.timing
            && r.latency_ms.is_finite()
            && !clock.sleep_ms(r.latency_ms, stop, Duration::from_secs(60))
        {
            return Err(BackendError::Stopped);
        }
        match (&r.text, &r.error) {
            (Some(t), _) => Ok(RawAnswer {
                text: t.clone(),
                prompt_tokens: r.prompt_tokens,
                completion_tokens: r.completion_tokens,
            }),
            (None, e) => Err(BackendError::Recorded(e.clone().unwrap_or_default())),
        }
    }
}
