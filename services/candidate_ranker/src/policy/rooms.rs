//! What the room-level policies (SysNav, STRIVE) share: where to enter a room, the rooms still
//! worth visiting as VLM options, and the frontiers inside a room.

use ipc_types::{candidate_kind, scene_flag};

use crate::candidates::Candidate;
use crate::geometry::agent_geometry;
use crate::scene::Room;

use super::World;

/// How close to a room's bounds a frontier counts as a true frontier (§A.6: on the boundary).
pub const BOUNDARY_BAND_M: f32 = 0.75;

/// Frontier candidates inside `room`.
pub fn frontiers_in<'a>(w: &'a World<'_>, room: &'a Room) -> impl Iterator<Item = &'a Candidate> {
    w.frontiers().filter(|c| room.contains(c.x_m, c.y_m))
}

/// True when a frontier lies on the room's boundary (a true frontier) rather than inside it
/// (an inner frontier behind furniture), §3.3.2 / §A.6.
pub fn is_true_frontier(room: &Room, c: &Candidate) -> bool {
    let d = (c.x_m - room.min.0)
        .min(room.max.0 - c.x_m)
        .min(c.y_m - room.min.1)
        .min(room.max.1 - c.y_m);
    d <= BOUNDARY_BAND_M
}

/// Where to go to enter or explore a room, and its path distance: the nearest reachable frontier
/// in it, else its nearest viewpoint, else its centre (snapped to free space on the map).
pub fn room_goal(w: &World, room: &Room) -> Option<((f32, f32), f32)> {
    if let Some(c) = frontiers_in(w, room).min_by(|a, b| a.distance_m.total_cmp(&b.distance_m)) {
        return Some(((c.x_m, c.y_m), c.distance_m));
    }
    let vp = w
        .scene
        .viewpoints
        .iter()
        .filter(|v| v.room == room.id)
        .filter_map(|v| Some((v.position, w.distance_to(v.position.0, v.position.1)?)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if vp.is_some() {
        return vp;
    }
    let centre = w
        .field
        .and_then(|f| f.grid().nearest_free(room.center.0, room.center.1, 1.5))
        .unwrap_or(room.center);
    Some((centre, w.distance_to(centre.0, centre.1)?))
}

/// Rooms still worth a visit (not explored, not `done`, not the one the robot is in), as
/// NEXT_ROOM options; `distance` turns (room, goal, path distance) into the offered distance.
pub fn room_options(
    w: &World,
    done: &[u32],
    distance: impl Fn(&Room, (f32, f32), f32) -> f32,
) -> Vec<Candidate> {
    let current = w.scene.current_room;
    w.scene
        .rooms
        .iter()
        .filter(|r| !r.has(scene_flag::EXPLORED) && !done.contains(&r.id) && r.id != current)
        .filter_map(|r| {
            let (g, d) = room_goal(w, r)?;
            Some(Candidate {
                id: r.id,
                kind: candidate_kind::ROOM,
                ref_id: r.id,
                flags: 0,
                x_m: g.0,
                y_m: g.1,
                geometry: agent_geometry(&w.robot, g.0, g.1),
                distance_m: distance(r, g, d),
                birth_frame_seq: r.best_view_seq,
                unknown_m2: 0.0,
            })
        })
        .collect()
}

/// The option with the smallest offered distance.
pub fn nearest_option(options: &[Candidate]) -> Option<&Candidate> {
    options
        .iter()
        .min_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
}

#[cfg(test)]
pub(crate) mod tests {
    use crate::grid::{Cell, DistanceField, FieldParams, NavGrid};
    use crate::scene::SceneView;
    use crate::scene::tests::room_element;
    use ipc_types::{SceneElement, SceneGraph, scene_kind};

    /// A 20 m × 20 m map (0.1 m cells) at the origin: free, except unknown cells where `unknown`
    /// says so.
    pub fn field(robot: (f32, f32), unknown: impl Fn(f32, f32) -> bool) -> DistanceField {
        let mut g = NavGrid::unknown(200, 200, 0.1, (0.0, 0.0));
        for r in 0..200 {
            for c in 0..200 {
                let (x, y) = g.center_of(c, r);
                if !unknown(x, y) {
                    g.set(c, r, Cell::Free);
                }
            }
        }
        DistanceField::compute(g, FieldParams::default(), robot.0, robot.1)
    }

    pub fn viewpoint(id: u32, room: u32, flags: u32, p: (f32, f32)) -> SceneElement {
        SceneElement {
            kind: scene_kind::VIEWPOINT,
            id,
            parent: room,
            flags,
            center_m: [p.0, p.1, 0.0],
            ..SceneElement::default()
        }
    }

    /// Rooms side by side along x, 6 m wide: room k spans [6(k−1), 6k] × [0, 6].
    pub fn rooms(current: u32, flags: &[(u32, u32)], extra: &[SceneElement]) -> SceneView {
        let mut e: Vec<SceneElement> = flags
            .iter()
            .map(|&(id, f)| {
                let x0 = 6.0 * (id - 1) as f32;
                room_element(id, f, (x0, 0.0), (x0 + 6.0, 6.0))
            })
            .collect();
        e.extend_from_slice(extra);
        SceneView::decode(
            &SceneGraph {
                revision: 1,
                current_room: current,
                count: e.len() as u32,
                ..SceneGraph::default()
            },
            &e,
        )
    }
}
