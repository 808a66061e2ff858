//! The I24-MSD scenario pipeline (docs/data.md §2): long 10 Hz trajectory sets → filtered
//! Waymo-format scenarios of 91 steps with up to 32 interacting vehicles, split by time into
//! train / val / test and written as TFRecord shards.
//!
//! Track filters (whole tracks): too short, entirely off the road (grazing ones stay), steep
//! lateral jumps. Per scenario: vehicles valid at the current step are grouped along the road
//! into connected stretches of at most `max_agents`; overlapping pairs drop the later-listed
//! vehicle; the map is cropped around the vehicles and densified.
//!
//! Files: [`config`] (options, summary), [`filters`] (whole-track filters), [`cut`] (windows,
//! groups, one scenario), [`split`] (train / val / test by time), [`shards`] (TFRecord files);
//! the map crop is [`crate::map::crop`].

pub mod config;
pub mod cut;
pub mod filters;
pub mod shards;
pub mod split;

pub use config::{FilterSummary, PipelineConfig};
pub use cut::{build_scenarios, build_scenarios_with};
pub use shards::write_shards;
pub use split::{
    SPLIT_CYCLE_BLOCKS, Split, SplitConfig, SplitFiles, SplitScenarios, build_split_scenarios,
    split_by_time,
};

#[cfg(test)]
mod tests;
