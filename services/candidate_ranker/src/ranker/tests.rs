use super::*;
use crate::grid::Cell;
use crate::policy::{IntentNav, NearestFrontier};
use crate::scene::tests::object_element;
use ipc_types::{SceneElement, SceneGraph, candidate_flag, candidate_kind, scene_flag};

const SEC: u64 = 1_000_000_000;

fn task() -> Task {
    Task {
        episode_id: 1,
        target: Name::new("chair"),
        attribute: Name::new("red"),
        instruction: ipc_types::Text::new("find a red chair"),
        max_time_s: 120.0,
        ..Task::default()
    }
}

fn pose(x: f32, y: f32) -> Option<Pose2> {
    Some(Pose2 {
        x_m: x,
        y_m: y,
        yaw_rad: 0.0,
    })
}

fn frontier(id: u32, x: f64, y: f64) -> Frontier {
    Frontier {
        id,
        size_cells: 20,
        center_x_m: x,
        center_y_m: y,
        birth_frame_seq: 10 * id as u64,
    }
}

fn answer(request_id: u64, kind: u32, status: u32, choice: i32) -> VlmAnswer {
    VlmAnswer {
        request_id,
        kind,
        status,
        choice,
        ..VlmAnswer::default()
    }
}

fn waypoints(out: &[Out]) -> Vec<Waypoint> {
    out.iter()
        .filter_map(|o| match o {
            Out::Waypoint(w) => Some(*w),
            _ => None,
        })
        .collect()
}

fn requests(out: &[Out]) -> Vec<(VlmRequest, Vec<VlmCandidate>)> {
    out.iter()
        .filter_map(|o| match o {
            Out::Request(r, c) => Some((**r, c.clone())),
            _ => None,
        })
        .collect()
}

/// Parameters without the opening sweep: the decision-cycle tests start where the policy takes
/// over (the sweep has tests of its own).
fn no_sweep() -> RankerParams {
    RankerParams {
        opening_sweep_turns: 0,
        ..RankerParams::default()
    }
}

fn started(policy: Box<dyn Policy>) -> Ranker {
    let mut r = Ranker::new(no_sweep(), policy);
    r.on_task(&task(), 0);
    r.on_pose(pose(0.0, 0.0), 0);
    r
}

fn status(decision_id: u64, state: u32, remaining_m: f32) -> MissionStatus {
    MissionStatus {
        decision_id,
        state,
        remaining_m,
        ..MissionStatus::default()
    }
}

