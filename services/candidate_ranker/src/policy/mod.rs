//! Exploration policies: pure decision modules behind one trait. A policy sees the world (robot,
//! candidates, distance field, scene graph, task) and either chooses a goal now or asks the VLM,
//! naming the geometric choice to take if the answer is late or refused. The ranker owns the VLM
//! bookkeeping (ids, deadlines, late and unknown answers) and target handling.

use std::cell::Cell as StdCell;

use ipc_types::waypoint_kind;

use crate::candidates::{Candidate, distance_to};
use crate::geometry::Pose2;
use crate::grid::DistanceField;
use crate::scene::SceneView;

pub mod intentnav;
pub mod nearest;
pub mod random;
pub mod rooms;
pub mod strive;
pub mod sysnav;

pub use intentnav::IntentNav;
pub use nearest::NearestFrontier;
pub use random::RandomFrontier;
pub use strive::Strive;
pub use sysnav::SysNav;

/// How a decision was reached (`Waypoint::source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// The VLM chose.
    Vlm,
    /// The VLM did not answer usefully (late, refused, absent); a geometric rule chose.
    Fallback,
    /// A geometric rule chose; no VLM was involved.
    Geometric,
    /// A prefetched VLM answer was committed (§B.4).
    Prefetch,
}

impl Source {
    /// The wire string.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Vlm => "vlm",
            Source::Fallback => "fallback",
            Source::Geometric => "geometric",
            Source::Prefetch => "prefetch",
        }
    }
}

/// A goal to drive to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    pub x_m: f32,
    pub y_m: f32,
    /// A [`waypoint_kind`] value.
    pub kind: u32,
    /// Frontier, object or room id.
    pub ref_id: u32,
    pub source: Source,
    /// Why, in a few words (logged at DEBUG).
    pub why: &'static str,
}

impl Choice {
    /// An EXPLORE goal at a candidate.
    pub fn explore(c: &Candidate, source: Source, why: &'static str) -> Self {
        Self {
            x_m: c.x_m,
            y_m: c.y_m,
            kind: waypoint_kind::EXPLORE,
            ref_id: c.ref_id,
            source,
            why,
        }
    }
}

/// A VLM question a policy asks; the ranker assigns nothing, the id comes from [`World::new_request_id`].
#[derive(Debug, Clone, PartialEq)]
pub struct Query {
    pub request_id: u64,
    /// A `vlm_kind` value.
    pub kind: u32,
    /// `vlm_flag` bits.
    pub flags: u32,
    pub subject_id: u32,
    pub candidates: Vec<Candidate>,
}

/// What a policy wants.
#[derive(Debug, Clone, PartialEq)]
pub enum Plan {
    /// Drive there now.
    Go(Choice),
    /// Ask the VLM; keep driving the current goal meanwhile. `fallback` is driven when the robot
    /// has nothing to drive and the answer is late, or when the answer is not usable.
    Ask {
        query: Query,
        fallback: Option<Choice>,
    },
    /// Send a control message to the VLM (prefetch COMMIT/DISCARD) and then decide as `then`.
    Control { query: Query, then: Box<Plan> },
    /// Nothing new: keep driving the current goal.
    Keep,
    /// Nothing to explore.
    Hold,
}

/// Everything a policy may look at for one decision.
pub struct World<'a> {
    pub now_ns: u64,
    pub robot: Pose2,
    pub candidates: &'a [Candidate],
    pub field: Option<&'a DistanceField>,
    pub scene: &'a SceneView,
    /// Seconds since the episode started and the episode's budget (0 = none).
    pub elapsed_s: f32,
    pub budget_s: f32,
    /// The robot reached (or cannot reach) the current goal.
    pub arrived: bool,
    /// Reference id of the goal being driven, if any.
    pub current_ref: Option<u32>,
    pub ids: &'a StdCell<u64>,
}

impl World<'_> {
    /// A fresh request id (unique for this ranker).
    pub fn new_request_id(&self) -> u64 {
        let id = self.ids.get() + 1;
        self.ids.set(id);
        id
    }

    /// Frontier candidates only.
    pub fn frontiers(&self) -> impl Iterator<Item = &Candidate> {
        self.candidates
            .iter()
            .filter(|c| c.kind == ipc_types::candidate_kind::FRONTIER)
    }

    /// Path distance from the robot to a point (Euclidean without a field); `None` = unreachable.
    pub fn distance_to(&self, x_m: f32, y_m: f32) -> Option<f32> {
        distance_to(&self.robot, self.field, x_m, y_m)
    }
}

/// The nearest frontier candidate by path distance.
pub fn nearest_frontier<'a>(w: &'a World<'_>) -> Option<&'a Candidate> {
    w.frontiers()
        .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
}

/// One exploration policy.
pub trait Policy {
    /// Config name (`"intentnav"`).
    fn name(&self) -> &'static str;
    /// A decision is due (trigger, arrival, timer).
    fn plan(&mut self, w: &World) -> Plan;
    /// The answer to `query`: `Some(choice)` when the VLM answered OK, `None` when it timed out,
    /// refused, or answered something unusable (use the fallback).
    fn on_answer(&mut self, w: &World, query: &Query, choice: Option<i32>) -> Plan;
    /// A new scene graph arrived; a policy may want to ask something at once (early stop,
    /// prefetch) or decide again.
    fn on_scene(&mut self, _w: &World) -> Option<Plan> {
        None
    }
    /// The robot is busy with something the policy does not drive (the opening sweep's last
    /// turn): a query worth asking ahead of the first decision, as a prefetch `Ask` (or a
    /// `Control` discarding a stale one first). Nothing is driven meanwhile; the `Ask`'s
    /// fallback only lets the ranker stop waiting for an answer late after its commit.
    fn ahead(&mut self, _w: &World) -> Option<Plan> {
        None
    }
    /// A new episode starts.
    fn reset(&mut self) {}
}

/// Policy names accepted in the config.
pub const POLICIES: [&str; 5] = [
    "nearest_frontier",
    "random_frontier",
    "intentnav",
    "sysnav",
    "strive",
];

#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    pub const ROBOT: Pose2 = Pose2 {
        x_m: 0.0,
        y_m: 0.0,
        yaw_rad: 0.0,
    };

    pub fn frontier(k: u32, ref_id: u32, x: f32, y: f32, d: f32) -> Candidate {
        Candidate {
            id: k,
            kind: ipc_types::candidate_kind::FRONTIER,
            ref_id,
            flags: 0,
            x_m: x,
            y_m: y,
            geometry: crate::geometry::agent_geometry(&ROBOT, x, y),
            distance_m: d,
            birth_frame_seq: 0,
            unknown_m2: 0.0,
        }
    }

    pub fn world<'a>(
        candidates: &'a [Candidate],
        scene: &'a SceneView,
        ids: &'a StdCell<u64>,
    ) -> World<'a> {
        World {
            now_ns: 1,
            robot: ROBOT,
            candidates,
            field: None,
            scene,
            elapsed_s: 0.0,
            budget_s: 0.0,
            arrived: false,
            current_ref: None,
            ids,
        }
    }

    pub fn go(p: &Plan) -> &Choice {
        match p {
            Plan::Go(c) => c,
            other => panic!("expected Go, got {other:?}"),
        }
    }
}
