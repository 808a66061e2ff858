//! Freeway maps as Waymo map features, and geometry on polylines.