#[test]
fn an_episode_opens_with_a_sweep_in_place_then_the_policy_decides() {
    let mut r = Ranker::new(RankerParams::default(), Box::new(NearestFrontier::new(1.0)));
    r.on_task(&task(), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    r.on_status(&status(0, planner_state::IDLE, f32::NAN), 0);
    r.on_pose(
        Some(Pose2 {
            x_m: 1.0,
            y_m: 2.0,
            yaw_rad: 0.5,
        }),
        0,
    );
    for k in 1..=4u64 {
        let w = waypoints(&r.take_out());
        assert_eq!(w.len(), 1, "turn {k}: {w:?}");
        assert_eq!((w[0].decision_id, w[0].kind), (k, waypoint_kind::EXPLORE));
        assert_eq!((w[0].x_m, w[0].y_m), (1.0, 2.0), "turns where it started");
        let want = crate::geometry::wrap(0.5 + std::f32::consts::FRAC_PI_2 * k as f32);
        assert!(
            (w[0].yaw_rad - want).abs() < 1e-5,
            "turn {k}: {}",
            w[0].yaw_rad
        );
        // Frontiers, poses and the timer do not interrupt a turn in flight.
        r.on_frontiers(&[frontier(1, 2.0, 0.0)], k * SEC);
        r.on_status(&status(k, planner_state::DRIVING, 0.0), k * SEC);
        r.tick(k * SEC + SEC / 2);
        assert!(waypoints(&r.take_out()).is_empty(), "turn {k} interrupted");
        r.on_status(&status(k, planner_state::ARRIVED, 0.0), k * SEC + SEC / 2);
    }
    let w = waypoints(&r.take_out());
    assert_eq!(w.len(), 1);
    assert_eq!(
        (w[0].ref_id, w[0].decision_id),
        (1, 5),
        "the policy after the sweep"
    );
    assert!(w[0].yaw_rad.is_nan());
    assert_eq!(r.summary()["sweep_turns"], 4);
}

#[test]
fn a_sweep_turn_the_planner_does_not_finish_ends_the_sweep() {
    let mut r = Ranker::new(RankerParams::default(), Box::new(NearestFrontier::new(1.0)));
    r.on_task(&task(), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    r.on_pose(pose(0.0, 0.0), 0);
    // No planner reports: the first turn waits out the grace, then the turn never finishes.
    assert!(waypoints(&r.take_out()).is_empty(), "waits for the planner");
    r.tick(SEC / 2);
    assert_eq!(waypoints(&r.take_out())[0].ref_id, 0, "the first turn");
    r.tick(5 * SEC);
    assert!(waypoints(&r.take_out()).is_empty());
    r.tick(7 * SEC);
    let w = waypoints(&r.take_out());
    assert_eq!(w.last().map(|w| w.ref_id), Some(1), "{w:?}");
}

#[test]
fn a_ranker_restarted_into_an_episode_underway_skips_the_sweep() {
    let restarted = || {
        let mut r = Ranker::new(RankerParams::default(), Box::new(NearestFrontier::new(1.0)));
        r.on_task(&task(), 0);
        r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
        r.on_pose(pose(0.0, 0.0), 0);
        r
    };
    let no_turn = |r: &mut Ranker| {
        let w = waypoints(&r.take_out());
        assert_eq!(
            w.iter().map(|w| w.ref_id).collect::<Vec<_>>(),
            vec![1],
            "the policy at once, no turn: {w:?}"
        );
        assert_eq!(r.summary()["sweep_turns"], 0);
    };
    // Task, map and pose are there before the planner's first report: the first turn waits
    // for it, and it says the planner drives decision 25 of the ranker that ran before.
    let mut r = restarted();
    assert!(
        waypoints(&r.take_out()).is_empty(),
        "no turn before a report"
    );
    r.on_status(&status(25, planner_state::DRIVING, 3.0), SEC / 20);
    no_turn(&mut r);
    // The planner's report comes before the task does (it is re-sent once a second).
    let mut r = Ranker::new(RankerParams::default(), Box::new(NearestFrontier::new(1.0)));
    r.on_status(&status(25, planner_state::DRIVING, 3.0), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    r.on_pose(pose(0.0, 0.0), 0);
    r.on_task(&task(), SEC / 2);
    no_turn(&mut r);
    // A report that comes only after the grace still ends the sweep at its first turn.
    let mut r = restarted();
    r.tick(SEC / 2);
    assert_eq!(waypoints(&r.take_out())[0].ref_id, 0, "the first turn");
    r.on_status(&status(25, planner_state::DRIVING, 3.0), SEC);
    let w = waypoints(&r.take_out());
    assert_eq!(w.last().map(|w| w.ref_id), Some(1), "{w:?}");
    assert_eq!(r.summary()["sweep_turns"], 1);
    // A fresh episode's planner reports no decision (0) or this ranker's own: the sweep stays.
    let mut r = Ranker::new(RankerParams::default(), Box::new(NearestFrontier::new(1.0)));
    r.on_task(&task(), 0);
    r.on_pose(pose(0.0, 0.0), 0);
    r.on_status(&status(0, planner_state::IDLE, f32::NAN), SEC / 10);
    r.on_status(&status(1, planner_state::DRIVING, 0.0), SEC / 5);
    let w = waypoints(&r.take_out());
    assert!(
        !w.is_empty() && w.iter().all(|w| w.ref_id == 0),
        "sweep turns only: {w:?}"
    );
    assert_eq!(r.summary()["sweep_turns"], 1);
}

#[test]
fn nothing_is_decided_before_a_task_and_a_pose() {
    let mut r = Ranker::new(no_sweep(), Box::new(NearestFrontier::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    r.on_pose(pose(0.0, 0.0), 0);
    assert!(r.take_out().is_empty());
    r.on_task(&task(), 1);
    let w = waypoints(&r.take_out());
    assert_eq!(w.len(), 1);
    assert_eq!((w[0].ref_id, w[0].kind), (1, waypoint_kind::EXPLORE));
    assert_eq!(w[0].source.as_str(), "geometric");
    assert_eq!(w[0].policy.as_str(), "nearest_frontier");
}

#[test]
fn without_waiting_for_a_task_it_explores_from_the_start() {
    let p = RankerParams {
        wait_for_task: false,
        ..no_sweep()
    };
    let mut r = Ranker::new(p, Box::new(NearestFrontier::new(1.0)));
    r.on_pose(pose(0.0, 0.0), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    assert_eq!(waypoints(&r.take_out()).last().unwrap().ref_id, 1);
}

#[test]
fn nearest_frontier_goes_to_the_nearest_and_moves_on_after_arrival() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    r.on_frontiers(&[frontier(1, 5.0, 0.0), frontier(2, 2.0, 0.0)], 0);
    let w = waypoints(&r.take_out());
    assert_eq!(w.last().unwrap().ref_id, 2);
    let id = w.last().unwrap().decision_id;
    // Frontier lists at 10 Hz with the same answer publish nothing new.
    r.on_frontiers(&[frontier(1, 5.0, 0.0), frontier(2, 2.0, 0.0)], SEC / 10);
    assert!(waypoints(&r.take_out()).is_empty());
    r.on_pose(pose(2.0, 0.0), SEC);
    r.on_status(&status(id, planner_state::ARRIVED, 0.0), SEC);
    let w = waypoints(&r.take_out());
    assert_eq!(
        w.last().unwrap().ref_id,
        1,
        "a reached frontier is not chosen again"
    );
}

#[test]
fn a_frontier_without_a_path_is_left_for_the_next() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    r.on_frontiers(&[frontier(1, 5.0, 0.0), frontier(2, 2.0, 0.0)], 0);
    let id = waypoints(&r.take_out()).last().unwrap().decision_id;
    r.on_status(&status(id, planner_state::NO_PATH, f32::NAN), SEC);
    let w = waypoints(&r.take_out());
    assert_eq!(w.last().unwrap().ref_id, 1);
}

#[test]
fn a_frontier_the_robot_gets_no_closer_to_is_given_up_after_stuck_s() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    r.on_frontiers(&[frontier(1, 5.0, 0.0), frontier(2, 2.0, 0.0)], 0);
    let id = waypoints(&r.take_out()).last().unwrap().decision_id;
    // Progress for a while: every 0.3 m closer restarts the clock.
    for (k, remaining) in [2.0, 1.6, 1.2].into_iter().enumerate() {
        r.on_status(
            &status(id, planner_state::DRIVING, remaining),
            k as u64 * SEC,
        );
    }
    assert!(waypoints(&r.take_out()).is_empty());
    // Then 1.1 m to go from 3 s on (blocked, or circling): the frontier is given up.
    let mut given_up = None;
    for k in 3..30u64 {
        r.on_status(&status(id, planner_state::DRIVING, 1.1), k * SEC);
        if let Some(w) = waypoints(&r.take_out()).into_iter().find(|w| w.ref_id == 1) {
            given_up = Some((k, w));
            break;
        }
    }
    let (k, _) = given_up.expect("the stuck frontier was never given up");
    // Last 0.3 m of progress at 2 s; stuck_s = 15 s.
    assert_eq!(k, 17);
    assert_eq!(r.stats.stuck_waypoints, 1);
}

/// A room policy in miniature: always the same room goal (ref = a room id, not a frontier).
struct SameRoom;

impl Policy for SameRoom {
    fn name(&self) -> &'static str {
        "same_room"
    }
    fn plan(&mut self, _w: &World) -> Plan {
        Plan::Go(Choice {
            x_m: 2.7,
            y_m: 7.8,
            kind: waypoint_kind::EXPLORE,
            ref_id: 6,
            source: Source::Geometric,
            why: "room 6",
        })
    }
    fn on_answer(&mut self, w: &World, _q: &Query, _c: Option<i32>) -> Plan {
        self.plan(w)
    }
}

#[test]
fn a_goal_without_a_path_is_refused_by_position_when_the_policy_names_it_again() {
    let mut r = started(Box::new(SameRoom));
    r.on_frontiers(&[frontier(1, 5.0, 0.0), frontier(6, -2.0, 0.0)], 0);
    let w = waypoints(&r.take_out());
    let first = *w.last().unwrap();
    assert_eq!((first.ref_id, first.x_m as f32), (6, 2.7));
    r.on_status(
        &status(first.decision_id, planner_state::NO_PATH, f32::NAN),
        SEC,
    );
    // The same room goal comes back from the policy; the nearest open frontier replaces it
    // (frontier 6 shares the room's id but not its place, and stays open).
    let w = waypoints(&r.take_out());
    let next = w.last().expect("a new decision");
    assert_eq!((next.ref_id, next.source.as_str()), (6, "fallback"));
    assert_eq!(next.x_m as f32, -2.0);
    for k in 2..19 {
        r.tick(k * SEC);
    }
    assert!(
        waypoints(&r.take_out()).iter().all(|w| w.x_m as f32 != 2.7),
        "the blocked goal came back within the block"
    );
}

#[test]
fn non_finite_poses_are_ignored() {
    let mut r = Ranker::new(no_sweep(), Box::new(NearestFrontier::new(1.0)));
    r.on_task(&task(), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    r.on_pose(Pose2::from_pose3(&Pose3Nan::pose()), 0);
    assert!(r.take_out().is_empty(), "no pose, no decision");
    r.on_pose(pose(0.0, 0.0), 0);
    let w = waypoints(&r.take_out());
    assert!(w[0].x_m.is_finite());
}

struct Pose3Nan;
impl Pose3Nan {
    fn pose() -> ipc_types::Pose3 {
        ipc_types::Pose3 {
            x_m: f64::NAN,
            ..ipc_types::Pose3::default()
        }
    }
}

#[test]
fn intentnav_asks_and_drives_the_vlm_choice() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, 0.0, 4.0)], 0);
    let out = r.take_out();
    let reqs = requests(&out);
    assert_eq!(reqs.len(), 1);
    let (req, cands) = &reqs[0];
    assert_eq!(req.kind, vlm_kind::SELECT_CANDIDATE);
    assert_eq!(req.count, 2);
    assert_eq!(req.attribute.as_str(), "red");
    assert_eq!(cands[1].ref_id, 2);
    assert_eq!(cands[1].birth_frame_seq, 20);
    assert!((cands[1].geometry[1] - 1.0).abs() < 1e-5, "bearing +90°");
    r.on_answer(
        &answer(
            req.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::OK,
            1,
        ),
        SEC,
    );
    let w = waypoints(&r.take_out());
    assert_eq!(w.len(), 1);
    assert_eq!((w[0].ref_id, w[0].source.as_str()), (2, "vlm"));
    assert_eq!(r.stats.vlm_answers_ok, 1);
}

#[test]
fn a_refused_answer_falls_back_to_the_nearest_frontier() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, 0.0, 4.0)], 0);
    let (req, _) = requests(&r.take_out())[0].clone();
    r.on_answer(
        &answer(
            req.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::INVALID,
            -1,
        ),
        SEC / 2,
    );
    let w = waypoints(&r.take_out());
    assert_eq!((w[0].ref_id, w[0].source.as_str()), (1, "fallback"));
    assert_eq!(r.stats.fallbacks, 1);
    assert_eq!(r.stats.vlm_answers_not_ok["invalid"], 1);
}

