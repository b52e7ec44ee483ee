//! The replay channels: the messages `seeker replay` publishes again, recorded byte for byte as
//! they travel in shared memory (`seeker.ipc` encoding) on `replay/<topic>` channels beside the
//! viewer channels. Foxglove schemas drop what a viewer does not need (the camera pose of a depth
//! image, sequence numbers that join depth, masks and detections); a replay needs all of it.
//!
//! A record is `[u32 header size, LE][header bytes][payload bytes]`; the channel's schema names
//! the message type with its layout version (`seeker.DepthImage.v1`), so a recording made by a
//! build with other layouts is refused by name instead of being misread. Depth images and
//! instance masks are decimated like the viewer channel (`depth_decimation`), with the camera
//! intrinsics rescaled so that back-projection stays exact for the pixels kept.

use std::borrow::Cow;

use iceoryx2::prelude::ZeroCopySend;
use ipc_types::{
    CameraIntrinsics, ClockTick, DepthImage, Detections, InstanceMask, LaserScan, Message,
    MissionStatus, Odometry, RgbImage, SliceMessage, Task,
};

use crate::channels::SchemaSpec;
use crate::encode::EncodeError;

/// Message encoding of the replay channels.
pub const ENCODING: &str = "seeker.ipc";
/// Schema encoding of the replay channels: the schema data describes the record layout in words.
pub const SCHEMA_ENCODING: &str = "seeker.layout";
/// Prefix of a replay channel's topic: `replay/sensor/depth` replays `sensor/depth`.
pub const TOPIC_PREFIX: &str = "replay/";

/// The topics recorded for replay when the config names none: everything the navigation services
/// read from the sensors, the episode and the clock.
pub const DEFAULT_REPLAY_TOPICS: &[&str] = &[
    "sensor/depth",
    "sensor/rgb",
    "sensor/instances",
    "sensor/detections",
    "sensor/scan",
    "sensor/odom",
    "mission/task",
    "mission/status",
    "sys/clock",
];

/// A message type the replay channels carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpcType {
    Depth,
    Rgb,
    Instances,
    Detections,
    Scan,
    Odometry,
    Task,
    MissionStatus,
    Clock,
}

impl IpcType {
    /// Every type, for lookups by schema name.
    pub const ALL: [IpcType; 9] = [
        IpcType::Depth,
        IpcType::Rgb,
        IpcType::Instances,
        IpcType::Detections,
        IpcType::Scan,
        IpcType::Odometry,
        IpcType::Task,
        IpcType::MissionStatus,
        IpcType::Clock,
    ];

    /// The type a topic carries, for the topics a replay can publish.
    pub fn of_topic(topic: &str) -> Option<Self> {
        Some(match topic {
            "sensor/depth" | "raw/depth" => IpcType::Depth,
            "sensor/rgb" | "raw/rgb" => IpcType::Rgb,
            "sensor/instances" | "raw/instances" => IpcType::Instances,
            "sensor/detections" | "raw/detections" => IpcType::Detections,
            "sensor/scan" | "raw/scan" => IpcType::Scan,
            "sensor/odom" | "raw/odom" => IpcType::Odometry,
            "mission/task" => IpcType::Task,
            "mission/status" => IpcType::MissionStatus,
            "sys/clock" => IpcType::Clock,
            _ => return None,
        })
    }

    /// The iceoryx2 type name, layout version included: the schema name of the channel.
    pub fn type_name(self) -> &'static str {
        match self {
            IpcType::Depth => iox_name::<DepthImage>(),
            IpcType::Rgb => iox_name::<RgbImage>(),
            IpcType::Instances => iox_name::<InstanceMask>(),
            IpcType::Detections => iox_name::<Detections>(),
            IpcType::Scan => iox_name::<LaserScan>(),
            IpcType::Odometry => iox_name::<Odometry>(),
            IpcType::Task => iox_name::<Task>(),
            IpcType::MissionStatus => iox_name::<MissionStatus>(),
            IpcType::Clock => iox_name::<ClockTick>(),
        }
    }

    /// The type a schema name stands for, if this build has it with that layout version.
    pub fn of_schema(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.type_name() == name)
    }

    /// The schema of a replay channel of this type.
    pub fn schema(self) -> SchemaSpec {
        SchemaSpec {
            name: Cow::Borrowed(self.type_name()),
            encoding: SCHEMA_ENCODING,
            data: Cow::Borrowed(LAYOUT_NOTE.as_bytes()),
        }
    }
}

