//! STRIVE's two-stage policy (§3.3.2): the VLM selects the next room among the unexplored ones,
//! each offered with its penalized distance (eq. 3.1); inside a room the robot visits the room's
//! frontiers nearest-first, true frontiers (on the room boundary) before inner ones, and when only
//! inner frontiers remain the VLM decides whether they are worth it (early stop). Without a VLM
//! answer it takes the room with the smallest penalized distance and keeps exploring inner
//! frontiers.

use ipc_types::{vlm_kind, waypoint_kind};

use crate::geometry::penalized_distance;
use crate::scene::Room;

use super::rooms::{frontiers_in, is_true_frontier, nearest_option, room_goal, room_options};
use super::{Choice, NearestFrontier, Plan, Policy, Query, Source, World};

/// STRIVE.
#[derive(Debug, Clone)]
pub struct Strive {
    default_budget_s: f32,
    path_viewpoint_radius_m: f32,
    fallback: NearestFrontier,
    heading: Option<u32>,
    /// Rooms left (finished, or left on the VLM's early stop).
    done: Vec<u32>,
    /// Rooms whose inner frontiers the VLM was already asked about, and its verdict (stay).
    asked: Vec<u32>,
}

impl Strive {
    pub fn new(default_budget_s: f32, path_viewpoint_radius_m: f32, hysteresis_m: f32) -> Self {
        Self {
            default_budget_s,
            path_viewpoint_radius_m,
            fallback: NearestFrontier::new(hysteresis_m),
            heading: None,
            done: Vec::new(),
            asked: Vec::new(),
        }
    }

    /// n_j of eq. 3.1: explored (visited) viewpoints within the radius of the path to `goal`.
    pub fn explored_viewpoints_on_path(&self, w: &World, goal: (f32, f32)) -> u32 {
        let path = match w.field {
            Some(f) => f.path_to(goal.0, goal.1),
            None => vec![goal, (w.robot.x_m, w.robot.y_m)],
        };
        let r = self.path_viewpoint_radius_m;
        w.scene
            .viewpoints
            .iter()
            .filter(|v| v.flags & ipc_types::scene_flag::VISITED != 0)
            .filter(|v| {
                path.iter()
                    .any(|p| (p.0 - v.position.0).hypot(p.1 - v.position.1) <= r)
            })
            .count() as u32
    }

    fn budget(&self, w: &World) -> f32 {
        if w.budget_s > 0.0 {
            w.budget_s
        } else {
            self.default_budget_s
        }
    }

    fn options(&self, w: &World) -> Vec<crate::candidates::Candidate> {
        let budget = self.budget(w);
        room_options(w, &self.done, |_, g, d| {
            penalized_distance(
                d,
                w.elapsed_s,
                budget,
                self.explored_viewpoints_on_path(w, g),
            )
        })
    }

    fn go_room(&self, w: &World, room: &Room, source: Source) -> Plan {
        match room_goal(w, room) {
            Some((g, _)) => Plan::Go(Choice {
                x_m: g.0,
                y_m: g.1,
                kind: waypoint_kind::EXPLORE,
                ref_id: room.id,
                source,
                why: "nearest viewpoint of the chosen room",
            }),
            None => self.fallback.choose(w, source).map_or(Plan::Hold, Plan::Go),
        }
    }

    fn select_room(&self, w: &World) -> Plan {
        let options = self.options(w);
        let Some(best) = nearest_option(&options) else {
            return self
                .fallback
                .choose(w, Source::Geometric)
                .map_or(Plan::Hold, Plan::Go);
        };
        let fallback =
            w.scene
                .room(best.ref_id)
                .and_then(|r| match self.go_room(w, r, Source::Fallback) {
                    Plan::Go(c) => Some(c),
                    _ => None,
                });
        Plan::Ask {
            query: Query {
                request_id: w.new_request_id(),
                kind: vlm_kind::NEXT_ROOM,
                flags: 0,
                subject_id: 0,
                candidates: options,
            },
            fallback,
        }
    }

