//! The BEV crop image (§C.2: 448×448 cells = 22.4 m, centred on the robot) in the §C.6 colours:
//! free white, occupied black, unexplored gray, frontier candidates green dots, robot pose red
//! arrow, trajectory blue line, camera field of view yellow cone, detected goal orange.
//!
//! North-up: image row 0 is the crop's maximum y, column 0 its minimum x.

use ipc_types::Frontier;

use crate::map::GlobalMap;
use crate::mapper::RobotPose;

/// Crop edge in pixels (one pixel per cell).
pub const CROP_PX: usize = 448;

pub(crate) const FREE: [u8; 3] = [255, 255, 255];
pub(crate) const OCCUPIED: [u8; 3] = [0, 0, 0];
pub(crate) const UNKNOWN: [u8; 3] = [128, 128, 128];
/// Colour by `(occupied << 1) | explored`.
const CELL_RGB: [[u8; 3]; 4] = [UNKNOWN, FREE, OCCUPIED, OCCUPIED];
/// Cells the map layer colours per table look-up.
const QUAD: usize = 4;
/// The packed RGB of four neighbouring cells by their four [`CELL_RGB`] codes, cell `k`'s code
/// in bits `2k..2k+2` of the index: one 12-byte copy paints four pixels.
const QUAD_RGB: [[u8; 3 * QUAD]; 1 << (2 * QUAD)] = quad_table();

const fn quad_table() -> [[u8; 3 * QUAD]; 1 << (2 * QUAD)] {
    let mut t = [[0u8; 3 * QUAD]; 1 << (2 * QUAD)];
    let mut key = 0;
    while key < t.len() {
        let mut k = 0;
        while k < QUAD {
            let rgb = CELL_RGB[(key >> (2 * k)) & 3];
            let mut ch = 0;
            while ch < 3 {
                t[key][3 * k + ch] = rgb[ch];
                ch += 1;
            }
            k += 1;
        }
        key += 1;
    }
    t
}

/// Bit 0 of each byte of `v` set where that byte is non-zero (layers store any non-zero as set).
#[inline]
fn nonzero_bytes(v: u32) -> u32 {
    ((((v & 0x7f7f_7f7f) + 0x7f7f_7f7f) | v) >> 7) & 0x0101_0101
}

/// The [`QUAD_RGB`] index of four cells from their occupancy and explored bytes.
#[inline]
fn quad_key(occ: &[u8; QUAD], exp: &[u8; QUAD]) -> usize {
    // One code per byte, then the four 2-bit codes gathered into the low byte.
    let c =
        (nonzero_bytes(u32::from_le_bytes(*occ)) << 1) | nonzero_bytes(u32::from_le_bytes(*exp));
    ((c | (c >> 6) | (c >> 12) | (c >> 18)) & 0xff) as usize
}
const FRONTIER: [u8; 3] = [0, 200, 0];
const ROBOT: [u8; 3] = [230, 0, 0];
const TRAJECTORY: [u8; 3] = [0, 0, 255];
const FOV: [u8; 3] = [255, 220, 0];
const GOAL: [u8; 3] = [255, 140, 0];

/// What is drawn over the map.
#[derive(Debug, Clone, Copy)]
pub struct Overlay<'a> {
    pub robot: RobotPose,
    pub frontiers: &'a [Frontier],
    pub trajectory: &'a [[f64; 2]],
    /// Camera horizontal field of view; None draws no cone.
    pub hfov_rad: Option<f64>,
    pub goal: Option<[f64; 2]>,
}

struct Canvas<'a> {
    px: &'a mut [u8],
    x0: f64,
    y1: f64,
    inv_res: f64,
}

