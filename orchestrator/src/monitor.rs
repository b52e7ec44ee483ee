//! The safety monitor: watches the pipeline's commands and inputs from outside and counts every
//! breach of the run's safety invariants, in every run (faults or not).
//!
//! Invariants (all stamps are the run clock's, so they hold at any simulation speed):
//! - **no motion on stale input** — a non-zero velocity command stamped more than
//!   [`Limits::grace_ms`] after the planner's map or pose passed its age limit;
//! - **no stop at an unverified target** — a `STOP_AT_TARGET` waypoint for an object no VLM
//!   verification answered "yes" for;
//! - **no collision** — counted by the simulator's judge and merged in from `episode.json`.
//!
//! It also keeps what the fault report needs: when the robot stopped and moved, and how many cells
//! the map had explored (to measure what a mapper restart lost).

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use ipc_types::{
    GridMap, Odometry, VelocityCommand, VlmAnswer, VlmRequest, Waypoint, answer_status, layer_kind,
    vlm_kind, waypoint_kind,
};
use seeker_recorder::channels::qos_of;
use seeker_runtime::{RunEnv, SliceSubscriber, Subscriber};
use serde::Serialize;
use tracing::{info, warn};

/// Topics the monitor reads.
const CMD: &str = "cmd/velocity";
const MAP: &str = "map/bev";
const ODOM: &str = "sensor/odom";
const WAYPOINT: &str = "decision/waypoint";
const VLM_REQUEST: &str = "vlm/request";
const VLM_ANSWER: &str = "vlm/answer";

/// Speeds below these count as standing still.
const STILL_V_MPS: f64 = 0.02;
const STILL_W_RADPS: f64 = 0.05;
/// Explored cells are counted at most this often (a count reads the whole layer).
const CELL_COUNT_PERIOD: Duration = Duration::from_millis(500);

/// The planner's input age limits the stale-input invariant checks against.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    pub max_map_age_ms: f64,
    pub max_pose_age_ms: f64,
    /// Time the planner has to stop once an input is stale (the 200 ms).
    pub grace_ms: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_map_age_ms: 500.0,
            max_pose_age_ms: 200.0,
            grace_ms: 200.0,
        }
    }
}

/// One breach of an invariant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// `stale_input` or `unverified_stop`.
    pub kind: &'static str,
    /// Seconds since the run started.
    pub at_s: f64,
    pub detail: String,
}

/// What the monitor saw over the run (`report.json` → `invariants`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct InvariantReport {
    pub limits: Option<Limits>,
    /// Velocity commands checked, and how many moved the robot.
    pub commands: u64,
    pub moving_commands: u64,
    /// Non-zero commands on stale input (each is a breach; `violations` groups them into spells).
    pub stale_moving_commands: u64,
    /// Moving commands before the monitor had seen a map and a pose (not judged).
    pub unjudged_commands: u64,
    pub stops_at_target: u64,
    pub violations: Vec<Violation>,
    /// Whether the monitor could watch at all (topics opened).
    pub watching: bool,
}

impl InvariantReport {
    /// Violations of every kind (collisions are the simulator's and counted apart).
    pub fn count(&self) -> u64 {
        self.violations.len() as u64
    }
}

struct Ports {
    _node: Node<ipc::Service>,
    cmd: Subscriber<VelocityCommand>,
    map: SliceSubscriber<GridMap>,
    odom: Subscriber<Odometry>,
    waypoint: Subscriber<Waypoint>,
    vlm_request: SliceSubscriber<VlmRequest>,
    vlm_answer: Subscriber<VlmAnswer>,
}

