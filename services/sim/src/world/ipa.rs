//! IPA room-segmentation floor plans.
