//! Pure checks on raw sensor data. Each returns why an input is dropped ([`DropReason`]); none
//! touches shared memory, so each is unit-tested by feeding it the bad input.

use core::mem::MaybeUninit;

use ipc_types::{CameraIntrinsics, Detection};

use crate::pose_history::PoseLookupError;

/// Why a frame (or a single detection) was dropped; each reason has its own counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DropReason {
    /// Width, height, stride or beam count disagree with the configured sensor.
    #[error("size does not match the configured sensor")]
    WrongSize,
    /// The stamp is not after the previous accepted stamp of the same stream.
    #[error("timestamp not after the previous frame of the stream")]
    NonMonotonic,
    /// The stamp lies ahead of the run clock beyond the tolerance.
    #[error("timestamp in the future")]
    FutureStamp,
    /// More invalid (NaN, infinite, negative) samples than allowed.
    #[error("too many invalid samples")]
    TooManyInvalid,
    /// Odometry implies a speed above the limit.
    #[error("odometry pose jump")]
    PoseJump,
    /// The odometry pose is not finite or its quaternion is degenerate.
    #[error("odometry pose is not a valid transform")]
    BadPose,
    /// No odometry covers the frame's stamp.
    #[error("no odometry pose at the frame's stamp")]
    NoPose,
    /// A detection's box leaves the image or is empty.
    #[error("detection box outside the image")]
    BoxOutsideImage,
    /// A detection's confidence is not finite or outside [0, 1].
    #[error("detection confidence not in [0, 1]")]
    BadConfidence,
}

impl DropReason {
    /// Every reason, in counter order.
    pub const ALL: [DropReason; 9] = [
        DropReason::WrongSize,
        DropReason::NonMonotonic,
        DropReason::FutureStamp,
        DropReason::TooManyInvalid,
        DropReason::PoseJump,
        DropReason::BadPose,
        DropReason::NoPose,
        DropReason::BoxOutsideImage,
        DropReason::BadConfidence,
    ];

    /// Stable snake_case name for logs and counters.
    pub fn as_str(self) -> &'static str {
        match self {
            DropReason::WrongSize => "wrong_size",
            DropReason::NonMonotonic => "non_monotonic",
            DropReason::FutureStamp => "future_stamp",
            DropReason::TooManyInvalid => "too_many_invalid",
            DropReason::PoseJump => "pose_jump",
            DropReason::BadPose => "bad_pose",
            DropReason::NoPose => "no_pose",
            DropReason::BoxOutsideImage => "box_outside_image",
            DropReason::BadConfidence => "bad_confidence",
        }
    }

    fn index(self) -> usize {
        Self::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

impl From<PoseLookupError> for DropReason {
    fn from(_: PoseLookupError) -> Self {
        DropReason::NoPose
    }
}

/// Drop counts per reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct DropCounters {
    counts: [u64; DropReason::ALL.len()],
}

impl DropCounters {
    /// Counts one drop.
    pub fn note(&mut self, reason: DropReason) {
        self.counts[reason.index()] += 1;
    }

    /// Drops for `reason` so far.
    pub fn get(&self, reason: DropReason) -> u64 {
        self.counts[reason.index()]
    }

    /// All drops so far.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// `(reason, count)` for every reason with a non-zero count.
    pub fn nonzero(&self) -> impl Iterator<Item = (DropReason, u64)> + '_ {
        DropReason::ALL
            .iter()
            .map(|r| (*r, self.get(*r)))
            .filter(|(_, n)| *n > 0)
    }
}

/// Checks a stream's stamp: after the last accepted one and not ahead of `now_ns` by more than
/// `future_tolerance_ns`. The caller records the stamp only once the whole frame is accepted, so a
/// bad frame never poisons the check of the next good one.
pub fn check_stamp(
    last_accepted_ns: Option<u64>,
    stamp_ns: u64,
    now_ns: u64,
    future_tolerance_ns: u64,
) -> Result<(), DropReason> {
    if last_accepted_ns.is_some_and(|last| stamp_ns <= last) {
        return Err(DropReason::NonMonotonic);
    }
    if stamp_ns > now_ns.saturating_add(future_tolerance_ns) {
        return Err(DropReason::FutureStamp);
    }
    Ok(())
}

/// Checks that an image header describes the configured camera (`width × height`).
pub fn check_image_size(got: &CameraIntrinsics, width: u32, height: u32) -> Result<(), DropReason> {
    if got.width != width || got.height != height {
        return Err(DropReason::WrongSize);
    }
    Ok(())
}

/// Checks an RGB row stride: at least three bytes per pixel.
pub fn check_rgb_stride(stride_bytes: u32, width: u32) -> Result<(), DropReason> {
    if (stride_bytes as u64) < 3 * width as u64 {
        return Err(DropReason::WrongSize);
    }
    Ok(())
}

