//! What a query is about, as plain values: the kind, the request fields, the candidates, and the
//! options a valid answer may choose from.

use std::sync::Arc;

use ipc_types::{VlmCandidate, VlmRequest, candidate_kind, vlm_flag, vlm_kind};

use crate::prompt::Prompt;
use crate::scene::Scene;

/// The five questions the navigation stack asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// Which unexplored room next (STRIVE §A.7, SysNav C_rq).
    NextRoom,
    /// Switch to a newly discovered room or stay (SysNav C_es).
    EarlyStop,
    /// Is this object the target (§A.9, §A.10)?
    VerifyTarget,
    /// Which candidate `<id_k>` (IntentNav §C.6).
    SelectCandidate,
    /// A pixel goal (Goal2Pixel §D.2.2).
    PixelGoal,
}

impl Kind {
    /// Every kind, in wire order.
    pub const ALL: [Kind; 5] = [
        Kind::NextRoom,
        Kind::EarlyStop,
        Kind::VerifyTarget,
        Kind::SelectCandidate,
        Kind::PixelGoal,
    ];

    /// The kind of a wire value ([`vlm_kind`]).
    pub fn from_wire(v: u32) -> Option<Self> {
        Some(match v {
            vlm_kind::NEXT_ROOM => Kind::NextRoom,
            vlm_kind::EARLY_STOP => Kind::EarlyStop,
            vlm_kind::VERIFY_TARGET => Kind::VerifyTarget,
            vlm_kind::SELECT_CANDIDATE => Kind::SelectCandidate,
            vlm_kind::PIXEL_GOAL => Kind::PixelGoal,
            _ => return None,
        })
    }

    /// The wire value.
    pub fn wire(self) -> u32 {
        match self {
            Kind::NextRoom => vlm_kind::NEXT_ROOM,
            Kind::EarlyStop => vlm_kind::EARLY_STOP,
            Kind::VerifyTarget => vlm_kind::VERIFY_TARGET,
            Kind::SelectCandidate => vlm_kind::SELECT_CANDIDATE,
            Kind::PixelGoal => vlm_kind::PIXEL_GOAL,
        }
    }

    /// Index 0..5, for per-kind tables.
    pub fn index(self) -> usize {
        self.wire() as usize - 1
    }

    /// Name in logs, summaries and answer logs.
    pub fn name(self) -> &'static str {
        match self {
            Kind::NextRoom => "next_room",
            Kind::EarlyStop => "early_stop",
            Kind::VerifyTarget => "verify_target",
            Kind::SelectCandidate => "select_candidate",
            Kind::PixelGoal => "pixel_goal",
        }
    }

    /// Its profile stage (`stage:vlm:<kind>` in `sys/profile`, within the 32-byte entry name), one per kind so the
    /// latency of each query type is its own histogram.
    pub fn stage_name(self) -> &'static str {
        match self {
            Kind::NextRoom => "vlm:next_room",
            Kind::EarlyStop => "vlm:early_stop",
            Kind::VerifyTarget => "vlm:verify_target",
            Kind::SelectCandidate => "vlm:select_candidate",
            Kind::PixelGoal => "vlm:pixel_goal",
        }
    }

    /// The kind named `name` (as [`Kind::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Kind::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// A request as plain values (the fields of `VlmRequest` plus its candidates).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Request {
    pub request_id: u64,
    /// The wire kind (validated into [`Kind`] by [`Request::kind`]).
    pub kind_wire: u32,
    pub flags: u32,
    pub graph_revision: u64,
    pub image_seq: u64,
    pub target: String,
    pub attribute: String,
    pub relation: String,
    pub relation_object: String,
    pub instruction: String,
    pub subject_id: u32,
    pub current_room: u32,
    pub robot_x_m: f32,
    pub robot_y_m: f32,
    pub robot_yaw_rad: f32,
    pub elapsed_s: f32,
    pub deadline_ms: u32,
    pub candidates: Vec<VlmCandidate>,
}

impl Request {
    /// Copies a wire request and its candidates.
    pub fn from_wire(r: &VlmRequest, candidates: &[VlmCandidate]) -> Self {
        Self {
            request_id: r.request_id,
            kind_wire: r.kind,
            flags: r.flags,
            graph_revision: r.graph_revision,
            image_seq: r.image_seq,
            target: r.target.as_str().to_owned(),
            attribute: r.attribute.as_str().to_owned(),
            relation: r.relation.as_str().to_owned(),
            relation_object: r.relation_object.as_str().to_owned(),
            instruction: r.instruction.as_str().to_owned(),
            subject_id: r.subject_id,
            current_room: r.current_room,
            robot_x_m: r.robot_x_m,
            robot_y_m: r.robot_y_m,
            robot_yaw_rad: r.robot_yaw_rad,
            elapsed_s: r.elapsed_s,
            deadline_ms: r.deadline_ms,
            candidates: candidates.to_vec(),
        }
    }

