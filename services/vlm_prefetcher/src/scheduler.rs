//! Scheduling of queries (SysNav §B.4): at most one query of a kind in flight (a second gets
//! `BUSY`), deadlines (a `TIMEOUT` answer is published at the deadline while the worker finishes),
//! stale answers (the scene graph moved on by more than `max_revision_lag` revisions), and
//! prefetching: an answer to a `PREFETCH` request is held until the requester sends `COMMIT`
//! (published at once, or as soon as it arrives) or `DISCARD` (dropped); a newer query of the same
//! kind supersedes a held answer, and held answers expire after `hold_ttl_ms`.
//!
//! Pure: it takes requests, worker results and clock ticks, and says what to dispatch and publish.

use ipc_types::answer_status;
use serde::{Deserialize, Serialize};

use crate::query::{Kind, Request};

/// An answer ready to publish (the fields of `VlmAnswer`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Answer {
    pub request_id: u64,
    /// The request's wire kind.
    pub kind: u32,
    pub status: u32,
    pub choice: i32,
    pub pixel: (i32, i32),
    pub prefetched: bool,
    pub latency_ms: f32,
    pub confidence: f32,
    pub prompt_tokens: u32,
    pub completion_tokens: u32,
    pub backend: String,
    pub reason: String,
}

impl Answer {
    /// A non-OK answer with `status` and `reason`.
    pub fn failed(request_id: u64, kind: u32, status: u32, reason: impl Into<String>) -> Self {
        Self {
            request_id,
            kind,
            status,
            choice: -1,
            pixel: (-1, -1),
            reason: reason.into(),
            ..Self::default()
        }
    }
}

/// Scheduling settings (`[settings.scheduling]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SchedulerConfig {
    /// Deadline of a request that gives none (`deadline_ms = 0`).
    pub default_deadline_ms: u32,
    /// Deadline of a prefetch that gives none; a prefetch past it holds a `TIMEOUT` answer.
    pub prefetch_deadline_ms: u32,
    /// An answer computed on a graph more than this many revisions old is `STALE`. The graph
    /// counts every change (each integrated detection frame: ≈ 8.4 revisions per second of
    /// episode time in the simulated homes), so this is a horizon of about 18 s; at 50 (6 s) a
    /// NEXT_ROOM prefetch asked before the room's last viewpoint was often refused at its commit. What the answer
    /// depends on is the requester's to check (SysNav asks again when the rooms on offer change).
    pub max_revision_lag: u64,
    /// A held prefetch answer nobody commits is dropped after this long.
    pub hold_ttl_ms: u64,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self {
            default_deadline_ms: 5_000,
            prefetch_deadline_ms: 15_000,
            max_revision_lag: 150,
            hold_ttl_ms: 60_000,
        }
    }
}

/// What the service must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Build the query and hand it to the kind's worker.
    Dispatch(Box<Request>),
    /// Publish on `vlm/answer`.
    Publish(Answer),
}

/// Counts of scheduling outcomes (part of the `vlm.json` summary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Counters {
    pub requests: u64,
    pub unknown_kind: u64,
    pub busy: u64,
    pub stale: u64,
    pub timeouts: u64,
    /// Worker results that arrived after their deadline's `TIMEOUT` (dropped).
    pub late_results: u64,
    pub prefetch_requests: u64,
    pub prefetch_held: u64,
    /// Commits answered from a held or in-flight prefetch.
    pub prefetch_hits: u64,
    pub prefetch_discards: u64,
    pub prefetch_expired: u64,
    pub prefetch_superseded: u64,
    /// Commits for which nothing was held.
    pub commit_misses: u64,
}

#[derive(Debug, Clone)]
struct InFlight {
    request_id: u64,
    received_ns: u64,
    deadline_ns: u64,
    graph_revision: u64,
    prefetch: bool,
    committed_ns: Option<u64>,
    discarded: bool,
    timed_out: bool,
}

#[derive(Debug, Clone)]
struct Held {
    kind: Kind,
    answer: Answer,
    held_ns: u64,
    graph_revision: u64,
}

/// The scheduler state.
#[derive(Debug)]
pub struct Scheduler {
    cfg: SchedulerConfig,
    inflight: [Option<InFlight>; 5],
    held: Vec<Held>,
    pub counters: Counters,
}

fn ms(ns: u64) -> f32 {
    ns as f32 / 1e6
}

