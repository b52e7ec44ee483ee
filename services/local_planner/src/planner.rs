//! The planner's state machine, free of IPC and with time injected: inputs (map, pose, waypoint,
//! task) are handed in with their stamps, and [`Planner::step`] returns the velocity command and
//! the status for "now". The service calls it at its control rate on the run clock.
//!
//! States (`ipc_types::planner_state`): IDLE without a waypoint or on HOLD; DRIVING while following
//! a path; ARRIVED within tolerance of an EXPLORE / APPROACH_TARGET waypoint (zero velocity until
//! the next decision); STOPPED_AT_TARGET within tolerance of a STOP_AT_TARGET waypoint (final for
//! the episode: zero velocity, later waypoints ignored); STALE_INPUT when the map or pose is older
//! than its limit (zero velocity, resumes when fresh input arrives); NO_PATH when planning fails
//! (zero velocity, retried every replan period and on every map).

use std::collections::{HashMap, VecDeque};
use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI};
use std::time::Instant;

use tracing::warn;

use ipc_types::{planner_state, waypoint_kind};

use crate::astar::{self, Path, PlanError, SnapParams};
use crate::collision::{self, ObstacleGrid, Sweep};
use crate::controller::{self, Limits, TrackParams, Twist};
use crate::costmap::{CostParams, Costmap, GridError, GridView, disk_offsets};
use crate::geometry::{Point2, Pose2, wrap};

/// Everything the planner is tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerParams {
    pub cost: CostParams,
    pub snap: SnapParams,
    pub track: TrackParams,
    pub limits: Limits,
    /// The ball swept for collision checks.
    pub footprint_radius_m: f64,
    pub max_map_age_ns: u64,
    pub max_pose_age_ns: u64,
    pub replan_period_ns: u64,
    /// Tolerance used when a waypoint carries none (≤ 0).
    pub default_tolerance_m: f64,
    /// Heading tolerance at a waypoint that asks for a heading.
    pub yaw_tolerance_rad: f64,
    pub collision_horizon_s: f64,
    /// Distance kept before a predicted contact.
    pub stop_margin_m: f64,
    /// Speed cap while the footprint already touches an obstacle, and the speed of a back-off.
    pub escape_speed_mps: f64,
    /// Blocked this long, the robot backs off what blocks it.
    pub recover_after_ns: u64,
    /// Length of one back-off.
    pub escape_distance_m: f64,
    /// Back-offs per waypoint before it is reported unreachable (NO_PATH).
    pub max_escapes: u32,
    /// Commanded to move this long without moving, the robot is stalled against something the
    /// map does not hold (0 = never).
    pub stall_after_ns: u64,
    /// Control period (acceleration limits are applied per period).
    pub control_dt_s: f64,
}

/// A waypoint, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    pub decision_id: u64,
    /// A `waypoint_kind` value.
    pub kind: u32,
    pub point: Point2,
    pub tolerance_m: f64,
    pub yaw_rad: Option<f64>,
}

/// Why a waypoint was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WaypointError {
    /// The goal is not a finite point.
    #[error("waypoint {0}: goal is not a finite point")]
    NotFinite(u64),
    /// The kind is none of `waypoint_kind`.
    #[error("waypoint {decision_id}: unknown kind {kind}")]
    UnknownKind { decision_id: u64, kind: u32 },
}

impl Goal {
    /// Validates a `decision/waypoint` message.
    pub fn from_waypoint(w: &ipc_types::Waypoint) -> Result<Self, WaypointError> {
        if !(w.x_m.is_finite() && w.y_m.is_finite()) {
            return Err(WaypointError::NotFinite(w.decision_id));
        }
        if !(waypoint_kind::EXPLORE..=waypoint_kind::HOLD).contains(&w.kind) {
            return Err(WaypointError::UnknownKind {
                decision_id: w.decision_id,
                kind: w.kind,
            });
        }
        Ok(Self {
            decision_id: w.decision_id,
            kind: w.kind,
            point: Point2::new(w.x_m, w.y_m),
            tolerance_m: if w.tolerance_m.is_finite() {
                w.tolerance_m as f64
            } else {
                0.0
            },
            yaw_rad: w.yaw_rad.is_finite().then_some(w.yaw_rad as f64),
        })
    }
}

/// What one control step decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub twist: Twist,
    /// A `planner_state` value.
    pub state: u32,
    pub decision_id: u64,
    /// Remaining path length (NaN without a path).
    pub remaining_m: f64,
    pub travelled_m: f64,
    /// Ages of the newest inputs (infinite before the first).
    pub map_age_ms: f64,
    pub pose_age_ms: f64,
}

/// Keeps in `new` the obstacle cells of `old` that `new` has not observed, and returns how many.
///
/// The mapper's explored area only grows while it runs; a cell observed before and unknown now
/// means the map was reset — the mapper restarted from an older checkpoint, or from nothing —
/// and an obstacle seen in between would be forgotten, so driving past it where the sensors do
/// not look (beside or behind the robot) would hit it. Cells `new` observed keep its value (a
/// moved obstacle clears); cells outside `new`'s window are dropped. A map of another
/// resolution, or whose origin is not a whole number of cells away, carries nothing over.
fn carry_obstacles(old: &MapCopy, new: &mut MapCopy) -> usize {
    if old.occupancy.is_empty() || old.resolution_m != new.resolution_m {
        return 0;
    }
    let res = new.resolution_m;
    let shift = |a: f64, b: f64| {
        let d = (a - b) / res;
        ((d - d.round()).abs() < 1e-6).then_some(d.round() as i64)
    };
    let (Some(dc), Some(dr)) = (
        shift(old.origin_x_m, new.origin_x_m),
        shift(old.origin_y_m, new.origin_y_m),
    ) else {
        return 0;
    };
    let (w, h) = (new.width as i64, new.height as i64);
    let mut kept = 0;
    for (i, _) in old.occupancy.iter().enumerate().filter(|(_, v)| **v != 0) {
        let (c, r) = ((i % old.width) as i64 + dc, (i / old.width) as i64 + dr);
        if !(0..w).contains(&c) || !(0..h).contains(&r) {
            continue;
        }
        let j = (r * w + c) as usize;
        if new.explored[j] == 0 {
            new.occupancy[j] = 1;
            new.explored[j] = 1;
            kept += 1;
        }
    }
    kept
}

/// Marks the contact points inside `map` as observed obstacle cells.
fn mark_contacts(map: &mut MapCopy, contacts: &VecDeque<Point2>) {
    for &pt in contacts {
        let (c, r) = map.cell_of(pt);
        if c >= 0 && r >= 0 && (c as usize) < map.width && (r as usize) < map.height {
            let i = r as usize * map.width + c as usize;
            map.occupancy[i] = 1;
            map.explored[i] = 1;
        }
    }
}

/// The key of map cell (col, row) in [`Planner::driven`] (the mapper's windows are aligned with
/// the world grid of their resolution).
fn driven_key(map: &MapCopy, col: i64, row: i64) -> (i64, i64) {
    let centre = map.center_of(col, row);
    let res = map.resolution_m;
    (
        (centre.x / res).floor() as i64,
        (centre.y / res).floor() as i64,
    )
}

/// Clears the obstacle cells of `map` whose centre lies within `within_m` of the trail (`driven`,
/// at resolution `res_m`) and returns how many it cleared.
fn clear_driven(
    map: &mut MapCopy,
    driven: &HashMap<(i64, i64), f32>,
    res_m: f64,
    within_m: f64,
) -> usize {
    if driven.is_empty() || map.resolution_m != res_m || within_m <= 0.0 {
        return 0;
    }
    let mut cleared = 0;
    // The occupied cells are few and the scan of a window is cheap; the set may be large.
    for i in 0..map.occupancy.len() {
        if map.occupancy[i] == 0 {
            continue;
        }
        let key = driven_key(map, (i % map.width) as i64, (i / map.width) as i64);
        if driven.get(&key).is_some_and(|&d| f64::from(d) <= within_m) {
            map.occupancy[i] = 0;
            cleared += 1;
        }
    }
    cleared
}

/// The latest map as the swept check sees it: while the robot drives out along a plan that
/// needed its trail, obstacle cells within `trust_m` of the trail are not obstacles (see
/// [`Planner::driven`]); otherwise (`trust_m` < 0) the map itself.
struct SweptGrid<'a> {
    map: &'a MapCopy,
    driven: &'a HashMap<(i64, i64), f32>,
    trust_m: f64,
}