#[test]
fn an_ok_answer_with_an_out_of_range_id_or_another_kind_falls_back() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, 0.0, 4.0)], 0);
    let (req, _) = requests(&r.take_out())[0].clone();
    r.on_answer(
        &answer(
            req.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::OK,
            17,
        ),
        SEC / 2,
    );
    assert_eq!(waypoints(&r.take_out())[0].source.as_str(), "fallback");
    // The next decision, answered with the wrong kind.
    r.tick(6 * SEC);
    let (req, _) = requests(&r.take_out())[0].clone();
    r.on_answer(
        &answer(req.request_id, vlm_kind::NEXT_ROOM, answer_status::OK, 1),
        6 * SEC + 1,
    );
    assert_eq!(r.stats.vlm_answers_invalid, 1);
}

#[test]
fn late_and_unknown_answers_are_counted_and_never_acted_on() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, 0.0, 4.0)], 0);
    let (req, _) = requests(&r.take_out())[0].clone();
    // Nothing to drive: after the idle wait the fallback is taken.
    r.tick(2 * SEC);
    let w = waypoints(&r.take_out());
    assert_eq!((w[0].ref_id, w[0].source.as_str()), (1, "fallback"));
    assert!(r.stats.waits_s[0] >= 1.5, "{:?}", r.stats.waits_s);
    // The answer comes after all: too late.
    r.on_answer(
        &answer(
            req.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::OK,
            1,
        ),
        3 * SEC,
    );
    assert!(waypoints(&r.take_out()).is_empty());
    assert_eq!(r.stats.vlm_answers_late, 1);
    r.on_answer(
        &answer(999, vlm_kind::SELECT_CANDIDATE, answer_status::OK, 0),
        3 * SEC,
    );
    assert_eq!(r.stats.vlm_answers_unknown, 1);
    assert!(r.take_out().is_empty());
}

#[test]
fn while_driving_the_trigger_requeries_and_the_robot_keeps_its_goal() {
    let (mut r, first) = intentnav_answered(no_sweep(), 1, SEC);
    let id = first.decision_id;
    r.on_status(&status(id, planner_state::DRIVING, 1.5), SEC);
    assert!(r.take_out().is_empty());
    r.on_status(&status(id, planner_state::DRIVING, 0.4), 2 * SEC);
    let out = r.take_out();
    assert_eq!(requests(&out).len(), 1, "0.5 m trigger");
    assert!(
        waypoints(&out).is_empty(),
        "keeps driving while the query is in flight"
    );
    // Still in flight at the next status: no second request.
    r.on_status(
        &status(id, planner_state::DRIVING, 0.35),
        2 * SEC + SEC / 10,
    );
    assert!(r.take_out().is_empty());
}

#[test]
fn a_slow_vlm_moves_the_trigger_out_so_the_answer_lands_before_the_robot_arrives() {
    // Answers take 1.5 s and the robot approaches at 0.5 m/s: the trigger moves out to
    // 0.25 m (tolerance) + 0.75 m; with the lead switched off it stays at 0.5 m.
    for (lead_max, fires_at_0_95) in [(3.0, true), (0.0, false)] {
        let mut r = Ranker::new(
            RankerParams {
                trigger_lead_max_m: lead_max,
                ..no_sweep()
            },
            Box::new(IntentNav::new(1.0)),
        );
        r.on_task(&task(), 0);
        r.on_pose(pose(0.0, 0.0), 0);
        r.on_frontiers(&[frontier(1, 4.0, 0.0), frontier(2, 0.0, 6.0)], 0);
        let (req, _) = requests(&r.take_out())[0].clone();
        let t0 = 3 * SEC / 2;
        r.on_answer(
            &answer(
                req.request_id,
                vlm_kind::SELECT_CANDIDATE,
                answer_status::OK,
                0,
            ),
            t0,
        );
        let id = waypoints(&r.take_out())[0].decision_id;
        // (All before the 5 s timer.)
        for (k, remaining) in [1.75f32, 1.5, 1.25].into_iter().enumerate() {
            r.on_status(
                &status(id, planner_state::DRIVING, remaining),
                t0 + k as u64 * SEC / 2,
            );
            assert!(
                requests(&r.take_out()).is_empty(),
                "lead {lead_max}: not yet at {remaining} m"
            );
        }
        r.on_status(&status(id, planner_state::DRIVING, 0.95), t0 + 8 * SEC / 5);
        assert_eq!(
            requests(&r.take_out()).len(),
            usize::from(fires_at_0_95),
            "lead {lead_max} at 0.95 m"
        );
    }
}

#[test]
fn the_five_second_timer_requeries_while_driving() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 8.0, 0.0), frontier(2, 0.0, 9.0)], 0);
    let (req, _) = requests(&r.take_out())[0].clone();
    r.on_answer(
        &answer(
            req.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::OK,
            0,
        ),
        SEC,
    );
    let id = waypoints(&r.take_out())[0].decision_id;
    r.on_status(&status(id, planner_state::DRIVING, 7.0), 2 * SEC);
    r.tick(4 * SEC);
    assert!(requests(&r.take_out()).is_empty());
    r.tick(5 * SEC + 1);
    assert_eq!(requests(&r.take_out()).len(), 1);
}

#[test]
fn with_no_vlm_at_all_the_robot_soon_decides_geometrically_at_once() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    let mut t = 0;
    let mut waits = 0;
    for round in 0..6 {
        r.on_frontiers(&[frontier(10 + round, 2.0 + round as f64, 0.0)], t);
        let mut published = waypoints(&r.take_out());
        while published.is_empty() {
            t += SEC / 10;
            r.tick(t);
            published = waypoints(&r.take_out());
            assert!(t < 60 * SEC, "never decided");
        }
        let id = published[0].decision_id;
        r.on_status(&status(id, planner_state::ARRIVED, 0.0), t);
        waits = r.stats.waits_s.iter().filter(|w| **w > 0.1).count();
        let _ = r.take_out();
    }
    assert!(r.stats.vlm_timeouts >= 1);
    assert!(
        waits <= 3,
        "only the first decisions wait: {:?}",
        r.stats.waits_s
    );
    assert!(r.stats.fallbacks >= 5);
}

// ----- targets -----

fn chair(last_seen: u64, conf: f32) -> SceneElement {
    let mut e = object_element(7, "chair", scene_flag::TARGET, (4.0, 0.0));
    e.last_seen_ns = last_seen;
    e.confidence = conf;
    e.best_view_seq = 55;
    e
}

fn graph(revision: u64, e: &[SceneElement]) -> SceneView {
    SceneView::decode(
        &SceneGraph {
            revision,
            count: e.len() as u32,
            ..SceneGraph::default()
        },
        e,
    )
}

/// Runs the chair through the detection buffer; returns the first verification request.
fn accept_chair(r: &mut Ranker, conf: f32) -> Vec<Out> {
    r.on_scene(graph(1, &[chair(10, conf)]), SEC);
    assert!(
        !requests(&r.take_out())
            .iter()
            .any(|(q, _)| q.kind == vlm_kind::VERIFY_TARGET),
        "one frame is not enough"
    );
    r.on_scene(graph(2, &[chair(20, conf)]), SEC + 1);
    r.take_out()
}

/// Answers "yes" at `at_ns` to the VERIFY_TARGET request among `out`; returns the request.
fn verify_yes(r: &mut Ranker, out: &[Out], at_ns: u64) -> VlmRequest {
    let (q, _) = requests(out)
        .into_iter()
        .find(|(q, _)| q.kind == vlm_kind::VERIFY_TARGET)
        .expect("a verification request");
    r.on_answer(
        &answer(q.request_id, vlm_kind::VERIFY_TARGET, answer_status::OK, 1),
        at_ns,
    );
    q
}

