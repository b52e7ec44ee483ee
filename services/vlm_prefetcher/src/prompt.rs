//! Prompts for every query kind, following the structure and fields of the thesis templates:
//! next room (§A.7, SysNav C_rq), early stop (SysNav C_es), target verification (§A.9, §A.10),
//! candidate selection (§C.6) and pixel goals (§D.2.2). The wording is this product's.
//!
//! A prompt is a system text, a user text, images (PNG data URIs, only for backends that take
//! them) and, where the answer has a fixed shape, a JSON schema for structured output.

use std::sync::Arc;

use ipc_types::{candidate_flag, candidate_kind};
use serde_json::{Value, json};

use crate::images::{FrameRing, Image};
use crate::query::{Kind, Options, Request};
use crate::scene::{Room, Scene};

/// One image of a prompt. Its PNG data URI is made when a backend asks for it (on the worker
/// thread, not the service loop) and cached with the image.
#[derive(Debug, Clone)]
pub struct ImagePart {
    /// What the image is (`"bev"`, `"candidate <id_3>"`, `"current"`).
    pub caption: String,
    pub image: Arc<Image>,
}

impl ImagePart {
    /// `data:image/png;base64,…`.
    pub fn data_uri(&self) -> Arc<str> {
        self.image.data_uri()
    }
}

impl PartialEq for ImagePart {
    fn eq(&self, other: &Self) -> bool {
        self.caption == other.caption && Arc::ptr_eq(&self.image, &other.image)
    }
}

/// A built prompt.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prompt {
    pub system: String,
    pub user: String,
    pub images: Vec<ImagePart>,
    /// JSON schema of the answer for `response_format` (none for pixel goals).
    pub schema: Option<Value>,
}

/// Where the prompt's images come from; `None` fields leave images out.
#[derive(Debug, Default, Clone, Copy)]
pub struct ImageSources<'a> {
    /// The latest BEV crop (`map/crop`).
    pub bev: Option<&'a Arc<Image>>,
    /// Recent camera frames (`sensor/rgb`).
    pub frames: Option<&'a FrameRing>,
}

/// Goal2Pixel history keyframes sent with a pixel-goal query.
pub const PIXEL_HISTORY: usize = 4;
/// Width W normalising candidate distances in eq. 5.4 when a request gives none, metres.
pub const GEOMETRY_WIDTH_M: f32 = 10.0;
/// A visited viewpoint this close to the straight path to a room counts as passed (eq. 3.1's n).
const PATH_CORRIDOR_M: f32 = 1.0;

/// A room's travel distance, plain and penalized (eq. 3.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomDistance {
    /// Path distance from the robot (the requester's, else straight-line), metres.
    pub geo_m: f32,
    /// Explored viewpoints passed on the way (n_j).
    pub passed: u32,
    /// (1 + t / 2T_max)^n · d_geo.
    pub penalized_m: f32,
}

/// eq. 3.1 for `room`: d_geo is the requester's distance for an offered room, else the
/// straight line to the nearest viewpoint of the room (else its centre); n counts visited
/// viewpoints of other rooms within 1 m of that line; t is the elapsed time, T_max the budget.
pub fn room_distance(
    scene: &Scene,
    request: &Request,
    room: &Room,
    max_time_s: f32,
) -> RoomDistance {
    let (rx, ry) = (request.robot_x_m, request.robot_y_m);
    let goal = scene
        .viewpoints_in(room.id)
        .map(|v| (v.position_m[0], v.position_m[1]))
        .min_by(|a, b| {
            let da = (a.0 - rx).hypot(a.1 - ry);
            let db = (b.0 - rx).hypot(b.1 - ry);
            da.total_cmp(&db)
        })
        .unwrap_or((room.center_m[0], room.center_m[1]));
    let offered = request
        .candidates
        .iter()
        .find(|c| c.kind == candidate_kind::ROOM && c.ref_id == room.id && c.distance_m > 0.0)
        .map(|c| c.distance_m);
    let geo_m = offered.unwrap_or_else(|| (goal.0 - rx).hypot(goal.1 - ry));
    let passed = scene
        .viewpoints
        .iter()
        .filter(|v| v.visited && v.room != room.id)
        .filter(|v| {
            point_segment_distance((v.position_m[0], v.position_m[1]), (rx, ry), goal)
                <= PATH_CORRIDOR_M
        })
        .count() as u32;
    let factor = if max_time_s > 0.0 {
        (1.0 + request.elapsed_s.max(0.0) / (2.0 * max_time_s)).powi(passed as i32)
    } else {
        1.0
    };
    RoomDistance {
        geo_m,
        passed,
        penalized_m: factor * geo_m,
    }
}

