//! Object nodes (SysNav §4.2.1 "object nodes"): each detected instance is back-projected to world
//! points through its mask and the posed depth frame, voxel-downsampled, cut to its largest
//! connected component and boxed; a box overlapping an existing node of the same category merges
//! into it, anything else becomes a new node.
//!
//! A node not detected in a frame where it should have been visible (projected into the image,
//! within depth range, not occluded by nearer depth) has its `missed` count raised: the persistence
//! check consumers use to drop phantom detections (§C.4).

use std::collections::{HashMap, HashSet, VecDeque};

use ipc_types::{CameraIntrinsics, Detection};
use nalgebra::{Isometry3, Point3};

/// Tuning of object reconstruction and merging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectParams {
    /// Voxel edge of the point sets (m).
    pub voxel_m: f32,
    /// Use every n-th mask pixel in both directions.
    pub pixel_stride: usize,
    /// An instance needs at least this many voxels in its largest component.
    pub min_voxels: usize,
    /// Most voxels one node keeps; beyond it the set is thinned.
    pub max_points: usize,
    /// Merge when the 3D box IoU reaches this ...
    pub merge_iou: f32,
    /// ... or the intersection covers this share of the smaller box.
    pub merge_containment: f32,
    /// Depth tolerance of the occlusion test (m): a pixel is hidden when the depth image there is
    /// closer than the node box's nearest corner by more than this (less than the 0.1 m walls of
    /// the generated homes, more than the depth noise at the box's padding).
    pub occlusion_tolerance_m: f32,
    /// A node counts as missed only with at least this many pixels of its image rectangle not
    /// hidden: a detector reports nothing smaller (the simulated one nothing under 150 visible
    /// pixels), and the rectangle round a box is about twice its silhouette.
    pub min_visible_px: u32,
    /// ... and only with at least this share of its silhouette not hidden (§C.4: missed only
    /// when "not occluded"). A box mostly behind a door jamb shows a sliver of it (or of the
    /// floor behind it, the box being a few centimetres off) large enough in pixels, while the
    /// detector sees too little of the object to report it: a stool seen through a doorway
    /// was dropped as missed while the robot drove to it, and never offered again.
    pub min_unoccluded_share: f32,
}

impl Default for ObjectParams {
    fn default() -> Self {
        Self {
            voxel_m: 0.05,
            pixel_stride: 2,
            min_voxels: 4,
            max_points: 2048,
            merge_iou: 0.15,
            merge_containment: 0.5,
            occlusion_tolerance_m: 0.05,
            min_visible_px: 400,
            min_unoccluded_share: 0.5,
        }
    }
}

/// A node is contested by one of another category sharing its box with at least this IoU ...
pub const CONTEST_IOU: f32 = 0.25;
/// ... observed at least this many times as often ...
pub const CONTEST_RATIO: u32 = 3;
/// ... and at least this many times more.
pub const CONTEST_MARGIN: u32 = 4;

/// An axis-aligned 3D box in the world frame (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    /// The box around `points`; `None` when empty.
    pub fn around(points: &[[f32; 3]], pad: f32) -> Option<Self> {
        let first = points.first()?;
        let (mut min, mut max) = (*first, *first);
        for p in points {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        for k in 0..3 {
            min[k] -= pad;
            max[k] += pad;
        }
        Some(Self { min, max })
    }

    /// Volume (m³).
    pub fn volume(&self) -> f32 {
        (0..3)
            .map(|k| (self.max[k] - self.min[k]).max(0.0))
            .product()
    }

    /// Volume of the intersection with `o` (m³).
    pub fn intersection(&self, o: &Aabb) -> f32 {
        (0..3)
            .map(|k| (self.max[k].min(o.max[k]) - self.min[k].max(o.min[k])).max(0.0))
            .product()
    }

    /// Whether the point lies inside the box seen from above.
    pub fn contains_xy(&self, p: [f32; 3]) -> bool {
        (0..2).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }

    /// Intersection over union.
    pub fn iou(&self, o: &Aabb) -> f32 {
        let i = self.intersection(o);
        let u = self.volume() + o.volume() - i;
        if u > 0.0 { i / u } else { 0.0 }
    }

    pub fn center(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| 0.5 * (self.min[k] + self.max[k]))
    }

    pub fn size(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| self.max[k] - self.min[k])
    }
}

/// One object node.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectNode {
    /// Stable id, from 1.
    pub id: u32,
    pub category: String,
    /// Mean detector confidence over the merged observations.
    pub confidence: f32,
    /// Merged observations.
    pub observations: u32,
    /// Voxel centres, at most [`ObjectParams::max_points`].
    pub points: Vec<[f32; 3]>,
    pub bbox: Aabb,
    /// Frame with the largest visible 2D box, and that box's area in pixels.
    pub best_view_seq: u64,
    pub best_view_px: u32,
    pub first_seen_ns: u64,
    pub last_seen_ns: u64,
    /// Frames since the last detection in which it should have been seen.
    pub missed: u32,
}

/// A posed camera frame with its detections, all of one image seq.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    pub seq: u64,
    pub stamp_ns: u64,
    pub camera: CameraIntrinsics,
    pub pose_world_camera: Isometry3<f64>,
    /// `width × height` depths (m), row-major.
    pub depth: &'a [f32],
    pub min_range_m: f32,
    pub max_range_m: f32,
    /// `width × height` instance ids, same layout as `depth`.
    pub mask: &'a [u16],
    pub detections: &'a [Detection],
}

