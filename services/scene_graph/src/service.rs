//! The process adapter: `sensor/depth`, `sensor/instances`, `sensor/detections` (joined by image
//! seq), `map/bev`, `map/frontiers` and `mission/task` in; `graph/scene`, `graph/rooms` and
//! `graph/events` out. Every decision is delegated to [`SceneGraph`].
//!
//! Bad input is counted in [`Counters`] and summarised at WARN at most once per room update,
//! never once per frame.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;

use ipc_types::{
    CameraIntrinsics, DepthImage, Detection, Detections, FrontierList, GridMap, InstanceMask, Name,
    SceneElement, SceneEvent, SceneGraph as SceneGraphHeader, Task, layer_kind, scene_event,
};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use seeker_runtime::ports::PortError;
use seeker_runtime::{
    CallbackResult, ConfigError, Ctx, Executor, Publisher, Qos, Runtime, RuntimeError,
    RuntimeOptions, ServiceArgs, ServiceResult, SlicePublisher, SliceSample, StopReason, WaitMode,
    load_config,
};
use seeker_sim::world::stats::Stats;
use serde::Deserialize;
use tracing::{info, warn};

use crate::category::RoomClassifier;
use crate::checkpoint;
use crate::graph::{GraphEvent, GraphParams, SceneGraph, TaskInfo};
use crate::objects::{ObjectParams, Observation};
use crate::rooms::{GridView, RoomParams};
use crate::roomseg::RoomSegConfig;
use crate::viewpoints::ViewpointParams;
use crate::walls::{Pinhole, WallParams};

pub const SENSOR_DEPTH: &str = "sensor/depth";
pub const SENSOR_INSTANCES: &str = "sensor/instances";
pub const SENSOR_DETECTIONS: &str = "sensor/detections";
pub const MAP_BEV: &str = "map/bev";
pub const MAP_FRONTIERS: &str = "map/frontiers";
pub const MISSION_TASK: &str = "mission/task";
/// The compact graph: [`SceneGraphHeader`] + [`SceneElement`]s, nodes then edges.
pub const GRAPH_SCENE: &str = "graph/scene";
/// Room ids per cell: a [`GridMap`] with one [`layer_kind::LABELS`] layer (0 = no room).
pub const GRAPH_ROOMS: &str = "graph/rooms";
/// [`SceneEvent`]s.
pub const GRAPH_EVENTS: &str = "graph/events";

/// Frames of each stream kept while waiting for the other two of the same seq.
const JOIN_DEPTH: usize = 4;

/// The service config (`[services.scene_graph] settings`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Room segmentation period (run clock); skipped when the map did not change.
    pub room_period_ms: u64,
    /// Longest interval between `graph/scene` publications while the graph changes.
    pub publish_period_ms: u64,
    /// Most elements (nodes + edges) one `graph/scene` message carries.
    pub max_elements: usize,
    /// Voxel edge of object point sets (m).
    pub voxel_m: f32,
    /// Use every n-th mask pixel.
    pub pixel_stride: usize,
    /// Box IoU at which two observations of one category are the same object.
    pub merge_iou: f32,
    /// Viewpoint coverage distance d_cover (app. B.2).
    pub cover_m: f64,
    /// Viewpoint novelty threshold ε (m²).
    pub novelty_m2: f64,
    /// Unknown pockets up to this size inside explored space hold inner frontiers (m²).
    pub max_inner_pocket_m2: f64,
    /// Room segmentation (the benchmarked parameter set).
    pub segment: RoomSegConfig,
    /// Walls found in 3D from the depth frames (`[walls]`).
    pub walls: WallParams,
    /// Graph checkpoint file; empty disables checkpoints. Restored at start when it exists.
    pub checkpoint_path: String,
    /// Period of checkpoint writes (run clock).
    pub checkpoint_period_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        let o = ObjectParams::default();
        let v = ViewpointParams::default();
        Self {
            room_period_ms: 1000,
            publish_period_ms: 500,
            max_elements: 4096,
            voxel_m: o.voxel_m,
            pixel_stride: o.pixel_stride,
            merge_iou: o.merge_iou,
            cover_m: v.cover_m,
            novelty_m2: v.novelty_m2,
            max_inner_pocket_m2: RoomParams::default().max_inner_pocket_m2,
            segment: RoomSegConfig::default(),
            walls: WallParams::default(),
            checkpoint_path: String::new(),
            checkpoint_period_s: 2.0,
        }
    }
}

