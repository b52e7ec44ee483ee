//! SysNav mid-level navigation (§4.2.2, §B.4): rooms are the decision unit. Inside a room the
//! robot follows a geometric coverage tour ([`crate::coverage`]); when a new room is discovered
//! while the current one is being explored the VLM decides whether to switch (EARLY_STOP); when the
//! room is finished it chooses the next room (NEXT_ROOM), prefetched once the room is nearly done
//! and committed when it is (or discarded when the rooms changed meanwhile). Without rooms in the
//! graph, or without VLM answers, it explores geometrically.

use std::collections::HashSet;

use ipc_types::{scene_flag, vlm_flag, vlm_kind, waypoint_kind};

use crate::coverage::{self, CoverageParams, Region};
use crate::policy::random::SplitMix64;

use super::rooms::{nearest_option, room_goal, room_options};
use super::{Choice, NearestFrontier, Plan, Policy, Query, Source, World};

/// A NEXT_ROOM query asked ahead of need.
#[derive(Debug, Clone, PartialEq)]
struct Prefetch {
    request_id: u64,
    /// Ids of the rooms offered; a change means the answer is stale.
    rooms: Vec<u32>,
    answer: Option<Option<i32>>,
    committed: bool,
    query: Query,
}

impl Prefetch {
    /// The COMMIT or DISCARD of this prefetch: its query, flagged, without the options.
    fn control(&self, flags: u32) -> Query {
        Query {
            flags,
            candidates: Vec::new(),
            ..self.query.clone()
        }
    }
}

/// SysNav.
#[derive(Debug, Clone)]
pub struct SysNav {
    params: CoverageParams,
    prefetch_below: usize,
    seed: u64,
    rng: SplitMix64,
    fallback: NearestFrontier,
    /// Room whose coverage tour is `tour`.
    room: Option<u32>,
    tour: Vec<(f32, f32)>,
    /// Room the robot is heading to.
    heading: Option<u32>,
    /// Rooms finished by the coverage tour (the graph may lag).
    done: Vec<u32>,
    known: HashSet<u32>,
    prefetch: Option<Prefetch>,
}

impl SysNav {
    pub fn new(
        params: CoverageParams,
        prefetch_below: usize,
        seed: u64,
        hysteresis_m: f32,
    ) -> Self {
        Self {
            params,
            prefetch_below,
            seed,
            rng: SplitMix64::new(seed),
            fallback: NearestFrontier::new(hysteresis_m),
            room: None,
            tour: Vec::new(),
            heading: None,
            done: Vec::new(),
            known: HashSet::new(),
            prefetch: None,
        }
    }

    fn current_room(w: &World) -> u32 {
        if w.scene.current_room != 0 {
            w.scene.current_room
        } else {
            w.scene.room_at(w.robot.x_m, w.robot.y_m)
        }
    }

    fn go_room(&self, w: &World, room: u32, source: Source) -> Plan {
        match w.scene.room(room).and_then(|r| room_goal(w, r)) {
            Some((g, _)) => Plan::Go(Choice {
                x_m: g.0,
                y_m: g.1,
                kind: waypoint_kind::EXPLORE,
                ref_id: room,
                source,
                why: "enter the chosen room",
            }),
            None => self.geometric(w, source),
        }
    }

    fn geometric(&self, w: &World, source: Source) -> Plan {
        self.fallback.choose(w, source).map_or(Plan::Hold, Plan::Go)
    }

    fn next_room_query(
        &self,
        w: &World,
        options: Vec<crate::candidates::Candidate>,
        flags: u32,
    ) -> Option<(Query, Option<Choice>)> {
        let fallback = nearest_option(&options).map(|c| Choice {
            kind: waypoint_kind::EXPLORE,
            ..Choice::explore(c, Source::Fallback, "nearest unexplored room")
        });
        if options.is_empty() {
            return None;
        }
        Some((
            Query {
                request_id: w.new_request_id(),
                kind: vlm_kind::NEXT_ROOM,
                flags,
                subject_id: 0,
                candidates: options,
            },
            fallback,
        ))
    }

