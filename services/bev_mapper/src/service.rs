//! The process adapter: `sensor/depth`, `sensor/scan`, `sensor/odom` and the optional
//! `decision/goal` in; `map/bev`, `map/frontiers`, `map/crop`, `map/crop_layers` out, zero-copy. Every decision is delegated to [`Mapper`] and [`Frontiers`].
//!
//! Dropped frames are counted in [`Mapper::counters`] and summarised at WARN at most every few
//! seconds, never once per frame.

use std::path::{Path, PathBuf};
use std::time::Duration;

use ipc_types::{
    CameraIntrinsics, DepthImage, FrontierList, GridMap, LaserScan, Odometry, PoseStamped,
    RgbImage, layer_kind,
};
use seeker_runtime::ports::PortError;
use seeker_runtime::{
    CallbackResult, ConfigError, Ctx, Executor, Qos, Runtime, RuntimeError, RuntimeOptions,
    ServiceArgs, ServiceResult, SlicePublisher, SliceSample, StopReason, WaitMode, load_config,
    robot,
};
use serde::Deserialize;
use tracing::{info, warn};

use crate::checkpoint;
use crate::crop::{self, CROP_PX, Overlay};
use crate::frontiers::{FrontierParams, Frontiers};
use crate::mapper::Mapper;
use crate::params::MapParams;

/// Posed depth frames in.
pub const SENSOR_DEPTH: &str = "sensor/depth";
/// Posed scans in.
pub const SENSOR_SCAN: &str = "sensor/scan";
/// Odometry in.
pub const SENSOR_ODOM: &str = "sensor/odom";
/// The global map: `GridMap` with layers occupancy, explored.
pub const MAP_BEV: &str = "map/bev";
/// Frontier candidates.
pub const MAP_FRONTIERS: &str = "map/frontiers";
/// The BEV crop image.
pub const MAP_CROP: &str = "map/crop";
/// The four-channel crop of §C.2 beside the image: `GridMap` with layers occupancy, explored,
/// footprint, trajectory, 448² cells around the robot.
pub const MAP_CROP_LAYERS: &str = "map/crop_layers";
/// The detected goal (optional publisher): drawn orange in the crop image; none drawn until one
/// arrives.
pub const DECISION_GOAL: &str = "decision/goal";

/// The service config (`[services.bev_mapper] settings`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Robot description (footprint radius for the obstacle dilation).
    pub robot: String,
    /// Period of the full `map/bev` publication.
    pub map_period_ms: u64,
    /// Full frontier recompute every this many updates (catches components split by obstacles).
    pub full_recompute_every: u32,
    /// Smallest frontier piece, in cells.
    pub frontier_min_cells: usize,
    /// Keep only LiDAR beams within this sector around the heading; 0 keeps all (§C.7: 79°).
    pub scan_sector_deg: f32,
    /// LiDAR beams outside this sector around the heading map obstacles but explore nothing, so
    /// frontiers stay until the camera has looked (§C.7's camera-facing sector). Unset: the
    /// robot camera's horizontal field of view; 0: every beam explores.
    pub scan_explore_sector_deg: Option<f32>,
    /// Map checkpoint file; empty disables checkpoints. Restored at start when it exists.
    pub checkpoint_path: String,
    /// Period of checkpoint writes.
    pub checkpoint_period_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            robot: "wheeled".into(),
            map_period_ms: 1000,
            full_recompute_every: 20,
            frontier_min_cells: FrontierParams::default().min_size_cells,
            scan_sector_deg: 0.0,
            scan_explore_sector_deg: None,
            checkpoint_path: String::new(),
            checkpoint_period_s: 10.0,
        }
    }
}

