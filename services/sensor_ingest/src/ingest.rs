//! The ingest pipeline of every stream: validate, pose, write the output payload. Pure: it takes
//! the run clock's `now_ns` and plain slices, and never touches shared memory.
//!
//! Camera and LiDAR frames go through two steps so that a frame is rejected before a shared-memory
//! sample is loaned for it: `admit_*` checks the header (size, stamp, pose) and returns the output
//! header with the pose filled in; `fill_*` writes the payload into the loaned sample and checks
//! its contents. The stream's last stamp is recorded only when the frame is accepted, so a bad
//! frame never causes the next good one to be dropped.
//!
//! Frames that cannot be posed yet (stamped after the newest odometry by more than
//! `pose_tolerance_ms`) are dropped with [`DropReason::NoPose`] rather than held: holding means
//! copying ~2 MB per camera frame, while odometry at ≥ 10 Hz keeps every frame within tolerance.
//!
//! Output `header.seq` keeps the raw frame counter so that depth, RGB, instance masks and
//! detections (`image_seq`) stay joinable; a gap in it is a frame this service dropped.

use core::mem::MaybeUninit;
use std::time::{Duration, Instant};

use ipc_types::{
    CameraIntrinsics, DepthImage, Detection, Detections, InstanceMask, LaserScan, Name, Odometry,
    RgbImage,
};
use nalgebra::Isometry3;
use seeker_runtime::robot::{CameraMount, Embodiment, LidarMount};
use tracing::{info, warn};

use crate::config::Config;
use crate::frames::{from_pose3, pose_base_camera, pose_base_lidar, to_pose3};
use crate::pose_history::PoseHistory;
use crate::validate::{
    DropCounters, DropReason, check_image_size, check_invalid_share, check_odom_step,
    check_rgb_stride, check_stamp, filter_detections, keep_camera_sector, sanitize_into,
};

/// The streams ingest handles, each with its own stamp order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Depth,
    Rgb,
    Instances,
    Detections,
    Scan,
    Odom,
}

impl Stream {
    /// Every stream, in counter order.
    pub const ALL: [Stream; 6] = [
        Stream::Depth,
        Stream::Rgb,
        Stream::Instances,
        Stream::Detections,
        Stream::Scan,
        Stream::Odom,
    ];

    /// Name in logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Stream::Depth => "depth",
            Stream::Rgb => "rgb",
            Stream::Instances => "instances",
            Stream::Detections => "detections",
            Stream::Scan => "scan",
            Stream::Odom => "odom",
        }
    }
}

/// Warns at most `per_second` times per reason per second; the rest are only counted.
#[derive(Debug)]
struct WarnLimiter {
    per_second: u32,
    windows: [(Option<Instant>, u32); DropReason::ALL.len()],
}

impl WarnLimiter {
    fn allow(&mut self, reason: DropReason) -> bool {
        let i = DropReason::ALL
            .iter()
            .position(|r| *r == reason)
            .unwrap_or(0);
        let (start, n) = &mut self.windows[i];
        let now = Instant::now();
        if start.is_none_or(|s| now.duration_since(s) >= Duration::from_secs(1)) {
            *start = Some(now);
            *n = 0;
        }
        *n += 1;
        *n <= self.per_second
    }
}

/// Per-service ingest state: the robot's geometry, the pose history, per-stream stamps and the
/// drop counters.
#[derive(Debug)]
pub struct Ingest {
    cfg: Config,
    camera: CameraMount,
    lidar: LidarMount,
    pose_base_camera: Isometry3<f64>,
    pose_base_lidar: Isometry3<f64>,
    /// Scans must have the robot's beam count; off for logs that bring their own geometry.
    check_scan_beams: bool,
    history: PoseHistory,
    last_odom: Option<(u64, [f64; 3])>,
    consecutive_jumps: u32,
    last_stamp_ns: [Option<u64>; Stream::ALL.len()],
    accepted: [u64; Stream::ALL.len()],
    counters: DropCounters,
    invalid_samples: u64,
    warnings: WarnLimiter,
    kept_detections: Vec<Detection>,
}

