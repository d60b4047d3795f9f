//! Cylinder plants (placeholder).
