//! VLM queries and answers (`vlm/request`, `vlm/answer`): every question the navigation stack asks
//! a vision-language model, and its parsed, checked answer (SysNav §B.4, IntentNav §5.2, STRIVE
//! §3.3.2, Goal2Pixel §6).
//!
//! The requester names *what* to decide; the VLM service builds the prompt itself from the latest
//! scene graph, map crop and images, so requests stay small and answers can be replayed.

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    header::{MsgHeader, SliceMessage},
    impl_message,
    name::{Name, Text},
};

/// Values of [`VlmRequest::kind`] and [`VlmAnswer::kind`].
pub mod vlm_kind {
    /// Which unexplored room to explore next (STRIVE §A.3/§A.7, SysNav C_rq); answer: a room id.
    pub const NEXT_ROOM: u32 = 1;
    /// Switch to a newly discovered room or stay (SysNav C_es); answer: 1 = switch, 0 = stay.
    pub const EARLY_STOP: u32 = 2;
    /// Is this object the target, in its context and with the task's constraints (§A.9, §A.10)?
    /// Answer: 1 = yes, 0 = no.
    pub const VERIFY_TARGET: u32 = 3;
    /// Choose one candidate `<id_k>` (IntentNav §5.2, template §C.6); answer: the offered id k.
    pub const SELECT_CANDIDATE: u32 = 4;
    /// A pixel goal `XXX, YYY` in the current image (Goal2Pixel §6, template §D.2.2).
    pub const PIXEL_GOAL: u32 = 5;
}

/// Bits of [`VlmRequest::flags`].
pub mod vlm_flag {
    /// Asked ahead of need (§B.4): hold the answer until the requester commits or discards it.
    pub const PREFETCH: u32 = 1;
    /// The requester commits a held prefetch answer (same `request_id`).
    pub const COMMIT: u32 = 1 << 1;
    /// The requester discards a held prefetch answer (same `request_id`).
    pub const DISCARD: u32 = 1 << 2;
}

/// Values of [`VlmCandidate::kind`].
pub mod candidate_kind {
    pub const FRONTIER: u32 = 1;
    /// A target hypothesis (a scene-graph object of the target category).
    pub const TARGET: u32 = 2;
    pub const ROOM: u32 = 3;
}

/// Bits of [`VlmCandidate::flags`].
pub mod candidate_flag {
    /// A frontier that borders a small enclosed pocket of unknown space (behind furniture, inside
    /// its room): it cannot lead to another room (an inner frontier, thesis app. A.6). Without
    /// the bit a frontier may open onto space not seen yet; senders that do not classify leave it
    /// clear.
    pub const INNER_FRONTIER: u32 = 1;
    /// The candidate the robot is driving to now (the goal of the last decision, not yet
    /// reached): a model that weighs keeping its course against a new choice can tell which
    /// option is the course.
    pub const CURRENT_GOAL: u32 = 2;
}

/// One option offered to the VLM.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.VlmCandidate.v2")]
pub struct VlmCandidate {
    /// The id offered in the prompt (`<id_k>`, or the room index).
    pub id: u32,
    /// A [`candidate_kind`] value.
    pub kind: u32,
    /// The frontier id, object id or room id this option stands for.
    pub ref_id: u32,
    /// [`candidate_flag`] bits (0 from senders that set none).
    pub flags: u32,
    /// Position in the world frame.
    pub x_m: f32,
    pub y_m: f32,
    /// Agent-centric geometry f = [‖p − pₐ‖/W, sin θ, cos θ] (IntentNav eq. 5.4).
    pub geometry: [f32; 3],
    /// Path distance from the robot (penalized distance of eq. 3.1 for rooms), metres.
    pub distance_m: f32,
    /// Camera frame in which the option was first seen (its birth view), 0 = none.
    pub birth_frame_seq: u64,
    /// Area of the enclosed pocket of unknown space an [`candidate_flag::INNER_FRONTIER`]
    /// borders, m²; 0 = not measured or not enclosed. What share of its room the pocket is
    /// tells how likely a target not yet seen in the room hides there.
    pub unknown_m2: f32,
    pub _reserved: u32,
}

