//! Target hypotheses (IntentNav §C.4, STRIVE §A.9–A.10): a detection buffer over graph revisions,
//! 3D localisation, retreat to a navigable point, the persistence check and the verification
//! stages an object passes before the robot may stop at it.
//!
//! The buffer votes once per scene-graph revision in which the object could be judged: positive
//! when its `last_seen_ns` moved on (it was detected in a new frame), negative when its `missed`
//! count grew (it was in view, unoccluded, and not detected), no vote otherwise (out of view).
//! The graph is where object identity lives; `sensor/detections` carries image boxes without
//! identity, so per-frame votes there would first need the graph's association again.

use std::collections::VecDeque;

use crate::candidates::TargetOption;
use crate::geometry::Pose2;
use crate::grid::{Cell, DistanceField, NavGrid};
use crate::scene::{Object, SceneView};
use ipc_types::scene_flag;

/// Target handling parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetParams {
    /// Buffer length and positives required (§C.4: 2 of the last 3).
    pub window: usize,
    pub required: usize,
    /// Missed detections in view that drop a hypothesis (§C.4: N_miss).
    pub max_missed: u32,
    /// Retreat step towards the robot (§C.4: 0.1 m).
    pub retreat_step_m: f32,
    /// Detector confidence at which a hypothesis is committed when no VLM verdict comes.
    pub fallback_confidence: f32,
    /// Spacing of re-verification viewpoint samples along the path (§A.10: 0.25 m).
    pub viewpoint_step_m: f32,
    /// Seconds before a hypothesis that could not be verified is tried again.
    pub retry_s: f32,
    /// Success radius around the object (§3.4: 1.0 m).
    pub success_radius_m: f32,
    /// How far inside the success radius of the mapped box a stop must end. The mapped box sits
    /// 0.1–0.2 m off the true footprint (depth noise, a side seen edge-on), so a stop 0.85 m
    /// from the mapped near point has ended 1.04 m from a TV's footprint: no success.
    pub stop_margin_m: f32,
}

impl Default for TargetParams {
    fn default() -> Self {
        Self {
            window: 3,
            required: 2,
            max_missed: 5,
            retreat_step_m: 0.1,
            fallback_confidence: 0.5,
            viewpoint_step_m: 0.25,
            retry_s: 5.0,
            success_radius_m: 1.0,
            stop_margin_m: 0.3,
        }
    }
}

/// Largest shift of the target waypoint to a navigable point (§C.4).
pub fn max_shift_m(label: &str) -> f32 {
    let l = label.to_ascii_lowercase();
    if l.contains("toilet") {
        1.5
    } else if l.contains("plant")
        || l == "tv"
        || l.contains("tv_")
        || l.contains("tv ")
        || l.contains("monitor")
    {
        2.0
    } else {
        1.0
    }
}

/// Where a hypothesis stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Seen, not yet stable (fewer positives than the buffer needs).
    Buffering,
    /// Stable; to be verified.
    Accepted,
    /// A VERIFY_TARGET query is in flight (1 = first, 2 = re-verification).
    Verifying(u8),
    /// The first verification passed; re-verify from the better viewpoint.
    Verified,
    /// Both passed (or the fallback committed): stop here.
    Confirmed,
    /// Refused by the VLM (or flagged REJECTED in the graph).
    Rejected,
}

/// One tracked object of the target category.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    pub id: u32,
    pub label: String,
    pub stage: Stage,
    pub confidence: f32,
    votes: VecDeque<bool>,
    last_seen_ns: u64,
    last_missed: u32,
    /// Raw target point p = 0.7·B + 0.3·A.
    pub raw: (f32, f32),
    /// The object's nearest box point B (for the stop tolerance).
    pub near: (f32, f32),
    /// Navigable stop point, when one exists within the label's shift.
    pub goal: Option<(f32, f32)>,
    /// Re-verification viewpoint (§A.10); the goal when no better one exists.
    pub viewpoint: Option<(f32, f32)>,
    /// Distance at which the buffer accepted it (the "original viewpoint").
    pub accepted_distance_m: f32,
    pub best_view_seq: u64,
    pub first_seen_ns: u64,
    /// Not pursued before this time (after an unanswered verification, or when the planner found
    /// no path to it).
    pub retry_at_ns: u64,
    /// Committed without a VLM verdict.
    pub committed_by_fallback: bool,
    /// Stops put off because no point within reach had the object in sight.
    pub blind_stops: u32,
}

