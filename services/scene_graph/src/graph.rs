//! The scene graph: rooms, viewpoints and objects with the edges of SysNav §4.2.1, built from
//! observations ([`SceneGraph`]), its compact wire form (nodes then edges as
//! [`SceneElement`]s) and the decoder consumers use ([`SceneGraphView`]).

use std::collections::HashSet;

use ipc_types::{
    Name, SceneElement, SceneGraph as SceneGraphHeader, edge_kind, scene_flag, scene_kind,
};

use crate::category::RoomClassifier;
use crate::objects::{ObjectMap, ObjectParams, Observation, ObservationError, ObserveOutcome};
use crate::rooms::{GridError, GridView, RoomParams, RoomTracker};
use crate::viewpoints::{ViewpointParams, Viewpoints};
use crate::walls::{ObserveCounts, Pinhole, WallLayer, WallParams};

/// Rooms smaller than this (m²) are classified by their objects only: a room of a few square
/// metres seen so far has no telling shape yet.
const MIN_SHAPED_ROOM_M2: f64 = 6.0;

/// Tuning of the whole graph.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphParams {
    pub objects: ObjectParams,
    pub rooms: RoomParams,
    pub viewpoints: ViewpointParams,
    /// Walls found in 3D from depth frames.
    pub walls: WallParams,
    /// Objects whose centres are closer than this are "near" (m).
    pub near_m: f32,
    /// Vertical gap allowed between a supported object's bottom and its support's top (m).
    pub on_gap_m: f32,
}

impl Default for GraphParams {
    fn default() -> Self {
        Self {
            objects: ObjectParams::default(),
            rooms: RoomParams::default(),
            viewpoints: ViewpointParams::default(),
            walls: WallParams::default(),
            near_m: 1.0,
            on_gap_m: 0.15,
        }
    }
}

/// The task as far as the graph cares: what is the target, and which relation constrains it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TaskInfo {
    pub episode_id: u64,
    pub target: String,
    /// `"on"`, `"near"`, `"under"` or empty.
    pub relation: String,
    pub relation_object: String,
}

/// A discrete change worth telling consumers about (`graph/events`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraphEvent {
    NewRoom(u32),
    RoomFinished(u32),
    TargetCandidate(u32),
}

/// The live scene graph.
#[derive(Debug, Clone)]
pub struct SceneGraph {
    params: GraphParams,
    pub objects: ObjectMap,
    pub rooms: RoomTracker,
    pub viewpoints: Viewpoints,
    /// The vertical distribution of the point cloud per map column (walls in 3D).
    pub walls: WallLayer,
    classifier: RoomClassifier,
    task: TaskInfo,
    revision: u64,
    robot_m: Option<[f64; 3]>,
    current_room: u32,
    announced_targets: HashSet<u32>,
}

impl SceneGraph {
    pub fn new(params: GraphParams, classifier: RoomClassifier) -> Self {
        Self {
            objects: ObjectMap::new(params.objects),
            rooms: RoomTracker::new(params.rooms.clone()),
            viewpoints: Viewpoints::new(params.viewpoints),
            walls: WallLayer::new(params.walls.clone()),
            params,
            classifier,
            task: TaskInfo::default(),
            revision: 0,
            robot_m: None,
            current_room: 0,
            announced_targets: HashSet::new(),
        }
    }

    pub fn revision(&self) -> u64 {
        self.revision
    }

    pub fn task(&self) -> &TaskInfo {
        &self.task
    }

    pub fn current_room(&self) -> u32 {
        self.current_room
    }

    pub fn classifier(&self) -> &RoomClassifier {
        &self.classifier
    }

    /// Takes a checkpoint's task and revision as this graph's (the next `set_task` of the same
    /// task keeps the restored memory).
    pub(crate) fn restore_task(&mut self, task: TaskInfo, revision: u64) {
        self.task = task;
        self.revision = revision.max(self.revision) + 1;
        self.announced_targets.clear();
    }

