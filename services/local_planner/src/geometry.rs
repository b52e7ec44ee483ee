//! Planar points and poses in the world frame.

/// A point in the world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point2 {
    pub x: f64,
    pub y: f64,
}

impl Point2 {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to `o`.
    pub fn dist(self, o: Point2) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }

    /// Both coordinates finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

/// The robot base in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw_rad: f64,
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, yaw_rad: f64) -> Self {
        Self { x, y, yaw_rad }
    }

    /// The position.
    pub fn point(self) -> Point2 {
        Point2::new(self.x, self.y)
    }

    /// Yaw of a unit quaternion (w, x, y, z) about z.
    pub fn yaw_of_quaternion(qw: f64, qx: f64, qy: f64, qz: f64) -> f64 {
        (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz))
    }
}

/// Angle wrapped into (−π, π].
pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > std::f64::consts::PI { w - t } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_through_a_quaternion_and_angles_wrap() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let (qw, qz) = ((yaw / 2.0_f64).cos(), (yaw / 2.0_f64).sin());
            assert!((Pose2::yaw_of_quaternion(qw, 0.0, 0.0, qz) - yaw).abs() < 1e-12);
        }
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap(-0.5 - std::f64::consts::TAU) + 0.5).abs() < 1e-12);
    }
}
