//! Recordings made elsewhere: channels in Foxglove's protobuf schemas (and ROS 1 `/tf`) decoded
//! into seeker's raw sensor messages, so `seeker replay` can feed sensor_ingest from them given a
//! topic mapping (`--map /camera/depth=raw/depth`).
//!
//! What each target topic takes:
//! - `raw/depth`: `foxglove.RawImage` as `32FC1` (metres) or `16UC1`/`mono16` (`depth_unit_m`
//!   per count, 0 = no return), and `foxglove.CameraCalibration` for its intrinsics;
//! - `raw/rgb`: `foxglove.RawImage` as `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8` (repacked to
//!   `rgb8`), `foxglove.CompressedImage` as `jpeg` or `png`, and `foxglove.CameraCalibration`;
//! - `raw/scan`: `foxglove.LaserScan` (beams evenly spaced from `start_angle` to `end_angle`);
//! - `raw/odom`: `foxglove.FrameTransform(s)` or ROS 1 `tf2_msgs/TFMessage` (the transform
//!   `odom_parent` → `odom_child`), or `foxglove.PoseInFrame`/`PosesInFrame` (the pose itself).
//!
//! The ROS 2 counterparts (`sensor_msgs/msg/Image`, `CompressedImage`, `CameraInfo`,
//! `LaserScan`, `tf2_msgs/msg/TFMessage`, `nav_msgs/msg/Odometry`,
//! `geometry_msgs/msg/PoseStamped`, CDR-encoded as rosbag2 records them) are read by
//! [`crate::cdr`] into the same Foxglove messages and imported alike.
//!
//! Images without a calibration take the robot's camera (square pixels, centred principal
//! point); sensor_ingest poses every frame from the odometry and the robot's mounts, as it does
//! for live data. Pure functions of the bytes and the state below: no shared memory, no I/O.

use foxglove::messages as fg;
use ipc_types::{
    CameraIntrinsics, DepthImage, LaserScan, Message, MsgHeader, Name, Odometry, Pose3, RgbImage,
};
use seeker_runtime::robot::Embodiment;
use serde::Deserialize;

use crate::cdr;
use crate::ipc_record::{self, IpcType};

/// Import settings (`[services.replay.settings.import]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The transform that is the robot's odometry: parent frame …
    pub odom_parent: String,
    /// … and child frame (the base).
    pub odom_child: String,
    /// Metres per count of a 16-bit depth image (ROS convention: millimetres).
    pub depth_unit_m: f64,
    /// Robot (name or file) whose camera stands in for a missing calibration and whose sensor
    /// limits the imported headers carry; empty: images need a calibration channel.
    pub robot: String,
    /// Range limits of imported scans when no robot is given.
    pub scan_range_min_m: f32,
    pub scan_range_max_m: f32,
    /// Depth limits of imported images when no robot is given.
    pub depth_min_m: f32,
    pub depth_max_m: f32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            odom_parent: "odom".into(),
            odom_child: "base_link".into(),
            depth_unit_m: 0.001,
            robot: String::new(),
            scan_range_min_m: 0.05,
            scan_range_max_m: 30.0,
            depth_min_m: 0.1,
            depth_max_m: 10.0,
        }
    }
}

/// A schema the importer decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    RawImage,
    CompressedImage,
    CameraCalibration,
    LaserScan,
    FrameTransform,
    FrameTransforms,
    PoseInFrame,
    PosesInFrame,
    /// ROS 1 `tf2_msgs/TFMessage` (`ros1` message encoding).
    Ros1Tf,
    /// ROS 2 messages (`cdr` message encoding, see [`crate::cdr`]): `sensor_msgs/msg/Image`,
    /// `CompressedImage`, `CameraInfo`, `LaserScan`, `tf2_msgs/msg/TFMessage`,
    /// `nav_msgs/msg/Odometry`, `geometry_msgs/msg/PoseStamped`.
    Ros2Image,
    Ros2CompressedImage,
    Ros2CameraInfo,
    Ros2LaserScan,
    Ros2Tf,
    Ros2Odometry,
    Ros2PoseStamped,
}

