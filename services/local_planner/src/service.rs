//! The process adapter: `map/bev`, `sensor/odom`, `decision/waypoint`, `mission/task` in;
//! `cmd/velocity` and `mission/status` out at the control rate. Every decision is the
//! [`Planner`]'s; this module only converts messages and keeps time.

use std::time::Duration;

use ipc_types::{
    GridMap, MissionStatus, Odometry, Task, Twist2, VelocityCommand, Waypoint, layer_kind,
    planner_state,
};
use seeker_runtime::ports::PortError;
use seeker_runtime::{
    CallbackResult, ConfigError, Ctx, Executor, Publisher, Qos, Runtime, RuntimeError,
    RuntimeOptions, ServiceArgs, ServiceResult, SliceSample, StopReason, WaitMode, load_config,
    robot,
};
use tracing::{debug, info, warn};

use crate::config::Config;
use crate::costmap::GridView;
use crate::geometry::Pose2;
use crate::planner::{Goal, Planner, PlannerParams, PlannerStats};

/// The BEV map in.
pub const MAP_BEV: &str = "map/bev";
/// The pose in (odometry in the world frame, as the map is built).
pub const SENSOR_ODOM: &str = "sensor/odom";
/// The ranker's decisions in.
pub const DECISION_WAYPOINT: &str = "decision/waypoint";
/// The task in (a new episode id resets the planner).
pub const MISSION_TASK: &str = "mission/task";
/// Velocity commands out.
pub const CMD_VELOCITY: &str = "cmd/velocity";
/// Planner state out.
pub const MISSION_STATUS: &str = "mission/status";

/// QoS of `cmd/velocity` (the simulator and a base driver open it with the same).
pub fn cmd_qos() -> Qos {
    Qos {
        buffer: 4,
        ..Qos::default()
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
    planner: Planner,
    cmd: Publisher<VelocityCommand>,
    status: Publisher<MissionStatus>,
    last_state: u32,
}

impl Service {
    fn on_map(&mut self, _ctx: &mut Ctx, s: &SliceSample<GridMap>) -> CallbackResult {
        let h = s.header();
        let n = h.width as usize * h.height as usize;
        let layers = (h.layer_count as usize).min(h.layer_kinds.len());
        let find = |kind: u8| (0..layers).find(|&l| h.layer_kinds[l] == kind);
        let (Some(occ), Some(exp)) = (find(layer_kind::OCCUPANCY), find(layer_kind::EXPLORED))
        else {
            return Err("map without occupancy and explored layers; ignored".into());
        };
        let data = s.payload();
        let view = GridView {
            width: h.width as usize,
            height: h.height as usize,
            resolution_m: h.resolution_m,
            origin_x_m: h.origin_x_m,
            origin_y_m: h.origin_y_m,
            occupancy: &data[occ * n..(occ + 1) * n],
            explored: &data[exp * n..(exp + 1) * n],
        };
        self.planner.on_map(h.header.stamp_ns, &view)?;
        Ok(())
    }

    fn on_odom(&mut self, _ctx: &mut Ctx, o: &Odometry) -> CallbackResult {
        let p = o.pose_world_base;
        let yaw = Pose2::yaw_of_quaternion(p.qw, p.qx, p.qy, p.qz);
        self.planner
            .on_pose(o.header.stamp_ns, Pose2::new(p.x_m, p.y_m, yaw));
        Ok(())
    }

    fn on_waypoint(&mut self, _ctx: &mut Ctx, w: &Waypoint) -> CallbackResult {
        let goal = Goal::from_waypoint(w)?;
        if self.planner.on_waypoint(goal) {
            debug!(
                decision = goal.decision_id,
                kind = goal.kind,
                x = goal.point.x,
                y = goal.point.y,
                policy = w.policy.as_str(),
                "new waypoint"
            );
        }
        Ok(())
    }

    fn on_task(&mut self, _ctx: &mut Ctx, t: &Task) -> CallbackResult {
        self.planner.on_task(t.episode_id);
        Ok(())
    }

    fn on_control(&mut self, ctx: &mut Ctx) -> CallbackResult {
        let out = self.planner.step(ctx.now_ns());
        if out.state != self.last_state {
            let name = state_name(out.state);
            match out.state {
                planner_state::STOPPED_AT_TARGET | planner_state::ARRIVED => {
                    info!(state = name, decision = out.decision_id, "waypoint reached")
                }
                planner_state::NO_PATH => warn!(
                    decision = out.decision_id,
                    error = ?self.planner.plan_error(),
                    "no path to the waypoint"
                ),
                planner_state::STALE_INPUT => warn!(
                    map_age_ms = out.map_age_ms,
                    pose_age_ms = out.pose_age_ms,
                    "input stale; stopping"
                ),
                _ => debug!(state = name, decision = out.decision_id, "state"),
            }
            self.last_state = out.state;
        }
        self.cmd.send(VelocityCommand {
            header: ctx.header("base"),
            twist_base: Twist2 {
                vx_mps: out.twist.v_mps,
                vy_mps: 0.0,
                wz_radps: out.twist.w_radps,
            },
        })?;
        let f = |v: f64| if v.is_finite() { v as f32 } else { f32::NAN };
        self.status.send(MissionStatus {
            header: ctx.header("world"),
            state: out.state,
            _reserved: 0,
            decision_id: out.decision_id,
            remaining_m: f(out.remaining_m),
            travelled_m: out.travelled_m as f32,
            map_age_ms: f(out.map_age_ms),
            pose_age_ms: f(out.pose_age_ms),
        })?;
        Ok(())
    }
}

/// Name of a `planner_state` value, for logs.
pub fn state_name(state: u32) -> &'static str {
    match state {
        planner_state::IDLE => "idle",
        planner_state::DRIVING => "driving",
        planner_state::ARRIVED => "arrived",
        planner_state::STOPPED_AT_TARGET => "stopped_at_target",
        planner_state::STALE_INPUT => "stale_input",
        planner_state::NO_PATH => "no_path",
        _ => "unknown",
    }
}

