//! Classical frontier exploration: drive to the nearest frontier by path distance, with hysteresis
//! so that two nearly equidistant frontiers do not make the robot dither.

use super::{Choice, Plan, Policy, Query, Source, World, nearest_frontier};

/// Nearest frontier with hysteresis.
#[derive(Debug, Clone)]
pub struct NearestFrontier {
    /// The current frontier is kept while it is at most this much farther than the nearest.
    pub hysteresis_m: f32,
}

impl NearestFrontier {
    pub fn new(hysteresis_m: f32) -> Self {
        Self { hysteresis_m }
    }

    /// The choice alone (also the geometric fallback of the VLM policies).
    pub fn choose(&self, w: &World, source: Source) -> Option<Choice> {
        let best = nearest_frontier(w)?;
        if !w.arrived
            && let Some(cur) = w
                .current_ref
                .and_then(|r| w.frontiers().find(|c| c.ref_id == r))
            && cur.distance_m <= best.distance_m + self.hysteresis_m
        {
            return Some(Choice::explore(
                cur,
                source,
                "current frontier kept (hysteresis)",
            ));
        }
        Some(Choice::explore(best, source, "nearest frontier by path"))
    }
}

impl Policy for NearestFrontier {
    fn name(&self) -> &'static str {
        "nearest_frontier"
    }

    fn plan(&mut self, w: &World) -> Plan {
        self.choose(w, Source::Geometric)
            .map_or(Plan::Hold, Plan::Go)
    }

    fn on_answer(&mut self, w: &World, _q: &Query, _c: Option<i32>) -> Plan {
        self.plan(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidates::build;
    use crate::geometry::Pose2;
    use crate::grid::{DistanceField, FieldParams, tests::walled_room};
    use crate::policy::testing::*;
    use crate::scene::SceneView;
    use ipc_types::Frontier;
    use std::cell::Cell;

    #[test]
    fn the_nearest_by_path_wins_over_the_nearest_in_a_straight_line_through_a_wall() {
        let robot = Pose2 {
            x_m: 4.0,
            y_m: 1.0,
            yaw_rad: 0.0,
        };
        let field = DistanceField::compute(walled_room(), FieldParams::default(), 4.0, 1.0);
        let fs = [
            Frontier {
                id: 1,
                center_x_m: 6.0,
                center_y_m: 1.0,
                ..Frontier::default()
            },
            Frontier {
                id: 2,
                center_x_m: 0.5,
                center_y_m: 4.0,
                ..Frontier::default()
            },
        ];
        let cands = build(&robot, Some(&field), &fs, &[]);
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let mut w = world(&cands, &scene, &ids);
        w.robot = robot;
        w.field = Some(&field);
        let p = NearestFrontier::new(1.0).plan(&w);
        assert_eq!(
            go(&p).ref_id,
            2,
            "frontier 1 is 2 m away through the wall, 15 m round it"
        );
        assert_eq!(go(&p).source, Source::Geometric);
    }

    #[test]
    fn the_current_frontier_is_kept_unless_another_is_clearly_nearer() {
        let cands = [frontier(0, 1, 3.0, 0.0, 3.0), frontier(1, 2, 0.0, 3.4, 3.4)];
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let mut w = world(&cands, &scene, &ids);
        w.current_ref = Some(2);
        let mut p = NearestFrontier::new(1.0);
        assert_eq!(
            go(&p.plan(&w)).ref_id,
            2,
            "0.4 m worse is within hysteresis"
        );
        let cands = [frontier(0, 1, 3.0, 0.0, 3.0), frontier(1, 2, 0.0, 4.5, 4.5)];
        let mut w = world(&cands, &scene, &ids);
        w.current_ref = Some(2);
        assert_eq!(go(&p.plan(&w)).ref_id, 1);
        w.arrived = true;
        w.current_ref = Some(1);
        assert_eq!(go(&p.plan(&w)).ref_id, 1, "arrival drops hysteresis");
        assert_eq!(p.plan(&world(&[], &scene, &ids)), Plan::Hold);
    }
}