    /// Sets the task; a new episode id clears the graph. Returns target candidates already known.
    pub fn set_task(&mut self, task: TaskInfo) -> Vec<GraphEvent> {
        if task == self.task {
            return Vec::new();
        }
        if task.episode_id != self.task.episode_id && self.task.episode_id != 0 {
            self.objects.clear();
            self.rooms.clear();
            self.viewpoints.clear();
            self.walls.clear();
            self.current_room = 0;
        }
        self.announced_targets.clear();
        self.task = task;
        self.revision += 1;
        self.target_events()
    }

    /// Adds one posed camera frame with its detections.
    pub fn observe(
        &mut self,
        obs: &Observation<'_>,
    ) -> Result<(ObserveOutcome, Vec<GraphEvent>), ObservationError> {
        let classifier = &self.classifier;
        let out = self.objects.observe(obs, |l| classifier.knows(l))?;
        for (gone, kept) in &out.fused {
            tracing::info!(gone, kept, "two object nodes of one object fused");
        }
        let cam = obs.pose_world_camera.translation.vector;
        let robot = [cam.x, cam.y, 0.0];
        self.robot_m = Some(robot);
        let labels = self.rooms.labels();
        let have_map = labels.width > 0;
        let vp = self.viewpoints.offer(robot, obs.seq, obs.stamp_ns, |x, y| {
            !have_map || labels.id_at(x, y) != 0
        });
        for id in out.created.iter().chain(&out.merged) {
            self.viewpoints.saw([cam.x, cam.y], *id);
        }
        self.current_room = self.rooms.locate_robot(cam.x, cam.y);
        if vp.is_some() || !out.created.is_empty() || !out.merged.is_empty() {
            self.revision += 1;
        }
        Ok((out, self.target_events()))
    }

    /// Adds a depth frame to the walls found in 3D (nothing when they are switched off).
    pub fn observe_depth(
        &mut self,
        depth: &[f32],
        k: &Pinhole,
        pose: &nalgebra::Isometry3<f64>,
        range_m: (f32, f32),
    ) -> ObserveCounts {
        if !self.params.walls.enabled {
            return ObserveCounts::default();
        }
        self.walls.observe(depth, k, pose, range_m)
    }

    /// Re-segments rooms from the map, with the walls found in 3D where depth frames came.
    pub fn update_rooms(
        &mut self,
        grid: &GridView<'_>,
        stamp_ns: u64,
    ) -> Result<Vec<GraphEvent>, GridError> {
        let evidence = (!self.walls.is_empty()).then(|| self.walls.evidence());
        let u = self
            .rooms
            .update_with_walls(grid, evidence.as_ref(), stamp_ns)?;
        if let Some(r) = self.robot_m {
            self.current_room = self.rooms.locate_robot(r[0], r[1]);
        }
        self.revision += 1;
        Ok(u.new_rooms.into_iter().map(GraphEvent::NewRoom).collect())
    }

    /// Assigns the latest frontiers to rooms.
    pub fn update_frontiers(&mut self, frontiers: &[ipc_types::Frontier]) -> Vec<GraphEvent> {
        let before: Vec<(u32, u32)> = self
            .rooms
            .rooms()
            .iter()
            .map(|r| (r.id, frontier_flags(r)))
            .collect();
        let finished = self.rooms.assign_frontiers(frontiers);
        let changed = self
            .rooms
            .rooms()
            .iter()
            .any(|r| !before.contains(&(r.id, frontier_flags(r))));
        if changed {
            self.revision += 1;
        }
        finished.into_iter().map(GraphEvent::RoomFinished).collect()
    }

    fn target_events(&mut self) -> Vec<GraphEvent> {
        if self.task.target.is_empty() {
            return Vec::new();
        }
        let mut ev = Vec::new();
        for n in self.objects.nodes() {
            if n.category == self.task.target && self.announced_targets.insert(n.id) {
                ev.push(GraphEvent::TargetCandidate(n.id));
            }
        }
        ev
    }

    /// The room an object is in (0 = none).
    pub fn room_of_object(&self, id: u32) -> u32 {
        let Some(n) = self.objects.get(id) else {
            return 0;
        };
        let c = n.bbox.center();
        self.rooms.labels().nearest_id(
            c[0] as f64,
            c[1] as f64,
            self.params.rooms.frontier_search_m,
        )
    }