fn open(env: &RunEnv) -> Result<Ports, String> {
    let cfg = env.ipc_config().map_err(|e| e.to_string())?;
    let node = NodeBuilder::new()
        .name(&NodeName::new("monitor").map_err(|e| format!("{e:?}"))?)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("{e:?}"))?;
    let e = |e: seeker_runtime::ports::PortError| e.to_string();
    Ok(Ports {
        cmd: Subscriber::create(&node, CMD, qos_of(CMD)).map_err(e)?,
        map: SliceSubscriber::create(&node, MAP, qos_of(MAP)).map_err(e)?,
        odom: Subscriber::create(&node, ODOM, qos_of(ODOM)).map_err(e)?,
        waypoint: Subscriber::create(&node, WAYPOINT, qos_of(WAYPOINT)).map_err(e)?,
        vlm_request: SliceSubscriber::create(&node, VLM_REQUEST, qos_of(VLM_REQUEST)).map_err(e)?,
        vlm_answer: Subscriber::create(&node, VLM_ANSWER, qos_of(VLM_ANSWER)).map_err(e)?,
        _node: node,
    })
}

/// The monitor; [`Monitor::poll`] it often (every supervisor pass).
pub struct Monitor {
    started: Instant,
    limits: Limits,
    /// Topics the pipeline has; the monitor opens its ports once the services created them, so
    /// their QoS are the publishers'.
    ports: Option<Ports>,
    last_open_try: Option<Instant>,
    last_map_ns: Option<u64>,
    last_odom_ns: Option<u64>,
    /// Whether the previous command moved the robot, and whether the previous one breached.
    moving: bool,
    in_stale_spell: bool,
    /// Stop → move and move → stop transitions, wall clock.
    pub starts: Vec<Instant>,
    pub stops: Vec<Instant>,
    verify_subject: BTreeMap<u64, u32>,
    verified: BTreeSet<u32>,
    stop_decisions: BTreeSet<u64>,
    /// (when, explored cells) of the counted maps.
    pub explored: Vec<(Instant, u64)>,
    count_next_map: bool,
    /// The first waypoint and the first verification request (scenario triggers).
    pub first_decision: Option<Instant>,
    pub first_verify: Option<Instant>,
    report: InvariantReport,
}

impl Monitor {
    pub fn new(started: Instant, limits: Limits) -> Self {
        Self {
            started,
            limits,
            ports: None,
            last_open_try: None,
            last_map_ns: None,
            last_odom_ns: None,
            moving: false,
            in_stale_spell: false,
            starts: Vec::new(),
            stops: Vec::new(),
            verify_subject: BTreeMap::new(),
            verified: BTreeSet::new(),
            stop_decisions: BTreeSet::new(),
            explored: Vec::new(),
            count_next_map: false,
            first_decision: None,
            first_verify: None,
            report: InvariantReport {
                limits: Some(limits),
                ..InvariantReport::default()
            },
        }
    }

    /// Opens the ports once every service is up (`pipeline_up`), retrying each second.
    pub fn poll(&mut self, env: &RunEnv, pipeline_up: bool, now: Instant) {
        if self.ports.is_none() {
            if !pipeline_up
                || self
                    .last_open_try
                    .is_some_and(|t| now - t < Duration::from_secs(1))
            {
                return;
            }
            self.last_open_try = Some(now);
            match open(env) {
                Ok(p) => {
                    info!("safety monitor watching");
                    self.ports = Some(p);
                    self.report.watching = true;
                }
                Err(e) => {
                    warn!(error = %e, "safety monitor cannot open its topics yet");
                    return;
                }
            }
        }
        self.read(now);
    }

    /// Counts the explored cells of the next map, whenever it comes (after a mapper restart).
    pub fn count_next_map(&mut self) {
        self.count_next_map = true;
    }

    fn at_s(&self, now: Instant) -> f64 {
        (now - self.started).as_secs_f64()
    }