impl VlmCandidate {
    /// The area of the enclosed pocket an inner frontier borders, when measured: `None` for
    /// other candidates and for a zero, negative or non-finite area.
    pub fn pocket_m2(&self) -> Option<f32> {
        (self.flags & candidate_flag::INNER_FRONTIER != 0
            && self.unknown_m2 > 0.0
            && self.unknown_m2.is_finite())
        .then_some(self.unknown_m2)
    }
}

/// A query (`vlm/request`); payload: `count` [`VlmCandidate`]s (empty for queries about one
/// subject).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.VlmRequest.v1")]
pub struct VlmRequest {
    pub header: MsgHeader,
    /// Unique per requester; the answer carries it back.
    pub request_id: u64,
    /// A [`vlm_kind`] value.
    pub kind: u32,
    /// [`vlm_flag`] bits.
    pub flags: u32,
    /// Scene-graph revision the request was built on; an answer to an older world is stale.
    pub graph_revision: u64,
    /// Camera frame the query is about (verification, candidate selection, pixel goal).
    pub image_seq: u64,
    /// Target category, e.g. `"chair"`.
    pub target: Name,
    /// Attribute constraint (`"red"`), empty if none.
    pub attribute: Name,
    /// Spatial-relation constraint (`"on"`) and its reference category (`"table"`), empty if none.
    pub relation: Name,
    pub relation_object: Name,
    /// The full task in words (`"find the cup on the table"`).
    pub instruction: Text,
    /// The object (verification) or the newly discovered room (early stop) the query is about.
    pub subject_id: u32,
    /// Room the robot is in (0 = none).
    pub current_room: u32,
    pub robot_x_m: f32,
    pub robot_y_m: f32,
    pub robot_yaw_rad: f32,
    /// Seconds since the episode started (for the penalized distance, eq. 3.1).
    pub elapsed_s: f32,
    /// Answers later than this are useless to the requester; 0 = the service's default.
    pub deadline_ms: u32,
    pub count: u32,
}
impl_message!(VlmRequest, 1);

impl SliceMessage for VlmRequest {
    type Element = VlmCandidate;
    fn expected_len(&self) -> usize {
        self.count as usize
    }
}

/// Values of [`VlmAnswer::status`]. Anything but `OK` means: use your geometric fallback.
pub mod answer_status {
    pub const OK: u32 = 1;
    /// The model answered, but the answer failed parsing or validation (no JSON, a room that is
    /// explored or unknown, an id out of range, a pixel outside the image, empty).
    pub const INVALID: u32 = 2;
    /// No answer within the deadline or the backend's timeout.
    pub const TIMEOUT: u32 = 3;
    /// The backend failed (HTTP error, connection refused, retry budget spent).
    pub const BACKEND_ERROR: u32 = 4;
    /// The world changed under the query (graph revision moved on); the answer was dropped.
    pub const STALE: u32 = 5;
    /// The backend cannot answer this kind (e.g. pixel goals on the prior backend).
    pub const UNSUPPORTED: u32 = 6;
    /// A query of this kind was already in flight; this one was not sent.
    pub const BUSY: u32 = 7;
}

/// The parsed, validated answer to one [`VlmRequest`] (`vlm/answer`).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.VlmAnswer.v1")]
pub struct VlmAnswer {
    pub header: MsgHeader,
    /// The request this answers.
    pub request_id: u64,
    /// The request's [`vlm_kind`].
    pub kind: u32,
    /// An [`answer_status`] value.
    pub status: u32,
    /// NEXT_ROOM: room id; SELECT_CANDIDATE: offered id k; EARLY_STOP / VERIFY_TARGET: 1 or 0;
    /// −1 when `status` is not `OK`.
    pub choice: i32,
    /// PIXEL_GOAL: the pixel in the 0–999 grid of §D.2.2; −1 otherwise.
    pub pixel_x: i32,
    pub pixel_y: i32,
    /// 1 when the answer was served from a held prefetch.
    pub prefetched: u32,
    /// Request received → answer published.
    pub latency_ms: f32,
    /// Confidence of the choice in [0, 1] where the backend gives one.
    pub confidence: f32,
    pub prompt_tokens: u32,
    pub completion_tokens: u32,
    /// Backend that answered (`"prior"`, `"openai:<model>"`, `"replay"`).
    pub backend: Name,
    /// The model's stated reason, or why the answer was refused.
    pub reason: Text,
}
impl_message!(VlmAnswer, 1);
