//! The replay backend: answers from an answer log ([`crate::answer_log`]) instead of a model.
//! Each kind's worker replays that kind's records in order; with `match_fingerprint` it takes
//! the next record whose request fingerprint matches (skipping others), else the next in order.
//! A recorded failure replays as a failure, so a replay repeats the run's statuses too.

use std::path::PathBuf;
use std::sync::Arc;

use serde::Deserialize;

use super::{Backend, BackendError, RawAnswer};
use crate::answer_log::{LogError, Record, read};
use crate::query::{Kind, Query};

/// Settings of the replay backend (`[settings.replay]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// The answer log to replay (`vlm_answers.jsonl` of an earlier run).
    pub log: PathBuf,
    /// Match records by request fingerprint (else strictly by order).
    pub match_fingerprint: bool,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            log: PathBuf::from("vlm_answers.jsonl"),
            match_fingerprint: true,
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
        }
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
        let r = &rest[i];
        self.next += i + 1;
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