    /// The compact wire form: header counts and the elements, nodes first, then edges.
    pub fn to_elements(&self, out: &mut Vec<SceneElement>) -> SceneGraphHeader {
        out.clear();
        let labels = self.rooms.labels();
        let search = self.params.rooms.frontier_search_m;
        let object_room: Vec<(u32, u32)> = self
            .objects
            .nodes()
            .iter()
            .map(|n| {
                let c = n.bbox.center();
                (n.id, labels.nearest_id(c[0] as f64, c[1] as f64, search))
            })
            .collect();
        let vp_room: Vec<(u32, u32)> = self
            .viewpoints
            .nodes()
            .iter()
            .map(|v| {
                (
                    v.id,
                    labels.nearest_id(v.position_m[0], v.position_m[1], search),
                )
            })
            .collect();

        for r in self.rooms.rooms() {
            let cats = object_room
                .iter()
                .filter(|(_, room)| *room == r.id)
                .filter_map(|(o, _)| self.objects.get(*o))
                .map(|o| o.category.as_str());
            let corridor = r.shape.area_m2 >= MIN_SHAPED_ROOM_M2 && r.shape.is_corridor();
            let (label, conf) = self.classifier.classify_room(cats, corridor);
            let mut flags = frontier_flags(r);
            if r.visited {
                flags |= scene_flag::VISITED;
            }
            if r.id == self.current_room {
                flags |= scene_flag::CURRENT;
            }
            out.push(SceneElement {
                kind: scene_kind::ROOM,
                flags,
                id: r.id,
                count: r.cells,
                label: Name::new(label),
                confidence: conf,
                area_m2: r.area_m2,
                center_m: [r.center_m[0] as f32, r.center_m[1] as f32, 0.0],
                min_m: [r.min_m[0] as f32, r.min_m[1] as f32, 0.0],
                max_m: [r.max_m[0] as f32, r.max_m[1] as f32, 0.0],
                best_view_seq: best_view_of_room(self, &vp_room, r.id),
                first_seen_ns: r.first_seen_ns,
                last_seen_ns: r.last_seen_ns,
                ..SceneElement::default()
            });
        }
        let cover2 = self.params.viewpoints.cover_m.powi(2);
        for (v, (_, room)) in self.viewpoints.nodes().iter().zip(&vp_room) {
            let near_frontier = self.rooms.rooms().iter().any(|r| {
                !r.frontiers.is_empty() && {
                    // A viewpoint has a frontier when its room's frontier cells are within d_cover.
                    let dx =
                        (r.center_m[0] - v.position_m[0]).abs() - (r.max_m[0] - r.min_m[0]) / 2.0;
                    let dy =
                        (r.center_m[1] - v.position_m[1]).abs() - (r.max_m[1] - r.min_m[1]) / 2.0;
                    dx.max(0.0).powi(2) + dy.max(0.0).powi(2) <= cover2 && r.id == *room
                }
            });
            let mut flags = scene_flag::VISITED;
            if near_frontier {
                flags |= scene_flag::HAS_FRONTIER;
            }
            let p = v.position_m;
            let r = self.params.viewpoints.cover_m as f32;
            out.push(SceneElement {
                kind: scene_kind::VIEWPOINT,
                flags,
                id: v.id,
                parent: *room,
                count: v.cells,
                label: Name::new("viewpoint"),
                area_m2: v.area_m2,
                center_m: [p[0] as f32, p[1] as f32, p[2] as f32],
                min_m: [p[0] as f32 - r, p[1] as f32 - r, 0.0],
                max_m: [p[0] as f32 + r, p[1] as f32 + r, 0.0],
                best_view_seq: v.frame_seq,
                first_seen_ns: v.stamp_ns,
                last_seen_ns: v.stamp_ns,
                ..SceneElement::default()
            });
        }
        let contested = self.objects.contested();
        for ((n, (_, room)), contested) in
            self.objects.nodes().iter().zip(&object_room).zip(contested)
        {
            let mut flags = 0;
            if !self.task.target.is_empty() && n.category == self.task.target {
                flags |= scene_flag::TARGET;
            }
            if contested {
                flags |= scene_flag::CONTESTED;
            }
            let s = n.bbox.size();
            out.push(SceneElement {
                kind: scene_kind::OBJECT,
                flags,
                id: n.id,
                parent: *room,
                count: n.observations,
                label: Name::new(&n.category),
                confidence: n.confidence,
                area_m2: s[0] * s[1],
                center_m: n.bbox.center(),
                min_m: n.bbox.min,
                max_m: n.bbox.max,
                missed: n.missed,
                best_view_seq: n.best_view_seq,
                first_seen_ns: n.first_seen_ns,
                last_seen_ns: n.last_seen_ns,
                ..SceneElement::default()
            });
        }
        let nodes = out.len();
        let edge = |kind: u32, from: u32, to: u32, label: &str| SceneElement {
            kind: scene_kind::EDGE,
            id: from,
            parent: to,
            edge_kind: kind,
            label: Name::new(label),
            ..SceneElement::default()
        };
        for &(a, b) in self.rooms.adjacency() {
            out.push(edge(edge_kind::ROOM_ROOM, a, b, "door"));
        }
        for &(v, room) in &vp_room {
            if room != 0 {
                out.push(edge(edge_kind::ROOM_VIEWPOINT, room, v, ""));
            }
        }
        for &(o, room) in &object_room {
            if room != 0 {
                out.push(edge(edge_kind::ROOM_OBJECT, room, o, ""));
            }
        }
        for v in self.viewpoints.nodes() {
            for &o in &v.objects {
                out.push(edge(edge_kind::VIEWPOINT_OBJECT, v.id, o, ""));
            }
            for &n in v.neighbours.iter().filter(|&&n| n > v.id) {
                out.push(edge(edge_kind::VIEWPOINT_VIEWPOINT, v.id, n, ""));
            }
        }
        for (a, b) in self.relations() {
            out.push(edge(edge_kind::OBJECT_OBJECT, a, b, &self.task.relation));
        }
        let count_kind = |k: u32| out[..nodes].iter().filter(|e| e.kind == k).count() as u32;
        SceneGraphHeader {
            revision: self.revision,
            count: out.len() as u32,
            room_count: count_kind(scene_kind::ROOM),
            viewpoint_count: count_kind(scene_kind::VIEWPOINT),
            object_count: count_kind(scene_kind::OBJECT),
            edge_count: (out.len() - nodes) as u32,
            current_room: self.current_room,
            ..SceneGraphHeader::default()
        }
    }