#[test]
fn a_target_is_verified_twice_then_the_robot_stops_within_a_metre_of_it() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, -3.0, 0.0)], 0);
    let _ = r.take_out();
    let out = accept_chair(&mut r, 0.9);
    let v1 = verify_yes(&mut r, &out, 2 * SEC);
    assert_eq!((v1.subject_id, v1.image_seq), (7, 55));
    assert_eq!(
        v1.attribute.as_str(),
        "red",
        "the task's constraint goes along"
    );
    assert!(out.iter().any(|o| matches!(o, Out::Goal { .. })));
    let w = waypoints(&out);
    assert_eq!(
        (w[0].kind, w[0].ref_id),
        (waypoint_kind::APPROACH_TARGET, 7)
    );
    let _ = r.take_out();
    // Drive to the viewpoint; the second verification is asked there.
    let (vx, vy) = (w[0].x_m as f32, w[0].y_m as f32);
    r.on_pose(pose(vx, vy), 4 * SEC);
    let out = r.take_out();
    let v2 = verify_yes(&mut r, &out, 5 * SEC);
    assert_ne!(v2.request_id, v1.request_id);
    let w = waypoints(&r.take_out());
    let stop = w.last().unwrap();
    assert_eq!(
        (stop.kind, stop.ref_id, stop.source.as_str()),
        (waypoint_kind::STOP_AT_TARGET, 7, "vlm")
    );
    // The chair's box spans x ∈ [3.75, 4.25]: the worst stop point is within 1 m of it.
    let worst = (3.75 - stop.x_m).abs() as f32 + stop.tolerance_m;
    assert!(worst <= 1.0, "stop at {} ± {}", stop.x_m, stop.tolerance_m);
    let id = stop.decision_id;
    r.on_status(&status(id, planner_state::STOPPED_AT_TARGET, 0.0), 6 * SEC);
    assert_eq!(r.stats.stopped_at_object, Some(7));
    assert_eq!(r.stats.targets_verified, 1);
    // Exploration never takes over after the stop.
    r.on_frontiers(&[frontier(1, -3.0, 0.0)], 20 * SEC);
    r.tick(30 * SEC);
    assert!(waypoints(&r.take_out()).is_empty());
}

/// A frontier at (−3, 0) and the chair accepted, verified, approached, re-verified (at 4 s):
/// returns the waypoints published then.
fn confirm_chair(r: &mut Ranker) -> Vec<Waypoint> {
    r.on_frontiers(&[frontier(1, -3.0, 0.0)], 0);
    let _ = r.take_out();
    let out = accept_chair(r, 0.9);
    let approach = waypoints(&out)[0];
    verify_yes(r, &out, 2 * SEC);
    let _ = r.take_out();
    r.on_pose(pose(approach.x_m as f32, approach.y_m as f32), 3 * SEC);
    let out = r.take_out();
    verify_yes(r, &out, 4 * SEC);
    waypoints(&r.take_out())
}

/// [`confirm_chair`]'s STOP_AT_TARGET waypoint (sent at 4 s).
fn confirmed_stop(r: &mut Ranker) -> Waypoint {
    let stop = *confirm_chair(r).last().unwrap();
    assert_eq!(stop.kind, waypoint_kind::STOP_AT_TARGET);
    stop
}

#[test]
fn a_confirmed_target_without_a_path_is_left_for_exploration_and_tried_again_later() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    let stop = confirmed_stop(&mut r);
    // The planner finds no way there: the robot explores on instead of waiting for ever.
    r.on_status(
        &status(stop.decision_id, planner_state::NO_PATH, f32::NAN),
        5 * SEC,
    );
    let w = waypoints(&r.take_out());
    assert_eq!(
        (w.last().unwrap().kind, w.last().unwrap().ref_id),
        (waypoint_kind::EXPLORE, 1),
        "{w:?}"
    );
    assert_eq!(r.stats.targets_unreachable, 1);
    // Within the block it is not tried again; after it, the robot goes straight to the stop.
    r.tick(15 * SEC);
    assert!(
        waypoints(&r.take_out())
            .iter()
            .all(|w| w.kind != waypoint_kind::STOP_AT_TARGET)
    );
    r.tick(26 * SEC);
    let again = waypoints(&r.take_out());
    assert_eq!(
        again.last().map(|w| (w.kind, w.ref_id)),
        Some((waypoint_kind::STOP_AT_TARGET, 7)),
        "{again:?}"
    );
}

#[test]
fn a_stop_that_would_end_behind_a_wall_is_put_off_twice_while_the_robot_explores() {
    // Free floor up to a wall at x in [3.4, 3.6]; beyond it nothing is explored, so the chair
    // (box x in [3.75, 4.25]) can only be stopped at from the wall's near side, out of sight.
    let mut g = NavGrid::unknown(100, 60, 0.1, (-4.0, -3.0));
    for r in 0..60 {
        for c in 0..100 {
            let (x, _) = g.center_of(c, r);
            if x < 3.4 {
                g.set(c, r, Cell::Free);
            } else if x < 3.6 {
                g.set(c, r, Cell::Occupied);
            }
        }
    }
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    r.on_sight_grid(g.clone());
    r.on_grid(g, 0);
    let _ = r.take_out();
    // Confirmed, but no stop within reach sees it: explore on.
    let w = confirm_chair(&mut r);
    assert!(
        w.iter().all(|w| w.kind != waypoint_kind::STOP_AT_TARGET),
        "{w:?}"
    );
    assert_eq!(w.last().map(|w| w.kind), Some(waypoint_kind::EXPLORE));
    assert_eq!(r.stats.stops_out_of_sight, 1);
    // Tried again after the block, put off once more, then taken anyway.
    r.tick(26 * SEC);
    let _ = r.take_out();
    assert_eq!(r.stats.stops_out_of_sight, 2);
    r.tick(48 * SEC);
    let w = waypoints(&r.take_out());
    assert_eq!(
        w.last().map(|w| (w.kind, w.ref_id)),
        Some((waypoint_kind::STOP_AT_TARGET, 7)),
        "{w:?}"
    );
    assert_eq!(r.stats.stops_out_of_sight, 2);
}

#[test]
fn a_target_without_a_path_is_not_offered_to_the_vlm_until_its_retry() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    let stop = confirmed_stop(&mut r);
    r.on_status(
        &status(stop.decision_id, planner_state::NO_PATH, f32::NAN),
        5 * SEC,
    );
    // The policy is asked again, with the frontier only: choosing the target would drive
    // nowhere and ask again at every step.
    let asked = requests(&r.take_out());
    let (_, cands) = asked
        .iter()
        .rfind(|(q, _)| q.kind == vlm_kind::SELECT_CANDIDATE)
        .expect("a candidate query after the NO_PATH");
    assert!(
        cands.iter().all(|c| c.kind == candidate_kind::FRONTIER),
        "{cands:?}"
    );
    assert_eq!(r.candidates(26 * SEC)[0].kind, candidate_kind::TARGET);
}

#[test]
fn a_target_the_vlm_rejects_is_dropped_and_exploration_resumes() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    r.on_frontiers(&[frontier(1, -3.0, 0.0)], 0);
    let _ = r.take_out();
    let out = accept_chair(&mut r, 0.9);
    let (v1, _) = requests(&out)[0].clone();
    r.on_answer(
        &answer(v1.request_id, vlm_kind::VERIFY_TARGET, answer_status::OK, 0),
        2 * SEC,
    );
    let w = waypoints(&r.take_out());
    assert_eq!((w[0].kind, w[0].ref_id), (waypoint_kind::EXPLORE, 1));
    assert_eq!(r.stats.targets_rejected, 1);
    // Seen again: never offered again.
    r.on_scene(graph(3, &[chair(30, 0.9)]), 3 * SEC);
    assert!(requests(&r.take_out()).is_empty());
}

