//! IPA room-segmentation floor plans.

use std::path::Path;

use super::floorplan::{MapError, PlanWithRooms};

/// Loads an IPA floor plan (placeholder).
pub fn load(png: &Path) -> Result<PlanWithRooms, MapError> {
    Err(MapError::Invalid { path: png.display().to_string(), message: "not supported yet".into() })
}