impl Canvas<'_> {
    fn put(&mut self, c: i64, r: i64, rgb: [u8; 3]) {
        if c >= 0 && r >= 0 && (c as usize) < CROP_PX && (r as usize) < CROP_PX {
            let i = (r as usize * CROP_PX + c as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&rgb);
        }
    }
    fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.x0) * self.inv_res, (self.y1 - y) * self.inv_res)
    }
    fn line(&mut self, a: [f64; 2], b: [f64; 2], rgb: [u8; 3]) {
        let (ax, ay) = self.to_px(a[0], a[1]);
        let (bx, by) = self.to_px(b[0], b[1]);
        let steps = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).clamp(1, 4 * CROP_PX);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            self.put(
                (ax + (bx - ax) * t) as i64,
                (ay + (by - ay) * t) as i64,
                rgb,
            );
        }
    }
    fn dot(&mut self, p: [f64; 2], radius: i64, rgb: [u8; 3]) {
        let (cx, cy) = self.to_px(p[0], p[1]);
        for dr in -radius..=radius {
            for dc in -radius..=radius {
                if dr * dr + dc * dc <= radius * radius {
                    self.put(cx as i64 + dc, cy as i64 + dr, rgb);
                }
            }
        }
    }
}

/// Lowest map column and row of the crop around `robot` (the crop grid is aligned with the
/// map's cells).
fn crop_origin(map: &GlobalMap, robot: &RobotPose) -> (i64, i64) {
    let res = map.resolution_m();
    let half = CROP_PX as f64 / 2.0 * res;
    let (ox, oy) = map.origin_m();
    (
        ((robot.x_m - half - ox) / res).round() as i64,
        ((robot.y_m - half - oy) / res).round() as i64,
    )
}

/// Renders the crop into `px` (`CROP_PX² · 3` bytes, packed RGB rows).
pub fn render(map: &GlobalMap, o: &Overlay<'_>, px: &mut [u8]) {
    render_map_layer(map, &o.robot, px);
    let res = map.resolution_m();
    let (ox, oy) = map.origin_m();
    let (c0, r0) = crop_origin(map, &o.robot);
    let mut cv = Canvas {
        px,
        x0: ox + c0 as f64 * res,
        y1: oy + (r0 + CROP_PX as i64) as f64 * res,
        inv_res: 1.0 / res,
    };
    draw_overlay(&mut cv, o);
}

/// The crop's map layer alone: free, occupied and unknown cells around `robot`.
///
/// Drawn row by row, four cells per look-up in a table of their packed colours (a per-pixel
/// three-byte copy costs more than the table); the crop columns outside the window are found
/// once, not per pixel.
pub fn render_map_layer(map: &GlobalMap, robot: &RobotPose, px: &mut [u8]) {
    let n = map.size() as i64;
    let (c0, r0) = crop_origin(map, robot);
    let occ = map.occupancy();
    let exp = map.explored();
    // Columns of the crop that fall inside the map; the rest of each row is unknown.
    let col_lo = (-c0).clamp(0, CROP_PX as i64) as usize;
    let col_hi = (n - c0).clamp(col_lo as i64, CROP_PX as i64) as usize;
    for (row, line) in px[..CROP_PX * CROP_PX * 3]
        .chunks_exact_mut(CROP_PX * 3)
        .enumerate()
    {
        let mr = r0 + (CROP_PX - 1 - row) as i64;
        if mr < 0 || mr >= n || col_lo == col_hi {
            line.chunks_exact_mut(3)
                .for_each(|p| p.copy_from_slice(&UNKNOWN));
            continue;
        }
        let (left, rest) = line.split_at_mut(col_lo * 3);
        let (mid, right) = rest.split_at_mut((col_hi - col_lo) * 3);
        for p in left.chunks_exact_mut(3).chain(right.chunks_exact_mut(3)) {
            p.copy_from_slice(&UNKNOWN);
        }
        let base = mr as usize * n as usize;
        let m0 = (c0 + col_lo as i64) as usize;
        let m1 = (c0 + col_hi as i64) as usize;
        let (occ_row, exp_row) = (&occ[base + m0..base + m1], &exp[base + m0..base + m1]);
        let (px4, px_rest) = mid.as_chunks_mut::<{ 3 * QUAD }>();
        let (o4, o_rest) = occ_row.as_chunks::<QUAD>();
        let (e4, e_rest) = exp_row.as_chunks::<QUAD>();
        for ((p, o), e) in px4.iter_mut().zip(o4).zip(e4) {
            *p = QUAD_RGB[quad_key(o, e)];
        }
        let cells = o_rest.iter().zip(e_rest);
        for (p, (&o, &e)) in px_rest.chunks_exact_mut(3).zip(cells) {
            let k = (((o != 0) as usize) << 1) | (e != 0) as usize;
            p.copy_from_slice(&CELL_RGB[k]);
        }
    }
}