    /// Object pairs (target, reference) satisfying the task's relation; empty without one.
    pub fn relations(&self) -> Vec<(u32, u32)> {
        let t = &self.task;
        if t.relation.is_empty() || t.relation_object.is_empty() {
            return Vec::new();
        }
        let nodes = self.objects.nodes();
        let mut out = Vec::new();
        for a in nodes.iter().filter(|n| n.category == t.target) {
            for b in nodes
                .iter()
                .filter(|n| n.category == t.relation_object && n.id != a.id)
            {
                let (ab, bb) = (&a.bbox, &b.bbox);
                let xy_overlap = ab.min[0] < bb.max[0]
                    && bb.min[0] < ab.max[0]
                    && ab.min[1] < bb.max[1]
                    && bb.min[1] < ab.max[1];
                let (ac, bc) = (ab.center(), bb.center());
                let holds = match t.relation.as_str() {
                    "on" => xy_overlap && (ab.min[2] - bb.max[2]).abs() <= self.params.on_gap_m,
                    "under" => xy_overlap && ab.max[2] <= bb.min[2] + self.params.on_gap_m,
                    "near" => {
                        ((ac[0] - bc[0]).powi(2) + (ac[1] - bc[1]).powi(2)).sqrt()
                            <= self.params.near_m
                    }
                    _ => false,
                };
                if holds {
                    out.push((a.id, b.id));
                }
            }
        }
        out
    }
}

/// Frontier bits of a room.
fn frontier_flags(r: &crate::rooms::Room) -> u32 {
    let mut f = 0;
    if !r.frontiers.is_empty() {
        f |= scene_flag::HAS_FRONTIER;
    } else {
        f |= scene_flag::EXPLORED;
    }
    if r.has_true_frontier() {
        f |= scene_flag::TRUE_FRONTIER;
    }
    if r.has_inner_frontier() {
        f |= scene_flag::INNER_FRONTIER;
    }
    f
}

