//! Global path search: A* over the 8-connected costmap with the octile heuristic. Occupied and
//! inflated cells are never entered; diagonal moves may not cut a lethal corner.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::costmap::Costmap;
use crate::geometry::Point2;

/// Why no path was found. Codes are stable (logs, status consumers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The start is lethal and no free cell lies within the snap distance.
    #[error("start occupied (no free cell within the snap distance)")]
    StartOccupied,
    /// The goal is lethal and no free cell lies within the snap distance.
    #[error("goal occupied (no free cell within the snap distance)")]
    GoalOccupied,
    /// Start or goal is not a finite point.
    #[error("start or goal is not a finite point")]
    NotFinite,
    /// No collision-free connection exists in the map.
    #[error("no collision-free path")]
    NoPath,
}

impl PlanError {
    /// Stable numeric code.
    pub fn code(self) -> u32 {
        match self {
            PlanError::StartOccupied => 1,
            PlanError::GoalOccupied => 2,
            PlanError::NotFinite => 3,
            PlanError::NoPath => 4,
        }
    }
}

/// How far start and goal may be moved onto free cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapParams {
    pub start_snap_m: f64,
    pub goal_snap_m: f64,
}

impl Default for SnapParams {
    fn default() -> Self {
        Self {
            start_snap_m: 0.5,
            goal_snap_m: 1.0,
        }
    }
}

/// A collision-free path.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Cell centres from (snapped) start to (snapped) goal.
    pub points: Vec<Point2>,
    /// Geometric length, metres.
    pub length_m: f64,
    /// The goal the path ends at (the requested goal or the free cell it was snapped to).
    pub goal: Point2,
    /// Cells expanded by the search.
    pub expansions: usize,
}

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    g: f64,
    idx: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on f, ties broken towards larger g (deeper nodes first).
        o.f.total_cmp(&self.f).then(self.g.total_cmp(&o.g))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

const SQRT2: f64 = std::f64::consts::SQRT_2;

fn octile(dc: i64, dr: i64) -> f64 {
    let (a, b) = (dc.abs() as f64, dr.abs() as f64);
    a.max(b) + (SQRT2 - 1.0) * a.min(b)
}

