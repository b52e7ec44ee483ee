//! Depth, RGB and instance images of a level pinhole camera on the robot.

use seeker_runtime::robot::CameraMount;

use super::raycast::{footprint_hit, wall_distance};
use crate::world::{World, catalogue};

/// A level pinhole camera at a height above the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub min_depth_m: f64,
    pub max_depth_m: f64,
    /// Mount in the base frame (x forward, y left, z up).
    pub mount_m: [f64; 3],
}

impl CameraModel {
    /// The model of a robot's camera (square pixels, principal point at the centre).
    pub fn from_mount(m: &CameraMount) -> Self {
        let f = m.focal_px();
        Self {
            width: m.width as usize,
            height: m.height as usize,
            fx: f,
            fy: f,
            cx: m.width as f64 / 2.0,
            cy: m.height as f64 / 2.0,
            min_depth_m: m.min_depth_m,
            max_depth_m: m.max_depth_m,
            mount_m: [m.x_m, m.y_m, m.z_m],
        }
    }
}

impl CameraModel {
    /// The same field of view at 1/`n` of the resolution (for work that needs heights and
    /// distances, not detail).
    pub fn reduced(&self, n: usize) -> Self {
        let n = n.max(1);
        let k = n as f64;
        Self {
            width: (self.width / n).max(1),
            height: (self.height / n).max(1),
            fx: self.fx / k,
            fy: self.fy / k,
            cx: self.cx / k,
            cy: self.cy / k,
            ..*self
        }
    }
}

/// One rendered frame: depth (m, NaN outside the camera's range), RGB and instance ids.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    pub width: usize,
    pub height: usize,
    /// Depth along the optical axis, row-major, row 0 at the top.
    pub depth_m: Vec<f32>,
    /// Packed r, g, b.
    pub rgb: Vec<u8>,
    /// Object index + 1 per pixel; 0 = walls, floor, ceiling.
    pub instances: Vec<u16>,
}

impl CameraFrame {
    /// A frame buffer for `cam`.
    pub fn new(cam: &CameraModel) -> Self {
        let n = cam.width * cam.height;
        Self {
            width: cam.width,
            height: cam.height,
            depth_m: vec![f32::NAN; n],
            rgb: vec![0; n * 3],
            instances: vec![0; n],
        }
    }
}

fn floor_colour(category: &str) -> [f32; 3] {
    match category {
        "bathroom" | "laundry room" => [0.85, 0.87, 0.9],
        "kitchen" => [0.75, 0.72, 0.65],
        "garage" => [0.55, 0.55, 0.55],
        "hallway" => [0.62, 0.5, 0.38],
        "office" => [0.45, 0.5, 0.6],
        _ => [0.66, 0.5, 0.33],
    }
}

fn wall_colour(category: &str) -> [f32; 3] {
    match category {
        "bathroom" => [0.8, 0.88, 0.92],
        "kitchen" => [0.93, 0.9, 0.78],
        "bedroom" => [0.85, 0.8, 0.9],
        "office" => [0.86, 0.86, 0.82],
        _ => [0.9, 0.88, 0.84],
    }
}

fn shade(rgb: [f32; 3], k: f32) -> [u8; 3] {
    rgb.map(|c| (c * k * 255.0).clamp(0.0, 255.0) as u8)
}