impl ObstacleGrid for SweptGrid<'_> {
    fn resolution_m(&self) -> f64 {
        self.map.resolution_m
    }
    fn cell_of(&self, pt: Point2) -> (i64, i64) {
        self.map.cell_of(pt)
    }
    fn center_of(&self, col: i64, row: i64) -> Point2 {
        self.map.center_of(col, row)
    }
    fn occupied(&self, col: i64, row: i64) -> bool {
        self.map.occupied(col, row)
            && (self.trust_m < 0.0
                || self
                    .driven
                    .get(&driven_key(self.map, col, row))
                    .is_none_or(|&d| f64::from(d) > self.trust_m))
    }
}

/// A copy of the latest map's layers (the shared-memory sample is released at once).
#[derive(Debug, Clone, Default)]
struct MapCopy {
    stamp_ns: u64,
    width: usize,
    height: usize,
    resolution_m: f64,
    origin_x_m: f64,
    origin_y_m: f64,
    occupancy: Vec<u8>,
    explored: Vec<u8>,
}

impl MapCopy {
    fn view(&self) -> GridView<'_> {
        GridView {
            width: self.width,
            height: self.height,
            resolution_m: self.resolution_m,
            origin_x_m: self.origin_x_m,
            origin_y_m: self.origin_y_m,
            occupancy: &self.occupancy,
            explored: &self.explored,
        }
    }
}

impl ObstacleGrid for MapCopy {
    fn resolution_m(&self) -> f64 {
        self.resolution_m
    }
    fn cell_of(&self, pt: Point2) -> (i64, i64) {
        (
            ((pt.x - self.origin_x_m) / self.resolution_m).floor() as i64,
            ((pt.y - self.origin_y_m) / self.resolution_m).floor() as i64,
        )
    }
    fn center_of(&self, col: i64, row: i64) -> Point2 {
        Point2::new(
            self.origin_x_m + (col as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (row as f64 + 0.5) * self.resolution_m,
        )
    }
    fn occupied(&self, col: i64, row: i64) -> bool {
        col >= 0
            && row >= 0
            && (col as usize) < self.width
            && (row as usize) < self.height
            && self.occupancy[row as usize * self.width + col as usize] != 0
    }
}

/// Counters and timings for logs and reports.
#[derive(Debug, Clone, Default)]
pub struct PlannerStats {
    /// Wall time of every replan (costmap + A*), nanoseconds.
    pub plan_ns: Vec<u64>,
    pub plans_failed: u64,
    pub collision_stops: u64,
    pub blocked_replans: u64,
    /// Back-offs started after the robot stayed blocked (or found no path next to an obstacle).
    pub escapes: u64,
    /// Of those, back-offs started because no path led anywhere from next to an obstacle.
    pub no_path_escapes: u64,
    /// Most obstacle cells kept at once from an earlier map because a newer one no longer knew
    /// them.
    pub remembered_cells: u64,
    /// Plans found only once the robot's own trail was opened (see [`Planner::trail`]).
    pub trail_plans: u64,
    /// Stalls: commanded to move, the robot did not (see [`Planner::contacts`]).
    pub stalls: u64,
    /// Most obstacle cells at once cleared from a map because the footprint had covered them
    /// (see [`Planner::driven`]).
    pub driven_cleared_cells: u64,
}

/// The planner.
#[derive(Debug)]
pub struct Planner {
    p: PlannerParams,
    map: Option<MapCopy>,
    /// The map before the latest (its buffers reused), for [`carry_obstacles`].
    previous_map: MapCopy,
    /// The latest map kept obstacles of an earlier one.
    carrying: bool,
    pose: Option<(u64, Pose2)>,
    goal: Option<Goal>,
    path: Option<Path>,
    progress: usize,
    last_plan_ns: Option<u64>,
    need_replan: bool,
    plan_error: Option<PlanError>,
    arrived: bool,
    stopped_at_target: bool,
    last_cmd: Twist,
    travelled_m: f64,
    episode_id: u64,
    inflation_offsets: Vec<(i64, i64, f64)>,
    /// Since when the robot is blocked by a predicted contact.
    blocked_since: Option<u64>,
    escape: Option<Escape>,
    /// Back-offs for the current waypoint, and the remaining path when the last one began.
    escapes: u32,
    escaped_at_remaining_m: f64,
    /// Where the robot has been this episode, every [`TRAIL_SPACING_M`]: its footprint stood
    /// there, so those cells are traversable whatever the map has since drawn around them.
    /// When no path leads anywhere — obstacles mapped after the robot passed seal the way it
    /// came, the map drawing furniture a little larger on the side it sees — the plan is tried
    /// again with these cells opened, and the robot can leave the way it came in.
    trail: VecDeque<Point2>,
    /// Since when, and from where, the robot is commanded to move (for stall detection).
    moving_since: Option<(u64, Point2)>,
    /// Where the robot touched something the map does not hold: it was commanded to move and
    /// did not (the map draws an obstacle a cell short, a dark or thin one the sensors miss, an
    /// edge beside the robot inside the camera's minimum range). These points are obstacle cells
    /// in every map for the rest of the episode, so the plan keeps the footprint off them.
    contacts: VecDeque<Point2>,
    /// The map cells near the robot's footprint this episode (world cell indices at the map's
    /// resolution, `driven_res_m`), each with the distance from its centre to the nearest trail
    /// point: within the footprint, the robot stood there. A cell wholly inside the footprint
    /// is free whatever the map draws since (depth noise at an edge, furniture drawn a little
    /// larger on the side the camera sees), and is cleared from every map, as a costmap clears
    /// the footprint. While the robot drives out along a plan that needed its trail, the swept
    /// check also trusts the cells within a cell of the footprint: the map sealed that way with
    /// cells the footprint stood in or beside, and the path follows the trail a few centimetres
    /// off it.
    driven: HashMap<(i64, i64), f32>,
    driven_res_m: f64,
    /// The current path was found only with the trail opened.
    path_via_trail: bool,
    /// Trail points not yet added to `driven` (they came before the first map).
    driven_pending: usize,
    pub stats: PlannerStats,
}

/// Spacing of the trail's points (half a 0.1 m map cell).
const TRAIL_SPACING_M: f64 = 0.05;
/// Trail points kept (the last 400 m of driving at the spacing above).
const TRAIL_MAX_POINTS: usize = 8000;
/// A command at least this fast is one to move (slower ones ramp or creep).
const STALL_MIN_SPEED_MPS: f64 = 0.05;
/// Moving less than this while commanded to move is not moving.
const STALL_MAX_TRAVEL_M: f64 = 0.02;
/// Half the arc of the footprint's edge marked at a contact, around its likeliest direction.
const CONTACT_HALF_ARC_RAD: f64 = 0.6;
/// Contact points kept (a stall marks a dozen).
const CONTACTS_MAX_POINTS: usize = 2000;

impl Planner {
    pub fn new(p: PlannerParams) -> Self {
        Self {
            inflation_offsets: Vec::new(),
            p,
            map: None,
            previous_map: MapCopy::default(),
            carrying: false,
            pose: None,
            goal: None,
            path: None,
            progress: 0,
            last_plan_ns: None,
            need_replan: false,
            plan_error: None,
            arrived: false,
            stopped_at_target: false,
            last_cmd: Twist::ZERO,
            travelled_m: 0.0,
            episode_id: 0,
            blocked_since: None,
            escape: None,
            escapes: 0,
            escaped_at_remaining_m: f64::INFINITY,
            trail: VecDeque::new(),
            moving_since: None,
            contacts: VecDeque::new(),
            driven: HashMap::new(),
            driven_res_m: 0.0,
            driven_pending: 0,
            path_via_trail: false,
            stats: PlannerStats::default(),
        }
    }

    /// The current goal.
    pub fn goal(&self) -> Option<&Goal> {
        self.goal.as_ref()
    }

    /// The current path.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_ref()
    }

    /// The last planning failure (cleared by a successful plan).
    pub fn plan_error(&self) -> Option<PlanError> {
        self.plan_error
    }

    /// A new task: a change of episode id resets goal, path, stop and distance (the first task
    /// seen resets nothing: a waypoint may arrive before it).
    pub fn on_task(&mut self, episode_id: u64) {
        let first = self.episode_id == 0;
        if episode_id != self.episode_id {
            self.episode_id = episode_id;
            if first {
                return;
            }
            self.goal = None;
            self.path = None;
            self.arrived = false;
            self.stopped_at_target = false;
            self.travelled_m = 0.0;
            self.trail.clear();
            self.contacts.clear();
            self.moving_since = None;
            self.driven.clear();
            self.driven_pending = 0;
        }
    }