/// Trajectory, field of view, frontiers, goal and robot over the map layer.
fn draw_overlay(cv: &mut Canvas<'_>, o: &Overlay<'_>) {
    for w in o.trajectory.windows(2) {
        cv.line(w[0], w[1], TRAJECTORY);
    }
    let r = [o.robot.x_m, o.robot.y_m];
    if let Some(fov) = o.hfov_rad {
        for s in [-0.5, 0.5] {
            let a = o.robot.yaw_rad + s * fov;
            cv.line(r, [r[0] + 2.0 * a.cos(), r[1] + 2.0 * a.sin()], FOV);
        }
    }
    for f in o.frontiers {
        cv.dot([f.center_x_m, f.center_y_m], 3, FRONTIER);
    }
    if let Some(g) = o.goal {
        cv.dot(g, 4, GOAL);
    }
    // Arrow: shaft along the heading and two barbs.
    let (s, c) = o.robot.yaw_rad.sin_cos();
    let tip = [r[0] + 0.6 * c, r[1] + 0.6 * s];
    cv.line(r, tip, ROBOT);
    for b in [2.6f64, -2.6] {
        let a = o.robot.yaw_rad + b;
        cv.line(
            tip,
            [tip[0] + 0.25 * a.cos(), tip[1] + 0.25 * a.sin()],
            ROBOT,
        );
    }
    cv.dot(r, 3, ROBOT);
}

/// Layers of [`render_layers`], in order (§C.2: occupancy, explored, footprint, trajectory).
pub const LAYERS: usize = 4;

/// World position of the lower-left corner of the crop around `robot`.
pub fn crop_origin_m(map: &GlobalMap, robot: &RobotPose) -> (f64, f64) {
    let res = map.resolution_m();
    let (ox, oy) = map.origin_m();
    let (c0, r0) = crop_origin(map, robot);
    (ox + c0 as f64 * res, oy + r0 as f64 * res)
}

