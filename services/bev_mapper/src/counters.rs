//! What the mapper refused or clipped, by reason.

/// Why a whole frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// The payload length does not match the header's width × height (or beam count).
    #[error("payload has {got} elements, header promises {expected}")]
    SizeMismatch { expected: usize, got: usize },
    /// Intrinsics are zero, negative or non-finite, or the image is empty.
    #[error("invalid camera intrinsics or scan geometry")]
    BadGeometry,
    /// The sensor pose is non-finite or its quaternion is zero.
    #[error("invalid sensor pose")]
    BadPose,
    /// The pose moved faster than the robot can since the last accepted frame.
    #[error("pose jumped")]
    PoseJump,
}

/// Counts of dropped frames and clipped samples.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Counters {
    pub depth_frames: u64,
    pub scan_frames: u64,
    pub frames_size_mismatch: u64,
    pub frames_bad_geometry: u64,
    pub frames_bad_pose: u64,
    pub frames_pose_jump: u64,
    /// NaN depths or ranges (the conventional "no return"; counted, not warned about alone).
    pub samples_nan: u64,
    /// ±inf depths or ranges.
    pub samples_infinite: u64,
    /// Negative depths or ranges.
    pub samples_negative: u64,
    /// Finite samples outside the valid range.
    pub samples_out_of_range: u64,
    /// Points that fell outside the map window.
    pub points_outside_window: u64,
    pub recentres: u64,
}

impl Counters {
    /// Counts a dropped frame.
    pub fn count(&mut self, e: FrameError) {
        match e {
            FrameError::SizeMismatch { .. } => self.frames_size_mismatch += 1,
            FrameError::BadGeometry => self.frames_bad_geometry += 1,
            FrameError::BadPose => self.frames_bad_pose += 1,
            FrameError::PoseJump => self.frames_pose_jump += 1,
        }
    }

    /// Frames dropped for any reason.
    pub fn frames_dropped(&self) -> u64 {
        self.frames_size_mismatch
            + self.frames_bad_geometry
            + self.frames_bad_pose
            + self.frames_pose_jump
    }

    /// Samples that are malformed rather than merely out of range (inf, negative).
    pub fn samples_malformed(&self) -> u64 {
        self.samples_infinite + self.samples_negative
    }
}
