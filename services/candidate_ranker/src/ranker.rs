//! The ranker's decision cycle, free of ports: inputs go in as plain values with the run time,
//! decisions come out as messages ([`Out`]). It owns what every policy shares: when a decision is
//! due (IntentNav trigger: 0.5 m to the goal or 5 s), the VLM bookkeeping (request ids, deadlines,
//! late and unknown answers, an absent VLM), target handling (§C.4, §A.9–A.10), and the counters.

use std::cell::Cell as StdCell;
use std::collections::VecDeque;

use ipc_types::{
    Frontier, MissionStatus, Name, Task, VlmAnswer, VlmCandidate, VlmRequest, Waypoint,
    answer_status, candidate_flag, candidate_kind, planner_state, vlm_flag, vlm_kind,
    waypoint_kind,
};
use tracing::{debug, info, warn};

use crate::candidates::{self, Candidate, distance_to};
use crate::geometry::Pose2;
use crate::grid::{Cell, DistanceField, FieldParams, NavGrid};
use crate::policy::{Choice, NearestFrontier, Plan, Policy, Query, Source, World};
use crate::scene::SceneView;
use crate::stats::{Stats, WAIT_THRESHOLD_S};
use crate::targets::{Stage, TargetParams, TargetTracker, navigable, own_room_test};

/// Answers whose latency sets the trigger's lead.
const LATENCY_MEMORY: usize = 16;

/// Parameters of the decision cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankerParams {
    /// Decide again when the planner reports less than this to the goal (§5.3.4: 0.5 m).
    pub trigger_remaining_m: f32,
    /// ... or this long after the last decision (§5.3.4: 5 s).
    pub requery_period_s: f32,
    /// The trigger distance grows to what the robot covers while an answer takes: the goal
    /// tolerance plus the approach speed times the upper quartile of the last answers' latency,
    /// so the answer lands before the robot stands at its goal (Table 5.4's budget assumes the
    /// robot never waits); at most this far (0 = the fixed trigger only).
    pub trigger_lead_max_m: f32,
    /// A VLM answer later than this is given up on.
    pub vlm_timeout_ms: u64,
    /// With nothing to drive, wait at most this long for an answer before taking the fallback.
    pub max_idle_wait_ms: u64,
    /// With a VLM slower than the 100 ms wait budget (the last answers' upper-quartile
    /// latency), a robot left with nothing to drive while a policy question is out (asked on
    /// arrival, NO_PATH or a given-up goal, or asked on the way and the goal reached first)
    /// heads for the nearest open frontier at once; the answer redirects it. A VLM answer
    /// takes about a second (SysNav §B.4: mean 1.15 s), which a standing robot spends waiting;
    /// driving meanwhile costs at most that second's distance when the answer points
    /// elsewhere. False, or a VLM within the budget: wait up to `max_idle_wait_ms`.
    pub drive_while_asking: bool,
    /// After this many consecutive timeouts the VLM counts as absent: fallbacks are taken at once
    /// (requests are still sent; any answer makes it present again).
    pub vlm_absent_after: u32,
    /// Goal tolerance of EXPLORE waypoints.
    pub explore_tolerance_m: f32,
    /// Goal tolerance of APPROACH_TARGET waypoints.
    pub approach_tolerance_m: f32,
    /// Least time between two distance fields.
    pub distance_period_ms: u64,
    /// The field is recomputed when the robot moved this far (or a new map arrived).
    pub distance_move_m: f32,
    /// A frontier the planner found no path to is not chosen again for this long.
    pub unreachable_block_s: f32,
    /// A frontier whose unknown side is an enclosed pocket of at most this area is offered as
    /// an inner frontier (app. A.6: unseen floor behind furniture, no way to another room; the
    /// scene graph's rooms use the same bound); 0 marks none.
    pub inner_pocket_max_m2: f32,
    /// Height of the robot's camera above the floor: what a target's stop sees over (set from
    /// the robot description).
    pub camera_height_m: f32,
    /// An EXPLORE waypoint that gets no 0.3 m closer for this long is given up.
    pub stuck_s: f32,
    /// Decide only once a task arrived (else explore from the start, without a target).
    pub wait_for_task: bool,
    /// An episode opens with a panoramic sweep in place (the 12-step sweep that opens IntentNav's
    /// episodes, §5.3): this many turns, each to the next of as many equally spaced headings,
    /// before the policy's first decision; 0 goes straight to the policy. Turning costs no
    /// path length, and the camera then has seen all around: a target near the start is found
    /// at once, and the first frontiers lie where nothing has been seen yet.
    pub opening_sweep_turns: u32,
    /// A sweep turn the planner has not finished in this long is given up (and so the sweep).
    pub sweep_turn_timeout_s: f32,
    pub field: FieldParams,
    pub target: TargetParams,
}

impl Default for RankerParams {
    fn default() -> Self {
        Self {
            trigger_remaining_m: 0.5,
            requery_period_s: 5.0,
            trigger_lead_max_m: 3.0,
            vlm_timeout_ms: 3000,
            max_idle_wait_ms: 1500,
            drive_while_asking: true,
            vlm_absent_after: 2,
            explore_tolerance_m: 0.25,
            approach_tolerance_m: 0.3,
            distance_period_ms: 500,
            distance_move_m: 0.5,
            unreachable_block_s: 20.0,
            inner_pocket_max_m2: 4.0,
            camera_height_m: 0.88,
            stuck_s: 15.0,
            wait_for_task: true,
            opening_sweep_turns: 4,
            sweep_turn_timeout_s: 6.0,
            field: FieldParams::default(),
            target: TargetParams::default(),
        }
    }
}

/// A message the ranker wants sent (the adapter stamps headers).
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    Waypoint(Waypoint),
    Request(Box<VlmRequest>, Vec<VlmCandidate>),
    /// The detected goal (`decision/goal`), world frame.
    Goal {
        x_m: f32,
        y_m: f32,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Owner {
    Policy,
    /// Verification stage 1 or 2 of an object.
    Target {
        object: u32,
        stage: u8,
    },
}

#[derive(Debug, Clone)]
struct Pending {
    query: Query,
    owner: Owner,
    issued_ns: u64,
    /// None: a held prefetch, no deadline until committed.
    deadline_ns: Option<u64>,
    fallback: Option<Choice>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Current {
    decision_id: u64,
    kind: u32,
    ref_id: u32,
    x_m: f32,
    y_m: f32,
    tolerance_m: f32,
}

/// How long the opening sweep's first turn waits for the planner's first status report (it
/// reports at its control rate, 20 Hz); a ranker without a planner sweeps after it.
const FIRST_STATUS_GRACE_S: f64 = 0.5;

/// The opening sweep in progress: where it turns, the heading it started from, the turns done
/// and the turn in flight (decision id, when it was published).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sweep {
    at: Option<(f32, f32, f32)>,
    turns_done: u32,
    turn: Option<(u64, u64)>,
}

/// A goal given up until `until_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Blocked {
    /// The frontier the goal was, when it was one (room policies' goals name rooms).
    frontier: Option<u32>,
    x_m: f32,
    y_m: f32,
    until_ns: u64,
}

impl Blocked {
    /// Goals this close to a blocked one are blocked with it.
    const RADIUS_M: f32 = 0.5;

    fn covers(&self, x_m: f32, y_m: f32) -> bool {
        (self.x_m - x_m).hypot(self.y_m - y_m) < Self::RADIUS_M
    }
}

const MS: u64 = 1_000_000;
const S: f64 = 1e9;
/// Request ids remembered after they were given up on, to tell late answers from unknown ones.
const EXPIRED_MEMORY: usize = 256;