impl Config {
    /// Checks value ranges; `file` names the config in errors.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let bad = |key: &str, message: &str| ConfigError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message: message.to_owned(),
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if self.room_period_ms == 0 {
            return Err(bad("room_period_ms", "must be positive"));
        }
        if !pos(self.checkpoint_period_s) {
            return Err(bad("checkpoint_period_s", "must be a positive number"));
        }
        if self.publish_period_ms == 0 {
            return Err(bad("publish_period_ms", "must be positive"));
        }
        if self.max_elements < 16 {
            return Err(bad("max_elements", "must be at least 16"));
        }
        if !pos(self.voxel_m as f64) {
            return Err(bad("voxel_m", "must be a positive number"));
        }
        if self.pixel_stride == 0 {
            return Err(bad("pixel_stride", "must be at least 1"));
        }
        if !(self.merge_iou > 0.0 && self.merge_iou <= 1.0) {
            return Err(bad("merge_iou", "must lie in (0, 1]"));
        }
        if !pos(self.cover_m) {
            return Err(bad("cover_m", "must be a positive number"));
        }
        if !(self.novelty_m2.is_finite() && self.novelty_m2 >= 0.0) {
            return Err(bad("novelty_m2", "must be a non-negative number"));
        }
        if !(self.max_inner_pocket_m2.is_finite() && self.max_inner_pocket_m2 >= 0.0) {
            return Err(bad("max_inner_pocket_m2", "must be a non-negative number"));
        }
        let s = &self.segment;
        if !(pos(s.door_width_min_m) && pos(s.door_width_step_m))
            || s.door_width_max_m < s.door_width_min_m
            || !(s.clutter_max_area_m2.is_finite() && s.clutter_max_area_m2 >= 0.0)
        {
            return Err(bad(
                "segment",
                "door widths must be positive with min ≤ max and a positive step; clutter area ≥ 0",
            ));
        }
        let w = &self.walls;
        if w.decimate_px == 0
            || !(pos(w.cell_m) && pos(w.bin_m) && pos(w.plane_radius_m))
            || !(w.floor_m.is_finite() && w.floor_m < w.low_m && w.low_m < w.tall_m)
            || !(w.low_top_m > w.floor_m && w.low_top_m <= w.tall_m)
            || !(w.tall_m < w.max_z_m && w.max_z_m / w.bin_m <= 32.0)
            || !(w.max_normal_z.is_finite() && w.max_flatness.is_finite() && w.min_spread_m >= 0.0)
        {
            return Err(bad(
                "walls",
                "needs decimate_px ≥ 1, positive cell_m, bin_m and plane_radius_m, \
                 floor_m < low_m < tall_m < max_z_m, floor_m < low_top_m ≤ tall_m and at most \
                 32 bins below max_z_m",
            ));
        }
        Ok(())
    }

    /// The algorithm parameters this config resolves to.
    pub fn params(&self) -> GraphParams {
        GraphParams {
            objects: ObjectParams {
                voxel_m: self.voxel_m,
                pixel_stride: self.pixel_stride,
                merge_iou: self.merge_iou,
                ..ObjectParams::default()
            },
            rooms: RoomParams {
                segment: self.segment.clone(),
                max_inner_pocket_m2: self.max_inner_pocket_m2,
                ..RoomParams::default()
            },
            viewpoints: ViewpointParams {
                cover_m: self.cover_m,
                novelty_m2: self.novelty_m2,
                ..ViewpointParams::default()
            },
            walls: self.walls.clone(),
            ..GraphParams::default()
        }
    }
}

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Port(#[from] PortError),
}

