//! The mapper: checks each input, keeps the window around the robot, integrates depth and scans
//! into the [`GlobalMap`], and remembers the robot pose and trajectory for frontiers and the crop.

use ipc_types::{DepthImage, LaserScan, Odometry};

use crate::counters::{Counters, FrameError};
use crate::depth::{self, DepthScratch, DepthStats, Intrinsics};
use crate::map::GlobalMap;
use crate::params::MapParams;
use crate::pose::{JumpGate, Rigid};
use crate::scan::{self, ScanGeometry, ScanScratch, ScanStats};

/// Largest image edge accepted; anything bigger is a corrupt header.
const MAX_IMAGE_EDGE: u32 = 8192;
/// Trajectory points closer than this to the previous one are not stored.
const TRAJECTORY_STEP_M: f64 = 0.05;
/// The window recentres when the robot comes this close to its edge: the crop half-width
/// (22.4 m / 2) plus the depth range, so neither the crop nor a frame ever falls off.
pub const RECENTRE_MARGIN_M: f64 = 11.2 + 5.0;

/// The planar robot pose.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct RobotPose {
    pub x_m: f64,
    pub y_m: f64,
    /// Floor height under the robot (h₀ of §C.2).
    pub z_m: f64,
    pub yaw_rad: f64,
}

/// The mapping state.
#[derive(Debug, Clone)]
pub struct Mapper {
    pub map: GlobalMap,
    pub counters: Counters,
    robot: Option<RobotPose>,
    trajectory: Vec<[f64; 2]>,
    depth_gate: JumpGate,
    scan_gate: JumpGate,
    odom_gate: JumpGate,
    depth_scratch: DepthScratch,
    scan_scratch: ScanScratch,
    /// Sequence number of the last integrated depth frame (frontier birth views).
    pub last_frame_seq: u64,
    /// Horizontal field of view of the last depth frame (crop FOV cone).
    pub last_hfov_rad: Option<f64>,
}

impl Mapper {
    /// An empty map.
    pub fn new(params: MapParams) -> Self {
        Self {
            map: GlobalMap::new(params),
            counters: Counters::default(),
            robot: None,
            trajectory: Vec::new(),
            depth_gate: JumpGate::new(),
            scan_gate: JumpGate::new(),
            odom_gate: JumpGate::new(),
            depth_scratch: DepthScratch::default(),
            scan_scratch: ScanScratch::default(),
            last_frame_seq: 0,
            last_hfov_rad: None,
        }
    }

    /// The latest robot pose.
    pub fn robot(&self) -> Option<RobotPose> {
        self.robot
    }

    /// Past robot positions, oldest first.
    pub fn trajectory(&self) -> &[[f64; 2]] {
        &self.trajectory
    }

    /// Floor height h₀: the robot's, else 0.
    pub fn floor_z_m(&self) -> f64 {
        self.robot.map_or(0.0, |r| r.z_m)
    }

    fn params(&self) -> MapParams {
        *self.map.params()
    }

    /// Updates the robot pose from odometry; a jumping or invalid pose is counted and dropped.
    pub fn on_odometry(&mut self, o: &Odometry) -> Result<(), FrameError> {
        let r = Rigid::from_pose3(&o.pose_world_base).ok_or(FrameError::BadPose);
        let r = r.and_then(|r| {
            let p = self.params();
            if self
                .odom_gate
                .admit(r.t, o.header.stamp_ns, p.max_speed_mps, p.jump_slack_m)
            {
                Ok(r)
            } else {
                Err(FrameError::PoseJump)
            }
        });
        let r = r.inspect_err(|e| self.counters.count(*e))?;
        self.set_robot(RobotPose {
            x_m: r.t[0],
            y_m: r.t[1],
            z_m: r.t[2],
            yaw_rad: r.heading_of_axis(0),
        });
        Ok(())
    }

    /// Sets the robot pose directly (tests, replays without odometry).
    pub fn set_robot(&mut self, pose: RobotPose) {
        if self
            .map
            .ensure_contains(pose.x_m, pose.y_m, RECENTRE_MARGIN_M)
        {
            self.counters.recentres += 1;
        }
        let far = self
            .trajectory
            .last()
            .is_none_or(|l| (l[0] - pose.x_m).hypot(l[1] - pose.y_m) >= TRAJECTORY_STEP_M);
        if far {
            self.trajectory.push([pose.x_m, pose.y_m]);
        }
        self.robot = Some(pose);
    }

    /// Integrates a posed depth frame; bad frames are counted and dropped whole, bad pixels are
    /// counted and skipped.
    pub fn on_depth(&mut self, img: &DepthImage, depth: &[f32]) -> Result<DepthStats, FrameError> {
        self.depth_checked(img, depth)
            .inspect_err(|e| self.counters.count(*e))
    }

