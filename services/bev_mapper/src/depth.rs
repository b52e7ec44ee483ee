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
    // Every element is overwritten below: resizing without clearing keeps a steady frame size
    // from zero-filling the buffer first.
    dst.resize(src.len(), 0.0);
    // Like `project_row`: an AVX2 build of the same loop where the CPU has it.
    #[cfg(target_arch = "x86_64")]
    let n = if std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        fn avx2(src: &[f32], dst: &mut [f32], min: f32, max: f32) -> [u64; 4] {
            classify(src, dst, min, max)
        }
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { avx2(src, dst, min, max) }
    } else {
        classify(src, dst, min, max)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let n = classify(src, dst, min, max);
    c.samples_nan += n[0];
    c.samples_infinite += n[1];
    c.samples_negative += n[2];
    c.samples_out_of_range += n[3];
}

/// The range filter of [`filter_depth`]; returns the NaN, infinite, negative and out-of-range
/// counts.
#[inline(always)]
fn classify(src: &[f32], dst: &mut [f32], min: f32, max: f32) -> [u64; 4] {
    let mut n = [0u64; 4];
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
        n[0] += n1 as u64;
        n[1] += n2 as u64;
        n[2] += n3 as u64;
        n[3] += n4 as u64;
    }
    n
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
    /// Cells of obstacle pixels that are not repeats, marked at the end of the frame.
    new_obstacles: Vec<u32>,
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
    s.new_obstacles.clear();
    for v in 0..h {
        let r = pose.rotate([0.0, (v as f64 + 0.5 - k.cy) / k.fy, 1.0]);
        let ray = RowRay {
            t,
            r: [r[0] as f32, r[1] as f32, r[2] as f32],
            inv_res,
            n: n as u32,
            floor_top,
            obst_top,
            near_d: near_depth(r),
            near2,
        };
        let sums = project_row(
            &ray,
            &s.depth[v * w..(v + 1) * w],
            [&s.col_x, &s.col_y, &s.col_z],
            &mut s.codes,
            [&mut s.near_d2, &mut s.near_dx, &mut s.near_dy],
        );
        outside += sums.outside as u64;
        stats.floor_points += sums.floor as usize;
        stats.obstacle_points += sums.obstacle as usize;
        if sums.c0 != u32::MAX {
            let b = CellBox {
                c0: sums.c0 as usize,
                r0: sums.r0 as usize,
                c1: sums.c1 as usize,
                r1: sums.r1 as usize,
            };
            bbox = Some(bbox.map_or(b, |o| o.union(b)));
        }
        // The writes, in pixel order. A floor pixel just stores its explored byte (cheaper
        // than the unpredictable test of whether its cell is its neighbour's); an obstacle
        // pixel in the cell of the previous written pixel of its row, or of the pixel above,
        // marks nothing.
        let (_, explored) = map.layers_mut();
        let mut last = SKIP;
        for (&code, &above) in s.codes[..w].iter().zip(&s.above[..w]) {
            if code == SKIP {
                continue;
            }
            if code & OBSTACLE_BIT == 0 {
                explored[code as usize] = 1;
            } else if code != last && code != above {
                s.new_obstacles.push(code & !OBSTACLE_BIT);
            }
            last = code;
        }
        std::mem::swap(&mut s.codes, &mut s.above);
    }
    // Occupancy marks are idempotent and order-free, so they wait for the end of the frame.
    let n32 = n as u32;
    for &i in &s.new_obstacles {
        map.mark_occupied((i % n32) as usize, (i / n32) as usize);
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

/// The back-projection constants of one image row: camera position in map-local metres (z
/// above the floor), the row's rotated ray offset, and the bands and limits of [`integrate`].
struct RowRay {
    t: [f32; 3],
    r: [f32; 3],
    inv_res: f32,
    n: u32,
    floor_top: f32,
    obst_top: f32,
    /// Depth beyond which no pixel of the row lies within the near-field reach.
    near_d: f32,
    near2: f32,
}

/// What [`project_row`] counted; `c0..=c1`, `r0..=r1` bound the row's floor cells (`c0 ==
/// u32::MAX` when it has none).
struct RowSums {
    floor: u32,
    obstacle: u32,
    outside: u32,
    c0: u32,
    c1: u32,
    r0: u32,
    r1: u32,
}

/// Back-projects one row into cell codes (`SKIP`, a floor cell index, or an obstacle cell index
/// with [`OBSTACLE_BIT`]) and folds its pixels into the per-column nearest near-field points.
///
/// Branch-free on purpose: every pixel computes every quantity and the outcome is selected, so
/// the loop vectorises (the data-dependent writes into the map are a separate, cheap pass).
///
/// On x86-64 the body is also compiled for AVX2 and chosen at run time where the CPU has it:
/// baseline x86-64 (SSE2) lacks the 32-bit multiply, min and blend the loop needs and the
/// compiler keeps it scalar there, while AVX2 runs 8 pixels at a time. Results are bit-identical
/// (no fused multiply-adds are formed). aarch64 has NEON as its baseline and needs no variant.
fn project_row(
    k: &RowRay,
    row: &[f32],
    col: [&[f32]; 3],
    codes: &mut [u32],
    near: [&mut [f32]; 3],
) -> RowSums {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        fn avx2(
            k: &RowRay,
            row: &[f32],
            col: [&[f32]; 3],
            codes: &mut [u32],
            near: [&mut [f32]; 3],
        ) -> RowSums {
            project_row_body(k, row, col, codes, near)
        }
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { avx2(k, row, col, codes, near) };
    }
    project_row_body(k, row, col, codes, near)
}