/// Counts of input the service used or dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub frames_joined: u64,
    /// Frames whose depth, mask or detections never arrived together.
    pub frames_unmatched: u64,
    /// Frames refused as a whole (size mismatch, bad intrinsics or pose).
    pub frames_bad: u64,
    pub detections_unknown_label: u64,
    /// Detections whose instance id the frame's mask does not hold.
    pub detections_no_mask: u64,
    /// Detections without an instance (id 0): skipped, not counted as dropped input.
    pub detections_unmasked: u64,
    pub detections_too_few_points: u64,
    pub depth_samples_invalid: u64,
    /// `map/bev` messages refused (no occupancy / explored layer, bad geometry).
    pub maps_bad: u64,
    pub room_updates: u64,
    /// Depth points added to the walls found in 3D.
    pub wall_points: u64,
    /// ... and dropped at the layer's column bound.
    pub wall_points_dropped: u64,
}

impl Counters {
    fn dropped(&self) -> u64 {
        self.frames_unmatched
            + self.frames_bad
            + self.detections_unknown_label
            + self.detections_no_mask
            + self.maps_bad
    }
}

struct DepthFrame {
    seq: u64,
    stamp_ns: u64,
    camera: CameraIntrinsics,
    pose: Isometry3<f64>,
    min_m: f32,
    max_m: f32,
    data: Vec<f32>,
}

struct MapCopy {
    width: usize,
    height: usize,
    resolution_m: f64,
    origin: (f64, f64),
    occupancy: Vec<u8>,
    explored: Vec<u8>,
}

/// The scene_graph state around [`SceneGraph`]: join buffers, copies of the latest map, ports.
pub struct Service {
    pub graph: SceneGraph,
    pub counters: Counters,
    depth: VecDeque<DepthFrame>,
    masks: VecDeque<(u64, Vec<u16>)>,
    dets: VecDeque<(u64, Vec<Detection>)>,
    map: Option<MapCopy>,
    map_dirty: bool,
    frontiers: Vec<ipc_types::Frontier>,
    elements: Vec<SceneElement>,
    published_revision: Option<u64>,
    reported_drops: u64,
    max_elements: usize,
    scene_pub: SlicePublisher<SceneGraphHeader>,
    rooms_pub: SlicePublisher<GridMap>,
    events_pub: Publisher<SceneEvent>,
}

/// The wire pose as an isometry; `None` when not finite or not a rotation.
pub fn isometry(p: &ipc_types::Pose3) -> Option<Isometry3<f64>> {
    let q = Quaternion::new(p.qw, p.qx, p.qy, p.qz);
    let n = q.norm();
    if !(n.is_finite()
        && (n - 1.0).abs() < 1e-3
        && p.x_m.is_finite()
        && p.y_m.is_finite()
        && p.z_m.is_finite())
    {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(p.x_m, p.y_m, p.z_m),
        UnitQuaternion::from_quaternion(q),
    ))
}

impl Service {
    fn on_depth(&mut self, ctx: &mut Ctx, s: &SliceSample<DepthImage>) -> CallbackResult {
        let h = s.header();
        let Some(pose) = isometry(&h.pose_world_camera) else {
            self.counters.frames_bad += 1;
            return Ok(());
        };
        let k = Pinhole::from(&h.camera);
        let w = self
            .graph
            .observe_depth(s.payload(), &k, &pose, (h.min_range_m, h.max_range_m));
        self.counters.wall_points += w.points as u64;
        self.counters.wall_points_dropped += w.dropped as u64;
        push_bounded(
            &mut self.depth,
            DepthFrame {
                seq: h.header.seq,
                stamp_ns: h.header.stamp_ns,
                camera: h.camera,
                pose,
                min_m: h.min_range_m,
                max_m: h.max_range_m,
                data: s.payload().to_vec(),
            },
        );
        self.try_join(ctx, h.header.seq)
    }

