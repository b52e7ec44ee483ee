//! The mapping parameters of thesis §C.2 / §C.7, in one place.

/// Geometry and thresholds of the global map and its inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapParams {
    /// Cell edge (§C.2: 0.05 m).
    pub resolution_m: f64,
    /// Cells per side of the global window (§C.2: 1344 = 67.2 m). A multiple of `tile_cells`.
    pub size_cells: usize,
    /// Edge of one archive tile; the window moves by whole tiles when it recentres.
    pub tile_cells: usize,
    /// Valid depth range (§C.2: [0.51, 4.9] m).
    pub depth_min_m: f32,
    pub depth_max_m: f32,
    /// Floor band top above h₀ (§C.2: z < h₀ + 0.2 m is floor, above it obstacle).
    pub floor_band_m: f32,
    /// Obstacle band top above h₀ (§C.2: z < 1.5 m).
    pub obstacle_top_m: f32,
    /// Depth-column completion: foreground must be farther than this (§C.2: 0.58 m) ...
    pub column_foreground_min_m: f32,
    /// ... and closer than the pixel below by more than this (§C.2: 0.08 m).
    pub column_jump_m: f32,
    /// Near-field floor completion bearing bin (§C.2: 3°).
    pub near_bin_deg: f32,
    /// Near-field floor completion reach (§C.2: 2.0 m).
    pub near_max_m: f32,
    /// LiDAR obstacle band relative to the robot's floor (§C.7: [−0.4, 1.2] m).
    pub scan_band_min_m: f32,
    pub scan_band_max_m: f32,
    /// Keep only LiDAR beams within this horizontal sector around the heading (§C.7: the 79°
    /// camera-facing sector); 0 keeps all beams.
    pub scan_sector_deg: f32,
    /// LiDAR beams outside this sector around the heading still mark their obstacles but explore
    /// no cells; 0 lets every kept beam explore. Set to the camera's field of view, the explored
    /// layer (and so the frontiers) follows what the camera has looked at, as the thesis' BEV
    /// does with its 79° camera-facing sector (§C.7), while obstacles all around stay mapped.
    pub scan_explore_sector_deg: f32,
    /// Robot footprint radius: obstacles are dilated by it before frontier masking (§C.7).
    pub robot_radius_m: f64,
    /// Fastest plausible sensor motion; a pose implying more is a jump and the frame is dropped.
    pub max_speed_mps: f64,
    /// Distance always allowed between consecutive poses (timestamp jitter, first frames).
    pub jump_slack_m: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            size_cells: 1344,
            tile_cells: 224,
            depth_min_m: 0.51,
            depth_max_m: 4.9,
            floor_band_m: 0.2,
            obstacle_top_m: 1.5,
            column_foreground_min_m: 0.58,
            column_jump_m: 0.08,
            near_bin_deg: 3.0,
            near_max_m: 2.0,
            scan_band_min_m: -0.4,
            scan_band_max_m: 1.2,
            scan_sector_deg: 0.0,
            scan_explore_sector_deg: 0.0,
            robot_radius_m: 0.2,
            max_speed_mps: 3.0,
            jump_slack_m: 0.25,
        }
    }
}

impl MapParams {
    /// Window edge in metres.
    pub fn size_m(&self) -> f64 {
        self.size_cells as f64 * self.resolution_m
    }
}