    /// A new map; copied, and the current path is checked against it.
    pub fn on_map(&mut self, stamp_ns: u64, grid: &GridView<'_>) -> Result<(), GridError> {
        grid.validate()?;
        let m = self.map.get_or_insert_with(MapCopy::default);
        std::mem::swap(m, &mut self.previous_map);
        m.stamp_ns = stamp_ns;
        m.width = grid.width;
        m.height = grid.height;
        m.resolution_m = grid.resolution_m;
        m.origin_x_m = grid.origin_x_m;
        m.origin_y_m = grid.origin_y_m;
        m.occupancy.clear();
        m.occupancy.extend_from_slice(grid.occupancy);
        m.explored.clear();
        m.explored.extend_from_slice(grid.explored);
        // Contacts first: marked observed, they are not counted as carried over below.
        mark_contacts(m, &self.contacts);
        let kept = carry_obstacles(&self.previous_map, m);
        // Where the footprint stood is free whatever the map drew since (or a contact guessed).
        self.cover_pending_trail();
        // Cells wholly inside the footprint at a trail point.
        let inside = self.p.footprint_radius_m - FRAC_1_SQRT_2 * grid.resolution_m;
        let cleared = clear_driven(
            self.map.as_mut().expect("set above"),
            &self.driven,
            self.driven_res_m,
            inside,
        );
        self.stats.driven_cleared_cells = self.stats.driven_cleared_cells.max(cleared as u64);
        if kept > 0 && !self.carrying {
            warn!(
                cells = kept,
                "the map no longer knows obstacles seen before (mapper restarted?); keeping them"
            );
        }
        self.carrying = kept > 0;
        self.stats.remembered_cells = self.stats.remembered_cells.max(kept as u64);
        if self.path_blocked() {
            self.stats.blocked_replans += 1;
            self.need_replan = true;
        }
        if self.plan_error.is_some() {
            self.need_replan = true;
        }
        Ok(())
    }

    /// Whether a newly observed obstacle lies within the inflation radius of the path ahead.
    fn path_blocked(&mut self) -> bool {
        let (Some(path), Some(map)) = (&self.path, &self.map) else {
            return false;
        };
        if self.inflation_offsets.is_empty() {
            self.inflation_offsets = disk_offsets(self.p.cost.inflation_radius_m, map.resolution_m);
        }
        path.points.iter().skip(self.progress).any(|pt| {
            let (c, r) = map.cell_of(*pt);
            self.inflation_offsets
                .iter()
                .any(|&(dc, dr, _)| map.occupied(c + dc, r + dr))
        })
    }