/// The candidate ranker.
pub struct Ranker {
    p: RankerParams,
    policy: Box<dyn Policy>,
    policy_name: &'static str,
    tracker: TargetTracker,
    task: Option<Task>,
    episode_start_ns: u64,
    robot: Option<Pose2>,
    frontiers: Vec<Frontier>,
    grid: Option<NavGrid>,
    /// The same window at the map's resolution, undilated: what a line of sight crosses.
    sight: Option<NavGrid>,
    grid_fresh: bool,
    field: Option<DistanceField>,
    field_ns: u64,
    field_at: (f32, f32),
    scene: SceneView,
    status: Option<MissionStatus>,
    current: Option<Current>,
    triggered_for: u64,
    last_plan_ns: u64,
    force_decision: bool,
    pending: Vec<Pending>,
    expired: VecDeque<u64>,
    /// Requests given up on before their deadline: if no answer comes by then, they count as
    /// timeouts (evidence that the VLM is absent).
    watch: Vec<(u64, u64)>,
    ids: StdCell<u64>,
    next_decision: u64,
    vlm_available: bool,
    consecutive_timeouts: u32,
    idle_since: Option<u64>,
    /// Latencies of the last policy answers that were not prefetched, seconds, and their upper
    /// quartile (kept with them: the trigger reads it at every status report).
    answer_latency_s: VecDeque<f64>,
    latency_q75_s: f32,
    /// The last remaining distance of the current decision and when it came, and the speed at
    /// which it shrinks (smoothed), for the latency lead of the trigger.
    approach: (u64, f32, u64),
    approach_mps: f32,
    last_publish_ns: u64,
    arrived_for: u64,
    /// Progress towards the current waypoint: its decision, the least remaining path so far, and
    /// when it last shrank by the progress step.
    progress: (u64, f64, u64),
    /// Goals given up (no path, no progress, reached without the frontier going): the frontier
    /// id and the goal position, until when. Policies that choose rooms name a room, not a
    /// frontier, so a goal is also refused by where it is.
    blocked: Vec<Blocked>,
    pursuing: Option<u32>,
    stopped: bool,
    sweep: Option<Sweep>,
    out: Vec<Out>,
    pub stats: Stats,
}

impl Ranker {
    /// A ranker deciding with `policy`.
    pub fn new(p: RankerParams, policy: Box<dyn Policy>) -> Self {
        let policy_name = policy.name();
        Self {
            p,
            policy,
            policy_name,
            tracker: TargetTracker::new(p.target),
            task: None,
            episode_start_ns: 0,
            robot: None,
            frontiers: Vec::new(),
            grid: None,
            sight: None,
            grid_fresh: false,
            field: None,
            field_ns: 0,
            field_at: (f32::NAN, f32::NAN),
            scene: SceneView::default(),
            status: None,
            current: None,
            triggered_for: 0,
            last_plan_ns: 0,
            force_decision: false,
            pending: Vec::new(),
            expired: VecDeque::new(),
            watch: Vec::new(),
            ids: StdCell::new(0),
            next_decision: 0,
            vlm_available: true,
            consecutive_timeouts: 0,
            idle_since: None,
            answer_latency_s: VecDeque::new(),
            latency_q75_s: 0.0,
            approach: (0, 0.0, 0),
            approach_mps: 0.0,
            last_publish_ns: 0,
            arrived_for: 0,
            progress: (0, f64::INFINITY, 0),
            blocked: Vec::new(),
            pursuing: None,
            stopped: false,
            sweep: None,
            out: Vec::new(),
            stats: Stats {
                policy: policy_name.to_owned(),
                ..Stats::default()
            },
        }
    }

    /// Messages produced since the last call.
    pub fn take_out(&mut self) -> Vec<Out> {
        std::mem::take(&mut self.out)
    }

    /// The summary for `ranker.json`.
    pub fn summary(&self) -> serde_json::Value {
        let mut s = self.stats.clone();
        s.targets_dropped = u64::from(self.tracker.dropped);
        s.summary()
    }

    /// The robot pose, once a valid one arrived.
    pub fn robot(&self) -> Option<Pose2> {
        self.robot
    }

    // ----- inputs -----

    /// A task; a new episode id resets every decision state.
    pub fn on_task(&mut self, t: &Task, now_ns: u64) {
        if self.task.is_some_and(|old| old.episode_id == t.episode_id) {
            self.task = Some(*t);
            return;
        }
        info!(episode = t.episode_id, target = %t.target, instruction = %t.instruction, "new task");
        self.task = Some(*t);
        self.episode_start_ns = now_ns;
        self.tracker.clear();
        self.policy.reset();
        for pend in std::mem::take(&mut self.pending) {
            self.remember_expired(pend.query.request_id);
        }
        self.watch.clear();
        self.current = None;
        self.pursuing = None;
        self.stopped = false;
        self.blocked.clear();
        self.idle_since = None;
        self.force_decision = true;
        self.sweep = (self.p.opening_sweep_turns > 0).then_some(Sweep {
            at: None,
            turns_done: 0,
            turn: None,
        });
        self.step(now_ns);
    }

    /// Odometry; non-finite poses are ignored.
    pub fn on_pose(&mut self, pose: Option<Pose2>, now_ns: u64) {
        match pose {
            Some(p) => self.robot = Some(p),
            None => debug!("non-finite pose ignored"),
        }
        self.step(now_ns);
    }

    /// A frontier list.
    pub fn on_frontiers(&mut self, f: &[Frontier], now_ns: u64) {
        self.frontiers.clear();
        self.frontiers.extend_from_slice(f);
        self.step(now_ns);
    }

    /// The latest map's window at its own resolution with obstacles undilated (for lines of
    /// sight; comes with every [`Self::on_grid`]).
    pub fn on_sight_grid(&mut self, g: NavGrid) {
        self.sight = Some(g);
    }

    /// A navigation grid window of the latest map.
    pub fn on_grid(&mut self, g: NavGrid, now_ns: u64) {
        self.grid = Some(g);
        self.grid_fresh = true;
        self.step(now_ns);
    }

    /// A scene-graph revision.
    pub fn on_scene(&mut self, scene: SceneView, now_ns: u64) {
        self.scene = scene;
        if let Some(robot) = self.robot {
            let before: Vec<(u32, Stage)> =
                self.tracker.all().iter().map(|h| (h.id, h.stage)).collect();
            self.tracker
                .observe(&self.scene, &robot, self.grid.as_ref(), self.field.as_ref());
            for h in self.tracker.all() {
                let was = before.iter().find(|(id, _)| *id == h.id).map(|(_, s)| *s);
                if h.stage == Stage::Accepted && was != Some(Stage::Accepted) {
                    self.stats.targets_accepted += 1;
                    info!(object = h.id, label = %h.label, "target hypothesis accepted");
                }
            }
        }
        if (self.task.is_some() || !self.p.wait_for_task)
            && self.robot.is_some()
            && self.pursuing.is_none()
            && !self.stopped
            && self.sweep.is_none()
            && let Some(plan) = self.with_world(now_ns, |p, w| p.on_scene(w))
        {
            self.apply(plan, now_ns);
        }
        self.step(now_ns);
    }