impl Hypothesis {
    /// Positive frames among the buffered ones.
    pub fn positives(&self) -> usize {
        self.votes.iter().filter(|v| **v).count()
    }
}

/// 3D localisation from the object's box (§C.4): A is the box centre (the component median), B
/// the box point nearest to the agent (the median of its nearest points); p = 0.7·B + 0.3·A.
pub fn localise(o: &Object, robot: &Pose2) -> ((f32, f32), (f32, f32)) {
    let a = (o.center[0], o.center[1]);
    let (lo, hi) = o.footprint();
    let b = if lo.0.is_finite() && hi.0.is_finite() && lo.1.is_finite() && hi.1.is_finite() {
        (robot.x_m.clamp(lo.0, hi.0), robot.y_m.clamp(lo.1, hi.1))
    } else {
        a
    };
    ((0.7 * b.0 + 0.3 * a.0, 0.7 * b.1 + 0.3 * a.1), b)
}

/// The map a target is localised on: the navigation grid and its distance field, when known.
#[derive(Debug, Clone, Copy, Default)]
pub struct MapView<'a> {
    pub grid: Option<&'a NavGrid>,
    pub field: Option<&'a DistanceField>,
}

/// Free in the dilated grid and, with a field, reachable from the robot.
pub(crate) fn navigable(grid: &NavGrid, field: Option<&DistanceField>, x: f32, y: f32) -> bool {
    grid.at(x, y) == Cell::Free && field.is_none_or(|f| f.distance_m(x, y).is_some())
}

/// A navigable point near `raw` (§C.4) that `accept` takes: retreat towards the robot in
/// `step_m` steps, then probe rings of radial offsets; never farther than `max_shift_m`.
/// Without a map the raw point is pulled towards the robot by half a metre (the planner plans
/// around what it sees).
pub fn retreat(
    map: MapView,
    raw: (f32, f32),
    robot: &Pose2,
    max_shift_m: f32,
    step_m: f32,
    accept: &dyn Fn((f32, f32)) -> bool,
) -> Option<(f32, f32)> {
    let (dx, dy) = (robot.x_m - raw.0, robot.y_m - raw.1);
    let len = dx.hypot(dy);
    let field = map.field;
    let Some(grid) = map.grid else {
        let s = 0.5f32.min(len);
        return Some(if len > 0.0 {
            (raw.0 + dx / len * s, raw.1 + dy / len * s)
        } else {
            raw
        });
    };
    let steps = (max_shift_m / step_m).floor() as usize;
    if len > 0.0 {
        for i in 0..=steps {
            let s = (i as f32 * step_m).min(len);
            let p = (raw.0 + dx / len * s, raw.1 + dy / len * s);
            if navigable(grid, field, p.0, p.1) && accept(p) {
                return Some(p);
            }
        }
    }
    for i in 1..=steps {
        let r = i as f32 * step_m;
        for k in 0..16 {
            let a = k as f32 * std::f32::consts::TAU / 16.0;
            let p = (raw.0 + r * a.cos(), raw.1 + r * a.sin());
            if navigable(grid, field, p.0, p.1) && accept(p) {
                return Some(p);
            }
        }
    }
    None
}

/// Whether a point lies in the room of object `object` (by the graph's room bounds); any point
/// when the graph does not hold the object or places it in no known room.
pub fn own_room_test(scene: &SceneView, object: u32) -> impl Fn((f32, f32)) -> bool + '_ {
    let room = scene
        .object(object)
        .and_then(|o| scene.room(o.room))
        .map_or(0, |r| r.id);
    move |p: (f32, f32)| room == 0 || scene.room_at(p.0, p.1) == room
}

