//! Rigid transforms from the wire pose, and the pose-jump gate.

use ipc_types::Pose3;

/// A validated pose: rotation matrix (row-major) and translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    pub rot: [[f64; 3]; 3],
    pub t: [f64; 3],
}

impl Rigid {
    /// The pose, or `None` when it is non-finite or its quaternion is (near) zero.
    pub fn from_pose3(p: &Pose3) -> Option<Self> {
        let q = [p.qw, p.qx, p.qy, p.qz];
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let finite = q
            .iter()
            .chain(&[p.x_m, p.y_m, p.z_m])
            .all(|v| v.is_finite());
        if !finite || n < 1e-6 {
            return None;
        }
        let [w, x, y, z] = q.map(|v| v / n);
        let rot = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        Some(Self {
            rot,
            t: [p.x_m, p.y_m, p.z_m],
        })
    }

    /// Applies the rotation to a vector.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let r = &self.rot;
        [
            r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
            r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
            r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
        ]
    }

    /// Heading about world z of the frame's axis `axis` (0 = x, 2 = z).
    pub fn heading_of_axis(&self, axis: usize) -> f64 {
        self.rot[1][axis].atan2(self.rot[0][axis])
    }
}

/// Refuses poses that move faster than a robot can (§C.7 deployments see SLAM relocalisation
/// jumps; a frame posed across a jump would smear the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JumpGate {
    last: Option<([f64; 3], u64)>,
    consecutive: u32,
}

/// After this many consecutive refused poses the new pose is believed (relocalisation).
const BELIEVE_AFTER: u32 = 10;

impl JumpGate {
    /// A gate that accepts its first pose.
    pub fn new() -> Self {
        Self {
            last: None,
            consecutive: 0,
        }
    }

    /// Whether a pose at `t` stamped `stamp_ns` is plausible after the last accepted one.
    pub fn admit(&mut self, t: [f64; 3], stamp_ns: u64, max_speed_mps: f64, slack_m: f64) -> bool {
        let ok = match self.last {
            None => true,
            Some((p, s)) => {
                let dt = stamp_ns.abs_diff(s) as f64 * 1e-9;
                let d =
                    ((t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2) + (t[2] - p[2]).powi(2)).sqrt();
                d <= max_speed_mps * dt + slack_m
            }
        };
        if ok || self.consecutive + 1 >= BELIEVE_AFTER {
            self.last = Some((t, stamp_ns));
            self.consecutive = 0;
            true
        } else {
            self.consecutive += 1;
            false
        }
    }
}

impl Default for JumpGate {
    fn default() -> Self {
        Self::new()
    }
}