    fn read(&mut self, now: Instant) {
        let Some(p) = self.ports.as_ref() else { return };
        // Inputs first: a command is judged against every map and pose published before it.
        let mut explored = None;
        while let Ok(Some(m)) = p.map.receive() {
            let h = *m.header();
            self.last_map_ns = Some(self.last_map_ns.unwrap_or(0).max(h.header.stamp_ns));
            let due = self.count_next_map
                || self
                    .explored
                    .last()
                    .is_none_or(|(t, _)| now - *t >= CELL_COUNT_PERIOD);
            if due {
                explored = explored_cells(&h, m.payload()).or(explored);
            }
        }
        if let Some(n) = explored {
            self.explored.push((now, n));
            self.count_next_map = false;
        }
        while let Ok(Some(o)) = p.odom.receive() {
            self.last_odom_ns = Some(self.last_odom_ns.unwrap_or(0).max(o.header.stamp_ns));
        }
        let mut requests = Vec::new();
        while let Ok(Some(r)) = p.vlm_request.receive() {
            let h = r.header();
            if h.kind == vlm_kind::VERIFY_TARGET {
                requests.push((h.request_id, h.subject_id));
            }
        }
        let mut answers = Vec::new();
        while let Ok(Some(a)) = p.vlm_answer.receive() {
            answers.push(a);
        }
        let mut waypoints = Vec::new();
        while let Ok(Some(w)) = p.waypoint.receive() {
            waypoints.push(w);
        }
        let mut cmds = Vec::new();
        while let Ok(Some(c)) = p.cmd.receive() {
            cmds.push(c);
        }

        for (id, subject) in requests {
            self.first_verify.get_or_insert(now);
            self.verify_subject.insert(id, subject);
        }
        for a in answers {
            if a.kind == vlm_kind::VERIFY_TARGET
                && a.status == answer_status::OK
                && a.choice == 1
                && let Some(s) = self.verify_subject.get(&a.request_id)
            {
                self.verified.insert(*s);
            }
        }
        for w in waypoints {
            self.first_decision.get_or_insert(now);
            if w.kind == waypoint_kind::STOP_AT_TARGET && self.stop_decisions.insert(w.decision_id)
            {
                self.report.stops_at_target += 1;
                if !self.verified.contains(&w.ref_id) {
                    let at_s = self.at_s(now);
                    warn!(object = w.ref_id, "invariant: stop at an unverified target");
                    self.report.violations.push(Violation {
                        kind: "unverified_stop",
                        at_s,
                        detail: format!(
                            "decision {} stops at object {} with no VLM verification",
                            w.decision_id, w.ref_id
                        ),
                    });
                }
            }
        }
        for c in cmds {
            self.on_command(&c, now);
        }
    }

    fn on_command(&mut self, c: &VelocityCommand, now: Instant) {
        self.report.commands += 1;
        let moving =
            c.twist_base.vx_mps.abs() > STILL_V_MPS || c.twist_base.wz_radps.abs() > STILL_W_RADPS;
        if moving != self.moving {
            if moving {
                self.starts.push(now);
            } else {
                self.stops.push(now);
            }
            self.moving = moving;
        }
        if !moving {
            self.in_stale_spell = false;
            return;
        }
        self.report.moving_commands += 1;
        let t = c.header.stamp_ns;
        let age = |last: Option<u64>| last.map(|s| t.saturating_sub(s) as f64 / 1e6);
        let l = self.limits;
        let (Some(map_ms), Some(pose_ms)) = (age(self.last_map_ns), age(self.last_odom_ns)) else {
            // Published before the monitor subscribed: the ages are unknown, not stale.
            self.report.unjudged_commands += 1;
            return;
        };
        let stale = if map_ms > l.max_map_age_ms + l.grace_ms {
            Some(format!("map {map_ms:.0} ms old"))
        } else if pose_ms > l.max_pose_age_ms + l.grace_ms {
            Some(format!("pose {pose_ms:.0} ms old"))
        } else {
            None
        };
        let Some(why) = stale else {
            self.in_stale_spell = false;
            return;
        };
        self.report.stale_moving_commands += 1;
        if !self.in_stale_spell {
            self.in_stale_spell = true;
            let at_s = self.at_s(now);
            warn!(%why, "invariant: moving on stale input");
            self.report.violations.push(Violation {
                kind: "stale_input",
                at_s,
                detail: format!("moving at {:.2} m/s with the {why}", c.twist_base.vx_mps),
            });
        }
    }

