//! Straightforward versions of the depth update, the scan update and the crop's map layer: one
//! pass per pixel or ray sample, no deduplication, float cell arithmetic. They are the baseline
//! that the optimised [`crate::depth::integrate`], [`crate::scan::integrate`] and
//! [`crate::crop::render`] are tested against (same cells) and benchmarked beside.

use crate::counters::Counters;
use crate::crop::{CROP_PX, FREE, OCCUPIED, UNKNOWN};
use crate::depth::{DepthStats, Intrinsics, complete_columns, filter_depth, wrap};
use crate::map::{CellBox, GlobalMap};
use crate::pose::Rigid;
use crate::scan::{ScanGeometry, ScanStats};

#[derive(Default)]
struct Scratch {
    depth: Vec<f32>,
    near: Vec<f32>,
    ends: Vec<(f32, f32, f32)>,
}

/// Integrates one validated depth frame (`depth` already length-checked) posed by `pose`
/// (optical frame → world), with the floor at world height `floor_z_m` (h₀).
pub fn depth_integrate(
    map: &mut GlobalMap,
    k: &Intrinsics,
    pose: &Rigid,
    depth: &[f32],
    floor_z_m: f64,
    counters: &mut Counters,
) -> DepthStats {
    let p = *map.params();
    let mut scratch = Scratch::default();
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
    let col_dir: Vec<[f32; 3]> = (0..w)
        .map(|u| {
            let a = pose.rotate([(u as f64 + 0.5 - k.cx) / k.fx, 0.0, 0.0]);
            [a[0] as f32, a[1] as f32, a[2] as f32]
        })
        .collect();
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
    scratch.near.clear();
    scratch.near.resize(bins, f32::INFINITY);
    let near2 = p.near_max_m * p.near_max_m;

    let mut stats = DepthStats::default();
    let mut bbox: Option<CellBox> = None;
    let mut outside = 0u64;
    // Nearest point per image column; binned by bearing once per column below (an atan2 per
    // near pixel would cost more than the back-projection itself). A bin's nearest point is its
    // column's nearest unless that column straddles a bin edge.
    let mut near_pts: Vec<(f32, f32, f32)> = vec![(f32::INFINITY, 0.0, 0.0); w];
    for v in 0..h {
        let r = pose.rotate([0.0, (v as f64 + 0.5 - k.cy) / k.fy, 1.0]);
        let r = [r[0] as f32, r[1] as f32, r[2] as f32];
        let row = &scratch.depth[v * w..(v + 1) * w];
        let (mut rc0, mut rc1, mut rr0, mut rr1) = (usize::MAX, 0usize, usize::MAX, 0usize);
        for (u, &d) in row.iter().enumerate() {
            if d <= 0.0 {
                continue;
            }
            let cd = col_dir[u];
            let z = t[2] + d * (r[2] + cd[2]);
            let floor = z < floor_top;
            if !floor && z >= obst_top {
                continue;
            }
            let x = t[0] + d * (r[0] + cd[0]);
            let y = t[1] + d * (r[1] + cd[1]);
            let (cf, rf) = (x * inv_res, y * inv_res);
            if !(cf >= 0.0 && rf >= 0.0 && cf < nf && rf < nf) {
                outside += 1;
                continue;
            }
            let (c, rr) = (cf as usize, rf as usize);
            if floor {
                stats.floor_points += 1;
                map.set_explored_raw(rr * n + c);
                rc0 = rc0.min(c);
                rc1 = rc1.max(c);
                rr0 = rr0.min(rr);
                rr1 = rr1.max(rr);
            } else {
                stats.obstacle_points += 1;
                map.mark_occupied(c, rr);
            }
            let (dx, dy) = (x - t[0], y - t[1]);
            let d2 = dx * dx + dy * dy;
            if d2 <= near2 && d2 < near_pts[u].0 {
                near_pts[u] = (d2, dx, dy);
            }
        }
        if rc0 != usize::MAX {
            let b = CellBox {
                c0: rc0,
                r0: rr0,
                c1: rc1,
                r1: rr1,
            };
            bbox = Some(bbox.map_or(b, |o| o.union(b)));
        }
    }
    counters.points_outside_window += outside;
    if let Some(b) = bbox {
        map.touch_box(b);
    }

    // Near-field floor completion (§C.2): per 3° bearing bin, the nearest floor or obstacle point
    // within 2.0 m; the cells between the camera and it are explored. Occupancy is untouched.
    for &(d2, dx, dy) in &near_pts {
        if !d2.is_finite() {
            continue;
        }
        let rel = wrap((dy as f64).atan2(dx as f64) - heading) + hfov / 2.0;
        if !(0.0..hfov).contains(&rel) {
            continue;
        }
        let b = ((rel / bin) as usize).min(bins - 1);
        let d = d2.sqrt();
        if d < scratch.near[b] {
            scratch.near[b] = d;
        }
    }
    let res = p.resolution_m as f32;
    let half_step = res * 0.5;
    for (b, &reach) in scratch.near.iter().enumerate() {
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

/// Integrates one scan (ranges already length-checked) posed by `pose` (sensor → world), with
/// the floor at `floor_z_m` and the robot heading `heading_rad` for the sector filter.
pub fn scan_integrate(
    map: &mut GlobalMap,
    g: &ScanGeometry,
    pose: &Rigid,
    ranges: &[f32],
    floor_z_m: f64,
    heading_rad: f64,
    counters: &mut Counters,
) -> ScanStats {
    let mut scratch = Scratch::default();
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
            if wrap(bearing - heading_rad).abs() > sector / 2.0 {
                scratch.ends.push((0.0, 0.0, 0.0));
                continue;
            }
        }
        let explores = explore_sector <= 0.0
            || wrap(d[1].atan2(d[0]) - heading_rad).abs() <= explore_sector / 2.0;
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
        // Range 0: pass 2 casts no free-space ray along this beam.
        scratch.ends.push((ex, ey, if explores { r } else { 0.0 }));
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

/// The map layer of the crop (no overlay) into `px` (`CROP_PX² · 3` bytes, packed RGB rows).
pub fn crop_map_layer(map: &GlobalMap, robot_x_m: f64, robot_y_m: f64, px: &mut [u8]) {
    let n = map.size() as i64;
    let res = map.resolution_m();
    let half = CROP_PX as f64 / 2.0 * res;
    let (ox, oy) = map.origin_m();
    // Crop cell grid aligned with the map's cells.
    let c0 = ((robot_x_m - half - ox) / res).round() as i64;
    let r0 = ((robot_y_m - half - oy) / res).round() as i64;
    let occ = map.occupancy();
    let exp = map.explored();
    for row in 0..CROP_PX {
        let mr = r0 + (CROP_PX - 1 - row) as i64;
        let line = &mut px[row * CROP_PX * 3..(row + 1) * CROP_PX * 3];
        if mr < 0 || mr >= n {
            line.chunks_exact_mut(3)
                .for_each(|p| p.copy_from_slice(&UNKNOWN));
            continue;
        }
        let base = mr as usize * n as usize;
        for (col, p) in line.chunks_exact_mut(3).enumerate() {
            let mc = c0 + col as i64;
            let rgb = if mc < 0 || mc >= n {
                UNKNOWN
            } else {
                let i = base + mc as usize;
                if occ[i] != 0 {
                    OCCUPIED
                } else if exp[i] != 0 {
                    FREE
                } else {
                    UNKNOWN
                }
            };
            p.copy_from_slice(&rgb);
        }
    }
}