impl Ingest {
    /// Ingest for `robot`'s camera and LiDAR.
    pub fn new(cfg: Config, robot: &Embodiment) -> Self {
        let per_second = cfg.warnings_per_second;
        Self {
            history: PoseHistory::new(cfg.pose_history_len),
            cfg,
            camera: robot.camera.clone(),
            lidar: robot.lidar.clone(),
            pose_base_camera: pose_base_camera(&robot.camera),
            pose_base_lidar: pose_base_lidar(&robot.lidar),
            check_scan_beams: true,
            last_odom: None,
            consecutive_jumps: 0,
            last_stamp_ns: [None; Stream::ALL.len()],
            accepted: [0; Stream::ALL.len()],
            counters: DropCounters::default(),
            invalid_samples: 0,
            warnings: WarnLimiter {
                per_second,
                windows: [(None, 0); DropReason::ALL.len()],
            },
            kept_detections: Vec::new(),
        }
    }

    /// Uses a log's own LiDAR geometry: the laser `offset_m` ahead of the base, any beam count.
    pub fn with_log_lidar(mut self, offset_m: f64) -> Self {
        self.pose_base_lidar = Isometry3::translation(offset_m, 0.0, 0.0);
        self.check_scan_beams = false;
        self
    }

    /// Drops so far, per reason.
    pub fn counters(&self) -> &DropCounters {
        &self.counters
    }

    /// Frames accepted on `stream`.
    pub fn accepted(&self, stream: Stream) -> u64 {
        self.accepted[stream as usize]
    }

    /// Invalid samples (NaN, infinite, negative) marked in accepted and dropped frames.
    pub fn invalid_samples(&self) -> u64 {
        self.invalid_samples
    }

    /// The pose history (for inspection).
    pub fn history(&self) -> &PoseHistory {
        &self.history
    }

    /// Logs the totals (INFO): at the end of a run and periodically.
    pub fn log_summary(&self) {
        let drops: Vec<String> = self
            .counters
            .nonzero()
            .map(|(r, n)| format!("{}={n}", r.as_str()))
            .collect();
        info!(
            depth = self.accepted(Stream::Depth),
            rgb = self.accepted(Stream::Rgb),
            instances = self.accepted(Stream::Instances),
            detections = self.accepted(Stream::Detections),
            scan = self.accepted(Stream::Scan),
            odom = self.accepted(Stream::Odom),
            invalid_samples = self.invalid_samples,
            drops = %drops.join(" "),
            "ingest totals (accepted frames, drops by reason)"
        );
    }

    fn reject(&mut self, stream: Stream, stamp_ns: u64, reason: DropReason) -> DropReason {
        self.counters.note(reason);
        if self.warnings.allow(reason) {
            warn!(
                stream = stream.as_str(),
                stamp_ns,
                reason = reason.as_str(),
                dropped = self.counters.get(reason),
                "dropped: {reason}"
            );
        }
        reason
    }

    fn accept(&mut self, stream: Stream, stamp_ns: u64) {
        self.last_stamp_ns[stream as usize] = Some(stamp_ns);
        self.accepted[stream as usize] += 1;
    }

    fn check_stamp(
        &mut self,
        stream: Stream,
        stamp_ns: u64,
        now_ns: u64,
    ) -> Result<(), DropReason> {
        check_stamp(
            self.last_stamp_ns[stream as usize],
            stamp_ns,
            now_ns,
            self.cfg.future_tolerance_ns(),
        )
        .map_err(|r| self.reject(stream, stamp_ns, r))
    }