/// A room's representative frame: that of its largest-coverage viewpoint.
fn best_view_of_room(g: &SceneGraph, vp_room: &[(u32, u32)], room: u32) -> u64 {
    g.viewpoints
        .nodes()
        .iter()
        .zip(vp_room)
        .filter(|(_, (_, r))| *r == room)
        .max_by_key(|(v, _)| v.cells)
        .map(|(v, _)| v.frame_seq)
        .unwrap_or(0)
}

/// Why a `graph/scene` message could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The header's `count` differs from the slice length.
    #[error("header promises {promised} elements, slice has {actual}")]
    CountMismatch { promised: usize, actual: usize },
    /// A node follows an edge.
    #[error("node at index {0} after the first edge")]
    NodeAfterEdge(usize),
    /// An element of unknown kind.
    #[error("unknown element kind {kind} at index {index}")]
    UnknownKind { index: usize, kind: u32 },
    /// The per-kind counts of the header disagree with the elements.
    #[error("per-kind counts of the header disagree with the elements")]
    KindCounts,
}

/// A decoded, borrowed view of a `graph/scene` message, with lookups by id and relation.
#[derive(Debug, Clone)]
pub struct SceneGraphView<'a> {
    pub header: SceneGraphHeader,
    pub rooms: Vec<&'a SceneElement>,
    pub viewpoints: Vec<&'a SceneElement>,
    pub objects: Vec<&'a SceneElement>,
    pub edges: Vec<&'a SceneElement>,
}

impl<'a> SceneGraphView<'a> {
    /// Decodes and checks a message: header + slice as received on `graph/scene`.
    pub fn from_elements(
        header: &SceneGraphHeader,
        elements: &'a [SceneElement],
    ) -> Result<Self, DecodeError> {
        if header.count as usize != elements.len() {
            return Err(DecodeError::CountMismatch {
                promised: header.count as usize,
                actual: elements.len(),
            });
        }
        let mut v = Self {
            header: *header,
            rooms: Vec::new(),
            viewpoints: Vec::new(),
            objects: Vec::new(),
            edges: Vec::new(),
        };
        for (index, e) in elements.iter().enumerate() {
            if e.kind != scene_kind::EDGE && !v.edges.is_empty() {
                return Err(DecodeError::NodeAfterEdge(index));
            }
            match e.kind {
                scene_kind::ROOM => v.rooms.push(e),
                scene_kind::VIEWPOINT => v.viewpoints.push(e),
                scene_kind::OBJECT => v.objects.push(e),
                scene_kind::EDGE => v.edges.push(e),
                kind => return Err(DecodeError::UnknownKind { index, kind }),
            }
        }
        if (
            v.rooms.len(),
            v.viewpoints.len(),
            v.objects.len(),
            v.edges.len(),
        ) != (
            header.room_count as usize,
            header.viewpoint_count as usize,
            header.object_count as usize,
            header.edge_count as usize,
        ) {
            return Err(DecodeError::KindCounts);
        }
        Ok(v)
    }

