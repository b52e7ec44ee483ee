//! ROS 2 messages of rosbag2 MCAP recordings (`cdr` message encoding): a bounded reader of the
//! OMG CDR serialisation and the sensor messages the importer takes, converted to the Foxglove
//! messages it already decodes (see [`crate::import`]).
//!
//! CDR as ROS 2 writes it: a 4-byte encapsulation header (`00 01` little-endian, `00 00`
//! big-endian, then two option bytes), then the fields in order, each primitive aligned to its
//! own size counted from the end of the header; a string is a `u32` length that counts its
//! terminating NUL, then the bytes; a sequence a `u32` count, then its elements; a fixed array
//! its elements alone.
//!
//! ROS 1 (`ros1` message encoding) serialises the same way without the header and without
//! alignment padding, strings without their NUL: [`Cdr::ros1`] reads it, for `/tf`.

use foxglove::messages as fg;

use crate::import::ImportError;

/// A bounded reader of one CDR (or ROS 1) payload: every read checks the bytes are there.
pub struct Cdr<'a> {
    body: &'a [u8],
    at: usize,
    little_endian: bool,
    /// ROS 1 serialisation: no alignment padding, and errors say so.
    ros1: bool,
}

impl<'a> Cdr<'a> {
    /// A reader past the encapsulation header; only plain CDR (not parameter lists) is read.
    pub fn new(data: &'a [u8]) -> Result<Self, ImportError> {
        if data.len() < 4 {
            return Err(ImportError::Ros2(format!(
                "encapsulation header: 4 bytes needed, {} there",
                data.len()
            )));
        }
        let little_endian = match (data[0], data[1]) {
            (0, 1) => true,
            (0, 0) => false,
            (a, b) => {
                return Err(ImportError::Ros2(format!(
                    "encapsulation {a:#04x} {b:#04x} is not plain CDR"
                )));
            }
        };
        Ok(Self {
            body: &data[4..],
            at: 0,
            little_endian,
            ros1: false,
        })
    }

    /// A reader of a ROS 1 payload (little-endian, unaligned, no header).
    pub fn ros1(data: &'a [u8]) -> Self {
        Self {
            body: data,
            at: 0,
            little_endian: true,
            ros1: true,
        }
    }

    fn error(&self, why: String) -> ImportError {
        if self.ros1 {
            ImportError::Ros1(why)
        } else {
            ImportError::Ros2(why)
        }
    }

