//! Swept collision check of a commanded motion: a ball of the footprint radius moved along the
//! command's arc for a short horizon, tested with parry against the observed obstacle cells of the
//! latest map (raw, not inflated).

use parry2d::math::{Pose, Vector};
use parry2d::query::intersection_test;
use parry2d::shape::{Ball, Cuboid};

use crate::controller::Twist;
use crate::costmap::Costmap;
use crate::geometry::{Point2, Pose2};

/// A grid of obstacle cells: the costmap's raw layer or the latest map itself.
pub trait ObstacleGrid {
    fn resolution_m(&self) -> f64;
    /// Cell containing `pt` (may lie outside the grid).
    fn cell_of(&self, pt: Point2) -> (i64, i64);
    /// World centre of a cell.
    fn center_of(&self, col: i64, row: i64) -> Point2;
    /// Whether a cell holds an observed obstacle (false outside the grid).
    fn occupied(&self, col: i64, row: i64) -> bool;
}

impl ObstacleGrid for Costmap {
    fn resolution_m(&self) -> f64 {
        self.resolution_m
    }
    fn cell_of(&self, pt: Point2) -> (i64, i64) {
        Costmap::cell_of(self, pt)
    }
    fn center_of(&self, col: i64, row: i64) -> Point2 {
        Costmap::center_of(self, col, row)
    }
    fn occupied(&self, col: i64, row: i64) -> bool {
        Costmap::occupied(self, col, row)
    }
}

/// Whether a ball of `radius_m` at (x, y) overlaps an obstacle cell of `cm`.
pub fn ball_hits(cm: &impl ObstacleGrid, x: f64, y: f64, radius_m: f64) -> bool {
    let res = cm.resolution_m();
    let ball = Ball::new(radius_m as f32);
    let me = Pose::new(Vector::new(x as f32, y as f32), 0.0);
    let cell = Cuboid::new(Vector::new(res as f32 / 2.0, res as f32 / 2.0));
    let (c0, r0) = cm.cell_of(Point2::new(x - radius_m - res, y - radius_m - res));
    let (c1, r1) = cm.cell_of(Point2::new(x + radius_m + res, y + radius_m + res));
    for row in r0..=r1 {
        for col in c0..=c1 {
            if !cm.occupied(col, row) {
                continue;
            }
            let c = cm.center_of(col, row);
            let at = Pose::new(Vector::new(c.x as f32, c.y as f32), 0.0);
            if intersection_test(&me, &ball, &at, &cell).is_ok_and(|i| i.intersecting) {
                return true;
            }
        }
    }
    false
}

/// Whether the ball of `radius_m` can move in a straight line from `a` to `b` (sampled every half
/// cell after `a`) without touching an obstacle cell.
pub fn segment_clear(cm: &impl ObstacleGrid, a: Point2, b: Point2, radius_m: f64) -> bool {
    let len = a.dist(b);
    let n = (len / (cm.resolution_m() * 0.5)).ceil() as usize;
    (1..=n).all(|k| {
        let t = k as f64 / n as f64;
        !ball_hits(cm, a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, radius_m)
    })
}

/// The direction away from the obstacle cells within `reach_m` of `p`: the sum of unit vectors
/// from each cell to `p`, weighted by how far inside the reach the cell is. `None` when nothing
/// is within reach or the pushes cancel out (a symmetric squeeze).
pub fn repulsion(cm: &impl ObstacleGrid, p: Point2, reach_m: f64) -> Option<f64> {
    let res = cm.resolution_m();
    let (c0, r0) = cm.cell_of(Point2::new(p.x - reach_m - res, p.y - reach_m - res));
    let (c1, r1) = cm.cell_of(Point2::new(p.x + reach_m + res, p.y + reach_m + res));
    let (mut sx, mut sy, mut total) = (0.0, 0.0, 0.0);
    for row in r0..=r1 {
        for col in c0..=c1 {
            if !cm.occupied(col, row) {
                continue;
            }
            let c = cm.center_of(col, row);
            let (dx, dy) = (p.x - c.x, p.y - c.y);
            let d = dx.hypot(dy);
            if d >= reach_m || d < 1e-9 {
                continue;
            }
            let w = reach_m - d;
            sx += w * dx / d;
            sy += w * dy / d;
            total += w;
        }
    }
    (total > 0.0 && sx.hypot(sy) > 0.1 * total).then(|| sy.atan2(sx))
}

