//! Walls found in 3D from the depth point cloud (STRIVE app. A.2): walls are tall, furniture is not.
//!
//! Every depth frame is back-projected into the world; each point above the floor lands in a
//! column of the map grid, which keeps the vertical distribution of its points (a bit per height
//! bin), how high the camera's view reached over it, and the moments of its points. A column is
//! - **low** (furniture, clutter) when its points stay below `low_top_m` although the camera saw
//!   the column higher up: had something taller stood there, the pixels above would have hit it;
//! - **wall** when its points rise in one unbroken run from near the floor to `tall_m` and more,
//!   and the points of the tall columns around it lie on a vertical plane: the plane is fitted
//!   with faer (the eigenvector of the smallest eigenvalue of the points' 3 × 3 covariance is the
//!   normal; least squares in the orthogonal sense). Tall but thin things (floor lamps, plants,
//!   coat stands) and wall corners fail the plane test and stay undecided.
//! - undecided otherwise (never seen, or seen only from too close to judge its height).
//!
//! Room segmentation then treats low obstacles as free space, whole furniture blobs included, and
//! never frees a blob holding a wall cell ([`crate::roomseg::segment_cells_with_walls`]);
//! undecided cells follow the 2D rules. Points
//! above `max_z_m` are ignored: ceilings (and the tops of walls) would otherwise turn every column
//! into a tall one, so a ceiling lower than `max_z_m` is not supported.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use faer::{Mat, Side};
use nalgebra::{Isometry3, Point3, Vector3};

/// Tuning of 3D wall finding (the `[rooms.walls]` table).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallParams {
    /// Off switch: without it rooms come from the 2D occupancy layer only.
    pub enabled: bool,
    /// Every n-th pixel of every n-th row is back-projected.
    pub decimate_px: usize,
    /// Grid cell size (m); the map's resolution.
    pub cell_m: f64,
    /// Points below this height are floor (m).
    pub floor_m: f64,
    /// Points above this height are ignored (ceiling; m).
    pub max_z_m: f64,
    /// Height of one bin of a column's vertical distribution (m).
    pub bin_m: f64,
    /// A wall reaches down to this height at least ... (m)
    pub low_m: f64,
    /// ... and up to this one, above all furniture but a shower cabin (m).
    pub tall_m: f64,
    /// An obstacle whose points stay below this height, seen higher up, is low (m).
    pub low_top_m: f64,
    /// Points a column needs before it is judged.
    pub min_points: u32,
    /// Tall columns within this radius fit the plane of a wall cell (m).
    pub plane_radius_m: f64,
    /// The plane is vertical when its normal's height component is at most this.
    pub max_normal_z: f64,
    /// The points are planar when the smallest eigenvalue is at most this fraction of the middle
    /// one.
    pub max_flatness: f64,
    /// A wall spreads along its plane horizontally by at least this standard deviation (m).
    pub min_spread_m: f64,
    /// Columns kept at most (memory bound); later columns are not added.
    pub max_columns: usize,
}

impl Default for WallParams {
    fn default() -> Self {
        Self {
            enabled: true,
            decimate_px: 4,
            cell_m: 0.05,
            floor_m: 0.08,
            // Below the 2.4–2.6 m ceilings of homes and offices, above the 1.8 m of tall furniture.
            max_z_m: 2.2,
            bin_m: 0.1,
            low_m: 0.4,
            // Above shelves and refrigerators (≤ 1.8 m): a tall piece of furniture standing free
            // is no wall, and one against a wall is part of the wall's blob in 2D already.
            tall_m: 1.9,
            // Above beds, tables, sofas and pianos (≤ 1.2 m). What lies between the two follows
            // the 2D rules.
            low_top_m: 1.3,
            min_points: 4,
            plane_radius_m: 0.25,
            max_normal_z: 0.2,
            max_flatness: 0.1,
            min_spread_m: 0.08,
            max_columns: 400_000,
        }
    }
}

/// A hasher for column keys: the two cell coordinates mixed by one multiplication (Fibonacci
/// hashing). SipHash, the standard library's default, resists hostile keys this map never sees
/// and costs most of the wall judgement's time (≈ 120 lookups per plane fit).
#[derive(Debug, Clone, Copy, Default)]
pub struct ColumnHasher(u64);