    /// The planner's state.
    pub fn on_status(&mut self, s: &MissionStatus, now_ns: u64) {
        if let Some(cur) = self.current
            && s.decision_id == cur.decision_id
        {
            if s.state == planner_state::NO_PATH && cur.kind == waypoint_kind::EXPLORE {
                self.block(cur, now_ns);
                self.force_decision = true;
            }
            if s.state == planner_state::NO_PATH
                && matches!(
                    cur.kind,
                    waypoint_kind::APPROACH_TARGET | waypoint_kind::STOP_AT_TARGET
                )
                && self.pursuing == Some(cur.ref_id)
                && let Some(h) = self.tracker.get_mut(cur.ref_id)
            {
                // Exploring on may open a way (or show the target from elsewhere); its stage is
                // kept, so a confirmed target is stopped at as soon as it is tried again.
                h.retry_at_ns = now_ns + (self.p.unreachable_block_s as f64 * S) as u64;
                self.stats.targets_unreachable += 1;
                warn!(
                    object = cur.ref_id,
                    retry_s = self.p.unreachable_block_s,
                    "no path to the target; exploring on and trying again later"
                );
            }
            if s.state == planner_state::DRIVING && cur.kind == waypoint_kind::EXPLORE {
                self.watch_progress(cur, f64::from(s.remaining_m), now_ns);
            }
            if s.state == planner_state::DRIVING && s.remaining_m.is_finite() {
                self.track_approach(cur.decision_id, s.remaining_m, now_ns);
            }
            if s.state == planner_state::STOPPED_AT_TARGET && !self.stopped {
                self.stopped = true;
                self.stats.stopped_at_object = Some(cur.ref_id);
                info!(object = cur.ref_id, "stopped at the target");
            }
        }
        self.status = Some(*s);
        self.step(now_ns);
    }

    /// A VLM answer; unknown, late and malformed answers are counted and never acted on.
    pub fn on_answer(&mut self, a: &VlmAnswer, now_ns: u64) {
        let Some(i) = self
            .pending
            .iter()
            .position(|p| p.query.request_id == a.request_id)
        else {
            if self.expired.contains(&a.request_id) {
                self.stats.vlm_answers_late += 1;
                self.watch.retain(|(id, _)| *id != a.request_id);
                self.vlm_available = true;
                self.consecutive_timeouts = 0;
                debug!(request = a.request_id, "late VLM answer ignored");
            } else {
                self.stats.vlm_answers_unknown += 1;
                debug!(
                    request = a.request_id,
                    "answer to an unknown request ignored"
                );
            }
            return;
        };
        if !self.vlm_available {
            info!("VLM answers again");
        }
        self.vlm_available = true;
        self.consecutive_timeouts = 0;
        let pend = self.pending.remove(i);
        self.remember_expired(pend.query.request_id);
        if pend.owner == Owner::Policy && a.prefetched == 0 {
            self.answer_latency_s
                .push_back(now_ns.saturating_sub(pend.issued_ns) as f64 / S);
            while self.answer_latency_s.len() > LATENCY_MEMORY {
                self.answer_latency_s.pop_front();
            }
            let mut l: Vec<f64> = self.answer_latency_s.iter().copied().collect();
            l.sort_by(f64::total_cmp);
            self.latency_q75_s = l[((l.len() - 1) as f64 * 0.75).round() as usize] as f32;
        }
        let choice = if a.kind != pend.query.kind {
            self.stats.vlm_answers_invalid += 1;
            warn!(
                request = a.request_id,
                kind = a.kind,
                "answer of another kind; fallback"
            );
            None
        } else if a.status == answer_status::OK {
            self.stats.vlm_answers_ok += 1;
            Some(a.choice)
        } else {
            *self
                .stats
                .vlm_answers_not_ok
                .entry(status_name(a.status).to_owned())
                .or_default() += 1;
            debug!(request = a.request_id, status = status_name(a.status), reason = %a.reason, "VLM gave no usable answer");
            None
        };
        self.resolve(pend, choice, a.prefetched != 0, now_ns);
        self.step(now_ns);
    }

    /// Time passes (the adapter's timer): deadlines, the 5 s trigger.
    pub fn tick(&mut self, now_ns: u64) {
        self.step(now_ns);
    }

    // ----- the cycle -----

    fn step(&mut self, now_ns: u64) {
        self.blocked.retain(|b| b.until_ns > now_ns);
        self.update_field(now_ns);
        self.expire(now_ns);
        if (self.task.is_none() && self.p.wait_for_task) || self.robot.is_none() {
            return;
        }
        if self.target_step(now_ns) {
            // A target being handled ends the opening sweep.
            self.sweep = None;
            return;
        }
        if self.sweep_step(now_ns) {
            return;
        }
        let idle = self.idle();
        if idle && let Some(cur) = self.current {
            self.note_arrival(cur, now_ns);
        }
        let waiting = self.policy_query_in_flight();
        if idle && waiting && self.idle_since.is_none() {
            // Arrived (or stopped short) while the question asked on the way is still out.
            self.idle_since = Some(now_ns);
            self.drive_interim(now_ns);
        }
        if self.decision_due(now_ns, idle, waiting) {
            self.force_decision = false;
            self.last_plan_ns = now_ns;
            let plan = self.with_world(now_ns, |p, w| p.plan(w));
            self.apply(plan, now_ns);
        }
    }

    /// Drives the opening sweep; true while it holds the robot. A target being handled ends it.
    fn sweep_step(&mut self, now_ns: u64) -> bool {
        let Some(mut sw) = self.sweep else {
            return false;
        };
        let Some(robot) = self.robot else {
            return true;
        };
        if self.pursuing.is_some() || self.stopped {
            self.sweep = None;
            return false;
        }
        if sw.turns_done == 0 {
            match self.status {
                // The first turn waits for the planner's first report: a ranker restarted into
                // an episode underway learns from it that the robot has looked around already,
                // and a turn published before it would take that report's place.
                None if sw.turn.is_none()
                    && (now_ns.saturating_sub(self.episode_start_ns) as f64)
                        < FIRST_STATUS_GRACE_S * S =>
                {
                    return true;
                }
                // The planner drives a decision this process never made (heard before the task,
                // or after a first turn published when no report came in the grace).
                Some(s) if s.decision_id > self.next_decision => {
                    info!(
                        decision = s.decision_id,
                        "the planner drives an earlier ranker's decision; no opening sweep"
                    );
                    self.sweep = None;
                    self.force_decision = true;
                    return false;
                }
                _ => {}
            }
        }
        if let Some((id, since)) = sw.turn {
            // A turn is done when the planner faces its heading (ARRIVED) or cannot (NO_PATH).
            let finished = self.status.is_some_and(|s| {
                s.decision_id == id
                    && matches!(s.state, planner_state::ARRIVED | planner_state::NO_PATH)
            });
            let late =
                now_ns.saturating_sub(since) as f64 >= f64::from(self.p.sweep_turn_timeout_s) * S;
            if late {
                warn!(
                    decision = id,
                    turns = sw.turns_done,
                    "sweep turn not finished in time; sweep ends"
                );
                sw.turns_done = self.p.opening_sweep_turns;
            } else if !finished {
                return true;
            } else {
                sw.turns_done += 1;
            }
        }
        if sw.turns_done >= self.p.opening_sweep_turns {
            info!(turns = sw.turns_done, "opening sweep done");
            self.sweep = None;
            self.force_decision = true;
            return false;
        }
        let (x, y, yaw0) = *sw.at.get_or_insert((robot.x_m, robot.y_m, robot.yaw_rad));
        let n = self.p.opening_sweep_turns as f32;
        let yaw =
            crate::geometry::wrap(yaw0 + std::f32::consts::TAU * (sw.turns_done + 1) as f32 / n);
        let c = Choice {
            x_m: x,
            y_m: y,
            kind: waypoint_kind::EXPLORE,
            ref_id: 0,
            source: Source::Geometric,
            why: "opening sweep",
        };
        let tolerance = self.p.explore_tolerance_m.max(0.5);
        self.publish_waypoint(c, tolerance, yaw, now_ns);
        self.stats.sweep_turns += 1;
        // What the policy would ask first is asked during the last turn: late enough to
        // see what the sweep saw, early enough to be answered when it ends.
        if sw.turns_done + 1 == self.p.opening_sweep_turns
            && let Some(plan) = self.with_world(now_ns, |p, w| p.ahead(w))
        {
            self.apply_ahead(plan, now_ns);
        }
        sw.turn = self.current.map(|cur| (cur.decision_id, now_ns));
        self.sweep = Some(sw);
        true
    }