    fn on_instances(&mut self, ctx: &mut Ctx, s: &SliceSample<InstanceMask>) -> CallbackResult {
        let seq = s.header().image_seq;
        push_bounded(&mut self.masks, (seq, s.payload().to_vec()));
        self.try_join(ctx, seq)
    }

    fn on_detections(&mut self, ctx: &mut Ctx, s: &SliceSample<Detections>) -> CallbackResult {
        let seq = s.header().image_seq;
        push_bounded(&mut self.dets, (seq, s.payload().to_vec()));
        self.try_join(ctx, seq)
    }

    /// Processes frame `seq` once its depth, mask and detections are all here.
    fn try_join(&mut self, ctx: &mut Ctx, seq: u64) -> CallbackResult {
        let (Some(di), Some(mi), Some(ei)) = (
            self.depth.iter().position(|d| d.seq == seq),
            self.masks.iter().position(|m| m.0 == seq),
            self.dets.iter().position(|d| d.0 == seq),
        ) else {
            return Ok(());
        };
        // Older partial frames can no longer complete.
        let stale = self.depth.iter().take(di).count();
        self.counters.frames_unmatched += stale as u64;
        self.depth.drain(..di);
        self.masks.drain(..mi);
        self.dets.drain(..ei);
        let (Some(d), Some(m), Some(e)) = (
            self.depth.pop_front(),
            self.masks.pop_front(),
            self.dets.pop_front(),
        ) else {
            return Ok(());
        };
        self.counters.frames_joined += 1;
        let obs = Observation {
            seq,
            stamp_ns: d.stamp_ns,
            camera: d.camera,
            pose_world_camera: d.pose,
            depth: &d.data,
            min_range_m: d.min_m,
            max_range_m: d.max_m,
            mask: &m.1,
            detections: &e.1,
        };
        match self.graph.observe(&obs) {
            Ok((out, events)) => {
                let c = &mut self.counters;
                c.detections_unknown_label += out.unknown_label as u64;
                c.detections_no_mask += out.no_mask as u64;
                c.detections_unmasked += out.unmasked as u64;
                c.detections_too_few_points += out.too_few_points as u64;
                c.depth_samples_invalid += out.invalid_depth as u64;
                self.emit(ctx, &events)?;
            }
            Err(err) => {
                self.counters.frames_bad += 1;
                tracing::debug!(seq, error = %err, "frame dropped");
            }
        }
        Ok(())
    }

    fn on_map(&mut self, _ctx: &mut Ctx, s: &SliceSample<GridMap>) -> CallbackResult {
        let h = s.header();
        let kinds = &h.layer_kinds[..(h.layer_count as usize).min(h.layer_kinds.len())];
        let occ = kinds.iter().position(|&k| k == layer_kind::OCCUPANCY);
        let exp = kinds.iter().position(|&k| k == layer_kind::EXPLORED);
        let (w, hh) = (h.width as usize, h.height as usize);
        let cells = w * hh;
        let (Some(occ), Some(exp)) = (occ, exp) else {
            self.counters.maps_bad += 1;
            return Ok(());
        };
        if !(h.resolution_m.is_finite() && h.resolution_m > 0.0) {
            self.counters.maps_bad += 1;
            return Ok(());
        }
        let p = s.payload();
        let map = self.map.get_or_insert_with(|| MapCopy {
            width: 0,
            height: 0,
            resolution_m: 0.0,
            origin: (0.0, 0.0),
            occupancy: Vec::new(),
            explored: Vec::new(),
        });
        map.width = w;
        map.height = hh;
        map.resolution_m = h.resolution_m;
        map.origin = (h.origin_x_m, h.origin_y_m);
        map.occupancy.clear();
        map.occupancy
            .extend_from_slice(&p[occ * cells..(occ + 1) * cells]);
        map.explored.clear();
        map.explored
            .extend_from_slice(&p[exp * cells..(exp + 1) * cells]);
        self.map_dirty = true;
        Ok(())
    }