    pub fn room(&self, id: u32) -> Option<&'a SceneElement> {
        self.rooms.iter().copied().find(|e| e.id == id)
    }

    pub fn viewpoint(&self, id: u32) -> Option<&'a SceneElement> {
        self.viewpoints.iter().copied().find(|e| e.id == id)
    }

    pub fn object(&self, id: u32) -> Option<&'a SceneElement> {
        self.objects.iter().copied().find(|e| e.id == id)
    }

    /// Edges of one [`edge_kind`] as (source, target) ids.
    pub fn edges_of(&self, kind: u32) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.edges
            .iter()
            .filter(move |e| e.edge_kind == kind)
            .map(|e| (e.id, e.parent))
    }

    /// Objects with the [`scene_flag::TARGET`] flag.
    pub fn targets(&self) -> impl Iterator<Item = &'a SceneElement> + '_ {
        self.objects
            .iter()
            .copied()
            .filter(|o| o.flags & scene_flag::TARGET != 0)
    }

    /// Viewpoints in a room.
    pub fn viewpoints_in(&self, room: u32) -> Vec<&'a SceneElement> {
        self.viewpoints
            .iter()
            .copied()
            .filter(|v| v.parent == room)
            .collect()
    }

    /// Object ids visible from a viewpoint.
    pub fn objects_seen_from(&self, viewpoint: u32) -> Vec<u32> {
        self.edges_of(edge_kind::VIEWPOINT_OBJECT)
            .filter(|(v, _)| *v == viewpoint)
            .map(|(_, o)| o)
            .collect()
    }

    /// Neighbour viewpoint ids of a viewpoint.
    pub fn neighbours(&self, viewpoint: u32) -> Vec<u32> {
        let mut n: Vec<u32> = self
            .edges_of(edge_kind::VIEWPOINT_VIEWPOINT)
            .filter_map(|(a, b)| {
                if a == viewpoint {
                    Some(b)
                } else if b == viewpoint {
                    Some(a)
                } else {
                    None
                }
            })
            .collect();
        n.sort_unstable();
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::tests::{Scene, camera, detections, looking_along_x};
    use crate::rooms::tests::TestMap;
    use seeker_sim::world::stats::Stats;

    fn graph() -> SceneGraph {
        SceneGraph::new(
            GraphParams::default(),
            RoomClassifier::new(Stats::builtin()),
        )
    }

    /// Feeds one frame of `scene` seen from `pose`.
    fn feed(
        g: &mut SceneGraph,
        scene: &Scene,
        pose: nalgebra::Isometry3<f64>,
        labels: &[(u16, &str)],
        seq: u64,
    ) -> Vec<GraphEvent> {
        let (depth, mask) = scene.render(&pose);
        let dets = detections(&mask, labels);
        let obs = Observation {
            seq,
            stamp_ns: seq,
            camera: camera(),
            pose_world_camera: pose,
            depth: &depth,
            min_range_m: 0.5,
            max_range_m: 5.0,
            mask: &mask,
            detections: &dets,
        };
        g.observe(&obs).unwrap().1
    }

    /// Two rooms (x ∈ [−0.75, 3.75] and [4.05, 8.7]), a toilet in the left one and a bed, one
    /// chair on it, in the right one.
    fn populated() -> (SceneGraph, Vec<GraphEvent>) {
        let mut g = graph();
        let mut events = g.set_task(TaskInfo {
            episode_id: 1,
            target: "chair".into(),
            relation: "on".into(),
            relation_object: "bed".into(),
        });
        let m = TestMap::two_rooms(200);
        events.extend(g.update_rooms(&m.view(), 1).unwrap());
        let left = Scene {
            objects: vec![([2.5, -0.2, 0.0], [2.9, 0.2, 0.6], 1)],
        };
        events.extend(feed(
            &mut g,
            &left,
            looking_along_x(0.5, 0.0),
            &[(1, "toilet")],
            1,
        ));
        let right = Scene {
            objects: vec![
                ([7.0, -0.5, 0.0], [8.0, 0.5, 0.5], 1),
                ([7.0, -0.1, 0.5], [7.3, 0.3, 1.2], 2),
            ],
        };
        events.extend(feed(
            &mut g,
            &right,
            looking_along_x(5.0, 0.0),
            &[(1, "bed"), (2, "chair")],
            2,
        ));
        (g, events)
    }

    #[test]
    fn every_object_and_viewpoint_lies_in_exactly_one_room_and_edges_match_parents() {
        let (g, _) = populated();
        let mut el = Vec::new();
        let h = g.to_elements(&mut el);
        let v = SceneGraphView::from_elements(&h, &el).unwrap();
        assert_eq!(v.rooms.len(), 2);
        assert_eq!(v.objects.len(), 3);
        assert_eq!(v.viewpoints.len(), 2);
        let room_object: Vec<(u32, u32)> = v.edges_of(edge_kind::ROOM_OBJECT).collect();
        for o in &v.objects {
            let rooms: Vec<u32> = room_object
                .iter()
                .filter(|(_, ob)| *ob == o.id)
                .map(|(r, _)| *r)
                .collect();
            assert_eq!(
                rooms,
                vec![o.parent],
                "object {} {}",
                o.id,
                o.label.as_str()
            );
            assert!(v.room(o.parent).is_some());
        }
        let room_vp: Vec<(u32, u32)> = v.edges_of(edge_kind::ROOM_VIEWPOINT).collect();
        for p in &v.viewpoints {
            let rooms: Vec<u32> = room_vp
                .iter()
                .filter(|(_, vp)| *vp == p.id)
                .map(|(r, _)| *r)
                .collect();
            assert_eq!(rooms.len(), 1);
            assert_eq!(rooms[0], p.parent);
        }
        let toilet = v
            .objects
            .iter()
            .find(|o| o.label.as_str() == "toilet")
            .unwrap();
        let bed = v
            .objects
            .iter()
            .find(|o| o.label.as_str() == "bed")
            .unwrap();
        assert_ne!(toilet.parent, bed.parent);
        assert_eq!(v.room(toilet.parent).unwrap().label.as_str(), "bathroom");
        assert_eq!(v.room(bed.parent).unwrap().label.as_str(), "bedroom");
        assert_eq!(v.edges_of(edge_kind::ROOM_ROOM).count(), 1);
    }

    #[test]
    fn the_target_is_flagged_announced_once_and_its_relation_becomes_an_edge() {
        let (mut g, events) = populated();
        let chair = g
            .objects
            .nodes()
            .iter()
            .find(|n| n.category == "chair")
            .unwrap()
            .id;
        let bed = g
            .objects
            .nodes()
            .iter()
            .find(|n| n.category == "bed")
            .unwrap()
            .id;
        assert_eq!(
            events
                .iter()
                .filter(|e| matches!(e, GraphEvent::TargetCandidate(_)))
                .count(),
            1
        );
        assert!(events.contains(&GraphEvent::TargetCandidate(chair)));
        assert_eq!(
            events
                .iter()
                .filter(|e| matches!(e, GraphEvent::NewRoom(_)))
                .count(),
            2
        );
        let mut el = Vec::new();
        let h = g.to_elements(&mut el);
        let v = SceneGraphView::from_elements(&h, &el).unwrap();
        let targets: Vec<u32> = v.targets().map(|o| o.id).collect();
        assert_eq!(targets, vec![chair]);
        let rel: Vec<&SceneElement> = v
            .edges
            .iter()
            .copied()
            .filter(|e| e.edge_kind == edge_kind::OBJECT_OBJECT)
            .collect();
        assert_eq!(rel.len(), 1);
        assert_eq!(
            (rel[0].id, rel[0].parent, rel[0].label.as_str()),
            (chair, bed, "on")
        );
        // Without a relation constraint there are no object–object edges.
        g.set_task(TaskInfo {
            episode_id: 1,
            target: "chair".into(),
            ..TaskInfo::default()
        });
        let h = g.to_elements(&mut el);
        let v = SceneGraphView::from_elements(&h, &el).unwrap();
        assert_eq!(v.edges_of(edge_kind::OBJECT_OBJECT).count(), 0);
    }

    #[test]
    fn malformed_messages_are_refused_by_the_decoder() {
        let (g, _) = populated();
        let mut el = Vec::new();
        let h = g.to_elements(&mut el);
        assert!(matches!(
            SceneGraphView::from_elements(&h, &el[..el.len() - 1]),
            Err(DecodeError::CountMismatch { .. })
        ));
        let mut swapped = el.clone();
        let last = swapped.len() - 1;
        swapped.swap(0, last);
        assert!(matches!(
            SceneGraphView::from_elements(&h, &swapped),
            Err(DecodeError::NodeAfterEdge(_))
        ));
        let mut bad = el.clone();
        bad[0].kind = 99;
        assert!(matches!(
            SceneGraphView::from_elements(&h, &bad),
            Err(DecodeError::UnknownKind { index: 0, kind: 99 })
        ));
    }

    #[test]
    fn a_new_episode_clears_the_graph() {
        let (mut g, _) = populated();
        g.set_task(TaskInfo {
            episode_id: 2,
            target: "bed".into(),
            ..TaskInfo::default()
        });
        assert!(g.objects.nodes().is_empty() && g.rooms.rooms().is_empty());
    }
}
