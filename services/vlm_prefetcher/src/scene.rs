//! The scene graph as plain values: the `graph/scene` element list (nodes first, then edges)
//! decoded by kind, and its prompt form, the STRIVE JSON of Figure A.1 (§A.3): objects listed
//! once, viewpoints and rooms referring to them by index.

use ipc_types::{SceneElement, edge_kind, scene_flag, scene_kind};
use serde_json::{Value, json};

/// A room node.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Room {
    pub id: u32,
    /// Category from the scene graph (`"bedroom"`, `"unknown"`).
    pub label: String,
    pub confidence: f32,
    pub center_m: [f32; 3],
    pub min_m: [f32; 3],
    pub max_m: [f32; 3],
    pub area_m2: f32,
    pub explored: bool,
    pub visited: bool,
    pub current: bool,
    pub has_frontier: bool,
    pub true_frontier: bool,
    pub inner_frontier: bool,
    pub best_view_seq: u64,
}

/// A viewpoint node.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Viewpoint {
    pub id: u32,
    pub room: u32,
    pub position_m: [f32; 3],
    pub visited: bool,
    pub has_frontier: bool,
    pub best_view_seq: u64,
}

/// An object node.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Object {
    pub id: u32,
    pub room: u32,
    pub label: String,
    pub confidence: f32,
    pub center_m: [f32; 3],
    pub size_m: [f32; 3],
    pub observations: u32,
    pub missed: u32,
    pub verified: bool,
    pub rejected: bool,
    /// The same box is seen far more often under another label.
    pub contested: bool,
    pub best_view_seq: u64,
}

/// An edge between two nodes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Edge {
    pub from: u32,
    pub to: u32,
    /// An [`edge_kind`] value.
    pub kind: u32,
    /// The relation of an object–object edge (`"on"`).
    pub label: String,
}

/// A decoded scene graph.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    pub revision: u64,
    /// Room the robot is in (0 = none).
    pub current_room: u32,
    pub rooms: Vec<Room>,
    pub viewpoints: Vec<Viewpoint>,
    pub objects: Vec<Object>,
    pub edges: Vec<Edge>,
    /// Elements skipped while decoding (unknown kind, non-finite position).
    pub skipped: u32,
}