    fn room_fallback(&self, w: &World) -> Plan {
        let options = self.options(w);
        match nearest_option(&options).and_then(|c| w.scene.room(c.ref_id)) {
            Some(r) => self.go_room(w, r, Source::Fallback),
            None => self
                .fallback
                .choose(w, Source::Fallback)
                .map_or(Plan::Hold, Plan::Go),
        }
    }
}

impl Policy for Strive {
    fn name(&self) -> &'static str {
        "strive"
    }

    fn plan(&mut self, w: &World) -> Plan {
        if w.scene.rooms.is_empty() {
            return self
                .fallback
                .choose(w, Source::Geometric)
                .map_or(Plan::Hold, Plan::Go);
        }
        let here = if w.scene.current_room != 0 {
            w.scene.current_room
        } else {
            w.scene.room_at(w.robot.x_m, w.robot.y_m)
        };
        if let Some(h) = self.heading {
            if here != h {
                return match (w.arrived, w.scene.room(h)) {
                    (true, Some(r)) => self.go_room(w, r, Source::Geometric),
                    (true, None) => {
                        self.heading = None;
                        self.select_room(w)
                    }
                    (false, _) => Plan::Keep,
                };
            }
            self.heading = None;
        }
        let Some(room) = w.scene.room(here).filter(|_| !self.done.contains(&here)) else {
            return self.select_room(w);
        };
        let nearest = |true_only: bool| {
            frontiers_in(w, room)
                .filter(|c| is_true_frontier(room, c) == true_only)
                .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
        };
        if let Some(c) = nearest(true) {
            return Plan::Go(Choice::explore(
                c,
                Source::Geometric,
                "true frontier of the room",
            ));
        }
        if let Some(c) = nearest(false) {
            let stay = Choice::explore(c, Source::Geometric, "inner frontier of the room");
            if self.asked.contains(&here) {
                return Plan::Go(stay);
            }
            self.asked.push(here);
            return Plan::Ask {
                query: Query {
                    request_id: w.new_request_id(),
                    kind: vlm_kind::EARLY_STOP,
                    flags: 0,
                    subject_id: here,
                    candidates: Vec::new(),
                },
                fallback: Some(Choice {
                    source: Source::Fallback,
                    ..stay
                }),
            };
        }
        self.done.push(here);
        self.select_room(w)
    }

    fn on_answer(&mut self, w: &World, q: &Query, choice: Option<i32>) -> Plan {
        match q.kind {
            vlm_kind::NEXT_ROOM => {
                let chosen = choice
                    .filter(|c| q.candidates.iter().any(|o| o.ref_id as i32 == *c))
                    .and_then(|c| w.scene.room(c as u32));
                match chosen {
                    Some(r) => {
                        self.heading = Some(r.id);
                        self.go_room(w, r, Source::Vlm)
                    }
                    None => self.room_fallback(w),
                }
            }
            vlm_kind::EARLY_STOP => match choice {
                Some(1) => {
                    self.done.push(q.subject_id);
                    self.select_room(w)
                }
                Some(0) => self.plan(w),
                _ => {
                    let p = self.plan(w);
                    match p {
                        Plan::Go(c) => Plan::Go(Choice {
                            source: Source::Fallback,
                            ..c
                        }),
                        other => other,
                    }
                }
            },
            _ => Plan::Keep,
        }
    }

    fn reset(&mut self) {
        self.heading = None;
        self.done.clear();
        self.asked.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;
    use crate::policy::rooms::tests::{field, rooms, viewpoint};
    use crate::policy::testing::{frontier, go};
    use ipc_types::{candidate_kind, scene_flag};
    use std::cell::Cell;

    fn world<'a>(
        cands: &'a [crate::candidates::Candidate],
        scene: &'a crate::scene::SceneView,
        f: &'a crate::grid::DistanceField,
        ids: &'a Cell<u64>,
    ) -> World<'a> {
        World {
            now_ns: 1,
            robot: Pose2 {
                x_m: 3.0,
                y_m: 3.0,
                yaw_rad: 0.0,
            },
            candidates: cands,
            field: Some(f),
            scene,
            elapsed_s: 100.0,
            budget_s: 200.0,
            arrived: true,
            current_ref: None,
            ids,
        }
    }

    fn asked(p: Plan) -> (Query, Option<Choice>) {
        match p {
            Plan::Ask { query, fallback } => (query, fallback),
            other => panic!("expected Ask, got {other:?}"),
        }
    }

    #[test]
    fn rooms_are_offered_with_the_penalized_distance_of_eq_3_1() {
        let f = field((3.0, 3.0), |_, _| false);
        // Room 1 (current) is done; room 2's way passes one visited viewpoint, room 3's passes it too.
        let scene = rooms(
            1,
            &[
                (1, scene_flag::CURRENT | scene_flag::EXPLORED),
                (2, 0),
                (3, 0),
            ],
            &[viewpoint(1, 1, scene_flag::VISITED, (5.0, 3.0))],
        );
        let ids = Cell::new(0);
        let w = world(&[], &scene, &f, &ids);
        let mut s = Strive::new(300.0, 0.75, 1.0);
        let (q, fb) = asked(s.plan(&w));
        assert_eq!(q.kind, vlm_kind::NEXT_ROOM);
        assert_eq!(q.candidates.len(), 2);
        let r2 = q.candidates.iter().find(|c| c.ref_id == 2).unwrap();
        assert_eq!(r2.kind, candidate_kind::ROOM);
        let d_geo = f.distance_m(r2.x_m, r2.y_m).unwrap();
        // t = 100 s of T_max = 200 s, n = 1: (1 + 0.25)^1.
        assert!(
            (r2.distance_m - 1.25 * d_geo).abs() < 1e-3,
            "{} vs {d_geo}",
            r2.distance_m
        );
        assert_eq!(
            fb.unwrap().ref_id,
            2,
            "the fallback is the smallest penalized distance"
        );
        let p = s.on_answer(&w, &q, Some(3));
        assert_eq!((go(&p).ref_id, go(&p).source), (3, Source::Vlm));
        let p = s.on_answer(&w, &q, Some(9));
        assert_eq!((go(&p).ref_id, go(&p).source), (2, Source::Fallback));
    }

    #[test]
    fn true_frontiers_come_first_then_the_vlm_decides_on_inner_ones() {
        let f = field((3.0, 3.0), |_, _| false);
        let scene = rooms(1, &[(1, scene_flag::CURRENT), (2, 0)], &[]);
        let ids = Cell::new(0);
        let boundary = frontier(0, 11, 5.8, 5.0, 3.3);
        let inner = frontier(1, 12, 3.5, 3.5, 0.7);
        let cands = [boundary, inner];
        let w = world(&cands, &scene, &f, &ids);
        let mut s = Strive::new(300.0, 0.75, 1.0);
        assert_eq!(
            go(&s.plan(&w)).ref_id,
            11,
            "the true frontier, although farther"
        );
        let cands = [inner];
        let w = world(&cands, &scene, &f, &ids);
        let (q, fb) = asked(s.plan(&w));
        assert_eq!((q.kind, q.subject_id), (vlm_kind::EARLY_STOP, 1));
        assert_eq!(fb.unwrap().ref_id, 12);
        // No verdict: stay and explore the inner frontier, without asking again.
        let p = s.on_answer(&w, &q, None);
        assert_eq!((go(&p).ref_id, go(&p).source), (12, Source::Fallback));
        assert_eq!(go(&s.plan(&w)).ref_id, 12);
        // Leave: the next room is chosen.
        let p = s.on_answer(&w, &q, Some(1));
        assert_eq!(asked(p).0.kind, vlm_kind::NEXT_ROOM);
    }

    #[test]
    fn without_rooms_it_is_nearest_frontier_exploration() {
        let f = field((3.0, 3.0), |_, _| false);
        let scene = crate::scene::SceneView::default();
        let ids = Cell::new(0);
        let cands = [
            frontier(0, 11, 5.8, 5.0, 3.3),
            frontier(1, 12, 3.5, 3.5, 0.7),
        ];
        let w = world(&cands, &scene, &f, &ids);
        assert_eq!(go(&Strive::new(300.0, 0.75, 1.0).plan(&w)).ref_id, 12);
    }
}
