//! A short history of odometry poses, interpolated at a frame's capture time (thesis §C.7: each
//! depth frame is projected with the pose at which it was taken, not the latest one).

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3};

/// Why no pose is known at a stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PoseLookupError {
    /// No odometry has been received yet.
    #[error("no odometry yet")]
    Empty,
    /// The stamp is older than the oldest pose kept.
    #[error("stamp {stamp_ns} ns is before the pose history (oldest {oldest_ns} ns)")]
    TooOld { stamp_ns: u64, oldest_ns: u64 },
    /// The stamp is newer than the newest pose by more than the tolerance.
    #[error("stamp {stamp_ns} ns is after the newest odometry ({newest_ns} ns) beyond tolerance")]
    TooNew { stamp_ns: u64, newest_ns: u64 },
}

/// Stamped poses in increasing stamp order, bounded in length (oldest dropped first).
#[derive(Debug, Clone)]
pub struct PoseHistory {
    poses: VecDeque<(u64, Isometry3<f64>)>,
    capacity: usize,
}

impl PoseHistory {
    /// An empty history keeping at most `capacity` (≥ 1) poses.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            poses: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Appends a pose; callers guarantee increasing stamps (a stale one is ignored).
    pub fn push(&mut self, stamp_ns: u64, pose: Isometry3<f64>) {
        if self.newest().is_some_and(|(t, _)| stamp_ns <= t) {
            return;
        }
        if self.poses.len() == self.capacity {
            self.poses.pop_front();
        }
        self.poses.push_back((stamp_ns, pose));
    }

    /// Forgets every pose (after a believed relocalisation).
    pub fn clear(&mut self) {
        self.poses.clear();
    }

    /// Poses kept.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// True when no pose is kept.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The newest pose and its stamp.
    pub fn newest(&self) -> Option<(u64, Isometry3<f64>)> {
        self.poses.back().copied()
    }

    /// The pose at `stamp_ns`: interpolated between the two poses around it (linear position,
    /// shortest-arc slerp of the rotation, so yaw wraps correctly at ±π); the newest pose for a
    /// stamp up to `tolerance_ns` after it (zero-order hold, no extrapolation of noisy odometry).
    pub fn at(&self, stamp_ns: u64, tolerance_ns: u64) -> Result<Isometry3<f64>, PoseLookupError> {
        let (&(oldest_ns, _), &(newest_ns, newest)) = match (self.poses.front(), self.poses.back())
        {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(PoseLookupError::Empty),
        };
        if stamp_ns >= newest_ns {
            if stamp_ns - newest_ns <= tolerance_ns {
                return Ok(newest);
            }
            return Err(PoseLookupError::TooNew {
                stamp_ns,
                newest_ns,
            });
        }
        if stamp_ns < oldest_ns {
            return Err(PoseLookupError::TooOld {
                stamp_ns,
                oldest_ns,
            });
        }
        // First pose stamped after `stamp_ns`; it exists since stamp < newest, and i ≥ 1 since
        // stamp ≥ oldest.
        let i = self.poses.partition_point(|(t, _)| *t <= stamp_ns);
        let (t0, p0) = self.poses[i - 1];
        let (t1, p1) = self.poses[i];
        let s = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
        Ok(interpolate(&p0, &p1, s))
    }
}

/// The pose a fraction `s` ∈ [0, 1] of the way from `a` to `b`.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    // nalgebra's slerp flips `b` onto `a`'s hemisphere first: the shortest arc. `try_slerp` only
    // fails for (numerically) opposite rotations, which cannot follow each other in odometry.
    let r = a
        .rotation
        .try_slerp(&b.rotation, s, 1e-9)
        .unwrap_or(if s < 0.5 { a.rotation } else { b.rotation });
    Isometry3::from_parts(Translation3::from(t), r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{planar, yaw_rad};
    use std::f64::consts::PI;

    #[test]
    fn interpolating_between_two_poses_is_linear_in_position_and_yaw() {
        let mut h = PoseHistory::new(8);
        h.push(1_000, planar(0.0, 0.0, 0.0));
        h.push(2_000, planar(2.0, 4.0, 1.0));
        let p = h.at(1_250, 0).unwrap();
        assert!((p.translation.x - 0.5).abs() < 1e-12);
        assert!((p.translation.y - 1.0).abs() < 1e-12);
        assert!((yaw_rad(&p) - 0.25).abs() < 1e-9);
        // The end points themselves are exact.
        assert!((h.at(1_000, 0).unwrap().translation.x).abs() < 1e-12);
        assert!((h.at(2_000, 0).unwrap().translation.x - 2.0).abs() < 1e-12);
    }

    #[test]
    fn yaw_interpolates_across_the_wrap_at_plus_minus_pi_along_the_short_arc() {
        let mut h = PoseHistory::new(8);
        h.push(0, planar(0.0, 0.0, PI - 0.1));
        h.push(100, planar(0.0, 0.0, -PI + 0.1));
        let mid = yaw_rad(&h.at(50, 0).unwrap());
        // Half-way along the 0.2 rad short arc is ±π, not 0 (the long way round).
        assert!((mid.abs() - PI).abs() < 1e-9, "{mid}");
        let quarter = yaw_rad(&h.at(25, 0).unwrap());
        assert!((quarter - (PI - 0.05)).abs() < 1e-9, "{quarter}");
    }

    #[test]
    fn out_of_range_requests_are_errors_except_within_the_tolerance_after_the_newest() {
        let mut h = PoseHistory::new(8);
        assert_eq!(h.at(5, 10), Err(PoseLookupError::Empty));
        h.push(100, planar(0.0, 0.0, 0.0));
        h.push(200, planar(1.0, 0.0, 0.0));
        assert!(matches!(h.at(99, 10), Err(PoseLookupError::TooOld { .. })));
        assert!((h.at(210, 10).unwrap().translation.x - 1.0).abs() < 1e-12);
        assert!(matches!(h.at(211, 10), Err(PoseLookupError::TooNew { .. })));
    }

    #[test]
    fn the_history_is_bounded_and_ignores_stale_poses() {
        let mut h = PoseHistory::new(3);
        for i in 1..=5u64 {
            h.push(i * 10, planar(i as f64, 0.0, 0.0));
        }
        h.push(45, planar(-1.0, 0.0, 0.0));
        assert_eq!(h.len(), 3);
        assert!(matches!(h.at(25, 0), Err(PoseLookupError::TooOld { .. })));
        assert!((h.at(45, 0).unwrap().translation.x - 4.5).abs() < 1e-12);
    }
}