    /// The request's kind, if it is a known one.
    pub fn kind(&self) -> Option<Kind> {
        Kind::from_wire(self.kind_wire)
    }

    /// Asked ahead of need (§B.4).
    pub fn is_prefetch(&self) -> bool {
        self.flags & vlm_flag::PREFETCH != 0
    }

    /// Commits a held prefetch answer.
    pub fn is_commit(&self) -> bool {
        self.flags & vlm_flag::COMMIT != 0
    }

    /// Discards a held prefetch answer.
    pub fn is_discard(&self) -> bool {
        self.flags & vlm_flag::DISCARD != 0
    }

    /// A stable fingerprint of what was asked (kind, task, subject, offered candidates), FNV-1a
    /// 64; the replay backend matches recorded answers by it. Positions and the scene are left
    /// out on purpose: they differ between runs of the same decision by small amounts.
    pub fn fingerprint(&self) -> u64 {
        let mut h = seeker_runtime::checksum::Fnv1a::default();
        h.u32(self.kind_wire);
        for s in [
            &self.target,
            &self.attribute,
            &self.relation,
            &self.relation_object,
        ] {
            h.bytes(s.as_bytes());
            h.u32(0xff);
        }
        h.u32(self.subject_id);
        h.u32(self.current_room);
        for c in &self.candidates {
            h.u32(c.id);
            h.u32(c.kind);
            h.u32(c.ref_id);
        }
        h.0
    }
}

/// What a valid answer may choose from, derived once per query from the request and the scene.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Options {
    /// NEXT_ROOM: rooms that may be chosen (known and unexplored); EARLY_STOP: unused.
    pub rooms: Vec<u32>,
    /// NEXT_ROOM: every room id the scene knows (to tell "explored" from "unknown").
    pub known_rooms: Vec<u32>,
    /// SELECT_CANDIDATE: the offered ids `k` of `<id_k>`.
    pub candidate_ids: Vec<u32>,
    /// VERIFY_TARGET: the request has an attribute / relation constraint.
    pub has_attribute: bool,
    pub has_relation: bool,
}

impl Options {
    /// The options of `request` against `scene`.
    pub fn of(request: &Request, scene: &Scene) -> Self {
        let known_rooms: Vec<u32> = scene.rooms.iter().map(|r| r.id).collect();
        let offered_rooms: Vec<u32> = request
            .candidates
            .iter()
            .filter(|c| c.kind == candidate_kind::ROOM)
            .map(|c| c.ref_id)
            .collect();
        let rooms = scene
            .rooms
            .iter()
            .filter(|r| !r.explored)
            .filter(|r| offered_rooms.is_empty() || offered_rooms.contains(&r.id))
            .map(|r| r.id)
            .collect();
        Self {
            rooms,
            known_rooms,
            candidate_ids: request.candidates.iter().map(|c| c.id).collect(),
            has_attribute: !request.attribute.is_empty(),
            has_relation: !request.relation.is_empty() && !request.relation_object.is_empty(),
        }
    }
}

/// Everything a backend gets: the request, the scene it is asked against, the built prompt.
#[derive(Debug, Clone)]
pub struct Query {
    pub kind: Kind,
    pub request: Request,
    pub scene: Arc<Scene>,
    pub options: Options,
    pub prompt: Prompt,
    /// The episode's time budget (`mission/task` `max_time_s`), 0 = unknown; for eq. 3.1.
    pub max_time_s: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_round_trip_through_wire_values_and_names() {
        for k in Kind::ALL {
            assert_eq!(Kind::from_wire(k.wire()), Some(k));
            assert_eq!(Kind::from_name(k.name()), Some(k));
        }
        assert_eq!(Kind::from_wire(0), None);
        assert_eq!(Kind::from_wire(99), None);
    }

    #[test]
    fn the_fingerprint_ignores_positions_but_not_candidates() {
        let mut a = Request {
            kind_wire: vlm_kind::SELECT_CANDIDATE,
            target: "chair".into(),
            candidates: vec![VlmCandidate {
                id: 0,
                kind: candidate_kind::FRONTIER,
                ref_id: 7,
                ..VlmCandidate::default()
            }],
            ..Request::default()
        };
        let f = a.fingerprint();
        a.robot_x_m = 3.0;
        assert_eq!(a.fingerprint(), f);
        a.candidates[0].ref_id = 8;
        assert_ne!(a.fingerprint(), f);
    }
}