/// The name iceoryx2 matches publishers and subscribers by (`#[type_name]` in ipc_types).
fn iox_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe to implement (the name promises a layout), not to call: it
    // returns a static string.
    unsafe { <T as ZeroCopySend>::type_name() }
}

const LAYOUT_NOTE: &str = "u32 little-endian header size, then the repr(C) header as in shared \
memory, then the payload elements (seeker ipc_types, layouts pinned by their version suffix)";

/// Why a replay record could not be read back.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DecodeError {
    #[error("record of {got} bytes is shorter than its {need}-byte header")]
    Short { got: usize, need: usize },
    #[error("header size {got} does not match the {expected} bytes of {ty}")]
    HeaderSize {
        ty: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("payload of {bytes} bytes is not whole {element}-byte elements")]
    Ragged { bytes: usize, element: usize },
    #[error("payload has {got} elements, its header promises {expected}")]
    Length { got: usize, expected: usize },
}

/// The bytes of a plain value.
fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: `T` is one of the `#[repr(C)]` ipc_types messages or their elements: plain numbers
    // and byte arrays, laid out with explicit reserved fields (pinned by ipc_types' layout
    // tests), so every byte of the value is initialised.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

fn bytes_of_slice<T: Copy>(v: &[T]) -> &[u8] {
    // SAFETY: as in `bytes_of`, for a contiguous slice of such values.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) }
}

/// A plain value read from bytes of its exact size.
fn read_value<T: Copy + ZeroCopySend>(bytes: &[u8]) -> T {
    debug_assert_eq!(bytes.len(), size_of::<T>());
    // SAFETY: the ipc_types messages and elements are valid for every bit pattern (numbers and
    // byte arrays; no bools, enums or references), and the length was checked by the caller.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

/// A fixed-size message as a record.
pub fn encode_fixed<M: Message>(m: &M) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + size_of::<M>());
    out.extend_from_slice(&(size_of::<M>() as u32).to_le_bytes());
    out.extend_from_slice(bytes_of(m));
    out
}

/// A header + slice message as a record; a short payload is refused, a longer one trimmed to
/// what the header promises.
pub fn encode_slice<M: SliceMessage>(
    h: &M,
    payload: &[M::Element],
) -> Result<Vec<u8>, EncodeError> {
    let n = h.expected_len();
    crate::encode::check_len(payload.len(), n)?;
    let body = bytes_of_slice(&payload[..n]);
    let mut out = Vec::with_capacity(4 + size_of::<M>() + body.len());
    out.extend_from_slice(&(size_of::<M>() as u32).to_le_bytes());
    out.extend_from_slice(bytes_of(h));
    out.extend_from_slice(body);
    Ok(out)
}

/// Splits a record into its header and payload bytes.
fn split<M: Message>(rec: &[u8]) -> Result<(M, &[u8]), DecodeError> {
    let need = 4 + size_of::<M>();
    if rec.len() < 4 {
        return Err(DecodeError::Short {
            got: rec.len(),
            need,
        });
    }
    let size = u32::from_le_bytes([rec[0], rec[1], rec[2], rec[3]]) as usize;
    if size != size_of::<M>() {
        return Err(DecodeError::HeaderSize {
            ty: std::any::type_name::<M>(),
            got: size,
            expected: size_of::<M>(),
        });
    }
    if rec.len() < need {
        return Err(DecodeError::Short {
            got: rec.len(),
            need,
        });
    }
    Ok((read_value::<M>(&rec[4..need]), &rec[need..]))
}

/// A fixed-size message from its record.
pub fn decode_fixed<M: Message>(rec: &[u8]) -> Result<M, DecodeError> {
    let (m, rest) = split::<M>(rec)?;
    if !rest.is_empty() {
        return Err(DecodeError::Length {
            got: rest.len(),
            expected: 0,
        });
    }
    Ok(m)
}

/// A header + slice record split into its header and payload bytes, the payload checked to be
/// whole elements, as many as the header promises.
pub fn split_slice<M: SliceMessage>(rec: &[u8]) -> Result<(M, &[u8]), DecodeError> {
    let (h, body) = split::<M>(rec)?;
    let el = size_of::<M::Element>();
    if el == 0 || body.len() % el != 0 {
        return Err(DecodeError::Ragged {
            bytes: body.len(),
            element: el,
        });
    }
    let n = body.len() / el;
    if n != h.expected_len() {
        return Err(DecodeError::Length {
            got: n,
            expected: h.expected_len(),
        });
    }
    Ok((h, body))
}

