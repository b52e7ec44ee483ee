//! Depth frames into the map (§C.2): range filter, depth-column completion, back-projection with
//! the camera pose, height bands, and near-field floor completion.
//!
//! The cost is one pass over the pixels plus the cells the frame touches; nothing scales with the
//! map size.

use crate::counters::Counters;
use crate::map::{CellBox, GlobalMap};
use crate::pose::Rigid;

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Copies `src` into `dst`, keeping depths in `[min, max]` and zeroing the rest (invalid),
/// counting NaN, infinite, negative and out-of-range samples.
pub fn filter_depth(src: &[f32], dst: &mut Vec<f32>, min: f32, max: f32, c: &mut Counters) {
    dst.clear();
    dst.resize(src.len(), 0.0);
    let (mut nan, mut inf, mut neg, mut out) = (0u64, 0u64, 0u64, 0u64);
    // Branch-free in chunks (the classification vectorises); per-chunk u32 counts cannot
    // overflow.
    for (s, o) in src.chunks(4096).zip(dst.chunks_mut(4096)) {
        let (mut n1, mut n2, mut n3, mut n4) = (0u32, 0u32, 0u32, 0u32);
        for (&d, o) in s.iter().zip(o.iter_mut()) {
            let ok = d >= min && d <= max;
            *o = if ok { d } else { 0.0 };
            let finite = d.is_finite();
            n1 += d.is_nan() as u32;
            n2 += d.is_infinite() as u32;
            n3 += (finite && d < 0.0) as u32;
            n4 += (!ok && finite && d > 0.0) as u32;
        }
        nan += n1 as u64;
        inf += n2 as u64;
        neg += n3 as u64;
        out += n4 as u64;
    }
    c.samples_nan += nan;
    c.samples_infinite += inf;
    c.samples_negative += neg;
    c.samples_out_of_range += out;
}

/// Depth-column completion (§C.2): each column is scanned from the bottom row up to the image
/// midpoint; where the pixel above is valid foreground (d > `fg_min`) but closer than the current
/// pixel by more than `jump`, the contiguous run of farther pixels from here downwards is
/// overwritten with the foreground depth, so background seen through a hole under a thin
/// structure does not turn into false free space. Invalid pixels are 0 and end a run.
pub fn complete_columns(depth: &mut [f32], w: usize, h: usize, fg_min: f32, jump: f32) {
    if h < 2 || w == 0 {
        return;
    }
    let mid = h / 2;
    for v in (mid.max(1)..h).rev() {
        // Edges are rare: find them with a branch-light pass over the two rows, fill runs after.
        let (upper, lower) = depth[(v - 1) * w..(v + 1) * w].split_at(w);
        // An or-fold over the whole rows (no early exit) vectorises.
        let any = upper.iter().zip(lower).fold(false, |any, (&above, &here)| {
            any | ((above > fg_min) & (here > 0.0) & (above < here - jump))
        });
        if !any {
            continue;
        }
        for u in 0..w {
            let above = depth[(v - 1) * w + u];
            let here = depth[v * w + u];
            if above > fg_min && here > 0.0 && above < here - jump {
                let mut k = v;
                while k < h {
                    let d = &mut depth[k * w + u];
                    if *d > above {
                        *d = above;
                        k += 1;
                    } else {
                        break;
                    }
                }
            }
        }
    }
}

/// Per-frame reusable buffers.
#[derive(Debug, Default, Clone)]
pub struct DepthScratch {
    depth: Vec<f32>,
    near: Vec<f32>,
    /// Per image column: the rotated column offset of the viewing ray (x, y, z).
    col_x: Vec<f32>,
    col_y: Vec<f32>,
    col_z: Vec<f32>,
    /// Per image column: the nearest in-window point within the near-field reach (squared
    /// horizontal distance, offset from the camera).
    near_d2: Vec<f32>,
    near_dx: Vec<f32>,
    near_dy: Vec<f32>,
    /// Cell codes of the current and the previous image row.
    codes: Vec<u32>,
    above: Vec<u32>,
}

/// What one frame added.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct DepthStats {
    pub floor_points: usize,
    pub obstacle_points: usize,
    pub near_bins_filled: usize,
}