    fn update_field(&mut self, now_ns: u64) {
        let (Some(robot), Some(grid)) = (self.robot, self.grid.as_ref()) else {
            return;
        };
        let moved = (robot.x_m - self.field_at.0).hypot(robot.y_m - self.field_at.1);
        let due = self.field.is_none()
            || now_ns.saturating_sub(self.field_ns) >= self.p.distance_period_ms * MS;
        if due && (self.grid_fresh || moved.is_nan() || moved >= self.p.distance_move_m) {
            self.field = Some(DistanceField::compute(
                grid.clone(),
                self.p.field,
                robot.x_m,
                robot.y_m,
            ));
            self.field_ns = now_ns;
            self.field_at = (robot.x_m, robot.y_m);
            self.grid_fresh = false;
            self.stats.distance_fields += 1;
        }
    }

    /// Blocks the goal of `cur` for `unreachable_block_s`.
    fn block(&mut self, cur: Current, now_ns: u64) {
        let frontier = self
            .frontiers
            .iter()
            .any(|f| {
                f.id == cur.ref_id
                    && (f.center_x_m as f32 - cur.x_m).hypot(f.center_y_m as f32 - cur.y_m)
                        < Blocked::RADIUS_M
            })
            .then_some(cur.ref_id);
        self.blocked.push(Blocked {
            frontier,
            x_m: cur.x_m,
            y_m: cur.y_m,
            until_ns: now_ns + (self.p.unreachable_block_s as f64 * S) as u64,
        });
    }

    /// Gives up an EXPLORE waypoint the robot has driven towards for `stuck_s` without getting
    /// 0.3 m closer: whatever holds it there (a blocked passage, a goal that moves with the map),
    /// waiting longer does not help; the frontier is blocked like an unreachable one.
    fn watch_progress(&mut self, cur: Current, remaining_m: f64, now_ns: u64) {
        const STEP_M: f64 = 0.3;
        if self.progress.0 != cur.decision_id {
            self.progress = (cur.decision_id, remaining_m, now_ns);
            return;
        }
        if remaining_m.is_finite() && remaining_m < self.progress.1 - STEP_M {
            self.progress.1 = remaining_m;
            self.progress.2 = now_ns;
            return;
        }
        if !self.progress.1.is_finite() && remaining_m.is_finite() {
            self.progress.1 = remaining_m;
        }
        if now_ns.saturating_sub(self.progress.2) as f64 >= self.p.stuck_s as f64 * S {
            warn!(
                decision = cur.decision_id,
                frontier = cur.ref_id,
                remaining_m,
                "no progress towards the waypoint; giving it up"
            );
            self.stats.stuck_waypoints += 1;
            self.block(cur, now_ns);
            self.force_decision = true;
            // Count afresh from here, whatever comes next.
            self.progress = (cur.decision_id, remaining_m, now_ns);
        }
    }

    /// A reached frontier is not chosen again for a while: the mapper may keep it when the
    /// space behind it cannot be seen from there.
    fn note_arrival(&mut self, cur: Current, now_ns: u64) {
        if cur.kind != waypoint_kind::EXPLORE || self.arrived_for == cur.decision_id {
            return;
        }
        self.arrived_for = cur.decision_id;
        let at_frontier = self.frontiers.iter().any(|f| {
            f.id == cur.ref_id
                && (f.center_x_m as f32 - cur.x_m).hypot(f.center_y_m as f32 - cur.y_m) < 0.5
        });
        if at_frontier {
            self.block(cur, now_ns);
        }
    }

    /// With a VLM slower than the wait budget, sends the robot that has nothing to drive while
    /// a policy question is out on towards the nearest open frontier (`drive_while_asking`).
    fn drive_interim(&mut self, now_ns: u64) {
        let slow = f64::from(self.latency_q75_s) > WAIT_THRESHOLD_S;
        if !(self.p.drive_while_asking && slow && self.vlm_available)
            || self.pursuing.is_some()
            || self.stopped
            || self.sweep.is_some()
        {
            return;
        }
        let nearest = NearestFrontier::new(0.0);
        let Some(fb) = self.with_world(now_ns, |_, w| nearest.choose(w, Source::Fallback)) else {
            return;
        };
        self.stats.interim_goals += 1;
        self.publish(
            Choice {
                why: "driven while the VLM answers",
                ..fb
            },
            now_ns,
        );
    }

    fn policy_query_in_flight(&self) -> bool {
        self.pending
            .iter()
            .any(|p| p.owner == Owner::Policy && p.deadline_ns.is_some())
    }

    /// True when the robot has nothing to drive: no goal, or the goal is reached or unreachable.
    fn idle(&self) -> bool {
        let Some(cur) = self.current else {
            return true;
        };
        if cur.kind == waypoint_kind::HOLD {
            return true;
        }
        if let Some(s) = self.status
            && s.decision_id == cur.decision_id
            && matches!(
                s.state,
                planner_state::ARRIVED | planner_state::NO_PATH | planner_state::STOPPED_AT_TARGET
            )
        {
            return true;
        }
        self.robot
            .is_some_and(|r| r.dist_to(cur.x_m, cur.y_m) <= cur.tolerance_m)
    }

    /// How fast the remaining distance of the current decision shrinks, smoothed over the
    /// planner's status reports at least 0.2 s apart (a replanned, longer path counts as 0).
    fn track_approach(&mut self, decision: u64, remaining_m: f32, now_ns: u64) {
        let (d, r0, t0) = self.approach;
        if d != decision {
            self.approach = (decision, remaining_m, now_ns);
            return;
        }
        let dt = now_ns.saturating_sub(t0) as f64 / S;
        if dt < 0.2 {
            return;
        }
        let v = (((r0 - remaining_m) as f64 / dt) as f32).clamp(0.0, 3.0);
        self.approach_mps = if self.approach_mps == 0.0 {
            v
        } else {
            0.5 * self.approach_mps + 0.5 * v
        };
        self.approach = (decision, remaining_m, now_ns);
    }

    /// The remaining distance below which a decision is due: the fixed trigger, or the
    /// tolerance plus what the robot covers during an answer's upper-quartile latency.
    fn trigger_m(&self) -> f32 {
        let base = self.p.trigger_remaining_m;
        if self.p.trigger_lead_max_m <= 0.0 || self.answer_latency_s.is_empty() {
            return base;
        }
        let lead = self.p.explore_tolerance_m + self.approach_mps * self.latency_q75_s;
        base.max(lead.min(self.p.trigger_lead_max_m))
    }

    fn decision_due(&mut self, now_ns: u64, idle: bool, waiting: bool) -> bool {
        if self.stopped || waiting {
            return false;
        }
        if idle || self.force_decision {
            return true;
        }
        if let (Some(cur), Some(s)) = (self.current, self.status)
            && s.decision_id == cur.decision_id
            && s.remaining_m.is_finite()
            && s.remaining_m < self.trigger_m()
            && self.triggered_for != cur.decision_id
        {
            self.triggered_for = cur.decision_id;
            return true;
        }
        now_ns.saturating_sub(self.last_plan_ns) as f64 >= self.p.requery_period_s as f64 * S
    }

