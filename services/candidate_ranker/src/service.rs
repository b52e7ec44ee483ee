//! The process adapter: map, frontiers, graph, odometry, task, planner status and VLM answers in;
//! waypoints, VLM requests and the detected goal out. Every decision is delegated to [`Ranker`].

use std::path::PathBuf;
use std::time::Duration;

use ipc_types::{
    FrontierList, GridMap, MissionStatus, Odometry, Pose3, PoseStamped, SceneGraph, Task,
    VlmAnswer, VlmRequest, Waypoint, layer_kind,
};
use seeker_runtime::ports::PortError;
use seeker_runtime::{
    CallbackResult, ConfigError, Ctx, Executor, Publisher, Qos, Runtime, RuntimeError,
    RuntimeOptions, ServiceArgs, ServiceResult, SlicePublisher, SliceSample, StopReason, WaitMode,
    load_config, robot,
};
use tracing::{info, warn};

use crate::candidates::MAX_CANDIDATES;
use crate::config::Config;
use crate::geometry::Pose2;
use crate::grid::NavGrid;
use crate::ranker::{Out, Ranker, RankerParams};
use crate::scene::SceneView;

/// Odometry in.
pub const SENSOR_ODOM: &str = "sensor/odom";
/// The global map (occupancy + explored layers) in.
pub const MAP_BEV: &str = "map/bev";
/// Frontier candidates in.
pub const MAP_FRONTIERS: &str = "map/frontiers";
/// The scene graph in.
pub const GRAPH_SCENE: &str = "graph/scene";
/// The task in.
pub const MISSION_TASK: &str = "mission/task";
/// The planner's state in.
pub const MISSION_STATUS: &str = "mission/status";
/// VLM answers in.
pub const VLM_ANSWER: &str = "vlm/answer";
/// Decisions out.
pub const DECISION_WAYPOINT: &str = "decision/waypoint";
/// The detected goal out (drawn in the BEV crop).
pub const DECISION_GOAL: &str = "decision/goal";
/// VLM requests out.
pub const VLM_REQUEST: &str = "vlm/request";
/// File name of the summary in the run's output directory.
pub const SUMMARY_FILE: &str = "ranker.json";

/// Most scene elements the graph subscriber sizes for up front (the publisher grows it).
const GRAPH_ELEMENTS: usize = 1024;

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// The config or robot description is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The runtime could not start.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// A port could not be created.
    #[error(transparent)]
    Port(#[from] PortError),
}

struct Service {
    ranker: Ranker,
    window_m: f32,
    cell_m: f32,
    inflate_m: f32,
    waypoint: Publisher<Waypoint>,
    goal: Publisher<PoseStamped>,
    request: SlicePublisher<VlmRequest>,
    /// The decision in force and when it was last sent (run clock): re-sent every
    /// [`WAYPOINT_RESEND`], so a planner that started (or restarted) after it was decided still
    /// gets it; the planner ignores a repeat of the waypoint it has.
    last_waypoint: Option<(Waypoint, u64)>,
    episode: u64,
}

/// How often the decision in force is repeated on `decision/waypoint`.
const WAYPOINT_RESEND: Duration = Duration::from_secs(1);