impl Config {
    /// Checks value ranges; `file` names the config in errors.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let bad = |key: &str, message: &str| ConfigError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message: message.to_owned(),
        };
        if self.map_period_ms == 0 {
            return Err(bad("map_period_ms", "must be positive"));
        }
        if self.full_recompute_every == 0 {
            return Err(bad("full_recompute_every", "must be at least 1"));
        }
        if !(0.0..=360.0).contains(&self.scan_sector_deg) {
            return Err(bad("scan_sector_deg", "must lie in [0, 360]"));
        }
        if self
            .scan_explore_sector_deg
            .is_some_and(|d| !(0.0..=360.0).contains(&d))
        {
            return Err(bad("scan_explore_sector_deg", "must lie in [0, 360]"));
        }
        if !(self.checkpoint_period_s.is_finite() && self.checkpoint_period_s > 0.0) {
            return Err(bad("checkpoint_period_s", "must be a positive number"));
        }
        Ok(())
    }
}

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
    mapper: Mapper,
    frontiers: Frontiers,
    current: Vec<ipc_types::Frontier>,
    updates: u32,
    full_every: u32,
    bev: SlicePublisher<GridMap>,
    list: SlicePublisher<FrontierList>,
    crop: SlicePublisher<RgbImage>,
    crop_layers: SlicePublisher<GridMap>,
    goal: Option<[f64; 2]>,
    footprint_radius_m: f64,
    layers_buf: Vec<u8>,
    checkpoint: Option<PathBuf>,
    reported_drops: u64,
    crop_buf: Vec<u8>,
}

impl Service {
    fn on_odom(&mut self, _ctx: &mut Ctx, o: &Odometry) -> CallbackResult {
        let _ = self.mapper.on_odometry(o);
        Ok(())
    }

    fn on_goal(&mut self, _ctx: &mut Ctx, g: &PoseStamped) -> CallbackResult {
        let p = &g.pose_world_base;
        self.goal = (p.x_m.is_finite() && p.y_m.is_finite()).then_some([p.x_m, p.y_m]);
        Ok(())
    }

    fn on_depth(&mut self, ctx: &mut Ctx, s: &SliceSample<DepthImage>) -> CallbackResult {
        // Stage names match the orchestrator's latency budget (thesis Table 5.4).
        let mapper = &mut self.mapper;
        if ctx.stage("map_update", || {
            mapper.on_depth(s.header(), s.payload()).is_ok()
        }) {
            self.after_update(ctx)?;
        }
        Ok(())
    }

    fn on_scan(&mut self, ctx: &mut Ctx, s: &SliceSample<LaserScan>) -> CallbackResult {
        let mapper = &mut self.mapper;
        if ctx.stage("scan_update", || {
            mapper.on_scan(s.header(), s.payload()).is_ok()
        }) {
            self.after_update(ctx)?;
        }
        Ok(())
    }

    fn after_update(&mut self, ctx: &mut Ctx) -> CallbackResult {
        let Some(robot) = self.mapper.robot() else {
            return Ok(());
        };
        let seq = self.mapper.last_frame_seq;
        self.updates += 1;
        let full = self.updates.is_multiple_of(self.full_every);
        let (frontiers, map) = (&mut self.frontiers, &mut self.mapper.map);
        let had = !self.current.is_empty();
        self.current = ctx.stage("frontiers", || {
            if full {
                frontiers.recompute(map, &robot, seq)
            } else {
                frontiers.update(map, &robot, seq)
            }
        });
        if had && self.current.is_empty() {
            // Exploration is over as far as the map can tell; say why, for the operator.
            info!(
                x_m = robot.x_m,
                y_m = robot.y_m,
                full,
                frontier_cells = self.frontiers.cells().len(),
                "no frontier left"
            );
        }
        let header = FrontierList {
            header: ctx.header("world"),
            count: self.current.len() as u32,
            _reserved: 0,
        };
        let mut loan = self.list.loan(header)?;
        loan.write_from_slice(&self.current);
        loan.send()?;

        let img = RgbImage {
            header: ctx.header("world"),
            camera: CameraIntrinsics {
                width: CROP_PX as u32,
                height: CROP_PX as u32,
                ..CameraIntrinsics::default()
            },
            stride_bytes: (CROP_PX * 3) as u32,
            ..RgbImage::default()
        };
        let mut loan = self.crop.loan(img)?;
        let overlay = Overlay {
            robot,
            frontiers: &self.current,
            trajectory: self.mapper.trajectory(),
            hfov_rad: self.mapper.last_hfov_rad,
            goal: self.goal,
        };
        // Rendered into a reused buffer, then copied once into the loan (the loan exposes only
        // uninitialised memory).
        let (map, buf) = (&self.mapper.map, &mut self.crop_buf);
        ctx.stage("crop", || crop::render(map, &overlay, buf));
        loan.write_from_slice(&self.crop_buf);
        loan.send()?;

        crop::render_layers(
            &self.mapper.map,
            &robot,
            self.mapper.trajectory(),
            self.footprint_radius_m,
            &mut self.layers_buf,
        );
        let (x0, y0) = crop::crop_origin_m(&self.mapper.map, &robot);
        let mut kinds = [layer_kind::UNUSED; ipc_types::grid::GRID_MAX_LAYERS];
        kinds[..crop::LAYERS].copy_from_slice(&[
            layer_kind::OCCUPANCY,
            layer_kind::EXPLORED,
            layer_kind::FOOTPRINT,
            layer_kind::TRAJECTORY,
        ]);
        let header = GridMap {
            header: ctx.header("world"),
            width: CROP_PX as u32,
            height: CROP_PX as u32,
            layer_count: crop::LAYERS as u32,
            _reserved: 0,
            resolution_m: self.mapper.map.resolution_m(),
            origin_x_m: x0,
            origin_y_m: y0,
            layer_kinds: kinds,
        };
        let mut loan = self.crop_layers.loan(header)?;
        loan.write_from_slice(&self.layers_buf);
        loan.send()?;
        Ok(())
    }