/// True for a sample no sensor can produce: NaN, ±∞ or negative. Zero and out-of-range values
/// are legitimate "no return" readings and pass through for consumers to filter.
#[inline]
pub fn is_invalid(v: f32) -> bool {
    !(v.is_finite() && v >= 0.0)
}

/// Copies depths or ranges from `src` into `dst`, writing NaN for every invalid sample; returns
/// how many were invalid. `dst` must be as long as `src` (the loaned output payload).
pub fn sanitize_into(src: &[f32], dst: &mut [MaybeUninit<f32>]) -> usize {
    debug_assert_eq!(src.len(), dst.len());
    let mut invalid = 0usize;
    for (d, &v) in dst.iter_mut().zip(src) {
        // Branch-free so the loop vectorises: ~0.1 ms for a 640×480 frame.
        let bad = is_invalid(v);
        invalid += bad as usize;
        d.write(if bad { f32::NAN } else { v });
    }
    invalid
}

/// Drops a frame whose invalid share exceeds `max_fraction`; an empty frame is all invalid.
pub fn check_invalid_share(
    invalid: usize,
    total: usize,
    max_fraction: f64,
) -> Result<(), DropReason> {
    if total == 0 || invalid as f64 > max_fraction * total as f64 {
        return Err(DropReason::TooManyInvalid);
    }
    Ok(())
}

/// Checks one odometry step: the distance travelled since the previous accepted pose may not
/// exceed `max_speed_mps · dt + slack_m`.
pub fn check_odom_step(
    prev: (u64, [f64; 3]),
    next: (u64, [f64; 3]),
    max_speed_mps: f64,
    slack_m: f64,
) -> Result<(), DropReason> {
    let dt_s = next.0.saturating_sub(prev.0) as f64 * 1e-9;
    let d = prev
        .1
        .iter()
        .zip(&next.1)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    // A NaN distance (corrupt pose) is a jump too.
    if d.is_nan() || d > max_speed_mps * dt_s + slack_m {
        return Err(DropReason::PoseJump);
    }
    Ok(())
}

/// Checks one detection against an image of `width × height`.
pub fn check_detection(d: &Detection, width: u32, height: u32) -> Result<(), DropReason> {
    if !(d.confidence.is_finite() && (0.0..=1.0).contains(&d.confidence)) {
        return Err(DropReason::BadConfidence);
    }
    if d.x0_px >= d.x1_px || d.y0_px >= d.y1_px || d.x1_px > width || d.y1_px > height {
        return Err(DropReason::BoxOutsideImage);
    }
    Ok(())
}

/// Keeps the valid detections of `src` in `out` (cleared first); calls `dropped` for each other.
pub fn filter_detections(
    src: &[Detection],
    width: u32,
    height: u32,
    out: &mut Vec<Detection>,
    mut dropped: impl FnMut(DropReason),
) {
    out.clear();
    for d in src {
        match check_detection(d, width, height) {
            Ok(()) => out.push(*d),
            Err(r) => dropped(r),
        }
    }
}

/// Sets every beam outside `[-half_fov_rad, half_fov_rad]` to NaN (the camera's horizontal field
/// of view, centred on forward); returns how many beams were kept.
pub fn keep_camera_sector(
    ranges: &mut [MaybeUninit<f32>],
    angle_min_rad: f32,
    angle_increment_rad: f32,
    half_fov_rad: f32,
) -> usize {
    let mut kept = 0;
    for (i, r) in ranges.iter_mut().enumerate() {
        let a = wrap_pi(angle_min_rad + i as f32 * angle_increment_rad);
        if a.abs() <= half_fov_rad {
            kept += 1;
        } else {
            r.write(f32::NAN);
        }
    }
    kept
}