/// Copies a payload checked by [`split_slice`] into `dst` (a loaned shared-memory sample or a
/// buffer): one copy of the bytes, no per-element reads.
pub fn copy_payload<T: Copy + ZeroCopySend>(
    body: &[u8],
    dst: &mut [std::mem::MaybeUninit<T>],
) -> Result<(), DecodeError> {
    if body.len() != std::mem::size_of_val(dst) {
        return Err(DecodeError::Length {
            got: body.len() / size_of::<T>().max(1),
            expected: dst.len(),
        });
    }
    // SAFETY: `dst` has exactly `body.len()` bytes, and the elements are valid for every bit
    // pattern (as in `read_value`), so every slot is initialised by the copy.
    unsafe {
        std::ptr::copy_nonoverlapping(body.as_ptr(), dst.as_mut_ptr().cast::<u8>(), body.len());
    }
    Ok(())
}

/// A header + slice message from its record; the payload length must match the header.
pub fn decode_slice<M: SliceMessage>(rec: &[u8]) -> Result<(M, Vec<M::Element>), DecodeError> {
    let (h, body) = split_slice::<M>(rec)?;
    let mut payload = Vec::with_capacity(h.expected_len());
    copy_payload(body, &mut payload.spare_capacity_mut()[..h.expected_len()])?;
    // SAFETY: `copy_payload` initialised the first `expected_len` elements.
    unsafe { payload.set_len(h.expected_len()) };
    Ok((h, payload))
}

/// Every `d`-th pixel of every `d`-th row of a `w × h` image.
fn decimate<T: Copy>(px: &[T], w: usize, h: usize, d: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(w.div_ceil(d) * h.div_ceil(d));
    for row in (0..h).step_by(d) {
        out.extend(px[row * w..(row + 1) * w].iter().step_by(d));
    }
    out
}

/// Intrinsics of the image that keeps pixel `(d·u', d·v')` as `(u', v')`: `u = fx·x/z + cx`
/// becomes `u' = (fx/d)·x/z + cx/d`.
pub fn decimated_intrinsics(c: &CameraIntrinsics, d: u32) -> CameraIntrinsics {
    let f = f64::from(d.max(1));
    CameraIntrinsics {
        width: c.width.div_ceil(d.max(1)),
        height: c.height.div_ceil(d.max(1)),
        fx_px: c.fx_px / f,
        fy_px: c.fy_px / f,
        cx_px: c.cx_px / f,
        cy_px: c.cy_px / f,
    }
}

/// A depth image record, decimated by `d` with its intrinsics rescaled.
pub fn encode_depth(h: &DepthImage, px: &[f32], d: u32) -> Result<Vec<u8>, EncodeError> {
    if d <= 1 {
        return encode_slice(h, px);
    }
    let (w, ht) = (h.camera.width as usize, h.camera.height as usize);
    crate::encode::check_len(px.len(), w * ht)?;
    let mut out = *h;
    out.camera = decimated_intrinsics(&h.camera, d);
    encode_slice(&out, &decimate(px, w, ht, d as usize))
}

/// An instance mask record, decimated by `d` like its depth image.
pub fn encode_instances(h: &InstanceMask, px: &[u16], d: u32) -> Result<Vec<u8>, EncodeError> {
    if d <= 1 {
        return encode_slice(h, px);
    }
    let (w, ht) = (h.width as usize, h.height as usize);
    crate::encode::check_len(px.len(), w * ht)?;
    let mut out = *h;
    out.width = h.width.div_ceil(d);
    out.height = h.height.div_ceil(d);
    encode_slice(&out, &decimate(px, w, ht, d as usize))
}

/// A header + slice message the replay channels carry: how its record is made.
pub trait ReplaySlice: SliceMessage {
    /// The record of this message with `payload`, images decimated by `decimation`.
    fn replay_record(
        &self,
        payload: &[Self::Element],
        decimation: u32,
    ) -> Result<Vec<u8>, EncodeError>;
}

impl ReplaySlice for DepthImage {
    fn replay_record(&self, p: &[f32], d: u32) -> Result<Vec<u8>, EncodeError> {
        encode_depth(self, p, d)
    }
}

impl ReplaySlice for InstanceMask {
    fn replay_record(&self, p: &[u16], d: u32) -> Result<Vec<u8>, EncodeError> {
        encode_instances(self, p, d)
    }
}