#[inline(always)]
fn project_row_body(
    k: &RowRay,
    row: &[f32],
    col: [&[f32]; 3],
    codes: &mut [u32],
    near: [&mut [f32]; 3],
) -> RowSums {
    let w = row.len();
    let (cx, cy, cz) = (&col[0][..w], &col[1][..w], &col[2][..w]);
    let codes = &mut codes[..w];
    let [nd2, ndx, ndy] = near;
    let (nd2, ndx, ndy) = (&mut nd2[..w], &mut ndx[..w], &mut ndy[..w]);
    let nf = k.n as f32;
    let last_cell = nf - 1.0;
    let (mut floor, mut obstacle, mut outside) = (0u32, 0u32, 0u32);
    let (mut c0, mut c1, mut r0, mut r1) = (u32::MAX, 0u32, u32::MAX, 0u32);
    for u in 0..w {
        let d = row[u];
        let z = k.t[2] + d * (k.r[2] + cz[u]);
        let x = k.t[0] + d * (k.r[0] + cx[u]);
        let y = k.t[1] + d * (k.r[1] + cy[u]);
        let (cf, rf) = (x * k.inv_res, y * k.inv_res);
        let is_floor = z < k.floor_top;
        let keep = (d > 0.0) & (is_floor | (z < k.obst_top));
        let inside = (cf >= 0.0) & (rf >= 0.0) & (cf < nf) & (rf < nf);
        let ok = keep & inside;
        // Clamped into [0, n − 1] (a NaN compares false and becomes the bound), the
        // truncation equals the pixel's cell whenever `inside` holds.
        let cc = if cf < last_cell { cf } else { last_cell };
        let rc = if rf < last_cell { rf } else { last_cell };
        let cc = if cc > 0.0 { cc } else { 0.0 };
        let rc = if rc > 0.0 { rc } else { 0.0 };
        // SAFETY: `cc` and `rc` are finite and within [0, n − 1] ⊂ i32 after the clamps above.
        let (ci, ri) = unsafe {
            (
                cc.to_int_unchecked::<i32>() as u32,
                rc.to_int_unchecked::<i32>() as u32,
            )
        };
        let cell = ri * k.n + ci;
        codes[u] = if ok {
            cell | if is_floor { 0 } else { OBSTACLE_BIT }
        } else {
            SKIP
        };
        outside += (keep & !inside) as u32;
        let f = ok & is_floor;
        floor += f as u32;
        obstacle += (ok & !is_floor) as u32;
        c0 = c0.min(if f { ci } else { u32::MAX });
        c1 = c1.max(if f { ci } else { 0 });
        r0 = r0.min(if f { ri } else { u32::MAX });
        r1 = r1.max(if f { ri } else { 0 });
        let (dx, dy) = (x - k.t[0], y - k.t[1]);
        let d2 = dx * dx + dy * dy;
        let closer = ok & (d <= k.near_d) & (d2 <= k.near2) & (d2 < nd2[u]);
        nd2[u] = if closer { d2 } else { nd2[u] };
        ndx[u] = if closer { dx } else { ndx[u] };
        ndy[u] = if closer { dy } else { ndy[u] };
    }
    RowSums {
        floor,
        obstacle,
        outside,
        c0,
        c1,
        r0,
        r1,
    }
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
    fn the_runtime_selected_row_projection_equals_the_portable_one() {
        // Pseudo-random depths (some invalid) and rays that put pixels inside, outside and
        // across both height bands; the dispatched build (AVX2 where present) must give the
        // same codes, near-field points and sums as the portable body.
        let w = 203;
        let mut state = 7u32;
        let mut next = move || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1 << 24) as f32
        };
        let row: Vec<f32> = (0..w)
            .map(|_| {
                if next() < 0.1 {
                    0.0
                } else {
                    0.5 + 4.5 * next()
                }
            })
            .collect();
        let col: [Vec<f32>; 3] = [
            (0..w).map(|_| next() * 2.0 - 1.0).collect(),
            (0..w).map(|_| next() * 2.0 - 1.0).collect(),
            (0..w).map(|_| next() * 0.6 - 0.3).collect(),
        ];
        let k = RowRay {
            t: [3.0, 3.0, 0.9],
            r: [0.1, 0.9, -0.2],
            inv_res: 20.0,
            n: 200,
            floor_top: 0.2,
            obst_top: 1.5,
            near_d: 2.5,
            near2: 4.0,
        };
        let run = |dispatched: bool| {
            let mut codes = vec![0u32; w];
            let mut near = [vec![f32::INFINITY; w], vec![0.0; w], vec![0.0; w]];
            let [a, b, c] = &mut near;
            let cols = [&col[0][..], &col[1][..], &col[2][..]];
            let sums = if dispatched {
                project_row(&k, &row, cols, &mut codes, [a, b, c])
            } else {
                project_row_body(&k, &row, cols, &mut codes, [a, b, c])
            };
            let sums = (
                sums.floor,
                sums.obstacle,
                sums.outside,
                sums.c0,
                sums.c1,
                sums.r0,
                sums.r1,
            );
            (codes, near, sums)
        };
        let (codes, near, sums) = run(false);
        assert!(
            sums.0 > 0 && sums.1 > 0 && sums.2 > 0,
            "all outcomes occur: {sums:?}"
        );
        assert!(codes.contains(&SKIP));
        assert_eq!(run(true), (codes, near, sums));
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
