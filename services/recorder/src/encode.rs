//! Encoding of seeker messages into the bytes of their MCAP channel (see [`crate::channels`]).
//! Pure functions of the message: no shared memory, no I/O.

use foxglove::Encode;
use foxglove::messages as fg;
use ipc_types::{
    ClockTick, DepthImage, Detection, Detections, GridMap, Heartbeat, LaserScan, MsgHeader,
    Odometry, Pose3, PoseStamped, ProfileEntry, ProfileReport, RgbImage, Span, SpanBatch,
    layer_kind, service_state,
};
use serde::Serialize;

/// Why a message could not be encoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The payload is shorter than the header's layout fields promise.
    #[error("payload of {got} elements, header promises {expected}")]
    Length { got: usize, expected: usize },
    /// Protobuf encoding failed (only possible with a bounded buffer; ours grows).
    #[error("protobuf: {detail}")]
    Protobuf { detail: String },
    /// JSON encoding failed.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    /// Image compression failed.
    #[error("image: {0}")]
    Image(String),
}

pub(crate) fn timestamp(stamp_ns: u64) -> fg::Timestamp {
    let sec = u32::try_from(stamp_ns / 1_000_000_000).unwrap_or(u32::MAX);
    fg::Timestamp::new(sec, (stamp_ns % 1_000_000_000) as u32)
}

fn pose(p: &Pose3) -> fg::Pose {
    fg::Pose {
        position: Some(fg::Vector3 {
            x: p.x_m,
            y: p.y_m,
            z: p.z_m,
        }),
        orientation: Some(fg::Quaternion {
            x: p.qx,
            y: p.qy,
            z: p.qz,
            w: p.qw,
        }),
    }
}

pub(crate) fn protobuf<T: Encode>(msg: &T) -> Result<Vec<u8>, EncodeError> {
    let mut buf = Vec::with_capacity(msg.encoded_len().unwrap_or(64));
    msg.encode(&mut buf).map_err(|e| EncodeError::Protobuf {
        detail: e.to_string(),
    })?;
    Ok(buf)
}

pub(crate) fn check_len(got: usize, expected: usize) -> Result<(), EncodeError> {
    if got < expected {
        return Err(EncodeError::Length { got, expected });
    }
    Ok(())
}