    /// Keeps a NEXT_ROOM prefetch asked for the rooms that will be on offer once `focus` is done
    /// (§B.4: the query is answered while the robot still works, so the room's end costs no
    /// wait): asked when none is in hand, asked again (the old one discarded) when the rooms on
    /// offer changed. `plan` is what the robot drives meanwhile; it is returned unchanged when
    /// the prefetch in hand still fits or the robot has nothing to drive.
    fn with_prefetch(&mut self, w: &World, focus: u32, plan: Plan) -> Plan {
        let meanwhile = match &plan {
            Plan::Go(c) => Some(*c),
            Plan::Keep => None,
            _ => return plan,
        };
        if self.prefetch.as_ref().is_some_and(|p| p.committed) {
            return plan;
        }
        let mut after = self.done.clone();
        after.push(focus);
        let options = room_options(w, &after, |_, _, d| d);
        let rooms: Vec<u32> = options.iter().map(|c| c.ref_id).collect();
        if rooms.is_empty() || self.prefetch.as_ref().is_some_and(|p| p.rooms == rooms) {
            return plan;
        }
        let Some((query, _)) = self.next_room_query(w, options, vlm_flag::PREFETCH) else {
            return plan;
        };
        let stale = self.prefetch.replace(Prefetch {
            request_id: query.request_id,
            rooms,
            answer: None,
            committed: false,
            query: query.clone(),
        });
        let ask = Plan::Ask {
            query,
            fallback: meanwhile,
        };
        match stale {
            Some(old) => Plan::Control {
                query: old.control(vlm_flag::DISCARD),
                then: Box::new(ask),
            },
            None => ask,
        }
    }

    fn room_finished(&mut self, w: &World) -> Plan {
        if let Some(r) = self.room
            && !self.done.contains(&r)
        {
            self.done.push(r);
        }
        let rooms_now: Vec<u32> = room_options(w, &self.done, |_, _, d| d)
            .iter()
            .map(|c| c.ref_id)
            .collect();
        if let Some(mut pf) = self.prefetch.take() {
            if pf.rooms == rooms_now && !rooms_now.is_empty() {
                let ctrl = pf.control(vlm_flag::COMMIT);
                pf.committed = true;
                let then = match pf.answer {
                    Some(Some(room)) if rooms_now.contains(&(room as u32)) => {
                        self.heading = Some(room as u32);
                        Box::new(self.go_room(w, room as u32, Source::Prefetch))
                    }
                    Some(_) => Box::new(self.fallback_room(w)),
                    None => {
                        // The prefetcher publishes the answer it holds on the commit (at once
                        // when it is ready): wait for it rather than drive a guess for a few
                        // milliseconds; the ranker falls back after `max_idle_wait_ms`.
                        self.prefetch = Some(pf);
                        return Plan::Control {
                            query: ctrl,
                            then: Box::new(Plan::Keep),
                        };
                    }
                };
                return Plan::Control { query: ctrl, then };
            }
            let then = Box::new(self.ask_next_room(w));
            return Plan::Control {
                query: pf.control(vlm_flag::DISCARD),
                then,
            };
        }
        self.ask_next_room(w)
    }

    fn fallback_room(&self, w: &World) -> Plan {
        let options = room_options(w, &self.done, |_, _, d| d);
        match nearest_option(&options) {
            Some(c) => self.go_room(w, c.ref_id, Source::Fallback),
            None => self.geometric(w, Source::Fallback),
        }
    }

    fn ask_next_room(&self, w: &World) -> Plan {
        match self.next_room_query(w, room_options(w, &self.done, |_, _, d| d), 0) {
            Some((query, fallback)) => Plan::Ask { query, fallback },
            None => self.geometric(w, Source::Geometric),
        }
    }
}