/// Every source with the message encoding and schema name of its channels.
const SCHEMAS: [(Source, &str, &str); 16] = [
    (Source::RawImage, "protobuf", "foxglove.RawImage"),
    (
        Source::CompressedImage,
        "protobuf",
        "foxglove.CompressedImage",
    ),
    (
        Source::CameraCalibration,
        "protobuf",
        "foxglove.CameraCalibration",
    ),
    (Source::LaserScan, "protobuf", "foxglove.LaserScan"),
    (
        Source::FrameTransform,
        "protobuf",
        "foxglove.FrameTransform",
    ),
    (
        Source::FrameTransforms,
        "protobuf",
        "foxglove.FrameTransforms",
    ),
    (Source::PoseInFrame, "protobuf", "foxglove.PoseInFrame"),
    (Source::PosesInFrame, "protobuf", "foxglove.PosesInFrame"),
    (Source::Ros1Tf, "ros1", "tf2_msgs/TFMessage"),
    (Source::Ros2Image, "cdr", "sensor_msgs/msg/Image"),
    (
        Source::Ros2CompressedImage,
        "cdr",
        "sensor_msgs/msg/CompressedImage",
    ),
    (Source::Ros2CameraInfo, "cdr", "sensor_msgs/msg/CameraInfo"),
    (Source::Ros2LaserScan, "cdr", "sensor_msgs/msg/LaserScan"),
    (Source::Ros2Tf, "cdr", "tf2_msgs/msg/TFMessage"),
    (Source::Ros2Odometry, "cdr", "nav_msgs/msg/Odometry"),
    (
        Source::Ros2PoseStamped,
        "cdr",
        "geometry_msgs/msg/PoseStamped",
    ),
];

impl Source {
    /// The source a channel's schema name and message encoding stand for.
    pub fn of(schema: &str, message_encoding: &str) -> Option<Self> {
        SCHEMAS
            .iter()
            .find(|(_, e, n)| *e == message_encoding && *n == schema)
            .map(|(s, _, _)| *s)
    }

    /// The schema name of this source's channels.
    pub fn schema(self) -> &'static str {
        SCHEMAS
            .iter()
            .find(|(s, _, _)| *s == self)
            .map_or("?", |(_, _, n)| n)
    }

    /// Whether this source can feed a topic of type `target`.
    pub fn feeds(self, target: IpcType) -> bool {
        match self {
            Source::RawImage
            | Source::CameraCalibration
            | Source::Ros2Image
            | Source::Ros2CameraInfo => matches!(target, IpcType::Depth | IpcType::Rgb),
            Source::CompressedImage | Source::Ros2CompressedImage => target == IpcType::Rgb,
            Source::LaserScan | Source::Ros2LaserScan => target == IpcType::Scan,
            Source::FrameTransform
            | Source::FrameTransforms
            | Source::PoseInFrame
            | Source::PosesInFrame
            | Source::Ros1Tf
            | Source::Ros2Tf
            | Source::Ros2Odometry
            | Source::Ros2PoseStamped => target == IpcType::Odometry,
        }
    }
}

/// The schemas a topic of type `target` can be imported from, for error messages.
pub fn sources_for(target: IpcType) -> &'static str {
    match target {
        IpcType::Depth => {
            "foxglove.RawImage (32FC1, 16UC1, mono16), foxglove.CameraCalibration, \
             sensor_msgs/msg/Image, sensor_msgs/msg/CameraInfo (cdr)"
        }
        IpcType::Rgb => {
            "foxglove.RawImage (rgb8, bgr8, rgba8, bgra8, mono8), foxglove.CompressedImage \
             (jpeg, png), foxglove.CameraCalibration, sensor_msgs/msg/Image, \
             sensor_msgs/msg/CompressedImage, sensor_msgs/msg/CameraInfo (cdr)"
        }
        IpcType::Scan => "foxglove.LaserScan, sensor_msgs/msg/LaserScan (cdr)",
        IpcType::Odometry => {
            "foxglove.FrameTransform(s), foxglove.PoseInFrame, foxglove.PosesInFrame, \
             tf2_msgs/TFMessage (ros1), tf2_msgs/msg/TFMessage, nav_msgs/msg/Odometry, \
             geometry_msgs/msg/PoseStamped (cdr)"
        }
        _ => "none (only raw/depth, raw/rgb, raw/scan and raw/odom are imported)",
    }
}

