//! Coordinate frames and the robot's sensor extrinsics.
//!
//! Conventions (thesis §C.7):
//! - `world`: fixed, z up; odometry gives `pose_world_base`.
//! - `base`: x forward, y left, z up, on the floor under the robot's centre.
//! - camera optical frame: z along the optical axis (forward, pitched down by
//!   `camera.pitch_down_deg`), x right, y down — image columns grow with x, rows with y.
//! - LiDAR frame: axes of the base, origin at the mount; beam angles are measured about z from x.
//!
//! A pose `pose_a_b` (`T_a_b`) maps coordinates in frame b into frame a, so poses compose as
//! `pose_world_camera = pose_world_base · pose_base_camera`.

use ipc_types::Pose3;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use seeker_runtime::robot::{CameraMount, LidarMount};

/// `T_base_camera`: the camera's optical frame in the base frame.
pub fn pose_base_camera(cam: &CameraMount) -> Isometry3<f64> {
    let (s, c) = cam.pitch_down_deg.to_radians().sin_cos();
    // Optical axes expressed in base coordinates: z forward and tilted down by the pitch,
    // x to the right, y = z × x completes the right-handed frame (down for zero pitch).
    let z = Vector3::new(c, 0.0, -s);
    let x = Vector3::new(0.0, -1.0, 0.0);
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::new(cam.x_m, cam.y_m, cam.z_m),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// `T_base_lidar`: the LiDAR frame in the base frame (mounted level, facing forward).
pub fn pose_base_lidar(lidar: &LidarMount) -> Isometry3<f64> {
    Isometry3::translation(lidar.x_m, lidar.y_m, lidar.z_m)
}

/// A planar pose (x, y, yaw about z) as an isometry.
pub fn planar(x_m: f64, y_m: f64, yaw_rad: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x_m, y_m, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad),
    )
}

/// The wire pose as an isometry; a zero or non-finite quaternion yields `None`.
pub fn from_pose3(p: &Pose3) -> Option<Isometry3<f64>> {
    let q = nalgebra::Quaternion::new(p.qw, p.qx, p.qy, p.qz);
    let n = q.norm();
    let finite = [p.x_m, p.y_m, p.z_m, n].iter().all(|v| v.is_finite());
    if !finite || n < 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(p.x_m, p.y_m, p.z_m),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The isometry as a wire pose.
pub fn to_pose3(t: &Isometry3<f64>) -> Pose3 {
    let q = t.rotation.quaternion();
    Pose3 {
        x_m: t.translation.x,
        y_m: t.translation.y,
        z_m: t.translation.z,
        qw: q.w,
        qx: q.i,
        qy: q.j,
        qz: q.k,
    }
}

/// Yaw about world z of a pose (for planar consumers and tests).
pub fn yaw_rad(t: &Isometry3<f64>) -> f64 {
    t.rotation.euler_angles().2
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn camera(pitch_down_deg: f64) -> CameraMount {
        let mut cam = seeker_runtime::robot::resolve("wheeled").unwrap().camera;
        cam.pitch_down_deg = pitch_down_deg;
        cam
    }

    #[test]
    fn the_optical_axis_looks_forward_x_right_and_y_down_at_zero_pitch() {
        let cam = camera(0.0);
        let t = pose_base_camera(&cam);
        let ahead = t * Point3::new(0.0, 0.0, 2.0);
        assert!((ahead - Point3::new(cam.x_m + 2.0, cam.y_m, cam.z_m)).norm() < 1e-12);
        let right = t.rotation * Vector3::x();
        assert!((right - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let down = t.rotation * Vector3::y();
        assert!((down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn a_pitched_camera_looks_down_at_the_floor() {
        let t = pose_base_camera(&camera(30.0));
        let axis = t.rotation * Vector3::z();
        assert!((axis.z - (-0.5)).abs() < 1e-12, "{axis}");
        assert!(axis.x > 0.0);
    }

    #[test]
    fn poses_round_trip_through_the_wire_type_and_compose_world_from_base() {
        let base = planar(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let back = from_pose3(&to_pose3(&base)).unwrap();
        assert!((back.translation.vector - base.translation.vector).norm() < 1e-12);
        // A camera 0.1 m ahead of a base facing +y sits 0.1 m further along +y in the world.
        let world_cam = back * pose_base_camera(&camera(0.0));
        assert!((world_cam.translation.y - 2.1).abs() < 1e-12);
        let invalid = Pose3 {
            qw: 0.0,
            ..Pose3::default()
        };
        assert!(from_pose3(&invalid).is_none());
    }
}