    /// A new pose (odometry in the world frame), stamped on the run clock.
    pub fn on_pose(&mut self, stamp_ns: u64, pose: Pose2) {
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.yaw_rad.is_finite()) {
            return;
        }
        if let Some((last_stamp, last)) = self.pose {
            if stamp_ns < last_stamp {
                return;
            }
            self.travelled_m += last.point().dist(pose.point());
        }
        self.pose = Some((stamp_ns, pose));
        if self
            .trail
            .back()
            .is_none_or(|t| t.dist(pose.point()) >= TRAIL_SPACING_M)
        {
            if self.trail.len() == TRAIL_MAX_POINTS {
                self.trail.pop_front();
            }
            self.trail.push_back(pose.point());
            self.driven_pending += 1;
            self.cover_pending_trail();
        }
    }

    /// Adds the cells under the footprint at the trail points not yet covered to `driven`
    /// (nothing before the first map: the resolution is not known yet).
    fn cover_pending_trail(&mut self) {
        let Some(map) = &self.map else {
            return;
        };
        let res = map.resolution_m;
        if res != self.driven_res_m {
            // A map of another resolution: start again from the whole trail.
            self.driven.clear();
            self.driven_res_m = res;
            self.driven_pending = self.trail.len();
        }
        // Cells whose centre lies within a cell beyond the footprint (see `driven`).
        let reach = self.p.footprint_radius_m + res;
        let n = (reach / res).ceil() as i64 + 1;
        let skip = self.trail.len() - self.driven_pending.min(self.trail.len());
        for pt in self.trail.iter().skip(skip) {
            let (kx, ky) = ((pt.x / res).floor() as i64, (pt.y / res).floor() as i64);
            for dy in -n..=n {
                for dx in -n..=n {
                    let (cx, cy) = ((kx + dx) as f64 + 0.5, (ky + dy) as f64 + 0.5);
                    let d = (cx * res - pt.x).hypot(cy * res - pt.y);
                    if d <= reach {
                        let e = self
                            .driven
                            .entry((kx + dx, ky + dy))
                            .or_insert(f32::INFINITY);
                        *e = e.min(d as f32);
                    }
                }
            }
        }
        self.driven_pending = 0;
    }

    /// A new decision. Returns whether it changed what the planner does.
    pub fn on_waypoint(&mut self, goal: Goal) -> bool {
        if self.stopped_at_target {
            return false;
        }
        if let Some(g) = &self.goal
            && g.decision_id == goal.decision_id
            && g.kind == goal.kind
            && g.point.dist(goal.point) < 0.05
        {
            return false;
        }
        let same_decision = self.goal.is_some_and(|g| g.decision_id == goal.decision_id);
        self.goal = Some(goal);
        if !same_decision {
            self.arrived = false;
            self.escapes = 0;
            self.escaped_at_remaining_m = f64::INFINITY;
            self.escape = None;
            self.blocked_since = None;
        }
        // The old path ends at the old goal: arrival must not be judged against it.
        self.path = None;
        self.need_replan = true;
        true
    }

    /// Stall detection. Commanded to move for `stall_after_ns` without moving, the robot is
    /// against something its map does not hold (the simulator, like a bumper, stops it; here no
    /// swept check predicted the contact). The footprint's edge towards the likeliest contact
    /// becomes obstacle cells, in this map and every later one; the robot backs off it and plans
    /// again around it. Without this a robot held by an unmapped edge pushes on until the budget
    /// runs out: the map says the way is clear, so nothing else ever changes.
    fn watch_stall(&mut self, now_ns: u64, pose: Pose2) {
        let here = pose.point();
        let v = self.last_cmd.v_mps;
        if self.p.stall_after_ns == 0 || v.abs() < STALL_MIN_SPEED_MPS {
            self.moving_since = None;
            return;
        }
        let (since, from) = *self.moving_since.get_or_insert((now_ns, here));
        if here.dist(from) > STALL_MAX_TRAVEL_M {
            self.moving_since = Some((now_ns, here));
            return;
        }
        if now_ns.saturating_sub(since) < self.p.stall_after_ns {
            return;
        }
        self.moving_since = None;
        let Some(map) = self.map.as_mut() else {
            return;
        };
        let r = self.p.footprint_radius_m;
        let travel = if v > 0.0 {
            pose.yaw_rad
        } else {
            pose.yaw_rad + PI
        };
        // The likeliest contact: towards the mapped obstacles within reach when they lie on the
        // side the robot moves to (the map has them, drawn a little small), else straight along
        // the motion.
        let toward = collision::repulsion(&*map, here, r + ESCAPE_REACH_M)
            .map(|away| wrap(away + PI))
            .filter(|c| wrap(c - travel).abs() < FRAC_PI_2)
            .unwrap_or_else(|| wrap(travel));
        // The cells just outside the footprint's edge, along an arc around that direction.
        let half_cell = 0.5 * map.resolution_m;
        let rim = r + half_cell;
        let n = (CONTACT_HALF_ARC_RAD * rim / half_cell).ceil().max(1.0) as i64;
        for k in -n..=n {
            let a = toward + CONTACT_HALF_ARC_RAD * k as f64 / n as f64;
            if self.contacts.len() == CONTACTS_MAX_POINTS {
                self.contacts.pop_front();
            }
            self.contacts
                .push_back(Point2::new(here.x + rim * a.cos(), here.y + rim * a.sin()));
        }
        mark_contacts(map, &self.contacts);
        self.stats.stalls += 1;
        warn!(
            x = here.x,
            y = here.y,
            toward_deg = toward.to_degrees(),
            "stalled: commanded to move, the robot does not; marking the contact and backing off"
        );
        // Backing off a real contact is always right, so the back-off count does not cap it;
        // each stall marks new cells, so the plan cannot lead back into the same one.
        self.escapes += 1;
        self.stats.escapes += 1;
        self.escape = Some(Escape {
            from: here,
            heading_rad: wrap(toward + PI),
            until_ns: now_ns + ESCAPE_TIMEOUT_NS,
        });
        self.need_replan = true;
    }

    fn tolerance(&self, g: &Goal) -> f64 {
        if g.tolerance_m > 0.0 {
            g.tolerance_m
        } else {
            self.p.default_tolerance_m
        }
    }

    /// One control step at `now_ns`.
    pub fn step(&mut self, now_ns: u64) -> Output {
        let age_ms = |stamp: Option<u64>| match stamp {
            Some(s) => now_ns.saturating_sub(s) as f64 / 1e6,
            None => f64::INFINITY,
        };
        let map_age_ms = age_ms(self.map.as_ref().map(|m| m.stamp_ns));
        let pose_age_ms = age_ms(self.pose.map(|(s, _)| s));
        let mut out = Output {
            twist: Twist::ZERO,
            state: planner_state::IDLE,
            decision_id: self.goal.map_or(0, |g| g.decision_id),
            remaining_m: f64::NAN,
            travelled_m: self.travelled_m,
            map_age_ms,
            pose_age_ms,
        };
        let decided = self.decide(now_ns, map_age_ms, pose_age_ms, &mut out);
        out.twist = decided;
        self.last_cmd = decided;
        out
    }

    fn decide(
        &mut self,
        now_ns: u64,
        map_age_ms: f64,
        pose_age_ms: f64,
        out: &mut Output,
    ) -> Twist {
        if self.stopped_at_target {
            out.state = planner_state::STOPPED_AT_TARGET;
            return Twist::ZERO;
        }
        let stale = map_age_ms * 1e6 > self.p.max_map_age_ns as f64
            || pose_age_ms * 1e6 > self.p.max_pose_age_ns as f64;
        let Some(goal) = self.goal.filter(|g| g.kind != waypoint_kind::HOLD) else {
            out.state = if stale {
                planner_state::STALE_INPUT
            } else {
                planner_state::IDLE
            };
            return Twist::ZERO;
        };
        if stale {
            out.state = planner_state::STALE_INPUT;
            self.need_replan = true;
            return Twist::ZERO;
        }
        if let Some((_, pose)) = self.pose {
            self.watch_stall(now_ns, pose);
        }
        let (Some(map), Some((_, pose))) = (&self.map, self.pose) else {
            out.state = planner_state::STALE_INPUT;
            return Twist::ZERO;
        };

        // Arrival: at the requested goal, or at the free cell it was snapped to.
        let tol = self.tolerance(&goal);
        let here = pose.point();
        let near = here.dist(goal.point) <= tol
            || self.path.as_ref().is_some_and(|p| here.dist(p.goal) <= tol);
        if self.arrived || near {
            if let Some(yaw) = goal.yaw_rad
                && !self.arrived
                && wrap(yaw - pose.yaw_rad).abs() > self.p.yaw_tolerance_rad
            {
                out.state = planner_state::DRIVING;
                out.remaining_m = 0.0;
                let want = controller::rotate_to(pose, yaw, &self.p.track, &self.p.limits);
                return controller::limit(self.last_cmd, want, &self.p.limits, self.p.control_dt_s);
            }
            self.arrived = true;
            out.remaining_m = 0.0;
            if goal.kind == waypoint_kind::STOP_AT_TARGET {
                self.stopped_at_target = true;
                out.state = planner_state::STOPPED_AT_TARGET;
            } else {
                out.state = planner_state::ARRIVED;
            }
            return Twist::ZERO;
        }

        let due = self
            .last_plan_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= self.p.replan_period_ns);
        if self.need_replan || due {
            self.need_replan = false;
            self.last_plan_ns = Some(now_ns);
            let started = Instant::now();
            let mut through_trail = false;
            let result = Costmap::build(&map.view(), &self.p.cost, &[here, goal.point])
                .map_err(|_| PlanError::NoPath)
                .and_then(|mut cm| {
                    astar::plan(&cm, here, goal.point, &self.p.snap).or_else(|e| match e {
                        PlanError::NoPath | PlanError::StartOccupied if !self.trail.is_empty() => {
                            cm.open(self.trail.iter().copied(), 1.0 + self.p.cost.soft_cost);
                            through_trail = true;
                            astar::plan(&cm, here, goal.point, &self.p.snap)
                        }
                        e => Err(e),
                    })
                });
            if through_trail && result.is_ok() {
                self.stats.trail_plans += 1;
            }
            self.stats.plan_ns.push(started.elapsed().as_nanos() as u64);
            match result {
                Ok(path) => {
                    self.path = Some(path);
                    self.path_via_trail = through_trail;
                    self.progress = 0;
                    self.plan_error = None;
                }
                Err(e) => {
                    self.stats.plans_failed += 1;
                    self.path = None;
                    self.plan_error = Some(e);
                }
            }
        }
        // What the swept check and the back-offs test against (see `SweptGrid`).
        let swept = SweptGrid {
            map,
            driven: &self.driven,
            trust_m: if self.path.is_some() && self.path_via_trail {
                self.p.footprint_radius_m + map.resolution_m
            } else {
                -1.0
            },
        };
        let Some(path) = &self.path else {
            // Obstacle cells seen since the last plan can put the robot inside its own safety
            // margin, its start snapped into a pocket the margin seals: every goal is NO_PATH
            // from there. Next to an obstacle, back off it (as from a blocked sweep, at most
            // `max_escapes` times per waypoint) and plan again before giving the goal up.
            let mut started = false;
            if self.escape.is_none()
                && matches!(
                    self.plan_error,
                    Some(PlanError::NoPath | PlanError::StartOccupied)
                )
                && self.escapes < self.p.max_escapes
                && let Some(heading) =
                    collision::repulsion(&swept, here, self.p.footprint_radius_m + ESCAPE_REACH_M)
            {
                self.escapes += 1;
                self.stats.escapes += 1;
                self.stats.no_path_escapes += 1;
                self.escape = Some(Escape {
                    from: here,
                    heading_rad: heading,
                    until_ns: now_ns + ESCAPE_TIMEOUT_NS,
                });
                started = true;
            }
            if let Some(e) = self.escape {
                if let Some(cmd) = escape_command(&e, now_ns, pose, &swept, &self.p, self.last_cmd)
                {
                    out.state = planner_state::DRIVING;
                    out.remaining_m = f64::NAN;
                    return cmd;
                }
                // Over (or blocked at once): plan again from here, unless it never moved.
                self.escape = None;
                self.need_replan |= !started;
            }
            out.state = planner_state::NO_PATH;
            return Twist::ZERO;
        };
        self.progress = controller::closest_index(&path.points, here, self.progress);
        out.remaining_m = controller::remaining(&path.points, self.progress)
            + path.points[self.progress].dist(here);
        out.state = planner_state::DRIVING;
        if out.remaining_m < self.escaped_at_remaining_m - 0.5 {
            // Real progress since the last back-off: the next block starts a fresh count.
            self.escapes = 0;
            self.escaped_at_remaining_m = f64::INFINITY;
        }
        if let Some(e) = self.escape {
            if let Some(cmd) = escape_command(&e, now_ns, pose, &swept, &self.p, self.last_cmd) {
                return cmd;
            }
            self.escape = None;
            self.need_replan = true;
        }
        let radius = self.p.footprint_radius_m;
        let (k, chord_clear) = controller::carrot(
            &path.points,
            self.progress,
            here,
            self.p.track.lookahead_m,
            |a, b| collision::segment_clear(&swept, a, b, radius),
        );
        let carrot = path.points[k];
        let want = controller::pursue(pose, carrot, out.remaining_m, &self.p.track, &self.p.limits);
        let mut cmd = controller::limit(self.last_cmd, want, &self.p.limits, self.p.control_dt_s);
        match collision::sweep(
            &swept,
            pose,
            cmd,
            self.p.footprint_radius_m,
            self.p.collision_horizon_s,
        ) {
            Sweep::Clear => self.blocked_since = None,
            Sweep::InContact => {
                let cap = self.p.escape_speed_mps;
                cmd.v_mps = cmd.v_mps.clamp(-cap, cap);
            }
            Sweep::Hit { distance_m } => {
                let safe = collision::safe_speed(
                    distance_m,
                    self.p.stop_margin_m,
                    self.p.limits.max_accel_mps2,
                );
                if safe < 0.05 {
                    self.stats.collision_stops += 1;
                    self.need_replan = true;
                    let alpha = wrap((carrot.y - here.y).atan2(carrot.x - here.x) - pose.yaw_rad);
                    // A disc turns on the spot without sweeping anything new: when the chord to
                    // the carrot is clear, face it and the arc becomes that chord. Otherwise
                    // (or when facing it does not free the way) back off after a while.
                    let want = if chord_clear && alpha.abs() > 0.05 {
                        controller::rotate_to(
                            pose,
                            pose.yaw_rad + alpha,
                            &self.p.track,
                            &self.p.limits,
                        )
                    } else {
                        Twist::ZERO
                    };
                    cmd = controller::limit(
                        Twist {
                            v_mps: 0.0,
                            w_radps: self.last_cmd.w_radps,
                        },
                        want,
                        &self.p.limits,
                        self.p.control_dt_s,
                    );
                    let since = *self.blocked_since.get_or_insert(now_ns);
                    if now_ns.saturating_sub(since) >= self.p.recover_after_ns {
                        self.blocked_since = None;
                        if self.escapes >= self.p.max_escapes {
                            // Backing off did not help: tell the decision layer to go elsewhere.
                            out.state = planner_state::NO_PATH;
                            return Twist::ZERO;
                        }
                        self.escapes += 1;
                        self.stats.escapes += 1;
                        self.escaped_at_remaining_m = out.remaining_m;
                        let heading = collision::repulsion(&swept, here, radius + ESCAPE_REACH_M)
                            .unwrap_or(pose.yaw_rad + std::f64::consts::PI);
                        self.escape = Some(Escape {
                            from: here,
                            heading_rad: heading,
                            until_ns: now_ns + ESCAPE_TIMEOUT_NS,
                        });
                    }
                } else {
                    self.blocked_since = None;
                    if cmd.v_mps.abs() > safe {
                        let s = safe / cmd.v_mps.abs();
                        cmd.v_mps *= s;
                        cmd.w_radps *= s;
                    }
                }
            }
        }
        cmd
    }
}