    fn take(&mut self, n: usize, align: usize, what: &str) -> Result<&'a [u8], ImportError> {
        let align = if self.ros1 { 1 } else { align };
        let start = self.at.div_ceil(align) * align;
        let Some(end) = start.checked_add(n).filter(|&e| e <= self.body.len()) else {
            let len = self.body.len();
            return Err(self.error(format!(
                "{what}: {n} bytes needed at offset {start} of {len}"
            )));
        };
        self.at = end;
        Ok(&self.body[start..end])
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], ImportError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, N, what)?);
        if !self.little_endian {
            a.reverse();
        }
        Ok(a)
    }

    pub fn u8(&mut self) -> Result<u8, ImportError> {
        Ok(self.take(1, 1, "u8")?[0])
    }

    pub fn u32(&mut self) -> Result<u32, ImportError> {
        Ok(u32::from_le_bytes(self.array("u32")?))
    }

    pub fn i32(&mut self) -> Result<i32, ImportError> {
        Ok(i32::from_le_bytes(self.array("i32")?))
    }

    pub fn f32(&mut self) -> Result<f32, ImportError> {
        Ok(f32::from_le_bytes(self.array("f32")?))
    }

    pub fn f64(&mut self) -> Result<f64, ImportError> {
        Ok(f64::from_le_bytes(self.array("f64")?))
    }

    /// A string (its NUL dropped).
    pub fn string(&mut self) -> Result<String, ImportError> {
        let n = self.u32()? as usize;
        let b = self.take(n, 1, "string")?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| self.error("string not UTF-8".into()))
    }

    /// A `uint8[]` sequence, borrowed.
    pub fn bytes(&mut self) -> Result<&'a [u8], ImportError> {
        let n = self.u32()? as usize;
        self.take(n, 1, "uint8[]")
    }

    /// A sequence's count, checked against the bytes left for elements of `size` bytes (a count
    /// beyond the payload is damage, not a reason to allocate).
    fn count(&mut self, size: usize) -> Result<usize, ImportError> {
        let n = self.u32()? as usize;
        let left = self.body.len() - self.at.min(self.body.len());
        if n.saturating_mul(size) > left {
            return Err(self.error(format!(
                "sequence of {n} elements of {size} bytes in {left} bytes"
            )));
        }
        Ok(n)
    }

    pub fn f32_seq(&mut self) -> Result<Vec<f32>, ImportError> {
        let n = self.count(4)?;
        (0..n).map(|_| self.f32()).collect()
    }

    pub fn f64_seq(&mut self) -> Result<Vec<f64>, ImportError> {
        let n = self.count(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], ImportError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// `builtin_interfaces/Time` as a Foxglove timestamp (a negative time reads as 0).
    pub fn time(&mut self) -> Result<fg::Timestamp, ImportError> {
        let sec = self.i32()?;
        let nsec = self.u32()?;
        fg::Timestamp::new_checked(sec.max(0) as u32, nsec)
            .ok_or_else(|| ImportError::Ros2(format!("time {sec} s {nsec} ns out of range")))
    }

    /// `std_msgs/Header`: stamp and frame id.
    pub fn header(&mut self) -> Result<(fg::Timestamp, String), ImportError> {
        Ok((self.time()?, self.string()?))
    }

    fn pose(&mut self) -> Result<fg::Pose, ImportError> {
        let [x, y, z] = self.f64_array::<3>()?;
        let [qx, qy, qz, qw] = self.f64_array::<4>()?;
        Ok(fg::Pose {
            position: Some(fg::Vector3 { x, y, z }),
            orientation: Some(fg::Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            }),
        })
    }
}

/// `sensor_msgs/msg/Image`; big-endian 16- and 32-bit pixels are turned little-endian.
pub fn image(data: &[u8]) -> Result<fg::RawImage, ImportError> {
    let mut r = Cdr::new(data)?;
    let (timestamp, frame_id) = r.header()?;
    let height = r.u32()?;
    let width = r.u32()?;
    let encoding = r.string()?;
    let big_endian = r.u8()? != 0;
    let step = r.u32()?;
    let mut pixels = r.bytes()?.to_vec();
    if big_endian {
        let size = match encoding.as_str() {
            "16UC1" | "mono16" => 2,
            "32FC1" => 4,
            _ => 1,
        };
        if size > 1 {
            for px in pixels.chunks_exact_mut(size) {
                px.reverse();
            }
        }
    }
    Ok(fg::RawImage {
        timestamp: Some(timestamp),
        frame_id,
        width,
        height,
        encoding,
        step,
        data: pixels.into(),
    })
}

/// `sensor_msgs/msg/CompressedImage`; the format names its codec (`jpeg`, `png`, or the
/// `image_transport` form `bgr8; jpeg compressed bgr8`).
pub fn compressed_image(data: &[u8]) -> Result<fg::CompressedImage, ImportError> {
    let mut r = Cdr::new(data)?;
    let (timestamp, frame_id) = r.header()?;
    let format = r.string()?;
    let pixels = r.bytes()?.to_vec();
    let lower = format.to_ascii_lowercase();
    let codec = if lower.contains("jpeg") || lower.contains("jpg") {
        "jpeg"
    } else if lower.contains("png") {
        "png"
    } else {
        lower.as_str()
    };
    Ok(fg::CompressedImage {
        timestamp: Some(timestamp),
        frame_id,
        data: pixels.into(),
        format: codec.to_owned(),
    })
}