/// A depth image keeping every `decimation`-th pixel of every `decimation`-th row, as `32FC1`.
pub fn depth(h: &DepthImage, px: &[f32], decimation: u32) -> Result<Vec<u8>, EncodeError> {
    let (w, ht) = (h.camera.width as usize, h.camera.height as usize);
    check_len(px.len(), w * ht)?;
    let d = decimation.max(1) as usize;
    let (ow, oh) = (w.div_ceil(d), ht.div_ceil(d));
    let mut data = Vec::with_capacity(ow * oh * 4);
    for row in (0..ht).step_by(d) {
        let line = &px[row * w..(row + 1) * w];
        for v in line.iter().step_by(d) {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    protobuf(&fg::RawImage {
        timestamp: Some(timestamp(h.header.stamp_ns)),
        frame_id: frame(&h.header, "camera"),
        width: ow as u32,
        height: oh as u32,
        encoding: "32FC1".into(),
        step: (ow * 4) as u32,
        data: data.into(),
    })
}

/// An RGB image as `rgb8`, rows padded as published.
pub fn rgb(h: &RgbImage, bytes: &[u8]) -> Result<Vec<u8>, EncodeError> {
    let len = h.stride_bytes as usize * h.camera.height as usize;
    check_len(bytes.len(), len)?;
    protobuf(&fg::RawImage {
        timestamp: Some(timestamp(h.header.stamp_ns)),
        frame_id: frame(&h.header, "camera"),
        width: h.camera.width,
        height: h.camera.height,
        encoding: "rgb8".into(),
        step: h.stride_bytes,
        data: bytes[..len].to_vec().into(),
    })
}

/// An RGB image as a PNG `foxglove.CompressedImage` (fastest compression: the recorder's budget).
pub fn rgb_png(h: &RgbImage, bytes: &[u8]) -> Result<Vec<u8>, EncodeError> {
    let (w, ht, stride) = (
        h.camera.width as usize,
        h.camera.height as usize,
        h.stride_bytes as usize,
    );
    check_len(bytes.len(), stride * ht)?;
    if stride < 3 * w || w == 0 || ht == 0 {
        return Err(EncodeError::Length {
            got: stride,
            expected: 3 * w,
        });
    }
    let mut png = Vec::with_capacity(w * ht);
    {
        let mut enc = png::Encoder::new(&mut png, w as u32, ht as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut writer = enc
            .write_header()
            .map_err(|e| EncodeError::Image(e.to_string()))?;
        let mut stream = writer
            .stream_writer()
            .map_err(|e| EncodeError::Image(e.to_string()))?;
        for row in bytes.chunks_exact(stride).take(ht) {
            std::io::Write::write_all(&mut stream, &row[..3 * w])
                .map_err(|e| EncodeError::Image(e.to_string()))?;
        }
        stream
            .finish()
            .map_err(|e| EncodeError::Image(e.to_string()))?;
    }
    protobuf(&fg::CompressedImage {
        timestamp: Some(timestamp(h.header.stamp_ns)),
        frame_id: frame(&h.header, "camera"),
        data: png.into(),
        format: "png".into(),
    })
}

/// A planar scan; its pose is the sensor's pose in the world, so it draws in the `world` frame.
pub fn scan(h: &LaserScan, ranges: &[f32]) -> Result<Vec<u8>, EncodeError> {
    let n = h.count as usize;
    check_len(ranges.len(), n)?;
    let inc = h.angle_increment_rad as f64;
    protobuf(&fg::LaserScan {
        timestamp: Some(timestamp(h.header.stamp_ns)),
        frame_id: "world".into(),
        pose: Some(pose(&h.pose_world_sensor)),
        start_angle: h.angle_min_rad as f64,
        end_angle: h.angle_min_rad as f64 + inc * n.saturating_sub(1) as f64,
        ranges: ranges[..n].iter().map(|&r| r as f64).collect(),
        intensities: Vec::new(),
    })
}

/// Odometry as the transform world → `child_frame`.
pub fn odometry(m: &Odometry, child_frame: &str) -> Result<Vec<u8>, EncodeError> {
    let p = &m.pose_world_base;
    protobuf(&fg::FrameTransform {
        timestamp: Some(timestamp(m.header.stamp_ns)),
        parent_frame_id: "world".into(),
        child_frame_id: child_frame.into(),
        translation: Some(fg::Vector3 {
            x: p.x_m,
            y: p.y_m,
            z: p.z_m,
        }),
        rotation: Some(fg::Quaternion {
            x: p.qx,
            y: p.qy,
            z: p.qz,
            w: p.qw,
        }),
    })
}

/// A stamped pose as a one-pose `PosesInFrame` in the world.
pub fn pose_stamped(m: &PoseStamped) -> Result<Vec<u8>, EncodeError> {
    protobuf(&fg::PosesInFrame {
        timestamp: Some(timestamp(m.header.stamp_ns)),
        frame_id: frame(&m.header, "world"),
        poses: vec![pose(&m.pose_world_base)],
    })
}

/// A multi-layer grid as one `foxglove.Grid` with a `uint8` field per layer, cells interleaved.
pub fn grid(h: &GridMap, cells: &[u8]) -> Result<Vec<u8>, EncodeError> {
    let (w, ht) = (h.width as usize, h.height as usize);
    let layers = (h.layer_count as usize).min(h.layer_kinds.len());
    let plane = w * ht;
    check_len(cells.len(), plane * layers)?;
    let mut data = vec![0u8; plane * layers];
    for l in 0..layers {
        let src = &cells[l * plane..(l + 1) * plane];
        for (i, v) in src.iter().enumerate() {
            data[i * layers + l] = *v;
        }
    }
    let fields = (0..layers)
        .map(|l| fg::PackedElementField {
            name: match h.layer_kinds[l] {
                layer_kind::OCCUPANCY => "occupancy".to_owned(),
                layer_kind::EXPLORED => "explored".to_owned(),
                _ => format!("layer{l}"),
            },
            offset: l as u32,
            r#type: fg::packed_element_field::NumericType::Uint8 as i32,
        })
        .collect();
    protobuf(&fg::Grid {
        timestamp: Some(timestamp(h.header.stamp_ns)),
        frame_id: frame(&h.header, "world"),
        pose: Some(pose(&Pose3 {
            x_m: h.origin_x_m,
            y_m: h.origin_y_m,
            ..Pose3::default()
        })),
        column_count: h.width,
        cell_size: Some(fg::Vector2 {
            x: h.resolution_m,
            y: h.resolution_m,
        }),
        row_stride: (w * layers) as u32,
        cell_stride: layers as u32,
        fields,
        data: data.into(),
    })
}

fn frame(h: &MsgHeader, fallback: &str) -> String {
    match h.frame_id.as_str() {
        "" | "none" => fallback.to_owned(),
        f => f.to_owned(),
    }
}

#[derive(Serialize)]
struct HeartbeatJson<'a> {
    stamp_ns: u64,
    seq: u64,
    service: &'a str,
    pid: u32,
    state: &'static str,
    uptime_ns: u64,
}

/// A heartbeat as JSON.
pub fn heartbeat(m: &Heartbeat) -> Result<Vec<u8>, EncodeError> {
    let state = match m.state {
        service_state::STARTING => "starting",
        service_state::RUNNING => "running",
        service_state::STOPPING => "stopping",
        _ => "unknown",
    };
    Ok(serde_json::to_vec(&HeartbeatJson {
        stamp_ns: m.header.stamp_ns,
        seq: m.header.seq,
        service: m.service.as_str(),
        pid: m.pid,
        state,
        uptime_ns: m.uptime_ns,
    })?)
}

#[derive(Serialize)]
struct TraceJson<'a> {
    stamp_ns: u64,
    seq: u64,
    service: &'a str,
    pid: u32,
    dropped: u32,
    spans: Vec<[u64; 4]>,
}

/// A batch of spans as JSON, one `[start_ns, dur_ns, entry, flags]` row per span.
pub fn trace(h: &SpanBatch, spans: &[Span]) -> Result<Vec<u8>, EncodeError> {
    Ok(serde_json::to_vec(&TraceJson {
        stamp_ns: h.header.stamp_ns,
        seq: h.header.seq,
        service: h.service.as_str(),
        pid: h.pid,
        dropped: h.dropped,
        spans: spans
            .iter()
            .map(|s| [s.start_ns, s.dur_ns.into(), s.entry.into(), s.flags.into()])
            .collect(),
    })?)
}

#[derive(Serialize)]
struct ClockJson {
    stamp_ns: u64,
    seq: u64,
    sim_time_ns: u64,
    real_time_factor: f64,
}

/// A clock tick as JSON.
pub fn clock(m: &ClockTick) -> Result<Vec<u8>, EncodeError> {
    Ok(serde_json::to_vec(&ClockJson {
        stamp_ns: m.header.stamp_ns,
        seq: m.header.seq,
        sim_time_ns: m.sim_time_ns,
        real_time_factor: m.real_time_factor,
    })?)
}

#[derive(Serialize)]
struct EntryJson<'a> {
    name: &'a str,
    count: u64,
    errors: u64,
    refused: u64,
    proc_p50_ns: u64,
    proc_p90_ns: u64,
    proc_p99_ns: u64,
    proc_max_ns: u64,
    age_p50_ns: u64,
    age_p90_ns: u64,
    age_p99_ns: u64,
    age_max_ns: u64,
    missed: u64,
}