/// Why an observation or one of its detections was not used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ObservationError {
    /// The depth image, mask and intrinsics disagree on the frame size.
    #[error("frame size mismatch: intrinsics {width}×{height}, depth {depth} px, mask {mask} px")]
    SizeMismatch {
        width: u32,
        height: u32,
        depth: usize,
        mask: usize,
    },
    /// Focal lengths or principal point are not finite and positive.
    #[error("invalid intrinsics")]
    BadIntrinsics,
    /// The camera pose is not finite.
    #[error("invalid camera pose")]
    BadPose,
}

/// What one observation changed.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct ObserveOutcome {
    /// Nodes created, by id.
    pub created: Vec<u32>,
    /// Nodes merged into, by id.
    pub merged: Vec<u32>,
    /// Nodes fused into another of their category (absorbed id, kept id).
    pub fused: Vec<(u32, u32)>,
    /// Detections dropped for too few valid depth points.
    pub too_few_points: u32,
    /// Detections dropped for an unknown or empty label.
    pub unknown_label: u32,
    /// Detections whose instance id is not in the frame's mask: the detections and the mask
    /// disagree, an input fault.
    pub no_mask: u32,
    /// Detections with instance id 0, which the message defines as "no mask pixels" (a box
    /// without an instance, as a detector's false positives are): nothing to localise, skipped.
    pub unmasked: u32,
    /// Depth samples of masked pixels that were NaN, infinite or out of range.
    pub invalid_depth: u32,
}

/// All object nodes.
#[derive(Debug, Clone, Default)]
pub struct ObjectMap {
    params: ObjectParams,
    nodes: Vec<ObjectNode>,
    next_id: u32,
}

impl ObjectMap {
    pub fn new(params: ObjectParams) -> Self {
        Self {
            params,
            nodes: Vec::new(),
            next_id: 1,
        }
    }

    pub fn nodes(&self) -> &[ObjectNode] {
        &self.nodes
    }

    /// Per node (as [`ObjectMap::nodes`]): whether another node of a different category shares
    /// its box (IoU ≥ [`CONTEST_IOU`], or its centre inside the other's box) and was observed
    /// at least [`CONTEST_RATIO`] times as often and [`CONTEST_MARGIN`] more times. A detector
    /// that mixes up similar categories (a picture read as a tv in one frame of twenty) leaves
    /// exactly this: a faint node of the wrong label inside a strong one.
    pub fn contested(&self) -> Vec<bool> {
        self.nodes
            .iter()
            .map(|n| {
                let c = n.bbox.center();
                self.nodes.iter().any(|m| {
                    m.category != n.category
                        && m.observations >= CONTEST_RATIO * n.observations
                        && m.observations >= n.observations + CONTEST_MARGIN
                        && (m.bbox.iou(&n.bbox) >= CONTEST_IOU || m.bbox.contains_xy(c))
                })
            })
            .collect()
    }

    /// The nodes and the next id, for a checkpoint.
    pub fn export(&self) -> (Vec<ObjectNode>, u32) {
        (self.nodes.clone(), self.next_id)
    }

    /// Replaces the nodes with a checkpoint's.
    pub fn import(&mut self, nodes: Vec<ObjectNode>, next_id: u32) {
        self.nodes = nodes;
        self.next_id = next_id.max(1);
    }

    pub fn get(&self, id: u32) -> Option<&ObjectNode> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Forgets every node (a new episode).
    pub fn clear(&mut self) {
        self.nodes.clear();
        self.next_id = 1;
    }