impl Hasher for ColumnHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }

    fn write_i32(&mut self, v: i32) {
        self.0 = (self.0.rotate_left(32) ^ v as u32 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// A map keyed by grid column.
pub type ColumnMap<V> = HashMap<(i32, i32), V, BuildHasherDefault<ColumnHasher>>;

/// What the point cloud says about one grid column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evidence {
    /// Not seen, or not enough to judge.
    Unknown,
    /// Something below `tall_m`, seen over: furniture, no wall.
    Low,
    /// Part of a tall vertical plane.
    Wall,
}

/// The evidence of every judged column, looked up by world position.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WallEvidence {
    pub cell_m: f64,
    pub cells: ColumnMap<Evidence>,
}

impl WallEvidence {
    /// The evidence at world point (x, y).
    pub fn at(&self, x_m: f64, y_m: f64) -> Evidence {
        if self.cells.is_empty() {
            return Evidence::Unknown;
        }
        let key = (
            (x_m / self.cell_m).floor() as i32,
            (y_m / self.cell_m).floor() as i32,
        );
        self.cells.get(&key).copied().unwrap_or(Evidence::Unknown)
    }
}

/// The pinhole intrinsics of a depth image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl From<&ipc_types::CameraIntrinsics> for Pinhole {
    fn from(c: &ipc_types::CameraIntrinsics) -> Self {
        Self {
            width: c.width as usize,
            height: c.height as usize,
            fx: c.fx_px,
            fy: c.fy_px,
            cx: c.cx_px,
            cy: c.cy_px,
        }
    }
}

impl From<&seeker_sim::render::camera::CameraModel> for Pinhole {
    fn from(c: &seeker_sim::render::camera::CameraModel) -> Self {
        Self {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
        }
    }
}

/// One grid column.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Column {
    /// Bit b: a point between b·bin_m and (b + 1)·bin_m.
    bins: u32,
    /// Highest the camera's view reached over the column when one of its points was seen (m).
    seen_to_m: f32,
    /// Points, and their moments about the column's centre: Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz,
    /// Σzz.
    n: u32,
    m: [f64; 9],
    /// Points when the plane test last ran (0: never), and its verdict: the test (a faer
    /// eigendecomposition, ≈ 3 µs) runs again only once the column holds a quarter more points.
    fit_n: u32,
    fit_wall: bool,
}

/// One column as a checkpoint keeps it (plane verdicts are recomputed).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedColumn {
    pub key: (i32, i32),
    pub bins: u32,
    pub seen_to_m: f32,
    pub n: u32,
    pub m: [f64; 9],
}

/// Counts of one [`WallLayer::observe`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ObserveCounts {
    /// Points that landed in a column.
    pub points: usize,
    /// Pixels that were not finite or outside the depth range.
    pub invalid: usize,
    /// Points dropped because the column bound was reached.
    pub dropped: usize,
}

/// The per-column vertical distribution of the point cloud.
#[derive(Debug, Clone, Default)]
pub struct WallLayer {
    params: WallParams,
    columns: ColumnMap<Column>,
}

impl WallLayer {
    pub fn new(params: WallParams) -> Self {
        Self {
            params,
            columns: ColumnMap::default(),
        }
    }

    /// Columns holding points.
    pub fn len(&self) -> usize {
        self.columns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.columns.is_empty()
    }

    pub fn clear(&mut self) {
        self.columns.clear();
    }

    /// The columns, for a checkpoint (sorted, so that equal layers write equal files).
    pub fn export(&self) -> Vec<SavedColumn> {
        let mut out: Vec<SavedColumn> = self
            .columns
            .iter()
            .map(|(&key, c)| SavedColumn {
                key,
                bins: c.bins,
                seen_to_m: c.seen_to_m,
                n: c.n,
                m: c.m,
            })
            .collect();
        out.sort_by_key(|c| c.key);
        out
    }

    /// Replaces the columns with a checkpoint's, up to the column bound.
    pub fn import(&mut self, saved: Vec<SavedColumn>) {
        self.columns.clear();
        for s in saved.into_iter().take(self.params.max_columns) {
            self.columns.insert(
                s.key,
                Column {
                    bins: s.bins,
                    seen_to_m: s.seen_to_m,
                    n: s.n,
                    m: s.m,
                    ..Column::default()
                },
            );
        }
    }