impl<'a> From<&'a ProfileEntry> for EntryJson<'a> {
    fn from(e: &'a ProfileEntry) -> Self {
        Self {
            name: e.name.as_str(),
            count: e.count,
            errors: e.errors,
            refused: e.refused,
            proc_p50_ns: e.proc_p50_ns,
            proc_p90_ns: e.proc_p90_ns,
            proc_p99_ns: e.proc_p99_ns,
            proc_max_ns: e.proc_max_ns,
            age_p50_ns: e.age_p50_ns,
            age_p90_ns: e.age_p90_ns,
            age_p99_ns: e.age_p99_ns,
            age_max_ns: e.age_max_ns,
            missed: e.missed,
        }
    }
}

#[derive(Serialize)]
struct ProfileJson<'a> {
    stamp_ns: u64,
    seq: u64,
    service: &'a str,
    pid: u32,
    cpu_time_ns: u64,
    max_rss_kb: u64,
    total: EntryJson<'a>,
    entries: Vec<EntryJson<'a>>,
}

/// A profile report as JSON (only the used entries).
pub fn profile(m: &ProfileReport) -> Result<Vec<u8>, EncodeError> {
    let used = (m.entry_count as usize).min(m.entries.len());
    Ok(serde_json::to_vec(&ProfileJson {
        stamp_ns: m.header.stamp_ns,
        seq: m.header.seq,
        service: m.service.as_str(),
        pid: m.pid,
        cpu_time_ns: m.cpu_time_ns,
        max_rss_kb: m.max_rss_kb,
        total: (&m.total).into(),
        entries: m.entries[..used].iter().map(EntryJson::from).collect(),
    })?)
}

#[derive(Serialize)]
struct DetectionJson<'a> {
    label: &'a str,
    instance_id: u32,
    confidence: f32,
    x0_px: u32,
    y0_px: u32,
    x1_px: u32,
    y1_px: u32,
    mask_pixels: u32,
}

#[derive(Serialize)]
struct DetectionsJson<'a> {
    stamp_ns: u64,
    seq: u64,
    frame_id: &'a str,
    image_seq: u64,
    detections: Vec<DetectionJson<'a>>,
}