    /// Adds the detections of one frame. `known` says which labels are object categories.
    pub fn observe(
        &mut self,
        obs: &Observation<'_>,
        known: impl Fn(&str) -> bool,
    ) -> Result<ObserveOutcome, ObservationError> {
        let (w, h) = (obs.camera.width as usize, obs.camera.height as usize);
        if obs.depth.len() != w * h || obs.mask.len() != w * h || w == 0 {
            return Err(ObservationError::SizeMismatch {
                width: obs.camera.width,
                height: obs.camera.height,
                depth: obs.depth.len(),
                mask: obs.mask.len(),
            });
        }
        let c = &obs.camera;
        let intr_ok = [c.fx_px, c.fy_px].iter().all(|v| v.is_finite() && *v > 0.0)
            && c.cx_px.is_finite()
            && c.cy_px.is_finite();
        if !intr_ok {
            return Err(ObservationError::BadIntrinsics);
        }
        let t = obs.pose_world_camera;
        if !(t.translation.vector.iter().all(|v| v.is_finite())
            && t.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(ObservationError::BadPose);
        }

        let mut out = ObserveOutcome::default();
        // Pixel lists per instance id, in one pass over the mask.
        let wanted: HashSet<u16> = obs
            .detections
            .iter()
            .filter_map(|d| u16::try_from(d.instance_id).ok().filter(|&i| i != 0))
            .collect();
        let mut pixels: HashMap<u16, Vec<usize>> = HashMap::new();
        let stride = self.params.pixel_stride.max(1);
        for v in (0..h).step_by(stride) {
            for u in (0..w).step_by(stride) {
                let id = obs.mask[v * w + u];
                if id != 0 && wanted.contains(&id) {
                    pixels.entry(id).or_default().push(v * w + u);
                }
            }
        }
        let mut seen_now: HashSet<u32> = HashSet::new();
        for det in obs.detections {
            let label = det.label.as_str();
            if label.is_empty() || !known(label) {
                out.unknown_label += 1;
                continue;
            }
            if det.instance_id == 0 {
                out.unmasked += 1;
                continue;
            }
            let Some(px) = u16::try_from(det.instance_id)
                .ok()
                .and_then(|i| pixels.get(&i))
            else {
                out.no_mask += 1;
                continue;
            };
            let mut points = Vec::with_capacity(px.len());
            for &i in px {
                let d = obs.depth[i];
                if !(d.is_finite() && d >= obs.min_range_m && d <= obs.max_range_m) {
                    out.invalid_depth += 1;
                    continue;
                }
                let (u, v) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                let d = d as f64;
                let p_cam =
                    Point3::new((u - c.cx_px) / c.fx_px * d, (v - c.cy_px) / c.fy_px * d, d);
                let p = t * p_cam;
                points.push([p.x as f32, p.y as f32, p.z as f32]);
            }
            let voxels = largest_component(&voxelize(&points, self.params.voxel_m));
            if voxels.len() < self.params.min_voxels {
                out.too_few_points += 1;
                continue;
            }
            let vm = self.params.voxel_m;
            let centres: Vec<[f32; 3]> = voxels
                .iter()
                .map(|v| [0, 1, 2].map(|k| (v[k] as f32 + 0.5) * vm))
                .collect();
            let Some(bbox) = Aabb::around(&centres, vm / 2.0) else {
                out.too_few_points += 1;
                continue;
            };
            let view_px = det.x1_px.saturating_sub(det.x0_px) * det.y1_px.saturating_sub(det.y0_px);
            let conf = if det.confidence.is_finite() {
                det.confidence.clamp(0.0, 1.0)
            } else {
                0.0
            };
            match self.best_match(label, &bbox) {
                Some(k) => {
                    let n = &mut self.nodes[k];
                    n.confidence =
                        (n.confidence * n.observations as f32 + conf) / (n.observations + 1) as f32;
                    n.observations += 1;
                    n.last_seen_ns = obs.stamp_ns;
                    n.missed = 0;
                    if view_px > n.best_view_px {
                        n.best_view_px = view_px;
                        n.best_view_seq = obs.seq;
                    }
                    merge_points(&mut n.points, &centres, vm, self.params.max_points);
                    n.bbox = Aabb::around(&n.points, vm / 2.0).unwrap_or(bbox);
                    seen_now.insert(n.id);
                    out.merged.push(n.id);
                    self.fuse(k, &mut seen_now, &mut out);
                }
                None => {
                    let id = self.next_id;
                    self.next_id += 1;
                    let mut pts = Vec::new();
                    merge_points(&mut pts, &centres, vm, self.params.max_points);
                    self.nodes.push(ObjectNode {
                        id,
                        category: label.to_owned(),
                        confidence: conf,
                        observations: 1,
                        points: pts,
                        bbox,
                        best_view_seq: obs.seq,
                        best_view_px: view_px,
                        first_seen_ns: obs.stamp_ns,
                        last_seen_ns: obs.stamp_ns,
                        missed: 0,
                    });
                    seen_now.insert(id);
                    out.created.push(id);
                }
            }
        }
        self.count_missed(obs, &seen_now);
        Ok(out)
    }

    /// Fuses into one the nodes of node `k`'s category that its grown box now overlaps as a new
    /// detection would have to merge. Two views that each saw part of an object (a cushion's
    /// two ends, 0.1 m apart) make two nodes when neither box overlaps the other enough; once
    /// views fill them in they overlap, but a detection merges into one node only, and every
    /// frame that sees the object without matching the other raises the other's `missed`:
    /// targets were dropped after confirmation (seven drops in one episode, and the robot left
    /// its target). The node with more observations keeps its id.
    fn fuse(&mut self, mut k: usize, seen: &mut HashSet<u32>, out: &mut ObserveOutcome) {
        let p = self.params;
        while let Some(j) = (0..self.nodes.len()).find(|&j| {
            let (a, b) = (&self.nodes[k], &self.nodes[j]);
            j != k && a.category == b.category && merge_score(&a.bbox, &b.bbox, &p).is_some()
        }) {
            let keep_j = (self.nodes[j].observations, u32::MAX - self.nodes[j].id)
                > (self.nodes[k].observations, u32::MAX - self.nodes[k].id);
            let (keep, gone) = if keep_j { (j, k) } else { (k, j) };
            let g = self.nodes.remove(gone);
            let keep = if gone < keep { keep - 1 } else { keep };
            let n = &mut self.nodes[keep];
            let total = n.observations + g.observations;
            n.confidence = (n.confidence * n.observations as f32
                + g.confidence * g.observations as f32)
                / total.max(1) as f32;
            n.observations = total;
            n.first_seen_ns = n.first_seen_ns.min(g.first_seen_ns);
            n.last_seen_ns = n.last_seen_ns.max(g.last_seen_ns);
            n.missed = 0;
            if g.best_view_px > n.best_view_px {
                n.best_view_px = g.best_view_px;
                n.best_view_seq = g.best_view_seq;
            }
            merge_points(&mut n.points, &g.points, p.voxel_m, p.max_points);
            n.bbox = Aabb::around(&n.points, p.voxel_m / 2.0).unwrap_or(n.bbox);
            seen.remove(&g.id);
            seen.insert(n.id);
            for id in out.merged.iter_mut().chain(out.created.iter_mut()) {
                if *id == g.id {
                    *id = n.id;
                }
            }
            out.fused.push((g.id, n.id));
            k = keep;
        }
    }