    fn pose_at(
        &mut self,
        stream: Stream,
        stamp_ns: u64,
        extrinsic: Isometry3<f64>,
    ) -> Result<ipc_types::Pose3, DropReason> {
        match self.history.at(stamp_ns, self.cfg.pose_tolerance_ns()) {
            Ok(base) => Ok(to_pose3(&(base * extrinsic))),
            Err(e) => Err(self.reject(stream, stamp_ns, e.into())),
        }
    }

    /// Validates raw odometry (stamp order, a valid transform, no jump) and adds it to the pose
    /// history; returns the message to publish on `sensor/odom`.
    pub fn odom(&mut self, now_ns: u64, raw: &Odometry) -> Result<Odometry, DropReason> {
        let stamp_ns = raw.header.stamp_ns;
        self.check_stamp(Stream::Odom, stamp_ns, now_ns)?;
        let Some(pose) = from_pose3(&raw.pose_world_base) else {
            return Err(self.reject(Stream::Odom, stamp_ns, DropReason::BadPose));
        };
        let position = [pose.translation.x, pose.translation.y, pose.translation.z];
        if let Some(prev) = self.last_odom {
            let step = check_odom_step(
                prev,
                (stamp_ns, position),
                self.cfg.odom_max_speed_mps,
                self.cfg.odom_jump_slack_m,
            );
            if let Err(r) = step {
                self.consecutive_jumps += 1;
                let reset = self.cfg.odom_jump_reset_after;
                if reset == 0 || self.consecutive_jumps < reset {
                    return Err(self.reject(Stream::Odom, stamp_ns, r));
                }
                // Every pose since the jump agrees with the new one: a relocalisation, not noise.
                warn!(
                    jumps = self.consecutive_jumps,
                    "odometry jumped and stayed there; restarting the pose history"
                );
                self.history.clear();
            }
        }
        self.consecutive_jumps = 0;
        self.last_odom = Some((stamp_ns, position));
        self.history.push(stamp_ns, pose);
        self.accept(Stream::Odom, stamp_ns);
        let mut out = *raw;
        out.header.frame_id = Name::new("world");
        Ok(out)
    }

    /// Checks a depth header; returns the output header, posed at the frame's stamp.
    pub fn admit_depth(&mut self, now_ns: u64, raw: &DepthImage) -> Result<DepthImage, DropReason> {
        let stamp_ns = raw.header.stamp_ns;
        self.check_camera(Stream::Depth, &raw.camera, stamp_ns)?;
        self.check_stamp(Stream::Depth, stamp_ns, now_ns)?;
        let mut out = *raw;
        out.pose_world_camera = self.pose_at(Stream::Depth, stamp_ns, self.pose_base_camera)?;
        out.header.frame_id = Name::new("camera");
        Ok(out)
    }

    /// Writes the depths of an admitted frame into `dst`, invalid ones as NaN; drops the frame
    /// when too many are invalid.
    pub fn fill_depth(
        &mut self,
        out: &DepthImage,
        src: &[f32],
        dst: &mut [MaybeUninit<f32>],
    ) -> Result<(), DropReason> {
        self.fill_ranges(Stream::Depth, out.header.stamp_ns, src, dst)?;
        self.accept(Stream::Depth, out.header.stamp_ns);
        Ok(())
    }

    /// Checks an RGB header; returns the output header, posed at the frame's stamp.
    pub fn admit_rgb(&mut self, now_ns: u64, raw: &RgbImage) -> Result<RgbImage, DropReason> {
        let stamp_ns = raw.header.stamp_ns;
        self.check_camera(Stream::Rgb, &raw.camera, stamp_ns)?;
        check_rgb_stride(raw.stride_bytes, raw.camera.width)
            .map_err(|r| self.reject(Stream::Rgb, stamp_ns, r))?;
        self.check_stamp(Stream::Rgb, stamp_ns, now_ns)?;
        let mut out = *raw;
        out.pose_world_camera = self.pose_at(Stream::Rgb, stamp_ns, self.pose_base_camera)?;
        out.header.frame_id = Name::new("camera");
        Ok(out)
    }