fn finite(v: &[f32; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scene {
    /// Decodes the element list of a `graph/scene` message; malformed elements are skipped and
    /// counted in [`Scene::skipped`].
    pub fn decode(revision: u64, current_room: u32, elements: &[SceneElement]) -> Self {
        let mut s = Scene {
            revision,
            current_room,
            ..Scene::default()
        };
        for e in elements {
            let f = |bit: u32| e.flags & bit != 0;
            let geometry_ok = finite(&e.center_m) && finite(&e.min_m) && finite(&e.max_m);
            match e.kind {
                scene_kind::ROOM if geometry_ok => s.rooms.push(Room {
                    id: e.id,
                    label: e.label.as_str().to_owned(),
                    confidence: e.confidence,
                    center_m: e.center_m,
                    min_m: e.min_m,
                    max_m: e.max_m,
                    area_m2: e.area_m2,
                    explored: f(scene_flag::EXPLORED),
                    visited: f(scene_flag::VISITED),
                    current: f(scene_flag::CURRENT) || (current_room != 0 && e.id == current_room),
                    has_frontier: f(scene_flag::HAS_FRONTIER),
                    true_frontier: f(scene_flag::TRUE_FRONTIER),
                    inner_frontier: f(scene_flag::INNER_FRONTIER),
                    best_view_seq: e.best_view_seq,
                }),
                scene_kind::VIEWPOINT if geometry_ok => s.viewpoints.push(Viewpoint {
                    id: e.id,
                    room: e.parent,
                    position_m: e.center_m,
                    visited: f(scene_flag::VISITED),
                    has_frontier: f(scene_flag::HAS_FRONTIER),
                    best_view_seq: e.best_view_seq,
                }),
                scene_kind::OBJECT if geometry_ok => s.objects.push(Object {
                    id: e.id,
                    room: e.parent,
                    label: e.label.as_str().to_owned(),
                    confidence: e.confidence,
                    center_m: e.center_m,
                    size_m: [
                        e.max_m[0] - e.min_m[0],
                        e.max_m[1] - e.min_m[1],
                        e.max_m[2] - e.min_m[2],
                    ],
                    observations: e.count,
                    missed: e.missed,
                    verified: f(scene_flag::VERIFIED),
                    rejected: f(scene_flag::REJECTED),
                    contested: f(scene_flag::CONTESTED),
                    best_view_seq: e.best_view_seq,
                }),
                scene_kind::EDGE => s.edges.push(Edge {
                    from: e.id,
                    to: e.parent,
                    kind: e.edge_kind,
                    label: e.label.as_str().to_owned(),
                }),
                _ => s.skipped += 1,
            }
        }
        s
    }

    /// The room with id `id`.
    pub fn room(&self, id: u32) -> Option<&Room> {
        self.rooms.iter().find(|r| r.id == id)
    }

    /// The object with id `id`.
    pub fn object(&self, id: u32) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Objects in room `id`.
    pub fn objects_in(&self, room: u32) -> impl Iterator<Item = &Object> {
        self.objects.iter().filter(move |o| o.room == room)
    }

    /// Viewpoints in room `id`.
    pub fn viewpoints_in(&self, room: u32) -> impl Iterator<Item = &Viewpoint> {
        self.viewpoints.iter().filter(move |v| v.room == room)
    }

    /// Objects visible from viewpoint `vp` (viewpoint–object edges).
    pub fn objects_seen_from(&self, vp: u32) -> Vec<u32> {
        self.edges
            .iter()
            .filter(|e| e.kind == edge_kind::VIEWPOINT_OBJECT && e.from == vp)
            .map(|e| e.to)
            .collect()
    }

    /// Object–object relation edges from object `id`: (relation, other object).
    pub fn relations_of(&self, id: u32) -> impl Iterator<Item = (&str, u32)> {
        self.edges
            .iter()
            .filter(move |e| e.kind == edge_kind::OBJECT_OBJECT && e.from == id)
            .map(|e| (e.label.as_str(), e.to))
    }

    /// The room whose bounds contain (x, y), else the one with the nearest centre.
    pub fn room_at(&self, x: f32, y: f32) -> Option<&Room> {
        let inside =
            |r: &&Room| x >= r.min_m[0] && x <= r.max_m[0] && y >= r.min_m[1] && y <= r.max_m[1];
        if let Some(r) = self
            .rooms
            .iter()
            .filter(inside)
            .min_by(|a, b| a.area_m2.total_cmp(&b.area_m2))
        {
            return Some(r);
        }
        self.rooms.iter().min_by(|a, b| {
            let da = (a.center_m[0] - x).hypot(a.center_m[1] - y);
            let db = (b.center_m[0] - x).hypot(b.center_m[1] - y);
            da.total_cmp(&db)
        })
    }

    /// The STRIVE JSON scene (Figure A.1); `distance_m` gives each room's travel distance (the
    /// penalized distance of eq. 3.1 where the caller has it).
    pub fn to_json(&self, distance_m: &dyn Fn(&Room) -> f32) -> Value {
        let r3 = |v: [f32; 3]| [round3(v[0]), round3(v[1]), round3(v[2])];
        let objects: Vec<Value> = self
            .objects
            .iter()
            .map(|o| {
                json!({
                    "object_idx": o.id,
                    "class": o.label,
                    "position": r3(o.center_m),
                    "confidence": round3(o.confidence),
                    "size": r3(o.size_m),
                })
            })
            .collect();
        let viewpoints: Vec<Value> = self
            .viewpoints
            .iter()
            .map(|v| {
                json!({
                    "viewpoint_idx": v.id,
                    "position": r3(v.position_m),
                    "state": u8::from(v.visited),
                    "has_frontier": v.has_frontier,
                    "objects": self.objects_seen_from(v.id),
                })
            })
            .collect();
        let rooms: Vec<Value> = self
            .rooms
            .iter()
            .map(|r| {
                json!({
                    "room_idx": r.id,
                    "class": r.label,
                    "state": u8::from(r.explored),
                    "distance": round3(distance_m(r)),
                    "viewpoints": self.viewpoints_in(r.id).map(|v| v.id).collect::<Vec<_>>(),
                    "objects": self.objects_in(r.id).map(|o| o.id).collect::<Vec<_>>(),
                })
            })
            .collect();
        json!({ "objects": objects, "viewpoints": viewpoints, "rooms": rooms })
    }
}

fn round3(x: f32) -> f64 {
    (x as f64 * 1000.0).round() / 1000.0
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ipc_types::Name;

    /// A room element for tests.
    pub fn room(id: u32, label: &str, flags: u32, min: [f32; 2], max: [f32; 2]) -> SceneElement {
        SceneElement {
            kind: scene_kind::ROOM,
            flags,
            id,
            label: Name::new(label),
            center_m: [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0, 0.0],
            min_m: [min[0], min[1], 0.0],
            max_m: [max[0], max[1], 0.0],
            area_m2: (max[0] - min[0]) * (max[1] - min[1]),
            ..SceneElement::default()
        }
    }

    /// An object element for tests.
    pub fn object(id: u32, room: u32, label: &str, at: [f32; 2], confidence: f32) -> SceneElement {
        SceneElement {
            kind: scene_kind::OBJECT,
            id,
            parent: room,
            label: Name::new(label),
            confidence,
            count: 3,
            center_m: [at[0], at[1], 0.5],
            min_m: [at[0] - 0.3, at[1] - 0.3, 0.0],
            max_m: [at[0] + 0.3, at[1] + 0.3, 1.0],
            ..SceneElement::default()
        }
    }

    /// A small two-room home: a bedroom (explored) and an unexplored room with a toilet and sink.
    pub fn two_rooms() -> Vec<SceneElement> {
        vec![
            room(
                1,
                "unknown",
                scene_flag::EXPLORED | scene_flag::CURRENT,
                [0.0, 0.0],
                [4.0, 4.0],
            ),
            room(
                2,
                "unknown",
                scene_flag::HAS_FRONTIER,
                [4.0, 0.0],
                [7.0, 3.0],
            ),
            room(
                3,
                "unknown",
                scene_flag::HAS_FRONTIER,
                [0.0, 4.0],
                [4.0, 8.0],
            ),
            object(10, 1, "bed", [1.0, 1.0], 0.9),
            object(11, 1, "nightstand", [2.0, 0.5], 0.8),
            object(12, 2, "sink", [5.0, 1.0], 0.8),
            object(13, 2, "toilet paper", [6.0, 1.0], 0.7),
            object(14, 3, "stove", [1.0, 6.0], 0.8),
            object(15, 3, "refrigerator", [2.0, 6.0], 0.9),
            SceneElement {
                kind: scene_kind::VIEWPOINT,
                id: 100,
                parent: 1,
                flags: scene_flag::VISITED,
                center_m: [2.0, 2.0, 0.0],
                ..SceneElement::default()
            },
            SceneElement {
                kind: scene_kind::EDGE,
                id: 100,
                parent: 10,
                edge_kind: edge_kind::VIEWPOINT_OBJECT,
                ..SceneElement::default()
            },
        ]
    }

    #[test]
    fn elements_decode_by_kind_and_malformed_ones_are_counted() {
        let mut els = two_rooms();
        els.push(SceneElement {
            kind: 42,
            ..SceneElement::default()
        });
        let mut bad = object(16, 2, "cup", [5.0, 2.0], 0.5);
        bad.center_m[0] = f32::NAN;
        els.push(bad);
        let s = Scene::decode(7, 1, &els);
        assert_eq!(
            (
                s.rooms.len(),
                s.objects.len(),
                s.viewpoints.len(),
                s.edges.len()
            ),
            (3, 6, 1, 1)
        );
        assert_eq!(s.skipped, 2);
        assert!(s.room(1).unwrap().explored && s.room(1).unwrap().current);
        assert_eq!(s.objects_in(2).count(), 2);
        assert_eq!(s.objects_seen_from(100), vec![10]);
        assert_eq!(s.room_at(5.0, 1.0).unwrap().id, 2);
        assert_eq!(
            s.room_at(50.0, 1.0).unwrap().id,
            2,
            "nearest centre outside every room"
        );
    }

    #[test]
    fn the_json_scene_lists_objects_once_and_rooms_by_index() {
        let s = Scene::decode(1, 1, &two_rooms());
        let j = s.to_json(&|r| r.id as f32 * 1.5);
        assert_eq!(j["objects"].as_array().unwrap().len(), 6);
        assert_eq!(j["objects"][0]["class"], "bed");
        assert_eq!(j["rooms"][1]["room_idx"], 2);
        assert_eq!(j["rooms"][1]["state"], 0);
        assert_eq!(j["rooms"][1]["distance"], 3.0);
        assert_eq!(j["rooms"][0]["objects"], json!([10, 11]));
        assert_eq!(j["viewpoints"][0]["objects"], json!([10]));
    }
}