/// The window of `map/bev` around the robot as a navigation grid, or `None` when the map has no
/// occupancy or explored layer or a bad geometry.
pub fn grid_window(
    m: &GridMap,
    cells: &[u8],
    robot: Option<Pose2>,
    window_m: f32,
    cell_m: f32,
    inflate_m: f32,
) -> Option<NavGrid> {
    let (w, h) = (m.width as usize, m.height as usize);
    let res = m.resolution_m as f32;
    if w == 0 || h == 0 || !(res.is_finite() && res > 0.0) {
        return None;
    }
    let layer = |kind| {
        let l = m.layer_kinds[..(m.layer_count as usize).min(m.layer_kinds.len())]
            .iter()
            .position(|k| *k == kind)?;
        cells.get(l * w * h..(l + 1) * w * h)
    };
    let (occ, exp) = (layer(layer_kind::OCCUPANCY)?, layer(layer_kind::EXPLORED)?);
    let origin = (m.origin_x_m as f32, m.origin_y_m as f32);
    let half = (window_m / 2.0 / res).ceil() as isize;
    let (rc, rr) = match robot {
        Some(r) => (
            ((r.x_m - origin.0) / res).floor() as isize,
            ((r.y_m - origin.1) / res).floor() as isize,
        ),
        None => (w as isize / 2, h as isize / 2),
    };
    let c0 = (rc - half).clamp(0, w as isize) as usize;
    let r0 = (rr - half).clamp(0, h as isize) as usize;
    let c1 = (rc + half).clamp(0, w as isize) as usize;
    let r1 = (rr + half).clamp(0, h as isize) as usize;
    if c1 <= c0 || r1 <= r0 {
        return None;
    }
    let coarsen = (cell_m / res).round().max(1.0) as usize;
    // A coarse cell is an obstacle when any map cell in it is, so obstacles already grow by up
    // to one coarse cell less a map cell; dilating by the full radius on top closed 0.9 m doors
    // for a 0.25 m robot (no frontier beyond them reachable). Dilate by the radius less half a
    // coarse cell: the field stays a distance estimate, the planner's finer costmap the judge.
    let cell = res * coarsen as f32;
    let inflate = ((inflate_m - cell / 2.0) / cell).round().max(0.0) as usize;
    Some(NavGrid::from_layers(
        occ,
        exp,
        w,
        (c0, r0, c1 - c0, r1 - r0),
        res,
        origin,
        coarsen,
        inflate,
    ))
}

impl Service {
    fn flush(&mut self, ctx: &mut Ctx) -> CallbackResult {
        for out in self.ranker.take_out() {
            match out {
                Out::Waypoint(mut w) => {
                    w.header = ctx.header("world");
                    self.waypoint.send(w)?;
                    self.last_waypoint = Some((w, ctx.now_ns()));
                }
                Out::Request(mut r, cands) => {
                    r.header = ctx.header("world");
                    self.request.send_slice(*r, &cands)?;
                }
                Out::Goal { x_m, y_m } => {
                    let g = PoseStamped {
                        header: ctx.header("world"),
                        pose_world_base: Pose3 {
                            x_m: f64::from(x_m),
                            y_m: f64::from(y_m),
                            ..Pose3::default()
                        },
                    };
                    self.goal.send(g)?;
                }
            }
        }
        Ok(())
    }

    fn on_odom(&mut self, ctx: &mut Ctx, o: &Odometry) -> CallbackResult {
        self.ranker
            .on_pose(Pose2::from_pose3(&o.pose_world_base), ctx.now_ns());
        self.flush(ctx)
    }

    fn on_task(&mut self, ctx: &mut Ctx, t: &Task) -> CallbackResult {
        if self.episode != t.episode_id {
            // A decision of the previous episode is not repeated into this one.
            self.episode = t.episode_id;
            self.last_waypoint = None;
        }
        self.ranker.on_task(t, ctx.now_ns());
        self.flush(ctx)
    }

    fn on_status(&mut self, ctx: &mut Ctx, s: &MissionStatus) -> CallbackResult {
        self.ranker.on_status(s, ctx.now_ns());
        self.flush(ctx)
    }

    fn on_answer(&mut self, ctx: &mut Ctx, a: &VlmAnswer) -> CallbackResult {
        self.ranker.on_answer(a, ctx.now_ns());
        self.flush(ctx)
    }

    fn on_frontiers(&mut self, ctx: &mut Ctx, s: &SliceSample<FrontierList>) -> CallbackResult {
        self.ranker.on_frontiers(s.payload(), ctx.now_ns());
        self.flush(ctx)
    }

    fn on_map(&mut self, ctx: &mut Ctx, s: &SliceSample<GridMap>) -> CallbackResult {
        match grid_window(
            s.header(),
            s.payload(),
            self.ranker.robot(),
            self.window_m,
            self.cell_m,
            self.inflate_m,
        ) {
            Some(g) => {
                let res = s.header().resolution_m as f32;
                if let Some(raw) = grid_window(
                    s.header(),
                    s.payload(),
                    self.ranker.robot(),
                    self.window_m,
                    res,
                    0.0,
                ) {
                    self.ranker.on_sight_grid(raw);
                }
                self.ranker.on_grid(g, ctx.now_ns())
            }
            None => warn!("map without occupancy and explored layers ignored"),
        }
        self.flush(ctx)
    }