/// Why one message was not imported.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum ImportError {
    #[error("protobuf: {0}")]
    Protobuf(String),
    #[error("ros1 message: {0}")]
    Ros1(String),
    #[error("ros2 message: {0}")]
    Ros2(String),
    #[error("{schema:?} cannot feed a {target:?} topic")]
    Mismatch {
        schema: &'static str,
        target: IpcType,
    },
    #[error("image encoding {0:?} not supported for this topic")]
    Encoding(String),
    #[error("image {width}×{height}, step {step}: {why}")]
    Size {
        width: u32,
        height: u32,
        step: u32,
        why: &'static str,
    },
    #[error("{format} image does not decode: {why}")]
    Compressed { format: String, why: String },
    #[error("scan without beams or with non-finite angles")]
    BadScan,
    #[error("pose is not finite")]
    BadPose,
    #[error("calibration: {0}")]
    BadCalibration(&'static str),
    #[error("no intrinsics: no calibration channel seen yet and no robot given (import.robot)")]
    NoIntrinsics,
}

/// Decoding state: calibrations seen, sequence counters, the robot's limits.
#[derive(Debug)]
pub struct Importer {
    cfg: Config,
    robot_camera: Option<CameraIntrinsics>,
    depth_limits: (f32, f32),
    scan_limits: (f32, f32),
    calibration: [Option<CameraIntrinsics>; 2],
    /// Per output stream: the next sequence number.
    next_seq: [u64; 4],
    /// Images share frame numbers by stamp: an RGB frame stamped like a depth frame gets its
    /// number, so the two join downstream as a live camera's would.
    image_seq: Option<(u64, u64)>,
    /// The latest transform of each frame from its parent, from the odometry channels.
    tf: Vec<Edge>,
}

/// One transform of the tree: `child` in `parent`.
#[derive(Debug, Clone)]
struct Edge {
    child: String,
    parent: String,
    pose: Pose3,
    stamp_ns: u64,
}

/// Frames a chain from the base up to the odometry frame may pass through.
const MAX_CHAIN: usize = 16;
/// Frames the transform tree remembers.
const MAX_FRAMES: usize = 256;

/// `a · b` of two rigid transforms (`b` expressed in `a`'s child frame).
fn compose(a: &Pose3, b: &Pose3) -> Pose3 {
    let (ax, ay, az, aw) = (a.qx, a.qy, a.qz, a.qw);
    let (bx, by, bz, bw) = (b.qx, b.qy, b.qz, b.qw);
    // Rotate b's translation by a's unit quaternion: t' = t + 2w(u × t) + 2u × (u × t).
    let (tx, ty, tz) = (b.x_m, b.y_m, b.z_m);
    let (cx, cy, cz) = (ay * tz - az * ty, az * tx - ax * tz, ax * ty - ay * tx);
    let (dx, dy, dz) = (ay * cz - az * cy, az * cx - ax * cz, ax * cy - ay * cx);
    Pose3 {
        x_m: a.x_m + tx + 2.0 * (aw * cx + dx),
        y_m: a.y_m + ty + 2.0 * (aw * cy + dy),
        z_m: a.z_m + tz + 2.0 * (aw * cz + dz),
        qx: aw * bx + ax * bw + ay * bz - az * by,
        qy: aw * by - ax * bz + ay * bw + az * bx,
        qz: aw * bz + ax * by - ay * bx + az * bw,
        qw: aw * bw - ax * bx - ay * by - az * bz,
    }
}

fn unit(p: Pose3) -> Pose3 {
    let n = (p.qx * p.qx + p.qy * p.qy + p.qz * p.qz + p.qw * p.qw).sqrt();
    Pose3 {
        qx: p.qx / n,
        qy: p.qy / n,
        qz: p.qz / n,
        qw: p.qw / n,
        ..p
    }
}