#[test]
fn without_a_vlm_a_confident_target_is_committed_on_the_buffer() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    let mut out = accept_chair(&mut r, 0.8);
    let mut t = 2 * SEC;
    let mut stop = None;
    while stop.is_none() && t < 30 * SEC {
        for w in waypoints(&out) {
            if w.kind == waypoint_kind::APPROACH_TARGET {
                r.on_pose(pose(w.x_m as f32, w.y_m as f32), t);
            }
            if w.kind == waypoint_kind::STOP_AT_TARGET {
                stop = Some(w);
            }
        }
        t += SEC / 10;
        r.tick(t);
        out = r.take_out();
    }
    let stop = stop.expect("committed");
    assert_eq!(stop.source.as_str(), "fallback");
    assert_eq!(r.stats.targets_committed_by_fallback, 1);
}

#[test]
fn without_a_vlm_a_doubtful_target_is_not_committed() {
    let mut r = started(Box::new(NearestFrontier::new(1.0)));
    r.on_frontiers(&[frontier(1, -3.0, 0.0)], 0);
    let _ = r.take_out();
    let _ = accept_chair(&mut r, 0.2);
    for k in 0..100 {
        r.tick(2 * SEC + k * SEC / 10);
        assert!(
            waypoints(&r.take_out())
                .iter()
                .all(|w| w.kind != waypoint_kind::STOP_AT_TARGET)
        );
    }
}

#[test]
fn target_candidates_are_offered_to_the_vlm_beside_frontiers() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    let _ = accept_chair(&mut r, 0.9);
    r.on_frontiers(&[frontier(1, -3.0, 0.0)], 2 * SEC);
    let cands = r.candidates(2 * SEC);
    assert_eq!(cands[0].kind, candidate_kind::TARGET);
    assert_eq!(cands[0].ref_id, 7);
    assert_eq!(cands[1].kind, candidate_kind::FRONTIER);
}

#[test]
fn a_new_episode_forgets_the_old_one() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    let (req, _) = requests(&r.take_out())[0].clone();
    r.on_task(
        &Task {
            episode_id: 2,
            ..task()
        },
        SEC,
    );
    let _ = r.take_out();
    r.on_answer(
        &answer(
            req.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::OK,
            0,
        ),
        SEC,
    );
    assert_eq!(
        r.stats.vlm_answers_late, 1,
        "an answer from the old episode is late"
    );
}

#[test]
fn the_room_policies_still_drive_when_no_vlm_ever_answers() {
    use crate::config::{Config, PolicyKind};
    for kind in [PolicyKind::Sysnav, PolicyKind::Strive] {
        let cfg = Config {
            policy: kind,
            ..Config::default()
        };
        let mut r = Ranker::new(no_sweep(), cfg.build_policy());
        r.on_task(&task(), 0);
        r.on_pose(pose(3.0, 3.0), 0);
        let scene = crate::policy::rooms::tests::rooms(
            1,
            &[(1, scene_flag::CURRENT | scene_flag::EXPLORED), (2, 0)],
            &[],
        );
        r.on_scene(scene, 0);
        let asked = requests(&r.take_out());
        assert_eq!(asked[0].0.kind, vlm_kind::NEXT_ROOM, "{kind:?}");
        let mut t = 0;
        let mut w = Vec::new();
        while w.is_empty() && t < 10 * SEC {
            t += SEC / 10;
            r.tick(t);
            w = waypoints(&r.take_out());
        }
        let w = w.last().unwrap_or_else(|| panic!("{kind:?}: no waypoint"));
        assert_eq!((w.ref_id, w.source.as_str()), (2, "fallback"), "{kind:?}");
        assert!(w.x_m > 6.0, "{kind:?}: into room 2");
    }
}

#[test]
fn sysnav_asks_for_the_next_room_during_the_sweeps_last_turn_and_drives_it_without_waiting() {
    use crate::config::{Config, PolicyKind};
    let cfg = Config {
        policy: PolicyKind::Sysnav,
        ..Config::default()
    };
    let mut r = Ranker::new(RankerParams::default(), cfg.build_policy());
    r.on_task(&task(), 0);
    let scene = crate::policy::rooms::tests::rooms(
        1,
        &[(1, scene_flag::CURRENT | scene_flag::EXPLORED), (2, 0)],
        &[],
    );
    r.on_scene(scene, 0);
    r.on_status(&status(0, planner_state::IDLE, f32::NAN), 0);
    r.on_pose(pose(3.0, 3.0), 0);
    let out = r.take_out();
    assert_eq!(waypoints(&out).len(), 1, "the first turn");
    assert!(requests(&out).is_empty(), "nothing asked at the first turn");
    for k in 1..=2u64 {
        r.on_status(&status(k, planner_state::ARRIVED, 0.0), k * SEC);
        assert!(requests(&r.take_out()).is_empty(), "turn {}", k + 1);
    }
    // The last turn starts: the next room is asked ahead.
    r.on_status(&status(3, planner_state::ARRIVED, 0.0), 3 * SEC);
    let asked = requests(&r.take_out());
    assert_eq!(asked.len(), 1, "{asked:?}");
    let pf = asked[0].0;
    assert_eq!(
        (pf.kind, pf.flags),
        (vlm_kind::NEXT_ROOM, vlm_flag::PREFETCH)
    );
    assert_eq!(
        asked[0].1.iter().map(|c| c.ref_id).collect::<Vec<_>>(),
        vec![2]
    );
    let t = 4 * SEC;
    r.on_status(&status(4, planner_state::ARRIVED, 0.0), t);
    // The sweep is over and room 1 is explored: the prefetch is committed, and the answer the
    // prefetcher held arrives a moment later.
    let out = r.take_out();
    let commit = requests(&out);
    assert_eq!(commit.len(), 1, "{commit:?}");
    assert_eq!(
        (commit[0].0.request_id, commit[0].0.flags),
        (pf.request_id, vlm_flag::COMMIT)
    );
    assert!(
        waypoints(&out).is_empty(),
        "no guess driven for the moment the answer takes"
    );
    drives_the_prefetched_answer(&mut r, pf.request_id, vlm_kind::NEXT_ROOM, 2, t + 5 * MS, 2);
    assert_eq!(r.summary()["policy_decisions"], 1);
}

/// The answer a prefetcher held arrives on the commit: the choice is driven, as `prefetch`,
/// and the robot did not wait for it.
fn drives_the_prefetched_answer(
    r: &mut Ranker,
    request_id: u64,
    kind: u32,
    choice: i32,
    at_ns: u64,
    ref_id: u32,
) {
    let mut a = answer(request_id, kind, answer_status::OK, choice);
    a.prefetched = 1;
    r.on_answer(&a, at_ns);
    let w = waypoints(&r.take_out());
    assert_eq!(w.len(), 1);
    assert_eq!((w[0].ref_id, w[0].source.as_str()), (ref_id, "prefetch"));
    let s = r.summary();
    assert_eq!(s["waits_over_100ms"], 0, "{s}");
}

#[test]
fn intentnav_asks_its_first_choice_during_the_sweeps_last_turn_without_cutting_the_turn_short() {
    let mut r = Ranker::new(RankerParams::default(), Box::new(IntentNav::new(1.0)));
    r.on_task(&task(), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, 0.0, 4.0)], 0);
    r.on_status(&status(0, planner_state::IDLE, f32::NAN), 0);
    r.on_pose(pose(0.0, 0.0), 0);
    assert_eq!(waypoints(&r.take_out()).len(), 1, "the first turn");
    for k in 1..=2u64 {
        r.on_status(&status(k, planner_state::ARRIVED, 0.0), k * SEC);
        assert!(requests(&r.take_out()).is_empty(), "turn {}", k + 1);
    }
    r.on_status(&status(3, planner_state::ARRIVED, 0.0), 3 * SEC);
    let out = r.take_out();
    let asked = requests(&out);
    assert_eq!(asked.len(), 1, "{asked:?}");
    let pf = asked[0].0;
    assert_eq!(
        (pf.kind, pf.flags),
        (vlm_kind::SELECT_CANDIDATE, vlm_flag::PREFETCH)
    );
    let w = waypoints(&out);
    assert_eq!(
        w.iter().map(|w| w.ref_id).collect::<Vec<_>>(),
        vec![0],
        "only the last turn is driven: {w:?}"
    );
    // The last turn ends: the prefetch is committed, nothing is guessed meanwhile.
    let t = 4 * SEC;
    r.on_status(&status(4, planner_state::ARRIVED, 0.0), t);
    let out = r.take_out();
    let commit = requests(&out);
    assert_eq!(
        commit
            .iter()
            .map(|c| (c.0.request_id, c.0.flags))
            .collect::<Vec<_>>(),
        vec![(pf.request_id, vlm_flag::COMMIT)]
    );
    assert!(waypoints(&out).is_empty(), "{out:?}");
    // The VLM chose the second offered candidate (frontier 2).
    let offered = &asked[0].1;
    let k = offered.iter().find(|c| c.ref_id == 2).expect("offered").id;
    drives_the_prefetched_answer(
        &mut r,
        pf.request_id,
        vlm_kind::SELECT_CANDIDATE,
        k as i32,
        t + 5 * MS,
        2,
    );
}