fn wrap_pi(a: f32) -> f32 {
    use core::f32::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sanitize(src: &[f32]) -> (Vec<f32>, usize) {
        let mut dst = vec![MaybeUninit::new(0.0f32); src.len()];
        let n = sanitize_into(src, &mut dst);
        // SAFETY: every element was initialised above.
        (dst.iter().map(|v| unsafe { v.assume_init() }).collect(), n)
    }

    #[test]
    fn nan_infinite_and_negative_depths_become_nan_and_are_counted() {
        let (out, n) = sanitize(&[
            1.0,
            f32::NAN,
            f32::INFINITY,
            -0.5,
            0.0,
            f32::NEG_INFINITY,
            4.9,
        ]);
        assert_eq!(n, 4);
        assert_eq!(out[0], 1.0);
        assert!(out[1].is_nan() && out[2].is_nan() && out[3].is_nan() && out[5].is_nan());
        assert_eq!(
            (out[4], out[6]),
            (0.0, 4.9),
            "zero is a no-return reading, not corrupt"
        );
    }

    #[test]
    fn a_frame_over_the_invalid_share_is_dropped_and_one_at_it_passes() {
        assert_eq!(check_invalid_share(5, 10, 0.5), Ok(()));
        assert_eq!(
            check_invalid_share(6, 10, 0.5),
            Err(DropReason::TooManyInvalid)
        );
        assert_eq!(
            check_invalid_share(0, 0, 0.5),
            Err(DropReason::TooManyInvalid)
        );
    }

    #[test]
    fn an_image_of_another_size_or_a_short_stride_is_dropped() {
        let cam = CameraIntrinsics {
            width: 320,
            height: 480,
            ..CameraIntrinsics::default()
        };
        assert_eq!(check_image_size(&cam, 640, 480), Err(DropReason::WrongSize));
        assert_eq!(check_image_size(&cam, 320, 480), Ok(()));
        assert_eq!(check_rgb_stride(959, 320), Err(DropReason::WrongSize));
        assert_eq!(check_rgb_stride(960, 320), Ok(()));
    }

    #[test]
    fn repeated_backward_and_future_stamps_are_dropped() {
        assert_eq!(check_stamp(None, 5, 10, 0), Ok(()));
        assert_eq!(
            check_stamp(Some(5), 5, 10, 0),
            Err(DropReason::NonMonotonic)
        );
        assert_eq!(
            check_stamp(Some(5), 4, 10, 0),
            Err(DropReason::NonMonotonic)
        );
        assert_eq!(
            check_stamp(Some(5), 16, 10, 5),
            Err(DropReason::FutureStamp)
        );
        assert_eq!(check_stamp(Some(5), 15, 10, 5), Ok(()));
    }

    #[test]
    fn an_odometry_step_faster_than_the_limit_is_a_jump() {
        let s = 1_000_000_000;
        assert_eq!(
            check_odom_step((0, [0.0; 3]), (s, [1.0, 0.0, 0.0]), 2.0, 0.0),
            Ok(())
        );
        assert_eq!(
            check_odom_step((0, [0.0; 3]), (s, [3.0, 0.0, 0.0]), 2.0, 0.0),
            Err(DropReason::PoseJump)
        );
        // Jitter: 8 cm in 1 ms is within the slack.
        assert_eq!(
            check_odom_step((0, [0.0; 3]), (1_000_000, [0.08, 0.0, 0.0]), 2.0, 0.1),
            Ok(())
        );
        assert_eq!(
            check_odom_step((0, [0.0; 3]), (s, [f64::NAN, 0.0, 0.0]), 2.0, 0.1),
            Err(DropReason::PoseJump)
        );
    }

    fn det(conf: f32, x0: u32, y0: u32, x1: u32, y1: u32) -> Detection {
        Detection {
            confidence: conf,
            x0_px: x0,
            y0_px: y0,
            x1_px: x1,
            y1_px: y1,
            ..Detection::default()
        }
    }

    #[test]
    fn detections_with_boxes_outside_the_image_or_bad_confidences_are_dropped_one_by_one() {
        let src = [
            det(0.9, 10, 10, 20, 20),
            det(0.9, 600, 10, 641, 20),
            det(f32::NAN, 10, 10, 20, 20),
            det(1.5, 10, 10, 20, 20),
            det(0.5, 30, 30, 30, 40),
            det(0.1, 0, 0, 640, 480),
        ];
        let mut out = Vec::new();
        let mut reasons = Vec::new();
        filter_detections(&src, 640, 480, &mut out, |r| reasons.push(r));
        assert_eq!(out, vec![src[0], src[5]]);
        assert_eq!(
            reasons,
            vec![
                DropReason::BoxOutsideImage,
                DropReason::BadConfidence,
                DropReason::BadConfidence,
                DropReason::BoxOutsideImage
            ]
        );
    }

    #[test]
    fn the_camera_sector_filter_keeps_only_beams_inside_the_field_of_view() {
        use core::f32::consts::PI;
        // 8 beams over the full circle starting at -π: -180, -135, ..., 135 degrees.
        let mut r = vec![MaybeUninit::new(1.0f32); 8];
        let kept = keep_camera_sector(&mut r, -PI, PI / 4.0, 79f32.to_radians() / 2.0);
        // SAFETY: initialised above.
        let out: Vec<f32> = r.iter().map(|v| unsafe { v.assume_init() }).collect();
        assert_eq!(kept, 1, "{out:?}");
        assert_eq!(out[4], 1.0, "the forward beam stays");
        assert!(out.iter().enumerate().all(|(i, v)| i == 4 || v.is_nan()));
    }

    #[test]
    fn counters_count_per_reason() {
        let mut c = DropCounters::default();
        c.note(DropReason::NoPose);
        c.note(DropReason::NoPose);
        c.note(DropReason::WrongSize);
        assert_eq!(c.get(DropReason::NoPose), 2);
        assert_eq!(c.total(), 3);
        assert_eq!(c.nonzero().count(), 2);
    }
}
