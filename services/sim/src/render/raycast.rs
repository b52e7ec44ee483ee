//! 2-D ray queries against the floor plan (grid DDA) and object footprints (slab test).

use crate::world::{Cell, FloorPlan, Object};

/// Distance along the unit direction (dx, dy) from (x, y) to the first non-free cell, or `None`
/// within `max_m`. Unknown cells block like walls: nothing is seen through unmapped space.
pub fn wall_distance(
    plan: &FloorPlan,
    x: f64,
    y: f64,
    dx: f64,
    dy: f64,
    max_m: f64,
) -> Option<f64> {
    let res = plan.resolution_m;
    let gx = (x - plan.origin_x_m) / res;
    let gy = (y - plan.origin_y_m) / res;
    let (mut c, mut r) = (gx.floor() as i64, gy.floor() as i64);
    if plan.get(c, r) != Cell::Free {
        return Some(0.0);
    }
    let step_c = if dx > 0.0 { 1 } else { -1 };
    let step_r = if dy > 0.0 { 1 } else { -1 };
    // Ray parameter (in cells) to the next vertical / horizontal cell boundary, and per cell.
    let t_delta_c = if dx != 0.0 {
        (1.0 / dx).abs()
    } else {
        f64::INFINITY
    };
    let t_delta_r = if dy != 0.0 {
        (1.0 / dy).abs()
    } else {
        f64::INFINITY
    };
    let mut t_max_c = if dx > 0.0 {
        (c as f64 + 1.0 - gx) * t_delta_c
    } else if dx < 0.0 {
        (gx - c as f64) * t_delta_c
    } else {
        f64::INFINITY
    };
    let mut t_max_r = if dy > 0.0 {
        (r as f64 + 1.0 - gy) * t_delta_r
    } else if dy < 0.0 {
        (gy - r as f64) * t_delta_r
    } else {
        f64::INFINITY
    };
    let max_cells = max_m / res;
    loop {
        let t = if t_max_c < t_max_r {
            c += step_c;
            let t = t_max_c;
            t_max_c += t_delta_c;
            t
        } else {
            r += step_r;
            let t = t_max_r;
            t_max_r += t_delta_r;
            t
        };
        if t > max_cells {
            return None;
        }
        if plan.get(c, r) != Cell::Free {
            return Some(t * res);
        }
    }
}

/// Entry and exit parameters of the ray p + t·d (d need not be unit) through an object's footprint,
/// or `None` if it misses or lies behind.
pub fn footprint_hit(o: &Object, x: f64, y: f64, dx: f64, dy: f64) -> Option<(f64, f64)> {
    let (s, c) = o.yaw_rad.sin_cos();
    // Into the object's frame: local x = depth axis, local y = length axis.
    let (px, py) = (x - o.x_m, y - o.y_m);
    let (lx, ly) = (c * px + s * py, -s * px + c * py);
    let (ldx, ldy) = (c * dx + s * dy, -s * dx + c * dy);
    let (hx, hy) = (o.size_m[1] / 2.0, o.size_m[0] / 2.0);
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for (p, d, h) in [(lx, ldx, hx), (ly, ldy, hy)] {
        if d.abs() < 1e-12 {
            if p.abs() > h {
                return None;
            }
        } else {
            let (a, b) = ((-h - p) / d, (h - p) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1 && t1 > 0.0).then_some((t0.max(0.0), t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room() -> FloorPlan {
        // 4 m × 4 m free, walls on the border.
        let mut p = FloorPlan::new(80, 80, 0.05, Cell::Free);
        for i in 0..80 {
            p.set(i, 0, Cell::Occupied);
            p.set(i, 79, Cell::Occupied);
            p.set(0, i, Cell::Occupied);
            p.set(79, i, Cell::Occupied);
        }
        p
    }

    #[test]
    fn a_ray_hits_the_wall_at_its_distance() {
        let p = room();
        let d = wall_distance(&p, 2.0, 2.0, 1.0, 0.0, 10.0).unwrap();
        assert!((d - 1.95).abs() < 1e-9, "{d}"); // wall cell 79 starts at x = 3.95
        let diag = wall_distance(&p, 2.0, 2.0, 0.6, 0.8, 10.0).unwrap();
        assert!((1.9..2.5).contains(&diag), "{diag}");
        assert!(
            wall_distance(&p, 2.0, 2.0, 1.0, 0.0, 1.0).is_none(),
            "beyond the range"
        );
    }

    #[test]
    fn a_ray_through_a_rotated_box_enters_and_leaves_it() {
        let o = Object {
            id: 0,
            category: "table".into(),
            room: 1,
            x_m: 3.0,
            y_m: 0.0,
            z_m: 0.0,
            yaw_rad: std::f64::consts::FRAC_PI_2,
            size_m: [2.0, 1.0, 0.75],
            colour: "brown".into(),
            material: "wood".into(),
            supported_by: None,
            against_stats: false,
        };
        // Rotated 90°: the 2 m side runs along world x.
        let (t0, t1) = footprint_hit(&o, 0.0, 0.0, 1.0, 0.0).unwrap();
        assert!(
            (t0 - 2.0).abs() < 1e-9 && (t1 - 4.0).abs() < 1e-9,
            "{t0} {t1}"
        );
        assert!(footprint_hit(&o, 0.0, 2.0, 1.0, 0.0).is_none());
        assert!(
            footprint_hit(&o, 0.0, 0.0, -1.0, 0.0).is_none(),
            "behind the ray"
        );
    }
}
