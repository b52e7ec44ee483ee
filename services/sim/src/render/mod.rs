//! Sensors rendered from the world: depth, RGB and instance images of a level pinhole camera,
//! planar LiDAR scans, and a simulated object detector with a noise model.
//!
//! The world is 2.5-D: walls are occupied (and unknown) floor-plan cells from the floor to the wall
//! height, objects are boxes over their footprint between their bottom and top heights. A camera
//! column is one horizontal ray (grid DDA for walls, slab tests for object footprints); every pixel
//! of the column then only intersects height intervals along that ray, so a 640×480 frame costs one
//! ray per column plus a few multiplications per pixel.

pub mod camera;
pub mod detector;
pub mod lidar;
pub mod raycast;

pub use camera::{CameraFrame, CameraModel, render_camera};
pub use detector::{DetectorConfig, detect};
pub use lidar::{LidarModel, render_scan};