fn stream_index(t: IpcType) -> usize {
    match t {
        IpcType::Depth => 0,
        IpcType::Rgb => 1,
        IpcType::Scan => 2,
        _ => 3,
    }
}

/// The intrinsics a robot's camera model gives (square pixels, principal point at the centre).
pub fn robot_intrinsics(robot: &Embodiment) -> CameraIntrinsics {
    let f = robot.camera.focal_px();
    CameraIntrinsics {
        width: robot.camera.width,
        height: robot.camera.height,
        fx_px: f,
        fy_px: f,
        cx_px: robot.camera.width as f64 / 2.0,
        cy_px: robot.camera.height as f64 / 2.0,
    }
}

fn stamp_of(ts: Option<&fg::Timestamp>, log_time_ns: u64) -> u64 {
    match ts {
        Some(t) if t.sec() != 0 || t.nsec() != 0 => {
            u64::from(t.sec()) * 1_000_000_000 + u64::from(t.nsec())
        }
        _ => log_time_ns,
    }
}

fn header<M: Message>(seq: u64, stamp_ns: u64, frame: &str) -> MsgHeader {
    MsgHeader {
        schema_version: M::SCHEMA_VERSION,
        seq,
        stamp_ns,
        frame_id: Name::new(frame),
        ..MsgHeader::default()
    }
}

fn pose3(t: [f64; 3], q: [f64; 4]) -> Result<Pose3, ImportError> {
    if !t.iter().chain(&q).all(|v| v.is_finite()) || q.iter().all(|v| *v == 0.0) {
        return Err(ImportError::BadPose);
    }
    Ok(Pose3 {
        x_m: t[0],
        y_m: t[1],
        z_m: t[2],
        qx: q[0],
        qy: q[1],
        qz: q[2],
        qw: q[3],
    })
}

fn fg_pose(p: Option<&fg::Pose>) -> Result<Pose3, ImportError> {
    let p = p.ok_or(ImportError::BadPose)?;
    let t = p.position.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
    let q = p
        .orientation
        .as_ref()
        .map_or([0.0, 0.0, 0.0, 1.0], |q| [q.x, q.y, q.z, q.w]);
    pose3(t, q)
}

fn protobuf<T: prost::Message + Default>(data: &[u8]) -> Result<T, ImportError> {
    T::decode(data).map_err(|e| ImportError::Protobuf(e.to_string()))
}

impl Importer {
    /// An importer; `robot` (from `cfg.robot`, resolved by the caller) supplies the fallback
    /// intrinsics and the sensor limits.
    pub fn new(cfg: Config, robot: Option<&Embodiment>) -> Self {
        let depth_limits = robot.map_or((cfg.depth_min_m, cfg.depth_max_m), |r| {
            (r.camera.min_depth_m as f32, r.camera.max_depth_m as f32)
        });
        let scan_limits = robot.map_or((cfg.scan_range_min_m, cfg.scan_range_max_m), |r| {
            (r.lidar.min_range_m as f32, r.lidar.max_range_m as f32)
        });
        Self {
            robot_camera: robot.map(robot_intrinsics),
            depth_limits,
            scan_limits,
            cfg,
            calibration: [None; 2],
            next_seq: [0; 4],
            image_seq: None,
            tf: Vec::new(),
        }
    }

    fn seq(&mut self, t: IpcType, stamp_ns: u64) -> u64 {
        if matches!(t, IpcType::Depth | IpcType::Rgb) {
            let seq = match self.image_seq {
                Some((s, n)) if s == stamp_ns => n,
                Some((_, n)) => n + 1,
                None => 0,
            };
            self.image_seq = Some((stamp_ns, seq));
            return seq;
        }
        let k = stream_index(t);
        let s = self.next_seq[k];
        self.next_seq[k] += 1;
        s
    }

    fn intrinsics(
        &self,
        t: IpcType,
        width: u32,
        height: u32,
    ) -> Result<CameraIntrinsics, ImportError> {
        let base = self.calibration[stream_index(t)]
            .or(self.robot_camera)
            .ok_or(ImportError::NoIntrinsics)?;
        // A calibration of another resolution still holds for this one when scaled (a
        // decimated stream); its aspect must match.
        if base.width == width && base.height == height {
            return Ok(base);
        }
        let (sx, sy) = (
            width as f64 / base.width as f64,
            height as f64 / base.height as f64,
        );
        Ok(CameraIntrinsics {
            width,
            height,
            fx_px: base.fx_px * sx,
            fy_px: base.fy_px * sy,
            cx_px: base.cx_px * sx,
            cy_px: base.cy_px * sy,
        })
    }