    fn candidates(&self, now_ns: u64) -> Vec<Candidate> {
        let Some(robot) = self.robot else {
            return Vec::new();
        };
        let frontiers: Vec<Frontier> = self
            .frontiers
            .iter()
            .filter(|f| {
                !self.blocked.iter().any(|b| {
                    b.frontier == Some(f.id) || b.covers(f.center_x_m as f32, f.center_y_m as f32)
                })
            })
            .copied()
            .collect();
        let mut out = candidates::build(
            &robot,
            self.field.as_ref(),
            &frontiers,
            &self.tracker.options(now_ns),
        );
        if let Some(sight) = self
            .sight
            .as_ref()
            .filter(|_| self.p.inner_pocket_max_m2 > 0.0)
        {
            let cell_m2 = sight.resolution_m * sight.resolution_m;
            let max_cells = (self.p.inner_pocket_max_m2 / cell_m2).round() as usize;
            // The frontier's point lies on free floor at the edge of the unknown: three cells
            // reach past the edge cells it was built from.
            for c in out
                .iter_mut()
                .filter(|c| c.kind == candidate_kind::FRONTIER)
            {
                if let Some(cells) = sight.enclosed_unknown_pocket(c.x_m, c.y_m, 3, max_cells) {
                    c.flags |= candidate_flag::INNER_FRONTIER;
                    c.unknown_m2 = cells as f32 * cell_m2;
                }
            }
        }
        // The goal being driven, while it is still being driven: the VLM weighs its course
        // against the other options (IntentNav's directional intent, §5.2.4).
        if !self.idle()
            && let Some(cur) = self.current
        {
            let kind = match cur.kind {
                waypoint_kind::EXPLORE => Some(candidate_kind::FRONTIER),
                waypoint_kind::APPROACH_TARGET => Some(candidate_kind::TARGET),
                _ => None,
            };
            if let Some(c) = out
                .iter_mut()
                .find(|c| Some(c.kind) == kind && c.ref_id == cur.ref_id)
            {
                c.flags |= candidate_flag::CURRENT_GOAL;
            }
        }
        out
    }