impl Policy for SysNav {
    fn name(&self) -> &'static str {
        "sysnav"
    }

    fn plan(&mut self, w: &World) -> Plan {
        if w.scene.rooms.is_empty() {
            return self.geometric(w, Source::Geometric);
        }
        let here = Self::current_room(w);
        if let Some(h) = self.heading {
            if here != h {
                return if w.arrived {
                    self.go_room(w, h, Source::Geometric)
                } else {
                    Plan::Keep
                };
            }
            self.heading = None;
        }
        if here == 0 {
            return self.geometric(w, Source::Geometric);
        }
        let explored = w
            .scene
            .room(here)
            .is_some_and(|r| r.has(scene_flag::EXPLORED));
        if self.room != Some(here) {
            self.room = Some(here);
            self.tour.clear();
            if !explored && let (Some(room), Some(field)) = (w.scene.room(here), w.field) {
                let region = Region {
                    min: room.min,
                    max: room.max,
                };
                self.tour = coverage::plan(
                    field.grid(),
                    region,
                    (w.robot.x_m, w.robot.y_m),
                    &self.params,
                    &mut self.rng,
                );
            }
        }
        let (rx, ry) = (w.robot.x_m, w.robot.y_m);
        // Viewpoints reached, unreachable, or with nothing left to see on the current map are skipped.
        let params = self.params;
        let worth = |p: (f32, f32)| {
            w.field.is_none_or(|f| {
                (0..8).any(|k| {
                    let yaw = k as f32 * std::f32::consts::FRAC_PI_4;
                    coverage::visible_unknown(f.grid(), p, yaw, &params).len() as u32
                        >= params.min_gain_cells
                })
            })
        };
        while self.tour.first().is_some_and(|&p| {
            (p.0 - rx).hypot(p.1 - ry) < 0.5 || w.distance_to(p.0, p.1).is_none() || !worth(p)
        }) {
            self.tour.remove(0);
        }
        if explored || self.tour.is_empty() {
            return self.room_finished(w);
        }
        let next = self.tour[0];
        let go = Choice {
            x_m: next.0,
            y_m: next.1,
            kind: waypoint_kind::EXPLORE,
            ref_id: here,
            source: Source::Geometric,
            why: "in-room coverage viewpoint",
        };
        if self.tour.len() <= self.prefetch_below {
            return self.with_prefetch(w, here, Plan::Go(go));
        }
        Plan::Go(go)
    }

    fn on_answer(&mut self, w: &World, q: &Query, choice: Option<i32>) -> Plan {
        match q.kind {
            vlm_kind::NEXT_ROOM => {
                if let Some(pf) = self.prefetch.as_mut()
                    && pf.request_id == q.request_id
                {
                    if !pf.committed {
                        pf.answer = Some(choice);
                        return Plan::Keep;
                    }
                    self.prefetch = None;
                }
                let valid = choice.filter(|c| q.candidates.iter().any(|o| o.ref_id as i32 == *c));
                match valid {
                    Some(room) => {
                        self.heading = Some(room as u32);
                        let source = if q.flags & vlm_flag::PREFETCH != 0 {
                            Source::Prefetch
                        } else {
                            Source::Vlm
                        };
                        self.go_room(w, room as u32, source)
                    }
                    None => self.fallback_room(w),
                }
            }
            vlm_kind::EARLY_STOP => match choice {
                Some(1) => {
                    if let Some(r) = self.room {
                        self.done.push(r);
                    }
                    self.heading = Some(q.subject_id);
                    self.go_room(w, q.subject_id, Source::Vlm)
                }
                _ => Plan::Keep,
            },
            _ => Plan::Keep,
        }
    }

    fn on_scene(&mut self, w: &World) -> Option<Plan> {
        let new: Vec<u32> = w
            .scene
            .rooms
            .iter()
            .map(|r| r.id)
            .filter(|id| !self.known.contains(id))
            .collect();
        let first = self.known.is_empty();
        self.known.extend(new.iter().copied());
        let exploring = self.room.is_some() && !self.tour.is_empty() && self.heading.is_none();
        let here = Self::current_room(w);
        let candidate = new
            .into_iter()
            .find(|id| *id != here && !self.done.contains(id))?;
        if first || !exploring {
            return None;
        }
        let stay = self.tour.first().map(|p| Choice {
            x_m: p.0,
            y_m: p.1,
            kind: waypoint_kind::EXPLORE,
            ref_id: here,
            source: Source::Fallback,
            why: "stay in the room",
        });
        Some(Plan::Ask {
            query: Query {
                request_id: w.new_request_id(),
                kind: vlm_kind::EARLY_STOP,
                flags: 0,
                subject_id: candidate,
                candidates: Vec::new(),
            },
            fallback: stay,
        })
    }

    fn ahead(&mut self, w: &World) -> Option<Plan> {
        // At the opening sweep's last turn: the room after the one the robot stands in, so the
        // sweep's end (which often finds that room explored) needs no fresh query.
        let here = Self::current_room(w);
        if w.scene.rooms.is_empty() || here == 0 || self.heading.is_some() {
            return None;
        }
        match self.with_prefetch(w, here, Plan::Keep) {
            Plan::Keep => None,
            p => Some(p),
        }
    }

    fn reset(&mut self) {
        *self = Self::new(
            self.params,
            self.prefetch_below,
            self.seed,
            self.fallback.hysteresis_m,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;
    use crate::policy::rooms::tests::{field, rooms};
    use crate::policy::testing::{frontier, go};
    use std::cell::Cell;

    fn params() -> CoverageParams {
        CoverageParams {
            samples: 40,
            min_gain_cells: 40,
            range_m: 3.0,
            hfov_rad: 79f32.to_radians(),
            restarts: 5,
        }
    }

    fn world<'a>(
        cands: &'a [crate::candidates::Candidate],
        scene: &'a crate::scene::SceneView,
        f: &'a crate::grid::DistanceField,
        ids: &'a Cell<u64>,
    ) -> World<'a> {
        World {
            now_ns: 1,
            robot: Pose2 {
                x_m: 1.0,
                y_m: 1.0,
                yaw_rad: 0.0,
            },
            candidates: cands,
            field: Some(f),
            scene,
            elapsed_s: 10.0,
            budget_s: 0.0,
            arrived: true,
            current_ref: None,
            ids,
        }
    }

    /// The choice a plan drives now (a prefetch Ask drives its fallback).
    fn driven(p: &Plan) -> Choice {
        match p {
            Plan::Go(c) => *c,
            Plan::Ask {
                query,
                fallback: Some(c),
            } if query.flags & vlm_flag::PREFETCH != 0 => *c,
            other => panic!("expected a goal, got {other:?}"),
        }
    }

    #[test]
    fn the_room_is_covered_first_then_the_vlm_chooses_the_next_room() {
        // Room 1 = [0, 6]²; its top-right corner [4, 6]² is unknown.
        let unknown = |x: f32, y: f32| (4.0..6.0).contains(&x) && (4.0..6.0).contains(&y);
        let f = field((1.0, 1.0), unknown);
        let scene = rooms(1, &[(1, scene_flag::CURRENT), (2, 0)], &[]);
        let ids = Cell::new(0);
        let mut s = SysNav::new(params(), 0, 3, 1.0);
        let p = s.plan(&world(&[], &scene, &f, &ids));
        let c = driven(&p);
        assert_eq!((c.ref_id, c.source), (1, Source::Geometric));
        assert!(c.x_m < 6.0 && c.y_m < 6.0, "inside room 1: {c:?}");
        // The room is finished: NEXT_ROOM offers room 2.
        let done = rooms(
            1,
            &[(1, scene_flag::CURRENT | scene_flag::EXPLORED), (2, 0)],
            &[],
        );
        let w = world(&[], &done, &f, &ids);
        let (q, fb) = match s.plan(&w) {
            Plan::Ask { query, fallback } => (query, fallback),
            other => panic!("{other:?}"),
        };
        assert_eq!(q.kind, vlm_kind::NEXT_ROOM);
        assert_eq!(
            q.candidates.iter().map(|c| c.ref_id).collect::<Vec<_>>(),
            vec![2]
        );
        assert_eq!(fb.unwrap().ref_id, 2);
        let p = s.on_answer(&w, &q, Some(2));
        assert_eq!((go(&p).ref_id, go(&p).source), (2, Source::Vlm));
        assert!(go(&p).x_m >= 6.0, "room 2 is entered");
    }

    #[test]
    fn a_prefetched_room_is_committed_when_the_room_is_done_and_discarded_when_rooms_changed() {
        let unknown = |x: f32, y: f32| (4.5..6.0).contains(&x) && (4.5..6.0).contains(&y);
        let f = field((1.0, 1.0), unknown);
        let scene = rooms(1, &[(1, scene_flag::CURRENT), (2, 0)], &[]);
        let ids = Cell::new(0);
        let mut s = SysNav::new(params(), 5, 3, 1.0);
        let w = world(&[], &scene, &f, &ids);
        let (q, _) = match s.plan(&w) {
            Plan::Ask { query, fallback } => (query, fallback),
            other => panic!("few viewpoints left: prefetch expected, got {other:?}"),
        };
        assert_eq!(q.flags, vlm_flag::PREFETCH);
        assert_eq!(
            s.on_answer(&w, &q, Some(2)),
            Plan::Keep,
            "held until needed"
        );
        let done = rooms(
            1,
            &[(1, scene_flag::CURRENT | scene_flag::EXPLORED), (2, 0)],
            &[],
        );
        match s.plan(&world(&[], &done, &f, &ids)) {
            Plan::Control { query, then } => {
                assert_eq!(
                    (query.flags, query.request_id),
                    (vlm_flag::COMMIT, q.request_id)
                );
                assert_eq!((go(&then).ref_id, go(&then).source), (2, Source::Prefetch));
            }
            other => panic!("expected a commit, got {other:?}"),
        }

        let mut s = SysNav::new(params(), 5, 3, 1.0);
        let (q, _) = match s.plan(&w) {
            Plan::Ask { query, fallback } => (query, fallback),
            other => panic!("{other:?}"),
        };
        let _ = s.on_answer(&w, &q, Some(2));
        let grown = rooms(
            1,
            &[
                (1, scene_flag::CURRENT | scene_flag::EXPLORED),
                (2, 0),
                (3, 0),
            ],
            &[],
        );
        match s.plan(&world(&[], &grown, &f, &ids)) {
            Plan::Control { query, then } => {
                assert_eq!(
                    (query.flags, query.request_id),
                    (vlm_flag::DISCARD, q.request_id)
                );
                match *then {
                    Plan::Ask { query, .. } => {
                        assert_eq!(query.kind, vlm_kind::NEXT_ROOM);
                        assert_eq!(query.flags, 0);
                        assert_eq!(query.candidates.len(), 2);
                    }
                    other => panic!("{other:?}"),
                }
            }
            other => panic!("expected a discard, got {other:?}"),
        }
    }

    #[test]
    fn a_prefetch_is_asked_again_when_the_rooms_on_offer_change() {
        let unknown = |x: f32, y: f32| (4.5..6.0).contains(&x) && (4.5..6.0).contains(&y);
        let f = field((1.0, 1.0), unknown);
        let ids = Cell::new(0);
        let mut s = SysNav::new(params(), 5, 3, 1.0);
        let two = rooms(1, &[(1, scene_flag::CURRENT), (2, 0)], &[]);
        let first = match s.plan(&world(&[], &two, &f, &ids)) {
            Plan::Ask { query, .. } => query,
            other => panic!("{other:?}"),
        };
        assert_eq!(first.flags, vlm_flag::PREFETCH);
        assert!(
            matches!(s.plan(&world(&[], &two, &f, &ids)), Plan::Go(_)),
            "the prefetch in hand still fits"
        );
        let three = rooms(1, &[(1, scene_flag::CURRENT), (2, 0), (3, 0)], &[]);
        match s.plan(&world(&[], &three, &f, &ids)) {
            Plan::Control { query, then } => {
                assert_eq!(
                    (query.flags, query.request_id),
                    (vlm_flag::DISCARD, first.request_id)
                );
                match *then {
                    Plan::Ask {
                        query,
                        fallback: Some(c),
                    } => {
                        assert_eq!(query.flags, vlm_flag::PREFETCH);
                        assert_eq!(query.candidates.len(), 2);
                        assert_eq!((c.ref_id, c.source), (1, Source::Geometric));
                    }
                    other => panic!("{other:?}"),
                }
            }
            other => panic!("expected the stale prefetch discarded, got {other:?}"),
        }
    }

    #[test]
    fn a_new_room_seen_while_exploring_triggers_an_early_stop_query() {
        let unknown = |x: f32, y: f32| (3.0..6.0).contains(&x) && (3.0..6.0).contains(&y);
        let f = field((1.0, 1.0), unknown);
        let scene = rooms(1, &[(1, scene_flag::CURRENT)], &[]);
        let ids = Cell::new(0);
        let mut s = SysNav::new(params(), 0, 3, 1.0);
        assert!(
            s.on_scene(&world(&[], &scene, &f, &ids)).is_none(),
            "the first rooms are not new"
        );
        let _ = s.plan(&world(&[], &scene, &f, &ids));
        let more = rooms(1, &[(1, scene_flag::CURRENT), (2, 0)], &[]);
        let w = world(&[], &more, &f, &ids);
        let q = match s.on_scene(&w) {
            Some(Plan::Ask { query, .. }) => query,
            other => panic!("{other:?}"),
        };
        assert_eq!((q.kind, q.subject_id), (vlm_kind::EARLY_STOP, 2));
        assert!(s.on_scene(&w).is_none(), "asked once per room");
        let p = s.on_answer(&w, &q, Some(1));
        assert_eq!((go(&p).ref_id, go(&p).source), (2, Source::Vlm));
        assert_eq!(s.on_answer(&w, &q, Some(0)), Plan::Keep);
    }

    #[test]
    fn without_rooms_it_explores_the_nearest_frontier() {
        let f = field((1.0, 1.0), |_, _| false);
        let scene = crate::scene::SceneView::default();
        let ids = Cell::new(0);
        let cands = [
            frontier(0, 11, 5.8, 5.0, 6.0),
            frontier(1, 12, 3.5, 3.5, 3.0),
        ];
        let mut s = SysNav::new(params(), 0, 3, 1.0);
        assert_eq!(go(&s.plan(&world(&cands, &scene, &f, &ids))).ref_id, 12);
    }
}