    /// Decodes one message of `source` for a topic of type `target`: the replay record to
    /// publish, or `None` for a message that only updates state (a calibration, a transform
    /// between other frames).
    pub fn import(
        &mut self,
        source: Source,
        target: IpcType,
        data: &[u8],
        log_time_ns: u64,
    ) -> Result<Option<Vec<u8>>, ImportError> {
        if !source.feeds(target) {
            return Err(ImportError::Mismatch {
                schema: source.schema(),
                target,
            });
        }
        match source {
            Source::CameraCalibration => self.calibrate(target, &protobuf(data)?),
            Source::RawImage => self.raw_image(target, &protobuf(data)?, log_time_ns),
            Source::CompressedImage => self.compressed(&protobuf(data)?, log_time_ns),
            Source::LaserScan => self.scan(&protobuf(data)?, log_time_ns).map(Some),
            Source::FrameTransform => {
                let t: fg::FrameTransform = protobuf(data)?;
                self.transforms(std::slice::from_ref(&t), log_time_ns)
            }
            Source::FrameTransforms => {
                let t: fg::FrameTransforms = protobuf(data)?;
                self.transforms(&t.transforms, log_time_ns)
            }
            Source::PoseInFrame => self.pose_in_frame(&protobuf(data)?, log_time_ns),
            Source::PosesInFrame => {
                let p: fg::PosesInFrame = protobuf(data)?;
                let stamp = stamp_of(p.timestamp.as_ref(), log_time_ns);
                let Some(last) = p.poses.last() else {
                    return Ok(None);
                };
                self.odom(stamp, fg_pose(Some(last))?).map(Some)
            }
            Source::Ros1Tf => self.transforms(&cdr::ros1_tf(data)?, log_time_ns),
            Source::Ros2Image => self.raw_image(target, &cdr::image(data)?, log_time_ns),
            Source::Ros2CompressedImage => {
                self.compressed(&cdr::compressed_image(data)?, log_time_ns)
            }
            Source::Ros2CameraInfo => self.calibrate(target, &cdr::camera_info(data)?),
            Source::Ros2LaserScan => self.scan(&cdr::laser_scan(data)?, log_time_ns).map(Some),
            Source::Ros2Tf => self.transforms(&cdr::tf(data)?, log_time_ns),
            Source::Ros2Odometry => self.pose_in_frame(&cdr::odometry(data)?, log_time_ns),
            Source::Ros2PoseStamped => self.pose_in_frame(&cdr::pose_stamped(data)?, log_time_ns),
        }
    }

    fn calibrate(
        &mut self,
        target: IpcType,
        c: &fg::CameraCalibration,
    ) -> Result<Option<Vec<u8>>, ImportError> {
        self.calibration[stream_index(target)] = Some(calibration(c)?);
        Ok(None)
    }

    fn raw_image(
        &mut self,
        target: IpcType,
        img: &fg::RawImage,
        log_time_ns: u64,
    ) -> Result<Option<Vec<u8>>, ImportError> {
        let stamp = stamp_of(img.timestamp.as_ref(), log_time_ns);
        match target {
            IpcType::Depth => self.depth(img, stamp).map(Some),
            _ => self.rgb(img, stamp).map(Some),
        }
    }

    fn compressed(
        &mut self,
        img: &fg::CompressedImage,
        log_time_ns: u64,
    ) -> Result<Option<Vec<u8>>, ImportError> {
        let stamp = stamp_of(img.timestamp.as_ref(), log_time_ns);
        let (w, h, px) = decompress(&img.format, &img.data)?;
        self.rgb_packed(w, h, px, stamp, &img.frame_id).map(Some)
    }

