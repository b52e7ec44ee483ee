//! Path following: pure pursuit towards a carrot a lookahead distance along the path, rotation in
//! place when the heading error is large, and every command clamped to the embodiment's speed, yaw
//! rate and accelerations (thesis §B.1: the planner obeys the robot's motion limits).

use crate::geometry::{Point2, Pose2, wrap};

/// Motion limits of the base (from the embodiment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    pub max_accel_mps2: f64,
    pub max_yaw_accel_radps2: f64,
}

/// Tracking parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackParams {
    /// Distance of the carrot along the path.
    pub lookahead_m: f64,
    /// Above this heading error the robot turns on the spot.
    pub rotate_in_place_rad: f64,
    /// Proportional gain of the turn-on-the-spot yaw rate, 1/s.
    pub yaw_gain: f64,
}

impl Default for TrackParams {
    fn default() -> Self {
        Self {
            lookahead_m: 0.6,
            rotate_in_place_rad: 50f64.to_radians(),
            yaw_gain: 2.0,
        }
    }
}

/// A planar velocity command in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    pub v_mps: f64,
    pub w_radps: f64,
}

impl Twist {
    pub const ZERO: Twist = Twist {
        v_mps: 0.0,
        w_radps: 0.0,
    };
}

/// Index of the path point closest to `p`, searching forward from `from` (progress never goes
/// back, so a path that passes close to itself is not short-cut).
pub fn closest_index(path: &[Point2], p: Point2, from: usize) -> usize {
    let from = from.min(path.len().saturating_sub(1));
    let mut best = from;
    let mut best_d = f64::INFINITY;
    // A window ahead bounded in length keeps this O(window) per control step.
    let mut along = 0.0;
    for i in from..path.len() {
        if i > from {
            along += path[i - 1].dist(path[i]);
        }
        let d = path[i].dist(p);
        if d < best_d {
            best_d = d;
            best = i;
        }
        if along > 3.0 {
            break;
        }
    }
    best
}

/// Path length from index `i` to the end.
pub fn remaining(path: &[Point2], i: usize) -> f64 {
    path.get(i..)
        .map(|s| s.windows(2).map(|w| w[0].dist(w[1])).sum())
        .unwrap_or(0.0)
}

/// Turns towards `yaw` on the spot.
pub fn rotate_to(pose: Pose2, yaw_rad: f64, p: &TrackParams, lim: &Limits) -> Twist {
    let err = wrap(yaw_rad - pose.yaw_rad);
    Twist {
        v_mps: 0.0,
        w_radps: (p.yaw_gain * err).clamp(-lim.max_yaw_rate_radps, lim.max_yaw_rate_radps),
    }
}

/// The carrot of pure pursuit: the first path point a lookahead along the path from `progress`
/// (or the path's end), pulled back along the path until the straight chord from `here` to it is
/// `clear`. The arc towards a far carrot cuts the corners the path goes round, and near a door
/// jamb or between furniture that corner is an obstacle. Returns the carrot's index and whether
/// its chord is clear (false: not even the nearest path point ahead of the robot is reachable in
/// a straight line; that point is returned, and the robot either creeps on while in contact or
/// backs off).
pub fn carrot(
    path: &[Point2],
    progress: usize,
    here: Point2,
    lookahead_m: f64,
    clear: impl Fn(Point2, Point2) -> bool,
) -> (usize, bool) {
    let last = path.len().saturating_sub(1);
    let progress = progress.min(last);
    let mut k = last;
    let mut along = 0.0;
    for i in progress..path.len() {
        if i > progress {
            along += path[i - 1].dist(path[i]);
        }
        if along >= lookahead_m && path[i].dist(here) >= lookahead_m * 0.5 {
            k = i;
            break;
        }
    }
    loop {
        // A point where the robot already stands is no carrot (pursuit towards it is zero): a
        // robot whose footprint touches mapped cells (a pocket the map sealed round it, a plan
        // along its own trail) would see no clear chord past it and stand still for good.
        let at_robot = k < last && path[k].dist(here) < CARROT_MIN_M;
        if !at_robot && clear(here, path[k]) {
            return (k, true);
        }
        if k == progress || at_robot {
            let ahead = (k..=last)
                .find(|&i| path[i].dist(here) >= CARROT_MIN_M)
                .unwrap_or(last);
            return (ahead, false);
        }
        k -= 1;
    }
}

