//! `seeker map build`: a map from a CARMEN laser log through the bev_mapper scan update, written
//! as a PNG (free white, occupied black, unknown gray, north up).
//!
//! Scans are posed where the log put its laser (the corrected logs of `../shared/data/carmen`
//! carry corrected poses). The 67.2 m window recentres by whole tiles as the robot moves and
//! archives what leaves it, and the image stitches window and archive, so a building larger
//! than the window loses nothing.

use std::path::Path;

use ipc_types::{LaserScan, MsgHeader, Pose3};
use seeker_bev_mapper::{MapParams, Mapper, RobotPose, WholeMap};
use seeker_sensor_ingest::carmen::{self, CarmenError, CarmenLog, LaserRecord};
use seeker_sensor_ingest::replay::stamp_ns;

/// Options of [`build`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuildOptions {
    /// Longer ranges are treated as no return (the SICK scanners of these logs report their
    /// maximum, 50–81.9 m, for no return).
    pub range_max_m: f32,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self { range_max_m: 40.0 }
    }
}

/// What [`build`] made.
#[derive(Debug)]
pub struct Built {
    pub mapper: Mapper,
    /// Scans integrated.
    pub scans: usize,
    /// Scans the mapper refused (bad geometry, pose jumps).
    pub refused: usize,
}

/// Why a map could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapBuildError {
    /// The log could not be read.
    #[error(transparent)]
    Log(#[from] CarmenError),
    /// The log holds no laser scans.
    #[error("{0}: no laser scans")]
    NoScans(String),
    /// The PNG could not be written.
    #[error("{path}: {message}")]
    Png { path: String, message: String },
    /// The scans span more than [`MAX_MAP_CELLS`] (a corrupt pose far from the others).
    #[error("the map would be {width} x {height} cells, more than {MAX_MAP_CELLS}")]
    TooLarge { width: usize, height: usize },
}

/// Most cells [`whole_map`] builds: 16384² (819 m square at 5 cm), far more than a building,
/// far less than the terabytes one stray pose a million metres off would ask for.
pub const MAX_MAP_CELLS: usize = 1 << 28;

/// The planar laser pose as a wire pose (yaw about z, on the floor).
fn planar_pose(x: f64, y: f64, yaw: f64) -> Pose3 {
    Pose3 {
        x_m: x,
        y_m: y,
        z_m: 0.0,
        qw: (yaw / 2.0).cos(),
        qz: (yaw / 2.0).sin(),
        ..Pose3::default()
    }
}

fn scan_msg(seq: u64, l: &LaserRecord, opts: &BuildOptions) -> LaserScan {
    LaserScan {
        header: MsgHeader {
            seq,
            stamp_ns: stamp_ns(l.stamp_s),
            ..MsgHeader::default()
        },
        pose_world_sensor: planar_pose(l.x_m, l.y_m, l.theta_rad),
        angle_min_rad: LaserRecord::ANGLE_MIN_RAD,
        angle_increment_rad: l.angle_increment_rad(),
        range_min_m: 0.0,
        range_max_m: opts.range_max_m,
        count: l.ranges_m.len() as u32,
        _reserved: 0,
    }
}

/// Integrates every laser scan of `log` into a fresh map.
pub fn build(log: &CarmenLog, opts: &BuildOptions) -> Built {
    let mut mapper = Mapper::new(MapParams::default());
    let (mut scans, mut refused) = (0, 0);
    for (seq, l) in log.lasers().enumerate() {
        mapper.set_robot(RobotPose {
            x_m: l.x_m,
            y_m: l.y_m,
            z_m: 0.0,
            yaw_rad: l.theta_rad,
        });
        match mapper.on_scan(&scan_msg(seq as u64, l, opts), &l.ranges_m) {
            Ok(_) => scans += 1,
            Err(_) => refused += 1,
        }
    }
    Built {
        mapper,
        scans,
        refused,
    }
}

/// Reads the log at `path` and builds its map.
pub fn build_file(path: &Path, opts: &BuildOptions) -> Result<Built, MapBuildError> {
    let log = carmen::open(path)?;
    if log.lasers().next().is_none() {
        return Err(MapBuildError::NoScans(path.display().to_string()));
    }
    Ok(build(&log, opts))
}

/// The window and archive of `built` as one grid; refused when larger than [`MAX_MAP_CELLS`].
pub fn whole_map(built: &Built) -> Result<WholeMap, MapBuildError> {
    let (width, height) = built.mapper.map.whole_size();
    if width.saturating_mul(height) > MAX_MAP_CELLS {
        return Err(MapBuildError::TooLarge { width, height });
    }
    Ok(built.mapper.map.whole())
}

/// Writes `map` as an 8-bit gray PNG, row 0 = maximum y: free 255, occupied 0, unknown 128.
pub fn write_png(map: &WholeMap, path: &Path) -> Result<(), MapBuildError> {
    let err = |message: String| MapBuildError::Png {
        path: path.display().to_string(),
        message,
    };
    let mut px = Vec::with_capacity(map.width * map.height);
    for row in map.cells.chunks_exact(map.width).rev() {
        px.extend(row.iter().map(|&c| match c {
            WholeMap::FREE => 255u8,
            WholeMap::OCCUPIED => 0,
            _ => 128,
        }));
    }
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(
        std::io::BufWriter::new(file),
        map.width as u32,
        map.height as u32,
    );
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
    w.write_image_data(&px).map_err(|e| err(e.to_string()))
}