    /// Copies the pixels of an admitted RGB frame into `dst`; a `src` of another length than
    /// `dst` is dropped as [`DropReason::WrongSize`].
    pub fn fill_rgb(
        &mut self,
        out: &RgbImage,
        src: &[u8],
        dst: &mut [MaybeUninit<u8>],
    ) -> Result<(), DropReason> {
        self.copy_payload(Stream::Rgb, out.header.stamp_ns, src, dst)
    }

    /// Checks an instance-mask header (size of the camera, stamp order).
    pub fn admit_instances(
        &mut self,
        now_ns: u64,
        raw: &InstanceMask,
    ) -> Result<InstanceMask, DropReason> {
        let stamp_ns = raw.header.stamp_ns;
        if raw.width != self.camera.width || raw.height != self.camera.height {
            return Err(self.reject(Stream::Instances, stamp_ns, DropReason::WrongSize));
        }
        self.check_stamp(Stream::Instances, stamp_ns, now_ns)?;
        let mut out = *raw;
        out.header.frame_id = Name::new("camera");
        Ok(out)
    }

    /// Copies the ids of an admitted instance mask into `dst`; a `src` of another length than
    /// `dst` is dropped as [`DropReason::WrongSize`].
    pub fn fill_instances(
        &mut self,
        out: &InstanceMask,
        src: &[u16],
        dst: &mut [MaybeUninit<u16>],
    ) -> Result<(), DropReason> {
        self.copy_payload(Stream::Instances, out.header.stamp_ns, src, dst)
    }

    /// Copies a payload of the same length as `dst` (the loaned sample) and accepts the frame. A
    /// shorter `src` would leave part of the sample uninitialised, a longer one would be cut.
    fn copy_payload<T: Copy>(
        &mut self,
        stream: Stream,
        stamp_ns: u64,
        src: &[T],
        dst: &mut [MaybeUninit<T>],
    ) -> Result<(), DropReason> {
        if src.len() != dst.len() {
            return Err(self.reject(stream, stamp_ns, DropReason::WrongSize));
        }
        for (d, s) in dst.iter_mut().zip(src) {
            d.write(*s);
        }
        self.accept(stream, stamp_ns);
        Ok(())
    }

    /// Checks a detection list: stamp order for the list, then each detection on its own (boxes
    /// inside the camera image, confidence in [0, 1]); returns the header and the kept detections.
    pub fn detections(
        &mut self,
        now_ns: u64,
        raw: &Detections,
        src: &[Detection],
    ) -> Result<(Detections, &[Detection]), DropReason> {
        let stamp_ns = raw.header.stamp_ns;
        self.check_stamp(Stream::Detections, stamp_ns, now_ns)?;
        let mut kept = std::mem::take(&mut self.kept_detections);
        let (w, h) = (self.camera.width, self.camera.height);
        let mut dropped = Vec::new();
        filter_detections(src, w, h, &mut kept, |r| dropped.push(r));
        for r in dropped {
            self.reject(Stream::Detections, stamp_ns, r);
        }
        self.kept_detections = kept;
        self.accept(Stream::Detections, stamp_ns);
        let mut out = *raw;
        out.count = self.kept_detections.len() as u32;
        out.header.frame_id = Name::new("camera");
        Ok((out, &self.kept_detections))
    }

    /// Checks a scan header (beam count of the robot's LiDAR, stamp order); returns the output
    /// header, posed at the scan's stamp.
    pub fn admit_scan(&mut self, now_ns: u64, raw: &LaserScan) -> Result<LaserScan, DropReason> {
        let stamp_ns = raw.header.stamp_ns;
        let beams_ok = !self.check_scan_beams || raw.count == self.lidar.beams;
        if !beams_ok || raw.count == 0 || !raw.angle_increment_rad.is_finite() {
            return Err(self.reject(Stream::Scan, stamp_ns, DropReason::WrongSize));
        }
        self.check_stamp(Stream::Scan, stamp_ns, now_ns)?;
        let mut out = *raw;
        out.pose_world_sensor = self.pose_at(Stream::Scan, stamp_ns, self.pose_base_lidar)?;
        out.header.frame_id = Name::new("lidar");
        Ok(out)
    }

