//! IntentNav (§5.2): the VLM chooses one candidate id from the whole set (frontiers and target
//! hypotheses, each with its birth view and eq. 5.4 geometry). The ranker re-asks at the 0.5 m /
//! 5 s trigger while the robot keeps driving; an unusable answer falls back to the nearest
//! frontier by path distance. The first choice is asked ahead, during the opening sweep's last
//! turn (§B.4 prefetching), so the sweep's end does not wait for the VLM.

use ipc_types::{candidate_kind, vlm_flag, vlm_kind, waypoint_kind};

use super::{Choice, NearestFrontier, Plan, Policy, Query, Source, World};
use crate::candidates::Candidate;

/// A candidate choice asked ahead; the prefetcher holds its answer until the commit.
#[derive(Debug, Clone, PartialEq)]
struct Held {
    query: Query,
    /// The answer, once the prefetcher reported it held (`None` inside: unusable).
    answer: Option<Option<i32>>,
    committed: bool,
}

/// Drive to the chosen candidate: approach a target hypothesis, explore a frontier.
fn go_to(c: &Candidate, source: Source) -> Plan {
    if c.kind == candidate_kind::TARGET {
        Plan::Go(Choice {
            kind: waypoint_kind::APPROACH_TARGET,
            ..Choice::explore(c, source, "VLM chose the target candidate")
        })
    } else {
        Plan::Go(Choice::explore(c, source, "VLM chose the candidate"))
    }
}

/// IntentNav candidate selection.
#[derive(Debug, Clone)]
pub struct IntentNav {
    fallback: NearestFrontier,
    held: Option<Held>,
}

impl IntentNav {
    pub fn new(hysteresis_m: f32) -> Self {
        Self {
            fallback: NearestFrontier::new(hysteresis_m),
            held: None,
        }
    }

    fn ask(&self, w: &World, flags: u32) -> Query {
        Query {
            request_id: w.new_request_id(),
            kind: vlm_kind::SELECT_CANDIDATE,
            flags,
            subject_id: 0,
            candidates: w.candidates.to_vec(),
        }
    }

    fn fallback(&self, w: &World) -> Plan {
        self.fallback
            .choose(w, Source::Fallback)
            .map_or(Plan::Hold, Plan::Go)
    }

    /// What the VLM's `choice` among `q`'s candidates means now.
    fn decide(&self, w: &World, q: &Query, choice: Option<i32>, source: Source) -> Plan {
        let chosen = choice
            .and_then(|k| u32::try_from(k).ok())
            .and_then(|k| q.candidates.iter().find(|c| c.id == k));
        match chosen {
            Some(c) => go_to(c, source),
            None => self.fallback(w),
        }
    }

    /// The prefetched answer, if the candidate it names is still on offer (at its position
    /// now); else a fresh question.
    fn use_held(&self, w: &World, q: &Query, choice: Option<i32>) -> Plan {
        let now = |c: &Candidate| {
            w.candidates
                .iter()
                .find(|n| n.kind == c.kind && n.ref_id == c.ref_id)
                .copied()
        };
        let still = choice
            .and_then(|k| u32::try_from(k).ok())
            .and_then(|k| q.candidates.iter().find(|c| c.id == k))
            .and_then(now);
        match still {
            Some(c) => go_to(&c, Source::Prefetch),
            None => self.plan_fresh(w),
        }
    }

    fn plan_fresh(&self, w: &World) -> Plan {
        if w.candidates.is_empty() {
            return Plan::Hold;
        }
        Plan::Ask {
            query: self.ask(w, 0),
            fallback: self.fallback.choose(w, Source::Fallback),
        }
    }
}