    fn on_map(&mut self, ctx: &mut Ctx) -> CallbackResult {
        let m = &self.mapper.map;
        let n = m.size();
        let (ox, oy) = m.origin_m();
        let mut kinds = [layer_kind::UNUSED; ipc_types::grid::GRID_MAX_LAYERS];
        kinds[0] = layer_kind::OCCUPANCY;
        kinds[1] = layer_kind::EXPLORED;
        let header = GridMap {
            header: ctx.header("world"),
            width: n as u32,
            height: n as u32,
            layer_count: 2,
            _reserved: 0,
            resolution_m: m.resolution_m(),
            origin_x_m: ox,
            origin_y_m: oy,
            layer_kinds: kinds,
        };
        let (occ, exp) = (m.occupancy(), m.explored());
        let mut loan = self.bev.loan(header)?;
        // Two plain copies: an element-wise fill that picks the layer per cell cost ~6 ms for
        // the 1344² map.
        loan.write_parts(&[occ, exp]);
        loan.send()?;
        let drops =
            self.mapper.counters.frames_dropped() + self.mapper.counters.samples_malformed();
        if drops != self.reported_drops {
            let c = &self.mapper.counters;
            warn!(
                frames_dropped = c.frames_dropped(),
                size_mismatch = c.frames_size_mismatch,
                bad_pose = c.frames_bad_pose,
                pose_jump = c.frames_pose_jump,
                samples_infinite = c.samples_infinite,
                samples_negative = c.samples_negative,
                "bad input dropped"
            );
            self.reported_drops = drops;
        }
        Ok(())
    }

    fn on_checkpoint(&mut self, _ctx: &mut Ctx) -> CallbackResult {
        if let Some(p) = &self.checkpoint
            && let Err(e) = checkpoint::save(&self.mapper.map, p)
        {
            warn!(error = %e, "map checkpoint not written");
        }
        Ok(())
    }
}

