//! What the ranker decided and how long it made the robot wait: counted per decision and written
//! as `ranker.json` when the service stops.

use std::collections::BTreeMap;

use serde::Serialize;

/// Waits longer than this count as the robot waiting on a decision (architecture latency budget).
pub const WAIT_THRESHOLD_S: f64 = 0.1;

/// Counters of one run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Stats {
    pub policy: String,
    /// Waypoints published.
    pub decisions: u64,
    /// Decisions by source (`vlm`, `fallback`, `geometric`, `prefetch`).
    pub by_source: BTreeMap<String, u64>,
    /// Decisions by waypoint kind (`explore`, `approach_target`, `stop_at_target`, `hold`).
    pub by_kind: BTreeMap<String, u64>,
    /// VLM requests by kind (`select_candidate`, `next_room`, …).
    pub vlm_requests: BTreeMap<String, u64>,
    pub vlm_answers_ok: u64,
    /// Answers with a status other than OK, by status name.
    pub vlm_answers_not_ok: BTreeMap<String, u64>,
    /// Answers to requests the ranker had already given up on.
    pub vlm_answers_late: u64,
    /// Answers to request ids the ranker never sent (another requester, a restart).
    pub vlm_answers_unknown: u64,
    /// Answers whose kind or choice did not fit the request.
    pub vlm_answers_invalid: u64,
    /// Requests with no answer before their deadline.
    pub vlm_timeouts: u64,
    /// Times a geometric rule decided because the VLM gave nothing usable in time (the goal
    /// may be the one already driven; `by_source.fallback` counts the waypoints it changed).
    pub fallbacks: u64,
    /// Fallback goals driven while a question asked with nothing to drive was in flight
    /// (`drive_while_asking`); the answer then redirects (or confirms) them.
    pub interim_goals: u64,
    /// Target approaches or stops the planner found no path to (the target is tried again later).
    pub targets_unreachable: u64,
    /// Stops at a confirmed target put off because no point within reach had it in sight.
    pub stops_out_of_sight: u64,
    /// EXPLORE waypoints given up because the robot made no progress towards them.
    pub stuck_waypoints: u64,
    /// Turns of the opening panoramic sweep.
    pub sweep_turns: u64,
    /// Seconds from needing a decision to having one while the robot had nothing to drive.
    #[serde(skip)]
    pub waits_s: Vec<f64>,
    /// Target hypotheses by outcome.
    pub targets_accepted: u64,
    pub targets_verified: u64,
    pub targets_rejected: u64,
    pub targets_dropped: u64,
    pub targets_committed_by_fallback: u64,
    /// The episode's stop: object id and how it was verified.
    pub stopped_at_object: Option<u32>,
    pub candidates_offered_max: u64,
    /// Frontier candidates in every candidate set built, and those of them marked inner (an
    /// enclosed pocket).
    pub frontiers_offered: u64,
    pub inner_frontiers_offered: u64,
    pub distance_fields: u64,
}

impl Stats {
    /// Records a wait while the robot had nothing to drive.
    pub fn wait(&mut self, seconds: f64) {
        self.waits_s.push(seconds.max(0.0));
    }

    /// The summary written to `ranker.json`.
    pub fn summary(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        let n = self.waits_s.len();
        let over = self
            .waits_s
            .iter()
            .filter(|w| **w > WAIT_THRESHOLD_S)
            .count();
        let mut sorted = self.waits_s.clone();
        sorted.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            if sorted.is_empty() {
                0.0
            } else {
                sorted[((sorted.len() - 1) as f64 * p).round() as usize]
            }
        };
        if let Some(o) = v.as_object_mut() {
            o.insert(
                "vlm_wait_s".into(),
                self.waits_s.iter().fold(0.0, |a, b| a + b).into(),
            );
            o.insert("waits".into(), n.into());
            o.insert("waits_over_100ms".into(), over.into());
            // The opening sweep's turns are decisions no VLM takes part in: counting them
            // would dilute the share with waits that cannot happen.
            let asked = self.decisions.saturating_sub(self.sweep_turns);
            o.insert("policy_decisions".into(), asked.into());
            o.insert(
                "waits_over_100ms_share".into(),
                if asked == 0 {
                    0.0.into()
                } else {
                    (over as f64 / asked as f64).into()
                },
            );
            o.insert("wait_p50_s".into(), pct(0.5).into());
            o.insert("wait_p90_s".into(), pct(0.9).into());
            o.insert(
                "wait_max_s".into(),
                sorted.last().copied().unwrap_or(0.0).into(),
            );
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_counts_waits_over_100_ms_and_sums_them() {
        let mut s = Stats {
            decisions: 4,
            ..Stats::default()
        };
        for w in [0.05, 0.2, 1.0, 0.0] {
            s.wait(w);
        }
        let j = s.summary();
        assert_eq!(j["waits_over_100ms"], 2);
        assert!((j["vlm_wait_s"].as_f64().unwrap() - 1.25).abs() < 1e-9);
        assert_eq!(j["wait_max_s"], 1.0);
        assert_eq!(j["waits_over_100ms_share"], 0.5);
        assert_eq!(j["decisions"], 4);
    }

    #[test]
    fn the_wait_share_leaves_out_the_opening_sweep() {
        let mut s = Stats {
            decisions: 6,
            sweep_turns: 4,
            ..Stats::default()
        };
        s.wait(0.5);
        let j = s.summary();
        assert_eq!(j["policy_decisions"], 2);
        assert_eq!(j["waits_over_100ms_share"], 0.5);
        let only_sweep = Stats {
            decisions: 4,
            sweep_turns: 4,
            ..Stats::default()
        };
        assert_eq!(only_sweep.summary()["waits_over_100ms_share"], 0.0);
    }
}