/// The re-verification viewpoint (§A.10): points every `step_m` along the path from the stop
/// point back to the robot; the first, from the object outwards, that sees the whole object in the
/// 79° field of view, has a line of sight to it and is nearer than where the object was accepted
/// (so its box is larger). The stop point itself when none qualifies.
pub fn reverify_viewpoint(
    map: MapView,
    o: &Object,
    near: (f32, f32),
    goal: (f32, f32),
    robot: &Pose2,
    accepted_distance_m: f32,
    step_m: f32,
) -> (f32, f32) {
    let (grid, field) = (map.grid, map.field);
    let centre = (o.center[0], o.center[1]);
    let extent = (o.max[0] - o.min[0]).abs().max((o.max[1] - o.min[1]).abs());
    // The whole object fits a 79° HFOV from extent / (2·tan 39.5°) ≈ 0.61·extent, plus margin.
    let min_view = 0.61 * extent + 0.3;
    let path: Vec<(f32, f32)> = match field.map(|f| f.path_to(goal.0, goal.1)) {
        Some(p) if !p.is_empty() => p,
        _ => {
            let n = (robot.dist_to(goal.0, goal.1) / step_m).ceil().max(1.0) as usize;
            (0..=n)
                .map(|i| {
                    let t = i as f32 / n as f32;
                    (
                        goal.0 + t * (robot.x_m - goal.0),
                        goal.1 + t * (robot.y_m - goal.1),
                    )
                })
                .collect()
        }
    };
    let mut walked = f32::INFINITY;
    let mut prev = goal;
    for &p in &path {
        walked += (p.0 - prev.0).hypot(p.1 - prev.1);
        prev = p;
        if walked < step_m {
            continue;
        }
        walked = 0.0;
        let d = (p.0 - centre.0).hypot(p.1 - centre.1);
        if d < min_view {
            continue;
        }
        if d >= accepted_distance_m {
            break;
        }
        let clear = grid.is_none_or(|g| {
            // Aim just short of the object's face: its own cells are obstacles on the map.
            let (vx, vy) = (p.0 - near.0, p.1 - near.1);
            let l = vx.hypot(vy).max(1e-3);
            let aim = (near.0 + vx / l * 0.35, near.1 + vy / l * 0.35);
            g.line_of_sight(p, aim)
        });
        if clear && grid.is_none_or(|g| g.at(p.0, p.1) == Cell::Free) {
            return p;
        }
    }
    goal
}

/// Every target hypothesis of the episode.
#[derive(Debug, Clone, Default)]
pub struct TargetTracker {
    pub params: TargetParams,
    hyps: Vec<Hypothesis>,
    /// Hypotheses dropped by the persistence check.
    pub dropped: u32,
}

impl TargetTracker {
    pub fn new(params: TargetParams) -> Self {
        Self {
            params,
            hyps: Vec::new(),
            dropped: 0,
        }
    }

    /// Every hypothesis.
    pub fn all(&self) -> &[Hypothesis] {
        &self.hyps
    }

    /// The hypothesis of object `id`.
    pub fn get(&self, id: u32) -> Option<&Hypothesis> {
        self.hyps.iter().find(|h| h.id == id)
    }

    /// Mutable access to the hypothesis of object `id`.
    pub fn get_mut(&mut self, id: u32) -> Option<&mut Hypothesis> {
        self.hyps.iter_mut().find(|h| h.id == id)
    }

    /// Forgets everything (new episode).
    pub fn clear(&mut self) {
        self.hyps.clear();
        self.dropped = 0;
    }