impl Scheduler {
    pub fn new(cfg: SchedulerConfig) -> Self {
        Self {
            cfg,
            inflight: Default::default(),
            held: Vec::new(),
            counters: Counters::default(),
        }
    }

    /// True while a query of `kind` is with its worker.
    pub fn in_flight(&self, kind: Kind) -> bool {
        self.inflight[kind.index()].is_some()
    }

    /// Held prefetch answers.
    pub fn held(&self) -> usize {
        self.held.len()
    }

    fn deadline_ms(&self, r: &Request, prefetch: bool) -> u64 {
        match (r.deadline_ms, prefetch) {
            (0, true) => self.cfg.prefetch_deadline_ms as u64,
            (0, false) => self.cfg.default_deadline_ms as u64,
            (d, _) => d as u64,
        }
    }

    fn is_stale(&self, built_on: u64, revision_now: u64) -> bool {
        revision_now.saturating_sub(built_on) > self.cfg.max_revision_lag
    }

    /// A request arrived at `now_ns` while the scene graph is at `revision_now`.
    pub fn on_request(&mut self, r: &Request, now_ns: u64, revision_now: u64) -> Vec<Action> {
        self.counters.requests += 1;
        let Some(kind) = r.kind() else {
            self.counters.unknown_kind += 1;
            return vec![Action::Publish(Answer::failed(
                r.request_id,
                r.kind_wire,
                answer_status::INVALID,
                format!("unknown query kind {}", r.kind_wire),
            ))];
        };
        if r.is_commit() {
            return self.commit(kind, r, now_ns, revision_now);
        }
        if r.is_discard() {
            if let Some(i) = self
                .held
                .iter()
                .position(|h| h.answer.request_id == r.request_id)
            {
                self.held.remove(i);
                self.counters.prefetch_discards += 1;
            } else if let Some(f) = self.inflight[kind.index()]
                .as_mut()
                .filter(|f| f.request_id == r.request_id && f.prefetch && !f.discarded)
            {
                f.discarded = true;
                self.counters.prefetch_discards += 1;
            }
            return Vec::new();
        }
        if self.in_flight(kind) {
            self.counters.busy += 1;
            return vec![Action::Publish(Answer::failed(
                r.request_id,
                r.kind_wire,
                answer_status::BUSY,
                format!("a {} query is in flight", kind.name()),
            ))];
        }
        let mut actions = Vec::new();
        // A newer query of the kind supersedes a held answer nobody committed.
        let (old, keep): (Vec<Held>, Vec<Held>) = std::mem::take(&mut self.held)
            .into_iter()
            .partition(|h| h.kind == kind);
        self.held = keep;
        for h in old {
            self.counters.prefetch_superseded += 1;
            let mut a = Answer::failed(
                h.answer.request_id,
                h.answer.kind,
                answer_status::STALE,
                format!("superseded by request {}", r.request_id),
            );
            a.prefetched = true;
            actions.push(Action::Publish(a));
        }
        let prefetch = r.is_prefetch();
        if prefetch {
            self.counters.prefetch_requests += 1;
        }
        self.inflight[kind.index()] = Some(InFlight {
            request_id: r.request_id,
            received_ns: now_ns,
            deadline_ns: now_ns.saturating_add(self.deadline_ms(r, prefetch) * 1_000_000),
            graph_revision: if r.graph_revision != 0 {
                r.graph_revision
            } else {
                revision_now
            },
            prefetch,
            committed_ns: None,
            discarded: false,
            timed_out: false,
        });
        actions.push(Action::Dispatch(Box::new(r.clone())));
        actions
    }

    fn commit(&mut self, kind: Kind, r: &Request, now_ns: u64, revision_now: u64) -> Vec<Action> {
        if let Some(i) = self
            .held
            .iter()
            .position(|h| h.answer.request_id == r.request_id)
        {
            let h = self.held.remove(i);
            self.counters.prefetch_hits += 1;
            let mut a = h.answer;
            if a.status == answer_status::OK && self.is_stale(h.graph_revision, revision_now) {
                self.counters.stale += 1;
                a = Answer::failed(
                    a.request_id,
                    a.kind,
                    answer_status::STALE,
                    "the scene graph moved on since the prefetch",
                );
            }
            a.prefetched = true;
            a.latency_ms = 0.0;
            return vec![Action::Publish(a)];
        }
        let deadline_ms = self.deadline_ms(r, false);
        if let Some(f) = self.inflight[kind.index()]
            .as_mut()
            .filter(|f| f.request_id == r.request_id && f.prefetch && !f.discarded)
        {
            f.committed_ns = Some(now_ns);
            f.deadline_ns = f
                .deadline_ns
                .min(now_ns.saturating_add(deadline_ms * 1_000_000));
            self.counters.prefetch_hits += 1;
            return Vec::new();
        }
        self.counters.commit_misses += 1;
        let mut a = Answer::failed(
            r.request_id,
            r.kind_wire,
            answer_status::STALE,
            "no prefetched answer is held for this request",
        );
        a.prefetched = true;
        vec![Action::Publish(a)]
    }