#[test]
fn an_ahead_answer_still_missing_after_its_commit_gives_way_to_the_fallback() {
    let mut r = Ranker::new(RankerParams::default(), Box::new(IntentNav::new(1.0)));
    r.on_task(&task(), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0)], 0);
    r.on_status(&status(0, planner_state::IDLE, f32::NAN), 0);
    r.on_pose(pose(0.0, 0.0), 0);
    for k in 1..=4u64 {
        r.on_status(&status(k, planner_state::ARRIVED, 0.0), k * SEC);
    }
    let _ = r.take_out();
    let wait = RankerParams::default().max_idle_wait_ms * MS;
    r.tick(4 * SEC + wait / 2);
    assert!(waypoints(&r.take_out()).is_empty(), "still waiting");
    r.tick(4 * SEC + wait + MS);
    let w = waypoints(&r.take_out());
    assert_eq!(
        w.iter()
            .map(|w| (w.ref_id, w.source.as_str()))
            .collect::<Vec<_>>(),
        vec![(1, "fallback")]
    );
}

#[test]
fn a_stop_point_retreated_beyond_the_success_radius_is_pulled_back_towards_the_object() {
    // A TV's goal may retreat 2 m; stopping there could never succeed. With a 1.0 m radius and
    // a 0.3 m margin the stop and its tolerance end within 0.7 m of the mapped near point.
    let t = stop_params();
    let ((x, y), tol) = stop_point((3.0, 0.0), (1.0, 0.0), None, &t, None, &|_| true);
    assert!(y == 0.0 && (tol - 0.1).abs() < 1e-6, "{x} {y} {tol}");
    assert!((x - 1.6).abs() < 1e-6 && x - 1.0 + tol <= 0.7 + 1e-6, "{x}");
    // A goal already close is kept, with the tolerance that is left (at most 0.5 m).
    let ((x, _), tol) = stop_point((1.1, 0.0), (1.0, 0.0), None, &t, None, &|_| true);
    assert!((x - 1.1).abs() < 1e-6 && tol == 0.5, "{x} {tol}");
    let ((x, _), tol) = stop_point((1.4, 0.0), (1.0, 0.0), None, &t, None, &|_| true);
    assert!(
        (x - 1.4).abs() < 1e-6 && (tol - 0.3).abs() < 1e-6,
        "{x} {tol}"
    );
    // A wider margin pulls the same goal closer.
    let wide = TargetParams {
        stop_margin_m: 0.5,
        ..t
    };
    let ((x, _), _) = stop_point((3.0, 0.0), (1.0, 0.0), None, &wide, None, &|_| true);
    assert!((x - 1.4).abs() < 1e-6, "{x}");
}

#[test]
fn a_stop_point_moved_off_an_obstacle_stays_in_the_targets_room() {
    // A wall at x in [2.75, 3.25] (dilated) with a sink against its far side (x up to 3.75,
    // |y| < 0.5); the nearest box point (3.3, 0) faces the wall. The goal pulled back towards it
    // lands in the wall (at (2.76, 0.45)); with a 0.2 m margin (reach 0.7 m) the navigable
    // cells within reach nearest to it lie on the wall's near side (x = 2.65), but the sink's
    // room is the far one (x = 3.25, beside the sink).
    let g = crate::grid::tests::sink_behind_wall();
    let near = (3.3, 0.0);
    let t = TargetParams {
        stop_margin_m: 0.2,
        ..stop_params()
    };
    let ((x, _), _) = stop_point((1.5, 1.5), near, None, &t, Some((&g, None)), &|_| true);
    assert!(x < 2.75, "any room: the near side, {x}");
    let ((x, y), tol) = stop_point((1.5, 1.5), near, None, &t, Some((&g, None)), &|p| p.0 > 3.0);
    assert!(x > 3.2 && g.at(x, y) == Cell::Free, "({x}, {y})");
    assert!((x - near.0).hypot(y - near.1) + tol <= 0.8 + 1e-4);
}

#[test]
fn a_stop_behind_a_wall_does_not_see_the_target_and_one_beside_it_does() {
    // The same wall and sink; its box (3.25..3.75, ±0.5). From the wall's near side the line to
    // the box crosses the wall; from beside the sink it crosses nothing but the sink's own
    // cells; the stop search that requires sight takes only the far side.
    let g = crate::grid::tests::sink_behind_wall();
    let (near, outline) = ((3.3, 0.0), Some(((3.25, -0.5), (3.75, 0.5))));
    assert!(!sees_object(
        &g,
        (2.65, 0.0),
        near,
        outline,
        &LookOver::default()
    ));
    assert!(!sees_object(
        &g,
        (2.65, 0.45),
        near,
        outline,
        &LookOver::default()
    ));
    assert!(sees_object(
        &g,
        (3.45, 0.75),
        near,
        outline,
        &LookOver::default()
    ));
    let none = LookOver::default();
    let sees = |p: (f32, f32)| sees_object(&g, p, near, outline, &none);
    let area = outline.unwrap();
    let (x, y) = nearest_navigable_within(&g, None, area, 0.6, (2.65, 0.45), &|_| true, &sees)
        .expect("beside the sink");
    assert!(x > 3.2 && y.abs() > 0.5, "({x}, {y})");
    // Without the requirement the nearest navigable point is the near side's.
    let (x, _) =
        nearest_navigable_within(&g, None, area, 0.6, (2.65, 0.45), &|_| true, &|_| true).unwrap();
    assert!(x < 2.75, "{x}");
}

/// A 1.0 m success radius, a 0.3 m stop margin.
fn stop_params() -> TargetParams {
    TargetParams {
        success_radius_m: 1.0,
        stop_margin_m: 0.3,
        ..TargetParams::default()
    }
}

/// A 6 m × 4 m grid of 0.1 m cells from `origin`, occupied where `blocked(x, y)` of the cell
/// centre, free elsewhere.
fn grid_60x40(origin: (f32, f32), blocked: impl Fn(f32, f32) -> bool) -> NavGrid {
    let mut g = NavGrid::unknown(60, 40, 0.1, origin);
    for r in 0..40 {
        for c in 0..60 {
            let (x, y) = g.center_of(c, r);
            g.set(
                c,
                r,
                if blocked(x, y) {
                    Cell::Occupied
                } else {
                    Cell::Free
                },
            );
        }
    }
    g
}

#[test]
fn a_stop_point_pulled_into_an_obstacle_moves_to_a_navigable_one_within_reach() {
    // A bed (x in [0, 2], y in [-1, 1]) with a pillow whose nearest box point is (1.6, 0.9);
    // the robot came from the far side (+x): pulled back towards the pillow, the stop lands
    // on the bed.
    let g = grid_60x40((-1.0, -2.0), |x, y| {
        (-0.25..=2.25).contains(&x) && (-1.25..=1.25).contains(&y)
    });
    let near = (1.6, 0.9);
    let ((x, y), _) = stop_point((3.5, 0.0), near, None, &stop_params(), None, &|_| true);
    assert_eq!(
        g.at(x, y),
        Cell::Occupied,
        "without a map: on the bed at ({x}, {y})"
    );
    let ((x, y), tol) = stop_point(
        (3.5, 0.0),
        near,
        None,
        &stop_params(),
        Some((&g, None)),
        &|_| true,
    );
    assert_eq!(g.at(x, y), Cell::Free, "({x}, {y})");
    let d = (x - near.0).hypot(y - near.1);
    assert!(
        d + tol <= 0.7 + 1e-4,
        "stops within the radius: {d} + {tol}"
    );
}