    /// Folds one scene-graph revision in: votes, persistence, graph verdicts, localisation.
    pub fn observe(
        &mut self,
        scene: &SceneView,
        robot: &Pose2,
        grid: Option<&NavGrid>,
        field: Option<&DistanceField>,
    ) {
        let p = self.params;
        let mut dropped = 0;
        self.hyps.retain(|h| {
            let keep = scene
                .object(h.id)
                .is_some_and(|o| o.has(scene_flag::TARGET) && o.missed < p.max_missed);
            if !keep && h.stage != Stage::Rejected {
                dropped += 1;
            }
            keep
        });
        self.dropped += dropped;
        for o in scene.objects.iter().filter(|o| o.has(scene_flag::TARGET)) {
            if o.missed >= p.max_missed {
                continue;
            }
            let h = match self.hyps.iter().position(|h| h.id == o.id) {
                Some(i) => &mut self.hyps[i],
                None => {
                    self.hyps.push(Hypothesis {
                        id: o.id,
                        label: o.label.clone(),
                        stage: Stage::Buffering,
                        confidence: o.confidence,
                        votes: VecDeque::from([true]),
                        last_seen_ns: o.last_seen_ns,
                        last_missed: o.missed,
                        raw: (o.center[0], o.center[1]),
                        near: (o.center[0], o.center[1]),
                        goal: None,
                        viewpoint: None,
                        accepted_distance_m: f32::INFINITY,
                        best_view_seq: o.best_view_seq,
                        first_seen_ns: o.last_seen_ns,
                        retry_at_ns: 0,
                        committed_by_fallback: false,
                        blind_stops: 0,
                    });
                    self.hyps.last_mut().expect("just pushed")
                }
            };
            if o.last_seen_ns > h.last_seen_ns {
                h.votes.push_back(true);
            } else if o.missed > h.last_missed {
                h.votes.push_back(false);
            }
            while h.votes.len() > p.window {
                h.votes.pop_front();
            }
            h.last_seen_ns = h.last_seen_ns.max(o.last_seen_ns);
            h.last_missed = o.missed;
            h.confidence = o.confidence;
            h.best_view_seq = o.best_view_seq;
            if o.has(scene_flag::REJECTED) {
                h.stage = Stage::Rejected;
            }
            // A label the same box mostly shows as something else is not acted on (§C.3's
            // confusions); it may still win its box later.
            if h.stage == Stage::Buffering
                && h.positives() >= p.required
                && !o.has(scene_flag::CONTESTED)
            {
                h.stage = Stage::Accepted;
                let (a, _) = localise(o, robot);
                h.accepted_distance_m = robot.dist_to(a.0, a.1);
            }
            if o.has(scene_flag::VERIFIED)
                && matches!(h.stage, Stage::Accepted | Stage::Verifying(1))
            {
                h.stage = Stage::Verified;
            }
            if h.stage != Stage::Rejected {
                let (raw, near) = localise(o, robot);
                h.raw = raw;
                h.near = near;
                let map = MapView { grid, field };
                // In the object's own room when the graph knows it: retreating towards a
                // robot behind the wall a sink stands against crosses the wall (0.1 m plus the
                // dilation on each side, within the 1 m shift) and the stop ends behind it.
                let shift = max_shift_m(&o.label);
                let own_room = own_room_test(scene, o.id);
                h.goal = retreat(map, raw, robot, shift, p.retreat_step_m, &own_room)
                    .or_else(|| retreat(map, raw, robot, shift, p.retreat_step_m, &|_| true));
                h.viewpoint = h.goal.map(|g| {
                    reverify_viewpoint(
                        map,
                        o,
                        near,
                        g,
                        robot,
                        h.accepted_distance_m,
                        p.viewpoint_step_m,
                    )
                });
            }
        }
    }

    /// Accepted, unrejected, localised hypotheses not waiting for a retry, as candidate options.
    pub fn options(&self, now_ns: u64) -> Vec<TargetOption> {
        // One waiting for a retry (the planner found no path to it) is no option either: a
        // policy choosing it would drive nowhere, and ask again, until the retry.
        self.hyps
            .iter()
            .filter(|h| !matches!(h.stage, Stage::Buffering | Stage::Rejected))
            .filter(|h| h.retry_at_ns <= now_ns)
            .filter_map(|h| {
                let g = h.goal?;
                Some(TargetOption {
                    object_id: h.id,
                    x_m: g.0,
                    y_m: g.1,
                    birth_frame_seq: h.best_view_seq,
                })
            })
            .collect()
    }