    /// The node of the same category whose box overlaps `bbox` most, if enough.
    fn best_match(&self, label: &str, bbox: &Aabb) -> Option<usize> {
        let p = &self.params;
        self.nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.category == label)
            .filter_map(|(k, n)| Some((k, merge_score(&n.bbox, bbox, p)?)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k)
    }

    /// Raises `missed` of nodes that the camera should have seen but did not detect: centre in
    /// range and in the image, and at least `min_visible_px` pixels of the image rectangle round
    /// the node's box with nothing in front of the box (see [`visible_px`]). A centre-pixel test
    /// alone counted a towel on the far side of a 0.1 m wall as missed (its centre lay within the
    /// tolerance behind the wall's face), and one whose few visible pixels a detector cannot
    /// report: the target was dropped and found again fourteen times in one episode.
    fn count_missed(&mut self, obs: &Observation<'_>, seen: &HashSet<u32>) {
        let inv = obs.pose_world_camera.inverse();
        let c = &obs.camera;
        let (w, h) = (c.width as usize, c.height as usize);
        let p = self.params;
        for n in self.nodes.iter_mut().filter(|n| !seen.contains(&n.id)) {
            let ctr = n.bbox.center();
            let q = inv * Point3::new(ctr[0] as f64, ctr[1] as f64, ctr[2] as f64);
            if !(q.z >= obs.min_range_m as f64 && q.z <= obs.max_range_m as f64) {
                continue;
            }
            let u = c.fx_px * q.x / q.z + c.cx_px;
            let v = c.fy_px * q.y / q.z + c.cy_px;
            if !(u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h) {
                continue;
            }
            let (shown, silhouette) = visible_px(&n.bbox, &inv, obs, p);
            if shown >= p.min_visible_px
                && shown as f32 >= p.min_unoccluded_share * silhouette as f32
            {
                n.missed += 1;
            }
        }
    }
}

/// How many pixels show box `b` or what lies behind it: among the pixels of the image rectangle
/// round its eight projected corners, those whose ray enters the box (its silhouette, not the
/// rectangle: a thin towel seen edge-on covers a sliver of it) with a depth no closer than where
/// the ray enters it by more than `occlusion_tolerance_m` (per pixel: a wall seen obliquely in
/// front of the box is closer than the box along every ray, though farther than its nearest
/// corner). Sampled every `pixel_stride` pixels, each sample counted as stride² pixels; 0 when
/// a corner lies behind the camera. No return hides the pixel. Returns (shown, silhouette): the
/// second counts every pixel whose ray enters the box, hidden or not.
fn visible_px(
    b: &Aabb,
    world_to_camera: &Isometry3<f64>,
    obs: &Observation<'_>,
    p: ObjectParams,
) -> (u32, u32) {
    let c = &obs.camera;
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for k in 0..8 {
        let pick = |axis: usize| {
            if k >> axis & 1 == 0 {
                b.min[axis]
            } else {
                b.max[axis]
            }
        };
        let q = world_to_camera * Point3::new(pick(0) as f64, pick(1) as f64, pick(2) as f64);
        if q.z <= 1e-3 {
            return (0, 0);
        }
        let (u, v) = (c.fx_px * q.x / q.z + c.cx_px, c.fy_px * q.y / q.z + c.cy_px);
        (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
    }
    let (w, h) = (c.width as usize, c.height as usize);
    let clip = |x: f64, n: usize| x.clamp(0.0, n as f64) as usize;
    let (u0, u1, v0, v1) = (
        clip(u0, w),
        clip(u1.ceil(), w),
        clip(v0, h),
        clip(v1.ceil(), h),
    );
    let origin = obs.pose_world_camera.translation.vector;
    let rot = obs.pose_world_camera.rotation;
    let stride = p.pixel_stride.max(1);
    let tol = p.occlusion_tolerance_m as f64;
    let (mut shown, mut silhouette) = (0u32, 0u32);
    for v in (v0..v1).step_by(stride) {
        for u in (u0..u1).step_by(stride) {
            let d = obs.depth[v * w + u];
            if !d.is_finite() {
                continue;
            }
            // The pixel's ray, scaled so that its camera z grows by 1 per unit: the ray
            // parameter where it enters the box is that point's depth.
            let ray = rot
                * nalgebra::Vector3::new(
                    (u as f64 + 0.5 - c.cx_px) / c.fx_px,
                    (v as f64 + 0.5 - c.cy_px) / c.fy_px,
                    1.0,
                );
            if let Some(enter) = ray_enters_box(origin.into(), ray, b) {
                silhouette += 1;
                if f64::from(d) >= enter - tol {
                    shown += 1;
                }
            }
        }
    }
    let px = (stride * stride) as u32;
    (shown.saturating_mul(px), silhouette.saturating_mul(px))
}

/// The ray parameter (≥ 0) where `origin + t·dir` enters box `b`, if it meets it (slab test).
fn ray_enters_box(origin: [f64; 3], dir: nalgebra::Vector3<f64>, b: &Aabb) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let (lo, hi) = (b.min[k] as f64, b.max[k] as f64);
        if dir[k].abs() < 1e-12 {
            if origin[k] < lo || origin[k] > hi {
                return None;
            }
            continue;
        }
        let (a, z) = ((lo - origin[k]) / dir[k], (hi - origin[k]) / dir[k]);
        t0 = t0.max(a.min(z));
        t1 = t1.min(a.max(z));
        if t0 > t1 {
            return None;
        }
    }
    Some(t0)
}

