//! ROS map_server maps.

use std::path::Path;

use super::floorplan::{FloorPlan, MapError};

/// Loads a map_server map (placeholder).
pub fn load(yaml: &Path) -> Result<FloorPlan, MapError> {
    Err(MapError::Invalid { path: yaml.display().to_string(), message: "not supported yet".into() })
}