/// A path point nearer than this to the robot is where it stands (a map cell is 0.05 m).
const CARROT_MIN_M: f64 = 0.03;

/// The command that follows `path` from `pose`; `progress` is the closest point index so far and
/// `clear` tells whether the robot may drive the straight chord between two points (see
/// [`carrot`]). Speed falls so that the robot can stop at the path's end with its deceleration
/// limit.
pub fn track(
    pose: Pose2,
    path: &[Point2],
    progress: usize,
    p: &TrackParams,
    lim: &Limits,
    clear: impl Fn(Point2, Point2) -> bool,
) -> Twist {
    if path.is_empty() {
        return Twist::ZERO;
    }
    let here = pose.point();
    let target = path[carrot(path, progress, here, p.lookahead_m, clear).0];
    let to_go = remaining(path, progress) + path[progress.min(path.len() - 1)].dist(here);
    pursue(pose, target, to_go, p, lim)
}

/// Pure pursuit towards `carrot` with `to_go` metres of path left: turn on the spot above the
/// rotate-in-place heading error, else the arc through the carrot at the speed from which the
/// robot can still stop at the path's end.
pub fn pursue(pose: Pose2, carrot: Point2, to_go: f64, p: &TrackParams, lim: &Limits) -> Twist {
    let here = pose.point();
    let (dx, dy) = (carrot.x - here.x, carrot.y - here.y);
    let dist = dx.hypot(dy);
    if dist < 1e-6 {
        return Twist::ZERO;
    }
    let alpha = wrap(dy.atan2(dx) - pose.yaw_rad);
    if alpha.abs() > p.rotate_in_place_rad {
        return Twist {
            v_mps: 0.0,
            w_radps: (p.yaw_gain * alpha).clamp(-lim.max_yaw_rate_radps, lim.max_yaw_rate_radps),
        };
    }
    let stop_speed = (2.0 * lim.max_accel_mps2 * to_go).sqrt();
    let mut v = lim.max_speed_mps.min(stop_speed) * alpha.cos().max(0.0);
    // Pure pursuit curvature κ = 2 sin α / L (Coulter 1992).
    let kappa = 2.0 * alpha.sin() / dist;
    let mut w = v * kappa;
    if w.abs() > lim.max_yaw_rate_radps {
        let s = lim.max_yaw_rate_radps / w.abs();
        v *= s;
        w *= s;
    }
    Twist {
        v_mps: v,
        w_radps: w,
    }
}

