//! The STRIVE prompt form of the scene graph (app. A.3, Figure A.1): objects listed first (an
//! object seen from several viewpoints appears once), then rooms with their state, penalized
//! distance (eq. 3.1 / A.1) and viewpoints, each viewpoint with its state, neighbours, frontier
//! flag and visible object ids.
//!
//! Built from a decoded [`SceneGraphView`], so any consumer of `graph/scene` can produce it.

use std::collections::HashMap;
use std::fmt::Write as _;

use ipc_types::{SceneElement, edge_kind, scene_flag};
use serde_json::{Value, json};

use crate::graph::SceneGraphView;

/// Distance given to rooms the robot cannot reach through known viewpoints (Figure A.1).
pub const UNREACHABLE_M: f64 = 100000.0;

/// The episode context the prompt needs beyond the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PromptContext<'a> {
    /// Target category.
    pub target: &'a str,
    /// Robot position in the world (m).
    pub robot_m: [f64; 3],
    /// Past positions, oldest first.
    pub trajectory_m: &'a [[f64; 3]],
    /// Steps taken (t) and the step budget (T_max) of eq. 3.1.
    pub step: u32,
    pub max_steps: u32,
}

/// Penalized distance of eq. 3.1: (1 + t / 2T_max)^n · d_geo.
pub fn penalized_distance(
    step: u32,
    max_steps: u32,
    explored_on_path: u32,
    geodesic_m: f64,
) -> f64 {
    let ratio = if max_steps == 0 {
        0.0
    } else {
        step as f64 / (2.0 * max_steps as f64)
    };
    (1.0 + ratio).powi(explored_on_path as i32) * geodesic_m
}

/// Per room: the shortest distance over the viewpoint graph from the robot to the room, and the
/// number of explored (visited) viewpoints passed on the way (the n_j of eq. 3.1).
pub fn room_distances(view: &SceneGraphView<'_>, robot_m: [f64; 3]) -> HashMap<u32, (f64, u32)> {
    let vps = &view.viewpoints;
    let xy = |e: &SceneElement| [e.center_m[0] as f64, e.center_m[1] as f64];
    let d = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let mut out = HashMap::new();
    if vps.is_empty() {
        for r in &view.rooms {
            out.insert(r.id, (UNREACHABLE_M, 0));
        }
        return out;
    }
    let index: HashMap<u32, usize> = vps.iter().enumerate().map(|(i, v)| (v.id, i)).collect();
    let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); vps.len()];
    for (a, b) in view.edges_of(edge_kind::VIEWPOINT_VIEWPOINT) {
        if let (Some(&i), Some(&j)) = (index.get(&a), index.get(&b)) {
            let w = d(xy(vps[i]), xy(vps[j]));
            adj[i].push((j, w));
            adj[j].push((i, w));
        }
    }
    let robot = [robot_m[0], robot_m[1]];
    let start = (0..vps.len())
        .min_by(|&a, &b| d(xy(vps[a]), robot).total_cmp(&d(xy(vps[b]), robot)))
        .unwrap_or(0);
    // Dijkstra (the graph is small: a linear scan beats a heap here).
    let mut dist = vec![f64::INFINITY; vps.len()];
    let mut hops = vec![0u32; vps.len()];
    let mut done = vec![false; vps.len()];
    dist[start] = d(xy(vps[start]), robot);
    while let Some(u) = (0..vps.len())
        .filter(|&i| !done[i] && dist[i].is_finite())
        .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
    {
        done[u] = true;
        for &(v, w) in &adj[u] {
            let visited = u32::from(vps[v].flags & scene_flag::VISITED != 0);
            if dist[u] + w < dist[v] {
                dist[v] = dist[u] + w;
                hops[v] = hops[u] + visited;
            }
        }
    }
    for r in &view.rooms {
        let inside: Vec<usize> = (0..vps.len()).filter(|&i| vps[i].parent == r.id).collect();
        let best = if inside.is_empty() {
            // A room without viewpoints: through the reachable viewpoint nearest its centre.
            (0..vps.len())
                .filter(|&i| dist[i].is_finite())
                .map(|i| (dist[i] + d(xy(vps[i]), xy(r)), hops[i]))
                .min_by(|a, b| a.0.total_cmp(&b.0))
        } else {
            inside
                .into_iter()
                .filter(|&i| dist[i].is_finite())
                .map(|i| (dist[i], hops[i]))
                .min_by(|a, b| a.0.total_cmp(&b.0))
        };
        out.insert(r.id, best.unwrap_or((UNREACHABLE_M, 0)));
    }
    out
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn pos(p: [f32; 3]) -> Value {
    json!([
        round3(p[0] as f64),
        round3(p[1] as f64),
        round3(p[2] as f64)
    ])
}