/// Renders the camera of a robot at (x, y, yaw) into `frame`.
///
/// Pixel (u, v) looks along d = ((u − cx)/fx, (v − cy)/fy, 1) in the optical frame; for a level
/// camera the horizontal part of d is `forward + a·right` with a = (u − cx)/fx, so the ray
/// parameter along that unnormalised direction *is* the depth, and the height at depth s is
/// z(s) = z_cam − s·(v − cy)/fy.
pub fn render_camera(
    world: &World,
    x: f64,
    y: f64,
    yaw: f64,
    cam: &CameraModel,
    frame: &mut CameraFrame,
) {
    let (sy, cy_) = yaw.sin_cos();
    let cam_x = x + cy_ * cam.mount_m[0] - sy * cam.mount_m[1];
    let cam_y = y + sy * cam.mount_m[0] + cy_ * cam.mount_m[1];
    let cam_z = cam.mount_m[2];
    let wall_h = world.config.wall_height_m;
    let far = cam.max_depth_m;
    // Objects that can be in view at all.
    let reach = far * (1.0 + (cam.width as f64 / 2.0 / cam.fx).powi(2)).sqrt() + 3.0;
    let near: Vec<usize> = (0..world.objects.len())
        .filter(|&i| {
            let o = &world.objects[i];
            (o.x_m - cam_x).hypot(o.y_m - cam_y) < reach + o.size_m[0].max(o.size_m[1])
        })
        .collect();
    let colours: Vec<[f32; 3]> = world
        .objects
        .iter()
        .map(|o| catalogue::rgb(&o.colour).map(|c| c as f32 / 255.0))
        .collect();
    // Per-room colours, looked up by room label (index 0 = no room).
    let mut floor_by_label = vec![floor_colour("")];
    let mut wall_by_label = vec![wall_colour("")];
    for r in &world.room_info {
        floor_by_label.push(floor_colour(&r.category));
        wall_by_label.push(wall_colour(&r.category));
    }
    let label_at = |px: f64, py: f64| -> usize {
        let l = world.room_at(px, py) as usize;
        if l < floor_by_label.len() { l } else { 0 }
    };
    // Pass 1, per column: the horizontal ray, its wall distance and the objects it crosses.
    let mut columns: Vec<Column> = Vec::with_capacity(cam.width);
    let mut hits: Vec<(f64, f64, usize)> = Vec::new();
    for u in 0..cam.width {
        let a = (u as f64 + 0.5 - cam.cx) / cam.fx;
        // forward (cos, sin) + a · right (sin, −cos)
        let (dx, dy) = (cy_ + a * sy, sy - a * cy_);
        let norm = dx.hypot(dy);
        let s_wall = wall_distance(
            &world.plan,
            cam_x,
            cam_y,
            dx / norm,
            dy / norm,
            far * norm + 0.1,
        )
        .map(|t| t / norm);
        let first = hits.len();
        for &i in &near {
            if let Some((t0, t1)) = footprint_hit(&world.objects[i], cam_x, cam_y, dx, dy)
                && s_wall.is_none_or(|w| t0 < w)
            {
                hits.push((t0, t1, i));
            }
        }
        hits[first..].sort_by(|p, q| p.0.total_cmp(&q.0));
        // Wall colour: the room on the camera's side of the wall.
        let wall_rgb = s_wall
            .map(|s| wall_by_label[label_at(cam_x + dx * (s - 0.05), cam_y + dy * (s - 0.05))])
            .unwrap_or([0.9, 0.9, 0.9]);
        columns.push(Column {
            dx,
            dy,
            s_wall: s_wall.unwrap_or(f64::INFINITY),
            wall_rgb,
            hits: first..hits.len(),
        });
    }
    // Pass 2, row by row (contiguous writes): each pixel intersects height intervals along its
    // column's ray.
    for v in 0..cam.height {
        let b = (v as f64 + 0.5 - cam.cy) / cam.fy;
        // Floor or ceiling along this row's rays.
        let s_plane = if b > 1e-9 {
            cam_z / b
        } else if b < -1e-9 {
            (wall_h - cam_z) / -b
        } else {
            f64::INFINITY
        };
        let plane_hit = if b > 0.0 { Hit::Floor } else { Hit::Ceiling };
        for (u, col) in columns.iter().enumerate() {
            let i = v * cam.width + u;
            let (mut s_hit, mut what) = if col.s_wall < s_plane {
                (col.s_wall, Hit::Wall)
            } else {
                (s_plane, plane_hit)
            };
            for &(t0, t1, oi) in &hits[col.hits.clone()] {
                if t0 >= s_hit {
                    break;
                }
                let o = &world.objects[oi];
                let (z0, z1) = (o.z_m, o.top_m());
                // Depths at which the ray's height is within the box.
                let (lo, hi) = if b.abs() < 1e-12 {
                    if cam_z >= z0 && cam_z <= z1 {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        continue;
                    }
                } else {
                    let (p, q) = ((cam_z - z1) / b, (cam_z - z0) / b);
                    (p.min(q), p.max(q))
                };
                let enter = t0.max(lo);
                if enter <= t1.min(hi) && enter < s_hit {
                    s_hit = enter;
                    what = if enter > t0 + 1e-9 {
                        Hit::ObjectTop(oi)
                    } else {
                        Hit::ObjectSide(oi)
                    };
                }
            }
            frame.depth_m[i] = if s_hit.is_finite() && s_hit >= cam.min_depth_m && s_hit <= far {
                s_hit as f32
            } else {
                f32::NAN
            };
            // Light falls off with distance; tops are brighter than sides.
            let fall = (1.0 / (1.0 + 0.06 * s_hit.min(20.0))) as f32;
            let (rgb, inst) = match what {
                Hit::Floor => {
                    let (px, py) = (
                        cam_x + col.dx * s_hit.min(50.0),
                        cam_y + col.dy * s_hit.min(50.0),
                    );
                    let base = floor_by_label[label_at(px, py)];
                    // A faint tile pattern gives the floor texture for a VLM.
                    let tile = if ((px * 2.0).floor() as i64 + (py * 2.0).floor() as i64) % 2 == 0 {
                        1.0
                    } else {
                        0.93
                    };
                    (shade(base, fall * tile), 0)
                }
                Hit::Ceiling => (shade([0.95, 0.95, 0.95], 0.9 * fall + 0.1), 0),
                Hit::Wall => {
                    let z = cam_z - s_hit * b;
                    let skirting = if z < 0.08 { 0.7 } else { 1.0 };
                    (shade(col.wall_rgb, fall * skirting), 0)
                }
                Hit::ObjectSide(oi) => (shade(colours[oi], 0.8 * fall + 0.1), oi as u16 + 1),
                Hit::ObjectTop(oi) => (shade(colours[oi], fall + 0.15), oi as u16 + 1),
            };
            frame.rgb[i * 3..i * 3 + 3].copy_from_slice(&rgb);
            frame.instances[i] = inst;
        }
    }
}

struct Column {
    dx: f64,
    dy: f64,
    s_wall: f64,
    wall_rgb: [f32; 3],
    hits: std::ops::Range<usize>,
}

#[derive(Clone, Copy)]
enum Hit {
    Floor,
    Ceiling,
    Wall,
    ObjectSide(usize),
    ObjectTop(usize),
}