    /// The column of world point (x, y).
    pub fn key(&self, x_m: f64, y_m: f64) -> (i32, i32) {
        let c = self.params.cell_m;
        ((x_m / c).floor() as i32, (y_m / c).floor() as i32)
    }

    /// Adds a depth image (optical frame: z forward, x right, y down) taken at `pose`
    /// (world ← camera, z up in the world). Depths outside `[min_m, max_m]` or not finite are
    /// skipped.
    pub fn observe(
        &mut self,
        depth: &[f32],
        k: &Pinhole,
        pose: &Isometry3<f64>,
        (min_m, max_m): (f32, f32),
    ) -> ObserveCounts {
        let p = &self.params;
        let mut out = ObserveCounts::default();
        if depth.len() != k.width * k.height || k.fx <= 0.0 || k.fy <= 0.0 {
            out.invalid = depth.len();
            return out;
        }
        let step = p.decimate_px.max(1);
        let cam = pose.translation.vector;
        let nbins = ((p.max_z_m / p.bin_m).ceil() as u32).clamp(1, 32);
        let cell = p.cell_m;
        for u in (step / 2..k.width).step_by(step) {
            let xn = (u as f64 + 0.5 - k.cx) / k.fx;
            // The column's top ray rises by `slope` per metre of horizontal distance: the camera
            // saw every column it hit at a horizontal distance d up to cam_z + d·slope.
            let top = pose.rotation * Vector3::new(xn, (0.5 - k.cy) / k.fy, 1.0);
            let slope = top.z / top.x.hypot(top.y).max(1e-9);
            for v in (step / 2..k.height).step_by(step) {
                let d = depth[v * k.width + u];
                if !(d.is_finite() && d >= min_m && d <= max_m) {
                    out.invalid += 1;
                    continue;
                }
                let d = d as f64;
                let yn = (v as f64 + 0.5 - k.cy) / k.fy;
                let w = pose * Point3::new(xn * d, yn * d, d);
                if !(w.z >= p.floor_m && w.z < p.max_z_m) {
                    continue;
                }
                let key = ((w.x / cell).floor() as i32, (w.y / cell).floor() as i32);
                let full = self.columns.len() >= p.max_columns;
                let col = match self.columns.get_mut(&key) {
                    Some(c) => c,
                    None if full => {
                        out.dropped += 1;
                        continue;
                    }
                    None => self.columns.entry(key).or_default(),
                };
                let seen = cam.z + (w.x - cam.x).hypot(w.y - cam.y) * slope;
                col.seen_to_m = col.seen_to_m.max(seen as f32);
                let b = ((w.z / p.bin_m) as u32).min(nbins - 1);
                col.bins |= 1 << b;
                let (x, y, z) = (
                    w.x - (key.0 as f64 + 0.5) * cell,
                    w.y - (key.1 as f64 + 0.5) * cell,
                    w.z,
                );
                col.n += 1;
                for (s, v) in
                    col.m
                        .iter_mut()
                        .zip([x, y, z, x * x, x * y, x * z, y * y, y * z, z * z])
                {
                    *s += v;
                }
                out.points += 1;
            }
        }
        out
    }

    /// Whether bins rise unbroken from below `low_m` to `tall_m` or more.
    fn is_tall(&self, bins: u32) -> bool {
        let p = &self.params;
        if bins == 0 {
            return false;
        }
        let lowest = bins.trailing_zeros();
        let run = (bins >> lowest).trailing_ones();
        lowest as f64 * p.bin_m <= p.low_m && (lowest + run) as f64 * p.bin_m >= p.tall_m
    }

