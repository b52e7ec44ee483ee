//! The scene graph as the ranker needs it: rooms and objects decoded from the flat
//! `graph/scene` element list (nodes by kind; edges are not needed for decisions).

use ipc_types::{SceneElement, SceneGraph, scene_flag, scene_kind};

/// A room node.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    pub id: u32,
    pub flags: u32,
    pub label: String,
    pub center: (f32, f32),
    pub min: (f32, f32),
    pub max: (f32, f32),
    pub area_m2: f32,
    pub best_view_seq: u64,
}

impl Room {
    /// True when the flag bit is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// True when the point lies in the room's bounds.
    pub fn contains(&self, x_m: f32, y_m: f32) -> bool {
        x_m >= self.min.0 && x_m <= self.max.0 && y_m >= self.min.1 && y_m <= self.max.1
    }
}

/// A viewpoint node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewpoint {
    pub id: u32,
    pub room: u32,
    pub flags: u32,
    pub position: (f32, f32),
}

/// An object node.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub id: u32,
    pub flags: u32,
    pub room: u32,
    pub label: String,
    pub confidence: f32,
    pub count: u32,
    pub missed: u32,
    pub center: [f32; 3],
    pub min: [f32; 3],
    pub max: [f32; 3],
    pub best_view_seq: u64,
    pub last_seen_ns: u64,
}

impl Object {
    /// True when the flag bit is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// The box's footprint in the plane, (lo, hi) whichever way round the bounds came.
    pub fn footprint(&self) -> ((f32, f32), (f32, f32)) {
        (
            (self.min[0].min(self.max[0]), self.min[1].min(self.max[1])),
            (self.min[0].max(self.max[0]), self.min[1].max(self.max[1])),
        )
    }

    /// Height of the box's top.
    pub fn top_m(&self) -> f32 {
        self.min[2].max(self.max[2])
    }

    /// Height of the box's bottom.
    pub fn bottom_m(&self) -> f32 {
        self.min[2].min(self.max[2])
    }
}

/// One revision of the scene graph.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneView {
    pub revision: u64,
    pub current_room: u32,
    pub rooms: Vec<Room>,
    pub viewpoints: Vec<Viewpoint>,
    pub objects: Vec<Object>,
}

fn finite2(v: [f32; 3]) -> bool {
    v[0].is_finite() && v[1].is_finite()
}

impl SceneView {
    /// Decodes a graph; nodes with non-finite positions are skipped.
    pub fn decode(header: &SceneGraph, elements: &[SceneElement]) -> Self {
        let mut v = SceneView {
            revision: header.revision,
            current_room: header.current_room,
            ..Self::default()
        };
        for e in elements {
            if !finite2(e.center_m) {
                continue;
            }
            match e.kind {
                scene_kind::ROOM => v.rooms.push(Room {
                    id: e.id,
                    flags: e.flags,
                    label: e.label.as_str().to_owned(),
                    center: (e.center_m[0], e.center_m[1]),
                    min: (e.min_m[0], e.min_m[1]),
                    max: (e.max_m[0], e.max_m[1]),
                    area_m2: e.area_m2,
                    best_view_seq: e.best_view_seq,
                }),
                scene_kind::VIEWPOINT => v.viewpoints.push(Viewpoint {
                    id: e.id,
                    room: e.parent,
                    flags: e.flags,
                    position: (e.center_m[0], e.center_m[1]),
                }),
                scene_kind::OBJECT => v.objects.push(Object {
                    id: e.id,
                    flags: e.flags,
                    room: e.parent,
                    label: e.label.as_str().to_owned(),
                    confidence: e.confidence,
                    count: e.count,
                    missed: e.missed,
                    center: e.center_m,
                    min: e.min_m,
                    max: e.max_m,
                    best_view_seq: e.best_view_seq,
                    last_seen_ns: e.last_seen_ns,
                }),
                _ => {}
            }
        }
        if v.current_room == 0
            && let Some(r) = v.rooms.iter().find(|r| r.has(scene_flag::CURRENT))
        {
            v.current_room = r.id;
        }
        v
    }

    /// The room with `id`.
    pub fn room(&self, id: u32) -> Option<&Room> {
        self.rooms.iter().find(|r| r.id == id)
    }

    /// The object with `id`.
    pub fn object(&self, id: u32) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// The room containing a point (the smallest whose bounds contain it), 0 = none.
    pub fn room_at(&self, x_m: f32, y_m: f32) -> u32 {
        self.rooms
            .iter()
            .filter(|r| r.contains(x_m, y_m))
            .min_by(|a, b| a.area_m2.total_cmp(&b.area_m2))
            .map_or(0, |r| r.id)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ipc_types::Name;

    pub fn room_element(id: u32, flags: u32, min: (f32, f32), max: (f32, f32)) -> SceneElement {
        SceneElement {
            kind: scene_kind::ROOM,
            id,
            flags,
            label: Name::new("room"),
            center_m: [(min.0 + max.0) / 2.0, (min.1 + max.1) / 2.0, 0.0],
            min_m: [min.0, min.1, 0.0],
            max_m: [max.0, max.1, 0.0],
            area_m2: (max.0 - min.0) * (max.1 - min.1),
            ..SceneElement::default()
        }
    }

    pub fn object_element(id: u32, label: &str, flags: u32, center: (f32, f32)) -> SceneElement {
        SceneElement {
            kind: scene_kind::OBJECT,
            id,
            flags,
            label: Name::new(label),
            confidence: 0.8,
            count: 1,
            center_m: [center.0, center.1, 0.4],
            min_m: [center.0 - 0.25, center.1 - 0.25, 0.0],
            max_m: [center.0 + 0.25, center.1 + 0.25, 0.8],
            last_seen_ns: 1,
            ..SceneElement::default()
        }
    }

    #[test]
    fn nodes_are_sorted_by_kind_and_bad_positions_are_skipped() {
        let mut bad = object_element(9, "cup", 0, (0.0, 0.0));
        bad.center_m[0] = f32::NAN;
        let elements = [
            room_element(1, scene_flag::CURRENT, (0.0, 0.0), (5.0, 5.0)),
            room_element(2, 0, (5.0, 0.0), (9.0, 5.0)),
            object_element(7, "chair", scene_flag::TARGET, (6.0, 1.0)),
            bad,
            SceneElement {
                kind: scene_kind::EDGE,
                ..SceneElement::default()
            },
        ];
        let g = SceneGraph {
            revision: 4,
            count: elements.len() as u32,
            ..SceneGraph::default()
        };
        let v = SceneView::decode(&g, &elements);
        assert_eq!(v.rooms.len(), 2);
        assert_eq!(v.objects.len(), 1);
        assert_eq!(v.current_room, 1, "taken from the CURRENT flag");
        assert_eq!(v.room_at(6.0, 1.0), 2);
        assert_eq!(v.object(7).unwrap().label, "chair");
    }
}
