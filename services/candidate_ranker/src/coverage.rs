//! SysNav in-room coverage (§4.2.2, TARE-style): sample pose candidates in a room, score each by
//! the unknown cells it would see within range and field of view (ray-cast on the map), pick
//! candidates stochastically in proportion to their gain until every gain falls below δ, order
//! them by a TSP (nearest neighbour + 2-opt), repeat K times and keep the shortest tour.

use std::collections::HashSet;

use crate::grid::{Cell, NavGrid};
use crate::policy::random::SplitMix64;

/// Coverage parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverageParams {
    pub samples: usize,
    /// δ: a pose candidate is kept while it uncovers at least this many cells.
    pub min_gain_cells: u32,
    pub range_m: f32,
    pub hfov_rad: f32,
    /// K restarts.
    pub restarts: usize,
}

/// An axis-aligned region (a room's bounds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    pub min: (f32, f32),
    pub max: (f32, f32),
}

/// Unknown cells seen from `p` looking along `yaw`: rays every half degree-ish over the field of
/// view, stopped by obstacles, at most `range_m` long.
pub fn visible_unknown(
    grid: &NavGrid,
    p: (f32, f32),
    yaw: f32,
    params: &CoverageParams,
) -> Vec<usize> {
    let res = grid.resolution_m;
    let rays = ((params.hfov_rad * params.range_m / res).ceil() as usize).max(2);
    let steps = (params.range_m / (0.5 * res)).ceil() as usize;
    let mut seen = HashSet::new();
    for k in 0..rays {
        let a = yaw - params.hfov_rad / 2.0 + params.hfov_rad * k as f32 / (rays - 1) as f32;
        let (dx, dy) = (a.cos() * 0.5 * res, a.sin() * 0.5 * res);
        for s in 1..=steps {
            let Some((c, r)) = grid.cell_of(p.0 + dx * s as f32, p.1 + dy * s as f32) else {
                break;
            };
            match grid.get(c, r) {
                Cell::Occupied => break,
                Cell::Unknown => {
                    seen.insert(r * grid.width + c);
                }
                Cell::Free => {}
            }
        }
    }
    seen.into_iter().collect()
}

/// A pose candidate with its best heading and the cells it would uncover.
#[derive(Debug, Clone)]
struct Pose {
    p: (f32, f32),
    cells: Vec<usize>,
}

fn candidates(
    grid: &NavGrid,
    region: Region,
    params: &CoverageParams,
    rng: &mut SplitMix64,
) -> Vec<Pose> {
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < params.samples && tries < params.samples * 20 {
        tries += 1;
        let x = region.min.0 + rng.unit() * (region.max.0 - region.min.0);
        let y = region.min.1 + rng.unit() * (region.max.1 - region.min.1);
        if grid.at(x, y) != Cell::Free {
            continue;
        }
        let best = (0..8)
            .map(|k| visible_unknown(grid, (x, y), k as f32 * std::f32::consts::FRAC_PI_4, params))
            .max_by_key(Vec::len)
            .unwrap_or_default();
        out.push(Pose {
            p: (x, y),
            cells: best,
        });
    }
    out
}

fn select(poses: &[Pose], params: &CoverageParams, rng: &mut SplitMix64) -> Vec<(f32, f32)> {
    let mut covered: HashSet<usize> = HashSet::new();
    let mut chosen = Vec::new();
    let mut used = vec![false; poses.len()];
    loop {
        let gains: Vec<u32> = poses
            .iter()
            .zip(&used)
            .map(|(p, u)| {
                if *u {
                    0
                } else {
                    p.cells.iter().filter(|c| !covered.contains(c)).count() as u32
                }
            })
            .collect();
        let total: u64 = gains
            .iter()
            .filter(|g| **g >= params.min_gain_cells)
            .map(|g| u64::from(*g))
            .sum();
        if total == 0 {
            break;
        }
        let mut pick = (rng.unit() as f64 * total as f64) as u64;
        let mut idx = 0;
        for (i, g) in gains.iter().enumerate() {
            if *g < params.min_gain_cells {
                continue;
            }
            idx = i;
            if pick < u64::from(*g) {
                break;
            }
            pick -= u64::from(*g);
        }
        used[idx] = true;
        covered.extend(poses[idx].cells.iter().copied());
        chosen.push(poses[idx].p);
    }
    chosen
}

fn dist(a: (f32, f32), b: (f32, f32)) -> f32 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Length of the open path start → points in order.
pub fn tour_length(start: (f32, f32), points: &[(f32, f32)]) -> f32 {
    let mut prev = start;
    let mut len = 0.0;
    for &p in points {
        len += dist(prev, p);
        prev = p;
    }
    len
}

/// Nearest-neighbour order of `points` from `start` (the greedy tour).
pub fn nearest_neighbour(start: (f32, f32), points: &[(f32, f32)]) -> Vec<(f32, f32)> {
    let mut left = points.to_vec();
    let mut out = Vec::with_capacity(left.len());
    let mut cur = start;
    while !left.is_empty() {
        let (i, _) = left
            .iter()
            .enumerate()
            .min_by(|a, b| dist(cur, *a.1).total_cmp(&dist(cur, *b.1)))
            .expect("not empty");
        cur = left.swap_remove(i);
        out.push(cur);
    }
    out
}

