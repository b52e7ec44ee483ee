//! Planar LiDAR scans at the sensor's height: walls, and objects whose height range covers it.

use seeker_runtime::robot::LidarMount;

use super::raycast::{footprint_hit, wall_distance};
use crate::rng::Rng;
use crate::world::World;

/// A planar LiDAR on the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarModel {
    pub beams: usize,
    /// First beam's angle relative to forward, and the step.
    pub angle_min_rad: f64,
    pub angle_increment_rad: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub mount_m: [f64; 3],
    /// Standard deviation of the range noise.
    pub noise_m: f64,
}

impl LidarModel {
    /// The model of a robot's LiDAR with `noise_m` range noise.
    pub fn from_mount(m: &LidarMount, noise_m: f64) -> Self {
        let fov = m.fov_deg.to_radians();
        let full = (m.fov_deg - 360.0).abs() < 1e-9;
        let inc = if full {
            fov / m.beams as f64
        } else {
            fov / (m.beams.max(2) - 1) as f64
        };
        Self {
            beams: m.beams as usize,
            angle_min_rad: -fov / 2.0,
            angle_increment_rad: inc,
            min_range_m: m.min_range_m,
            max_range_m: m.max_range_m,
            mount_m: [m.x_m, m.y_m, m.z_m],
            noise_m,
        }
    }
}

/// Scans from a robot at (x, y, yaw) into `ranges` (NaN = no return within range).
pub fn render_scan(
    world: &World,
    x: f64,
    y: f64,
    yaw: f64,
    lidar: &LidarModel,
    rng: &mut Rng,
    ranges: &mut Vec<f32>,
) {
    let (s, c) = yaw.sin_cos();
    let lx = x + c * lidar.mount_m[0] - s * lidar.mount_m[1];
    let ly = y + s * lidar.mount_m[0] + c * lidar.mount_m[1];
    let z = lidar.mount_m[2];
    let near: Vec<usize> = (0..world.objects.len())
        .filter(|&i| {
            let o = &world.objects[i];
            o.z_m <= z && o.top_m() >= z && (o.x_m - lx).hypot(o.y_m - ly) < lidar.max_range_m + 3.0
        })
        .collect();
    ranges.clear();
    for b in 0..lidar.beams {
        let a = yaw + lidar.angle_min_rad + b as f64 * lidar.angle_increment_rad;
        let (dy, dx) = a.sin_cos();
        let mut r =
            wall_distance(&world.plan, lx, ly, dx, dy, lidar.max_range_m).unwrap_or(f64::INFINITY);
        for &i in &near {
            if let Some((t0, _)) = footprint_hit(&world.objects[i], lx, ly, dx, dy) {
                r = r.min(t0);
            }
        }
        let noisy = r + lidar.noise_m * rng.normal();
        let v = if r.is_finite() && noisy >= lidar.min_range_m && noisy <= lidar.max_range_m {
            noisy as f32
        } else {
            f32::NAN
        };
        ranges.push(v);
    }
}
