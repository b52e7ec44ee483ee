//! `seeker bench graph`: scene_graph costs on one core — the incremental update per camera frame
//! (back-projection, merging, missed counts, viewpoints), the online room update on the growing
//! map, a full room segmentation of a 1344² map, and the STRIVE JSON export of a 20-room graph
//! with its token estimate (one token per 4 characters, [`approx_tokens`]).
//!
//! Frames are rendered by the simulator along a random walk of a generated world, with the
//! simulated detector, and the map grows through bev_mapper as in a run.

use std::time::Instant;

use ipc_types::{
    CameraIntrinsics, DepthImage, Detection, MsgHeader, Name, SceneElement, SceneGraph as Header,
    edge_kind, scene_flag, scene_kind,
};
use seeker_bev_mapper::{MapParams, Mapper, RobotPose};
use seeker_runtime::robot;
use seeker_scene_graph::category::RoomClassifier;
use seeker_scene_graph::objects::Observation;
use seeker_scene_graph::rooms::GridView;
use seeker_scene_graph::roomseg::{RoomSegConfig, segment_cells};
use seeker_scene_graph::service::{Config, isometry};
use seeker_scene_graph::walls::Pinhole;
use seeker_scene_graph::{
    PromptContext, SceneGraph, SceneGraphView, TaskInfo, approx_tokens, to_strive_json,
};
use seeker_sim::render::{self, CameraFrame, CameraModel, DetectorConfig};
use seeker_sim::rng::Rng;
use seeker_sim::world::stats::Stats;
use seeker_sim::world::{Cell, World, WorldConfig, WorldSource};

use crate::mapping::level_camera_pose;
use crate::report::{BenchReport, BenchResult, Ratio};

/// The dense plan segmented beside the generated home: an office floor that fills the map.
pub const DEFAULT_DENSE_PLAN: &str = "../shared/data/ipa_room_seg/office_i.png";

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    pub world: String,
    pub frames: usize,
    /// Its middle 1344² cells are segmented as well, when the file exists.
    pub dense_plan: std::path::PathBuf,
}

/// The middle `n × n` cells of `plan`, free or wall (walls where the plan is smaller).
fn middle_square(plan: &seeker_sim::world::FloorPlan, n: usize) -> Vec<Cell> {
    let mut out = vec![Cell::Occupied; n * n];
    let (c0, r0) = (plan.width as i64 - n as i64, plan.height as i64 - n as i64);
    let (c0, r0) = (c0 / 2, r0 / 2);
    for r in 0..n as i64 {
        for c in 0..n as i64 {
            let cell = plan.get(c + c0, r + r0);
            if cell == Cell::Free {
                out[r as usize * n + c as usize] = Cell::Free;
            }
        }
    }
    out
}

fn ns(t: Instant) -> u64 {
    t.elapsed().as_nanos() as u64
}

