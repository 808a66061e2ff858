//! Freeway maps as Waymo map features, and geometry on polylines.

pub mod axis;
pub mod crop;
pub mod edges;
pub mod freeway;
pub mod lane_fit;

pub use axis::RoadAxis;
pub use edges::{EdgeIndex, Projection};
pub use freeway::{Freeway, FreewaySpec, RampSpec};
pub mod lanes;

pub use lanes::{LaneGeometry, LaneIndex, LaneProjection};