    fn with_world<R>(&mut self, now_ns: u64, f: impl FnOnce(&mut dyn Policy, &World) -> R) -> R {
        let cands = self.candidates(now_ns);
        self.stats.candidates_offered_max =
            self.stats.candidates_offered_max.max(cands.len() as u64);
        for c in cands.iter().filter(|c| c.kind == candidate_kind::FRONTIER) {
            self.stats.frontiers_offered += 1;
            if c.flags & candidate_flag::INNER_FRONTIER != 0 {
                self.stats.inner_frontiers_offered += 1;
            }
        }
        let arrived = self.idle();
        let robot = self.robot.unwrap_or(Pose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        });
        let w = World {
            now_ns,
            robot,
            candidates: &cands,
            field: self.field.as_ref(),
            scene: &self.scene,
            elapsed_s: (now_ns.saturating_sub(self.episode_start_ns) as f64 / S) as f32,
            budget_s: self.task.map_or(0.0, |t| t.max_time_s),
            arrived,
            current_ref: self.current.map(|c| c.ref_id),
            ids: &self.ids,
        };
        f(self.policy.as_mut(), &w)
    }

    /// A plan from [`Policy::ahead`]: its questions are sent and nothing is driven (the sweep
    /// holds the robot); an `Ask`'s fallback stays with its question, for an answer still
    /// missing `max_idle_wait_ms` after its commit.
    fn apply_ahead(&mut self, plan: Plan, now_ns: u64) {
        match plan {
            Plan::Ask { query, fallback } => self.send(query, Owner::Policy, fallback, now_ns),
            Plan::Control { query, then } => {
                self.apply(
                    Plan::Control {
                        query,
                        then: Box::new(Plan::Keep),
                    },
                    now_ns,
                );
                self.apply_ahead(*then, now_ns);
            }
            Plan::Go(_) | Plan::Keep | Plan::Hold => {}
        }
    }

    fn apply(&mut self, plan: Plan, now_ns: u64) {
        if self.pursuing.is_some() || self.stopped {
            // A target is being handled; exploration decisions wait.
            return;
        }
        match plan {
            Plan::Go(c)
                if c.kind == waypoint_kind::EXPLORE
                    && self.blocked.iter().any(|b| b.covers(c.x_m, c.y_m)) =>
            {
                // The policy chose a goal given up a moment ago (a room's goal it cannot know is
                // unreachable): the nearest open frontier instead, else stand.
                match self
                    .candidates(now_ns)
                    .into_iter()
                    .find(|k| k.kind == candidate_kind::FRONTIER)
                {
                    Some(k) => {
                        self.stats.fallbacks += 1;
                        self.publish(
                            Choice::explore(&k, Source::Fallback, "the policy's goal is blocked"),
                            now_ns,
                        );
                    }
                    None => self.apply(Plan::Hold, now_ns),
                }
            }
            Plan::Go(c) => self.publish(c, now_ns),
            Plan::Ask { query, fallback } => {
                let prefetch = query.flags & vlm_flag::PREFETCH != 0;
                self.send(query, Owner::Policy, fallback, now_ns);
                if prefetch {
                    // Asked ahead of need: the robot goes on with the geometric plan meanwhile.
                    if let Some(go) = fallback {
                        self.publish(go, now_ns);
                    }
                } else if self.idle() && !self.vlm_available {
                    // The VLM is absent: do not keep the robot standing; the answer may still come.
                    if let Some(fb) = fallback {
                        self.stats.fallbacks += 1;
                        self.publish(fb, now_ns);
                    }
                } else if self.idle() {
                    self.drive_interim(now_ns);
                }
            }
            Plan::Control { query, then } => {
                let id = query.request_id;
                if query.flags & vlm_flag::DISCARD != 0 {
                    self.pending.retain(|p| p.query.request_id != id);
                    self.remember_expired(id);
                } else if let Some(p) = self.pending.iter_mut().find(|p| p.query.request_id == id) {
                    p.deadline_ns = Some(now_ns + self.p.vlm_timeout_ms * MS);
                    p.issued_ns = now_ns;
                }
                let (req, cands) = self.request(&query, 0, now_ns);
                self.out.push(Out::Request(Box::new(req), cands));
                self.apply(*then, now_ns);
            }
            Plan::Keep => {}
            Plan::Hold => {
                if self.idle() && self.current.is_none_or(|c| c.kind != waypoint_kind::HOLD) {
                    let r = self.robot.expect("decisions need a pose");
                    self.publish(
                        Choice {
                            x_m: r.x_m,
                            y_m: r.y_m,
                            kind: waypoint_kind::HOLD,
                            ref_id: 0,
                            source: Source::Geometric,
                            why: "no candidate left",
                        },
                        now_ns,
                    );
                }
            }
        }
    }

    fn request(&self, q: &Query, image_seq: u64, now_ns: u64) -> (VlmRequest, Vec<VlmCandidate>) {
        let t = self.task.unwrap_or_default();
        let r = self.robot.unwrap_or(Pose2 {
            x_m: f32::NAN,
            y_m: f32::NAN,
            yaw_rad: f32::NAN,
        });
        let cands: Vec<VlmCandidate> = q.candidates.iter().map(Candidate::to_wire).collect();
        let req = VlmRequest {
            request_id: q.request_id,
            kind: q.kind,
            flags: q.flags,
            graph_revision: self.scene.revision,
            image_seq,
            target: t.target,
            attribute: t.attribute,
            relation: t.relation,
            relation_object: t.relation_object,
            instruction: t.instruction,
            subject_id: q.subject_id,
            current_room: self.scene.current_room,
            robot_x_m: r.x_m,
            robot_y_m: r.y_m,
            robot_yaw_rad: r.yaw_rad,
            elapsed_s: (now_ns.saturating_sub(self.episode_start_ns) as f64 / S) as f32,
            deadline_ms: self.p.vlm_timeout_ms as u32,
            count: cands.len() as u32,
            ..VlmRequest::default()
        };
        (req, cands)
    }

    fn send(&mut self, query: Query, owner: Owner, fallback: Option<Choice>, now_ns: u64) {
        let image_seq = match owner {
            Owner::Target { object, .. } => self.tracker.get(object).map_or(0, |h| h.best_view_seq),
            Owner::Policy => 0,
        };
        let (req, cands) = self.request(&query, image_seq, now_ns);
        *self
            .stats
            .vlm_requests
            .entry(kind_name(query.kind).to_owned())
            .or_default() += 1;
        debug!(
            request = query.request_id,
            kind = kind_name(query.kind),
            candidates = cands.len(),
            "VLM request"
        );
        self.out.push(Out::Request(Box::new(req), cands));
        let deadline =
            (query.flags & vlm_flag::PREFETCH == 0).then(|| now_ns + self.p.vlm_timeout_ms * MS);
        if owner == Owner::Policy && deadline.is_some() && self.idle_since.is_none() && self.idle()
        {
            self.idle_since = Some(now_ns);
        }
        self.pending.push(Pending {
            query,
            owner,
            issued_ns: now_ns,
            deadline_ns: deadline,
            fallback,
        });
    }

    fn remember_expired(&mut self, id: u64) {
        self.expired.push_back(id);
        while self.expired.len() > EXPIRED_MEMORY {
            self.expired.pop_front();
        }
    }

    /// Gives up on requests past their deadline, or on policy requests the idle robot has waited
    /// for long enough.
    fn expire(&mut self, now_ns: u64) {
        let idle = self.current.is_none() || self.idle();
        let before = self.watch.len();
        self.watch.retain(|(_, deadline)| *deadline > now_ns);
        for _ in self.watch.len()..before {
            self.note_timeout();
        }
        let mut i = 0;
        while i < self.pending.len() {
            let p = &self.pending[i];
            let timed_out = p.deadline_ns.is_some_and(|d| now_ns >= d);
            let impatient = p.deadline_ns.is_some()
                && idle
                && match p.owner {
                    Owner::Policy => {
                        p.fallback.is_some()
                            && (!self.vlm_available
                                || now_ns.saturating_sub(p.issued_ns)
                                    >= self.p.max_idle_wait_ms * MS)
                    }
                    Owner::Target { .. } => !self.vlm_available,
                };
            if !(timed_out || impatient) {
                i += 1;
                continue;
            }
            let pend = self.pending.remove(i);
            self.remember_expired(pend.query.request_id);
            if timed_out {
                self.note_timeout();
            } else if let Some(d) = pend.deadline_ns {
                self.watch.push((pend.query.request_id, d));
            }
            debug!(
                request = pend.query.request_id,
                timed_out, "VLM request given up"
            );
            self.resolve(pend, None, false, now_ns);
        }
    }

    fn note_timeout(&mut self) {
        self.stats.vlm_timeouts += 1;
        self.consecutive_timeouts += 1;
        if self.vlm_available && self.consecutive_timeouts >= self.p.vlm_absent_after {
            warn!(
                timeouts = self.consecutive_timeouts,
                "no VLM answers; deciding geometrically until one comes"
            );
            self.vlm_available = false;
        }
    }

    fn resolve(&mut self, pend: Pending, choice: Option<i32>, prefetched: bool, now_ns: u64) {
        match pend.owner {
            Owner::Policy => {
                if self.pursuing.is_some() || self.stopped {
                    return;
                }
                let mut plan = self.with_world(now_ns, |p, w| p.on_answer(w, &pend.query, choice));
                if let Plan::Go(c) = &mut plan {
                    if c.source == Source::Fallback {
                        self.stats.fallbacks += 1;
                    }
                    if prefetched && c.source == Source::Vlm {
                        c.source = Source::Prefetch;
                    }
                }
                self.apply(plan, now_ns);
            }
            Owner::Target { object, stage } => self.verdict(object, stage, choice, now_ns),
        }
    }

    // ----- targets -----

    /// Drives target handling; true while a target owns the robot.
    fn target_step(&mut self, now_ns: u64) -> bool {
        if self.stopped {
            return true;
        }
        let robot = self.robot.expect("checked by step");
        let field = self.field.as_ref();
        let Some(id) = self
            .tracker
            .pursuit(now_ns, |x, y| distance_to(&robot, field, x, y))
        else {
            if self.pursuing.take().is_some() {
                self.force_decision = true;
            }
            return false;
        };
        let h = self
            .tracker
            .get(id)
            .expect("pursued hypotheses exist")
            .clone();
        if self.pursuing != Some(id) {
            self.pursuing = Some(id);
            info!(object = id, label = %h.label, stage = ?h.stage, "pursuing target hypothesis");
            self.out.push(Out::Goal {
                x_m: h.raw.0,
                y_m: h.raw.1,
            });
        }
        let goal = h.goal.expect("pursued hypotheses are localised");
        let viewpoint = h.viewpoint.unwrap_or(goal);
        let approach = Choice {
            x_m: viewpoint.0,
            y_m: viewpoint.1,
            kind: waypoint_kind::APPROACH_TARGET,
            ref_id: id,
            source: Source::Geometric,
            why: "approach the target to verify it",
        };
        match h.stage {
            Stage::Accepted => {
                self.verify(id, 1, now_ns);
                self.publish(approach, now_ns);
            }
            Stage::Verifying(1) => self.publish(approach, now_ns),
            Stage::Verifying(_) => {}
            Stage::Verified => {
                let there = robot.dist_to(viewpoint.0, viewpoint.1)
                    <= self.p.approach_tolerance_m + 0.2
                    || (self.idle() && self.current.is_some_and(|c| c.ref_id == id));
                if there {
                    self.verify(id, 2, now_ns);
                } else {
                    self.publish(approach, now_ns);
                }
            }
            Stage::Confirmed => {
                let map = self.grid.as_ref().map(|g| (g, self.field.as_ref()));
                let outline = self.scene.object(id).map(|o| o.footprint());
                let (goal, tol) = {
                    let own_room = own_room_test(&self.scene, id);
                    let (mut goal, mut tol) =
                        stop_point(goal, h.near, outline, &self.p.target, map, &own_room);
                    // A stop within the success radius behind a wall (the target was seen through
                    // a door from another room) ends out of its sight: no success. Take the nearest
                    // navigable point within reach that sees it; with none (its own room not yet
                    // explored) explore on and try again later, a bounded number of times.
                    let over = looked_over(&self.scene, id, self.p.camera_height_m);
                    if let (Some(sight), Some((grid, field))) = (self.sight.as_ref(), map)
                        && !sees_object(sight, goal, h.near, outline, &over)
                    {
                        let sees = |p: (f32, f32)| sees_object(sight, p, h.near, outline, &over);
                        let reach = stop_reach(&self.p.target);
                        let area = outline.unwrap_or((h.near, h.near));
                        match nearest_navigable_within(
                            grid, field, area, reach, goal, &own_room, &sees,
                        ) {
                            Some(p) => {
                                goal = p;
                                tol = stop_tolerance(&self.p.target, area, p);
                            }
                            None if h.blind_stops < MAX_BLIND_STOPS => {
                                let retry_at =
                                    now_ns + (self.p.unreachable_block_s as f64 * S) as u64;
                                if let Some(t) = self.tracker.get_mut(id) {
                                    t.blind_stops += 1;
                                    t.retry_at_ns = retry_at;
                                }
                                self.stats.stops_out_of_sight += 1;
                                warn!(
                                    object = id,
                                    x = goal.0,
                                    y = goal.1,
                                    retry_s = self.p.unreachable_block_s,
                                    "no stop within reach sees the target; exploring on and trying \
                                 again later"
                                );
                                self.pursuing = None;
                                self.force_decision = true;
                                return false;
                            }
                            None => {}
                        }
                    }
                    (goal, tol)
                };
                let source = if h.committed_by_fallback {
                    Source::Fallback
                } else {
                    Source::Vlm
                };
                self.publish_with_tolerance(
                    Choice {
                        x_m: goal.0,
                        y_m: goal.1,
                        kind: waypoint_kind::STOP_AT_TARGET,
                        ref_id: id,
                        source,
                        why: "verified target",
                    },
                    tol,
                    now_ns,
                );
            }
            Stage::Buffering | Stage::Rejected => return false,
        }
        true
    }

    fn verify(&mut self, object: u32, stage: u8, now_ns: u64) {
        if let Some(h) = self.tracker.get_mut(object) {
            h.stage = Stage::Verifying(stage);
        }
        let q = Query {
            request_id: self.ids.get() + 1,
            kind: vlm_kind::VERIFY_TARGET,
            flags: 0,
            subject_id: object,
            candidates: Vec::new(),
        };
        self.ids.set(q.request_id);
        self.send(q, Owner::Target { object, stage }, None, now_ns);
        if !self.vlm_available {
            // Resolved at once by `expire` on the next step; keep the order of events simple.
            self.expire(now_ns);
        }
    }

    fn verdict(&mut self, object: u32, stage: u8, choice: Option<i32>, now_ns: u64) {
        let p = self.p.target;
        let Some(h) = self.tracker.get_mut(object) else {
            return;
        };
        if h.stage != Stage::Verifying(stage) {
            return;
        }
        let advance = |h: &mut crate::targets::Hypothesis| {
            h.stage = if stage == 1 {
                Stage::Verified
            } else {
                Stage::Confirmed
            };
        };
        match choice {
            Some(1) => {
                advance(h);
                info!(object, stage, "target verified by the VLM");
                if stage == 2 {
                    self.stats.targets_verified += 1;
                }
            }
            Some(0) => {
                h.stage = Stage::Rejected;
                self.stats.targets_rejected += 1;
                info!(object, stage, "target rejected by the VLM");
            }
            other => {
                if other.is_some() {
                    self.stats.vlm_answers_invalid += 1;
                }
                if h.confidence >= p.fallback_confidence {
                    advance(h);
                    if stage == 2 {
                        h.committed_by_fallback = true;
                        self.stats.targets_committed_by_fallback += 1;
                        warn!(
                            object,
                            confidence = h.confidence,
                            "no VLM verdict; committing on detection buffer and confidence"
                        );
                    }
                } else {
                    h.stage = Stage::Accepted;
                    h.retry_at_ns = now_ns + (p.retry_s as f64 * S) as u64;
                    debug!(
                        object,
                        confidence = h.confidence,
                        "no VLM verdict and low confidence; retry later"
                    );
                }
            }
        }
    }

    // ----- publishing -----

    fn publish(&mut self, c: Choice, now_ns: u64) {
        let tol = match c.kind {
            waypoint_kind::APPROACH_TARGET => self.p.approach_tolerance_m,
            waypoint_kind::HOLD => 0.0,
            _ => self.p.explore_tolerance_m,
        };
        self.publish_with_tolerance(c, tol, now_ns);
    }

    fn publish_with_tolerance(&mut self, c: Choice, tolerance_m: f32, now_ns: u64) {
        self.publish_waypoint(c, tolerance_m, f32::NAN, now_ns);
    }

    /// Publishes `c` (facing `yaw_rad` at the goal; NaN = any heading) unless it repeats the
    /// current goal.
    fn publish_waypoint(&mut self, c: Choice, tolerance_m: f32, yaw_rad: f32, now_ns: u64) {
        if !(c.x_m.is_finite() && c.y_m.is_finite()) {
            warn!(?c, "non-finite goal not published");
            return;
        }
        if let Some(cur) = self.current
            && cur.kind == c.kind
            && cur.ref_id == c.ref_id
            && (cur.x_m - c.x_m).hypot(cur.y_m - c.y_m) < 0.3
            && yaw_rad.is_nan()
            && !(self.idle()
                && cur.kind == waypoint_kind::EXPLORE
                && now_ns.saturating_sub(self.last_publish_ns) as f64
                    >= self.p.requery_period_s as f64 * S)
        {
            // The same goal: keep the planner's decision id.
            return;
        }
        self.next_decision += 1;
        let id = self.next_decision;
        let w = Waypoint {
            decision_id: id,
            kind: c.kind,
            ref_id: c.ref_id,
            x_m: f64::from(c.x_m),
            y_m: f64::from(c.y_m),
            tolerance_m,
            yaw_rad,
            policy: Name::new(self.policy_name),
            source: Name::new(c.source.as_str()),
            ..Waypoint::default()
        };
        debug!(
            decision = id,
            kind = kind_label(c.kind),
            ref_id = c.ref_id,
            x = c.x_m,
            y = c.y_m,
            source = c.source.as_str(),
            why = c.why,
            "decision"
        );
        self.stats.decisions += 1;
        *self
            .stats
            .by_source
            .entry(c.source.as_str().to_owned())
            .or_default() += 1;
        *self
            .stats
            .by_kind
            .entry(kind_label(c.kind).to_owned())
            .or_default() += 1;
        if let Some(since) = self.idle_since.take() {
            self.stats.wait(now_ns.saturating_sub(since) as f64 / S);
        }
        self.current = Some(Current {
            decision_id: id,
            kind: c.kind,
            ref_id: c.ref_id,
            x_m: c.x_m,
            y_m: c.y_m,
            tolerance_m,
        });
        self.last_publish_ns = now_ns;
        self.out.push(Out::Waypoint(w));
    }
}

