//! Seeded procedural floor plans.