    fn on_graph(&mut self, ctx: &mut Ctx, s: &SliceSample<SceneGraph>) -> CallbackResult {
        self.ranker
            .on_scene(SceneView::decode(s.header(), s.payload()), ctx.now_ns());
        self.flush(ctx)
    }

    fn on_tick(&mut self, ctx: &mut Ctx) -> CallbackResult {
        self.ranker.tick(ctx.now_ns());
        self.flush(ctx)?;
        let now = ctx.now_ns();
        if let Some((w, sent)) = &mut self.last_waypoint
            && now.saturating_sub(*sent) >= WAYPOINT_RESEND.as_nanos() as u64
        {
            w.header = ctx.header("world");
            self.waypoint.send(*w)?;
            *sent = now;
        }
        Ok(())
    }
}

/// Runs the ranker on `rt` until it is stopped; returns why and the final summary.
pub fn run(
    rt: Runtime,
    cfg: &Config,
    robot_radius_m: f32,
    camera_height_m: f32,
) -> Result<(StopReason, serde_json::Value), ServiceError> {
    let params = RankerParams {
        camera_height_m,
        ..cfg.params()
    };
    let ranker = Ranker::new(params, cfg.build_policy());
    let q = Qos::default();
    let mut state = Service {
        ranker,
        window_m: cfg.distance_window_m,
        cell_m: cfg.distance_cell_m,
        inflate_m: robot_radius_m,
        waypoint: rt.publisher(DECISION_WAYPOINT, q)?,
        goal: rt.publisher(DECISION_GOAL, q)?,
        request: rt.slice_publisher(VLM_REQUEST, Qos::sized(MAX_CANDIDATES))?,
        last_waypoint: None,
        episode: 0,
    };
    let mut exec = Executor::new();
    exec.on_message(
        rt.subscriber(SENSOR_ODOM, seeker_runtime::topics::odometry())?,
        Service::on_odom,
    )
    .on_message(rt.subscriber(MISSION_TASK, q)?, Service::on_task)
    .on_message(rt.subscriber(MISSION_STATUS, q)?, Service::on_status)
    .on_message(rt.subscriber(VLM_ANSWER, q)?, Service::on_answer)
    .on_slice(
        rt.slice_subscriber(MAP_FRONTIERS, Qos::sized(MAX_CANDIDATES))?,
        WaitMode::Block,
        Service::on_frontiers,
    )
    .on_slice(
        rt.slice_subscriber(MAP_BEV, Qos::sized(1))?,
        WaitMode::Block,
        Service::on_map,
    )
    .on_slice(
        rt.slice_subscriber(GRAPH_SCENE, Qos::sized(GRAPH_ELEMENTS))?,
        WaitMode::Block,
        Service::on_graph,
    )
    .every(
        "decide",
        Duration::from_millis(cfg.tick_ms),
        Service::on_tick,
    );
    info!(policy = ?cfg.policy, "candidate_ranker starting");
    let reason = exec.run(rt, &mut state)?;
    let summary = state.ranker.summary();
    info!(
        decisions = state.ranker.stats.decisions,
        fallbacks = state.ranker.stats.fallbacks,
        "candidate_ranker stopped"
    );
    Ok((reason, summary))
}

/// Writes the summary into the run's output directory (`SEEKER_RUN_OUT`), when the run has one.
pub fn write_summary(summary: &serde_json::Value) -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os(seeker_runtime::env::ENV_RUN_OUT)?);
    let path = dir.join(SUMMARY_FILE);
    let text = serde_json::to_string_pretty(summary).unwrap_or_default();
    match std::fs::create_dir_all(&dir).and_then(|()| std::fs::write(&path, text)) {
        Ok(()) => Some(path),
        Err(e) => {
            warn!(error = %e, path = %path.display(), "ranker summary not written");
            None
        }
    }
}