    fn on_frontiers(&mut self, ctx: &mut Ctx, s: &SliceSample<FrontierList>) -> CallbackResult {
        self.frontiers.clear();
        self.frontiers.extend_from_slice(s.payload());
        let events = self.graph.update_frontiers(&self.frontiers);
        self.emit(ctx, &events)
    }

    fn on_task(&mut self, ctx: &mut Ctx, t: &Task) -> CallbackResult {
        // The simulator repeats its task every second; log a new one only.
        if t.episode_id != self.graph.task().episode_id
            || t.target.as_str() != self.graph.task().target
        {
            info!(target = t.target.as_str(), episode = t.episode_id, "task");
        }
        let events = self.graph.set_task(TaskInfo {
            episode_id: t.episode_id,
            target: t.target.as_str().to_owned(),
            relation: t.relation.as_str().to_owned(),
            relation_object: t.relation_object.as_str().to_owned(),
        });
        self.emit(ctx, &events)
    }

    fn on_rooms_timer(&mut self, ctx: &mut Ctx) -> CallbackResult {
        if !self.map_dirty {
            return Ok(());
        }
        self.map_dirty = false;
        let Some(m) = &self.map else {
            return Ok(());
        };
        let view = GridView {
            width: m.width,
            height: m.height,
            resolution_m: m.resolution_m,
            origin_x_m: m.origin.0,
            origin_y_m: m.origin.1,
            occupancy: &m.occupancy,
            explored: &m.explored,
        };
        let mut events = match self.graph.update_rooms(&view, ctx.now_ns()) {
            Ok(e) => e,
            Err(err) => {
                self.counters.maps_bad += 1;
                warn!(error = %err, "map refused");
                return Ok(());
            }
        };
        self.counters.room_updates += 1;
        events.extend(self.graph.update_frontiers(&self.frontiers));
        self.emit(ctx, &events)?;
        self.publish_rooms(ctx)?;
        self.report_drops();
        Ok(())
    }

    fn publish_rooms(&mut self, ctx: &mut Ctx) -> CallbackResult {
        let l = self.graph.rooms.labels();
        if l.width == 0 {
            return Ok(());
        }
        let mut kinds = [layer_kind::UNUSED; ipc_types::grid::GRID_MAX_LAYERS];
        kinds[0] = layer_kind::LABELS;
        let header = GridMap {
            header: ctx.header("world"),
            width: l.width as u32,
            height: l.height as u32,
            layer_count: 1,
            _reserved: 0,
            resolution_m: l.resolution_m,
            origin_x_m: l.origin_x_m,
            origin_y_m: l.origin_y_m,
            layer_kinds: kinds,
        };
        let mut loan = self.rooms_pub.loan(header)?;
        // Ids above 255 do not fit the 8-bit layer; they saturate.
        loan.fill_with(|i| l.ids[i].min(255) as u8);
        loan.send()?;
        Ok(())
    }

    fn on_publish_timer(&mut self, ctx: &mut Ctx) -> CallbackResult {
        if self.published_revision == Some(self.graph.revision()) {
            return Ok(());
        }
        let mut header = self.graph.to_elements(&mut self.elements);
        if self.elements.len() > self.max_elements {
            warn!(
                elements = self.elements.len(),
                max = self.max_elements,
                "scene graph larger than max_elements; not published"
            );
            self.published_revision = Some(self.graph.revision());
            return Ok(());
        }
        header.header = ctx.header("world");
        self.scene_pub.send_slice(header, &self.elements)?;
        self.published_revision = Some(self.graph.revision());
        Ok(())
    }