/// A synthetic graph of `rooms` rooms, 3 viewpoints and 5 objects each, with every edge kind.
pub fn synthetic_graph(rooms: u32) -> (Header, Vec<SceneElement>) {
    let cats = [
        "bed",
        "chair",
        "table",
        "sofa",
        "toilet",
        "sink",
        "lamp",
        "tv_monitor",
    ];
    let mut el = Vec::new();
    let node = |kind, id, parent, label: &str, x: f32, y: f32, flags| SceneElement {
        kind,
        id,
        parent,
        flags,
        label: Name::new(label),
        confidence: 0.73,
        center_m: [x, y, 0.4],
        min_m: [x - 0.3, y - 0.3, 0.0],
        max_m: [x + 0.3, y + 0.3, 0.8],
        ..SceneElement::default()
    };
    for r in 1..=rooms {
        let x = (r % 5) as f32 * 5.0;
        let y = (r / 5) as f32 * 5.0;
        el.push(node(
            scene_kind::ROOM,
            r,
            0,
            "bedroom",
            x,
            y,
            scene_flag::HAS_FRONTIER,
        ));
    }
    for r in 1..=rooms {
        for k in 0..3 {
            let id = (r - 1) * 3 + k + 1;
            let x = (r % 5) as f32 * 5.0 + k as f32;
            let y = (r / 5) as f32 * 5.0;
            el.push(node(
                scene_kind::VIEWPOINT,
                id,
                r,
                "viewpoint",
                x,
                y,
                scene_flag::VISITED,
            ));
        }
    }
    for r in 1..=rooms {
        for k in 0..5 {
            let id = (r - 1) * 5 + k + 1;
            let x = (r % 5) as f32 * 5.0 + k as f32 * 0.7;
            let y = (r / 5) as f32 * 5.0 + 1.0;
            el.push(node(
                scene_kind::OBJECT,
                id,
                r,
                cats[id as usize % cats.len()],
                x,
                y,
                0,
            ));
        }
    }
    let nodes = el.len();
    let edge = |kind, a, b| SceneElement {
        kind: scene_kind::EDGE,
        edge_kind: kind,
        id: a,
        parent: b,
        ..SceneElement::default()
    };
    for r in 1..rooms {
        el.push(edge(edge_kind::ROOM_ROOM, r, r + 1));
    }
    for v in 1..rooms * 3 {
        el.push(edge(edge_kind::VIEWPOINT_VIEWPOINT, v, v + 1));
    }
    for r in 1..=rooms {
        for k in 0..5 {
            let o = (r - 1) * 5 + k + 1;
            el.push(edge(edge_kind::ROOM_OBJECT, r, o));
            el.push(edge(
                edge_kind::VIEWPOINT_OBJECT,
                (r - 1) * 3 + k % 3 + 1,
                o,
            ));
        }
        for k in 0..3 {
            el.push(edge(edge_kind::ROOM_VIEWPOINT, r, (r - 1) * 3 + k + 1));
        }
    }
    let h = Header {
        count: el.len() as u32,
        room_count: rooms,
        viewpoint_count: rooms * 3,
        object_count: rooms * 5,
        edge_count: (el.len() - nodes) as u32,
        current_room: 1,
        ..Header::default()
    };
    (h, el)
}