    /// The bins of a column and its 8 neighbours together. A wall face that lies on a cell
    /// boundary scatters its points over two columns (rounding), and a column beside a wall may
    /// hold only its lower part: judged alone, half a wall would look low.
    fn merged_bins(&self) -> ColumnMap<u32> {
        let mut out = ColumnMap::with_capacity_and_hasher(self.columns.len(), Default::default());
        for &(x, y) in self.columns.keys() {
            let mut b = 0;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    b |= self.columns.get(&(x + dx, y + dy)).map_or(0, |n| n.bins);
                }
            }
            out.insert((x, y), b);
        }
        out
    }

    /// The evidence for every column with points. Plane verdicts are kept per column and
    /// renewed when its points grew by a quarter, so a judgement costs ≈ one plane fit per new
    /// tall column, not one per tall column.
    pub fn evidence(&mut self) -> WallEvidence {
        let p = self.params.clone();
        let r = (p.plane_radius_m / p.cell_m).round().max(1.0) as i32;
        let merged = self.merged_bins();
        let tall: ColumnMap<bool> = merged.iter().map(|(&k, &b)| (k, self.is_tall(b))).collect();
        let stale: Vec<(i32, i32)> = self
            .columns
            .iter()
            .filter(|&(k, c)| {
                tall[k]
                    && c.n >= p.min_points
                    && (c.fit_n == 0 || 4 * c.n as u64 >= 5 * c.fit_n as u64)
            })
            .map(|(&k, _)| k)
            .collect();
        let verdicts: Vec<bool> = stale
            .iter()
            .map(|&k| self.vertical_plane(k, r, &tall))
            .collect();
        for (k, v) in stale.into_iter().zip(verdicts) {
            if let Some(c) = self.columns.get_mut(&k) {
                c.fit_n = c.n;
                c.fit_wall = v;
            }
        }
        let mut out = ColumnMap::with_capacity_and_hasher(self.columns.len(), Default::default());
        for (&key, c) in &self.columns {
            let bins = merged[&key];
            let e = if c.n < p.min_points {
                Evidence::Unknown
            } else if tall[&key] {
                if c.fit_wall {
                    Evidence::Wall
                } else {
                    Evidence::Unknown
                }
            } else {
                let top = (32 - bins.leading_zeros()) as f64 * p.bin_m;
                if top < p.low_top_m && c.seen_to_m as f64 >= p.low_top_m + p.bin_m {
                    Evidence::Low
                } else {
                    Evidence::Unknown
                }
            };
            if e != Evidence::Unknown {
                out.insert(key, e);
            }
        }
        WallEvidence {
            cell_m: p.cell_m,
            cells: out,
        }
    }

    /// Whether the points of the tall columns within `r` cells of `key` lie on a vertical plane
    /// that spreads horizontally.
    fn vertical_plane(&self, key: (i32, i32), r: i32, tall: &ColumnMap<bool>) -> bool {
        let p = &self.params;
        // Moments about the centre column's centre.
        let (mut n, mut m) = (0.0f64, [0.0f64; 9]);
        for dr in -r..=r {
            for dc in -r..=r {
                if dc * dc + dr * dr > r * r {
                    continue;
                }
                let nk = (key.0 + dc, key.1 + dr);
                let Some(c) = self.columns.get(&nk) else {
                    continue;
                };
                if !tall.get(&nk).copied().unwrap_or(false) {
                    continue;
                }
                let (ox, oy) = (dc as f64 * p.cell_m, dr as f64 * p.cell_m);
                let k = c.n as f64;
                let [sx, sy, sz, sxx, sxy, sxz, syy, syz, szz] = c.m;
                // Shift the moments by (ox, oy, 0).
                let add = [
                    sx + k * ox,
                    sy + k * oy,
                    sz,
                    sxx + 2.0 * ox * sx + k * ox * ox,
                    sxy + oy * sx + ox * sy + k * ox * oy,
                    sxz + ox * sz,
                    syy + 2.0 * oy * sy + k * oy * oy,
                    syz + oy * sz,
                    szz,
                ];
                n += k;
                for (s, a) in m.iter_mut().zip(add) {
                    *s += a;
                }
            }
        }
        if n < 3.0 * p.min_points as f64 {
            return false;
        }
        let mean = [m[0] / n, m[1] / n, m[2] / n];
        let cov = [
            [
                m[3] / n - mean[0] * mean[0],
                m[4] / n - mean[0] * mean[1],
                m[5] / n - mean[0] * mean[2],
            ],
            [
                0.0,
                m[6] / n - mean[1] * mean[1],
                m[7] / n - mean[1] * mean[2],
            ],
            [0.0, 0.0, m[8] / n - mean[2] * mean[2]],
        ];
        let Some(fit) = fit_plane(&cov) else {
            return false;
        };
        fit.normal[2].abs() <= p.max_normal_z
            && fit.eigenvalues[0] <= p.max_flatness * fit.eigenvalues[1]
            && fit.horizontal_var >= p.min_spread_m * p.min_spread_m
    }
}

