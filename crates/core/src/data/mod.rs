//! Freeway data: long trajectory sets (imported or synthesised) cut into scenarios.
//!
//! [`TrajectorySet`] (in [`crate::scenario`]) is the hand-over format between the sources
//! (I-24 MOTION import, the built-in simulator, each after the noise model) and the I24-MSD
//! scenario pipeline.

pub mod driving_stats;
pub mod i24;
pub mod pipeline;
pub mod stats;

pub use pipeline::{
    FilterSummary, PipelineConfig, Split, SplitConfig, SplitFiles, build_scenarios, split_by_time,
    write_shards,
};
pub use stats::{DatasetStats, shifted_trajectory};

pub mod synth;
pub mod waves;