/// Entry point of `seeker service candidate_ranker`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args.config_file();
    cfg.validate(file)?;
    let robot = robot::resolve(&cfg.robot)?;
    let rt = Runtime::new(RuntimeOptions::new(&args.name, args.env.clone()))?;
    let (reason, summary) = run(
        rt,
        &cfg,
        robot.footprint_radius_m as f32,
        robot.camera.z_m as f32,
    )?;
    if let Some(p) = write_summary(&summary) {
        info!(path = %p.display(), "ranker summary written");
    }
    Ok(reason)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::DistanceField;
    use ipc_types::grid::GRID_MAX_LAYERS;

    /// An `n × n` two-layer map header with its lower-left corner at (`origin_m`, `origin_m`).
    fn square_map(n: u32, resolution_m: f64, origin_m: f64, layers: [u8; 2]) -> GridMap {
        let mut kinds = [layer_kind::UNUSED; GRID_MAX_LAYERS];
        kinds[..2].copy_from_slice(&layers);
        GridMap {
            width: n,
            height: n,
            layer_count: 2,
            resolution_m,
            origin_x_m: origin_m,
            origin_y_m: origin_m,
            layer_kinds: kinds,
            ..GridMap::default()
        }
    }

    #[test]
    fn the_map_window_is_cut_around_the_robot_from_the_named_layers() {
        let n = 100;
        // Explored first, occupancy second: the window finds layers by kind, not position.
        let m = square_map(n, 0.1, -5.0, [layer_kind::EXPLORED, layer_kind::OCCUPANCY]);
        let mut cells = vec![1u8; 2 * (n * n) as usize];
        cells[(n * n) as usize..].fill(0);
        cells[(n * n + 50 * n + 60) as usize] = 1; // obstacle at (1.0, 0.0)
        let robot = Pose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        let g = grid_window(&m, &cells, Some(robot), 4.0, 0.1, 0.0).unwrap();
        assert_eq!((g.width, g.height), (40, 40));
        assert!((g.origin_x_m + 2.0).abs() < 1e-5);
        assert_eq!(g.at(1.05, 0.05), crate::grid::Cell::Occupied);
        assert_eq!(g.at(0.05, 0.05), crate::grid::Cell::Free);
        let no_layers = GridMap {
            layer_count: 0,
            ..m
        };
        assert!(grid_window(&no_layers, &cells, Some(robot), 4.0, 0.1, 0.0).is_none());
        assert!(grid_window(&m, &cells[..10], Some(robot), 4.0, 0.1, 0.0).is_none());
    }

    #[test]
    fn a_door_the_robot_fits_through_stays_open_on_the_coarse_field() {
        // A 5 cm map, a wall across it at x = 2.0–2.1 m with a door of 0.7 m (a 0.9 m door whose
        // jambs the depth camera mapped two cells too wide) or 0.45 m; the 0.25 m robot fits the
        // first (the planner's lethal band is 0.27 m) but not the second.
        let n = 100u32;
        let m = square_map(n, 0.05, 0.0, [layer_kind::OCCUPANCY, layer_kind::EXPLORED]);
        let reach = |door_rows: std::ops::Range<u32>| {
            let mut cells = vec![0u8; 2 * (n * n) as usize];
            cells[(n * n) as usize..].fill(1);
            for r in 0..n {
                if !door_rows.contains(&r) {
                    for c in 40..42 {
                        cells[(r * n + c) as usize] = 1;
                    }
                }
            }
            let robot = Pose2 {
                x_m: 1.0,
                y_m: 2.5,
                yaw_rad: 0.0,
            };
            let g = grid_window(&m, &cells, Some(robot), 5.0, 0.1, 0.25).unwrap();
            let f = DistanceField::compute(g, crate::grid::FieldParams::default(), 1.0, 2.5);
            f.distance_m(3.0, 2.5)
        };
        // Doors off the coarse grid's cell edges as well as on them.
        for start in [41, 42, 43] {
            let d = reach(start..start + 14);
            assert!(
                d.is_some_and(|d| d < 3.0),
                "0.7 m door from row {start}: {d:?}"
            );
            assert_eq!(
                reach(start..start + 9),
                None,
                "0.45 m door from row {start}"
            );
        }
    }
}
