//! Freeway maps as Waymo map features, and geometry on polylines.

pub mod edges;
pub mod freeway;

pub use edges::{EdgeIndex, Projection};
pub use freeway::{Freeway, FreewaySpec, RampSpec};
