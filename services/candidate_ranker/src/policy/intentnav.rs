//! IntentNav (§5.2): the VLM chooses one candidate id from the whole set (frontiers and target
//! hypotheses, each with its birth view and eq. 5.4 geometry). The ranker re-asks at the 0.5 m /
//! 5 s trigger while the robot keeps driving; an unusable answer falls back to the nearest
//! frontier by path distance.

use ipc_types::{candidate_kind, vlm_kind, waypoint_kind};

use super::{Choice, NearestFrontier, Plan, Policy, Query, Source, World};

/// IntentNav candidate selection.
#[derive(Debug, Clone)]
pub struct IntentNav {
    fallback: NearestFrontier,
}

impl IntentNav {
    pub fn new(hysteresis_m: f32) -> Self {
        Self {
            fallback: NearestFrontier::new(hysteresis_m),
        }
    }
}

impl Policy for IntentNav {
    fn name(&self) -> &'static str {
        "intentnav"
    }

    fn plan(&mut self, w: &World) -> Plan {
        if w.candidates.is_empty() {
            return Plan::Hold;
        }
        Plan::Ask {
            query: Query {
                request_id: w.new_request_id(),
                kind: vlm_kind::SELECT_CANDIDATE,
                flags: 0,
                subject_id: 0,
                candidates: w.candidates.to_vec(),
            },
            fallback: self.fallback.choose(w, Source::Fallback),
        }
    }

    fn on_answer(&mut self, w: &World, q: &Query, choice: Option<i32>) -> Plan {
        let chosen = choice
            .and_then(|k| u32::try_from(k).ok())
            .and_then(|k| q.candidates.iter().find(|c| c.id == k));
        match chosen {
            Some(c) if c.kind == candidate_kind::TARGET => Plan::Go(Choice {
                kind: waypoint_kind::APPROACH_TARGET,
                ..Choice::explore(c, Source::Vlm, "VLM chose the target candidate")
            }),
            Some(c) => Plan::Go(Choice::explore(c, Source::Vlm, "VLM chose the candidate")),
            None => self
                .fallback
                .choose(w, Source::Fallback)
                .map_or(Plan::Hold, Plan::Go),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::testing::*;
    use crate::scene::SceneView;
    use std::cell::Cell;

    fn asked(p: Plan) -> (Query, Option<Choice>) {
        match p {
            Plan::Ask { query, fallback } => (query, fallback),
            other => panic!("expected Ask, got {other:?}"),
        }
    }

    #[test]
    fn the_vlm_choice_is_taken_when_it_names_an_offered_id() {
        let cands = [
            frontier(0, 11, 1.0, 0.0, 1.0),
            frontier(1, 12, 5.0, 0.0, 5.0),
        ];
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
        let cands = [
            frontier(0, 11, 1.0, 0.0, 1.0),
            frontier(1, 12, 5.0, 0.0, 5.0),
        ];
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
}