    /// The hypothesis to pursue now: one being verified, else a confirmed one, else a verified one,
    /// else the nearest accepted one (by `distance`); none that is waiting for a retry.
    pub fn pursuit(&self, now_ns: u64, distance: impl Fn(f32, f32) -> Option<f32>) -> Option<u32> {
        let rank = |h: &Hypothesis| {
            let waiting = h.retry_at_ns > now_ns;
            match h.stage {
                Stage::Verifying(_) => Some(1),
                _ if waiting => None,
                Stage::Confirmed => Some(0),
                Stage::Verified => Some(1),
                Stage::Accepted => Some(2),
                _ => None,
            }
        };
        // A goal the coarse distance field cannot reach is still pursued, after the reachable
        // ones: the field closes passages the planner passes, and the map around an object
        // against a wall fills in as the robot approaches it. The planner judges (NO_PATH sets
        // a retry).
        self.hyps
            .iter()
            .filter_map(|h| {
                let g = h.goal?;
                let d = distance(g.0, g.1).unwrap_or(f32::INFINITY);
                Some((rank(h)?, d, h.id))
            })
            .min_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)))
            .map(|(_, _, id)| id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneView;
    use crate::scene::tests::{object_element, room_element};
    use ipc_types::{SceneElement, SceneGraph};

    const ROBOT: Pose2 = Pose2 {
        x_m: 0.0,
        y_m: 0.0,
        yaw_rad: 0.0,
    };

    fn scene(revision: u64, objects: &[SceneElement]) -> SceneView {
        SceneView::decode(
            &SceneGraph {
                revision,
                count: objects.len() as u32,
                ..SceneGraph::default()
            },
            objects,
        )
    }

    fn chair(last_seen: u64, missed: u32) -> SceneElement {
        let mut e = object_element(5, "chair", scene_flag::TARGET, (4.0, 0.0));
        e.last_seen_ns = last_seen;
        e.missed = missed;
        e
    }

    #[test]
    fn a_hypothesis_is_accepted_after_two_positive_of_three_frames() {
        let mut t = TargetTracker::new(TargetParams::default());
        t.observe(&scene(1, &[chair(10, 0)]), &ROBOT, None, None);
        assert_eq!(
            t.get(5).unwrap().stage,
            Stage::Buffering,
            "one frame is not enough"
        );
        // Out of view: no vote either way.
        t.observe(&scene(2, &[chair(10, 0)]), &ROBOT, None, None);
        assert_eq!(t.get(5).unwrap().stage, Stage::Buffering);
        t.observe(&scene(3, &[chair(20, 0)]), &ROBOT, None, None);
        assert_eq!(t.get(5).unwrap().stage, Stage::Accepted);
        assert_eq!(t.options(0).len(), 1);
        // No path to it: no option until its retry.
        t.get_mut(5).unwrap().retry_at_ns = 20;
        assert!(t.options(19).is_empty());
        assert_eq!(t.options(20).len(), 1);
    }

    #[test]
    fn a_contested_label_is_not_accepted_until_it_wins_its_box() {
        let contested = |seen: u64| {
            let mut e = chair(seen, 0);
            e.flags |= scene_flag::CONTESTED;
            e
        };
        let mut t = TargetTracker::new(TargetParams::default());
        for (rev, seen) in [(1, 10), (2, 20), (3, 30)] {
            t.observe(&scene(rev, &[contested(seen)]), &ROBOT, None, None);
        }
        assert_eq!(t.get(5).unwrap().stage, Stage::Buffering);
        t.observe(&scene(4, &[chair(40, 0)]), &ROBOT, None, None);
        assert_eq!(t.get(5).unwrap().stage, Stage::Accepted);
    }

    #[test]
    fn one_positive_between_misses_is_not_accepted() {
        let mut t = TargetTracker::new(TargetParams::default());
        t.observe(&scene(1, &[chair(10, 0)]), &ROBOT, None, None);
        t.observe(&scene(2, &[chair(10, 1)]), &ROBOT, None, None);
        t.observe(&scene(3, &[chair(10, 2)]), &ROBOT, None, None);
        // Buffer now: miss, miss (the first positive fell out after the window).
        t.observe(&scene(4, &[chair(30, 0)]), &ROBOT, None, None);
        let h = t.get(5).unwrap();
        assert_eq!(h.positives(), 1, "window of 3: miss, miss, hit");
        assert_eq!(h.stage, Stage::Buffering);
        assert!(t.options(0).is_empty());
    }

    /// A tracker holding chair 5, accepted after two positive frames.
    fn accepted_chair() -> TargetTracker {
        let mut t = TargetTracker::new(TargetParams::default());
        t.observe(&scene(1, &[chair(10, 0)]), &ROBOT, None, None);
        t.observe(&scene(2, &[chair(20, 0)]), &ROBOT, None, None);
        assert_eq!(t.get(5).unwrap().stage, Stage::Accepted);
        t
    }

    #[test]
    fn a_target_missed_too_often_in_view_is_dropped() {
        let mut t = accepted_chair();
        t.observe(&scene(3, &[chair(20, 5)]), &ROBOT, None, None);
        assert!(t.get(5).is_none());
        assert_eq!(t.dropped, 1);
    }

    #[test]
    fn a_target_the_coarse_field_cannot_reach_is_still_pursued_unless_waiting_for_a_retry() {
        let mut t = accepted_chair();
        assert_eq!(
            t.pursuit(0, |_, _| None),
            Some(5),
            "unreachable on the field"
        );
        // Waiting for a retry it is not pursued, reachable or not.
        t.get_mut(5).unwrap().retry_at_ns = 100;
        assert_eq!(t.pursuit(50, |_, _| Some(1.0)), None);
        assert_eq!(t.pursuit(100, |_, _| None), Some(5));
    }

    #[test]
    fn a_rejected_object_is_never_offered() {
        let mut t = TargetTracker::new(TargetParams::default());
        let mut c = chair(10, 0);
        t.observe(&scene(1, &[c]), &ROBOT, None, None);
        c.last_seen_ns = 20;
        c.flags |= scene_flag::REJECTED;
        t.observe(&scene(2, &[c]), &ROBOT, None, None);
        assert_eq!(t.get(5).unwrap().stage, Stage::Rejected);
        assert!(t.options(0).is_empty());
        assert!(t.pursuit(0, |_, _| Some(1.0)).is_none());
    }

    #[test]
    fn the_target_point_is_biased_to_the_visible_side() {
        let o = SceneView::decode(
            &SceneGraph::default(),
            &[object_element(1, "chair", scene_flag::TARGET, (4.0, 0.0))],
        )
        .objects[0]
            .clone();
        let (p, b) = localise(&o, &ROBOT);
        // B = (3.75, 0), A = (4, 0): p = 0.7·3.75 + 0.3·4 = 3.825.
        assert!((b.0 - 3.75).abs() < 1e-5 && (p.0 - 3.825).abs() < 1e-5 && p.1.abs() < 1e-5);
    }

    fn map(g: &NavGrid) -> MapView<'_> {
        MapView {
            grid: Some(g),
            field: None,
        }
    }

    fn blocked_grid() -> NavGrid {
        // 0.1 m cells over [0, 6] × [−3, 3]: free, with an obstacle block [2, 5] × [−1.5, 1.5].
        let mut g = NavGrid::unknown(60, 60, 0.1, (0.0, -3.0));
        for r in 0..60 {
            for c in 0..60 {
                let (x, y) = g.center_of(c, r);
                let occ = (2.0..5.0).contains(&x) && (-1.5..1.5).contains(&y);
                g.set(c, r, if occ { Cell::Occupied } else { Cell::Free });
            }
        }
        g
    }

    #[test]
    fn a_target_against_a_wall_retreats_into_its_own_room_not_through_the_wall() {
        // Two rooms split at x = 3 m; a sink against the wall's far side (its dilated cells and
        // the wall's merge: x in [2.75, 3.75], |y| < 0.5 for the sink), the robot in the other
        // room at (1, 0).
        let g = crate::grid::tests::sink_behind_wall();
        let sink = SceneElement {
            parent: 2,
            ..object_element(5, "sink", scene_flag::TARGET, (3.5, 0.0))
        };
        let sc = scene(
            1,
            &[
                room_element(1, 0, (0.0, -3.0), (3.0, 3.0)),
                room_element(2, 0, (3.0, -3.0), (6.0, 3.0)),
                sink,
            ],
        );
        let robot = Pose2 {
            x_m: 1.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        let raw = (3.5, 0.0);
        let anywhere = retreat(map(&g), raw, &robot, 1.0, 0.1, &|_| true).unwrap();
        assert!(
            anywhere.0 < 2.75,
            "towards the robot: through the wall {anywhere:?}"
        );
        let own = own_room_test(&sc, sc.objects[0].id);
        let p = retreat(map(&g), raw, &robot, 1.0, 0.1, &own).unwrap();
        assert!(p.0 > 3.25 && g.at(p.0, p.1) == Cell::Free, "{p:?}");
        assert_eq!(sc.room_at(p.0, p.1), 2);
        // The tracker localises it there.
        let mut t = TargetTracker::new(TargetParams::default());
        t.observe(&sc, &robot, Some(&g), None);
        let goal = t.get(5).and_then(|h| h.goal).unwrap();
        assert!(goal.0 > 3.25, "{goal:?}");
        // An object in no known room: any navigable point.
        let lost = SceneElement {
            parent: 9,
            ..object_element(6, "sink", scene_flag::TARGET, (3.5, 0.0))
        };
        let sc = scene(1, &[room_element(1, 0, (0.0, -3.0), (3.0, 3.0)), lost]);
        assert!(own_room_test(&sc, sc.objects[0].id)((1.0, 0.0)));
    }

    #[test]
    fn retreat_moves_towards_the_robot_until_navigable_within_the_label_shift() {
        let g = blocked_grid();
        let robot = Pose2 {
            x_m: 1.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        // From (2.5, 0) the first free cell towards the robot is below x = 2 m: a 0.6 m shift.
        let p = retreat(map(&g), (2.5, 0.0), &robot, 1.0, 0.1, &|_| true).unwrap();
        assert!(p.0 < 2.0 && p.0 > 1.8 && p.1.abs() < 1e-6, "{p:?}");
        // From (3.55, 0) the nearest free cell is 1.45 m away (x ≥ 5): refused for a chair ...
        assert!(
            retreat(
                map(&g),
                (3.55, 0.0),
                &robot,
                max_shift_m("chair"),
                0.1,
                &|_| true
            )
            .is_none()
        );
        // ... and found for a toilet (1.5 m) by radial probing, since retreating needs 1.55 m.
        let t = retreat(
            map(&g),
            (3.55, 0.0),
            &robot,
            max_shift_m("toilet"),
            0.1,
            &|_| true,
        )
        .unwrap();
        assert!(t.0 >= 5.0 && (t.0 - 3.55).hypot(t.1) <= 1.5 + 1e-4, "{t:?}");
        assert_eq!(max_shift_m("potted plant"), 2.0);
        assert_eq!(max_shift_m("tv_monitor"), 2.0);
        assert_eq!(max_shift_m("cup"), 1.0);
    }

    #[test]
    fn the_reverification_viewpoint_is_nearer_than_acceptance_and_sees_the_whole_object() {
        let mut g = NavGrid::unknown(100, 20, 0.1, (0.0, -1.0));
        for r in 0..20 {
            for c in 0..100 {
                g.set(c, r, Cell::Free);
            }
        }
        let o = SceneView::decode(
            &SceneGraph::default(),
            &[object_element(1, "chair", scene_flag::TARGET, (9.0, 0.0))],
        )
        .objects[0]
            .clone();
        let robot = Pose2 {
            x_m: 1.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        let (raw, near) = localise(&o, &robot);
        let v = reverify_viewpoint(map(&g), &o, near, raw, &robot, 8.0, 0.25);
        let d = (v.0 - 9.0).hypot(v.1);
        assert!((0.61 * 0.5 + 0.3..8.0).contains(&d), "{v:?} at {d}");
        assert!(d < 1.5, "the first qualifying point from the object: {d}");
    }
}