/// An open-path TSP from `start`: nearest neighbour, then 2-opt until no reversal shortens it.
pub fn tsp(start: (f32, f32), points: &[(f32, f32)]) -> Vec<(f32, f32)> {
    let mut t = nearest_neighbour(start, points);
    let n = t.len();
    let mut improved = true;
    while improved {
        improved = false;
        for i in 0..n {
            for j in i + 1..n {
                let a = if i == 0 { start } else { t[i - 1] };
                let (b, c) = (t[i], t[j]);
                let before = dist(a, b) + if j + 1 < n { dist(c, t[j + 1]) } else { 0.0 };
                let after = dist(a, c) + if j + 1 < n { dist(b, t[j + 1]) } else { 0.0 };
                if after + 1e-4 < before {
                    t[i..=j].reverse();
                    improved = true;
                }
            }
        }
    }
    t
}

/// The coverage tour of `region` from `start`: K stochastic selections, each ordered by [`tsp`];
/// the shortest kept among those that cover the most. Empty when nothing left is worth a visit.
pub fn plan(
    grid: &NavGrid,
    region: Region,
    start: (f32, f32),
    params: &CoverageParams,
    rng: &mut SplitMix64,
) -> Vec<(f32, f32)> {
    let poses = candidates(grid, region, params, rng);
    let mut best: Option<(f32, Vec<(f32, f32)>)> = None;
    for _ in 0..params.restarts.max(1) {
        let chosen = select(&poses, params, rng);
        if chosen.is_empty() {
            continue;
        }
        let t = tsp(start, &chosen);
        let len = tour_length(start, &t);
        if best.as_ref().is_none_or(|(l, _)| len < *l) {
            best = Some((len, t));
        }
    }
    best.map(|(_, t)| t).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tsp_tour_is_shorter_than_the_greedy_one_on_a_constructed_case() {
        // Greedy from 0 goes 1, −1.5, −5, then all the way back to 4: 1 + 2.5 + 3.5 + 9 = 16 m.
        let pts: Vec<(f32, f32)> = [1.0, -1.5, 4.0, -5.0].iter().map(|&x| (x, 0.0)).collect();
        let greedy = nearest_neighbour((0.0, 0.0), &pts);
        let g = tour_length((0.0, 0.0), &greedy);
        assert!((g - 16.0).abs() < 1e-4, "{g}");
        let t = tsp((0.0, 0.0), &pts);
        let l = tour_length((0.0, 0.0), &t);
        assert!(
            l <= 14.0 + 1e-4,
            "2-opt removes the long way back: {l} ({t:?})"
        );
        assert_eq!(t.len(), pts.len());
    }

    fn room_with_unknown_corner() -> NavGrid {
        // 8 m × 8 m, 0.1 m cells: free except an unknown 3 m × 3 m corner at the top right.
        let mut g = NavGrid::unknown(80, 80, 0.1, (0.0, 0.0));
        for r in 0..80 {
            for c in 0..80 {
                if !(c >= 50 && r >= 50) {
                    g.set(c, r, Cell::Free);
                }
            }
        }
        g
    }

    fn params() -> CoverageParams {
        CoverageParams {
            samples: 40,
            min_gain_cells: 40,
            range_m: 3.0,
            hfov_rad: 79f32.to_radians(),
            restarts: 5,
        }
    }

    #[test]
    fn ray_casting_sees_unknown_cells_ahead_and_not_behind_walls() {
        let mut g = room_with_unknown_corner();
        let p = params();
        let ahead = visible_unknown(&g, (3.5, 6.5), 0.0, &p);
        assert!(ahead.len() > 50, "{}", ahead.len());
        assert!(visible_unknown(&g, (3.5, 6.5), std::f32::consts::PI, &p).is_empty());
        for r in 0..80 {
            g.set(45, r, Cell::Occupied);
        }
        assert!(
            visible_unknown(&g, (3.5, 6.5), 0.0, &p).is_empty(),
            "the wall hides it"
        );
    }

    #[test]
    fn the_coverage_tour_visits_the_unknown_corner_and_ends_when_nothing_is_left() {
        let g = room_with_unknown_corner();
        let region = Region {
            min: (0.0, 0.0),
            max: (8.0, 8.0),
        };
        let mut rng = SplitMix64::new(4);
        let t = plan(&g, region, (1.0, 1.0), &params(), &mut rng);
        assert!(!t.is_empty());
        assert!(t.iter().all(|p| g.at(p.0, p.1) == Cell::Free));
        let near_corner = t.iter().any(|p| (p.0 - 5.0).hypot(p.1 - 5.0) < 3.5);
        assert!(near_corner, "{t:?}");
        let mut known = g.clone();
        for r in 0..80 {
            for c in 0..80 {
                known.set(c, r, Cell::Free);
            }
        }
        assert!(plan(&known, region, (1.0, 1.0), &params(), &mut rng).is_empty());
    }
}