/// A detection list as JSON.
pub fn detections(h: &Detections, list: &[Detection]) -> Result<Vec<u8>, EncodeError> {
    let n = h.count as usize;
    check_len(list.len(), n)?;
    Ok(serde_json::to_vec(&DetectionsJson {
        stamp_ns: h.header.stamp_ns,
        seq: h.header.seq,
        frame_id: h.header.frame_id.as_str(),
        image_seq: h.image_seq,
        detections: list[..n]
            .iter()
            .map(|d| DetectionJson {
                label: d.label.as_str(),
                instance_id: d.instance_id,
                confidence: d.confidence,
                x0_px: d.x0_px,
                y0_px: d.y0_px,
                x1_px: d.x1_px,
                y1_px: d.y1_px,
                mask_pixels: d.mask_pixels,
            })
            .collect(),
    })?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode;
    use ipc_types::CameraIntrinsics;

    fn depth_header(w: u32, h: u32) -> DepthImage {
        DepthImage {
            camera: CameraIntrinsics {
                width: w,
                height: h,
                ..CameraIntrinsics::default()
            },
            ..DepthImage::default()
        }
    }

    #[test]
    fn a_png_crop_decodes_to_the_same_pixels_and_a_short_payload_is_refused() {
        // 3 × 2 pixels in rows padded to 12 bytes.
        let h = RgbImage {
            camera: CameraIntrinsics {
                width: 3,
                height: 2,
                ..CameraIntrinsics::default()
            },
            stride_bytes: 12,
            ..RgbImage::default()
        };
        let mut bytes = vec![0u8; 24];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = (i * 10) as u8;
        }
        let msg = fg::CompressedImage::decode(rgb_png(&h, &bytes).unwrap().as_slice()).unwrap();
        assert_eq!(msg.format, "png");
        let mut dec = png::Decoder::new(std::io::Cursor::new(msg.data.to_vec()))
            .read_info()
            .unwrap();
        let mut out = vec![0u8; dec.output_buffer_size().unwrap()];
        let info = dec.next_frame(&mut out).unwrap();
        assert_eq!((info.width, info.height), (3, 2));
        let want: Vec<u8> = [&bytes[0..9], &bytes[12..21]].concat();
        assert_eq!(&out[..info.buffer_size()], want.as_slice());
        assert!(matches!(
            rgb_png(&h, &bytes[..20]),
            Err(EncodeError::Length { .. })
        ));
    }

    #[test]
    fn depth_decimation_keeps_every_nth_pixel_of_every_nth_row() {
        let px: Vec<f32> = (0..20).map(|i| i as f32).collect(); // 5 × 4
        let bytes = depth(&depth_header(5, 4), &px, 2).unwrap();
        let img = fg::RawImage::decode(bytes.as_slice()).unwrap();
        assert_eq!((img.width, img.height, img.step), (3, 2, 12));
        let vals: Vec<f32> = img
            .data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        assert_eq!(vals, [0.0, 2.0, 4.0, 10.0, 12.0, 14.0]);
        assert_eq!(img.encoding, "32FC1");
    }

    #[test]
    fn a_short_payload_is_refused_not_read_past_its_end() {
        assert!(matches!(
            depth(&depth_header(5, 4), &[0.0; 3], 1),
            Err(EncodeError::Length {
                got: 3,
                expected: 20
            })
        ));
    }

    #[test]
    fn grid_layers_are_interleaved_into_cells() {
        let mut h = GridMap {
            width: 2,
            height: 1,
            layer_count: 2,
            resolution_m: 0.05,
            ..GridMap::default()
        };
        h.layer_kinds[0] = layer_kind::OCCUPANCY;
        h.layer_kinds[1] = layer_kind::EXPLORED;
        let g = fg::Grid::decode(grid(&h, &[1, 2, 3, 4]).unwrap().as_slice()).unwrap();
        assert_eq!(&g.data[..], &[1, 3, 2, 4]);
        assert_eq!(g.fields[1].name, "explored");
        assert_eq!((g.cell_stride, g.row_stride), (2, 4));
    }

    #[test]
    fn a_heartbeat_is_json_with_its_service_name() {
        let hb = Heartbeat {
            service: ipc_types::Name::new("sim"),
            state: service_state::RUNNING,
            ..Heartbeat::default()
        };
        let v: serde_json::Value = serde_json::from_slice(&heartbeat(&hb).unwrap()).unwrap();
        assert_eq!(v["service"], "sim");
        assert_eq!(v["state"], "running");
    }
}