impl Policy for IntentNav {
    fn name(&self) -> &'static str {
        "intentnav"
    }

    fn plan(&mut self, w: &World) -> Plan {
        if let Some(mut h) = self.held.take() {
            let commit = Query {
                flags: vlm_flag::COMMIT,
                candidates: Vec::new(),
                ..h.query.clone()
            };
            if h.committed {
                // Committed and still unanswered, yet a decision is due: ask afresh.
                let discard = Query {
                    flags: vlm_flag::DISCARD,
                    ..commit
                };
                return Plan::Control {
                    query: discard,
                    then: Box::new(self.plan_fresh(w)),
                };
            }
            let then = match h.answer {
                Some(choice) => self.use_held(w, &h.query, choice),
                None => {
                    // The prefetcher publishes the answer on the commit as soon as it has it;
                    // the ranker falls back after `max_idle_wait_ms`.
                    h.committed = true;
                    self.held = Some(h);
                    Plan::Keep
                }
            };
            return Plan::Control {
                query: commit,
                then: Box::new(then),
            };
        }
        self.plan_fresh(w)
    }

    fn on_answer(&mut self, w: &World, q: &Query, choice: Option<i32>) -> Plan {
        if let Some(h) = self.held.as_mut()
            && h.query.request_id == q.request_id
        {
            if !h.committed {
                h.answer = Some(choice);
                return Plan::Keep;
            }
            self.held = None;
            // Committed and answered (or given up by the ranker: no choice).
            return match choice {
                Some(_) => self.use_held(w, q, choice),
                None => self.fallback(w),
            };
        }
        self.decide(w, q, choice, Source::Vlm)
    }

    fn ahead(&mut self, w: &World) -> Option<Plan> {
        // At the opening sweep's last turn: the first choice, over the candidates the sweep has
        // shown so far, answered by the time the turn ends.
        if w.candidates.is_empty() || self.held.is_some() {
            return None;
        }
        let query = self.ask(w, vlm_flag::PREFETCH);
        self.held = Some(Held {
            query: query.clone(),
            answer: None,
            committed: false,
        });
        Some(Plan::Ask {
            query,
            fallback: self.fallback.choose(w, Source::Fallback),
        })
    }

    fn reset(&mut self) {
        self.held = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::testing::*;
    use crate::scene::SceneView;
    use std::cell::Cell;

    /// Frontier 11 at 1 m, frontier 12 at 5 m.
    fn near_and_far() -> [Candidate; 2] {
        [
            frontier(0, 11, 1.0, 0.0, 1.0),
            frontier(1, 12, 5.0, 0.0, 5.0),
        ]
    }

    fn asked(p: Plan) -> (Query, Option<Choice>) {
        match p {
            Plan::Ask { query, fallback } => (query, fallback),
            other => panic!("expected Ask, got {other:?}"),
        }
    }

    #[test]
    fn the_vlm_choice_is_taken_when_it_names_an_offered_id() {
        let cands = near_and_far();
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let w = world(&cands, &scene, &ids);
        let mut p = IntentNav::new(1.0);
        let (q, fb) = asked(p.plan(&w));
        assert_eq!(q.kind, vlm_kind::SELECT_CANDIDATE);
        assert_eq!(q.candidates.len(), 2);
        assert_eq!(q.request_id, 1);
        assert_eq!(fb.unwrap().ref_id, 11, "fallback is the nearest");
        let c = p.on_answer(&w, &q, Some(1));
        assert_eq!(go(&c).ref_id, 12);
        assert_eq!(go(&c).source, Source::Vlm);
    }

    #[test]
    fn an_unusable_answer_falls_back_to_the_nearest_frontier() {
        let cands = near_and_far();
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let w = world(&cands, &scene, &ids);
        let mut p = IntentNav::new(1.0);
        let (q, _) = asked(p.plan(&w));
        for bad in [None, Some(-1), Some(2), Some(31), Some(i32::MAX)] {
            let c = p.on_answer(&w, &q, bad);
            assert_eq!(go(&c).ref_id, 11, "{bad:?}");
            assert_eq!(go(&c).source, Source::Fallback);
        }
        assert_eq!(p.plan(&world(&[], &scene, &ids)), Plan::Hold);
    }

    #[test]
    fn choosing_a_target_candidate_approaches_it() {
        let mut t = frontier(0, 42, 2.0, 2.0, 3.0);
        t.kind = candidate_kind::TARGET;
        let cands = [t, frontier(1, 12, 5.0, 0.0, 5.0)];
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let w = world(&cands, &scene, &ids);
        let mut p = IntentNav::new(1.0);
        let (q, _) = asked(p.plan(&w));
        let c = p.on_answer(&w, &q, Some(0));
        assert_eq!(
            (go(&c).kind, go(&c).ref_id),
            (waypoint_kind::APPROACH_TARGET, 42)
        );
    }

    fn control(p: Plan) -> (Query, Plan) {
        match p {
            Plan::Control { query, then } => (query, *then),
            other => panic!("expected Control, got {other:?}"),
        }
    }

    #[test]
    fn the_first_choice_asked_ahead_is_committed_and_driven_when_due() {
        let cands = near_and_far();
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let w = world(&cands, &scene, &ids);
        let mut p = IntentNav::new(1.0);
        let (q, fb) = asked(p.ahead(&w).expect("asked ahead"));
        assert_eq!(
            (q.kind, q.flags),
            (vlm_kind::SELECT_CANDIDATE, vlm_flag::PREFETCH)
        );
        assert_eq!(fb.map(|c| c.ref_id), Some(11), "kept for a late answer");
        assert!(p.ahead(&w).is_none(), "one in hand is enough");
        // The prefetcher reports it holds the answer: nothing is driven yet.
        assert_eq!(p.on_answer(&w, &q, Some(1)), Plan::Keep);
        // The sweep ends and a decision is due: commit, and drive the held choice.
        let (commit, then) = control(p.plan(&w));
        assert_eq!(
            (commit.request_id, commit.flags),
            (q.request_id, vlm_flag::COMMIT)
        );
        assert_eq!((go(&then).ref_id, go(&then).source), (12, Source::Prefetch));
        // The next decision asks afresh.
        let (next, _) = asked(p.plan(&w));
        assert_eq!((next.flags, next.request_id), (0, q.request_id + 1));
    }

    #[test]
    fn a_committed_choice_not_yet_answered_is_waited_for_and_a_vanished_one_asked_again() {
        let cands = near_and_far();
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let w = world(&cands, &scene, &ids);
        let mut p = IntentNav::new(1.0);
        let (q, _) = asked(p.ahead(&w).unwrap());
        let (commit, then) = control(p.plan(&w));
        assert_eq!(commit.flags, vlm_flag::COMMIT);
        assert_eq!(then, Plan::Keep, "waits for the answer the commit releases");
        let c = p.on_answer(&w, &q, Some(0));
        assert_eq!((go(&c).ref_id, go(&c).source), (11, Source::Prefetch));
        // Asked again; committed; then given up by the ranker: the nearest frontier.
        let (q, _) = asked(p.ahead(&w).unwrap());
        let _ = control(p.plan(&w));
        let c = p.on_answer(&w, &q, None);
        assert_eq!((go(&c).ref_id, go(&c).source), (11, Source::Fallback));
        // A held choice whose frontier was seen away during the turn: a fresh question.
        let (q, _) = asked(p.ahead(&w).unwrap());
        assert_eq!(p.on_answer(&w, &q, Some(1)), Plan::Keep);
        let now = [frontier(0, 11, 1.0, 0.0, 1.0)];
        let (_, then) = control(p.plan(&world(&now, &scene, &ids)));
        let (fresh, _) = asked(then);
        assert_eq!((fresh.flags, fresh.candidates.len()), (0, 1));
    }
}