    fn pose_in_frame(
        &mut self,
        p: &fg::PoseInFrame,
        log_time_ns: u64,
    ) -> Result<Option<Vec<u8>>, ImportError> {
        let stamp = stamp_of(p.timestamp.as_ref(), log_time_ns);
        self.odom(stamp, fg_pose(p.pose.as_ref())?).map(Some)
    }

    /// Adds a message's transforms to the tree and, when one of them lies on the chain from
    /// `odom_child` up to `odom_parent` and the chain is complete, the composed pose as
    /// odometry (stamped with the newest transform of the message on the chain). So
    /// `odom → base_footprint` on `/tf` and `base_footprint → base_link` once on `/tf_static`
    /// (both mapped onto `raw/odom`) give the pose of `base_link` in `odom`.
    fn transforms(
        &mut self,
        list: &[fg::FrameTransform],
        log_time_ns: u64,
    ) -> Result<Option<Vec<u8>>, ImportError> {
        let norm = |f: &str| f.trim_start_matches('/').to_owned();
        let (top, base) = (norm(&self.cfg.odom_parent), norm(&self.cfg.odom_child));
        let mut touched: Vec<(String, u64)> = Vec::new();
        for t in list {
            let (child, parent) = (norm(&t.child_frame_id), norm(&t.parent_frame_id));
            let tr = t.translation.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
            let q = t
                .rotation
                .as_ref()
                .map_or([0.0, 0.0, 0.0, 1.0], |q| [q.x, q.y, q.z, q.w]);
            let pose = match pose3(tr, q) {
                Ok(p) => unit(p),
                // The odometry itself broken is an error; another broken transform is skipped.
                Err(e) if child == base && parent == top => return Err(e),
                Err(_) => continue,
            };
            let stamp_ns = stamp_of(t.timestamp.as_ref(), log_time_ns);
            match self.tf.iter_mut().find(|e| e.child == child) {
                Some(e) => {
                    e.parent = parent;
                    e.pose = pose;
                    e.stamp_ns = stamp_ns;
                }
                None => {
                    // A bounded tree: a recording naming ever new frames does not grow it.
                    if self.tf.len() >= MAX_FRAMES {
                        self.tf.remove(0);
                    }
                    self.tf.push(Edge {
                        child: child.clone(),
                        parent,
                        pose,
                        stamp_ns,
                    })
                }
            }
            touched.push((child, stamp_ns));
        }
        // Walk from the base up: acc = T(frame ← base), one parent at a time.
        let mut acc = Pose3 {
            qw: 1.0,
            ..Pose3::default()
        };
        let mut frame = base;
        let mut stamp = None;
        for _ in 0..MAX_CHAIN {
            if frame == top {
                return match stamp {
                    Some(s) => self.odom(s, acc).map(Some),
                    None => Ok(None),
                };
            }
            let Some(edge) = self.tf.iter().find(|e| e.child == frame) else {
                return Ok(None);
            };
            acc = compose(&edge.pose, &acc);
            if let Some((_, s)) = touched.iter().find(|(c, _)| *c == frame) {
                stamp = Some(stamp.map_or(*s, |m: u64| m.max(*s)));
            }
            frame = edge.parent.clone();
        }
        Ok(None)
    }

    fn odom(&mut self, stamp_ns: u64, pose: Pose3) -> Result<Vec<u8>, ImportError> {
        let seq = self.seq(IpcType::Odometry, stamp_ns);
        let m = Odometry {
            header: header::<Odometry>(seq, stamp_ns, "world"),
            pose_world_base: pose,
            ..Odometry::default()
        };
        Ok(ipc_record::encode_fixed(&m))
    }