#[test]
fn a_target_whose_near_point_is_walled_off_is_stopped_at_from_the_end_of_its_box() {
    // A TV on the south wall (x in [1, 2], y in [0, 0.1]) above a couch that covers its whole
    // front and more (dilated: x in [0.75, 2.85], y up to 1.45). The robot saw it from the
    // couch's front: nothing navigable lies within reach of the nearest box point (1.6, 0.1);
    // past the couch's west end, within reach of the TV's own west end, the floor is free.
    let g = grid_60x40((-1.0, -0.5), |x, y| {
        y < 0.0 || ((0.75..=2.85).contains(&x) && y <= 1.45)
    });
    let (near, tv) = ((1.6, 0.1), ((1.0, 0.0), (2.0, 0.1)));
    let t = stop_params();
    let ((x, y), _) = stop_point((1.6, 2.0), near, None, &t, Some((&g, None)), &|_| true);
    assert_eq!(g.at(x, y), Cell::Occupied, "near point only: ({x}, {y})");
    let ((x, y), tol) = stop_point((1.6, 2.0), near, Some(tv), &t, Some((&g, None)), &|_| true);
    assert_eq!(g.at(x, y), Cell::Free, "({x}, {y})");
    assert!(x < 0.75, "west of the couch: ({x}, {y})");
    let d = (x - x.clamp(1.0, 2.0)).hypot(y - y.clamp(0.0, 0.1));
    assert!(
        d + tol <= 0.7 + 1e-4,
        "within the radius of the box: {d} + {tol}"
    );
}

/// The VLM's OK answer choosing candidate `choice` of a SELECT_CANDIDATE request.
fn chosen(request_id: u64, choice: i32) -> VlmAnswer {
    answer(
        request_id,
        vlm_kind::SELECT_CANDIDATE,
        answer_status::OK,
        choice,
    )
}

/// IntentNav between frontier 1 (2 m ahead) and frontier 2 (4 m left), its first question
/// answered at `at_ns` with the candidate for frontier `pick`: the ranker and the waypoint.
fn intentnav_answered(params: RankerParams, pick: u32, at_ns: u64) -> (Ranker, Waypoint) {
    let mut r = Ranker::new(params, Box::new(IntentNav::new(1.0)));
    r.on_task(&task(), 0);
    r.on_pose(pose(0.0, 0.0), 0);
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, 0.0, 4.0)], 0);
    let (req, cands) = requests(&r.take_out())[0].clone();
    let k = cands.iter().find(|c| c.ref_id == pick).expect("offered").id as i32;
    r.on_answer(&chosen(req.request_id, k), at_ns);
    let w = waypoints(&r.take_out())[0];
    (r, w)
}

#[test]
fn with_a_slow_vlm_a_robot_with_nothing_to_drive_heads_for_the_fallback_while_it_answers() {
    // `latency` is how long the first answer took; then the robot arrives and a new question
    // is asked with nothing to drive.
    let run = |latency_ns: u64| {
        let (mut r, first) = intentnav_answered(no_sweep(), 2, latency_ns);
        assert_eq!(first.ref_id, 2);
        let t = latency_ns + SEC / 2;
        r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(3, 0.0, -4.0)], t);
        r.on_status(&status(first.decision_id, planner_state::ARRIVED, 0.0), t);
        let out = r.take_out();
        let (req, cands) = requests(&out)[0].clone();
        let now = waypoints(&out);
        let third = cands.iter().find(|c| c.ref_id == 3).unwrap().id as i32;
        r.on_answer(&chosen(req.request_id, third), t + latency_ns);
        let then = waypoints(&r.take_out());
        (r, now, then)
    };
    // A second per answer: the nearest frontier at once, then the VLM's choice.
    let (r, now, then) = run(SEC);
    assert_eq!(
        now.iter()
            .map(|w| (w.ref_id, w.source.as_str()))
            .collect::<Vec<_>>(),
        vec![(1, "fallback")]
    );
    assert_eq!(then.iter().map(|w| w.ref_id).collect::<Vec<_>>(), vec![3]);
    assert_eq!(r.stats.interim_goals, 1);
    // Only the first question was waited for: no answer had shown the VLM slow yet.
    assert_eq!(r.summary()["waits_over_100ms"], 1);
    // Arriving while the question asked on the way is still out: on at once, then the answer.
    let (mut r, first) = intentnav_answered(no_sweep(), 2, SEC);
    let id = first.decision_id;
    r.on_status(&status(id, planner_state::DRIVING, 1.5), SEC);
    r.on_status(&status(id, planner_state::DRIVING, 0.4), 2 * SEC);
    let out = r.take_out();
    assert!(waypoints(&out).is_empty(), "{out:?}");
    let (req, cands) = requests(&out)[0].clone();
    r.on_status(&status(id, planner_state::ARRIVED, 0.0), 2 * SEC + SEC / 5);
    let now = waypoints(&r.take_out());
    assert_eq!(
        now.iter()
            .map(|w| (w.ref_id, w.source.as_str()))
            .collect::<Vec<_>>(),
        vec![(1, "fallback")],
        "the reached frontier is not the interim goal"
    );
    let k = cands.iter().find(|c| c.ref_id == 1).unwrap().id as i32;
    r.on_answer(&chosen(req.request_id, k), 3 * SEC);
    assert!(
        waypoints(&r.take_out()).is_empty(),
        "the VLM chose the frontier already driven: nothing new"
    );
    assert_eq!(
        r.summary()["waits_over_100ms"],
        1,
        "only the first question"
    );
    // Answers within the wait budget: the robot stands for the few milliseconds.
    let (r, now, then) = run(SEC / 100);
    assert!(now.is_empty(), "{now:?}");
    assert_eq!(then.iter().map(|w| w.ref_id).collect::<Vec<_>>(), vec![3]);
    assert_eq!(r.stats.interim_goals, 0);
    // Switched off: the slow answer is waited for (and counted).
    let off = RankerParams {
        drive_while_asking: false,
        ..no_sweep()
    };
    let (mut r, first) = intentnav_answered(off, 1, SEC);
    r.on_status(
        &status(first.decision_id, planner_state::ARRIVED, 0.0),
        SEC + SEC / 2,
    );
    assert!(waypoints(&r.take_out()).is_empty());
}

#[test]
fn a_frontier_beside_an_enclosed_pocket_is_offered_as_inner() {
    // Free floor around the robot; a 0.6 m × 0.6 m pocket behind furniture at x ≈ 2 m, and
    // unknown space from x = 4 m to the window's edge.
    let mut g = NavGrid::unknown(120, 60, 0.05, (-1.0, -1.5));
    for r in 0..60 {
        for c in 0..100 {
            g.set(c, r, Cell::Free);
        }
    }
    for r in 24..36 {
        for c in 56..68 {
            g.set(c, r, Cell::Unknown);
        }
        g.set(55, r, Cell::Occupied);
    }
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_sight_grid(g.clone());
    r.on_grid(g, 0);
    // (1.72, 0.0) is the pocket's edge, (3.98, 0.5) the open unknown's.
    r.on_frontiers(&[frontier(1, 1.72, 0.0), frontier(2, 3.98, 0.5)], SEC);
    let asked = requests(&r.take_out());
    let (_, cands) = asked
        .iter()
        .rfind(|(q, _)| q.kind == vlm_kind::SELECT_CANDIDATE)
        .expect("a candidate query");
    let flags = |ref_id| {
        cands
            .iter()
            .find(|c| c.ref_id == ref_id)
            .map(|c| c.flags)
            .expect("offered")
    };
    assert_eq!(flags(1), candidate_flag::INNER_FRONTIER, "{cands:?}");
    assert_eq!(flags(2), 0);
    // The pocket's area goes with it (144 cells of 0.05 m); the open unknown has none.
    let area = |ref_id| {
        cands
            .iter()
            .find(|c| c.ref_id == ref_id)
            .unwrap()
            .unknown_m2
    };
    assert!((area(1) - 0.36).abs() < 1e-4, "{}", area(1));
    assert_eq!(area(2), 0.0);
    assert_eq!(
        (
            r.stats.frontiers_offered > 0,
            r.stats.inner_frontiers_offered > 0
        ),
        (true, true)
    );
}