    fn emit(&mut self, ctx: &mut Ctx, events: &[GraphEvent]) -> CallbackResult {
        for e in events {
            let (kind, id) = match *e {
                GraphEvent::NewRoom(id) => (scene_event::NEW_ROOM, id),
                GraphEvent::RoomFinished(id) => (scene_event::ROOM_FINISHED, id),
                GraphEvent::TargetCandidate(id) => (scene_event::TARGET_CANDIDATE, id),
            };
            let (label, position_m, confidence) = match *e {
                GraphEvent::TargetCandidate(id) => self
                    .graph
                    .objects
                    .get(id)
                    .map(|o| (o.category.as_str(), o.bbox.center(), o.confidence))
                    .unwrap_or(("", [0.0; 3], 0.0)),
                GraphEvent::NewRoom(id) | GraphEvent::RoomFinished(id) => self
                    .graph
                    .rooms
                    .room(id)
                    .map(|r| {
                        (
                            "room",
                            [r.center_m[0] as f32, r.center_m[1] as f32, 0.0],
                            1.0,
                        )
                    })
                    .unwrap_or(("room", [0.0; 3], 0.0)),
            };
            tracing::debug!(kind, id, label, "scene event");
            self.events_pub.send(SceneEvent {
                header: ctx.header("world"),
                kind,
                id,
                label: Name::new(label),
                position_m,
                confidence,
                revision: self.graph.revision(),
            })?;
        }
        Ok(())
    }

    fn report_drops(&mut self) {
        let c = self.counters;
        if c.dropped() != self.reported_drops {
            warn!(
                frames_unmatched = c.frames_unmatched,
                frames_bad = c.frames_bad,
                unknown_label = c.detections_unknown_label,
                no_mask = c.detections_no_mask,
                maps_bad = c.maps_bad,
                "bad input dropped"
            );
            self.reported_drops = c.dropped();
        }
    }
}

fn push_bounded<T>(q: &mut VecDeque<T>, item: T) {
    if q.len() == JOIN_DEPTH {
        q.pop_front();
    }
    q.push_back(item);
}