/// Result of a swept check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sweep {
    /// No contact within the horizon.
    Clear,
    /// The ball touches an obstacle after travelling `distance_m`.
    Hit { distance_m: f64 },
    /// The ball already touches an obstacle at the start (the robot is against something).
    InContact,
}

/// Sweeps the ball along `cmd` from `pose` for `horizon_s`, in steps of at most half a cell.
pub fn sweep(
    cm: &impl ObstacleGrid,
    pose: Pose2,
    cmd: Twist,
    radius_m: f64,
    horizon_s: f64,
) -> Sweep {
    if ball_hits(cm, pose.x, pose.y, radius_m) {
        return Sweep::InContact;
    }
    let total = cmd.v_mps.abs() * horizon_s;
    if total <= 0.0 {
        return Sweep::Clear;
    }
    let n = ((total / (cm.resolution_m() * 0.5)).ceil() as usize).max(1);
    let h = horizon_s / n as f64;
    let mut p = pose;
    for k in 1..=n {
        let yaw = p.yaw_rad + cmd.w_radps * h / 2.0;
        p.x += cmd.v_mps * yaw.cos() * h;
        p.y += cmd.v_mps * yaw.sin() * h;
        p.yaw_rad += cmd.w_radps * h;
        if ball_hits(cm, p.x, p.y, radius_m) {
            return Sweep::Hit {
                distance_m: cmd.v_mps.abs() * h * k as f64,
            };
        }
    }
    Sweep::Clear
}

/// The largest speed from which the robot still stops `margin_m` before `distance_m` with
/// deceleration `accel_mps2`.
pub fn safe_speed(distance_m: f64, margin_m: f64, accel_mps2: f64) -> f64 {
    (2.0 * accel_mps2 * (distance_m - margin_m).max(0.0)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::CostParams;

    /// A wall at x ∈ [2.0, 2.1) in a 3 m × 2 m map.
    fn wall() -> Costmap {
        let (w, h) = (60, 40);
        let mut occ = vec![false; w * h];
        for r in 0..h {
            occ[r * w + 40] = true;
            occ[r * w + 41] = true;
        }
        Costmap::from_occupancy(
            w,
            h,
            0.05,
            Point2::new(0.0, 0.0),
            occ,
            &CostParams::default(),
        )
    }

    #[test]
    fn driving_at_a_wall_reports_the_distance_to_contact() {
        let cm = wall();
        let cmd = Twist {
            v_mps: 0.5,
            w_radps: 0.0,
        };
        match sweep(&cm, Pose2::new(1.0, 1.0, 0.0), cmd, 0.25, 4.0) {
            Sweep::Hit { distance_m } => {
                assert!((distance_m - 0.75).abs() < 0.03, "{distance_m}")
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            sweep(&cm, Pose2::new(1.0, 1.0, 0.0), cmd, 0.25, 1.0),
            Sweep::Clear
        );
        // Driving away from the wall is clear.
        let away = Twist {
            v_mps: 0.5,
            w_radps: 0.0,
        };
        assert_eq!(
            sweep(
                &cm,
                Pose2::new(1.0, 1.0, std::f64::consts::PI),
                away,
                0.25,
                1.5
            ),
            Sweep::Clear
        );
    }

    #[test]
    fn a_robot_against_the_wall_is_in_contact_and_turning_on_the_spot_is_clear() {
        let cm = wall();
        assert_eq!(
            sweep(&cm, Pose2::new(1.8, 1.0, 0.0), Twist::ZERO, 0.25, 1.0),
            Sweep::InContact
        );
        assert_eq!(
            sweep(
                &cm,
                Pose2::new(1.5, 1.0, 0.0),
                Twist {
                    v_mps: 0.0,
                    w_radps: 1.0
                },
                0.25,
                1.0
            ),
            Sweep::Clear
        );
    }

    #[test]
    fn safe_speed_stops_before_the_margin() {
        assert_eq!(safe_speed(0.1, 0.1, 0.5), 0.0);
        assert!((safe_speed(1.1, 0.1, 0.5) - 1.0).abs() < 1e-12);
    }
}