/// Whether boxes `a` and `b` overlap enough to be one object — 3D IoU at least `merge_iou` or
/// the intersection covering `merge_containment` of the smaller — and then how much (IoU plus
/// containment, to rank candidates).
fn merge_score(a: &Aabb, b: &Aabb, p: &ObjectParams) -> Option<f32> {
    let smaller = a.volume().min(b.volume());
    let contain = if smaller > 0.0 {
        a.intersection(b) / smaller
    } else {
        0.0
    };
    let iou = a.iou(b);
    (iou >= p.merge_iou || contain >= p.merge_containment).then_some(iou + contain)
}

/// The set of voxels containing `points`.
fn voxelize(points: &[[f32; 3]], voxel_m: f32) -> HashSet<[i32; 3]> {
    points
        .iter()
        .map(|p| p.map(|x| (x / voxel_m).floor() as i32))
        .collect()
}

/// The largest 26-connected component of `voxels` (ties: the one found first in sorted order).
fn largest_component(voxels: &HashSet<[i32; 3]>) -> Vec<[i32; 3]> {
    let mut order: Vec<[i32; 3]> = voxels.iter().copied().collect();
    order.sort_unstable();
    let mut seen: HashSet<[i32; 3]> = HashSet::with_capacity(voxels.len());
    let mut best: Vec<[i32; 3]> = Vec::new();
    let mut queue = VecDeque::new();
    for start in order {
        if !seen.insert(start) {
            continue;
        }
        let mut comp = vec![start];
        queue.push_back(start);
        while let Some(v) = queue.pop_front() {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let n = [v[0] + dx, v[1] + dy, v[2] + dz];
                        if voxels.contains(&n) && seen.insert(n) {
                            comp.push(n);
                            queue.push_back(n);
                        }
                    }
                }
            }
        }
        if comp.len() > best.len() {
            best = comp;
        }
    }
    best
}