/// The scene representation of Figure A.1 as pretty JSON: `{"objects": [...], "rooms": [...]}`.
pub fn to_strive_json(view: &SceneGraphView<'_>, ctx: &PromptContext<'_>) -> String {
    let objects: Vec<Value> = view
        .objects
        .iter()
        .map(|o| {
            json!({
                "object_idx": o.id,
                "class": o.label.as_str(),
                "position": pos(o.center_m),
                "confidence": round3(o.confidence as f64),
                "size": pos([0, 1, 2].map(|k| o.max_m[k] - o.min_m[k])),
            })
        })
        .collect();
    let dist = room_distances(view, ctx.robot_m);
    let rooms: Vec<Value> = view
        .rooms
        .iter()
        .map(|r| {
            let (geo, n) = dist.get(&r.id).copied().unwrap_or((UNREACHABLE_M, 0));
            let d = if geo >= UNREACHABLE_M {
                UNREACHABLE_M
            } else {
                round3(penalized_distance(ctx.step, ctx.max_steps, n, geo))
            };
            let vps: Vec<Value> = view
                .viewpoints_in(r.id)
                .into_iter()
                .map(|v| {
                    json!({
                        "viewpoint_idx": v.id,
                        "position": pos(v.center_m),
                        "state": u8::from(v.flags & scene_flag::VISITED != 0),
                        "neighbors": view.neighbours(v.id),
                        "has_frontier": v.flags & scene_flag::HAS_FRONTIER != 0,
                        "objects": view.objects_seen_from(v.id),
                    })
                })
                .collect();
            json!({
                "room_idx": r.id,
                "class": r.label.as_str(),
                "state": u8::from(r.flags & scene_flag::EXPLORED != 0),
                "distance": d,
                "viewpoints": vps,
            })
        })
        .collect();
    serde_json::to_string_pretty(&json!({ "objects": objects, "rooms": rooms }))
        .unwrap_or_else(|_| String::from("{}"))
}

/// The lines that precede the JSON in the prompt (Figure A.1): target, current viewpoint and
/// room, trajectory.
pub fn strive_prompt_info(view: &SceneGraphView<'_>, ctx: &PromptContext<'_>) -> String {
    let f = |p: [f64; 3]| format!("[{:.3}, {:.3}, {:.3}]", p[0], p[1], p[2]);
    let mut s = String::new();
    let _ = writeln!(s, "Prompt_info: Find the <{}>.", ctx.target);
    let robot = [ctx.robot_m[0], ctx.robot_m[1]];
    let nearest = view.viewpoints.iter().min_by(|a, b| {
        let da = (a.center_m[0] as f64 - robot[0]).hypot(a.center_m[1] as f64 - robot[1]);
        let db = (b.center_m[0] as f64 - robot[0]).hypot(b.center_m[1] as f64 - robot[1]);
        da.total_cmp(&db)
    });
    let vp = nearest.map_or(String::from("none"), |v| v.id.to_string());
    let _ = writeln!(
        s,
        "You are now at viewpoint {vp} with position {} in the Room {}.",
        f(ctx.robot_m),
        view.header.current_room
    );
    let traj: Vec<String> = ctx
        .trajectory_m
        .iter()
        .map(|p| format!("Position {}", f(*p)))
        .collect();
    let _ = writeln!(s, "The robot history trajectory is: {}", traj.join(" --> "));
    s
}