/// Median of the replan times in milliseconds (NaN without replans).
pub fn median_plan_ms(stats: &PlannerStats) -> f64 {
    let mut v = stats.plan_ns.clone();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_unstable();
    v[v.len() / 2] as f64 / 1e6
}

/// Runs the planner on `rt` until it is stopped.
pub fn run(
    rt: Runtime,
    params: PlannerParams,
    control_period: Duration,
) -> Result<(StopReason, PlannerStats), ServiceError> {
    let mut state = Service {
        planner: Planner::new(params),
        cmd: rt.publisher(CMD_VELOCITY, cmd_qos())?,
        status: rt.publisher(MISSION_STATUS, Qos::default())?,
        last_state: 0,
    };
    let mut exec = Executor::new();
    exec.on_slice(
        rt.slice_subscriber(MAP_BEV, Qos::default())?,
        WaitMode::Block,
        Service::on_map,
    )
    .on_message(
        rt.subscriber(SENSOR_ODOM, seeker_runtime::topics::odometry())?,
        Service::on_odom,
    )
    .on_message(
        rt.subscriber(DECISION_WAYPOINT, Qos::default())?,
        Service::on_waypoint,
    )
    .on_message(
        rt.subscriber(MISSION_TASK, Qos::default())?,
        Service::on_task,
    )
    .every("control", control_period, Service::on_control);
    info!("local_planner starting");
    let reason = exec.run(rt, &mut state)?;
    let stats = state.planner.stats.clone();
    info!(
        replans = stats.plan_ns.len(),
        plan_ms_p50 = median_plan_ms(&stats),
        plans_failed = stats.plans_failed,
        collision_stops = stats.collision_stops,
        escapes = stats.escapes,
        no_path_escapes = stats.no_path_escapes,
        blocked_replans = stats.blocked_replans,
        remembered_cells = stats.remembered_cells,
        trail_plans = stats.trail_plans,
        stalls = stats.stalls,
        driven_cleared_cells = stats.driven_cleared_cells,
        "local_planner stopped"
    );
    Ok((reason, stats))
}

/// Entry point of `seeker service local_planner`.
pub fn main(args: ServiceArgs) -> ServiceResult {
    let cfg: Config = load_config(args.config.as_deref(), &args.overrides)?;
    let file = args.config_file();
    let robot = robot::resolve(&cfg.robot)?;
    let params = cfg.resolve(&robot, file)?;
    let rt = Runtime::new(RuntimeOptions::new(&args.name, args.env.clone()))?;
    let period = Duration::from_millis(cfg.control_period_ms);
    Ok(run(rt, params, period)?.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_state_has_a_name_and_the_median_is_of_the_sorted_times() {
        for s in 1..=6 {
            assert_ne!(state_name(s), "unknown");
        }
        assert_eq!(state_name(42), "unknown");
        let stats = PlannerStats {
            plan_ns: vec![5_000_000, 1_000_000, 3_000_000],
            ..PlannerStats::default()
        };
        assert_eq!(median_plan_ms(&stats), 3.0);
        assert!(median_plan_ms(&PlannerStats::default()).is_nan());
    }
}