/// Row code before the first written pixel of a row.
const SKIP: u32 = u32::MAX;
/// Row code flag of an obstacle pixel (cell indices stay below 2³¹: windows up to 46 340²).
const OBSTACLE_BIT: u32 = 1 << 31;

/// Integrates one validated depth frame (`depth` already length-checked) posed by `pose`
/// (optical frame → world), with the floor at world height `floor_z_m` (h₀).
///
/// Column rays are rotated once per frame and the buffers are reused, so a frame allocates
/// nothing. Cells are indexed in 32-bit integers. An obstacle pixel whose cell equals the
/// previous pixel's in its row, or the pixel's above it, marks nothing: at 0.05 m cells and at
/// most 4.9 m range a 640-pixel, 79° row puts 4 to 20 neighbouring pixels into one cell, and a
/// wall column repeats its cell for up to a few hundred rows. A floor pixel just stores its
/// explored byte (cheaper than the test). Pixels beyond the near-field reach skip its test.
/// Marking a cell is idempotent, so the map is exactly the one the per-pixel update gives
/// ([`crate::reference::depth_integrate`], checked by the tests).
pub fn integrate(
    map: &mut GlobalMap,
    k: &Intrinsics,
    pose: &Rigid,
    depth: &[f32],
    floor_z_m: f64,
    scratch: &mut DepthScratch,
    counters: &mut Counters,
) -> DepthStats {
    let p = *map.params();
    filter_depth(
        depth,
        &mut scratch.depth,
        p.depth_min_m,
        p.depth_max_m,
        counters,
    );
    let (w, h) = (k.width, k.height);
    complete_columns(
        &mut scratch.depth,
        w,
        h,
        p.column_foreground_min_m,
        p.column_jump_m,
    );

    // Back-projection in map-local metres (f32 keeps the hot loop narrow; local coordinates
    // stay below 70 m, so f32 resolves well under a millimetre).
    let (ox, oy) = map.origin_m();
    let t = [
        (pose.t[0] - ox) as f32,
        (pose.t[1] - oy) as f32,
        (pose.t[2] - floor_z_m) as f32,
    ];
    let s = &mut *scratch;
    s.col_x.clear();
    s.col_y.clear();
    s.col_z.clear();
    for u in 0..w {
        let a = pose.rotate([(u as f64 + 0.5 - k.cx) / k.fx, 0.0, 0.0]);
        s.col_x.push(a[0] as f32);
        s.col_y.push(a[1] as f32);
        s.col_z.push(a[2] as f32);
    }
    s.near_d2.clear();
    s.near_d2.resize(w, f32::INFINITY);
    s.near_dx.clear();
    s.near_dx.resize(w, 0.0);
    s.near_dy.clear();
    s.near_dy.resize(w, 0.0);
    let inv_res = (1.0 / p.resolution_m) as f32;
    let n = map.size();
    let nf = n as f32;
    let floor_top = p.floor_band_m;
    let obst_top = p.obstacle_top_m;

    // Near-field bins over the horizontal field of view, relative to the optical-axis heading.
    let hfov = 2.0 * ((w as f64 / 2.0) / k.fx).atan();
    let bin = (p.near_bin_deg as f64).to_radians();
    let bins = ((hfov / bin).ceil() as usize).max(1);
    let heading = pose.heading_of_axis(2);
    s.near.clear();
    s.near.resize(bins, f32::INFINITY);
    let near2 = p.near_max_m * p.near_max_m;
    // Horizontal offsets of the viewing rays: column u adds xₙ(u) · a to the row's offset
    // (h_row), so |h_row + xₙ · a|, a quadratic in xₙ, has its minimum over the row's columns in
    // closed form. A pixel deeper than near reach over that minimum lies beyond the near field
    // and skips its test; the 0.1 % margin covers the f32 rounding of the per-pixel offsets.
    let a = pose.rotate([1.0, 0.0, 0.0]);
    let (a0, a1) = (a[0], a[1]);
    let a2 = a0 * a0 + a1 * a1;
    let (xn_lo, xn_hi) = ((0.5 - k.cx) / k.fx, (w as f64 - 0.5 - k.cx) / k.fx);
    let near_depth = |h: [f64; 3]| -> f32 {
        let xn = if a2 > 0.0 {
            (-(h[0] * a0 + h[1] * a1) / a2).clamp(xn_lo, xn_hi)
        } else {
            0.0
        };
        let m = (h[0] + xn * a0).hypot(h[1] + xn * a1);
        if m > 0.0 {
            (p.near_max_m as f64 / m * 1.001) as f32
        } else {
            f32::INFINITY
        }
    };

    let mut stats = DepthStats::default();
    let mut bbox: Option<CellBox> = None;
    let mut outside = 0u64;
    s.codes.clear();
    s.codes.resize(w, SKIP);
    s.above.clear();
    s.above.resize(w, SKIP);
    let n32 = n as u32;
    for v in 0..h {
        let r = pose.rotate([0.0, (v as f64 + 0.5 - k.cy) / k.fy, 1.0]);
        let near_d = near_depth(r);
        let r = [r[0] as f32, r[1] as f32, r[2] as f32];
        let row = &s.depth[v * w..(v + 1) * w];
        let (cx, cy, cz) = (&s.col_x[..w], &s.col_y[..w], &s.col_z[..w]);
        let (nd2, ndx, ndy) = (
            &mut s.near_d2[..w],
            &mut s.near_dx[..w],
            &mut s.near_dy[..w],
        );
        let (codes, above) = (&mut s.codes[..w], &s.above[..w]);
        let (mut rc0, mut rc1, mut rr0, mut rr1) = (u32::MAX, 0u32, u32::MAX, 0u32);
        let (mut floor_points, mut obstacle_points) = (0u32, 0u32);
        let mut last = SKIP;
        for u in 0..w {
            codes[u] = SKIP;
            let d = row[u];
            if d <= 0.0 {
                continue;
            }
            let z = t[2] + d * (r[2] + cz[u]);
            let floor = z < floor_top;
            if !floor && z >= obst_top {
                continue;
            }
            let x = t[0] + d * (r[0] + cx[u]);
            let y = t[1] + d * (r[1] + cy[u]);
            let (cf, rf) = (x * inv_res, y * inv_res);
            if !(cf >= 0.0 && rf >= 0.0 && cf < nf && rf < nf) {
                outside += 1;
                continue;
            }
            // In [0, n) here: the 32-bit conversion is exact and far cheaper than a
            // saturating one to usize.
            let (c, rr) = (cf as i32 as u32, rf as i32 as u32);
            let code = (rr * n32 + c) | if floor { 0 } else { OBSTACLE_BIT };
            codes[u] = code;
            floor_points += floor as u32;
            obstacle_points += !floor as u32;
            if floor {
                // One byte store: cheaper than the unpredictable test of whether this pixel's
                // cell is its neighbour's.
                map.set_explored_raw((rr * n32 + c) as usize);
                rc0 = rc0.min(c);
                rc1 = rc1.max(c);
                rr0 = rr0.min(rr);
                rr1 = rr1.max(rr);
            } else if code != last && code != above[u] {
                // A run of pixels in one cell, or a cell the pixel above already marked, marks
                // nothing.
                map.mark_occupied(c as usize, rr as usize);
            }
            last = code;
            if d > near_d {
                continue;
            }
            let (dx, dy) = (x - t[0], y - t[1]);
            let d2 = dx * dx + dy * dy;
            if d2 <= near2 && d2 < nd2[u] {
                nd2[u] = d2;
                ndx[u] = dx;
                ndy[u] = dy;
            }
        }
        stats.floor_points += floor_points as usize;
        stats.obstacle_points += obstacle_points as usize;
        if rc0 != u32::MAX {
            let b = CellBox {
                c0: rc0 as usize,
                r0: rr0 as usize,
                c1: rc1 as usize,
                r1: rr1 as usize,
            };
            bbox = Some(bbox.map_or(b, |o| o.union(b)));
        }
        std::mem::swap(&mut s.codes, &mut s.above);
    }
    counters.points_outside_window += outside;
    if let Some(b) = bbox {
        map.touch_box(b);
    }

    // Near-field floor completion (§C.2): per 3° bearing bin, the nearest floor or obstacle point
    // within 2.0 m; the cells between the camera and it are explored. Occupancy is untouched.
    // Binned by bearing once per column (an atan2 per near pixel would cost more than the
    // back-projection itself); a bin's nearest point is its column's nearest unless that column
    // straddles a bin edge.
    for ((&d2, &dx), &dy) in s.near_d2.iter().zip(&s.near_dx).zip(&s.near_dy) {
        if !d2.is_finite() {
            continue;
        }
        let rel = wrap((dy as f64).atan2(dx as f64) - heading) + hfov / 2.0;
        if !(0.0..hfov).contains(&rel) {
            continue;
        }
        let b = ((rel / bin) as usize).min(bins - 1);
        let d = d2.sqrt();
        if d < s.near[b] {
            s.near[b] = d;
        }
    }
    let res = p.resolution_m as f32;
    let half_step = res * 0.5;
    for (b, &reach) in s.near.iter().enumerate() {
        if !reach.is_finite() {
            continue;
        }
        stats.near_bins_filled += 1;
        let a0 = heading - hfov / 2.0 + b as f64 * bin;
        let a1 = (a0 + bin).min(heading + hfov / 2.0);
        // Sub-rays close enough that neighbours are under half a cell apart at `reach`.
        let rays = (((a1 - a0) as f32 * reach / half_step).ceil() as usize).max(1);
        let steps = (reach / half_step) as usize;
        for i in 0..=rays {
            let a = a0 + (a1 - a0) * i as f64 / rays as f64;
            let (s, c) = (a.sin() as f32, a.cos() as f32);
            for j in 0..steps {
                let rr = j as f32 * half_step;
                let (cf, rf) = ((t[0] + c * rr) * inv_res, (t[1] + s * rr) * inv_res);
                if cf >= 0.0 && rf >= 0.0 && cf < nf && rf < nf {
                    map.mark_explored(cf as usize, rf as usize);
                }
            }
        }
    }
    stats
}