#[test]
fn the_frontier_being_driven_is_offered_as_the_current_goal_until_it_is_reached() {
    let mut r = started(Box::new(IntentNav::new(1.0)));
    r.on_frontiers(&[frontier(1, 2.0, 0.0), frontier(2, -3.0, 0.0)], 0);
    let asked = requests(&r.take_out());
    let (q, cands) = asked.last().expect("a candidate query");
    assert!(
        cands.iter().all(|c| c.flags == 0),
        "no course yet: {cands:?}"
    );
    // The VLM picks the candidate of frontier `ref_id`.
    let pick = |r: &mut Ranker, q: &VlmRequest, cands: &[VlmCandidate], ref_id, now_ns| {
        let id = cands.iter().find(|c| c.ref_id == ref_id).unwrap().id;
        let a = answer(
            q.request_id,
            vlm_kind::SELECT_CANDIDATE,
            answer_status::OK,
            id as i32,
        );
        r.on_answer(&a, now_ns);
    };
    pick(&mut r, q, cands, 2, SEC / 10);
    let w = waypoints(&r.take_out());
    assert_eq!(w.last().map(|w| w.ref_id), Some(2));
    let driving = w.last().unwrap().decision_id;
    r.on_status(&status(driving, planner_state::DRIVING, 3.0), SEC / 5);
    // The re-query period: the next question marks frontier 2, and only it.
    r.tick(6 * SEC);
    let asked = requests(&r.take_out());
    let (q, cands) = asked.last().expect("asked again");
    let flags =
        |cands: &[VlmCandidate], ref_id| cands.iter().find(|c| c.ref_id == ref_id).unwrap().flags;
    assert_eq!(flags(cands, 2), candidate_flag::CURRENT_GOAL, "{cands:?}");
    assert_eq!(flags(cands, 1), 0);
    // Kept, then reached: no course to keep.
    pick(&mut r, q, cands, 2, 6 * SEC + SEC / 10);
    let driving = waypoints(&r.take_out())
        .last()
        .map_or(driving, |w| w.decision_id);
    r.on_status(&status(driving, planner_state::ARRIVED, 0.0), 7 * SEC);
    r.tick(7 * SEC + 1);
    let asked = requests(&r.take_out());
    let (_, cands) = asked.last().expect("asked on arrival");
    assert!(cands.iter().all(|c| c.flags == 0), "{cands:?}");
}

#[test]
fn a_picture_above_a_bed_is_seen_over_the_bed_and_a_low_shelf_but_not_over_a_wardrobe() {
    // A 4 m × 3 m room of 0.1 m cells; a picture (z 1.4–1.9 m) on the north wall (y = 3)
    // above a bed whose cells fill x in [1.5, 2.5], y in [1.0, 2.9]. From the bed's foot the
    // line to the picture crosses the bed's cells.
    let mut g = NavGrid::unknown(40, 30, 0.1, (0.0, 0.0));
    for r in 0..30 {
        for c in 0..40 {
            let (x, y) = g.center_of(c, r);
            let bed = (1.5..2.5).contains(&x) && (1.0..2.9).contains(&y);
            g.set(c, r, if bed { Cell::Occupied } else { Cell::Free });
        }
    }
    let obj = |id, min: [f32; 3], max: [f32; 3]| crate::scene::Object {
        id,
        flags: 0,
        room: 1,
        label: String::new(),
        confidence: 0.9,
        count: 5,
        missed: 0,
        center: [
            (min[0] + max[0]) / 2.0,
            (min[1] + max[1]) / 2.0,
            (min[2] + max[2]) / 2.0,
        ],
        min,
        max,
        best_view_seq: 0,
        last_seen_ns: 0,
    };
    let picture = obj(7, [1.8, 2.95, 1.4], [2.2, 3.0, 1.9]);
    let scene = |target: &crate::scene::Object, other: crate::scene::Object| SceneView {
        objects: vec![target.clone(), other],
        ..SceneView::default()
    };
    let outline = Some(((1.8, 2.95), (2.2, 3.0)));
    let (near, foot) = ((2.0, 2.95), (2.0, 0.5));
    let flat = LookOver::default();
    assert!(
        !sees_object(&g, foot, near, outline, &flat),
        "flat map: the bed hides it"
    );
    let sees_over = |o: crate::scene::Object, camera_m: f32| {
        let over = looked_over(&scene(&picture, o), 7, camera_m);
        sees_object(&g, foot, near, outline, &over)
    };
    let bed = obj(3, [1.5, 1.0, 0.0], [2.5, 2.9, 0.6]);
    assert!(sees_over(bed.clone(), 0.88));
    // A wardrobe of 2 m there hides it; so does the bed for a camera so low (0.2 m) that the
    // ray is still below the bed's top (0.6 m) where the bed begins (at 0.5 m it is above).
    assert!(!sees_over(obj(3, [1.5, 1.0, 0.0], [2.5, 2.9, 2.0]), 0.88));
    assert!(sees_over(bed.clone(), 0.5));
    assert!(!sees_over(bed.clone(), 0.2));
    // A shelf 0.4 m deep against the wall under the picture, seen from 1.5 m: the ray climbs
    // from 0.88 m to 1.9 m and is at 1.5 m where the shelf's cells begin (0.1 m before its
    // box): over a 1.2 m shelf, not over a 1.6 m one.
    let mut shelf_grid = g.clone();
    for r in 0..30 {
        for c in 0..40 {
            let (x, y) = shelf_grid.center_of(c, r);
            let shelf = (1.5..2.5).contains(&x) && (2.5..2.9).contains(&y);
            shelf_grid.set(c, r, if shelf { Cell::Occupied } else { Cell::Free });
        }
    }
    let from = (2.0, 1.5);
    let sees_over_shelf = |top: f32| {
        let shelf = obj(3, [1.5, 2.5, 0.0], [2.5, 2.9, top]);
        let over = looked_over(&scene(&picture, shelf), 7, 0.88);
        sees_object(&shelf_grid, from, near, outline, &over)
    };
    assert!(sees_over_shelf(1.2));
    assert!(!sees_over_shelf(1.6));
    // A mirror (z 1.0–1.85 m) on the far face of a wall before the picture lets no ray through
    // the wall, though the ray is above its top near the picture.
    let mut walled = g.clone();
    for c in 0..40 {
        walled.set(c, 27, Cell::Occupied);
    }
    let mirror = obj(3, [1.5, 2.65, 1.0], [2.5, 2.7, 1.85]);
    let over = looked_over(&scene(&picture, mirror), 7, 0.88);
    assert!(over.boxes.is_empty());
    assert!(!sees_object(&walled, (2.0, 2.0), near, outline, &over));
    // A target lower than the bed (a cup on the floor behind it) is not seen over it.
    let cup = obj(7, [1.9, 2.9, 0.0], [2.0, 3.0, 0.1]);
    let over = looked_over(&scene(&cup, bed), 7, 0.88);
    assert!(!sees_object(
        &g,
        foot,
        (1.95, 2.9),
        Some(((1.9, 2.9), (2.0, 3.0))),
        &over
    ));
}