/// Obstacles within the footprint plus this push a back-off away.
const ESCAPE_REACH_M: f64 = 0.15;
/// A back-off that has not covered its distance by then ends anyway.
const ESCAPE_TIMEOUT_NS: u64 = 3_000_000_000;

/// A back-off in progress: move `escape_distance_m` from `from` along `heading_rad` (forwards or
/// backwards, whichever needs less turning).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Escape {
    from: Point2,
    heading_rad: f64,
    until_ns: u64,
}

/// The command of a back-off, or `None` when it is over: distance covered, timed out, or the way
/// is blocked too.
fn escape_command(
    e: &Escape,
    now_ns: u64,
    pose: Pose2,
    map: &impl ObstacleGrid,
    p: &PlannerParams,
    last: Twist,
) -> Option<Twist> {
    if now_ns >= e.until_ns || pose.point().dist(e.from) >= p.escape_distance_m {
        return None;
    }
    let forward = wrap(e.heading_rad - pose.yaw_rad);
    let backward = wrap(e.heading_rad + std::f64::consts::PI - pose.yaw_rad);
    let (err, sign) = if forward.abs() <= backward.abs() {
        (forward, 1.0)
    } else {
        (backward, -1.0)
    };
    let turn =
        (p.track.yaw_gain * err).clamp(-p.limits.max_yaw_rate_radps, p.limits.max_yaw_rate_radps);
    let want = if err.abs() > 0.15 {
        Twist {
            v_mps: 0.0,
            w_radps: turn,
        }
    } else {
        Twist {
            v_mps: sign * p.escape_speed_mps,
            w_radps: turn,
        }
    };
    let cmd = controller::limit(last, want, &p.limits, p.control_dt_s);
    let horizon_s = p.escape_distance_m / p.escape_speed_mps.max(1e-3);
    match collision::sweep(map, pose, cmd, p.footprint_radius_m, horizon_s) {
        Sweep::Hit { distance_m } if distance_m < p.stop_margin_m => None,
        _ => Some(cmd),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn params() -> PlannerParams {
        PlannerParams {
            cost: CostParams::default(),
            snap: SnapParams::default(),
            track: TrackParams::default(),
            limits: Limits {
                max_speed_mps: 0.5,
                max_yaw_rate_radps: 1.0,
                max_accel_mps2: 1.0,
                max_yaw_accel_radps2: 3.0,
            },
            footprint_radius_m: 0.25,
            max_map_age_ns: 500 * MS,
            max_pose_age_ns: 200 * MS,
            replan_period_ns: 1000 * MS,
            default_tolerance_m: 0.3,
            yaw_tolerance_rad: 0.2,
            collision_horizon_s: 1.0,
            stop_margin_m: 0.05,
            escape_speed_mps: 0.1,
            recover_after_ns: 1000 * MS,
            escape_distance_m: 0.15,
            max_escapes: 3,
            stall_after_ns: 1500 * MS,
            control_dt_s: 0.05,
        }
    }

    /// An explored, empty 6 m × 4 m room with walls on its border, origin (0, 0).
    struct Room {
        occ: Vec<u8>,
        exp: Vec<u8>,
    }

    impl Room {
        const W: usize = 120;
        const H: usize = 80;
        fn new() -> Self {
            let mut occ = vec![0u8; Self::W * Self::H];
            for r in 0..Self::H {
                for c in 0..Self::W {
                    if r == 0 || c == 0 || r == Self::H - 1 || c == Self::W - 1 {
                        occ[r * Self::W + c] = 1;
                    }
                }
            }
            Self {
                occ,
                exp: vec![1u8; Self::W * Self::H],
            }
        }
        fn view(&self) -> GridView<'_> {
            GridView {
                width: Self::W,
                height: Self::H,
                resolution_m: 0.05,
                origin_x_m: 0.0,
                origin_y_m: 0.0,
                occupancy: &self.occ,
                explored: &self.exp,
            }
        }
    }

    fn goal(id: u64, kind: u32, x: f64, y: f64) -> Goal {
        Goal {
            decision_id: id,
            kind,
            point: Point2::new(x, y),
            tolerance_m: 0.2,
            yaw_rad: None,
        }
    }

    /// Moves a perfect unicycle by `twist` for 50 ms, feeds the planner pose and map, steps it.
    fn step_once(
        pl: &mut Planner,
        room: &Room,
        pose: &mut Pose2,
        t_ns: &mut u64,
        twist: Twist,
    ) -> Output {
        *t_ns += 50 * MS;
        pose.yaw_rad += twist.w_radps * 0.05;
        pose.x += twist.v_mps * pose.yaw_rad.cos() * 0.05;
        pose.y += twist.v_mps * pose.yaw_rad.sin() * 0.05;
        pl.on_pose(*t_ns, *pose);
        pl.on_map(*t_ns, &room.view()).unwrap();
        pl.step(*t_ns)
    }

    /// Steps the planner with a perfect unicycle at 50 ms, feeding map and pose every step.
    fn drive(
        pl: &mut Planner,
        room: &Room,
        pose: &mut Pose2,
        t_ns: &mut u64,
        steps: usize,
    ) -> Output {
        let mut out = pl.step(*t_ns);
        for _ in 0..steps {
            out = step_once(pl, room, pose, t_ns, out.twist);
        }
        out
    }

    #[test]
    fn it_drives_to_an_explore_waypoint_and_reports_arrived_with_zero_velocity() {
        let room = Room::new();
        let mut pl = Planner::new(params());
        let mut pose = Pose2::new(1.0, 1.0, 0.0);
        let mut t = 1000 * MS;
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        assert_eq!(pl.step(t).state, planner_state::IDLE);
        assert!(pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 3.0)));
        let first = pl.step(t);
        assert_eq!(first.state, planner_state::DRIVING);
        assert!(
            first.remaining_m > 4.0 && first.remaining_m < 5.0,
            "{first:?}"
        );
        let out = drive(&mut pl, &room, &mut pose, &mut t, 400);
        assert_eq!(out.state, planner_state::ARRIVED, "{out:?} at {pose:?}");
        assert_eq!(out.twist, Twist::ZERO);
        assert!(pose.point().dist(Point2::new(5.0, 3.0)) <= 0.2);
        assert!(out.travelled_m > 4.0);
        // The next decision is driven to, not taken as reached at the old goal.
        assert!(pl.on_waypoint(goal(2, waypoint_kind::EXPLORE, 1.0, 1.0)));
        assert_eq!(pl.step(t).state, planner_state::DRIVING);
        let back = drive(&mut pl, &room, &mut pose, &mut t, 400);
        assert_eq!(back.state, planner_state::ARRIVED);
        assert!(pose.point().dist(Point2::new(1.0, 1.0)) <= 0.2);
    }

    #[test]
    fn stop_at_target_is_final_and_later_waypoints_are_ignored() {
        let room = Room::new();
        let mut pl = Planner::new(params());
        let mut pose = Pose2::new(1.0, 1.0, 0.0);
        let mut t = 1000 * MS;
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        pl.on_waypoint(goal(7, waypoint_kind::STOP_AT_TARGET, 2.5, 1.0));
        let out = drive(&mut pl, &room, &mut pose, &mut t, 200);
        assert_eq!(out.state, planner_state::STOPPED_AT_TARGET);
        assert!(!pl.on_waypoint(goal(8, waypoint_kind::EXPLORE, 5.0, 3.0)));
        let out = drive(&mut pl, &room, &mut pose, &mut t, 20);
        assert_eq!(
            (out.state, out.twist),
            (planner_state::STOPPED_AT_TARGET, Twist::ZERO)
        );
        assert_eq!(out.decision_id, 7);
        // The first task seen keeps the state; a new episode clears the stop.
        pl.on_task(1);
        assert_eq!(pl.step(t).state, planner_state::STOPPED_AT_TARGET);
        pl.on_task(2);
        pl.on_waypoint(goal(9, waypoint_kind::EXPLORE, 5.0, 3.0));
        assert_eq!(pl.step(t).state, planner_state::DRIVING);
    }

    #[test]
    fn zero_velocity_within_200_ms_of_run_time_after_the_pose_stops() {
        let room = Room::new();
        let mut pl = Planner::new(params());
        let mut pose = Pose2::new(1.0, 1.0, 0.0);
        let mut t = 1000 * MS;
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 1.0));
        let out = drive(&mut pl, &room, &mut pose, &mut t, 20);
        assert!(out.twist.v_mps > 0.1, "moving: {out:?}");
        // The pose feed stops now; the map keeps coming. Control keeps stepping every 50 ms.
        let last_pose_ns = t;
        let mut stopped_at = None;
        for _ in 0..20 {
            t += 50 * MS;
            pl.on_map(t, &room.view()).unwrap();
            let o = pl.step(t);
            if o.twist == Twist::ZERO && stopped_at.is_none() {
                assert_eq!(o.state, planner_state::STALE_INPUT);
                stopped_at = Some(t);
            }
        }
        let stopped_at = stopped_at.expect("the planner never stopped");
        let after_limit_ms = (stopped_at - last_pose_ns) as f64 / 1e6 - 200.0;
        assert!(
            (0.0..=200.0).contains(&after_limit_ms),
            "zero {after_limit_ms} ms after the pose went stale"
        );
        // Fresh input resumes driving.
        pl.on_pose(t, pose);
        assert_eq!(pl.step(t).state, planner_state::DRIVING);
    }

    #[test]
    fn a_stale_map_also_stops_the_robot() {
        let room = Room::new();
        let mut pl = Planner::new(params());
        let pose = Pose2::new(1.0, 1.0, 0.0);
        pl.on_map(0, &room.view()).unwrap();
        pl.on_pose(600 * MS, pose);
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 1.0));
        let o = pl.step(600 * MS);
        assert_eq!(
            (o.state, o.twist),
            (planner_state::STALE_INPUT, Twist::ZERO)
        );
        assert!((o.map_age_ms - 600.0).abs() < 1e-9);
        // No input at all yet is stale too.
        let mut fresh = Planner::new(params());
        fresh.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 1.0));
        assert_eq!(fresh.step(5 * MS).state, planner_state::STALE_INPUT);
    }

    #[test]
    fn an_unreachable_goal_reports_no_path_and_holds_still() {
        let mut room = Room::new();
        // A wall across the room at x = 3 m.
        for r in 0..Room::H {
            room.occ[r * Room::W + 60] = 1;
        }
        let mut pl = Planner::new(params());
        pl.on_map(0, &room.view()).unwrap();
        pl.on_pose(0, Pose2::new(1.0, 1.0, 0.0));
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 1.0));
        let o = pl.step(10 * MS);
        assert_eq!((o.state, o.twist), (planner_state::NO_PATH, Twist::ZERO));
        assert_eq!(pl.plan_error(), Some(PlanError::NoPath));
    }

    #[test]
    fn a_way_the_robot_came_that_the_map_has_since_sealed_is_taken_back_along_its_trail() {
        // A wall at x = 3 m with a 0.5 m slot at y = 0.75–1.25 m: the inflation (0.27 m) seals
        // it, yet the robot drove through it from (1, 1) to (4.5, 1).
        let mut room = Room::new();
        for r in 0..Room::H {
            if !(15..25).contains(&r) {
                room.occ[r * Room::W + 60] = 1;
            }
        }
        let back = goal(2, waypoint_kind::EXPLORE, 1.0, 1.0);
        let t = 2000 * MS;
        // Without the trail: no path.
        let mut fresh = Planner::new(params());
        fresh.on_map(t, &room.view()).unwrap();
        fresh.on_pose(t, Pose2::new(4.5, 1.0, std::f64::consts::PI));
        fresh.on_waypoint(back);
        assert_eq!(fresh.step(t).state, planner_state::NO_PATH);
        assert_eq!(fresh.stats.trail_plans, 0);
        // With it: the plan goes back through the slot.
        let mut pl = Planner::new(params());
        for k in 0..=70 {
            pl.on_pose(k * 20 * MS, Pose2::new(1.0 + 0.05 * k as f64, 1.0, 0.0));
        }
        pl.on_map(t, &room.view()).unwrap();
        pl.on_pose(t, Pose2::new(4.5, 1.0, std::f64::consts::PI));
        pl.on_waypoint(back);
        let o = pl.step(t);
        assert_eq!(o.state, planner_state::DRIVING, "{:?}", pl.plan_error());
        assert_eq!(pl.stats.trail_plans, 1);
        let path = pl.path().expect("a path");
        assert!(
            path.points
                .iter()
                .any(|p| (p.x - 3.0).abs() < 0.1 && (p.y - 1.0).abs() < 0.25),
            "through the slot: {:?}",
            path.points
        );
        // A new episode forgets the trail.
        pl.on_task(1);
        pl.on_task(2);
        pl.on_pose(t + MS, Pose2::new(4.5, 1.0, std::f64::consts::PI));
        pl.on_map(t + MS, &room.view()).unwrap();
        pl.on_waypoint(goal(3, waypoint_kind::EXPLORE, 1.0, 1.0));
        assert_eq!(pl.step(t + 2 * MS).state, planner_state::NO_PATH);
    }

    #[test]
    fn next_to_an_obstacle_with_no_path_it_backs_off_before_giving_the_goal_up() {
        let mut room = Room::new();
        for r in 0..Room::H {
            room.occ[r * Room::W + 60] = 1;
        }
        let mut pl = Planner::new(params());
        // 0.3 m from the south wall's face, facing along it; the goal lies behind the wall.
        let mut pose = Pose2::new(1.0, 0.35, 0.0);
        let mut t = 1000 * MS;
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 1.0));
        let first = pl.step(t);
        assert_eq!(first.state, planner_state::DRIVING, "{first:?}");
        let mut states = Vec::new();
        let mut out = first;
        for _ in 0..400 {
            out = step_once(&mut pl, &room, &mut pose, &mut t, out.twist);
            states.push(out.state);
            if out.state == planner_state::NO_PATH {
                break;
            }
        }
        assert_eq!(out.state, planner_state::NO_PATH, "{states:?}");
        assert_eq!(out.twist, Twist::ZERO);
        // One back-off took it out of the wall's reach; planned again from there, still no way.
        assert_eq!((pl.stats.no_path_escapes, pl.stats.escapes), (1, 1));
        assert!(pose.y > 0.42, "backed off the wall: {pose:?}");
        // In the open, far from everything, NO_PATH comes at once (the test above).
    }

    /// Drives like [`step_once`], except that a step which would put the footprint into the
    /// box `hidden` (x0, y0, x1, y1; not in the map) is refused, as the simulator refuses it.
    fn drive_past_hidden(
        pl: &mut Planner,
        room: &Room,
        pose: &mut Pose2,
        t_ns: &mut u64,
        hidden: (f64, f64, f64, f64),
        steps: usize,
    ) -> Output {
        let (x0, y0, x1, y1) = hidden;
        let mut out = pl.step(*t_ns);
        for _ in 0..steps {
            let mut next = *pose;
            next.yaw_rad += out.twist.w_radps * 0.05;
            next.x += out.twist.v_mps * next.yaw_rad.cos() * 0.05;
            next.y += out.twist.v_mps * next.yaw_rad.sin() * 0.05;
            let (dx, dy) = (next.x - next.x.clamp(x0, x1), next.y - next.y.clamp(y0, y1));
            if dx.hypot(dy) < 0.25 {
                next.x = pose.x;
                next.y = pose.y;
            }
            *pose = next;
            *t_ns += 50 * MS;
            pl.on_pose(*t_ns, *pose);
            pl.on_map(*t_ns, &room.view()).unwrap();
            out = pl.step(*t_ns);
            if out.state == planner_state::ARRIVED {
                break;
            }
        }
        out
    }

    #[test]
    fn held_by_an_obstacle_the_map_lacks_it_marks_the_contact_and_goes_around() {
        let room = Room::new();
        // A pillar across the straight way from (1, 1) to (5, 1) that the map never shows.
        let pillar = (2.5, 0.6, 2.7, 1.4);
        let start = Pose2::new(1.0, 1.0, 0.0);
        let run = |stall_after_ns: u64| {
            let mut pl = Planner::new(PlannerParams {
                stall_after_ns,
                ..params()
            });
            let (mut pose, mut t) = (start, 1000 * MS);
            pl.on_pose(t, pose);
            pl.on_map(t, &room.view()).unwrap();
            pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 1.0));
            let out = drive_past_hidden(&mut pl, &room, &mut pose, &mut t, pillar, 1200);
            (out, pose, pl)
        };
        let (out, pose, pl) = run(1500 * MS);
        assert_eq!(out.state, planner_state::ARRIVED, "{out:?} at {pose:?}");
        assert!(pl.stats.stalls >= 1, "{:?}", pl.stats);
        assert!(!pl.contacts.is_empty());
        // Every contact lies on the pillar's side of the robot, just off its face.
        assert!(
            pl.contacts.iter().all(|c| c.x > 2.2 && c.x < 2.8),
            "{:?}",
            pl.contacts
        );
        // Without stall detection it pushes against the pillar for the whole minute.
        let (out, pose, pl) = run(0);
        assert_ne!(out.state, planner_state::ARRIVED, "{out:?}");
        assert!(pose.x < 2.26 && pl.stats.stalls == 0, "{pose:?}");
        // A new episode forgets the contacts.
        let (_, _, mut pl) = run(1500 * MS);
        pl.on_task(1);
        pl.on_task(2);
        assert!(pl.contacts.is_empty());
    }

    #[test]
    fn a_robot_the_map_has_walled_in_drives_out_along_its_trail() {
        // A 0.45 m corridor (y in [0.8, 1.25]) from x = 0.5 to 3: the robot drove in from the
        // open room east of it, and the walls mapped since overlap its footprint. It stands on
        // a cell centre, where every chord ahead is blocked: it must still creep out along the
        // trail and reach a goal in the room.
        let mut room = Room::new();
        for c in 10..60 {
            for r in [15, 25] {
                room.occ[r * Room::W + c] = 1;
            }
        }
        let mut pl = Planner::new(params());
        let mut t = 0;
        for k in 0..=50 {
            t += 20 * MS;
            pl.on_pose(
                t,
                Pose2::new(3.525 - 0.05 * k as f64, 1.025, std::f64::consts::PI),
            );
        }
        let mut pose = Pose2::new(1.025, 1.025, std::f64::consts::PI);
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 4.5, 1.0));
        let out = drive(&mut pl, &room, &mut pose, &mut t, 600);
        assert_eq!(out.state, planner_state::ARRIVED, "{out:?} at {pose:?}");
        assert!(pl.stats.trail_plans > 0, "{:?}", pl.stats);
    }

    #[test]
    fn a_wall_the_map_draws_across_the_way_the_robot_came_is_cleared_where_it_stood() {
        // The robot drove east along y = 2 from x = 1 to 4; then the map draws a wall across
        // the whole room at x = 2.5 (cells where its footprint stood: a mapping error). Going
        // back west, the plan and the swept check see the wall only where the robot never was.
        let mut room = Room::new();
        let mut pl = Planner::new(params());
        let mut t = 0;
        pl.on_pose(t, Pose2::new(1.0, 2.0, 0.0));
        pl.on_map(t, &room.view()).unwrap();
        for k in 0..=60 {
            t += 20 * MS;
            pl.on_pose(t, Pose2::new(1.0 + 0.05 * k as f64, 2.0, 0.0));
        }
        for r in 1..Room::H - 1 {
            room.occ[r * Room::W + 50] = 1;
        }
        let mut pose = Pose2::new(4.0, 2.0, PI);
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        let map = pl.map.as_ref().unwrap();
        // Cleared: the cells of the wall whose centre lies within the footprint (0.25 m) less
        // half a cell of the trail, rows 35 to 44 (centres y = 1.775 to 2.225); kept beyond.
        assert!(
            (36..=43).all(|r| !map.occupied(50, r)),
            "{:?}",
            (30..50).map(|r| map.occupied(50, r)).collect::<Vec<_>>()
        );
        assert!(map.occupied(50, 35) && map.occupied(50, 44) && map.occupied(50, 10));
        assert_eq!(pl.stats.driven_cleared_cells, 8);
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 1.0, 2.0));
        let out = drive(&mut pl, &room, &mut pose, &mut t, 600);
        assert_eq!(
            out.state,
            planner_state::ARRIVED,
            "{out:?} at {pose:?} {:?}",
            pl.stats
        );
        // A new episode forgets where the robot stood.
        pl.on_task(1);
        pl.on_task(2);
        pl.on_map(t, &room.view()).unwrap();
        assert!(pl.map.as_ref().unwrap().occupied(50, 40));
    }

    #[test]
    fn hold_and_invalid_waypoints_do_not_move_the_robot() {
        let room = Room::new();
        let mut pl = Planner::new(params());
        pl.on_map(0, &room.view()).unwrap();
        pl.on_pose(0, Pose2::new(1.0, 1.0, 0.0));
        pl.on_waypoint(goal(1, waypoint_kind::HOLD, 5.0, 1.0));
        assert_eq!(pl.step(10 * MS).state, planner_state::IDLE);
        let bad = ipc_types::Waypoint {
            decision_id: 3,
            kind: 99,
            ..ipc_types::Waypoint::default()
        };
        assert!(matches!(
            Goal::from_waypoint(&bad),
            Err(WaypointError::UnknownKind { kind: 99, .. })
        ));
        let nan = ipc_types::Waypoint {
            kind: waypoint_kind::EXPLORE,
            x_m: f64::NAN,
            ..ipc_types::Waypoint::default()
        };
        assert!(matches!(
            Goal::from_waypoint(&nan),
            Err(WaypointError::NotFinite(_))
        ));
    }

    #[test]
    fn an_obstacle_appearing_on_the_path_triggers_a_replan_around_it() {
        let mut room = Room::new();
        let mut pl = Planner::new(params());
        pl.on_map(0, &room.view()).unwrap();
        pl.on_pose(0, Pose2::new(1.0, 2.0, 0.0));
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 2.0));
        pl.step(10 * MS);
        let before = pl.path().unwrap().length_m;
        // A box of 0.4 m on the straight line.
        for r in 36..44 {
            for c in 56..64 {
                room.occ[r * Room::W + c] = 1;
            }
        }
        pl.on_map(20 * MS, &room.view()).unwrap();
        assert_eq!(pl.stats.blocked_replans, 1);
        pl.on_pose(20 * MS, Pose2::new(1.0, 2.0, 0.0));
        let o = pl.step(30 * MS);
        assert_eq!(o.state, planner_state::DRIVING);
        assert!(pl.path().unwrap().length_m > before + 0.1);
        assert_eq!(pl.stats.plan_ns.len(), 2);
    }

    #[test]
    fn narrow_gaps_are_passed_from_offset_starts_without_deadlock_or_contact() {
        // A wall across the room with a gap only a few centimetres wider than the robot, entered
        // from beside its axis and at an angle: pure pursuit towards a far carrot cuts the jamb,
        // which the swept check refuses; the robot must neither sit there nor touch the jamb.
        let mut escapes = 0;
        for gap_cells in [11usize, 13, 16] {
            for dy in [-0.06f64, 0.0, 0.06] {
                for yaw in [-0.6f64, 0.0, 0.6] {
                    let mut room = Room::new();
                    let g0 = 40 - gap_cells / 2;
                    for r in 1..Room::H - 1 {
                        if !(g0..g0 + gap_cells).contains(&r) {
                            for c in 58..62 {
                                room.occ[r * Room::W + c] = 1;
                            }
                        }
                    }
                    let mut pl = Planner::new(params());
                    let mut pose = Pose2::new(2.4, 2.0 + dy, yaw);
                    let mut t = 1000 * MS;
                    pl.on_pose(t, pose);
                    pl.on_map(t, &room.view()).unwrap();
                    pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 4.5, 1.2));
                    let mut out = pl.step(t);
                    for _ in 0..1200 {
                        out = step_once(&mut pl, &room, &mut pose, &mut t, out.twist);
                        // No penetration of a map cell deeper than 5 mm (the sweep samples the
                        // arc every half cell, a corner can be grazed between two samples).
                        let copy = pl.map.as_ref().unwrap();
                        assert!(
                            !collision::ball_hits(copy, pose.x, pose.y, 0.245),
                            "gap {gap_cells} dy {dy} yaw {yaw}: contact at {pose:?}, {:?}",
                            pl.stats
                        );
                        if out.state == planner_state::ARRIVED {
                            break;
                        }
                    }
                    assert_eq!(
                        out.state,
                        planner_state::ARRIVED,
                        "gap {gap_cells} dy {dy} yaw {yaw}: {out:?} at {pose:?}"
                    );
                    escapes += pl.stats.escapes;
                }
            }
        }
        eprintln!("back-offs: {escapes}");
    }

    #[test]
    fn a_back_off_moves_away_from_the_nearest_obstacle_without_contact() {
        let room = Room::new();
        let mut pl = Planner::new(params());
        pl.on_map(0, &room.view()).unwrap();
        let map = pl.map.as_ref().unwrap();
        let p = params();
        // 0.27 m from the west wall's face (x = 0.05), facing it at an angle.
        for yaw in [std::f64::consts::PI, 2.6, -2.6, 0.5] {
            let mut pose = Pose2::new(0.32, 2.0, yaw);
            let heading = collision::repulsion(map, pose.point(), 0.25 + ESCAPE_REACH_M).unwrap();
            assert!(heading.abs() < 0.1, "pushed east, got {heading}");
            let e = Escape {
                from: pose.point(),
                heading_rad: heading,
                until_ns: 3000 * MS,
            };
            let (mut t, mut last) = (0, Twist::ZERO);
            while let Some(cmd) = escape_command(&e, t, pose, map, &p, last) {
                pose.yaw_rad += cmd.w_radps * 0.05;
                pose.x += cmd.v_mps * pose.yaw_rad.cos() * 0.05;
                pose.y += cmd.v_mps * pose.yaw_rad.sin() * 0.05;
                assert!(!collision::ball_hits(map, pose.x, pose.y, 0.25), "{pose:?}");
                (t, last) = (t + 50 * MS, cmd);
            }
            assert!(pose.x >= 0.32 + 0.14, "yaw {yaw}: only to {pose:?} by {t}");
            assert!(cmd_speed_ok(last, &p));
        }
        // Squeezed evenly from both sides there is no direction to push.
        let mut corridor = Room::new();
        for r in 0..Room::H {
            corridor.occ[r * Room::W + 10] = 1;
            corridor.occ[r * Room::W + 20] = 1;
        }
        pl.on_map(0, &corridor.view()).unwrap();
        assert_eq!(
            collision::repulsion(pl.map.as_ref().unwrap(), Point2::new(0.775, 2.0), 0.4),
            None
        );
    }

    fn cmd_speed_ok(t: Twist, p: &PlannerParams) -> bool {
        t.v_mps.abs() <= p.escape_speed_mps + 1e-9
    }

    #[test]
    fn a_waypoint_that_stays_blocked_is_reported_unreachable_after_the_back_offs() {
        // An inflation smaller than the footprint (a misconfiguration, or a map that lies about
        // a door) lets A* through a door the robot does not fit: the swept check stops it there,
        // and after `max_escapes` back-offs the waypoint is NO_PATH, with no contact on the way.
        let mut room = Room::new();
        for r in 0..Room::H {
            if !(36..45).contains(&r) {
                room.occ[r * Room::W + 60] = 1;
            }
        }
        let mut p = params();
        p.cost.inflation_radius_m = 0.2;
        p.max_escapes = 2;
        let mut pl = Planner::new(p);
        let mut pose = Pose2::new(1.5, 2.0, 0.0);
        let mut t = 1000 * MS;
        pl.on_pose(t, pose);
        pl.on_map(t, &room.view()).unwrap();
        pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 2.0));
        let mut out = pl.step(t);
        for _ in 0..1200 {
            out = step_once(&mut pl, &room, &mut pose, &mut t, out.twist);
            assert!(!collision::ball_hits(
                pl.map.as_ref().unwrap(),
                pose.x,
                pose.y,
                0.25
            ));
            if out.state == planner_state::NO_PATH {
                break;
            }
        }
        assert_eq!(
            (out.state, out.twist),
            (planner_state::NO_PATH, Twist::ZERO),
            "{pose:?}"
        );
        assert_eq!(pl.stats.escapes, 2);
        assert!(pose.x < 3.0, "it never got through: {pose:?}");
        // A new decision starts a fresh count.
        pl.on_waypoint(goal(2, waypoint_kind::EXPLORE, 1.0, 1.0));
        assert_eq!(pl.escapes, 0);
    }

    /// The room with a pillar (0.5 m square) at x 2.5–3.0, y 1.75–2.25.
    fn room_with_pillar() -> Room {
        let mut room = Room::new();
        for r in 35..45 {
            for c in 50..60 {
                room.occ[r * Room::W + c] = 1;
            }
        }
        room
    }

    /// Closest approach of the footprint's centre to the pillar's boundary.
    fn pillar_clearance(p: Point2) -> f64 {
        let dx = (2.5 - p.x).max(p.x - 3.0).max(0.0);
        let dy = (1.75 - p.y).max(p.y - 2.25).max(0.0);
        dx.hypot(dy)
    }

    #[test]
    fn obstacles_a_reset_map_no_longer_knows_are_kept_and_driven_around() {
        let seen = room_with_pillar();
        // The mapper restarted from an old checkpoint: only the walls and the start are known.
        let mut reset = Room::new();
        for r in 0..Room::H {
            for c in 0..Room::W {
                let (x, y) = ((c as f64 + 0.5) * 0.05, (r as f64 + 0.5) * 0.05);
                let border = r == 0 || c == 0 || r == Room::H - 1 || c == Room::W - 1;
                if !border && Point2::new(x, y).dist(Point2::new(1.0, 2.0)) > 0.6 {
                    reset.exp[r * Room::W + c] = 0;
                }
            }
        }
        for remember in [true, false] {
            let mut pl = Planner::new(params());
            let mut pose = Pose2::new(1.0, 2.0, 0.0);
            let mut t = 1000 * MS;
            pl.on_pose(t, pose);
            if remember {
                pl.on_map(t, &seen.view()).unwrap();
            }
            pl.on_map(t, &reset.view()).unwrap();
            assert_eq!(pl.stats.remembered_cells > 0, remember);
            assert!(pl.on_waypoint(goal(1, waypoint_kind::EXPLORE, 5.0, 2.0)));
            let mut closest = f64::INFINITY;
            let mut out = pl.step(t);
            for _ in 0..400 {
                out = step_once(&mut pl, &reset, &mut pose, &mut t, out.twist);
                closest = closest.min(pillar_clearance(pose.point()));
                if out.state == planner_state::ARRIVED {
                    break;
                }
            }
            if remember {
                assert_eq!(out.state, planner_state::ARRIVED, "{out:?} at {pose:?}");
                assert!(closest > 0.25, "passed {closest} m from the pillar");
            } else {
                // Without the pillar in its map the planner drives straight through it: the
                // case the memory is for.
                assert!(closest < 0.25, "{closest}");
            }
        }
    }

    fn copy(room: &Room, origin_x_m: f64) -> MapCopy {
        MapCopy {
            stamp_ns: 0,
            width: Room::W,
            height: Room::H,
            resolution_m: 0.05,
            origin_x_m,
            origin_y_m: 0.0,
            occupancy: room.occ.clone(),
            explored: room.exp.clone(),
        }
    }

    #[test]
    fn carried_obstacles_follow_a_moved_window_and_yield_to_new_observations() {
        let old = copy(&room_with_pillar(), 0.0);
        let mut unknown = Room::new();
        unknown.occ.fill(0);
        unknown.exp.fill(0);
        // The window moved 10 cells (0.5 m) in +x: the pillar's columns 50–59 are 40–49 now.
        let mut new = copy(&unknown, 0.5);
        let kept = carry_obstacles(&old, &mut new);
        assert_eq!(new.occupancy[40 * Room::W + 40], 1);
        assert_eq!(new.occupancy[40 * Room::W + 50], 0);
        // Walls and pillar, less the 10 columns of the old window's left that fell outside.
        let walls_and_pillar = old.occupancy.iter().filter(|v| **v != 0).count();
        assert_eq!(kept, walls_and_pillar - 10 * 2 - (Room::H - 2));
        // A cell the new map observed free keeps the new value.
        let mut observed = copy(&unknown, 0.0);
        observed.explored[40 * Room::W + 55] = 1;
        carry_obstacles(&old, &mut observed);
        assert_eq!(observed.occupancy[40 * Room::W + 55], 0);
        assert_eq!(observed.occupancy[40 * Room::W + 54], 1);
        // Another resolution, or an origin off the cell grid: nothing is carried.
        let mut finer = copy(&unknown, 0.0);
        finer.resolution_m = 0.025;
        assert_eq!(carry_obstacles(&old, &mut finer), 0);
        let mut off = copy(&unknown, 0.012);
        assert_eq!(carry_obstacles(&old, &mut off), 0);
    }
}