macro_rules! replay_whole {
    ($($t:ty),*) => {$(
        impl ReplaySlice for $t {
            fn replay_record(&self, p: &[Self::Element], _d: u32) -> Result<Vec<u8>, EncodeError> {
                encode_slice(self, p)
            }
        }
    )*};
}
// Camera images stay whole: the VLM's birth-view images and pixel goals are cut from them.
replay_whole!(RgbImage, Detections, LaserScan);

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Pose3;

    fn depth(w: u32, h: u32) -> (DepthImage, Vec<f32>) {
        let mut m = DepthImage::default();
        m.header.seq = 7;
        m.header.stamp_ns = 1_234;
        m.camera = CameraIntrinsics {
            width: w,
            height: h,
            fx_px: 300.0,
            fy_px: 310.0,
            cx_px: 320.0,
            cy_px: 240.0,
        };
        m.pose_world_camera = Pose3 {
            x_m: 1.5,
            qw: 1.0,
            ..Pose3::default()
        };
        m.min_range_m = 0.1;
        m.max_range_m = 5.0;
        let px = (0..w * h).map(|i| i as f32 * 0.01).collect();
        (m, px)
    }

    #[test]
    fn a_depth_record_round_trips_byte_for_byte() {
        let (h, px) = depth(8, 6);
        let rec = encode_slice(&h, &px).unwrap();
        let (h2, px2) = decode_slice::<DepthImage>(&rec).unwrap();
        assert_eq!(h2, h);
        assert_eq!(px2, px);
    }

    #[test]
    fn a_fixed_record_round_trips() {
        let t = ClockTick {
            sim_time_ns: 99,
            real_time_factor: 2.0,
            ..ClockTick::default()
        };
        assert_eq!(decode_fixed::<ClockTick>(&encode_fixed(&t)).unwrap(), t);
    }

    #[test]
    fn decimation_keeps_every_nth_pixel_and_rescales_the_camera() {
        let (h, px) = depth(5, 3);
        let rec = encode_depth(&h, &px, 2).unwrap();
        let (h2, px2) = decode_slice::<DepthImage>(&rec).unwrap();
        assert_eq!((h2.camera.width, h2.camera.height), (3, 2));
        assert_eq!(px2, vec![px[0], px[2], px[4], px[10], px[12], px[14]]);
        // A point that projects onto kept pixel (4, 2) projects onto (2, 1) after decimation.
        let (x, z) = ((4.0 - h.camera.cx_px) / h.camera.fx_px, 1.0);
        let u2 = h2.camera.fx_px * x / z + h2.camera.cx_px;
        assert!((u2 - 2.0).abs() < 1e-12, "{u2}");
        assert_eq!(h2.pose_world_camera, h.pose_world_camera);
        assert_eq!(h2.header.seq, 7);
    }

    #[test]
    fn damaged_records_are_refused_with_the_reason() {
        let (h, px) = depth(4, 4);
        let rec = encode_slice(&h, &px).unwrap();
        assert!(matches!(
            decode_slice::<DepthImage>(&rec[..10]),
            Err(DecodeError::Short { .. })
        ));
        assert!(matches!(
            decode_slice::<DepthImage>(&rec[..rec.len() - 4]),
            Err(DecodeError::Length {
                got: 15,
                expected: 16
            })
        ));
        assert!(matches!(
            decode_slice::<DepthImage>(&rec[..rec.len() - 1]),
            Err(DecodeError::Ragged { .. })
        ));
        let mut wrong = rec.clone();
        wrong[0] ^= 1;
        assert!(matches!(
            decode_slice::<DepthImage>(&wrong),
            Err(DecodeError::HeaderSize { .. })
        ));
        assert!(decode_fixed::<ClockTick>(&rec).is_err());
        assert!(decode_slice::<DepthImage>(&[]).is_err());
    }

    #[test]
    fn schemas_name_the_type_and_its_layout_version() {
        for t in IpcType::ALL {
            assert!(t.type_name().ends_with(".v1"), "{}", t.type_name());
            assert_eq!(IpcType::of_schema(t.type_name()), Some(t));
        }
        assert_eq!(IpcType::of_schema("seeker.DepthImage.v0"), None);
        for t in DEFAULT_REPLAY_TOPICS {
            assert!(IpcType::of_topic(t).is_some(), "{t}");
        }
    }

    #[test]
    fn a_short_payload_is_refused_at_encoding() {
        let (h, px) = depth(4, 4);
        assert!(encode_slice(&h, &px[..3]).is_err());
        assert!(encode_depth(&h, &px[..3], 2).is_err());
    }
}