/// Runs scene_graph on `rt` until it is stopped; returns why, with the final graph and counters.
pub fn run(rt: Runtime, cfg: &Config) -> Result<(StopReason, SceneGraph, Counters), ServiceError> {
    let mut graph = SceneGraph::new(cfg.params(), RoomClassifier::new(Stats::builtin()));
    let ckpt = (!cfg.checkpoint_path.is_empty()).then(|| PathBuf::from(&cfg.checkpoint_path));
    if let Some(p) = ckpt.as_deref().filter(|p| p.exists()) {
        match checkpoint::load(p) {
            Ok(s) => {
                let objects = s.objects.len();
                graph.restore(s);
                info!(path = %p.display(), objects, "graph restored from checkpoint");
            }
            Err(e) => warn!(error = %e, "graph checkpoint not restored; starting empty"),
        }
    }
    let mut state = Service {
        graph,
        counters: Counters::default(),
        depth: VecDeque::new(),
        masks: VecDeque::new(),
        dets: VecDeque::new(),
        map: None,
        map_dirty: false,
        frontiers: Vec::new(),
        elements: Vec::new(),
        published_revision: None,
        reported_drops: 0,
        max_elements: cfg.max_elements,
        scene_pub: rt.slice_publisher(GRAPH_SCENE, Qos::sized(cfg.max_elements))?,
        rooms_pub: rt.slice_publisher(GRAPH_ROOMS, Qos::sized(1344 * 1344))?,
        events_pub: rt.publisher(GRAPH_EVENTS, Qos::default())?,
    };
    let q = Qos::sized(1);
    let mut exec = Executor::new();
    exec.on_slice(
        rt.slice_subscriber(SENSOR_DEPTH, q)?,
        WaitMode::Block,
        Service::on_depth,
    )
    .on_slice(
        rt.slice_subscriber(SENSOR_INSTANCES, q)?,
        WaitMode::Block,
        Service::on_instances,
    )
    .on_slice(
        rt.slice_subscriber(SENSOR_DETECTIONS, q)?,
        WaitMode::Block,
        Service::on_detections,
    )
    .on_slice(
        rt.slice_subscriber(MAP_BEV, q)?,
        WaitMode::Block,
        Service::on_map,
    )
    .on_slice(
        rt.slice_subscriber(MAP_FRONTIERS, q)?,
        WaitMode::Block,
        Service::on_frontiers,
    )
    .on_message(
        rt.subscriber(MISSION_TASK, Qos::default())?,
        Service::on_task,
    )
    .every(
        "rooms",
        Duration::from_millis(cfg.room_period_ms),
        Service::on_rooms_timer,
    )
    .every(
        "publish",
        Duration::from_millis(cfg.publish_period_ms),
        Service::on_publish_timer,
    );
    if let Some(path) = ckpt.clone() {
        exec.every(
            "checkpoint",
            Duration::from_secs_f64(cfg.checkpoint_period_s),
            move |s: &mut Service, _ctx| {
                if let Err(e) = checkpoint::save(&s.graph.snapshot(), &path) {
                    warn!(error = %e, "graph checkpoint not written");
                }
                Ok(())
            },
        );
    }
    info!("scene_graph starting");
    let reason = exec.run(rt, &mut state)?;
    if let Some(p) = &ckpt
        && let Err(e) = checkpoint::save(&state.graph.snapshot(), p)
    {
        warn!(error = %e, "final graph checkpoint not written");
    }
    let c = state.counters;
    info!(
        frames = c.frames_joined,
        objects = state.graph.objects.nodes().len(),
        rooms = state.graph.rooms.rooms().len(),
        viewpoints = state.graph.viewpoints.nodes().len(),
        room_updates = c.room_updates,
        detections_unmasked = c.detections_unmasked,
        wall_points = c.wall_points,
        wall_columns = state.graph.walls.len(),
        "scene_graph stopped"
    );
    Ok((reason, state.graph, c))
}

/// Entry point of `seeker service scene_graph`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args.config_file();
    cfg.validate(file)?;
    let rt = Runtime::new(RuntimeOptions::new(&args.name, args.env.clone()))?;
    Ok(run(rt, &cfg)?.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_runtime::config::parse_config;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        let c: Config = parse_config(Path::new("sg.toml"), text, &[])?;
        c.validate(Path::new("sg.toml"))?;
        Ok(c)
    }

    #[test]
    fn an_empty_config_gives_valid_defaults() {
        assert_eq!(parse("").unwrap(), Config::default());
        assert_eq!(Config::default().cover_m, 1.5, "app. B.2");
    }

    #[test]
    fn out_of_range_and_unknown_keys_are_refused_naming_the_key() {
        for (text, key) in [
            ("room_period_ms = 0", "room_period_ms"),
            ("voxel_m = -1.0", "voxel_m"),
            ("merge_iou = 1.5", "merge_iou"),
            ("cover_m = nan", "cover_m"),
            (
                "segment = { door_width_min_m = 2.0, door_width_max_m = 1.0 }",
                "segment",
            ),
        ] {
            match parse(text) {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: expected Invalid, got {other:?}"),
            }
        }
        assert!(matches!(parse("cover = 5"), Err(ConfigError::Key { .. })));
        assert!(parse("segment = { door_width = 1.0 }").is_err());
    }

    #[test]
    fn wire_poses_that_are_not_rotations_are_refused() {
        let mut p = ipc_types::Pose3::default();
        assert!(isometry(&p).is_some());
        p.qw = 2.0;
        assert!(isometry(&p).is_none());
        p.qw = f64::NAN;
        assert!(isometry(&p).is_none());
    }
}