/// An angle wrapped to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hole_under_a_foreground_edge_is_filled_with_the_foreground_depth() {
        // One column, 8 rows, row 0 at the top. Rows 4..=7 are the lower half. Row 4 is a table
        // edge at 1.0 m; rows 5 and 6 show the wall behind at 3.0 m; row 7 is floor at 0.9 m.
        let mut d = vec![2.0, 2.0, 2.0, 2.0, 1.0, 3.0, 3.0, 0.9];
        complete_columns(&mut d, 1, 8, 0.58, 0.08);
        assert_eq!(d, vec![2.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0, 0.9]);
    }

    #[test]
    fn column_completion_ignores_small_steps_close_foreground_and_the_upper_half() {
        // Step of 0.05 m (< 0.08) is kept.
        let mut d = vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.05, 1.05, 1.05];
        let before = d.clone();
        complete_columns(&mut d, 1, 8, 0.58, 0.08);
        assert_eq!(d, before);
        // Foreground at 0.5 m (not > 0.58) is not trusted.
        let mut d = vec![1.0, 1.0, 1.0, 1.0, 0.5, 3.0, 3.0, 3.0];
        let before = d.clone();
        complete_columns(&mut d, 1, 8, 0.58, 0.08);
        assert_eq!(d, before);
        // An edge in the upper half (row 1 above row 2) is above the midpoint and not scanned.
        let mut d = vec![3.0, 1.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0];
        let before = d.clone();
        complete_columns(&mut d, 1, 8, 0.58, 0.08);
        assert_eq!(d, before);
    }

    #[test]
    fn filtering_zeroes_and_counts_nan_infinite_negative_and_out_of_range_depths() {
        let mut c = Counters::default();
        let mut out = Vec::new();
        let src = [1.0, f32::NAN, f32::INFINITY, -2.0, 0.3, 6.0, 0.0, 4.9];
        filter_depth(&src, &mut out, 0.51, 4.9, &mut c);
        assert_eq!(out, vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.9]);
        assert_eq!(
            (
                c.samples_nan,
                c.samples_infinite,
                c.samples_negative,
                c.samples_out_of_range
            ),
            (1, 1, 1, 2)
        );
    }
}
