//! Topic names sensor_ingest reads and writes, and their QoS.

use seeker_runtime::Qos;

/// Raw depth frames (`DepthImage` + `[f32]`), unposed.
pub const RAW_DEPTH: &str = "raw/depth";
/// Raw RGB frames (`RgbImage` + `[u8]`), same seq and stamp as their depth frame.
pub const RAW_RGB: &str = "raw/rgb";
/// Raw instance masks (`InstanceMask` + `[u16]`).
pub const RAW_INSTANCES: &str = "raw/instances";
/// Raw detections (`Detections` + `[Detection]`).
pub const RAW_DETECTIONS: &str = "raw/detections";
/// Raw planar scans (`LaserScan` + `[f32]`), unposed.
pub const RAW_SCAN: &str = "raw/scan";
/// Raw odometry (`Odometry`): noisy pose of the base in the world.
pub const RAW_ODOM: &str = "raw/odom";

/// Validated, posed depth frames.
pub const SENSOR_DEPTH: &str = "sensor/depth";
/// Validated, posed RGB frames.
pub const SENSOR_RGB: &str = "sensor/rgb";
/// Validated instance masks.
pub const SENSOR_INSTANCES: &str = "sensor/instances";
/// Validated detections (bad ones removed).
pub const SENSOR_DETECTIONS: &str = "sensor/detections";
/// Validated, posed scans.
pub const SENSOR_SCAN: &str = "sensor/scan";
/// Validated odometry.
pub const SENSOR_ODOM: &str = "sensor/odom";

/// QoS of every sensor topic, with the publisher's first segment sized for `len` elements.
pub fn qos(len: usize) -> Qos {
    Qos::sized(len)
}