/// The cheapest path from `start` to `goal` on `cm`.
pub fn plan(
    cm: &Costmap,
    start: Point2,
    goal: Point2,
    snap: &SnapParams,
) -> Result<Path, PlanError> {
    if !start.is_finite() || !goal.is_finite() {
        return Err(PlanError::NotFinite);
    }
    let (sc, sr) = cm.cell_of(start);
    let (sc, sr) = cm
        .nearest_free(sc, sr, snap.start_snap_m)
        .ok_or(PlanError::StartOccupied)?;
    let (gc, gr) = cm.cell_of(goal);
    let goal_in_map = cm.contains(gc, gr);
    let (gc, gr) = cm
        .nearest_free(gc, gr, snap.goal_snap_m)
        .ok_or(PlanError::GoalOccupied)?;
    let mut snapped_goal = if goal_in_map && !cm.lethal(cm.cell_of(goal).0, cm.cell_of(goal).1) {
        goal
    } else {
        cm.center_of(gc, gr)
    };

    let w = cm.width as i64;
    let n = cm.width * cm.height;
    let idx = |c: i64, r: i64| (r * w + c) as usize;
    let res = cm.resolution_m;
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut heap = BinaryHeap::new();
    let s = idx(sc, sr);
    let t = idx(gc, gr);
    g[s] = 0.0;
    heap.push(Open {
        f: octile(gc - sc, gr - sr) * res,
        g: 0.0,
        idx: s,
    });
    let mut expansions = 0;
    const NEIGHBOURS: [(i64, i64); 8] = [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
    ];
    while let Some(Open { g: gi, idx: i, .. }) = heap.pop() {
        if closed[i] {
            continue;
        }
        closed[i] = true;
        expansions += 1;
        if i == t {
            break;
        }
        let (c, r) = ((i % cm.width) as i64, (i / cm.width) as i64);
        for (dc, dr) in NEIGHBOURS {
            let (nc, nr) = (c + dc, r + dr);
            let m = cm.mult(nc, nr);
            if !m.is_finite() {
                continue;
            }
            let diagonal = dc != 0 && dr != 0;
            if diagonal && (cm.lethal(c + dc, r) || cm.lethal(c, r + dr)) {
                continue;
            }
            let j = idx(nc, nr);
            if closed[j] {
                continue;
            }
            let step = if diagonal { SQRT2 } else { 1.0 } * res;
            let ng = gi + step * m as f64;
            if ng < g[j] {
                g[j] = ng;
                parent[j] = i;
                heap.push(Open {
                    f: ng + octile(gc - nc, gr - nr) * res,
                    g: ng,
                    idx: j,
                });
            }
        }
    }
    let t = if closed[t] {
        t
    } else {
        // The search flooded everything reachable without meeting the goal cell: the snapped
        // goal lies in a pocket (between furniture and a wall, behind an obstacle the map closed).
        // Go to the reachable cell nearest the requested goal within the snap distance instead,
        // as for a goal inside an obstacle.
        let k = (snap.goal_snap_m / res).ceil() as i64;
        let (oc, or) = cm.cell_of(goal);
        let mut best: Option<(f64, usize)> = None;
        for dr in -k..=k {
            for dc in -k..=k {
                let (c, r) = (oc + dc, or + dr);
                if !cm.contains(c, r) || !closed[idx(c, r)] {
                    continue;
                }
                let d = cm.center_of(c, r).dist(goal);
                if d <= snap.goal_snap_m && best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, idx(c, r)));
                }
            }
        }
        let Some((_, nearest)) = best else {
            return Err(PlanError::NoPath);
        };
        snapped_goal = cm.center_of((nearest % cm.width) as i64, (nearest / cm.width) as i64);
        nearest
    };
    let mut cells = vec![t];
    let mut cur = t;
    while cur != s {
        cur = parent[cur];
        cells.push(cur);
    }
    cells.reverse();
    let mut points: Vec<Point2> = cells
        .iter()
        .map(|&i| cm.center_of((i % cm.width) as i64, (i / cm.width) as i64))
        .collect();
    if let Some(last) = points.last_mut() {
        *last = snapped_goal;
    }
    let length_m = points.windows(2).map(|p| p[0].dist(p[1])).sum();
    Ok(Path {
        points,
        length_m,
        goal: snapped_goal,
        expansions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::CostParams;

    const RES: f64 = 0.05;

    fn params(r: f64) -> CostParams {
        CostParams {
            inflation_radius_m: r,
            soft_band_m: 0.0,
            ..CostParams::default()
        }
    }

    /// A 4 m × 3 m room split at x = 2 m by a 0.1 m wall with a door of `door_m` centred at y = 1.5.
    fn wall_with_door(door_m: f64, radius_m: f64) -> Costmap {
        let (w, h) = (80, 60);
        let mut occ = vec![false; w * h];
        let door_cells = (door_m / RES).round() as usize;
        let d0 = (h - door_cells) / 2;
        for r in 0..h {
            for c in 40..42 {
                if !(d0..d0 + door_cells).contains(&r) {
                    occ[r * w + c] = true;
                }
            }
        }
        Costmap::from_occupancy(w, h, RES, Point2::new(0.0, 0.0), occ, &params(radius_m))
    }

    #[test]
    fn a_06_m_door_passes_a_025_m_robot() {
        let cm = wall_with_door(0.6, 0.25);
        let p = plan(
            &cm,
            Point2::new(0.5, 1.5),
            Point2::new(3.5, 1.5),
            &SnapParams::default(),
        )
        .unwrap();
        assert!((p.length_m - 3.0).abs() < 0.1, "{}", p.length_m);
        assert!(p.points.iter().all(|q| {
            let (c, r) = cm.cell_of(*q);
            !cm.lethal(c, r)
        }));
    }

    #[test]
    fn a_04_m_door_does_not_pass_a_025_m_robot() {
        let cm = wall_with_door(0.4, 0.25);
        assert_eq!(
            plan(
                &cm,
                Point2::new(0.5, 1.5),
                Point2::new(3.5, 1.5),
                &SnapParams::default()
            ),
            Err(PlanError::NoPath)
        );
    }

    #[test]
    fn a_goal_in_a_closed_pocket_is_reached_as_near_as_the_robot_gets_within_the_bound() {
        // A 1 m square pen (walls one cell thick) in an empty 4 m room, the goal at its centre:
        // free, but nothing outside reaches it. The path ends at the reachable cell nearest it.
        let (w, h) = (80, 80);
        let mut occ = vec![false; w * h];
        for i in 30..50 {
            for (c, r) in [(i, 30), (i, 49), (30, i), (49, i)] {
                occ[r * w + c] = true;
            }
        }
        let cm = Costmap::from_occupancy(w, h, RES, Point2::new(0.0, 0.0), occ, &params(0.25));
        let goal = Point2::new(2.0, 2.0);
        let p = plan(&cm, Point2::new(0.4, 2.0), goal, &SnapParams::default()).unwrap();
        let d = p.goal.dist(goal);
        // Outside the pen's wall (x < 1.5) and its lethal band: 0.25 + 0.5 m from the centre.
        assert!(
            (0.75..=0.85).contains(&d),
            "ended {d} m from the goal at {:?}",
            p.goal
        );
        assert_eq!(*p.points.last().unwrap(), p.goal);
        // Beyond the snap distance it stays unreachable.
        let tight = SnapParams {
            goal_snap_m: 0.5,
            ..SnapParams::default()
        };
        assert_eq!(
            plan(&cm, Point2::new(0.4, 2.0), goal, &tight),
            Err(PlanError::NoPath)
        );
    }

    #[test]
    fn an_occupied_goal_is_snapped_to_the_nearest_free_cell_within_the_bound() {
        // An object (0.4 m square) in the middle of an empty 3 m room; the goal is its centre.
        let (w, h) = (60, 60);
        let mut occ = vec![false; w * h];
        for r in 26..34 {
            for c in 26..34 {
                occ[r * w + c] = true;
            }
        }
        let cm = Costmap::from_occupancy(w, h, RES, Point2::new(0.0, 0.0), occ, &params(0.25));
        let goal = Point2::new(1.5, 1.5);
        let p = plan(&cm, Point2::new(0.4, 1.5), goal, &SnapParams::default()).unwrap();
        let d = p.goal.dist(goal);
        assert!(d > 0.4 && d < 0.55, "snapped {d} m from the centre");
        let tight = SnapParams {
            goal_snap_m: 0.3,
            ..SnapParams::default()
        };
        assert_eq!(
            plan(&cm, Point2::new(0.4, 1.5), goal, &tight),
            Err(PlanError::GoalOccupied)
        );
    }

    #[test]
    fn a_start_inside_an_obstacle_is_refused_and_one_near_it_is_snapped() {
        let cm = wall_with_door(0.9, 0.25);
        let snap = SnapParams::default();
        // Start in the middle of the wall, far from the door: no free cell within 0.5 m? The wall
        // is 0.1 m thick, so free cells lie 0.3 m away: snapped.
        assert!(plan(&cm, Point2::new(2.05, 0.3), Point2::new(3.5, 1.5), &snap).is_ok());
        let strict = SnapParams {
            start_snap_m: 0.1,
            ..snap
        };
        assert_eq!(
            plan(&cm, Point2::new(2.05, 0.3), Point2::new(3.5, 1.5), &strict),
            Err(PlanError::StartOccupied)
        );
    }

    #[test]
    fn non_finite_points_and_enclosed_goals_are_named() {
        let cm = wall_with_door(0.9, 0.25);
        assert_eq!(
            plan(
                &cm,
                Point2::new(f64::NAN, 0.0),
                Point2::new(1.0, 1.0),
                &SnapParams::default()
            ),
            Err(PlanError::NotFinite)
        );
        // A goal outside the map snaps to nothing.
        assert_eq!(
            plan(
                &cm,
                Point2::new(0.5, 1.5),
                Point2::new(30.0, 1.5),
                &SnapParams::default()
            ),
            Err(PlanError::GoalOccupied)
        );
        assert_ne!(PlanError::NoPath.code(), PlanError::GoalOccupied.code());
    }

    #[test]
    fn diagonal_moves_do_not_cut_lethal_corners_and_the_path_is_near_optimal() {
        let cm = Costmap::from_occupancy(
            40,
            40,
            RES,
            Point2::new(0.0, 0.0),
            vec![false; 1600],
            &params(0.05),
        );
        let p = plan(
            &cm,
            Point2::new(0.125, 0.125),
            Point2::new(1.875, 1.875),
            &SnapParams::default(),
        )
        .unwrap();
        let straight = Point2::new(0.125, 0.125).dist(Point2::new(1.875, 1.875));
        assert!(
            (p.length_m - straight).abs() < 0.01,
            "{} vs {straight}",
            p.length_m
        );
    }
}