/// A plane fitted to points by orthogonal least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// Unit normal.
    pub normal: [f64; 3],
    /// Eigenvalues of the covariance, ascending: the variance off the plane first.
    pub eigenvalues: [f64; 3],
    /// Variance of the points along the horizontal direction in the plane.
    pub horizontal_var: f64,
}

/// The best plane through points with covariance `cov` (upper triangle used; symmetric): the
/// normal is the eigenvector of the smallest eigenvalue, which minimises Σ (n·(p − p̄))².
/// `None` when the covariance is not finite or the decomposition fails.
pub fn fit_plane(cov: &[[f64; 3]; 3]) -> Option<PlaneFit> {
    let a = Mat::<f64>::from_fn(3, 3, |i, j| {
        let (i, j) = (i.min(j), i.max(j));
        cov[i][j]
    });
    if !(0..3).all(|i| (0..3).all(|j| a[(i, j)].is_finite())) {
        return None;
    }
    let e = a.self_adjoint_eigen(Side::Upper).ok()?;
    let (s, u) = (e.S(), e.U());
    let normal = [u[(0, 0)], u[(1, 0)], u[(2, 0)]];
    let eigenvalues = [s[0], s[1], s[2]];
    // The horizontal direction in the plane: perpendicular to the normal's horizontal part.
    let hn = normal[0].hypot(normal[1]);
    let horizontal_var = if hn < 1e-9 {
        // A horizontal plane: every horizontal direction lies in it.
        cov[0][0].max(cov[1][1])
    } else {
        let (hx, hy) = (-normal[1] / hn, normal[0] / hn);
        hx * hx * cov[0][0] + 2.0 * hx * hy * cov[0][1] + hy * hy * cov[1][1]
    };
    Some(PlaneFit {
        normal,
        eigenvalues,
        horizontal_var,
    })
}