/// Runs the benchmark.
pub fn run(opts: &Options) -> Result<BenchReport, String> {
    let source: WorldSource = opts.world.parse().map_err(|e| format!("{e}"))?;
    let world = World::build(&source, &WorldConfig::default()).map_err(|e| e.to_string())?;
    let robot = robot::resolve("wheeled").map_err(|e| e.to_string())?;
    let cam = CameraModel::from_mount(&robot.camera);
    let mut frame = CameraFrame::new(&cam);
    let mut rng = Rng::new(7);
    let free: Vec<usize> = (0..world.plan.cells.len())
        .filter(|&i| world.plan.cells[i] == Cell::Free)
        .collect();
    if free.is_empty() {
        return Err("world has no free cells".into());
    }
    let params = MapParams {
        robot_radius_m: robot.footprint_radius_m,
        ..MapParams::default()
    };
    let mut mapper = Mapper::new(params);
    let cfg = Config::default();
    let mut graph = SceneGraph::new(cfg.params(), RoomClassifier::new(Stats::builtin()));
    graph.set_task(TaskInfo {
        episode_id: 1,
        target: "chair".into(),
        ..TaskInfo::default()
    });
    let det_cfg = DetectorConfig::default();
    let (mut t_frame, mut t_walls) = (Vec::new(), Vec::new());
    let (mut t_rooms, mut t_rooms_2d) = (Vec::new(), Vec::new());
    let mut at = free[rng.range_usize(0, free.len() - 1)];
    let mut yaw = 0.0f64;
    let cell_xy = |i: usize| {
        world
            .plan
            .center_of((i % world.plan.width) as i64, (i / world.plan.width) as i64)
    };
    for k in 0..opts.frames {
        for _ in 0..50 {
            let i = free[rng.range_usize(0, free.len() - 1)];
            let (a, b) = (cell_xy(i), cell_xy(at));
            if (a.0 - b.0).hypot(a.1 - b.1) < 1.0 {
                at = i;
                break;
            }
        }
        yaw += rng.range_f64(-0.8, 0.8);
        let (x, y) = cell_xy(at);
        let stamp = k as u64 * 1_000_000_000; // 1 s per frame: the random walk stays under the pose-jump gate
        mapper.set_robot(RobotPose {
            x_m: x,
            y_m: y,
            z_m: 0.0,
            yaw_rad: yaw,
        });
        render::render_camera(&world, x, y, yaw, &cam, &mut frame);
        let (s, c) = yaw.sin_cos();
        let img = DepthImage {
            header: MsgHeader {
                seq: k as u64,
                stamp_ns: stamp,
                ..MsgHeader::default()
            },
            camera: CameraIntrinsics {
                width: cam.width as u32,
                height: cam.height as u32,
                fx_px: cam.fx,
                fy_px: cam.fy,
                cx_px: cam.cx,
                cy_px: cam.cy,
            },
            pose_world_camera: level_camera_pose(
                x + c * cam.mount_m[0] - s * cam.mount_m[1],
                y + s * cam.mount_m[0] + c * cam.mount_m[1],
                cam.mount_m[2],
                yaw,
            ),
            min_range_m: cam.min_depth_m as f32,
            max_range_m: cam.max_depth_m as f32,
        };
        mapper
            .on_depth(&img, &frame.depth_m)
            .map_err(|e| e.to_string())?;
        let dets: Vec<Detection> = render::detect(
            &world,
            &frame.instances,
            cam.width,
            cam.height,
            &det_cfg,
            &mut rng,
        )
        .into_iter()
        .map(|d| Detection {
            label: Name::new(&d.label),
            instance_id: d.instance_id as u32,
            confidence: d.confidence,
            x0_px: d.bbox[0],
            y0_px: d.bbox[1],
            x1_px: d.bbox[2],
            y1_px: d.bbox[3],
            mask_pixels: d.pixels,
            _reserved: 0,
        })
        .collect();
        let pose = isometry(&img.pose_world_camera).ok_or("camera pose is not a rotation")?;
        let obs = Observation {
            seq: k as u64,
            stamp_ns: stamp,
            camera: img.camera,
            pose_world_camera: pose,
            depth: &frame.depth_m,
            min_range_m: img.min_range_m,
            max_range_m: img.max_range_m,
            mask: &frame.instances,
            detections: &dets,
        };
        let t = Instant::now();
        graph.observe(&obs).map_err(|e| e.to_string())?;
        t_frame.push(ns(t));
        // The service also adds every depth frame to the walls found in 3D.
        let pinhole = Pinhole::from(&cam);
        let t = Instant::now();
        graph.observe_depth(
            &frame.depth_m,
            &pinhole,
            &pose,
            (img.min_range_m, img.max_range_m),
        );
        t_walls.push(ns(t));
        if k % 10 == 9 {
            let m = &mapper.map;
            let n = m.size();
            let (ox, oy) = m.origin_m();
            let view = GridView {
                width: n,
                height: n,
                resolution_m: m.resolution_m(),
                origin_x_m: ox,
                origin_y_m: oy,
                occupancy: m.occupancy(),
                explored: m.explored(),
            };
            // The same update from the occupancy alone, on a copy, beside it.
            let mut plain = graph.rooms.clone();
            let t = Instant::now();
            plain.update(&view, stamp).map_err(|e| e.to_string())?;
            t_rooms_2d.push(ns(t));
            let t = Instant::now();
            graph
                .update_rooms(&view, stamp)
                .map_err(|e| e.to_string())?;
            t_rooms.push(ns(t));
        }
    }

    // A full 1344² map: the world's plan in the middle, walls around it, every cell known.
    let n = 1344usize;
    let full = middle_square(&world.plan, n);
    let seg_cfg = RoomSegConfig::default();
    let mut t_seg = Vec::new();
    let mut seg_rooms = 0;
    for _ in 0..5 {
        let t = Instant::now();
        let s = segment_cells(n, n, 0.05, |i| full[i], &seg_cfg);
        t_seg.push(ns(t));
        seg_rooms = s.count;
    }

    // The same on a dense office plan, when present.
    let mut t_dense = Vec::new();
    let mut dense_note = format!(
        "{}: absent, dense 1344² segmentation skipped",
        opts.dense_plan.display()
    );
    if opts.dense_plan.exists() {
        let plan =
            seeker_sim::world::ipa::load_plan(&opts.dense_plan).map_err(|e| e.to_string())?;
        let square = middle_square(&plan, n);
        let mut rooms = 0;
        for _ in 0..5 {
            let t = Instant::now();
            let s = segment_cells(n, n, plan.resolution_m, |i| square[i], &seg_cfg);
            t_dense.push(ns(t));
            rooms = s.count;
        }
        let free = square.iter().filter(|&&c| c == Cell::Free).count();
        dense_note = format!(
            "dense 1344² segmentation: middle of {}, {:.0} % free, {rooms} rooms",
            opts.dense_plan.display(),
            100.0 * free as f64 / (n * n) as f64
        );
    }

    let (h, el) = synthetic_graph(20);
    let view = SceneGraphView::from_elements(&h, &el).map_err(|e| e.to_string())?;
    let ctx = PromptContext {
        target: "chair",
        robot_m: [0.0; 3],
        trajectory_m: &[],
        step: 120,
        max_steps: 500,
    };
    let mut t_json = Vec::new();
    let mut json = String::new();
    for _ in 0..200 {
        let t = Instant::now();
        json = to_strive_json(&view, &ctx);
        t_json.push(ns(t));
    }
    let tokens = approx_tokens(&json);

    let median = |v: &[u64]| {
        let mut s = v.to_vec();
        s.sort_unstable();
        s.get(s.len() / 2).copied().unwrap_or(0) as f64 / 1e6
    };
    let mut report = BenchReport {
        bench: "graph".into(),
        results: vec![
            BenchResult::from_ns("frame update (objects + viewpoints)", "ms", &t_frame),
            BenchResult::from_ns("depth frame into the 3D wall layer", "ms", &t_walls),
            BenchResult::from_ns(
                "room update on the growing map (3D walls included)",
                "ms",
                &t_rooms,
            ),
            BenchResult::from_ns("room update, occupancy only", "ms", &t_rooms_2d),
            BenchResult::from_ns("room segmentation 1344x1344", "ms", &t_seg),
            BenchResult::from_ns("room segmentation 1344x1344, dense office", "ms", &t_dense),
            BenchResult::from_ns("STRIVE JSON export, 20 rooms", "us", &t_json),
        ],
        ratios: vec![
            Ratio {
                name: "frame update p50 / 10 ms target".into(),
                value: median(&t_frame) / 10.0,
            },
            Ratio {
                name: "frame update + wall layer p50 / 10 ms target".into(),
                value: (median(&t_frame) + median(&t_walls)) / 10.0,
            },
            Ratio {
                name: "room update with 3D walls / occupancy only (p50)".into(),
                value: median(&t_rooms) / median(&t_rooms_2d).max(1e-9),
            },
            Ratio {
                name: "1344² segmentation p50 / 50 ms target".into(),
                value: median(&t_seg) / 50.0,
            },
            Ratio {
                name: "dense office 1344² segmentation p50 / 50 ms target".into(),
                value: median(&t_dense) / 50.0,
            },
            Ratio {
                name: "JSON export p50 / 1 ms target".into(),
                value: median(&t_json),
            },
            Ratio {
                name: "JSON tokens (chars / 4), 20 rooms".into(),
                value: tokens as f64,
            },
        ],
        notes: vec![
            format!(
                "world {}, {} frames; graph: {} objects, {} rooms, {} viewpoints, {} wall-layer columns",
                opts.world,
                opts.frames,
                graph.objects.nodes().len(),
                graph.rooms.rooms().len(),
                graph.viewpoints.nodes().len(),
                graph.walls.len()
            ),
            format!("1344² segmentation found {seg_rooms} rooms"),
            dense_note,
            format!("JSON of 20 rooms: {} chars, ≈ {tokens} tokens", json.len()),
        ],
    };
    if t_dense.is_empty() {
        report.results.retain(|r| !r.name.contains("dense"));
        report.ratios.retain(|r| !r.name.contains("dense"));
    }
    Ok(report)
}