fn point_segment_distance(p: (f32, f32), a: (f32, f32), b: (f32, f32)) -> f32 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
}

/// The target in words: the instruction when given, else "find the <target>".
fn goal_text(r: &Request) -> String {
    let mut g = if r.attribute.is_empty() {
        r.target.clone()
    } else {
        format!("{} {}", r.attribute, r.target)
    };
    if !r.relation.is_empty() && !r.relation_object.is_empty() {
        g = format!("{g} {} the {}", r.relation, r.relation_object);
    }
    if r.instruction.is_empty() {
        format!("Find the <{g}>.")
    } else {
        format!("{} (target: <{g}>)", r.instruction)
    }
}

const SCENE_FIELDS: &str = "\
The scene JSON has three lists.
- objects: object_idx (identifier), class (category), position (x, y, z in metres), confidence \
(of the category), size (box extent in metres).
- viewpoints: viewpoint_idx, position, state (1 visited, 0 not yet), has_frontier (true: unknown \
space is visible from there; false: seen from afar, small objects may be unclear), objects \
(indices of objects visible from it).
- rooms: room_idx, class (room category or \"unknown\"), state (1 fully explored, 0 partially), \
distance (metres to travel, longer for paths back through explored space), viewpoints and \
objects (indices) in the room.";

fn robot_text(scene: &Scene, r: &Request) -> String {
    let room = if r.current_room != 0 {
        r.current_room
    } else {
        scene.current_room
    };
    let history: Vec<String> = scene
        .viewpoints
        .iter()
        .filter(|v| v.visited)
        .map(|v| format!("[{:.2}, {:.2}]", v.position_m[0], v.position_m[1]))
        .collect();
    let mut s = format!(
        "You are at position [{:.2}, {:.2}], heading {:.0} degrees, in room {room}.",
        r.robot_x_m,
        r.robot_y_m,
        r.robot_yaw_rad.to_degrees()
    );
    if !history.is_empty() {
        s.push_str(&format!("\nVisited so far: {}.", history.join(" -> ")));
    }
    s
}

fn scene_json(scene: &Scene, r: &Request, max_time_s: f32) -> String {
    let j = scene.to_json(&|room| room_distance(scene, r, room, max_time_s).penalized_m);
    serde_json::to_string(&j).unwrap_or_default()
}

/// `{"type": ty, "enum": values}`, or just the type when there is nothing to enumerate (an empty
/// enum is not a valid schema; the validator refuses whatever comes back).
fn enum_or(ty: &str, values: Value, empty: bool) -> Value {
    if empty {
        json!({ "type": ty })
    } else {
        json!({ "type": ty, "enum": values })
    }
}

fn object_schema(props: Value, required: &[&str]) -> Value {
    json!({
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": false,
    })
}

/// Builds the prompt of a query of `kind`.
pub fn build(
    kind: Kind,
    scene: &Scene,
    r: &Request,
    options: &Options,
    max_time_s: f32,
    images: ImageSources<'_>,
) -> Prompt {
    match kind {
        Kind::NextRoom => next_room(scene, r, options, max_time_s),
        Kind::EarlyStop => early_stop(scene, r, max_time_s),
        Kind::VerifyTarget => verify(scene, r, options, images),
        Kind::SelectCandidate => select_candidate(r, options, images),
        Kind::PixelGoal => pixel_goal(r, images),
    }
}

fn next_room(scene: &Scene, r: &Request, options: &Options, max_time_s: f32) -> Prompt {
    let system = format!(
        "You control a wheeled robot searching a house it has never seen for an object named in \
an instruction. The room you are in is done. Pick the next room to explore from the partially \
explored rooms of the scene JSON, so that the object is found as soon as possible.\n\n\
You get: the instruction; where you are and where you have been; the scene JSON.\n{SCENE_FIELDS}\n\n\
Weigh, for each partially explored room: how well its objects and category fit the target, how \
far it is, and whether going there keeps your momentum instead of backtracking.\n\n\
Answer with one JSON object: \"steps\" (your reasoning), \"final_answer\" (the room_idx you \
choose; it must be a partially explored room), \"reason\" (one sentence)."
    );
    let user = format!(
        "Instruction: {}\n{}\nScene JSON: {}\nPartially explored rooms you may choose: {:?}",
        goal_text(r),
        robot_text(scene, r),
        scene_json(scene, r, max_time_s),
        options.rooms
    );
    let schema = object_schema(
        json!({
            "steps": {"type": "string"},
            "final_answer": enum_or("integer", json!(options.rooms), options.rooms.is_empty()),
            "reason": {"type": "string"},
        }),
        &["steps", "final_answer", "reason"],
    );
    Prompt {
        system,
        user,
        images: Vec::new(),
        schema: Some(schema),
    }
}

fn early_stop(scene: &Scene, r: &Request, max_time_s: f32) -> Prompt {
    let current = if r.current_room != 0 {
        r.current_room
    } else {
        scene.current_room
    };
    let state = scene
        .room(current)
        .map(|room| match (room.true_frontier, room.inner_frontier) {
            (true, _) => "still has frontiers on its boundary",
            (false, true) => "has only small unexplored pockets left inside it (inner frontiers)",
            (false, false) => "is explored",
        })
        .unwrap_or("is not in the scene graph");
    let system = format!(
        "You control a wheeled robot searching a house for an object named in an instruction. \
While exploring the current room, a new room was discovered. Decide whether to leave the current \
room now and switch to the new one, or to stay and finish the current room first.\n\n{SCENE_FIELDS}\n\n\
Weigh how likely the target is in the remaining part of the current room against how likely it \
is in the new room, and the travel needed.\n\n\
Answer with one JSON object: \"steps\" (your reasoning), \"final_answer\" (\"switch\" or \"stay\"), \
\"reason\" (one sentence)."
    );
    let user = format!(
        "Instruction: {}\n{}\nThe current room {current} {state}. Newly discovered room: {}.\nScene JSON: {}",
        goal_text(r),
        robot_text(scene, r),
        r.subject_id,
        scene_json(scene, r, max_time_s)
    );
    let schema = object_schema(
        json!({
            "steps": {"type": "string"},
            "final_answer": {"type": "string", "enum": ["switch", "stay"]},
            "reason": {"type": "string"},
        }),
        &["steps", "final_answer", "reason"],
    );
    Prompt {
        system,
        user,
        images: Vec::new(),
        schema: Some(schema),
    }
}

fn frame(images: &ImageSources<'_>, seq: u64) -> Option<Arc<Image>> {
    (seq != 0)
        .then(|| images.frames.and_then(|f| f.get(seq)))
        .flatten()
}

fn verify(scene: &Scene, r: &Request, options: &Options, images: ImageSources<'_>) -> Prompt {
    let system =
        "You check object detections for a robot searching a house. A detector reported a \
possible target. Judge, from the object's own evidence and from its surroundings (the room's \
category and the other objects in it), whether it really is the target and whether it meets the \
task's constraints. Reject detections that make no sense in their context.\n\n\
Answer with one JSON object: \"steps\" (your reasoning), \"final_answer\" (\"yes\" or \"no\"), \
\"attribute_match\" and \"relation_match\" (true, false, or null when the task has no such \
constraint or it cannot be judged), \"reason\" (one sentence)."
            .to_owned();
    let mut user = format!("Instruction: {}\n", goal_text(r));
    match scene.object(r.subject_id) {
        Some(o) => {
            user.push_str(&format!(
                "Detection: object {} of class '{}', confidence {:.2}, seen {} times, at [{:.2}, {:.2}, {:.2}], size [{:.2}, {:.2}, {:.2}].\n",
                o.id, o.label, o.confidence, o.observations, o.center_m[0], o.center_m[1], o.center_m[2],
                o.size_m[0], o.size_m[1], o.size_m[2]
            ));
            let room = scene.room(o.room);
            user.push_str(&format!(
                "It is in room {} (class '{}').\n",
                o.room,
                room.map(|r| r.label.as_str()).unwrap_or("unknown")
            ));
            let others: Vec<String> = scene
                .objects_in(o.room)
                .filter(|x| x.id != o.id)
                .map(|x| format!("{} ({:.2})", x.label, x.confidence))
                .collect();
            user.push_str(&format!(
                "Other objects in that room: {}.\n",
                others.join(", ")
            ));
            let rels: Vec<String> = scene
                .relations_of(o.id)
                .map(|(rel, other)| {
                    let name = scene.object(other).map(|x| x.label.as_str()).unwrap_or("?");
                    format!("{rel} {name}")
                })
                .collect();
            if !rels.is_empty() {
                user.push_str(&format!("Known spatial relations: {}.\n", rels.join(", ")));
            }
        }
        None => user.push_str(&format!(
            "Detection: object {} (not in the scene graph).\n",
            r.subject_id
        )),
    }
    if options.has_attribute {
        user.push_str(&format!("Attribute to check: {}.\n", r.attribute));
    }
    if options.has_relation {
        user.push_str(&format!(
            "Relation to check: {} the {}.\n",
            r.relation, r.relation_object
        ));
    }
    let mut parts = Vec::new();
    let best = scene
        .object(r.subject_id)
        .map(|o| o.best_view_seq)
        .unwrap_or(0);
    for (caption, seq) in [("best view", best), ("current view", r.image_seq)] {
        if let Some(uri) = frame(&images, seq)
            && !parts
                .iter()
                .any(|p: &ImagePart| Arc::ptr_eq(&p.image, &uri))
        {
            user.push_str(&format!("Image '{caption}' attached.\n"));
            parts.push(ImagePart {
                caption: caption.to_owned(),
                image: uri,
            });
        }
    }
    let schema = object_schema(
        json!({
            "steps": {"type": "string"},
            "final_answer": {"type": "string", "enum": ["yes", "no"]},
            "attribute_match": {"type": ["boolean", "null"]},
            "relation_match": {"type": ["boolean", "null"]},
            "reason": {"type": "string"},
        }),
        &[
            "steps",
            "final_answer",
            "attribute_match",
            "relation_match",
            "reason",
        ],
    );
    Prompt {
        system,
        user,
        images: parts,
        schema: Some(schema),
    }
}

fn select_candidate(r: &Request, options: &Options, images: ImageSources<'_>) -> Prompt {
    let system = format!(
        "You are a robot searching an indoor environment.\nInputs:\n\
- A bird's-eye-view grid map <image_bev>: free space white, occupied black, unexplored gray, \
frontier candidates green dots, your pose and heading a red arrow, your past path a blue line, \
your camera's field of view a yellow cone, and possibly an orange dot where the goal was \
detected.\n\
- Every candidate comes with an egocentric RGB memory image <image_ego> taken where it was first \
seen, and its geometry f = [distance / W, sin(bearing), cos(bearing)] relative to your heading; \
type=inner_frontier marks a small enclosed unexplored pocket inside a room (behind furniture), \
which cannot lead to another room, and unseen_m2 its area: the rest of that room was seen; \
current_goal marks the candidate you are driving to now \
(switching away from it costs the way back).\n\
- Goal: search for and navigate to **{}**.",
        goal_text(r)
    );
    let mut parts = Vec::new();
    let mut user = String::new();
    if let Some(bev) = images.bev {
        parts.push(ImagePart {
            caption: "bev".into(),
            image: bev.clone(),
        });
        user.push_str("<image_bev>\n");
    }
    user.push_str(&format!(
        "<state> pos=({:.2}, {:.2}) yaw_deg={:.0} <e_s>\n",
        r.robot_x_m,
        r.robot_y_m,
        r.robot_yaw_rad.to_degrees()
    ));
    for c in &r.candidates {
        let kind = match c.kind {
            candidate_kind::TARGET => "target",
            candidate_kind::ROOM => "room",
            _ if c.flags & candidate_flag::INNER_FRONTIER != 0 => "inner_frontier",
            _ => "frontier",
        };
        user.push_str(&format!(
            "<cand> <id_{}> type={kind} pos=({:.2}, {:.2}) f=[{:.3}, {:.3}, {:.3}] distance={:.2}m",
            c.id, c.x_m, c.y_m, c.geometry[0], c.geometry[1], c.geometry[2], c.distance_m
        ));
        if let Some(m2) = c.pocket_m2() {
            user.push_str(&format!(" unseen_m2={m2:.1}"));
        }
        if c.flags & candidate_flag::CURRENT_GOAL != 0 {
            user.push_str(" current_goal");
        }
        if let Some(uri) = frame(&images, c.birth_frame_seq) {
            user.push_str(" <image_ego>");
            parts.push(ImagePart {
                caption: format!("candidate <id_{}>", c.id),
                image: uri,
            });
        }
        user.push_str(" </cand>\n");
    }
    user.push_str("Choose one candidate token. Output only one token in the form <id_k>.");
    let ids: Vec<String> = options
        .candidate_ids
        .iter()
        .map(|k| format!("<id_{k}>"))
        .collect();
    let schema = object_schema(
        json!({"candidate": enum_or("string", json!(ids), ids.is_empty())}),
        &["candidate"],
    );
    Prompt {
        system,
        user,
        images: parts,
        schema: Some(schema),
    }
}

fn pixel_goal(r: &Request, images: ImageSources<'_>) -> Prompt {
    let system =
        "You are an indoor navigation agent that follows a language instruction. From the \
current egocentric image, give the next navigation target as one pixel coordinate pair X, Y, both \
integers from 000 to 999 (normalised horizontal and vertical position in the image).\n\
Reserved coordinates for special actions:\nTURN_LEFT = (000, 500)\nTURN_RIGHT = (999, 500)\n\
STOP = (500, 999)\n\
To move on, give the farthest navigable pixel towards the goal that you can see. If nothing \
navigable is visible ahead, turn. When you are within 1.5 m of the destination, stop.\n\
Reply with the coordinate pair only, as XXX, YYY."
            .to_owned();
    let mut parts = Vec::new();
    let current = frame(&images, r.image_seq).or_else(|| images.frames.and_then(|f| f.latest()));
    if let Some(uri) = current {
        parts.push(ImagePart {
            caption: "current".into(),
            image: uri,
        });
    }
    if let Some(ring) = images.frames {
        let newest = if r.image_seq != 0 {
            r.image_seq
        } else {
            u64::MAX
        };
        let mut seq = newest;
        while parts.len() <= PIXEL_HISTORY {
            let Some(prev) =
                (1..=8u64).find_map(|d| seq.checked_sub(d * 10).and_then(|s| ring.get(s)))
            else {
                break;
            };
            seq = prev.seq;
            parts.push(ImagePart {
                caption: format!("history {}", parts.len()),
                image: prev,
            });
        }
    }
    let user = format!(
        "Instruction: {}\nInput: the current egocentric image (first) and {} history keyframes, newest first.\n\
Output: one pixel coordinate pair in the form XXX, YYY.",
        if r.instruction.is_empty() {
            goal_text(r)
        } else {
            r.instruction.clone()
        },
        parts.len().saturating_sub(1)
    );
    Prompt {
        system,
        user,
        images: parts,
        schema: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::two_rooms;
    use ipc_types::{VlmCandidate, scene_flag};

    fn request(kind: Kind) -> Request {
        Request {
            kind_wire: kind.wire(),
            target: "toilet".into(),
            robot_x_m: 2.0,
            robot_y_m: 2.0,
            current_room: 1,
            ..Request::default()
        }
    }

    #[test]
    fn the_penalized_distance_grows_with_time_for_paths_through_explored_space() {
        let scene = Scene::decode(1, 1, &two_rooms());
        let mut r = request(Kind::NextRoom);
        r.robot_x_m = 0.5;
        r.robot_y_m = 2.0;
        let room = scene.room(2).unwrap();
        let early = room_distance(&scene, &r, room, 100.0);
        assert_eq!(
            early.passed, 1,
            "the visited viewpoint at (2, 2) lies on the way"
        );
        assert!(
            (early.penalized_m - early.geo_m).abs() < 1e-5,
            "t = 0: no penalty"
        );
        r.elapsed_s = 100.0;
        let late = room_distance(&scene, &r, room, 100.0);
        assert!(
            (late.penalized_m - 1.5 * late.geo_m).abs() < 1e-4,
            "(1 + 1/2)^1"
        );
        r.candidates.push(VlmCandidate {
            kind: candidate_kind::ROOM,
            ref_id: 2,
            distance_m: 9.0,
            ..VlmCandidate::default()
        });
        assert_eq!(
            room_distance(&scene, &r, room, 100.0).geo_m,
            9.0,
            "the requester's path distance wins"
        );
    }

    #[test]
    fn the_next_room_prompt_carries_the_scene_json_and_the_offered_rooms() {
        let scene = Scene::decode(1, 1, &two_rooms());
        let r = request(Kind::NextRoom);
        let o = Options::of(&r, &scene);
        let p = build(Kind::NextRoom, &scene, &r, &o, 0.0, ImageSources::default());
        assert!(p.user.contains("Find the <toilet>."));
        assert!(p.user.contains("\"room_idx\":2"));
        assert!(p.user.contains("choose: [2, 3]"));
        assert!(p.system.contains("final_answer"));
        assert_eq!(
            p.schema.unwrap()["properties"]["final_answer"]["enum"],
            json!([2, 3])
        );
    }

    #[test]
    fn the_candidate_prompt_pairs_candidates_with_their_birth_views() {
        let mut ring = FrameRing::new(4);
        ring.push(Image::from_strided(40, 2, 2, 6, &[9; 12], 224).unwrap());
        let bev = Arc::new(Image::from_strided(1, 2, 2, 6, &[0; 12], 224).unwrap());
        let mut r = request(Kind::SelectCandidate);
        r.candidates = vec![
            VlmCandidate {
                id: 0,
                kind: candidate_kind::FRONTIER,
                birth_frame_seq: 40,
                ..VlmCandidate::default()
            },
            VlmCandidate {
                id: 1,
                kind: candidate_kind::TARGET,
                birth_frame_seq: 39,
                ..VlmCandidate::default()
            },
            VlmCandidate {
                id: 2,
                kind: candidate_kind::FRONTIER,
                flags: candidate_flag::INNER_FRONTIER | candidate_flag::CURRENT_GOAL,
                unknown_m2: 1.26,
                ..VlmCandidate::default()
            },
            VlmCandidate {
                id: 3,
                kind: candidate_kind::FRONTIER,
                flags: candidate_flag::INNER_FRONTIER,
                unknown_m2: f32::NAN,
                ..VlmCandidate::default()
            },
        ];
        let scene = Scene::default();
        let o = Options::of(&r, &scene);
        let p = build(
            Kind::SelectCandidate,
            &scene,
            &r,
            &o,
            0.0,
            ImageSources {
                bev: Some(&bev),
                frames: Some(&ring),
            },
        );
        assert_eq!(p.images.len(), 2, "bev + the one birth view still held");
        assert_eq!(p.images[1].caption, "candidate <id_0>");
        assert!(p.user.contains("<cand> <id_1> type=target"));
        assert!(p.user.contains("<cand> <id_0> type=frontier "));
        assert!(p.user.contains("<cand> <id_2> type=inner_frontier "));
        assert!(
            p.user
                .contains("distance=0.00m unseen_m2=1.3 current_goal </cand>")
        );
        assert_eq!(p.user.matches("current_goal").count(), 1);
        assert_eq!(p.user.matches("unseen_m2").count(), 1, "not for a NaN area");
        assert!(p.user.ends_with("in the form <id_k>."));
        assert_eq!(
            p.schema.unwrap()["properties"]["candidate"]["enum"],
            json!(["<id_0>", "<id_1>", "<id_2>", "<id_3>"])
        );
        let plain = build(
            Kind::SelectCandidate,
            &scene,
            &r,
            &o,
            0.0,
            ImageSources::default(),
        );
        assert!(plain.images.is_empty() && !plain.user.contains("<image_ego>"));
    }

    #[test]
    fn verification_and_early_stop_prompts_describe_their_subject() {
        let mut els = two_rooms();
        els[0].flags = scene_flag::CURRENT | scene_flag::INNER_FRONTIER;
        let scene = Scene::decode(1, 1, &els);
        let mut r = request(Kind::VerifyTarget);
        r.subject_id = 12;
        r.attribute = "white".into();
        let o = Options::of(&r, &scene);
        let p = build(
            Kind::VerifyTarget,
            &scene,
            &r,
            &o,
            0.0,
            ImageSources::default(),
        );
        assert!(p.user.contains("class 'sink'") && p.user.contains("toilet paper"));
        assert!(p.user.contains("Attribute to check: white"));
        r.kind_wire = Kind::EarlyStop.wire();
        r.subject_id = 3;
        let p = build(
            Kind::EarlyStop,
            &scene,
            &r,
            &o,
            0.0,
            ImageSources::default(),
        );
        assert!(p.user.contains("inner frontiers") && p.user.contains("Newly discovered room: 3"));
        let p = build(
            Kind::PixelGoal,
            &scene,
            &r,
            &o,
            0.0,
            ImageSources::default(),
        );
        assert!(p.system.contains("TURN_LEFT = (000, 500)") && p.schema.is_none());
    }
}
