//! Encoding of the navigation topics: the scene graph and frontiers as `foxglove.SceneUpdate`
//! (rooms, objects, viewpoints, edges and candidates drawn in the 3D panel), the mission and VLM
//! messages as JSON. Pure functions of the message.

use foxglove::messages as fg;
use ipc_types::{
    Frontier, FrontierList, LogRecord, MissionStatus, RawBytes, SceneElement, SceneEvent,
    SceneGraph, Task, VlmAnswer, VlmCandidate, VlmRequest, Waypoint, edge_kind, log_level,
    scene_flag, scene_kind,
};
use serde::Serialize;
use serde_json::json;

use crate::encode::{EncodeError, check_len, protobuf, timestamp};

fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<fg::Color> {
    Some(fg::Color { r, g, b, a })
}

fn at(x: f64, y: f64, z: f64) -> Option<fg::Pose> {
    Some(fg::Pose {
        position: Some(fg::Vector3 { x, y, z }),
        orientation: Some(fg::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    })
}

fn text(x: f64, y: f64, z: f64, s: String) -> fg::TextPrimitive {
    fg::TextPrimitive {
        pose: at(x, y, z),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: colour(0.1, 0.1, 0.1, 1.0),
        text: s,
    }
}

fn entity(stamp_ns: u64, id: String) -> fg::SceneEntity {
    fg::SceneEntity {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: "world".into(),
        id,
        ..fg::SceneEntity::default()
    }
}

/// Every update replaces the whole scene: entities of nodes that were merged away disappear.
fn delete_all(stamp_ns: u64) -> fg::SceneEntityDeletion {
    fg::SceneEntityDeletion {
        timestamp: Some(timestamp(stamp_ns)),
        r#type: fg::scene_entity_deletion::Type::All as i32,
        id: String::new(),
    }
}

fn f(v: f32) -> f64 {
    if v.is_finite() { f64::from(v) } else { 0.0 }
}

fn node(stamp_ns: u64, e: &SceneElement) -> Option<fg::SceneEntity> {
    let (cx, cy, cz) = (f(e.center_m[0]), f(e.center_m[1]), f(e.center_m[2]));
    let size = |z_min: f64| fg::Vector3 {
        x: (f(e.max_m[0]) - f(e.min_m[0])).abs().max(0.05),
        y: (f(e.max_m[1]) - f(e.min_m[1])).abs().max(0.05),
        z: (f(e.max_m[2]) - f(e.min_m[2])).abs().max(z_min),
    };
    let mut ent = match e.kind {
        scene_kind::ROOM => {
            let mut ent = entity(stamp_ns, format!("room/{}", e.id));
            let c = if e.flags & scene_flag::CURRENT != 0 {
                colour(0.2, 0.4, 1.0, 0.25)
            } else if e.flags & scene_flag::EXPLORED != 0 {
                colour(0.5, 0.5, 0.5, 0.2)
            } else {
                colour(0.3, 0.8, 0.9, 0.2)
            };
            let mut s = size(0.02);
            s.z = 0.02;
            ent.cubes.push(fg::CubePrimitive {
                pose: at(
                    (f(e.min_m[0]) + f(e.max_m[0])) / 2.0,
                    (f(e.min_m[1]) + f(e.max_m[1])) / 2.0,
                    0.0,
                ),
                size: Some(s),
                color: c,
            });
            ent.texts.push(text(
                cx,
                cy,
                0.3,
                format!("room {} {} ({:.0} m²)", e.id, e.label, e.area_m2),
            ));
            ent
        }
        scene_kind::OBJECT => {
            let mut ent = entity(stamp_ns, format!("object/{}", e.id));
            let c = if e.flags & scene_flag::VERIFIED != 0 {
                colour(1.0, 0.55, 0.0, 0.9)
            } else if e.flags & scene_flag::REJECTED != 0 {
                colour(0.4, 0.4, 0.4, 0.6)
            } else if e.flags & scene_flag::TARGET != 0 {
                colour(1.0, 0.8, 0.0, 0.8)
            } else {
                colour(0.6, 0.3, 0.8, 0.6)
            };
            ent.cubes.push(fg::CubePrimitive {
                pose: at(cx, cy, cz),
                size: Some(size(0.05)),
                color: c,
            });
            ent.texts.push(text(
                cx,
                cy,
                f(e.max_m[2]) + 0.2,
                format!("{} {:.2}", e.label, e.confidence),
            ));
            ent
        }
        scene_kind::VIEWPOINT => {
            let mut ent = entity(stamp_ns, format!("viewpoint/{}", e.id));
            ent.spheres.push(fg::SpherePrimitive {
                pose: at(cx, cy, 0.1),
                size: Some(fg::Vector3 {
                    x: 0.2,
                    y: 0.2,
                    z: 0.2,
                }),
                color: colour(0.1, 0.7, 0.3, 0.9),
            });
            ent
        }
        _ => return None,
    };
    ent.metadata.push(fg::KeyValuePair {
        key: "flags".into(),
        value: format!("{:#x}", e.flags),
    });
    Some(ent)
}

/// The scene graph as a `foxglove.SceneUpdate`: a translucent slab and a label per room, a box per
/// object (yellow: target category, orange: verified, gray: rejected), a sphere per viewpoint, and
/// the edges as line lists between node centres.
pub fn scene(h: &SceneGraph, els: &[SceneElement]) -> Result<Vec<u8>, EncodeError> {
    check_len(els.len(), h.count as usize)?;
    let els = &els[..h.count as usize];
    let stamp = h.header.stamp_ns;
    let mut entities: Vec<fg::SceneEntity> = els.iter().filter_map(|e| node(stamp, e)).collect();
    let centre = |kind: u32, id: u32| {
        els.iter()
            .find(|e| e.kind == kind && e.id == id)
            .map(|e| fg::Point3 {
                x: f(e.center_m[0]),
                y: f(e.center_m[1]),
                z: 0.15,
            })
    };
    let mut doors = Vec::new();
    let mut other = Vec::new();
    for e in els.iter().filter(|e| e.kind == scene_kind::EDGE) {
        let (a, b) = match e.edge_kind {
            edge_kind::ROOM_ROOM => (scene_kind::ROOM, scene_kind::ROOM),
            edge_kind::ROOM_VIEWPOINT => (scene_kind::ROOM, scene_kind::VIEWPOINT),
            edge_kind::ROOM_OBJECT => (scene_kind::ROOM, scene_kind::OBJECT),
            edge_kind::VIEWPOINT_OBJECT => (scene_kind::VIEWPOINT, scene_kind::OBJECT),
            edge_kind::OBJECT_OBJECT => (scene_kind::OBJECT, scene_kind::OBJECT),
            _ => continue,
        };
        if let (Some(p), Some(q)) = (centre(a, e.id), centre(b, e.parent)) {
            let list = if e.edge_kind == edge_kind::ROOM_ROOM {
                &mut doors
            } else {
                &mut other
            };
            list.push(p);
            list.push(q);
        }
    }
    let mut edges = entity(stamp, "edges".into());
    for (points, thickness, c) in [
        (doors, 0.08, colour(0.1, 0.3, 0.9, 0.9)),
        (other, 0.02, colour(0.3, 0.3, 0.3, 0.5)),
    ] {
        if !points.is_empty() {
            edges.lines.push(fg::LinePrimitive {
                r#type: fg::line_primitive::Type::LineList as i32,
                pose: at(0.0, 0.0, 0.0),
                thickness,
                scale_invariant: false,
                points,
                color: c,
                ..fg::LinePrimitive::default()
            });
        }
    }
    entities.push(edges);
    protobuf(&fg::SceneUpdate {
        deletions: vec![delete_all(stamp)],
        entities,
    })
}

/// Frontier candidates as green spheres sized by their extent, labelled with their id.
pub fn frontiers(h: &FrontierList, list: &[Frontier]) -> Result<Vec<u8>, EncodeError> {
    check_len(list.len(), h.count as usize)?;
    let stamp = h.header.stamp_ns;
    let mut ent = entity(stamp, "frontiers".into());
    for fr in &list[..h.count as usize] {
        if !(fr.center_x_m.is_finite() && fr.center_y_m.is_finite()) {
            continue;
        }
        // Size grows with the frontier's length: √cells · 5 cm, at least 15 cm.
        let d = ((fr.size_cells as f64).sqrt() * 0.05).clamp(0.15, 1.0);
        ent.spheres.push(fg::SpherePrimitive {
            pose: at(fr.center_x_m, fr.center_y_m, 0.1),
            size: Some(fg::Vector3 { x: d, y: d, z: d }),
            color: colour(0.1, 0.85, 0.2, 0.8),
        });
        ent.texts.push(text(
            fr.center_x_m,
            fr.center_y_m,
            0.4,
            format!("f{}", fr.id),
        ));
    }
    protobuf(&fg::SceneUpdate {
        deletions: vec![delete_all(stamp)],
        entities: vec![ent],
    })
}

/// A service's log event as `foxglove.Log` (name = service, file = module).
pub fn log(r: &LogRecord) -> Result<Vec<u8>, EncodeError> {
    let level = match r.level {
        log_level::DEBUG => fg::log::Level::Debug,
        log_level::INFO => fg::log::Level::Info,
        log_level::WARN => fg::log::Level::Warning,
        log_level::ERROR => fg::log::Level::Error,
        _ => fg::log::Level::Unknown,
    };
    protobuf(&fg::Log {
        timestamp: Some(timestamp(r.header.stamp_ns)),
        level: level as i32,
        message: r.message.as_str().to_owned(),
        name: r.service.as_str().to_owned(),
        file: r.target.as_str().to_owned(),
        line: r.line,
    })
}

#[derive(Serialize)]
struct CandidateJson {
    id: u32,
    kind: u32,
    ref_id: u32,
    flags: u32,
    x_m: f32,
    y_m: f32,
    geometry: [f32; 3],
    distance_m: f32,
    birth_frame_seq: u64,
    unknown_m2: f32,
}

impl From<&VlmCandidate> for CandidateJson {
    fn from(c: &VlmCandidate) -> Self {
        Self {
            id: c.id,
            kind: c.kind,
            ref_id: c.ref_id,
            flags: c.flags,
            x_m: c.x_m,
            y_m: c.y_m,
            geometry: c.geometry,
            distance_m: c.distance_m,
            birth_frame_seq: c.birth_frame_seq,
            unknown_m2: c.unknown_m2,
        }
    }
}

/// A VLM query as JSON: what was asked, about what, with which candidates (images by reference:
/// the frame sequence numbers of their birth views).
pub fn vlm_request(h: &VlmRequest, cands: &[VlmCandidate]) -> Result<Vec<u8>, EncodeError> {
    check_len(cands.len(), h.count as usize)?;
    Ok(serde_json::to_vec(&json!({
        "stamp_ns": h.header.stamp_ns,
        "request_id": h.request_id,
        "kind": h.kind,
        "flags": h.flags,
        "graph_revision": h.graph_revision,
        "image_seq": h.image_seq,
        "target": h.target.as_str(),
        "attribute": h.attribute.as_str(),
        "relation": h.relation.as_str(),
        "relation_object": h.relation_object.as_str(),
        "instruction": h.instruction.as_str(),
        "subject_id": h.subject_id,
        "current_room": h.current_room,
        "robot": [h.robot_x_m, h.robot_y_m, h.robot_yaw_rad],
        "elapsed_s": h.elapsed_s,
        "deadline_ms": h.deadline_ms,
        "candidates": cands[..h.count as usize].iter().map(CandidateJson::from).collect::<Vec<_>>(),
    }))?)
}

/// A VLM answer as JSON: the parsed choice, status, latency, tokens, backend and reason.
pub fn vlm_answer(a: &VlmAnswer) -> Result<Vec<u8>, EncodeError> {
    Ok(serde_json::to_vec(&json!({
        "stamp_ns": a.header.stamp_ns,
        "request_id": a.request_id,
        "kind": a.kind,
        "status": a.status,
        "choice": a.choice,
        "pixel": [a.pixel_x, a.pixel_y],
        "prefetched": a.prefetched != 0,
        "latency_ms": a.latency_ms,
        "confidence": a.confidence,
        "prompt_tokens": a.prompt_tokens,
        "completion_tokens": a.completion_tokens,
        "backend": a.backend.as_str(),
        "reason": a.reason.as_str(),
    }))?)
}

/// An answer-log record (already JSON) as it came, once it is checked to be a JSON object: the
/// channel never carries bytes a JSON viewer or the replay reader would choke on.
pub fn vlm_log(h: &RawBytes, payload: &[u8]) -> Result<Vec<u8>, EncodeError> {
    if payload.len() as u64 != h.len {
        return Err(EncodeError::Length {
            got: payload.len(),
            expected: h.len as usize,
        });
    }
    match serde_json::from_slice::<serde_json::Value>(payload)? {
        serde_json::Value::Object(_) => Ok(payload.to_vec()),
        _ => Err(EncodeError::Json(serde::de::Error::custom(
            "an answer record must be a JSON object",
        ))),
    }
}

/// A waypoint decision as JSON.
pub fn waypoint(w: &Waypoint) -> Result<Vec<u8>, EncodeError> {
    Ok(serde_json::to_vec(&json!({
        "stamp_ns": w.header.stamp_ns,
        "decision_id": w.decision_id,
        "kind": w.kind,
        "ref_id": w.ref_id,
        "x_m": w.x_m,
        "y_m": w.y_m,
        "tolerance_m": w.tolerance_m,
        "yaw_rad": if w.yaw_rad.is_finite() { Some(w.yaw_rad) } else { None },
        "policy": w.policy.as_str(),
        "source": w.source.as_str(),
    }))?)
}

/// The planner's state as JSON.
pub fn mission_status(m: &MissionStatus) -> Result<Vec<u8>, EncodeError> {
    let finite = |v: f32| if v.is_finite() { Some(v) } else { None };
    Ok(serde_json::to_vec(&json!({
        "stamp_ns": m.header.stamp_ns,
        "state": m.state,
        "decision_id": m.decision_id,
        "remaining_m": finite(m.remaining_m),
        "travelled_m": finite(m.travelled_m),
        "map_age_ms": finite(m.map_age_ms),
        "pose_age_ms": finite(m.pose_age_ms),
    }))?)
}

/// The task as JSON.
pub fn task(t: &Task) -> Result<Vec<u8>, EncodeError> {
    Ok(serde_json::to_vec(&json!({
        "stamp_ns": t.header.stamp_ns,
        "episode_id": t.episode_id,
        "target": t.target.as_str(),
        "attribute": t.attribute.as_str(),
        "relation": t.relation.as_str(),
        "relation_object": t.relation_object.as_str(),
        "instruction": t.instruction.as_str(),
        "max_time_s": t.max_time_s,
        "max_steps": t.max_steps,
    }))?)
}

/// A scene-graph event as JSON.
pub fn scene_event(e: &SceneEvent) -> Result<Vec<u8>, EncodeError> {
    Ok(serde_json::to_vec(&json!({
        "stamp_ns": e.header.stamp_ns,
        "kind": e.kind,
        "id": e.id,
        "label": e.label.as_str(),
        "position_m": e.position_m,
        "confidence": e.confidence,
        "revision": e.revision,
    }))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode;
    use ipc_types::Name;

    fn el(kind: u32, id: u32, parent: u32, label: &str, c: [f32; 3]) -> SceneElement {
        SceneElement {
            kind,
            id,
            parent,
            label: Name::new(label),
            center_m: c,
            min_m: [c[0] - 0.5, c[1] - 0.5, 0.0],
            max_m: [c[0] + 0.5, c[1] + 0.5, 1.0],
            ..SceneElement::default()
        }
    }

    #[test]
    fn a_scene_graph_becomes_one_entity_per_node_plus_edges_replacing_the_last_update() {
        let mut els = vec![
            el(scene_kind::ROOM, 1, 0, "bedroom", [0.0, 0.0, 0.0]),
            el(scene_kind::ROOM, 2, 0, "kitchen", [5.0, 0.0, 0.0]),
            el(scene_kind::OBJECT, 7, 1, "bed", [0.5, 0.5, 0.4]),
        ];
        els[2].flags = scene_flag::TARGET;
        let mut door = el(scene_kind::EDGE, 1, 2, "", [0.0; 3]);
        door.edge_kind = edge_kind::ROOM_ROOM;
        let mut dangling = el(scene_kind::EDGE, 1, 99, "", [0.0; 3]);
        dangling.edge_kind = edge_kind::ROOM_OBJECT;
        els.extend([door, dangling]);
        let h = SceneGraph {
            count: els.len() as u32,
            ..SceneGraph::default()
        };
        let bytes = scene(&h, &els).unwrap();
        let u = fg::SceneUpdate::decode(bytes.as_slice()).unwrap();
        assert_eq!(u.deletions.len(), 1);
        let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["room/1", "room/2", "object/7", "edges"]);
        assert!(u.entities[0].texts[0].text.contains("bedroom"));
        // One door line (two points); the edge to a node that does not exist is skipped.
        let edges = &u.entities[3];
        assert_eq!(edges.lines.len(), 1);
        assert_eq!(edges.lines[0].points.len(), 2);
        // A header promising more elements than carried is refused.
        let bad = SceneGraph {
            count: 9,
            ..SceneGraph::default()
        };
        assert!(matches!(scene(&bad, &els), Err(EncodeError::Length { .. })));
    }

    #[test]
    fn a_log_record_becomes_a_foxglove_log() {
        let r = LogRecord {
            level: log_level::WARN,
            line: 12,
            service: Name::new("bev_mapper"),
            target: Name::new("seeker_bev_mapper::service"),
            message: ipc_types::Text::new("frame dropped reason=NaN depth"),
            ..LogRecord::default()
        };
        let l = fg::Log::decode(log(&r).unwrap().as_slice()).unwrap();
        assert_eq!(l.level, fg::log::Level::Warning as i32);
        assert_eq!(l.name, "bev_mapper");
        assert_eq!(l.message, "frame dropped reason=NaN depth");
        assert_eq!(l.line, 12);
    }

    #[test]
    fn frontiers_skip_non_finite_centres_and_json_messages_parse() {
        let list = [
            Frontier {
                id: 3,
                size_cells: 100,
                center_x_m: 1.0,
                center_y_m: 2.0,
                birth_frame_seq: 5,
            },
            Frontier {
                id: 4,
                center_x_m: f64::NAN,
                ..Frontier::default()
            },
        ];
        let h = FrontierList {
            count: 2,
            ..FrontierList::default()
        };
        let u = fg::SceneUpdate::decode(frontiers(&h, &list).unwrap().as_slice()).unwrap();
        assert_eq!(u.entities[0].spheres.len(), 1);

        let a = VlmAnswer {
            choice: 3,
            reason: ipc_types::Text::new("the kitchen has a fridge"),
            ..VlmAnswer::default()
        };
        let v: serde_json::Value = serde_json::from_slice(&vlm_answer(&a).unwrap()).unwrap();
        assert_eq!(v["choice"], 3);
        assert_eq!(v["reason"], "the kitchen has a fridge");
        let w = Waypoint {
            yaw_rad: f32::NAN,
            ..Waypoint::default()
        };
        let v: serde_json::Value = serde_json::from_slice(&waypoint(&w).unwrap()).unwrap();
        assert!(v["yaw_rad"].is_null());
        let r = VlmRequest {
            count: 1,
            ..VlmRequest::default()
        };
        let pocket = VlmCandidate {
            unknown_m2: 1.5,
            ..VlmCandidate::default()
        };
        let v: serde_json::Value =
            serde_json::from_slice(&vlm_request(&r, &[pocket]).unwrap()).unwrap();
        assert_eq!(v["candidates"].as_array().unwrap().len(), 1);
        assert_eq!(v["candidates"][0]["unknown_m2"], 1.5);
        for bytes in [
            mission_status(&MissionStatus::default()).unwrap(),
            task(&Task::default()).unwrap(),
            scene_event(&SceneEvent::default()).unwrap(),
        ] {
            serde_json::from_slice::<serde_json::Value>(&bytes).unwrap();
        }
    }

    #[test]
    fn answer_records_pass_as_they_are_and_anything_but_a_json_object_is_refused() {
        let rec =
            br#"{"kind":"next_room","fingerprint":"00000000000000ab","request_id":4,"text":"{}"}"#;
        let h = |len: usize| RawBytes {
            len: len as u64,
            ..RawBytes::default()
        };
        assert_eq!(vlm_log(&h(rec.len()), rec).unwrap(), rec.to_vec());
        for bad in [
            &b"[1, 2]"[..],
            b"\"text\"",
            b"{\"kind\": ",
            b"\xff\xfe",
            b"",
        ] {
            assert!(vlm_log(&h(bad.len()), bad).is_err(), "{bad:?}");
        }
        assert!(matches!(
            vlm_log(&h(rec.len() + 1), rec),
            Err(EncodeError::Length { .. })
        ));
    }
}
