//! LiDAR scans into the map (§C.7): returns in the robot-relative height band [−0.4, 1.2] m are
//! obstacles; cells along each beam are explored by ray casting that stops at occupied cells; an
//! optional camera-facing sector filter, and a sector outside which beams map obstacles but explore
//! nothing.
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
    /// Distinct cells along the rays (consecutive samples in one cell count once).
    pub cells_visited: usize,
}

/// Beams between exact `sin_cos` anchors of the direction recurrence: the rotation by one
/// increment is applied at most this many times in a row, so the f64 error stays below 1e-13 rad.
const ANCHOR_EVERY: usize = 64;
/// Fixed-point fraction bits of the ray marcher: positions in cells · 2³² in an i64 (windows up
/// to 2³¹ cells a side), so a 1000-step ray drifts by under 1e-6 cells.
const FRAC_BITS: u32 = 32;

/// Integrates one scan (ranges already length-checked) posed by `pose` (sensor → world), with
/// the floor at `floor_z_m` and the robot heading `heading_rad` for the sector filter.
///
/// Beam directions come from a rotation recurrence re-anchored every [`ANCHOR_EVERY`] beams
/// (one `sin_cos` per 64 beams, not per beam); rays march in integer fixed point at the same
/// half-cell step as [`crate::reference::scan_integrate`], with no data-dependent branch for a
/// sample that repeats the last cell. The cells equal the reference's except where a sample
/// lies within micrometres of a cell edge (tested: a few cells, each next to its twin).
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
    let explore_sector = (p.scan_explore_sector_deg as f64).to_radians();
    let mut stats = ScanStats::default();
    scratch.ends.clear();
    scratch.ends.reserve(ranges.len());

    // Beam i in the sensor plane is (cos aᵢ, sin aᵢ, 0); in the world it is
    // cos aᵢ · R[:,0] + sin aᵢ · R[:,1].
    let col = |j: usize| [pose.rot[0][j], pose.rot[1][j], pose.rot[2][j]];
    let (e0, e1) = (col(0), col(1));
    let a_min = g.angle_min_rad as f64;
    let inc = g.angle_increment_rad as f64;
    let (s_inc, c_inc) = inc.sin_cos();
    let (mut s, mut c) = (0.0f64, 1.0f64);
    let (mut nan, mut inf, mut neg, mut out_of_range, mut outside) = (0u64, 0, 0, 0, 0);

    // Pass 1: endpoints; in-band hits become obstacles before any free ray is cast, so this
    // scan's rays stop at its own hits too.
    for (i, &r) in ranges.iter().enumerate() {
        if i % ANCHOR_EVERY == 0 {
            (s, c) = (a_min + i as f64 * inc).sin_cos();
        } else {
            (s, c) = (s * c_inc + c * s_inc, c * c_inc - s * s_inc);
        }
        let valid = r.is_finite() && r >= g.range_min_m && r <= g.range_max_m;
        if !valid {
            if r.is_nan() {
                nan += 1;
            } else if r.is_infinite() {
                inf += 1;
            } else if r < 0.0 {
                neg += 1;
            } else {
                out_of_range += 1;
            }
            scratch.ends.push((0.0, 0.0, 0.0));
            continue;
        }
        let rf64 = r as f64;
        let d = [
            rf64 * (c * e0[0] + s * e1[0]),
            rf64 * (c * e0[1] + s * e1[1]),
            rf64 * (c * e0[2] + s * e1[2]),
        ];
        if sector > 0.0 {
            let bearing = d[1].atan2(d[0]);
            if crate::depth::wrap(bearing - heading_rad).abs() > sector / 2.0 {
                scratch.ends.push((0.0, 0.0, 0.0));
                continue;
            }
        }
        let explores = explore_sector <= 0.0
            || crate::depth::wrap(d[1].atan2(d[0]) - heading_rad).abs() <= explore_sector / 2.0;
        let (ex, ey) = (sx + d[0] as f32, sy + d[1] as f32);
        let z = (pose.t[2] + d[2] - floor_z_m) as f32;
        let (cf, rf) = (ex * inv_res, ey * inv_res);
        if !(cf >= 0.0 && rf >= 0.0 && cf < nf && rf < nf) {
            outside += 1;
            scratch.ends.push((0.0, 0.0, 0.0));
            continue;
        }
        if z >= p.scan_band_min_m && z <= p.scan_band_max_m {
            map.mark_occupied(cf as usize, rf as usize);
            stats.hits += 1;
        }
        // Range 0: pass 2 casts no free-space ray along this beam.
        scratch.ends.push((ex, ey, if explores { r } else { 0.0 }));
    }
    counters.samples_nan += nan;
    counters.samples_infinite += inf;
    counters.samples_negative += neg;
    counters.samples_out_of_range += out_of_range;
    counters.points_outside_window += outside;

    // Pass 2: hierarchical free-space rays.
    let inc = g.angle_increment_rad.abs().max(1e-6);
    let levels = (usize::BITS - ranges.len().max(1).leading_zeros()) as usize;
    let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
    let one = (1i64 << FRAC_BITS) as f64;
    let limit = (n as i64) << FRAC_BITS;
    let half_step_cells = 0.5f64;
    let (occ, exp) = map.layers_mut();
    let mut visited = 0usize;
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
        // Samples at start + k·step for k < ceil((r − start) / step), as the float marcher.
        let samples = ((r - start) / (res * 0.5)).ceil() as usize;
        let fx = |v: f64| (v * one).round() as i64;
        let mut px = fx(((sx + ux * start) * inv_res) as f64);
        let mut py = fx(((sy + uy * start) * inv_res) as f64);
        let (dx, dy) = (
            fx(ux as f64 * half_step_cells),
            fx(uy as f64 * half_step_cells),
        );
        let mut last = usize::MAX;
        for _ in 0..samples {
            if px < 0 || py < 0 || px >= limit || py >= limit {
                break;
            }
            let (c, rr) = ((px >> FRAC_BITS) as usize, (py >> FRAC_BITS) as usize);
            px += dx;
            py += dy;
            let idx = rr * n + c;
            // A repeat of the last cell (every other sample at half-cell steps) is counted
            // without a branch: it was not occupied and is explored already, so the tests below
            // fall through for it.
            visited += (idx != last) as usize;
            last = idx;
            if occ[idx] != 0 {
                break;
            }
            if exp[idx] == 0 {
                exp[idx] = 1;
                c0 = c0.min(c);
                c1 = c1.max(c);
                r0 = r0.min(rr);
                r1 = r1.max(rr);
            }
        }
    }
    stats.cells_visited = visited;
    if c0 != usize::MAX {
        map.touch_box(crate::map::CellBox { c0, r0, c1, r1 });
    }
    stats
}