/// Runs bev_mapper on `rt` until it is stopped, for a robot of footprint `robot_radius_m` whose
/// camera sees `camera_hfov_deg` wide.
pub fn run(
    rt: Runtime,
    cfg: &Config,
    robot_radius_m: f64,
    camera_hfov_deg: f64,
) -> Result<(StopReason, Mapper), ServiceError> {
    let params = MapParams {
        robot_radius_m,
        scan_sector_deg: cfg.scan_sector_deg,
        scan_explore_sector_deg: cfg
            .scan_explore_sector_deg
            .unwrap_or(camera_hfov_deg as f32),
        ..MapParams::default()
    };
    let mut mapper = Mapper::new(params);
    let checkpoint = (!cfg.checkpoint_path.is_empty()).then(|| PathBuf::from(&cfg.checkpoint_path));
    if let Some(p) = checkpoint.as_deref().filter(|p| p.exists()) {
        match checkpoint::restore(&mut mapper.map, p) {
            Ok(()) => info!(path = %p.display(), "map restored from checkpoint"),
            Err(e) => warn!(error = %e, "checkpoint not restored; starting empty"),
        }
    }
    let n = params.size_cells;
    let fparams = FrontierParams {
        min_size_cells: cfg.frontier_min_cells,
        ..FrontierParams::default()
    };
    let mut state = Service {
        frontiers: Frontiers::new(fparams, n),
        mapper,
        current: Vec::new(),
        updates: 0,
        full_every: cfg.full_recompute_every,
        bev: rt.slice_publisher(MAP_BEV, Qos::sized(2 * n * n))?,
        list: rt.slice_publisher(MAP_FRONTIERS, Qos::sized(fparams.max_candidates))?,
        crop: rt.slice_publisher(MAP_CROP, Qos::sized(CROP_PX * CROP_PX * 3))?,
        crop_layers: rt.slice_publisher(
            MAP_CROP_LAYERS,
            Qos::sized(crop::LAYERS * CROP_PX * CROP_PX),
        )?,
        goal: None,
        footprint_radius_m: robot_radius_m,
        layers_buf: vec![0; crop::LAYERS * CROP_PX * CROP_PX],
        checkpoint,
        reported_drops: 0,
        crop_buf: vec![0; CROP_PX * CROP_PX * 3],
    };
    let q = Qos::sized(1);
    let mut exec = Executor::new();
    exec.on_message(
        rt.subscriber(SENSOR_ODOM, seeker_runtime::topics::odometry())?,
        Service::on_odom,
    )
    .on_message(rt.subscriber(DECISION_GOAL, q)?, Service::on_goal)
    .on_slice(
        rt.slice_subscriber(SENSOR_DEPTH, q)?,
        WaitMode::Block,
        Service::on_depth,
    )
    .on_slice(
        rt.slice_subscriber(SENSOR_SCAN, q)?,
        WaitMode::Block,
        Service::on_scan,
    )
    .every(
        "map",
        Duration::from_millis(cfg.map_period_ms),
        Service::on_map,
    );
    if state.checkpoint.is_some() {
        exec.every(
            "checkpoint",
            Duration::from_secs_f64(cfg.checkpoint_period_s),
            Service::on_checkpoint,
        );
    }
    info!(robot = cfg.robot, "bev_mapper starting");
    let reason = exec.run(rt, &mut state)?;
    state.on_checkpoint_final();
    let c = state.mapper.counters;
    info!(
        depth_frames = c.depth_frames,
        scan_frames = c.scan_frames,
        frames_dropped = c.frames_dropped(),
        recentres = c.recentres,
        "bev_mapper stopped"
    );
    Ok((reason, state.mapper))
}

impl Service {
    fn on_checkpoint_final(&mut self) {
        if let Some(p) = &self.checkpoint
            && let Err(e) = checkpoint::save(&self.mapper.map, p)
        {
            warn!(error = %e, "final map checkpoint not written");
        }
    }
}

/// Entry point of `seeker service bev_mapper`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args.config_file();
    cfg.validate(file)?;
    let robot = robot::resolve(&cfg.robot)?;
    let rt = Runtime::new(RuntimeOptions::new(&args.name, args.env.clone()))?;
    Ok(run(rt, &cfg, robot.footprint_radius_m, robot.camera.hfov_deg)?.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_runtime::config::parse_config;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        let c: Config = parse_config(Path::new("bev.toml"), text, &[])?;
        c.validate(Path::new("bev.toml"))?;
        Ok(c)
    }

    #[test]
    fn an_empty_config_gives_valid_defaults() {
        assert_eq!(parse("").unwrap(), Config::default());
    }

    #[test]
    fn out_of_range_and_unknown_keys_are_refused_naming_the_key() {
        for (text, key) in [
            ("map_period_ms = 0", "map_period_ms"),
            ("full_recompute_every = 0", "full_recompute_every"),
            ("scan_sector_deg = 400.0", "scan_sector_deg"),
            ("scan_explore_sector_deg = -1.0", "scan_explore_sector_deg"),
        ] {
            match parse(text) {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: expected Invalid, got {other:?}"),
            }
        }
        assert!(matches!(
            parse("map_period = 5"),
            Err(ConfigError::Key { .. })
        ));
    }
}