    /// Writes the ranges of an admitted scan into `dst` (invalid ones NaN; with
    /// `scan_camera_sector_only` also every beam outside the camera's field of view).
    pub fn fill_scan(
        &mut self,
        out: &LaserScan,
        src: &[f32],
        dst: &mut [MaybeUninit<f32>],
    ) -> Result<(), DropReason> {
        self.fill_ranges(Stream::Scan, out.header.stamp_ns, src, dst)?;
        if self.cfg.scan_camera_sector_only {
            let half_fov_rad = (self.camera.hfov_deg.to_radians() / 2.0) as f32;
            keep_camera_sector(
                dst,
                out.angle_min_rad,
                out.angle_increment_rad,
                half_fov_rad,
            );
        }
        self.accept(Stream::Scan, out.header.stamp_ns);
        Ok(())
    }

    fn check_camera(
        &mut self,
        stream: Stream,
        cam: &CameraIntrinsics,
        stamp_ns: u64,
    ) -> Result<(), DropReason> {
        check_image_size(cam, self.camera.width, self.camera.height)
            .map_err(|r| self.reject(stream, stamp_ns, r))
    }

    fn fill_ranges(
        &mut self,
        stream: Stream,
        stamp_ns: u64,
        src: &[f32],
        dst: &mut [MaybeUninit<f32>],
    ) -> Result<(), DropReason> {
        if src.len() != dst.len() {
            return Err(self.reject(stream, stamp_ns, DropReason::WrongSize));
        }
        let invalid = sanitize_into(src, dst);
        self.invalid_samples += invalid as u64;
        check_invalid_share(invalid, src.len(), self.cfg.max_invalid_fraction)
            .map_err(|r| self.reject(stream, stamp_ns, r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{planar, yaw_rad};
    use ipc_types::MsgHeader;

    const MS: u64 = 1_000_000;
    /// Run clock for odometry in these tests: after every stamp used.
    const NOW: u64 = 10_000 * MS;

    fn robot() -> Embodiment {
        seeker_runtime::robot::resolve("wheeled").unwrap()
    }

    fn ingest() -> Ingest {
        Ingest::new(Config::default(), &robot())
    }

    fn header(seq: u64, stamp_ns: u64) -> MsgHeader {
        MsgHeader {
            seq,
            stamp_ns,
            ..MsgHeader::default()
        }
    }

    fn odom(stamp_ns: u64, x: f64, yaw: f64) -> Odometry {
        Odometry {
            header: header(0, stamp_ns),
            pose_world_base: to_pose3(&planar(x, 0.0, yaw)),
            ..Odometry::default()
        }
    }

    fn depth(seq: u64, stamp_ns: u64) -> DepthImage {
        DepthImage {
            header: header(seq, stamp_ns),
            camera: CameraIntrinsics {
                width: 640,
                height: 480,
                ..CameraIntrinsics::default()
            },
            ..DepthImage::default()
        }
    }

    fn run_depth(
        ing: &mut Ingest,
        now: u64,
        h: &DepthImage,
        src: &[f32],
    ) -> Result<DepthImage, DropReason> {
        let out = ing.admit_depth(now, h)?;
        let mut dst = vec![MaybeUninit::uninit(); src.len()];
        ing.fill_depth(&out, src, &mut dst)?;
        Ok(out)
    }

    #[test]
    fn a_depth_frame_is_posed_by_interpolated_odometry_composed_with_the_camera_mount() {
        let mut ing = ingest();
        ing.odom(NOW, &odom(100 * MS, 0.0, 0.0)).unwrap();
        ing.odom(NOW, &odom(200 * MS, 0.2, 0.0)).unwrap();
        let good = vec![2.0f32; 640 * 480];
        let out = run_depth(&mut ing, 200 * MS, &depth(7, 150 * MS), &good).unwrap();
        let p = from_pose3(&out.pose_world_camera).unwrap();
        let cam = robot().camera;
        assert!((p.translation.x - (0.1 + cam.x_m)).abs() < 1e-9);
        assert!((p.translation.z - cam.z_m).abs() < 1e-9);
        // The optical axis (z) points along the base's forward (+x world).
        let axis = p.rotation * nalgebra::Vector3::z();
        assert!((axis.x - 1.0).abs() < 1e-9, "{axis}");
        assert_eq!(out.header.seq, 7, "the raw frame counter is kept");
    }

    #[test]
    fn bad_depth_frames_are_dropped_per_reason_and_the_next_good_frame_passes() {
        let mut ing = ingest();
        ing.odom(NOW, &odom(0, 0.0, 0.0)).unwrap();
        ing.odom(NOW, &odom(1000 * MS, 0.5, 0.0)).unwrap();
        let now = 1000 * MS;
        let good = vec![2.0f32; 640 * 480];
        let nan = vec![f32::NAN; 640 * 480];
        assert!(run_depth(&mut ing, now, &depth(0, 100 * MS), &good).is_ok());
        assert_eq!(
            run_depth(&mut ing, now, &depth(1, 200 * MS), &nan),
            Err(DropReason::TooManyInvalid)
        );
        assert_eq!(
            run_depth(&mut ing, now, &depth(2, 50 * MS), &good),
            Err(DropReason::NonMonotonic)
        );
        assert_eq!(
            run_depth(&mut ing, now, &depth(3, 2000 * MS), &good),
            Err(DropReason::FutureStamp)
        );
        let mut small = depth(4, 300 * MS);
        small.camera.width = 320;
        assert_eq!(
            run_depth(&mut ing, now, &small, &good[..320 * 480]),
            Err(DropReason::WrongSize)
        );
        // The NaN frame's stamp (200 ms) was not recorded: a frame at 250 ms passes.
        assert!(run_depth(&mut ing, now, &depth(5, 250 * MS), &good).is_ok());
        let c = ing.counters();
        assert_eq!(c.get(DropReason::TooManyInvalid), 1);
        assert_eq!(c.get(DropReason::NonMonotonic), 1);
        assert_eq!(c.get(DropReason::FutureStamp), 1);
        assert_eq!(c.get(DropReason::WrongSize), 1);
        assert_eq!(ing.accepted(Stream::Depth), 2);
        assert_eq!(ing.invalid_samples(), 640 * 480);
    }

    #[test]
    fn a_frame_without_odometry_covering_its_stamp_is_dropped_as_no_pose() {
        let mut ing = ingest();
        let good = vec![2.0f32; 640 * 480];
        assert_eq!(
            run_depth(&mut ing, 10 * MS, &depth(0, 10 * MS), &good),
            Err(DropReason::NoPose)
        );
        ing.odom(NOW, &odom(20 * MS, 0.0, 0.0)).unwrap();
        // Within the 100 ms tolerance after the newest pose: held at that pose.
        assert!(run_depth(&mut ing, 200 * MS, &depth(1, 110 * MS), &good).is_ok());
        assert_eq!(
            run_depth(&mut ing, 200 * MS, &depth(2, 121 * MS), &good),
            Err(DropReason::NoPose)
        );
        assert_eq!(ing.counters().get(DropReason::NoPose), 2);
    }

    #[test]
    fn an_odometry_jump_is_dropped_the_next_plausible_pose_passes_and_a_lasting_jump_is_believed() {
        let mut ing = Ingest::new(
            Config {
                odom_jump_reset_after: 3,
                ..Config::default()
            },
            &robot(),
        );
        ing.odom(NOW, &odom(0, 0.0, 0.0)).unwrap();
        assert_eq!(
            ing.odom(NOW, &odom(100 * MS, 5.0, 0.0)),
            Err(DropReason::PoseJump)
        );
        assert!(ing.odom(NOW, &odom(200 * MS, 0.05, 0.0)).is_ok());
        assert_eq!(
            ing.odom(NOW, &odom(300 * MS, 9.0, 0.0)),
            Err(DropReason::PoseJump)
        );
        assert_eq!(
            ing.odom(NOW, &odom(400 * MS, 9.0, 0.0)),
            Err(DropReason::PoseJump)
        );
        // The third consecutive jump: believed, and the history restarts there.
        assert!(ing.odom(NOW, &odom(500 * MS, 9.0, 0.0)).is_ok());
        assert_eq!(ing.history().len(), 1);
        let mut bad = odom(600 * MS, 9.0, 0.0);
        bad.pose_world_base.qw = f64::NAN;
        assert_eq!(ing.odom(NOW, &bad), Err(DropReason::BadPose));
        assert_eq!(ing.counters().get(DropReason::PoseJump), 3);
    }

    #[test]
    fn detections_are_filtered_one_by_one_and_the_list_still_passes() {
        let mut ing = ingest();
        let good = Detection {
            confidence: 0.8,
            x0_px: 1,
            y0_px: 1,
            x1_px: 10,
            y1_px: 10,
            ..Detection::default()
        };
        let outside = Detection { x1_px: 700, ..good };
        let raw = Detections {
            header: header(3, 5 * MS),
            image_seq: 3,
            count: 2,
            _reserved: 0,
        };
        let (out, kept) = ing.detections(10 * MS, &raw, &[good, outside]).unwrap();
        assert_eq!((out.count, out.image_seq), (1, 3));
        assert_eq!(kept, &[good]);
        assert_eq!(ing.counters().get(DropReason::BoxOutsideImage), 1);
    }

    #[test]
    fn scans_are_posed_at_the_lidar_mount_sanitised_and_optionally_cut_to_the_camera_sector() {
        let mut ing = Ingest::new(
            Config {
                scan_camera_sector_only: true,
                ..Config::default()
            },
            &robot(),
        );
        ing.odom(NOW, &odom(0, 1.0, core::f64::consts::PI)).unwrap();
        let n = robot().lidar.beams;
        let raw = LaserScan {
            header: header(0, 10 * MS),
            angle_min_rad: -core::f32::consts::PI,
            angle_increment_rad: core::f32::consts::TAU / n as f32,
            range_min_m: 0.1,
            range_max_m: 12.0,
            count: n,
            ..LaserScan::default()
        };
        let mut src = vec![3.0f32; n as usize];
        src[180] = -1.0;
        let out = ing.admit_scan(10 * MS, &raw).unwrap();
        let mut dst = vec![MaybeUninit::uninit(); src.len()];
        ing.fill_scan(&out, &src, &mut dst).unwrap();
        // SAFETY: fill_scan initialised every element.
        let r: Vec<f32> = dst.iter().map(|v| unsafe { v.assume_init() }).collect();
        assert!(r[180].is_nan(), "the negative forward beam is invalid");
        assert_eq!(r[181], 3.0, "a forward beam is kept");
        assert!(
            r[0].is_nan(),
            "the backward beam is outside the camera's view"
        );
        let kept = r.iter().filter(|v| !v.is_nan()).count();
        assert!((76..=80).contains(&kept), "{kept} beams in 79°");
        let p = from_pose3(&out.pose_world_sensor).unwrap();
        assert!((p.translation.z - robot().lidar.z_m).abs() < 1e-9);
        assert!((yaw_rad(&p).abs() - core::f64::consts::PI).abs() < 1e-9);
        let wrong = LaserScan { count: 10, ..raw };
        assert_eq!(ing.admit_scan(10 * MS, &wrong), Err(DropReason::WrongSize));
    }
}
