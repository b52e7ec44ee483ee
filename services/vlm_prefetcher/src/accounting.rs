//! Per-kind accounting: calls, calls per minute of run time, backend latency percentiles,
//! tokens, answers by status, fallbacks (non-OK answers) and prefetch use; written on exit as
//! `vlm.json` in the run's output directory.

use hdrhistogram::Histogram;
use ipc_types::answer_status;
use serde::Serialize;
use serde_json::{Value, json};

use crate::query::Kind;
use crate::scheduler::{Answer, Counters};

/// Largest tracked latency (10 min), ms.
const MAX_MS: u64 = 600_000;

#[derive(Debug, Clone)]
struct KindStats {
    calls: u64,
    latency_ms: Histogram<u64>,
    prompt_tokens: u64,
    completion_tokens: u64,
    by_status: [u64; 8],
    prefetched_answers: u64,
}

impl Default for KindStats {
    fn default() -> Self {
        Self {
            calls: 0,
            latency_ms: Histogram::new_with_bounds(1, MAX_MS, 3).expect("static bounds"),
            prompt_tokens: 0,
            completion_tokens: 0,
            by_status: [0; 8],
            prefetched_answers: 0,
        }
    }
}

/// Name of an [`answer_status`] value.
pub fn status_name(s: u32) -> &'static str {
    match s {
        answer_status::OK => "ok",
        answer_status::INVALID => "invalid",
        answer_status::TIMEOUT => "timeout",
        answer_status::BACKEND_ERROR => "backend_error",
        answer_status::STALE => "stale",
        answer_status::UNSUPPORTED => "unsupported",
        answer_status::BUSY => "busy",
        _ => "unknown",
    }
}

/// Latency percentiles, ms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub max: u64,
}

/// The accounting of one service run.
#[derive(Debug, Clone, Default)]
pub struct Accounting {
    kinds: [KindStats; 5],
    first_ns: Option<u64>,
    last_ns: u64,
}

impl Accounting {
    /// Notes the run clock (for calls per minute).
    pub fn observe_time(&mut self, now_ns: u64) {
        if now_ns == 0 {
            return;
        }
        self.first_ns.get_or_insert(now_ns);
        self.last_ns = self.last_ns.max(now_ns);
    }

    /// A backend call finished after `latency_ms` of run time.
    pub fn record_call(
        &mut self,
        kind: Kind,
        latency_ms: f64,
        prompt_tokens: u32,
        completion_tokens: u32,
    ) {
        let k = &mut self.kinds[kind.index()];
        k.calls += 1;
        k.latency_ms
            .saturating_record((latency_ms.round() as u64).clamp(1, MAX_MS));
        k.prompt_tokens += prompt_tokens as u64;
        k.completion_tokens += completion_tokens as u64;
    }

    /// An answer was published.
    pub fn record_answer(&mut self, a: &Answer) {
        let Some(kind) = Kind::from_wire(a.kind) else {
            return;
        };
        let k = &mut self.kinds[kind.index()];
        k.by_status[(a.status as usize).min(7)] += 1;
        if a.prefetched {
            k.prefetched_answers += 1;
        }
    }

    /// Backend calls of `kind`.
    pub fn calls(&self, kind: Kind) -> u64 {
        self.kinds[kind.index()].calls
    }

    /// Published answers of `kind` with `status`.
    pub fn answers(&self, kind: Kind, status: u32) -> u64 {
        self.kinds[kind.index()].by_status[(status as usize).min(7)]
    }

    /// Latency percentiles of `kind`'s backend calls.
    pub fn latency(&self, kind: Kind) -> Percentiles {
        let h = &self.kinds[kind.index()].latency_ms;
        let q = |q| {
            if h.is_empty() {
                0
            } else {
                h.value_at_quantile(q)
            }
        };
        Percentiles {
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            max: h.max(),
        }
    }

    /// Run minutes observed.
    pub fn minutes(&self) -> f64 {
        self.first_ns
            .map(|f| (self.last_ns - f) as f64 / 60e9)
            .unwrap_or(0.0)
    }

    /// The `vlm.json` summary.
    pub fn summary(&self, backend: &str, scheduler: &Counters, inputs: Value) -> Value {
        let minutes = self.minutes();
        let mut kinds = serde_json::Map::new();
        for kind in Kind::ALL {
            let k = &self.kinds[kind.index()];
            let answers: serde_json::Map<String, Value> = (1..8u32)
                .filter(|s| k.by_status[*s as usize] > 0)
                .map(|s| (status_name(s).to_owned(), json!(k.by_status[s as usize])))
                .collect();
            let total: u64 = k.by_status.iter().sum();
            kinds.insert(
                kind.name().to_owned(),
                json!({
                    "calls": k.calls,
                    "calls_per_min": if minutes > 0.0 { k.calls as f64 / minutes } else { 0.0 },
                    "latency_ms": self.latency(kind),
                    "prompt_tokens": k.prompt_tokens,
                    "completion_tokens": k.completion_tokens,
                    "answers": answers,
                    "fallbacks": total - k.by_status[answer_status::OK as usize],
                    "prefetched_answers": k.prefetched_answers,
                }),
            );
        }
        json!({
            "backend": backend,
            "run_minutes": minutes,
            "kinds": kinds,
            "scheduling": scheduler,
            "inputs": inputs,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_counts_calls_latency_tokens_and_fallbacks_per_kind() {
        let mut acc = Accounting::default();
        acc.observe_time(1);
        acc.observe_time(120_000_000_001);
        for ms in [100.0, 200.0, 300.0, 4000.0] {
            acc.record_call(Kind::NextRoom, ms, 1000, 50);
        }
        let ok = Answer {
            kind: Kind::NextRoom.wire(),
            status: answer_status::OK,
            prefetched: true,
            ..Answer::default()
        };
        acc.record_answer(&ok);
        acc.record_answer(&Answer {
            status: answer_status::INVALID,
            ..ok.clone()
        });
        acc.record_answer(&Answer {
            status: answer_status::TIMEOUT,
            ..ok
        });
        let s = acc.summary("prior", &Counters::default(), json!({}));
        let k = &s["kinds"]["next_room"];
        assert_eq!(k["calls"], 4);
        assert_eq!(k["calls_per_min"], 2.0);
        assert_eq!(k["latency_ms"]["p50"], 200);
        assert!(k["latency_ms"]["max"].as_u64().unwrap() >= 4000);
        assert_eq!(
            (k["prompt_tokens"].as_u64(), k["completion_tokens"].as_u64()),
            (Some(4000), Some(200))
        );
        assert_eq!(k["answers"]["invalid"], 1);
        assert_eq!(k["fallbacks"], 2);
        assert_eq!(k["prefetched_answers"], 3);
        assert_eq!(s["kinds"]["pixel_goal"]["calls"], 0);
    }
}
