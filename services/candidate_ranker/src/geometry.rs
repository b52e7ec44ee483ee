//! Planar poses and the formulas the policies share: agent-centric geometry (IntentNav eq. 5.4) and
//! the penalized room distance (STRIVE eq. 3.1).

use ipc_types::Pose3;

/// Width W of the local BEV crop that normalises candidate distances in eq. 5.4 (§C.2: 448 cells
/// of 0.05 m).
pub const CROP_WIDTH_M: f32 = 22.4;

/// The robot's planar pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    pub x_m: f32,
    pub y_m: f32,
    pub yaw_rad: f32,
}

impl Pose2 {
    /// The planar part of a wire pose, or `None` when it is not finite or its quaternion is zero.
    pub fn from_pose3(p: &Pose3) -> Option<Self> {
        let n = (p.qw * p.qw + p.qx * p.qx + p.qy * p.qy + p.qz * p.qz).sqrt();
        let finite = [p.x_m, p.y_m, p.qw, p.qx, p.qy, p.qz]
            .iter()
            .all(|v| v.is_finite());
        if !finite || n < 1e-6 {
            return None;
        }
        let (w, x, y, z) = (p.qw / n, p.qx / n, p.qy / n, p.qz / n);
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        Some(Self {
            x_m: p.x_m as f32,
            y_m: p.y_m as f32,
            yaw_rad: yaw as f32,
        })
    }

    /// Euclidean distance to a point.
    pub fn dist_to(&self, x_m: f32, y_m: f32) -> f32 {
        (x_m - self.x_m).hypot(y_m - self.y_m)
    }
}

/// An angle wrapped to (−π, π].
pub fn wrap(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f32::consts::PI {
        w -= two_pi;
    }
    w
}

/// Agent-centric geometry f = [‖p − pₐ‖/W, sin θ, cos θ] of a candidate at (`x_m`, `y_m`)
/// (IntentNav eq. 5.4, W = [`CROP_WIDTH_M`]). The thesis writes atan2(−Δy, Δx) because its map
/// rows grow downwards; the world frame here has y up, so the same bearing is atan2(Δy, Δx).
pub fn agent_geometry(robot: &Pose2, x_m: f32, y_m: f32) -> [f32; 3] {
    let (dx, dy) = (x_m - robot.x_m, y_m - robot.y_m);
    let theta = wrap(dy.atan2(dx) - robot.yaw_rad);
    [dx.hypot(dy) / CROP_WIDTH_M, theta.sin(), theta.cos()]
}

/// Penalized distance d_pen = (1 + t / 2T_max)^n · d_geo (STRIVE eq. 3.1): `t` the elapsed
/// budget, `t_max` the whole budget (same unit), `n` the explored viewpoints the path crosses.
/// Without a budget (`t_max` ≤ 0) the factor is 1.
pub fn penalized_distance(d_geo_m: f32, t: f32, t_max: f32, n: u32) -> f32 {
    if t_max <= 0.0 || !t_max.is_finite() {
        return d_geo_m;
    }
    (1.0 + t.max(0.0) / (2.0 * t_max)).powi(n as i32) * d_geo_m
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{FRAC_PI_2, PI};

    const ORIGIN: Pose2 = Pose2 {
        x_m: 0.0,
        y_m: 0.0,
        yaw_rad: 0.0,
    };

    #[test]
    fn a_candidate_ahead_has_bearing_zero_and_one_to_the_left_bearing_plus_ninety() {
        let f = agent_geometry(&ORIGIN, 11.2, 0.0);
        assert!((f[0] - 0.5).abs() < 1e-6 && f[1].abs() < 1e-6 && (f[2] - 1.0).abs() < 1e-6);
        let f = agent_geometry(&ORIGIN, 0.0, 2.24);
        assert!((f[0] - 0.1).abs() < 1e-6 && (f[1] - 1.0).abs() < 1e-6 && f[2].abs() < 1e-6);
        let facing_left = Pose2 {
            yaw_rad: FRAC_PI_2,
            ..ORIGIN
        };
        let f = agent_geometry(&facing_left, 0.0, 2.24);
        assert!(f[1].abs() < 1e-6 && (f[2] - 1.0).abs() < 1e-6, "{f:?}");
    }

    #[test]
    fn wrap_keeps_angles_in_the_half_open_circle() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap(-FRAC_PI_2) + FRAC_PI_2).abs() < 1e-6);
        assert!((wrap(2.0 * PI + 0.1) - 0.1).abs() < 1e-5);
    }

    #[test]
    fn the_penalty_grows_with_time_and_with_explored_viewpoints_on_the_path() {
        // eq. 3.1 at half the budget: (1 + 0.25)^2 · 10 = 15.625.
        assert!((penalized_distance(10.0, 250.0, 500.0, 2) - 15.625).abs() < 1e-4);
        assert_eq!(penalized_distance(10.0, 0.0, 500.0, 3), 10.0);
        assert_eq!(penalized_distance(10.0, 400.0, 500.0, 0), 10.0);
        assert_eq!(penalized_distance(10.0, 400.0, 0.0, 4), 10.0);
        assert!(
            penalized_distance(10.0, 400.0, 500.0, 2) > penalized_distance(10.0, 100.0, 500.0, 2)
        );
    }

    #[test]
    fn a_non_finite_pose_is_refused_and_a_yawed_one_is_read() {
        let mut p = Pose3 {
            x_m: f64::NAN,
            ..Pose3::default()
        };
        assert!(Pose2::from_pose3(&p).is_none());
        p.x_m = 1.0;
        p.qw = (PI as f64 / 4.0).cos();
        p.qz = (PI as f64 / 4.0).sin();
        let q = Pose2::from_pose3(&p).unwrap();
        assert!((q.yaw_rad - FRAC_PI_2).abs() < 1e-5);
    }
}