/// `want` limited to the speed and yaw rate bounds and to what the accelerations allow from
/// `prev` within `dt_s`.
pub fn limit(prev: Twist, want: Twist, lim: &Limits, dt_s: f64) -> Twist {
    let v = want.v_mps.clamp(-lim.max_speed_mps, lim.max_speed_mps);
    let w = want
        .w_radps
        .clamp(-lim.max_yaw_rate_radps, lim.max_yaw_rate_radps);
    let dv = lim.max_accel_mps2 * dt_s;
    let dw = lim.max_yaw_accel_radps2 * dt_s;
    Twist {
        v_mps: prev.v_mps + (v - prev.v_mps).clamp(-dv, dv),
        w_radps: prev.w_radps + (w - prev.w_radps).clamp(-dw, dw),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim() -> Limits {
        Limits {
            max_speed_mps: 0.5,
            max_yaw_rate_radps: 1.0,
            max_accel_mps2: 0.5,
            max_yaw_accel_radps2: 2.0,
        }
    }

    fn line(n: usize, step: f64) -> Vec<Point2> {
        (0..n).map(|i| Point2::new(i as f64 * step, 0.0)).collect()
    }

    #[test]
    fn a_straight_path_ahead_drives_at_full_speed_without_turning() {
        let t = track(
            Pose2::new(0.0, 0.0, 0.0),
            &line(100, 0.05),
            0,
            &TrackParams::default(),
            &lim(),
            |_, _| true,
        );
        assert!(
            (t.v_mps - 0.5).abs() < 1e-9 && t.w_radps.abs() < 1e-9,
            "{t:?}"
        );
    }

    #[test]
    fn a_path_behind_turns_on_the_spot_within_the_yaw_rate_limit() {
        let t = track(
            Pose2::new(0.0, 0.0, std::f64::consts::PI),
            &line(100, 0.05),
            0,
            &TrackParams::default(),
            &lim(),
            |_, _| true,
        );
        assert_eq!(t.v_mps, 0.0);
        assert!((t.w_radps.abs() - 1.0).abs() < 1e-9, "{t:?}");
    }

    #[test]
    fn commands_respect_speed_yaw_rate_and_accelerations_at_every_step() {
        let l = lim();
        let dt = 0.05;
        // A sharp left curve: the controller asks for more yaw rate than allowed.
        let path: Vec<Point2> = (0..60)
            .map(|i| {
                let a = i as f64 * 0.05;
                Point2::new(0.3 * a.sin(), 0.3 - 0.3 * a.cos())
            })
            .collect();
        let mut prev = Twist::ZERO;
        let mut pose = Pose2::new(0.0, 0.0, 0.0);
        let mut progress = 0;
        for _ in 0..200 {
            progress = closest_index(&path, pose.point(), progress);
            let want = track(
                pose,
                &path,
                progress,
                &TrackParams::default(),
                &l,
                |_, _| true,
            );
            assert!(want.v_mps.abs() <= l.max_speed_mps + 1e-9);
            assert!(want.w_radps.abs() <= l.max_yaw_rate_radps + 1e-9);
            let cmd = limit(prev, want, &l, dt);
            assert!((cmd.v_mps - prev.v_mps).abs() <= l.max_accel_mps2 * dt + 1e-9);
            assert!((cmd.w_radps - prev.w_radps).abs() <= l.max_yaw_accel_radps2 * dt + 1e-9);
            assert!(cmd.v_mps.abs() <= l.max_speed_mps + 1e-9);
            pose.yaw_rad += cmd.w_radps * dt;
            pose.x += cmd.v_mps * pose.yaw_rad.cos() * dt;
            pose.y += cmd.v_mps * pose.yaw_rad.sin() * dt;
            prev = cmd;
        }
        assert!(
            pose.point().dist(*path.last().unwrap()) < 0.15,
            "ended at {pose:?}"
        );
    }

    #[test]
    fn speed_falls_near_the_end_so_the_robot_can_stop() {
        let path = line(5, 0.05); // 0.2 m left
        let t = track(
            Pose2::new(0.0, 0.0, 0.0),
            &path,
            0,
            &TrackParams::default(),
            &lim(),
            |_, _| true,
        );
        assert!(t.v_mps <= (2.0 * 0.5 * 0.2f64).sqrt() + 1e-9, "{t:?}");
        assert!(t.v_mps > 0.0);
        assert_eq!(
            track(
                Pose2::default(),
                &[],
                0,
                &TrackParams::default(),
                &lim(),
                |_, _| true
            ),
            Twist::ZERO
        );
    }

    #[test]
    fn rotate_to_turns_the_short_way() {
        let t = rotate_to(
            Pose2::new(0.0, 0.0, 3.0),
            -3.0,
            &TrackParams::default(),
            &lim(),
        );
        assert!(t.w_radps > 0.0, "{t:?}");
    }

    #[test]
    fn the_carrot_is_pulled_back_along_the_path_until_its_chord_is_clear() {
        // An L: 1 m east, then north. Chords that cross the inside of the corner are refused.
        let mut path = line(21, 0.05);
        path.extend((1..=20).map(|i| Point2::new(1.0, i as f64 * 0.05)));
        let corner_free = |a: Point2, b: Point2| !(b.y > 0.2 && a.x < 0.9);
        let here = Point2::new(0.7, 0.0);
        let (k, ok) = carrot(&path, 14, here, 0.6, corner_free);
        assert!(ok);
        assert!(path[k].y <= 0.2 && k > 14, "{k}: {:?}", path[k]);
        // Unobstructed, the carrot is a lookahead along the path.
        let (k, ok) = carrot(&path, 14, here, 0.6, |_, _| true);
        assert!(ok && path[k].y > 0.2, "{:?}", path[k]);
        // Nothing reachable in a straight line: the nearest point ahead of the robot, flagged.
        // The nearest, 14, is where the robot stands; its zero-length chord is clear, but a
        // carrot there is no way forward.
        assert_eq!(carrot(&path, 14, here, 0.6, |_, _| false), (15, false));
        let only_standing = |a: Point2, b: Point2| a.dist(b) < 1e-9;
        assert_eq!(carrot(&path, 14, here, 0.6, only_standing), (15, false));
        // A robot 4 cm short of the nearest point has it for carrot.
        assert_eq!(
            carrot(&path, 14, Point2::new(0.66, 0.0), 0.6, |_, _| false),
            (14, false)
        );
    }
}