/// Where to stop at a confirmed target, and the tolerance: the stop must end within the success
/// radius of the object's nearest box point `near`, so a navigable goal retreated farther than
/// that (§C.4 allows up to 2 m for a TV or a plant) is pulled back towards `near`. A point pulled
/// back into the object's dilation would be snapped by the planner to the nearest free cell,
/// which may lie outside the radius again (a pillow on a bed: 0.5 m back towards the robot), so
/// where the map says it is not navigable, the navigable point within reach of `near` nearest by
/// path is taken instead; when there is none (a TV above a couch, seen from the couch's front),
/// the one within reach of any point of the object's box `outline` (lo, hi) — success counts
/// from the whole footprint. The pulled-back point when neither exists.
fn stop_point(
    goal: (f32, f32),
    near: (f32, f32),
    outline: Option<((f32, f32), (f32, f32))>,
    target: &TargetParams,
    map: Option<(&NavGrid, Option<&DistanceField>)>,
    accept: &dyn Fn((f32, f32)) -> bool,
) -> ((f32, f32), f32) {
    let reach = stop_reach(target);
    let d = (goal.0 - near.0).hypot(goal.1 - near.1);
    let mut stop = if d > reach && d > 0.0 {
        let k = reach / d;
        (
            near.0 + (goal.0 - near.0) * k,
            near.1 + (goal.1 - near.1) * k,
        )
    } else {
        goal
    };
    let mut from = (near, near);
    if let Some((grid, field)) = map
        && !navigable(grid, field, stop.0, stop.1)
    {
        for area in std::iter::once((near, near)).chain(outline) {
            if let Some(p) =
                nearest_navigable_within(grid, field, area, reach, stop, accept, &|_| true)
            {
                (stop, from) = (p, area);
                break;
            }
        }
    }
    (stop, stop_tolerance(target, from, stop))
}

