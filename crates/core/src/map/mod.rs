//! Freeway maps as Waymo map features, and geometry on polylines.

pub mod lanes;

pub use lanes::{LaneGeometry, LaneIndex, LaneProjection};