/// Token estimate of a prompt: one token per 4 characters (the usual rule of thumb for English
/// and JSON with BPE tokenizers), rounded up.
pub fn approx_tokens(text: &str) -> usize {
    text.chars().count().div_ceil(4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{Name, SceneGraph as Header, scene_kind};

    fn node(
        kind: u32,
        id: u32,
        parent: u32,
        label: &str,
        xy: [f32; 2],
        flags: u32,
    ) -> SceneElement {
        SceneElement {
            kind,
            id,
            parent,
            flags,
            label: Name::new(label),
            confidence: 0.5,
            center_m: [xy[0], xy[1], 0.0],
            min_m: [xy[0] - 0.25, xy[1] - 0.25, 0.0],
            max_m: [xy[0] + 0.25, xy[1] + 0.25, 1.0],
            ..SceneElement::default()
        }
    }

    fn edge(kind: u32, a: u32, b: u32) -> SceneElement {
        SceneElement {
            kind: scene_kind::EDGE,
            edge_kind: kind,
            id: a,
            parent: b,
            ..SceneElement::default()
        }
    }

    /// Room 1 (explored) with viewpoints 1, 2; room 2 with viewpoint 3; room 3 unvisited.
    pub(crate) fn sample() -> (Header, Vec<SceneElement>) {
        let v = scene_flag::VISITED;
        let el = vec![
            node(
                scene_kind::ROOM,
                1,
                0,
                "bedroom",
                [0.0, 0.0],
                scene_flag::EXPLORED | v,
            ),
            node(
                scene_kind::ROOM,
                2,
                0,
                "unknown",
                [5.0, 0.0],
                scene_flag::HAS_FRONTIER,
            ),
            node(
                scene_kind::ROOM,
                3,
                0,
                "unknown",
                [5.0, 6.0],
                scene_flag::HAS_FRONTIER,
            ),
            node(scene_kind::VIEWPOINT, 1, 1, "viewpoint", [0.0, 0.0], v),
            node(scene_kind::VIEWPOINT, 2, 1, "viewpoint", [2.0, 0.0], v),
            node(
                scene_kind::VIEWPOINT,
                3,
                2,
                "viewpoint",
                [5.0, 0.0],
                v | scene_flag::HAS_FRONTIER,
            ),
            node(scene_kind::OBJECT, 1, 1, "bed", [0.5, 0.5], 0),
            node(
                scene_kind::OBJECT,
                2,
                2,
                "chair",
                [5.5, 0.5],
                scene_flag::TARGET,
            ),
            edge(edge_kind::VIEWPOINT_VIEWPOINT, 1, 2),
            edge(edge_kind::VIEWPOINT_VIEWPOINT, 2, 3),
            edge(edge_kind::VIEWPOINT_OBJECT, 1, 1),
            edge(edge_kind::VIEWPOINT_OBJECT, 2, 1),
            edge(edge_kind::VIEWPOINT_OBJECT, 3, 2),
        ];
        let h = Header {
            count: el.len() as u32,
            room_count: 3,
            viewpoint_count: 3,
            object_count: 2,
            edge_count: 5,
            current_room: 1,
            ..Header::default()
        };
        (h, el)
    }

    #[test]
    fn the_json_has_the_fields_of_figure_a1_with_objects_first() {
        let (h, el) = sample();
        let view = SceneGraphView::from_elements(&h, &el).unwrap();
        let ctx = PromptContext {
            target: "chair",
            robot_m: [0.0, 0.0, 0.0],
            trajectory_m: &[[0.0, 0.0, 0.0]],
            step: 0,
            max_steps: 500,
        };
        let text = to_strive_json(&view, &ctx);
        assert!(text.find("\"objects\"").unwrap() < text.find("\"rooms\"").unwrap());
        let v: Value = serde_json::from_str(&text).unwrap();
        let keys = |o: &Value| {
            let mut k: Vec<String> = o.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(
            keys(&v["objects"][0]),
            ["class", "confidence", "object_idx", "position", "size"]
        );
        assert_eq!(
            keys(&v["rooms"][0]),
            ["class", "distance", "room_idx", "state", "viewpoints"]
        );
        assert_eq!(
            keys(&v["rooms"][0]["viewpoints"][0]),
            [
                "has_frontier",
                "neighbors",
                "objects",
                "position",
                "state",
                "viewpoint_idx"
            ]
        );
        assert_eq!(v["rooms"][0]["state"], 1);
        assert_eq!(v["rooms"][1]["state"], 0);
        assert_eq!(v["rooms"][0]["viewpoints"][1]["neighbors"], json!([1, 3]));
        assert_eq!(v["rooms"][0]["viewpoints"][0]["objects"], json!([1]));
        assert_eq!(v["rooms"][1]["viewpoints"][0]["has_frontier"], true);
        assert_eq!(v["objects"][1]["size"], json!([0.5, 0.5, 1.0]));
        // At t = 0 the penalty is 1: distance = geodesic through viewpoints 1 → 2 → 3 = 5 m.
        assert_eq!(v["rooms"][1]["distance"], 5.0);
        // Room 3 has no viewpoint: through the best viewpoint (here the start, 0 m) plus the
        // straight line to its centre, √61 m.
        assert_eq!(v["rooms"][2]["distance"], 7.81);
        let info = strive_prompt_info(&view, &ctx);
        assert!(info.starts_with("Prompt_info: Find the <chair>."), "{info}");
        assert!(info.contains("in the Room 1"));
    }

    #[test]
    fn the_penalty_grows_with_time_and_explored_viewpoints_on_the_way() {
        assert_eq!(penalized_distance(0, 500, 3, 4.0), 4.0);
        assert_eq!(penalized_distance(500, 500, 2, 4.0), 4.0 * 1.5 * 1.5);
        let (h, el) = sample();
        let view = SceneGraphView::from_elements(&h, &el).unwrap();
        let ctx = PromptContext {
            target: "chair",
            robot_m: [0.0, 0.0, 0.0],
            trajectory_m: &[],
            step: 250,
            max_steps: 500,
        };
        let v: Value = serde_json::from_str(&to_strive_json(&view, &ctx)).unwrap();
        // Two visited viewpoints (2, 3) passed after the start: 1.25² · 5.
        assert_eq!(v["rooms"][1]["distance"], 7.813);
        assert_eq!(approx_tokens("abcdefgh1"), 3);
    }
}