    /// The worker of `answer.kind` finished at `now_ns`.
    pub fn on_result(
        &mut self,
        kind: Kind,
        mut answer: Answer,
        now_ns: u64,
        revision_now: u64,
    ) -> Vec<Action> {
        let slot = &mut self.inflight[kind.index()];
        let Some(f) = slot.take_if(|f| f.request_id == answer.request_id) else {
            self.counters.late_results += 1;
            return Vec::new();
        };
        if f.discarded {
            return Vec::new();
        }
        if f.timed_out {
            // The TIMEOUT was published (or held, for an uncommitted prefetch).
            self.counters.late_results += 1;
            return Vec::new();
        }
        if answer.status == answer_status::OK && self.is_stale(f.graph_revision, revision_now) {
            self.counters.stale += 1;
            let backend = std::mem::take(&mut answer.backend);
            answer = Answer {
                backend,
                prompt_tokens: answer.prompt_tokens,
                completion_tokens: answer.completion_tokens,
                ..Answer::failed(
                    answer.request_id,
                    answer.kind,
                    answer_status::STALE,
                    format!(
                        "built on graph revision {}, now {revision_now}",
                        f.graph_revision
                    ),
                )
            };
        }
        answer.prefetched = f.prefetch;
        if f.prefetch && f.committed_ns.is_none() {
            self.counters.prefetch_held += 1;
            self.held.push(Held {
                kind,
                answer,
                held_ns: now_ns,
                graph_revision: f.graph_revision,
            });
            return Vec::new();
        }
        answer.latency_ms = ms(now_ns.saturating_sub(f.committed_ns.unwrap_or(f.received_ns)));
        vec![Action::Publish(answer)]
    }

    /// Deadlines and hold expiry at `now_ns`.
    pub fn on_tick(&mut self, now_ns: u64) -> Vec<Action> {
        let mut actions = Vec::new();
        for kind in Kind::ALL {
            let Some(f) = self.inflight[kind.index()].as_mut() else {
                continue;
            };
            if f.timed_out || f.discarded || now_ns < f.deadline_ns {
                continue;
            }
            f.timed_out = true;
            self.counters.timeouts += 1;
            let since = f.committed_ns.unwrap_or(f.received_ns);
            let mut a = Answer::failed(
                f.request_id,
                kind.wire(),
                answer_status::TIMEOUT,
                format!(
                    "no answer within {:.0} ms",
                    ms(f.deadline_ns.saturating_sub(since))
                ),
            );
            a.prefetched = f.prefetch;
            a.latency_ms = ms(now_ns.saturating_sub(since));
            if f.prefetch && f.committed_ns.is_none() {
                let graph_revision = f.graph_revision;
                self.held.push(Held {
                    kind,
                    answer: a,
                    held_ns: now_ns,
                    graph_revision,
                });
            } else {
                actions.push(Action::Publish(a));
            }
        }
        let ttl_ns = self.cfg.hold_ttl_ms.saturating_mul(1_000_000);
        let before = self.held.len();
        self.held
            .retain(|h| now_ns.saturating_sub(h.held_ns) < ttl_ns);
        self.counters.prefetch_expired += (before - self.held.len()) as u64;
        actions
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{vlm_flag, vlm_kind};

    const MS: u64 = 1_000_000;

    fn req(id: u64, kind: u32, flags: u32) -> Request {
        Request {
            request_id: id,
            kind_wire: kind,
            flags,
            graph_revision: 10,
            ..Request::default()
        }
    }

    fn ok(id: u64, kind: u32) -> Answer {
        Answer {
            request_id: id,
            kind,
            status: answer_status::OK,
            choice: 2,
            backend: "prior".into(),
            ..Answer::default()
        }
    }

    fn published(actions: &[Action]) -> Vec<Answer> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Publish(a) => Some(a.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_query_is_dispatched_and_its_answer_published_with_its_latency() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        let a = s.on_request(&req(1, vlm_kind::NEXT_ROOM, 0), 100 * MS, 10);
        assert!(matches!(&a[..], [Action::Dispatch(r)] if r.request_id == 1));
        assert!(s.in_flight(Kind::NextRoom));
        let p = published(&s.on_result(Kind::NextRoom, ok(1, vlm_kind::NEXT_ROOM), 350 * MS, 11));
        assert_eq!(p.len(), 1);
        assert_eq!(
            (p[0].status, p[0].choice, p[0].prefetched),
            (answer_status::OK, 2, false)
        );
        assert!((p[0].latency_ms - 250.0).abs() < 1e-3);
        assert!(!s.in_flight(Kind::NextRoom));
    }

    #[test]
    fn a_second_query_of_a_kind_in_flight_is_busy_but_other_kinds_run() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        s.on_request(&req(1, vlm_kind::NEXT_ROOM, 0), 0, 10);
        let p = published(&s.on_request(&req(2, vlm_kind::NEXT_ROOM, 0), MS, 10));
        assert_eq!(
            (p[0].request_id, p[0].status, p[0].choice),
            (2, answer_status::BUSY, -1)
        );
        assert!(matches!(
            &s.on_request(&req(3, vlm_kind::SELECT_CANDIDATE, 0), MS, 10)[..],
            [Action::Dispatch(_)]
        ));
        assert_eq!(s.counters.busy, 1);
    }

