//! LiDAR scans into the map (§C.7): returns in the robot-relative height band [−0.4, 1.2] m are
//! obstacles; cells along each beam are explored by ray casting that stops at occupied cells; an
//! optional camera-facing sector filter.
//!
//! Casting every beam from the sensor would visit the cells near the sensor once per beam. Beams
//! are instead cast hierarchically: a beam whose index is a multiple of 2^k (and not of 2^(k+1))
//! starts where beams at spacing 2^(k+1)·Δ stop being under half a cell apart, so each cell is
//! visited about once and the cost follows the area the scan sees, not the beam count.

use crate::counters::Counters;
use crate::map::GlobalMap;
use crate::pose::Rigid;

/// A validated scan's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanGeometry {
    pub angle_min_rad: f32,
    pub angle_increment_rad: f32,
    pub range_min_m: f32,
    pub range_max_m: f32,
}

/// Per-scan reusable buffers.
#[derive(Debug, Default, Clone)]
pub struct ScanScratch {
    /// (end x, end y, range) in map-local metres per kept beam; range 0 = skipped.
    ends: Vec<(f32, f32, f32)>,
}

/// What one scan added.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ScanStats {
    pub hits: usize,
    pub cells_visited: usize,
}

/// Integrates one scan (ranges already length-checked) posed by `pose` (sensor → world), with
/// the floor at `floor_z_m` and the robot heading `heading_rad` for the sector filter.
#[allow(clippy::too_many_arguments)]
pub fn integrate(
    map: &mut GlobalMap,
    g: &ScanGeometry,
    pose: &Rigid,
    ranges: &[f32],
    floor_z_m: f64,
    heading_rad: f64,
    scratch: &mut ScanScratch,
    counters: &mut Counters,
) -> ScanStats {
    let p = *map.params();
    let (ox, oy) = map.origin_m();
    let res = p.resolution_m as f32;
    let inv_res = 1.0 / res;
    let n = map.size();
    let nf = n as f32;
    let sx = (pose.t[0] - ox) as f32;
    let sy = (pose.t[1] - oy) as f32;
    let sector = (p.scan_sector_deg as f64).to_radians();
    let mut stats = ScanStats::default();
    scratch.ends.clear();
    scratch.ends.reserve(ranges.len());

    // Pass 1: endpoints; in-band hits become obstacles before any free ray is cast, so this
    // scan's rays stop at its own hits too.
    for (i, &r) in ranges.iter().enumerate() {
        let valid = r.is_finite() && r >= g.range_min_m && r <= g.range_max_m;
        if !valid {
            if r.is_nan() {
                counters.samples_nan += 1;
            } else if r.is_infinite() {
                counters.samples_infinite += 1;
            } else if r < 0.0 {
                counters.samples_negative += 1;
            } else {
                counters.samples_out_of_range += 1;
            }
            scratch.ends.push((0.0, 0.0, 0.0));
            continue;
        }
        let a = (g.angle_min_rad + i as f32 * g.angle_increment_rad) as f64;
        let (s, c) = a.sin_cos();
        let d = pose.rotate([c * r as f64, s * r as f64, 0.0]);
        if sector > 0.0 {
            let bearing = d[1].atan2(d[0]);
            if crate::depth::wrap(bearing - heading_rad).abs() > sector / 2.0 {
                scratch.ends.push((0.0, 0.0, 0.0));
                continue;
            }
        }
        let (ex, ey) = (sx + d[0] as f32, sy + d[1] as f32);
        let z = (pose.t[2] + d[2] - floor_z_m) as f32;
        let (cf, rf) = (ex * inv_res, ey * inv_res);
        if !(cf >= 0.0 && rf >= 0.0 && cf < nf && rf < nf) {
            counters.points_outside_window += 1;
            scratch.ends.push((0.0, 0.0, 0.0));
            continue;
        }
        if z >= p.scan_band_min_m && z <= p.scan_band_max_m {
            map.mark_occupied(cf as usize, rf as usize);
            stats.hits += 1;
        }
        scratch.ends.push((ex, ey, r));
    }

    // Pass 2: hierarchical free-space rays.
    let inc = g.angle_increment_rad.abs().max(1e-6);
    let levels = (usize::BITS - ranges.len().max(1).leading_zeros()) as usize;
    let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, &(ex, ey, r)) in scratch.ends.iter().enumerate() {
        if r <= 0.0 {
            continue;
        }
        let level = if i == 0 {
            levels
        } else {
            (i.trailing_zeros() as usize).min(levels)
        };
        // Beams at spacing 2^(level+1)·Δ are under half a cell apart out to this radius.
        let start = if level >= levels {
            0.0
        } else {
            0.5 * res / (inc * (1u64 << (level + 1)) as f32)
        };
        if start >= r {
            continue;
        }
        let (ux, uy) = ((ex - sx) / r, (ey - sy) / r);
        let step = res * 0.5;
        let mut s = start;
        while s < r {
            let (cf, rf) = ((sx + ux * s) * inv_res, (sy + uy * s) * inv_res);
            if !(cf >= 0.0 && rf >= 0.0 && cf < nf && rf < nf) {
                break;
            }
            let (c, rr) = (cf as usize, rf as usize);
            let idx = rr * n + c;
            stats.cells_visited += 1;
            if map.occupancy()[idx] != 0 {
                break;
            }
            if map.set_explored_raw(idx) {
                c0 = c0.min(c);
                c1 = c1.max(c);
                r0 = r0.min(rr);
                r1 = r1.max(rr);
            }
            s += step;
        }
    }
    if c0 != usize::MAX {
        map.touch_box(crate::map::CellBox { c0, r0, c1, r1 });
    }
    stats
}