    fn scan(&mut self, s: &fg::LaserScan, log_time_ns: u64) -> Result<Vec<u8>, ImportError> {
        let n = s.ranges.len();
        if n == 0 || !s.start_angle.is_finite() || !s.end_angle.is_finite() {
            return Err(ImportError::BadScan);
        }
        // Foxglove gives the first and last beam's angles: n beams, n − 1 gaps.
        let inc = if n > 1 {
            (s.end_angle - s.start_angle) / (n - 1) as f64
        } else {
            0.0
        };
        let stamp = stamp_of(s.timestamp.as_ref(), log_time_ns);
        let seq = self.seq(IpcType::Scan, stamp);
        let h = LaserScan {
            header: header::<LaserScan>(seq, stamp, &s.frame_id),
            angle_min_rad: s.start_angle as f32,
            angle_increment_rad: inc as f32,
            range_min_m: self.scan_limits.0,
            range_max_m: self.scan_limits.1,
            count: n as u32,
            ..LaserScan::default()
        };
        let ranges: Vec<f32> = s.ranges.iter().map(|&r| r as f32).collect();
        Ok(ipc_record::encode_slice(&h, &ranges).expect("payload sized by the header"))
    }

    fn depth(&mut self, img: &fg::RawImage, stamp: u64) -> Result<Vec<u8>, ImportError> {
        let (w, h) = (img.width as usize, img.height as usize);
        let bpp = match img.encoding.as_str() {
            "32FC1" => 4,
            "16UC1" | "mono16" => 2,
            other => return Err(ImportError::Encoding(other.into())),
        };
        let rows = image_rows(img, bpp)?;
        let unit = self.cfg.depth_unit_m as f32;
        let mut px = Vec::with_capacity(w * h);
        for row in rows {
            let line = &row[..w * bpp];
            if bpp == 4 {
                px.extend(
                    line.chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                );
            } else {
                // 0 is "no return" in 16-bit depth; NaN is seeker's invalid pixel.
                px.extend(
                    line.chunks_exact(2)
                        .map(|b| match u16::from_le_bytes([b[0], b[1]]) {
                            0 => f32::NAN,
                            v => v as f32 * unit,
                        }),
                );
            }
        }
        let camera = self.intrinsics(IpcType::Depth, img.width, img.height)?;
        let seq = self.seq(IpcType::Depth, stamp);
        let hd = DepthImage {
            header: header::<DepthImage>(seq, stamp, &img.frame_id),
            camera,
            min_range_m: self.depth_limits.0,
            max_range_m: self.depth_limits.1,
            ..DepthImage::default()
        };
        Ok(ipc_record::encode_slice(&hd, &px).expect("payload sized by the header"))
    }

    fn rgb(&mut self, img: &fg::RawImage, stamp: u64) -> Result<Vec<u8>, ImportError> {
        let w = img.width as usize;
        let (bpp, order): (usize, [usize; 3]) = match img.encoding.as_str() {
            "rgb8" => (3, [0, 1, 2]),
            "bgr8" => (3, [2, 1, 0]),
            "rgba8" => (4, [0, 1, 2]),
            "bgra8" => (4, [2, 1, 0]),
            "mono8" => (1, [0, 0, 0]),
            other => return Err(ImportError::Encoding(other.into())),
        };
        let rows = image_rows(img, bpp)?;
        let mut out = Vec::with_capacity(w * 3 * img.height as usize);
        for row in rows {
            for p in row[..w * bpp].chunks_exact(bpp) {
                out.extend(order.iter().map(|&k| p[k]));
            }
        }
        self.rgb_packed(img.width, img.height, out, stamp, &img.frame_id)
    }

    /// The record of a packed `rgb8` image.
    fn rgb_packed(
        &mut self,
        width: u32,
        height: u32,
        px: Vec<u8>,
        stamp: u64,
        frame: &str,
    ) -> Result<Vec<u8>, ImportError> {
        let camera = self.intrinsics(IpcType::Rgb, width, height)?;
        let seq = self.seq(IpcType::Rgb, stamp);
        let h = RgbImage {
            header: header::<RgbImage>(seq, stamp, frame),
            camera,
            stride_bytes: width * 3,
            ..RgbImage::default()
        };
        Ok(ipc_record::encode_slice(&h, &px).expect("payload sized by the header"))
    }
}

/// Largest side of a compressed image the importer decodes: bounds the memory a hostile header
/// can ask for (a 8192 × 8192 RGB frame is 192 MiB).
const MAX_SIDE: usize = 8192;