    #[test]
    fn the_deadline_publishes_a_timeout_and_the_late_result_is_dropped() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        let mut r = req(1, vlm_kind::SELECT_CANDIDATE, 0);
        r.deadline_ms = 300;
        s.on_request(&r, 0, 10);
        assert!(s.on_tick(299 * MS).is_empty());
        let p = published(&s.on_tick(300 * MS));
        assert_eq!((p[0].status, p[0].request_id), (answer_status::TIMEOUT, 1));
        assert!(s.on_tick(400 * MS).is_empty(), "published once");
        assert!(
            s.in_flight(Kind::SelectCandidate),
            "the worker is still busy"
        );
        assert_eq!(
            published(&s.on_request(&req(2, vlm_kind::SELECT_CANDIDATE, 0), 500 * MS, 10))[0]
                .status,
            answer_status::BUSY
        );
        assert!(
            s.on_result(
                Kind::SelectCandidate,
                ok(1, vlm_kind::SELECT_CANDIDATE),
                900 * MS,
                10
            )
            .is_empty()
        );
        assert_eq!((s.counters.timeouts, s.counters.late_results), (1, 1));
        assert!(!s.in_flight(Kind::SelectCandidate));
    }

    #[test]
    fn an_answer_built_on_a_graph_that_moved_far_is_stale() {
        let mut s = Scheduler::new(SchedulerConfig {
            max_revision_lag: 5,
            ..SchedulerConfig::default()
        });
        s.on_request(&req(1, vlm_kind::NEXT_ROOM, 0), 0, 10);
        let p = published(&s.on_result(Kind::NextRoom, ok(1, vlm_kind::NEXT_ROOM), MS, 16));
        assert_eq!((p[0].status, p[0].choice), (answer_status::STALE, -1));
        s.on_request(&req(2, vlm_kind::NEXT_ROOM, 0), 0, 10);
        let p = published(&s.on_result(Kind::NextRoom, ok(2, vlm_kind::NEXT_ROOM), MS, 15));
        assert_eq!(p[0].status, answer_status::OK);
    }

    #[test]
    fn a_prefetch_answer_is_held_until_commit_and_then_served_at_once() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        s.on_request(&req(1, vlm_kind::NEXT_ROOM, vlm_flag::PREFETCH), 0, 10);
        assert!(
            s.on_result(Kind::NextRoom, ok(1, vlm_kind::NEXT_ROOM), 900 * MS, 10)
                .is_empty()
        );
        assert_eq!(s.held(), 1);
        let p = published(&s.on_request(
            &req(1, vlm_kind::NEXT_ROOM, vlm_flag::COMMIT),
            2000 * MS,
            12,
        ));
        assert_eq!(
            (p[0].status, p[0].prefetched, p[0].latency_ms),
            (answer_status::OK, true, 0.0)
        );
        assert_eq!(
            (s.counters.prefetch_held, s.counters.prefetch_hits, s.held()),
            (1, 1, 0)
        );
    }

    #[test]
    fn a_commit_before_the_answer_publishes_it_on_arrival_timed_from_the_commit() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        s.on_request(&req(1, vlm_kind::NEXT_ROOM, vlm_flag::PREFETCH), 0, 10);
        assert!(
            s.on_request(&req(1, vlm_kind::NEXT_ROOM, vlm_flag::COMMIT), 800 * MS, 10)
                .is_empty()
        );
        let p = published(&s.on_result(Kind::NextRoom, ok(1, vlm_kind::NEXT_ROOM), 1000 * MS, 10));
        assert_eq!((p[0].status, p[0].prefetched), (answer_status::OK, true));
        assert!(
            (p[0].latency_ms - 200.0).abs() < 1e-3,
            "waited 200 ms after the commit"
        );
    }

    #[test]
    fn discarded_superseded_expired_and_missing_prefetches_are_counted() {
        let mut s = Scheduler::new(SchedulerConfig {
            hold_ttl_ms: 1000,
            ..SchedulerConfig::default()
        });
        let pf = |id| req(id, vlm_kind::NEXT_ROOM, vlm_flag::PREFETCH);
        // Discarded while held.
        s.on_request(&pf(1), 0, 10);
        s.on_result(Kind::NextRoom, ok(1, vlm_kind::NEXT_ROOM), MS, 10);
        assert!(
            s.on_request(&req(1, vlm_kind::NEXT_ROOM, vlm_flag::DISCARD), 2 * MS, 10)
                .is_empty()
        );
        // Discarded while in flight: the result is dropped.
        s.on_request(&pf(2), 3 * MS, 10);
        s.on_request(&req(2, vlm_kind::NEXT_ROOM, vlm_flag::DISCARD), 4 * MS, 10);
        assert!(
            s.on_result(Kind::NextRoom, ok(2, vlm_kind::NEXT_ROOM), 5 * MS, 10)
                .is_empty()
        );
        assert_eq!((s.counters.prefetch_discards, s.held()), (2, 0));
        // Superseded by a newer query of the kind: the requester hears STALE for the old one.
        s.on_request(&pf(3), 6 * MS, 10);
        s.on_result(Kind::NextRoom, ok(3, vlm_kind::NEXT_ROOM), 7 * MS, 10);
        let p = published(&s.on_request(&req(4, vlm_kind::NEXT_ROOM, 0), 8 * MS, 10));
        assert_eq!((p[0].request_id, p[0].status), (3, answer_status::STALE));
        s.on_result(Kind::NextRoom, ok(4, vlm_kind::NEXT_ROOM), 9 * MS, 10);
        // Expired.
        s.on_request(&pf(5), 10 * MS, 10);
        s.on_result(Kind::NextRoom, ok(5, vlm_kind::NEXT_ROOM), 11 * MS, 10);
        s.on_tick(2000 * MS);
        assert_eq!((s.counters.prefetch_expired, s.held()), (1, 0));
        // A commit for nothing.
        let p = published(&s.on_request(
            &req(5, vlm_kind::NEXT_ROOM, vlm_flag::COMMIT),
            2001 * MS,
            10,
        ));
        assert_eq!(
            (p[0].status, s.counters.commit_misses),
            (answer_status::STALE, 1)
        );
        assert_eq!(s.counters.prefetch_superseded, 1);
    }

    #[test]
    fn a_prefetch_past_its_deadline_holds_a_timeout_for_its_commit() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        let mut r = req(1, vlm_kind::NEXT_ROOM, vlm_flag::PREFETCH);
        r.deadline_ms = 100;
        s.on_request(&r, 0, 10);
        assert!(
            s.on_tick(200 * MS).is_empty(),
            "nobody waits for a prefetch"
        );
        let p =
            published(&s.on_request(&req(1, vlm_kind::NEXT_ROOM, vlm_flag::COMMIT), 300 * MS, 10));
        assert_eq!(p[0].status, answer_status::TIMEOUT);
    }

    #[test]
    fn an_unknown_kind_is_invalid() {
        let mut s = Scheduler::new(SchedulerConfig::default());
        let p = published(&s.on_request(&req(1, 77, 0), 0, 0));
        assert_eq!((p[0].status, p[0].kind), (answer_status::INVALID, 77));
        assert_eq!(s.counters.unknown_kind, 1);
    }
}