/// Least arrival tolerance of a stop.
const MIN_STOP_TOL_M: f32 = 0.1;

/// How far inside the success radius a stop must end.
fn stop_inside(target: &TargetParams) -> f32 {
    target.success_radius_m - target.stop_margin_m
}

/// How far from the object a stop point may lie and keep the least tolerance.
fn stop_reach(target: &TargetParams) -> f32 {
    (stop_inside(target) - MIN_STOP_TOL_M).max(0.0)
}

/// The arrival tolerance of a stop at `stop` measured from `area` (a box, or a point when lo =
/// hi): what is left of the distance inside the success radius, within [0.1, 0.5] m.
fn stop_tolerance(target: &TargetParams, area: ((f32, f32), (f32, f32)), stop: (f32, f32)) -> f32 {
    (stop_inside(target) - box_distance(area, stop)).clamp(MIN_STOP_TOL_M, 0.5)
}

/// Stops out of the target's sight put off per target before one is taken anyway (the map may
/// draw the object's own cells beyond its box, hiding it from every point).
const MAX_BLIND_STOPS: u32 = 2;

/// An axis-aligned footprint (lo, hi) in the world frame.
type Footprint = ((f32, f32), (f32, f32));

/// Objects the camera may see a target over: footprints with the height of their box's top,
/// and the heights a ray runs between (camera, target's top).
#[derive(Debug, Clone, Default, PartialEq)]
struct LookOver {
    boxes: Vec<(Footprint, f32)>,
    camera_m: f32,
    target_top_m: f32,
}

/// Whether the straight line from `p` to the nearest point of the object's box `outline` (to
/// `near` without a box) crosses no occupied cell of the undilated grid `sight` outside the box
/// grown by a cell (the object's own cells are obstacles on the map), where a cell within a cell
/// of a box in `over` does not count when the ray from the camera to the target's top passes
/// above that box's top there (furniture the camera sees the target over).
fn sees_object(
    sight: &NavGrid,
    p: (f32, f32),
    near: (f32, f32),
    outline: Option<Footprint>,
    over: &LookOver,
) -> bool {
    let res = sight.resolution_m;
    let (lo, hi) = outline.unwrap_or((near, near));
    let aim = (p.0.clamp(lo.0, hi.0), p.1.clamp(lo.1, hi.1));
    let steps = ((aim.0 - p.0).hypot(aim.1 - p.1) / (0.5 * res))
        .ceil()
        .max(1.0) as usize;
    (0..=steps).all(|i| {
        let t = i as f32 / steps as f32;
        let q = (p.0 + t * (aim.0 - p.0), p.1 + t * (aim.1 - p.1));
        let ray_m = over.camera_m + t * (over.target_top_m - over.camera_m);
        box_distance((lo, hi), q) <= res
            || sight.at(q.0, q.1) != Cell::Occupied
            || over
                .boxes
                .iter()
                .any(|&(b, top)| top < ray_m && box_distance(b, q) <= res)
    })
}

/// A box whose bottom is higher than this hangs on something — on a wall its cells are the
/// wall's (a mirror on the far face of a partition): it never lets a ray pass.
const STANDS_ON_FLOOR_M: f32 = 0.3;

/// What the camera may see `target` over: the scene's other objects standing on the floor whose
/// boxes end below the camera or the target's top — a ray from the camera to the target's top,
/// straight in height as in plan, may pass over them (a bed under a picture, a low shelf before
/// it). The map's occupancy has no heights; the graph's 3D boxes do. Walls and objects without a
/// box block.
fn looked_over(scene: &SceneView, target: u32, camera_height_m: f32) -> LookOver {
    let Some(t) = scene.object(target) else {
        return LookOver::default();
    };
    let target_top_m = t.top_m();
    let highest = camera_height_m.max(target_top_m);
    let boxes = scene
        .objects
        .iter()
        .filter(|o| o.id != target && o.top_m() < highest && o.bottom_m() <= STANDS_ON_FLOOR_M)
        .map(|o| (o.footprint(), o.top_m()))
        .collect();
    LookOver {
        boxes,
        camera_m: camera_height_m,
        target_top_m,
    }
}

/// Distance from `p` to the axis-aligned box (lo, hi) (0 inside).
fn box_distance((lo, hi): ((f32, f32), (f32, f32)), p: (f32, f32)) -> f32 {
    (p.0 - p.0.clamp(lo.0, hi.0)).hypot(p.1 - p.1.clamp(lo.1, hi.1))
}

/// The navigable cell centre within `reach` of the box `area` (a point when lo = hi) that
/// `require` takes, with the least path distance from the robot, or without a field the one
/// nearest to `prefer`; among those `accept` takes (the target's own room) when there are any.
fn nearest_navigable_within(
    grid: &NavGrid,
    field: Option<&DistanceField>,
    area: ((f32, f32), (f32, f32)),
    reach: f32,
    prefer: (f32, f32),
    accept: &dyn Fn((f32, f32)) -> bool,
    require: &dyn Fn((f32, f32)) -> bool,
) -> Option<(f32, f32)> {
    let ((lo, hi), res) = (area, grid.resolution_m);
    let cell = |x: f32, y: f32| {
        (
            ((x - grid.origin_x_m) / res).floor().max(0.0) as usize,
            ((y - grid.origin_y_m) / res).floor().max(0.0) as usize,
        )
    };
    let (c0, r0) = cell(lo.0 - reach, lo.1 - reach);
    let (c1, r1) = cell(hi.0 + reach, hi.1 + reach);
    // (cost, point) of the best accepted and of the best of all.
    let mut best: [Option<(f32, (f32, f32))>; 2] = [None, None];
    for r in r0..=r1.min(grid.height.saturating_sub(1)) {
        for c in c0..=c1.min(grid.width.saturating_sub(1)) {
            let p = grid.center_of(c, r);
            if box_distance(area, p) > reach || !navigable(grid, field, p.0, p.1) || !require(p) {
                continue;
            }
            let cost = match field {
                Some(f) => f.distance_m(p.0, p.1).unwrap_or(f32::INFINITY),
                None => (p.0 - prefer.0).hypot(p.1 - prefer.1),
            };
            let slots = if accept(p) {
                &mut best[..]
            } else {
                &mut best[1..]
            };
            for b in slots {
                if b.is_none_or(|(c, _)| cost < c) {
                    *b = Some((cost, p));
                }
            }
        }
    }
    best[0].or(best[1]).map(|(_, p)| p)
}

fn kind_label(kind: u32) -> &'static str {
    match kind {
        waypoint_kind::EXPLORE => "explore",
        waypoint_kind::APPROACH_TARGET => "approach_target",
        waypoint_kind::STOP_AT_TARGET => "stop_at_target",
        waypoint_kind::HOLD => "hold",
        _ => "unknown",
    }
}

fn kind_name(kind: u32) -> &'static str {
    match kind {
        vlm_kind::NEXT_ROOM => "next_room",
        vlm_kind::EARLY_STOP => "early_stop",
        vlm_kind::VERIFY_TARGET => "verify_target",
        vlm_kind::SELECT_CANDIDATE => "select_candidate",
        vlm_kind::PIXEL_GOAL => "pixel_goal",
        _ => "unknown",
    }
}

fn status_name(status: u32) -> &'static str {
    match status {
        answer_status::OK => "ok",
        answer_status::INVALID => "invalid",
        answer_status::TIMEOUT => "timeout",
        answer_status::BACKEND_ERROR => "backend_error",
        answer_status::STALE => "stale",
        answer_status::UNSUPPORTED => "unsupported",
        answer_status::BUSY => "busy",
        _ => "unknown_status",
    }
}

#[cfg(test)]
mod tests;