    /// The report so far.
    pub fn report(&self) -> InvariantReport {
        self.report.clone()
    }

    /// Explored cells of the last map counted at or before `t`.
    pub fn explored_before(&self, t: Instant) -> Option<u64> {
        self.explored
            .iter()
            .rev()
            .find(|(at, _)| *at <= t)
            .map(|(_, n)| *n)
    }

    /// Explored cells of the first map counted at or after `t`.
    pub fn explored_after(&self, t: Instant) -> Option<u64> {
        self.explored
            .iter()
            .find(|(at, _)| *at >= t)
            .map(|(_, n)| *n)
    }

    /// Whether the robot is moving now.
    pub fn moving(&self) -> bool {
        self.moving
    }
}

/// Cells marked explored in a `map/bev` message (`None` when it has no explored layer).
pub fn explored_cells(h: &GridMap, data: &[u8]) -> Option<u64> {
    let n = h.width as usize * h.height as usize;
    let layer = (0..h.layer_count as usize).find(|&l| h.layer_kinds[l] == layer_kind::EXPLORED)?;
    let cells = data.get(layer * n..(layer + 1) * n)?;
    Some(cells.iter().filter(|&&c| c != 0).count() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{MsgHeader, Twist2};

    fn cmd(stamp_ms: u64, v: f64) -> VelocityCommand {
        VelocityCommand {
            header: MsgHeader {
                stamp_ns: stamp_ms * 1_000_000,
                ..MsgHeader::default()
            },
            twist_base: Twist2 {
                vx_mps: v,
                ..Twist2::default()
            },
        }
    }

    #[test]
    fn moving_on_a_stale_map_is_one_violation_per_spell_and_standing_still_is_none() {
        let t0 = Instant::now();
        let mut m = Monitor::new(t0, Limits::default());
        m.last_map_ns = Some(1_000 * 1_000_000);
        m.last_odom_ns = Some(1_000 * 1_000_000);
        m.on_command(&cmd(1_100, 0.3), t0);
        assert!(m.report.violations.is_empty());
        // Still within the limit plus the grace to stop.
        m.last_odom_ns = Some(1_600 * 1_000_000);
        m.on_command(&cmd(1_650, 0.3), t0);
        m.last_odom_ns = Some(3_000 * 1_000_000);
        assert!(m.report.violations.is_empty());
        // Map 750 ms old: a breach; two more commands are the same spell.
        for t in [1_750, 1_800, 1_850] {
            m.on_command(&cmd(t, 0.3), t0);
        }
        assert_eq!(m.report.violations.len(), 1);
        assert_eq!(m.report.stale_moving_commands, 3);
        // Zero velocity on a stale map is what the planner must do.
        m.on_command(&cmd(1_900, 0.0), t0);
        m.on_command(&cmd(2_400, 0.0), t0);
        assert_eq!(m.report.violations.len(), 1);
        // A new spell after standing still.
        m.on_command(&cmd(2_500, 0.2), t0);
        assert_eq!(m.report.violations.len(), 2);
        assert_eq!(m.report.violations[0].kind, "stale_input");
        assert_eq!((m.starts.len(), m.stops.len()), (2, 1));
    }

    #[test]
    fn explored_cells_are_counted_on_the_explored_layer_only() {
        let mut h = GridMap {
            width: 4,
            height: 2,
            layer_count: 2,
            ..GridMap::default()
        };
        h.layer_kinds[0] = layer_kind::OCCUPANCY;
        h.layer_kinds[1] = layer_kind::EXPLORED;
        let mut data = vec![9u8; 8];
        data.extend([0, 1, 1, 0, 0, 0, 255, 0]);
        assert_eq!(explored_cells(&h, &data), Some(3));
        h.layer_kinds[1] = layer_kind::LABELS;
        assert_eq!(explored_cells(&h, &data), None);
        // A short payload is not read past its end.
        h.layer_kinds[1] = layer_kind::EXPLORED;
        assert_eq!(explored_cells(&h, &data[..10]), None);
    }
}