    fn depth_checked(&mut self, img: &DepthImage, depth: &[f32]) -> Result<DepthStats, FrameError> {
        let c = &img.camera;
        let expected = c.width as usize * c.height as usize;
        if depth.len() != expected {
            return Err(FrameError::SizeMismatch {
                expected,
                got: depth.len(),
            });
        }
        let good = |v: f64| v.is_finite() && v > 0.0;
        let edges_ok =
            (1..=MAX_IMAGE_EDGE).contains(&c.width) && (1..=MAX_IMAGE_EDGE).contains(&c.height);
        if !edges_ok
            || !good(c.fx_px)
            || !good(c.fy_px)
            || !c.cx_px.is_finite()
            || !c.cy_px.is_finite()
        {
            return Err(FrameError::BadGeometry);
        }
        let pose = Rigid::from_pose3(&img.pose_world_camera).ok_or(FrameError::BadPose)?;
        let p = self.params();
        if !self
            .depth_gate
            .admit(pose.t, img.header.stamp_ns, p.max_speed_mps, p.jump_slack_m)
        {
            return Err(FrameError::PoseJump);
        }
        if self.robot.is_none() {
            // No odometry yet: the robot stands under the camera.
            self.set_robot(RobotPose {
                x_m: pose.t[0],
                y_m: pose.t[1],
                z_m: 0.0,
                yaw_rad: pose.heading_of_axis(2),
            });
        } else if self
            .map
            .ensure_contains(pose.t[0], pose.t[1], RECENTRE_MARGIN_M)
        {
            self.counters.recentres += 1;
        }
        let k = Intrinsics {
            width: c.width as usize,
            height: c.height as usize,
            fx: c.fx_px,
            fy: c.fy_px,
            cx: c.cx_px,
            cy: c.cy_px,
        };
        let floor = self.floor_z_m();
        let stats = depth::integrate(
            &mut self.map,
            &k,
            &pose,
            depth,
            floor,
            &mut self.depth_scratch,
            &mut self.counters,
        );
        self.counters.depth_frames += 1;
        self.last_frame_seq = img.header.seq;
        self.last_hfov_rad = Some(2.0 * ((k.width as f64 / 2.0) / k.fx).atan());
        Ok(stats)
    }

    /// Integrates a posed scan; bad scans are counted and dropped, bad ranges skipped.
    pub fn on_scan(&mut self, s: &LaserScan, ranges: &[f32]) -> Result<ScanStats, FrameError> {
        self.scan_checked(s, ranges)
            .inspect_err(|e| self.counters.count(*e))
    }

    fn scan_checked(&mut self, s: &LaserScan, ranges: &[f32]) -> Result<ScanStats, FrameError> {
        if ranges.len() != s.count as usize {
            return Err(FrameError::SizeMismatch {
                expected: s.count as usize,
                got: ranges.len(),
            });
        }
        let geometry_ok = s.angle_min_rad.is_finite()
            && s.angle_increment_rad.is_finite()
            && s.angle_increment_rad != 0.0
            && s.range_min_m.is_finite()
            && s.range_max_m.is_finite()
            && s.range_max_m > s.range_min_m.max(0.0);
        if !geometry_ok {
            return Err(FrameError::BadGeometry);
        }
        let pose = Rigid::from_pose3(&s.pose_world_sensor).ok_or(FrameError::BadPose)?;
        let p = self.params();
        if !self
            .scan_gate
            .admit(pose.t, s.header.stamp_ns, p.max_speed_mps, p.jump_slack_m)
        {
            return Err(FrameError::PoseJump);
        }
        let robot = match self.robot {
            Some(r) => r,
            None => {
                let r = RobotPose {
                    x_m: pose.t[0],
                    y_m: pose.t[1],
                    z_m: 0.0,
                    yaw_rad: pose.heading_of_axis(0),
                };
                self.set_robot(r);
                r
            }
        };
        if self
            .map
            .ensure_contains(pose.t[0], pose.t[1], RECENTRE_MARGIN_M)
        {
            self.counters.recentres += 1;
        }
        let g = ScanGeometry {
            angle_min_rad: s.angle_min_rad,
            angle_increment_rad: s.angle_increment_rad,
            range_min_m: s.range_min_m.max(0.0),
            range_max_m: s.range_max_m,
        };
        let stats = scan::integrate(
            &mut self.map,
            &g,
            &pose,
            ranges,
            robot.z_m,
            robot.yaw_rad,
            &mut self.scan_scratch,
            &mut self.counters,
        );
        self.counters.scan_frames += 1;
        Ok(stats)
    }
}