/// `sensor_msgs/msg/CameraInfo` up to its `k`.
pub fn camera_info(data: &[u8]) -> Result<fg::CameraCalibration, ImportError> {
    let mut r = Cdr::new(data)?;
    let (timestamp, frame_id) = r.header()?;
    let height = r.u32()?;
    let width = r.u32()?;
    let distortion_model = r.string()?;
    let d = r.f64_seq()?;
    let k = r.f64_array::<9>()?.to_vec();
    Ok(fg::CameraCalibration {
        timestamp: Some(timestamp),
        frame_id,
        width,
        height,
        distortion_model,
        d,
        k,
        ..fg::CameraCalibration::default()
    })
}

/// `sensor_msgs/msg/LaserScan`: the last beam's angle from the increment, as ROS defines it.
pub fn laser_scan(data: &[u8]) -> Result<fg::LaserScan, ImportError> {
    let mut r = Cdr::new(data)?;
    let (timestamp, frame_id) = r.header()?;
    let angle_min = r.f32()?;
    let _angle_max = r.f32()?;
    let increment = r.f32()?;
    let _time_increment = r.f32()?;
    let _scan_time = r.f32()?;
    let _range_min = r.f32()?;
    let _range_max = r.f32()?;
    let ranges = r.f32_seq()?;
    let n = ranges.len().max(1);
    Ok(fg::LaserScan {
        timestamp: Some(timestamp),
        frame_id,
        pose: None,
        start_angle: f64::from(angle_min),
        end_angle: f64::from(angle_min) + f64::from(increment) * (n - 1) as f64,
        ranges: ranges.into_iter().map(f64::from).collect(),
        intensities: Vec::new(),
    })
}

/// ROS 1 `tf2_msgs/TFMessage`: a count, then per transform a `std_msgs/Header` (seq, stamp,
/// frame id), the child frame id and the transform; nothing may follow.
pub fn ros1_tf(data: &[u8]) -> Result<Vec<fg::FrameTransform>, ImportError> {
    let mut r = Cdr::ros1(data);
    // A transform takes at least 4 + 8 + 4 + 4 + 56 bytes.
    let n = r.count(76)?;
    let list = (0..n)
        .map(|_| {
            let _seq = r.u32()?;
            transform(&mut r)
        })
        .collect::<Result<Vec<_>, ImportError>>()?;
    if r.at != r.body.len() {
        return Err(r.error(format!(
            "{} bytes after the last transform",
            r.body.len() - r.at
        )));
    }
    Ok(list)
}

/// `tf2_msgs/msg/TFMessage`.
pub fn tf(data: &[u8]) -> Result<Vec<fg::FrameTransform>, ImportError> {
    let mut r = Cdr::new(data)?;
    // A transform takes at least 4 + 4 + 4 + 4 + 56 bytes.
    let n = r.count(72)?;
    (0..n).map(|_| transform(&mut r)).collect()
}

/// One `geometry_msgs/TransformStamped` after its header's sequence number (ROS 1) or from its
/// stamp (ROS 2): stamp and parent frame, child frame, translation and rotation.
fn transform(r: &mut Cdr<'_>) -> Result<fg::FrameTransform, ImportError> {
    let (timestamp, parent) = r.header()?;
    let child = r.string()?;
    let pose = r.pose()?;
    Ok(fg::FrameTransform {
        timestamp: Some(timestamp),
        parent_frame_id: parent,
        child_frame_id: child,
        translation: pose.position,
        rotation: pose.orientation,
    })
}

/// `nav_msgs/msg/Odometry` (its pose; covariance and twist are not read).
pub fn odometry(data: &[u8]) -> Result<fg::PoseInFrame, ImportError> {
    let mut r = Cdr::new(data)?;
    let (timestamp, frame_id) = r.header()?;
    let _child = r.string()?;
    let pose = r.pose()?;
    Ok(fg::PoseInFrame {
        timestamp: Some(timestamp),
        frame_id,
        pose: Some(pose),
    })
}

/// `geometry_msgs/msg/PoseStamped`.
pub fn pose_stamped(data: &[u8]) -> Result<fg::PoseInFrame, ImportError> {
    let mut r = Cdr::new(data)?;
    let (timestamp, frame_id) = r.header()?;
    let pose = r.pose()?;
    Ok(fg::PoseInFrame {
        timestamp: Some(timestamp),
        frame_id,
        pose: Some(pose),
    })
}