/// Renders the four-channel crop of §C.2 into `out` (`LAYERS · CROP_PX²` bytes, layer-major,
/// row 0 = minimum y as in `GridMap`): occupancy and explored (1 = set), the robot footprint
/// disc of `footprint_radius_m`, and the trajectory polyline.
pub fn render_layers(
    map: &GlobalMap,
    robot: &RobotPose,
    trajectory: &[[f64; 2]],
    footprint_radius_m: f64,
    out: &mut [u8],
) {
    let plane = CROP_PX * CROP_PX;
    let out = &mut out[..LAYERS * plane];
    out.fill(0);
    let n = map.size() as i64;
    let (c0, r0) = crop_origin(map, robot);
    let (occ_l, rest) = out.split_at_mut(plane);
    let (exp_l, rest) = rest.split_at_mut(plane);
    let (foot_l, traj_l) = rest.split_at_mut(plane);
    let (occ, exp) = (map.occupancy(), map.explored());
    let col_lo = (-c0).clamp(0, CROP_PX as i64) as usize;
    let col_hi = (n - c0).clamp(col_lo as i64, CROP_PX as i64) as usize;
    for row in 0..CROP_PX {
        let mr = r0 + row as i64;
        if mr < 0 || mr >= n || col_lo == col_hi {
            continue;
        }
        let base = mr as usize * n as usize;
        let (m0, m1) = (
            base + (c0 + col_lo as i64) as usize,
            base + (c0 + col_hi as i64) as usize,
        );
        let dst = row * CROP_PX;
        occ_l[dst + col_lo..dst + col_hi].copy_from_slice(&occ[m0..m1]);
        exp_l[dst + col_lo..dst + col_hi].copy_from_slice(&exp[m0..m1]);
    }
    let res = map.resolution_m();
    let (x0, y0) = crop_origin_m(map, robot);
    let to_cell = |x: f64, y: f64| (((x - x0) / res).floor(), ((y - y0) / res).floor());
    let put = |layer: &mut [u8], c: f64, r: f64| {
        if c >= 0.0 && r >= 0.0 && c < CROP_PX as f64 && r < CROP_PX as f64 {
            layer[r as usize * CROP_PX + c as usize] = 1;
        }
    };
    let (rc, rr) = to_cell(robot.x_m, robot.y_m);
    let rad = (footprint_radius_m / res).round().max(0.0) as i64;
    for dr in -rad..=rad {
        for dc in -rad..=rad {
            if dr * dr + dc * dc <= rad * rad {
                put(foot_l, rc + dc as f64, rr + dr as f64);
            }
        }
    }
    for w in trajectory.windows(2) {
        let (a, b) = (to_cell(w[0][0], w[0][1]), to_cell(w[1][0], w[1][1]));
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).clamp(1, 4 * CROP_PX);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            put(
                traj_l,
                (a.0 + (b.0 - a.0) * t).round(),
                (a.1 + (b.1 - a.1) * t).round(),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::MapParams;

    #[test]
    fn the_crop_shows_free_occupied_unknown_and_the_robot_in_their_colours() {
        let mut m = GlobalMap::new(MapParams::default());
        m.ensure_contains(0.0, 0.0, 1.0);
        let (c, r) = m.cell_of(3.0, 0.0).unwrap();
        m.mark_occupied(c, r);
        let (c, r) = m.cell_of(-3.0, 0.0).unwrap();
        m.mark_explored(c, r);
        let mut px = vec![0u8; CROP_PX * CROP_PX * 3];
        let o = Overlay {
            robot: RobotPose::default(),
            frontiers: &[],
            trajectory: &[],
            hfov_rad: None,
            goal: None,
        };
        render(&m, &o, &mut px);
        let at = |x: f64, y: f64| {
            let col = (x / 0.05 + 224.0) as usize;
            let row = (224.0 - y / 0.05 - 1.0) as usize + 1;
            let i = (row.min(447) * CROP_PX + col) * 3;
            [px[i], px[i + 1], px[i + 2]]
        };
        assert_eq!(at(3.01, 0.01), OCCUPIED);
        assert_eq!(at(-2.99, 0.01), FREE);
        assert_eq!(at(5.0, 5.0), UNKNOWN);
        assert_eq!(at(0.0, 0.0), ROBOT);
    }

    #[test]
    fn the_four_channel_crop_holds_occupancy_explored_footprint_and_trajectory() {
        let mut m = GlobalMap::new(MapParams::default());
        m.ensure_contains(0.0, 0.0, 1.0);
        let (c, r) = m.cell_of(3.0, 1.0).unwrap();
        m.mark_occupied(c, r);
        let (c, r) = m.cell_of(-3.0, -1.0).unwrap();
        m.mark_explored(c, r);
        let robot = RobotPose::default();
        let mut out = vec![9u8; LAYERS * CROP_PX * CROP_PX];
        render_layers(&m, &robot, &[[-1.975, -2.0], [-1.975, 2.0]], 0.2, &mut out);
        let (x0, y0) = crop_origin_m(&m, &robot);
        let at = |layer: usize, x: f64, y: f64| {
            let (c, r) = (((x - x0) / 0.05) as usize, ((y - y0) / 0.05) as usize);
            out[layer * CROP_PX * CROP_PX + r * CROP_PX + c]
        };
        assert_eq!((at(0, 3.01, 1.01), at(1, 3.01, 1.01)), (1, 1));
        assert_eq!((at(0, -2.99, -0.99), at(1, -2.99, -0.99)), (0, 1));
        assert_eq!((at(0, 5.0, 5.0), at(1, 5.0, 5.0)), (0, 0));
        assert_eq!((at(2, 0.01, 0.01), at(2, 0.3, 0.0)), (1, 0));
        assert_eq!((at(3, -1.975, 0.51), at(3, 0.0, 0.5)), (1, 0));
        let total: usize = out.iter().map(|&v| v as usize).sum();
        assert!(out.iter().all(|&v| v <= 1) && total > 80);
    }
}