/// Decodes a `CompressedImage` into packed `rgb8`: width, height, pixels.
fn decompress(format: &str, data: &[u8]) -> Result<(u32, u32, Vec<u8>), ImportError> {
    let fail = |why: String| ImportError::Compressed {
        format: format.to_owned(),
        why,
    };
    match format.to_ascii_lowercase().as_str() {
        "jpeg" | "jpg" => {
            use zune_core::{bytestream::ZCursor, colorspace::ColorSpace, options::DecoderOptions};
            let opts = DecoderOptions::default()
                .jpeg_set_out_colorspace(ColorSpace::RGB)
                .set_max_width(MAX_SIDE)
                .set_max_height(MAX_SIDE);
            let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), opts);
            let px = dec.decode().map_err(|e| fail(format!("{e:?}")))?;
            let info = dec.info().ok_or_else(|| fail("no header".into()))?;
            let (w, h) = (u32::from(info.width), u32::from(info.height));
            if px.len() != w as usize * h as usize * 3 {
                return Err(fail(format!("{} bytes for {w}×{h} RGB", px.len())));
            }
            Ok((w, h, px))
        }
        "png" => {
            let limits = png::Limits {
                bytes: MAX_SIDE * MAX_SIDE * 3,
            };
            let mut dec = png::Decoder::new_with_limits(std::io::Cursor::new(data), limits);
            dec.set_transformations(png::Transformations::normalize_to_color8());
            let mut reader = dec.read_info().map_err(|e| fail(e.to_string()))?;
            let size = reader
                .output_buffer_size()
                .ok_or_else(|| fail("image too large".into()))?;
            let mut buf = vec![0u8; size];
            let info = reader
                .next_frame(&mut buf)
                .map_err(|e| fail(e.to_string()))?;
            let (w, h) = (info.width as usize, info.height as usize);
            let channels = match info.color_type {
                png::ColorType::Grayscale => 1,
                png::ColorType::GrayscaleAlpha => 2,
                png::ColorType::Rgb => 3,
                png::ColorType::Rgba => 4,
                png::ColorType::Indexed => return Err(fail("palette not expanded".into())),
            };
            let mut px = Vec::with_capacity(w * h * 3);
            for row in buf.chunks(info.line_size).take(h) {
                for p in row[..w * channels].chunks_exact(channels) {
                    match channels {
                        1 | 2 => px.extend([p[0]; 3]),
                        _ => px.extend_from_slice(&p[..3]),
                    }
                }
            }
            Ok((info.width, info.height, px))
        }
        _ => Err(ImportError::Encoding(format.to_owned())),
    }
}

/// The image's rows (each at least `width · bpp` bytes), after checking its size fields.
fn image_rows(
    img: &fg::RawImage,
    bpp: usize,
) -> Result<std::slice::ChunksExact<'_, u8>, ImportError> {
    let bad = |why| ImportError::Size {
        width: img.width,
        height: img.height,
        step: img.step,
        why,
    };
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    if w == 0 || h == 0 {
        return Err(bad("empty image"));
    }
    if step < w * bpp {
        return Err(bad("step shorter than a row"));
    }
    if img.data.len() < step * h {
        return Err(bad("data shorter than height × step"));
    }
    Ok(img.data[..step * h].chunks_exact(step))
}

/// Intrinsics from a `CameraCalibration`'s `K` (row-major 3 × 3).
fn calibration(c: &fg::CameraCalibration) -> Result<CameraIntrinsics, ImportError> {
    if c.k.len() != 9 {
        return Err(ImportError::BadCalibration("K must have 9 elements"));
    }
    let (fx, fy, cx, cy) = (c.k[0], c.k[4], c.k[2], c.k[5]);
    if c.width == 0 || c.height == 0 {
        return Err(ImportError::BadCalibration("zero width or height"));
    }
    if !(fx.is_finite()
        && fy.is_finite()
        && cx.is_finite()
        && cy.is_finite()
        && fx > 0.0
        && fy > 0.0)
    {
        return Err(ImportError::BadCalibration(
            "focal lengths must be finite and positive",
        ));
    }
    Ok(CameraIntrinsics {
        width: c.width,
        height: c.height,
        fx_px: fx,
        fy_px: fy,
        cx_px: cx,
        cy_px: cy,
    })
}