/// The pose (world ← optical frame) of a level camera at (x, y, z) looking along `yaw`: optical z
/// forward, x right, y down; world z up.
pub fn level_camera_pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};
    // Columns: the optical axes in the body frame (x forward, y left, z up).
    let optical = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_rotation_matrix(&optical);
    Isometry3::from_parts(Translation3::new(x, y, z), r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level_pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
        level_camera_pose(x, y, z, yaw)
    }

    const K: Pinhole = Pinhole {
        width: 160,
        height: 120,
        fx: 97.0,
        fy: 97.0,
        cx: 80.0,
        cy: 60.0,
    };

    /// Depth image of a scene of boxes [x0, x1] × [y0, y1] × [z0, z1] (world), camera at
    /// `pose`, by marching each pixel's ray (coarse but exact enough at 1 cm steps).
    fn render(pose: &Isometry3<f64>, boxes: &[[f64; 6]]) -> Vec<f32> {
        let mut out = vec![f32::NAN; K.width * K.height];
        for v in 0..K.height {
            for u in 0..K.width {
                let dir_c = Vector3::new(
                    (u as f64 + 0.5 - K.cx) / K.fx,
                    (v as f64 + 0.5 - K.cy) / K.fy,
                    1.0,
                );
                let dir = pose.rotation * dir_c;
                let o = pose.translation.vector;
                let mut t = 0.3;
                while t < 6.0 {
                    let q = o + dir * t;
                    if boxes.iter().any(|b| {
                        (b[0]..=b[1]).contains(&q.x)
                            && (b[2]..=b[3]).contains(&q.y)
                            && (b[4]..=b[5]).contains(&q.z)
                    }) {
                        out[v * K.width + u] = t as f32; // depth along the optical axis (z_c = 1)
                        break;
                    }
                    t += 0.01;
                }
            }
        }
        out
    }

    /// A 2.6 m wall along x = 4, a 0.8 m table-high box, and a 0.1 m wide, 2.4 m high pole.
    fn scene() -> Vec<[f64; 6]> {
        vec![
            [4.0, 4.1, -2.0, 2.0, 0.0, 2.6],
            [2.0, 2.6, -1.5, -0.9, 0.0, 0.8],
            [2.5, 2.6, 1.0, 1.1, 0.0, 2.4],
        ]
    }

    fn layer_of(views: &[Isometry3<f64>]) -> WallLayer {
        let mut l = WallLayer::new(WallParams {
            decimate_px: 1,
            ..WallParams::default()
        });
        for pose in views {
            let d = render(pose, &scene());
            l.observe(&d, &K, pose, (0.3, 6.0));
        }
        l
    }

    fn evidence_in(l: &WallLayer, e: &WallEvidence, x: [f64; 2], y: [f64; 2]) -> Vec<Evidence> {
        let (a, b) = (l.key(x[0], y[0]), l.key(x[1], y[1]));
        let mut out = Vec::new();
        for cx in a.0..=b.0 {
            for cy in a.1..=b.1 {
                if let Some(&v) = e.cells.get(&(cx, cy)) {
                    out.push(v);
                }
            }
        }
        out
    }

    #[test]
    fn walls_are_tall_vertical_planes_and_furniture_is_low() {
        // Seen from 2.5–4 m away at 0.4 m height (a quadruped's camera), looking along +x.
        let views = [
            level_pose(0.0, 0.0, 0.4, 0.0),
            level_pose(0.0, -1.0, 0.4, 0.2),
            level_pose(-0.5, 1.0, 0.4, -0.2),
        ];
        let mut l = layer_of(&views);
        let e = l.evidence();
        let wall = evidence_in(&l, &e, [4.0, 4.09], [-0.5, 0.5]);
        let walls = wall.iter().filter(|&&v| v == Evidence::Wall).count();
        assert!(walls >= 10, "wall columns found: {wall:?}");
        assert!(!wall.contains(&Evidence::Low), "{wall:?}");
        let table = evidence_in(&l, &e, [2.0, 2.6], [-1.5, -0.9]);
        assert!(
            table.iter().filter(|&&v| v == Evidence::Low).count() >= 5,
            "{table:?}"
        );
        assert!(!table.contains(&Evidence::Wall), "{table:?}");
        let pole = evidence_in(&l, &e, [2.5, 2.6], [1.0, 1.1]);
        assert!(
            !pole.contains(&Evidence::Wall),
            "a thin pole is no wall: {pole:?}"
        );
        assert!(
            !pole.contains(&Evidence::Low),
            "a 2.4 m pole is not low: {pole:?}"
        );
    }

    #[test]
    fn a_wall_seen_only_from_close_up_is_undecided_not_low() {
        // 0.9 m from the wall at 0.4 m height the view reaches only ≈ 0.95 m up it.
        let views = [level_pose(3.1, 0.0, 0.4, 0.0)];
        let mut l = layer_of(&views);
        let e = l.evidence();
        let wall = evidence_in(&l, &e, [4.0, 4.09], [-0.3, 0.3]);
        assert!(wall.is_empty(), "{wall:?}");
    }

    #[test]
    fn bad_depth_is_counted_and_changes_nothing() {
        let mut l = WallLayer::new(WallParams::default());
        let pose = level_pose(0.0, 0.0, 0.4, 0.0);
        let nan = vec![f32::NAN; K.width * K.height];
        let c = l.observe(&nan, &K, &pose, (0.3, 6.0));
        assert_eq!((c.points, c.invalid), (0, 40 * 30));
        let short = vec![1.0f32; 10];
        let c = l.observe(&short, &K, &pose, (0.3, 6.0));
        assert_eq!((c.points, c.invalid), (0, 10));
        assert!(l.is_empty());
    }

    #[test]
    fn the_column_bound_drops_points_instead_of_growing() {
        let mut l = WallLayer::new(WallParams {
            max_columns: 5,
            decimate_px: 1,
            ..WallParams::default()
        });
        let pose = level_pose(0.0, 0.0, 0.4, 0.0);
        let c = l.observe(&render(&pose, &scene()), &K, &pose, (0.3, 6.0));
        assert_eq!(l.len(), 5);
        assert!(c.dropped > 0);
    }

    #[test]
    fn plane_fit_of_a_vertical_sheet() {
        // Points spread 1 m along y and 1 m up z, 1 cm off the plane x = 0.
        let cov = [
            [1e-4, 0.0, 0.0],
            [0.0, 1.0 / 12.0, 0.0],
            [0.0, 0.0, 1.0 / 12.0],
        ];
        let f = fit_plane(&cov).unwrap();
        assert!(f.normal[0].abs() > 0.999, "{:?}", f.normal);
        assert!((f.eigenvalues[0] - 1e-4).abs() < 1e-9);
        assert!((f.horizontal_var - 1.0 / 12.0).abs() < 1e-9);
        assert!(fit_plane(&[[f64::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3]]).is_none());
    }
}