/// Adds `new` voxel centres to `points` without duplicates, thinning to at most `cap`.
fn merge_points(points: &mut Vec<[f32; 3]>, new: &[[f32; 3]], voxel_m: f32, cap: usize) {
    let key = |p: &[f32; 3]| p.map(|x| (x / voxel_m).floor() as i32);
    let have: HashSet<[i32; 3]> = points.iter().map(key).collect();
    points.extend(new.iter().filter(|p| !have.contains(&key(p))));
    if points.len() > cap && cap > 0 {
        // Keep an evenly spread subset: deterministic and cheap.
        let step = points.len() as f64 / cap as f64;
        *points = (0..cap)
            .map(|i| points[(i as f64 * step) as usize])
            .collect();
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ipc_types::Name;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    pub(crate) const W: usize = 160;
    pub(crate) const H: usize = 120;

    pub(crate) fn camera() -> CameraIntrinsics {
        CameraIntrinsics {
            width: W as u32,
            height: H as u32,
            fx_px: 100.0,
            fy_px: 100.0,
            cx_px: W as f64 / 2.0,
            cy_px: H as f64 / 2.0,
        }
    }

    /// Camera at (x, y, 0.88) looking along +x of the world (optical z = world x, optical x =
    /// world −y, optical y = world −z).
    pub(crate) fn looking_along_x(x: f64, y: f64) -> Isometry3<f64> {
        let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        let rot = UnitQuaternion::from_matrix(&r);
        Isometry3::from_parts(Translation3::new(x, y, 0.88), rot)
    }

    /// A box object (world, axis-aligned) rendered into a depth + mask pair as a flat front face
    /// at its minimum x. Returns (depth, mask, bbox px).
    pub(crate) struct Scene {
        pub objects: Vec<([f64; 3], [f64; 3], u16)>, // min, max, instance id
    }

    impl Scene {
        pub(crate) fn render(&self, pose: &Isometry3<f64>) -> (Vec<f32>, Vec<u16>) {
            let c = camera();
            let mut depth = vec![f32::NAN; W * H];
            let mut mask = vec![0u16; W * H];
            for v in 0..H {
                for u in 0..W {
                    let dir_cam = Vector3::new(
                        (u as f64 + 0.5 - c.cx_px) / c.fx_px,
                        (v as f64 + 0.5 - c.cy_px) / c.fy_px,
                        1.0,
                    );
                    let dir = pose.rotation * dir_cam;
                    let o = pose.translation.vector;
                    let mut best = f64::INFINITY;
                    for (min, max, id) in &self.objects {
                        // Front face x = min[0] (camera looks along +x from smaller x).
                        if dir.x <= 1e-9 {
                            continue;
                        }
                        let s = (min[0] - o.x) / dir.x;
                        if s <= 0.0 {
                            continue;
                        }
                        let p = o + dir * s;
                        if p.y >= min[1]
                            && p.y <= max[1]
                            && p.z >= min[2]
                            && p.z <= max[2]
                            && s < best
                        {
                            best = s;
                            depth[v * W + u] = s as f32; // optical z = 1 along dir_cam
                            mask[v * W + u] = *id;
                        }
                    }
                }
            }
            (depth, mask)
        }
    }

    pub(crate) fn detections(mask: &[u16], labels: &[(u16, &str)]) -> Vec<Detection> {
        labels
            .iter()
            .filter_map(|&(id, label)| {
                let px: Vec<usize> = (0..mask.len()).filter(|&i| mask[i] == id).collect();
                if px.is_empty() {
                    return None;
                }
                let (us, vs): (Vec<u32>, Vec<u32>) =
                    px.iter().map(|&i| ((i % W) as u32, (i / W) as u32)).unzip();
                Some(Detection {
                    label: Name::new(label),
                    instance_id: id as u32,
                    confidence: 0.8,
                    x0_px: *us.iter().min().unwrap(),
                    y0_px: *vs.iter().min().unwrap(),
                    x1_px: us.iter().max().unwrap() + 1,
                    y1_px: vs.iter().max().unwrap() + 1,
                    mask_pixels: px.len() as u32,
                    _reserved: 0,
                })
            })
            .collect()
    }

    fn observe(
        map: &mut ObjectMap,
        scene: &Scene,
        pose: Isometry3<f64>,
        labels: &[(u16, &str)],
        seq: u64,
    ) -> ObserveOutcome {
        let (depth, mask) = scene.render(&pose);
        let dets = detections(&mask, labels);
        let obs = Observation {
            seq,
            stamp_ns: seq * 100_000_000,
            camera: camera(),
            pose_world_camera: pose,
            depth: &depth,
            min_range_m: 0.5,
            max_range_m: 5.0,
            mask: &mask,
            detections: &dets,
        };
        map.observe(&obs, |l| l != "unicorn").unwrap()
    }

    fn two_chairs() -> Scene {
        Scene {
            objects: vec![
                ([3.0, -0.75, 0.0], [3.5, -0.25, 0.9], 1),
                ([3.0, 0.25, 0.0], [3.5, 0.75, 0.9], 2),
            ],
        }
    }

    #[test]
    fn two_chairs_one_metre_apart_stay_two_nodes_across_views_and_revisits() {
        let mut map = ObjectMap::new(ObjectParams::default());
        let scene = two_chairs();
        let labels = [(1, "chair"), (2, "chair")];
        let poses = [
            looking_along_x(0.0, 0.0),
            looking_along_x(0.5, 0.3),
            looking_along_x(1.0, -0.3),
            looking_along_x(0.0, 0.0), // revisit
        ];
        for (k, p) in poses.iter().enumerate() {
            observe(&mut map, &scene, *p, &labels, k as u64 + 1);
        }
        assert_eq!(map.nodes().len(), 2, "{:#?}", map.nodes());
        for n in map.nodes() {
            assert_eq!(n.category, "chair");
            assert_eq!(n.observations, 4);
            let c = n.bbox.center();
            assert!((c[1].abs() - 0.5).abs() < 0.1, "centre {c:?}");
        }
        let ys: Vec<f32> = map.nodes().iter().map(|n| n.bbox.center()[1]).collect();
        assert!((ys[0] - ys[1]).abs() > 0.8, "{ys:?}");
    }

    #[test]
    fn two_nodes_of_one_object_fuse_once_a_view_joins_them() {
        // Two earlier views each boxed one end of a chair (boxes that only touch);
        // a view of its whole front from 1.5 m merges into the first, whose box then covers two thirds of
        // the second: one node, with both nodes' observations, under the better-seen id.
        let grid = |min: [f32; 3], max: [f32; 3]| -> Vec<[f32; 3]> {
            let steps = |a: f32, b: f32| (0..=4).map(move |i| a + (b - a) * i as f32 / 4.0);
            let mut pts = Vec::new();
            for x in steps(min[0], max[0]) {
                for y in steps(min[1], max[1]) {
                    for z in steps(min[2], max[2]) {
                        pts.push([x, y, z]);
                    }
                }
            }
            pts
        };
        let node = |id: u32, observations: u32, min: [f32; 3], max: [f32; 3]| {
            let points = grid(min, max);
            ObjectNode {
                id,
                category: "chair".into(),
                confidence: 0.8,
                observations,
                bbox: Aabb::around(&points, 0.025).unwrap(),
                points,
                best_view_seq: id as u64,
                best_view_px: 100,
                first_seen_ns: id as u64,
                last_seen_ns: id as u64,
                missed: 0,
            }
        };
        let mut map = ObjectMap::new(ObjectParams::default());
        map.import(
            vec![
                node(4, 2, [3.0, -0.5, 0.3], [3.3, 0.1, 0.8]),
                node(7, 5, [3.1, 0.15, 0.3], [3.4, 0.5, 0.8]),
            ],
            8,
        );
        let scene = Scene {
            objects: vec![([3.0, -0.5, 0.3], [3.6, 0.5, 0.8], 1)],
        };
        let out = observe(
            &mut map,
            &scene,
            looking_along_x(1.5, 0.0),
            &[(1, "chair")],
            9,
        );
        assert_eq!(map.nodes().len(), 1, "{:#?}", map.nodes());
        let n = &map.nodes()[0];
        assert_eq!((n.id, n.observations, n.missed), (7, 8, 0));
        assert_eq!(out.fused, vec![(4, 7)]);
        assert_eq!(out.merged, vec![7]);
        assert!(
            n.bbox.min[1] < -0.45 && n.bbox.max[1] > 0.45,
            "{:?}",
            n.bbox
        );
        // Another category is never fused.
        let mut map = ObjectMap::new(ObjectParams::default());
        let mut sofa = node(7, 5, [3.1, 0.15, 0.3], [3.4, 0.5, 0.8]);
        sofa.category = "sofa".into();
        map.import(vec![node(4, 2, [3.0, -0.5, 0.3], [3.3, 0.1, 0.8]), sofa], 8);
        let out = observe(
            &mut map,
            &scene,
            looking_along_x(1.5, 0.0),
            &[(1, "chair")],
            9,
        );
        assert_eq!((map.nodes().len(), out.fused.len()), (2, 0));
    }

    #[test]
    fn a_faint_node_inside_a_strong_one_of_another_label_is_contested() {
        let node =
            |id: u32, category: &str, observations: u32, min: [f32; 3], max: [f32; 3]| ObjectNode {
                id,
                category: category.into(),
                confidence: 0.8,
                observations,
                points: Vec::new(),
                bbox: Aabb { min, max },
                best_view_seq: 0,
                best_view_px: 0,
                first_seen_ns: 0,
                last_seen_ns: 0,
                missed: 0,
            };
        let mut map = ObjectMap::new(ObjectParams::default());
        map.nodes = vec![
            node(1, "picture", 20, [0.0, 0.0, 1.0], [0.6, 0.1, 1.5]),
            node(2, "tv", 2, [0.1, 0.0, 1.1], [0.5, 0.1, 1.4]),
            // Seen as often as the picture: no verdict either way.
            node(3, "monitor", 18, [0.05, 0.0, 1.0], [0.6, 0.1, 1.5]),
            // Elsewhere.
            node(4, "tv", 2, [3.0, 3.0, 1.0], [3.5, 3.1, 1.4]),
        ];
        assert_eq!(map.contested(), vec![false, true, false, false]);
        // Three times as often but not four more: a close call stays uncontested.
        map.nodes[0].observations = 5;
        map.nodes[2].observations = 1;
        map.nodes[1].observations = 1;
        assert_eq!(map.contested(), vec![false, true, true, false]);
        map.nodes[0].observations = 4;
        map.nodes[2].observations = 2;
        assert_eq!(map.contested(), vec![false, false, false, false]);
    }

    #[test]
    fn the_same_box_seen_under_another_label_is_a_separate_node() {
        let mut map = ObjectMap::new(ObjectParams::default());
        let scene = two_chairs();
        observe(
            &mut map,
            &scene,
            looking_along_x(0.0, 0.0),
            &[(1, "chair")],
            1,
        );
        observe(
            &mut map,
            &scene,
            looking_along_x(0.0, 0.0),
            &[(1, "table")],
            2,
        );
        assert_eq!(map.nodes().len(), 2);
    }

    #[test]
    fn best_view_is_the_frame_with_the_largest_box_and_missed_counts_undetected_visible_frames() {
        let mut map = ObjectMap::new(ObjectParams::default());
        let scene = two_chairs();
        observe(
            &mut map,
            &scene,
            looking_along_x(-1.0, 0.0),
            &[(1, "chair")],
            1,
        );
        observe(
            &mut map,
            &scene,
            looking_along_x(1.0, 0.0),
            &[(1, "chair")],
            2,
        );
        let n = &map.nodes()[0];
        assert_eq!(n.best_view_seq, 2, "closer view has the larger box");
        // Two frames in view but not detected.
        observe(&mut map, &scene, looking_along_x(0.5, 0.0), &[], 3);
        observe(&mut map, &scene, looking_along_x(0.5, 0.0), &[], 4);
        assert_eq!(map.nodes()[0].missed, 2);
        // Looking away (camera behind the object): not counted.
        observe(&mut map, &scene, looking_along_x(4.0, 0.0), &[], 5);
        assert_eq!(map.nodes()[0].missed, 2);
        observe(
            &mut map,
            &scene,
            looking_along_x(0.5, 0.0),
            &[(1, "chair")],
            6,
        );
        assert_eq!(map.nodes()[0].missed, 0, "a detection resets it");
    }

    /// Object parameters for the test camera: its focal length is a quarter of the robot
    /// camera's, so it sees a sixteenth the pixels.
    fn small_camera_params() -> ObjectParams {
        ObjectParams {
            min_visible_px: 100,
            ..ObjectParams::default()
        }
    }

    #[test]
    fn an_occluded_object_is_not_counted_as_missed() {
        let mut map = ObjectMap::new(small_camera_params());
        let chair = Scene {
            objects: vec![([3.0, -0.25, 0.0], [3.5, 0.25, 0.9], 1)],
        };
        observe(
            &mut map,
            &chair,
            looking_along_x(0.0, 0.0),
            &[(1, "chair")],
            1,
        );
        // A wall well in front, then a 0.1 m wall right against the chair's face, seen from its
        // other side: the chair's centre lies 0.35 m behind that wall's face, within half its
        // size plus 0.3 m, and a test of the centre pixel alone counted it as missed.
        for (seq, x) in [(2, 1.5), (3, 2.9)] {
            let wall = Scene {
                objects: vec![([x, -2.0, -1.0], [x + 0.1, 2.0, 3.0], 9)],
            };
            observe(&mut map, &wall, looking_along_x(0.0, 0.0), &[], seq);
            assert_eq!(map.nodes()[0].missed, 0, "wall at {x}");
        }
        // In plain view and not detected: missed.
        observe(&mut map, &chair, looking_along_x(0.0, 0.0), &[], 4);
        assert_eq!(map.nodes()[0].missed, 1);
    }

    #[test]
    fn an_object_mostly_hidden_by_a_wall_edge_is_not_counted_as_missed() {
        // The chair 3–3.5 m ahead; its node box (from the depth of its front face) spans y from
        // -0.2 to 0.05 m. A wall at 1.5 m whose edge (y = -0.0125 m) hides about 70 % of that
        // width: the sliver in view is more than `min_visible_px` (lowered to 8 for this small
        // camera), so only the share of the silhouette tells that the chair is occluded.
        let chair = Scene {
            objects: vec![([3.0, -0.25, 0.0], [3.5, 0.25, 0.9], 1)],
        };
        let wall_edge = Scene {
            objects: vec![([1.5, -2.0, -1.0], [1.6, -0.0125, 3.0], 9)],
        };
        let missed_with = |share: f32| {
            let mut map = ObjectMap::new(ObjectParams {
                min_unoccluded_share: share,
                min_visible_px: 8,
                ..small_camera_params()
            });
            let pose = looking_along_x(0.0, 0.0);
            observe(&mut map, &chair, pose, &[(1, "chair")], 1);
            let both = Scene {
                objects: [chair.objects.clone(), wall_edge.objects.clone()].concat(),
            };
            observe(&mut map, &both, pose, &[], 2);
            map.nodes()[0].missed
        };
        assert_eq!(missed_with(0.5), 0, "mostly hidden");
        assert_eq!(missed_with(0.0), 1, "the sliver alone would count");
    }

    #[test]
    fn an_object_too_small_to_detect_is_not_counted_as_missed() {
        // A 0.15 m box seen from 1 m, then from 4 m: about 25 px, which no detector reports.
        let mut map = ObjectMap::new(small_camera_params());
        let cup = Scene {
            objects: vec![([4.0, -0.075, 0.8], [4.15, 0.075, 0.95], 1)],
        };
        observe(&mut map, &cup, looking_along_x(3.0, 0.0), &[(1, "cup")], 1);
        assert_eq!(map.nodes().len(), 1);
        observe(&mut map, &cup, looking_along_x(0.0, 0.0), &[], 2);
        assert_eq!(map.nodes()[0].missed, 0);
        observe(&mut map, &cup, looking_along_x(3.0, 0.0), &[], 3);
        assert_eq!(map.nodes()[0].missed, 1, "from 1 m it would be seen");
    }

    #[test]
    fn bad_frames_and_detections_are_refused_and_counted() {
        let mut map = ObjectMap::new(ObjectParams::default());
        let scene = two_chairs();
        let pose = looking_along_x(0.0, 0.0);
        let (mut depth, mask) = scene.render(&pose);
        let dets = detections(&mask, &[(1, "unicorn"), (2, "chair")]);
        let short = depth[..10].to_vec();
        let mut obs = Observation {
            seq: 1,
            stamp_ns: 1,
            camera: camera(),
            pose_world_camera: pose,
            depth: &short,
            min_range_m: 0.5,
            max_range_m: 5.0,
            mask: &mask,
            detections: &dets,
        };
        assert!(matches!(
            map.observe(&obs, |l| l != "unicorn"),
            Err(ObservationError::SizeMismatch { .. })
        ));
        // NaN depth on every pixel of instance 2: no points, dropped; the unknown label counted.
        for (d, m) in depth.iter_mut().zip(&mask) {
            if *m == 2 {
                *d = f32::NAN;
            }
        }
        obs.depth = &depth;
        let out = map.observe(&obs, |l| l != "unicorn").unwrap();
        assert_eq!(out.unknown_label, 1);
        assert_eq!(out.too_few_points, 1);
        assert!(out.invalid_depth > 0);
        assert_eq!((out.no_mask, out.unmasked), (0, 0));
        assert!(map.nodes().is_empty());
        // A box with no instance (id 0) is skipped as unmasked; an id the mask does not hold is
        // an input fault.
        let mut boxes = dets.clone();
        boxes[1].instance_id = 0;
        boxes.push(Detection {
            instance_id: 9,
            ..dets[1]
        });
        obs.detections = &boxes;
        let out = map.observe(&obs, |l| l != "unicorn").unwrap();
        assert_eq!((out.unmasked, out.no_mask, out.unknown_label), (1, 1, 1));
        assert!(map.nodes().is_empty());
        let mut bad_cam = obs;
        bad_cam.camera.fx_px = f64::NAN;
        assert_eq!(
            map.observe(&bad_cam, |_| true),
            Err(ObservationError::BadIntrinsics)
        );
    }

    #[test]
    fn point_sets_stay_bounded() {
        let mut pts = Vec::new();
        let new: Vec<[f32; 3]> = (0..5000).map(|i| [i as f32 * 0.05, 0.0, 0.0]).collect();
        merge_points(&mut pts, &new, 0.05, 1000);
        assert_eq!(pts.len(), 1000);
    }
}
