//! Freeway data: long trajectory sets (imported or synthesised) cut into scenarios.
//!
//! [`TrajectorySet`] is the hand-over format between the sources (I-24 MOTION import, the
//! built-in simulator, each after the noise model) and the I24-MSD scenario pipeline.

pub mod driving_stats;
pub mod pipeline;
pub mod stats;

pub use pipeline::{
    FilterSummary, PipelineConfig, Split, SplitConfig, build_scenarios, split_by_time, write_shards,
};
pub use stats::{DatasetStats, shifted_trajectory};

use crate::scenario::{MapFeature, ObjectState, ObjectType};
use serde::{Deserialize, Serialize};

/// One vehicle over a stretch of time on the shared 10 Hz grid of a [`TrajectorySet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawTrack {
    pub id: i32,
    pub object_type: ObjectType,
    /// Grid step (0.1 s units from `TrajectorySet::start_time`) of `states[0]`.
    pub first_step: usize,
    /// Consecutive 10 Hz states; gaps are invalid states.
    pub states: Vec<ObjectState>,
}

impl RawTrack {
    /// One past the last grid step covered.
    pub fn end_step(&self) -> usize {
        self.first_step + self.states.len()
    }

    /// State at grid step `step`, if covered and valid.
    pub fn state_at(&self, step: usize) -> Option<&ObjectState> {
        step.checked_sub(self.first_step)
            .and_then(|i| self.states.get(i))
            .filter(|s| s.valid)
    }
}

/// Many vehicles on one road over a long time, 10 Hz, metres in the map's frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySet {
    /// Where the data came from (file name, `synth-seed-7`, ...), used in scenario ids.
    pub name: String,
    /// Absolute time of grid step 0, seconds (epoch seconds for I-24 data).
    pub start_time: f64,
    /// The road: lane centres, road lines and road edges.
    pub map_features: Vec<MapFeature>,
    pub tracks: Vec<RawTrack>,
}

impl TrajectorySet {
    /// One past the last grid step covered by any track.
    pub fn end_step(&self) -> usize {
        self.tracks
            .iter()
            .map(RawTrack::end_step)
            .max()
            .unwrap_or(0)
    }
}

pub mod synth;
pub mod waves;
