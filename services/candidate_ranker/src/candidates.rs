//! The candidate set of one decision (IntentNav §5.2.1): frontier candidates from `map/frontiers`
//! plus target hypotheses, each with its agent-centric geometry (eq. 5.4), path distance and birth
//! view. IDs `<id_0>`..`<id_31>` are defined within the current set only (§5.2.3).

use ipc_types::{Frontier, VlmCandidate, candidate_kind};

use crate::geometry::{Pose2, agent_geometry};
use crate::grid::DistanceField;

/// Most candidates offered at once (§C.2: 32 reserved ID tokens).
pub const MAX_CANDIDATES: usize = 32;

/// One option of a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Id within this set (`<id_k>`).
    pub id: u32,
    /// A [`candidate_kind`] value.
    pub kind: u32,
    /// Frontier id, object id or room id.
    pub ref_id: u32,
    /// [`ipc_types::candidate_flag`] bits.
    pub flags: u32,
    pub x_m: f32,
    pub y_m: f32,
    /// eq. 5.4.
    pub geometry: [f32; 3],
    /// Path distance from the robot (Euclidean until a distance field exists), metres.
    pub distance_m: f32,
    pub birth_frame_seq: u64,
    /// Area of the enclosed unknown pocket an inner frontier borders, m² (0 = not measured).
    pub unknown_m2: f32,
}

impl Candidate {
    /// The wire form offered to the VLM.
    pub fn to_wire(&self) -> VlmCandidate {
        VlmCandidate {
            id: self.id,
            kind: self.kind,
            ref_id: self.ref_id,
            flags: self.flags,
            x_m: self.x_m,
            y_m: self.y_m,
            geometry: self.geometry,
            distance_m: self.distance_m,
            birth_frame_seq: self.birth_frame_seq,
            unknown_m2: self.unknown_m2,
            _reserved: 0,
        }
    }
}

/// A localised target hypothesis to offer beside the frontiers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetOption {
    pub object_id: u32,
    /// Navigable goal near the object.
    pub x_m: f32,
    pub y_m: f32,
    pub birth_frame_seq: u64,
}

/// Distance from the robot to a point: path distance on the field when there is one (`None` when
/// unreachable), else Euclidean.
pub fn distance_to(
    robot: &Pose2,
    field: Option<&DistanceField>,
    x_m: f32,
    y_m: f32,
) -> Option<f32> {
    match field {
        Some(f) if f.grid().cell_of(x_m, y_m).is_some() => f.distance_m(x_m, y_m),
        _ => Some(robot.dist_to(x_m, y_m)),
    }
}

/// Builds the set: targets first, then frontiers nearest first, at most [`MAX_CANDIDATES`].
/// Non-finite positions and unreachable options are left out.
pub fn build(
    robot: &Pose2,
    field: Option<&DistanceField>,
    frontiers: &[Frontier],
    targets: &[TargetOption],
) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    let push = |kind, ref_id, x: f32, y: f32, birth, field, out: &mut Vec<Candidate>| {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let Some(d) = distance_to(robot, field, x, y) else {
            return;
        };
        out.push(Candidate {
            id: 0,
            kind,
            ref_id,
            flags: 0,
            x_m: x,
            y_m: y,
            geometry: agent_geometry(robot, x, y),
            distance_m: d,
            birth_frame_seq: birth,
            unknown_m2: 0.0,
        });
    };
    for t in targets {
        push(
            candidate_kind::TARGET,
            t.object_id,
            t.x_m,
            t.y_m,
            t.birth_frame_seq,
            field,
            &mut out,
        );
    }
    let n_targets = out.len();
    // No frontier reachable on the coarse, dilated field: it errs towards closing narrow
    // passages that the planner's finer costmap still passes, so the frontiers are then offered
    // by straight-line distance rather than leaving the robot standing; the planner is the judge
    // (NO_PATH blocks a frontier for a while).
    for pass in [field, None] {
        for f in frontiers {
            push(
                candidate_kind::FRONTIER,
                f.id,
                f.center_x_m as f32,
                f.center_y_m as f32,
                f.birth_frame_seq,
                pass,
                &mut out,
            );
        }
        if out.len() > n_targets || field.is_none() {
            break;
        }
    }
    out[n_targets..].sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
    out.truncate(MAX_CANDIDATES);
    for (k, c) in out.iter_mut().enumerate() {
        c.id = k as u32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FieldParams, tests::walled_room};

    fn frontier(id: u32, x: f64, y: f64) -> Frontier {
        Frontier {
            id,
            size_cells: 10,
            center_x_m: x,
            center_y_m: y,
            birth_frame_seq: 100 + id as u64,
        }
    }

    #[test]
    fn frontiers_are_ordered_by_path_distance_and_targets_lead() {
        let robot = Pose2 {
            x_m: 4.0,
            y_m: 1.0,
            yaw_rad: 0.0,
        };
        let field = DistanceField::compute(walled_room(), FieldParams::default(), 4.0, 1.0);
        // Frontier 1 is 2 m away straight, but behind the wall; frontier 2 is 4 m away in the open.
        let fs = [frontier(1, 6.0, 1.0), frontier(2, 0.5, 3.0)];
        let ts = [TargetOption {
            object_id: 9,
            x_m: 2.0,
            y_m: 2.0,
            birth_frame_seq: 7,
        }];
        let c = build(&robot, Some(&field), &fs, &ts);
        assert_eq!(c.len(), 3);
        assert_eq!(
            (c[0].kind, c[0].ref_id, c[0].id),
            (candidate_kind::TARGET, 9, 0)
        );
        assert_eq!((c[1].ref_id, c[1].id), (2, 1));
        assert_eq!(c[2].ref_id, 1);
        assert!(c[2].distance_m > 14.0);
        assert_eq!(c[1].birth_frame_seq, 102);
        let w = c[1].to_wire();
        assert_eq!((w.id, w.ref_id, w.kind), (1, 2, candidate_kind::FRONTIER));
    }

    #[test]
    fn at_most_32_candidates_and_no_nan_positions() {
        let robot = Pose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        let mut fs: Vec<Frontier> = (1..=40).map(|i| frontier(i, i as f64, 0.0)).collect();
        fs.push(frontier(99, f64::NAN, 1.0));
        let c = build(&robot, None, &fs, &[]);
        assert_eq!(c.len(), MAX_CANDIDATES);
        assert!(c.iter().all(|c| c.ref_id != 99));
        assert_eq!(c[31].id, 31);
        assert!(build(&robot, None, &[], &[]).is_empty());
    }

    #[test]
    fn with_no_frontier_reachable_on_the_field_they_are_offered_by_straight_distance() {
        let robot = Pose2 {
            x_m: 4.0,
            y_m: 1.0,
            yaw_rad: 0.0,
        };
        // A field that reaches nothing: every frontier is unreachable on it.
        let field = DistanceField::compute(
            walled_room(),
            FieldParams {
                max_distance_m: 0.0,
                ..FieldParams::default()
            },
            4.0,
            1.0,
        );
        let fs = [frontier(1, 6.0, 1.0), frontier(2, 4.0, 4.0)];
        let c = build(&robot, Some(&field), &fs, &[]);
        assert_eq!(c.iter().map(|c| c.ref_id).collect::<Vec<_>>(), [1, 2]);
        assert!((c[0].distance_m - 2.0).abs() < 1e-6);
    }
}
