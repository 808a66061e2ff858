//! Pipeline options ([`PipelineConfig`]) and what a run removed and produced ([`FilterSummary`]).

use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::Range;

/// Options of [`super::build_scenarios`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipelineConfig {
    /// Steps per scenario (91 = 9.1 s at 10 Hz).
    pub steps: usize,
    /// The "now" step (10: 1 s of history).
    pub current_index: usize,
    /// Vehicles per scenario at most.
    pub max_agents: usize,
    /// Groups with fewer vehicles are not written.
    pub min_agents: usize,
    /// Steps between consecutive window starts.
    pub window_stride: usize,
    /// Tracks with fewer valid steps are removed as too short.
    pub min_valid_steps: usize,
    /// A lateral move of this many lane widths ...
    pub lateral_jump_lanes: f64,
    /// ... within this many metres along the road removes the track.
    pub lateral_jump_distance: f64,
    /// Lane width (m) for the lateral-jump rule.
    pub lane_width: f64,
    /// Points inserted between consecutive map polyline points.
    pub densify: usize,
    /// Tracks to predict per scenario at most (fully valid from the current step on).
    pub max_predict: usize,
    /// Metres along the road between neighbouring vehicles that split a group.
    pub group_gap: f64,
    /// Metres of map kept around the scenario's vehicles.
    pub map_margin: f64,
    /// Only place windows inside these grid steps (all steps when `None`).
    pub step_range: Option<Range<usize>>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            steps: 91,
            current_index: 10,
            max_agents: 32,
            min_agents: 1,
            window_stride: 91,
            min_valid_steps: 10,
            lateral_jump_lanes: 2.0,
            lateral_jump_distance: 15.0,
            lane_width: 3.66,
            densify: 10,
            max_predict: 8,
            group_gap: 120.0,
            map_margin: 40.0,
            step_range: None,
        }
    }
}

/// What the pipeline removed and produced.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FilterSummary {
    /// Tracks in the input.
    pub tracks_in: usize,
    /// Removed: fewer than `min_valid_steps` valid steps.
    pub too_short: usize,
    /// Removed: box entirely outside the road at every valid step.
    pub off_road: usize,
    /// Removed: crossed `lateral_jump_lanes` lanes within `lateral_jump_distance` metres.
    pub lateral_jump: usize,
    /// Tracks left after the track filters.
    pub tracks_kept: usize,
    /// Windows placed.
    pub windows: usize,
    /// Windows without any vehicle valid at the current step.
    pub empty_windows: usize,
    /// Vehicle-scenario pairs dropped because the box overlapped an earlier-listed one.
    pub overlapping: usize,
    /// Groups with fewer than `min_agents` vehicles, not written.
    pub small_groups: usize,
    pub scenarios: usize,
    /// Vehicles summed over the scenarios.
    pub vehicles_kept: usize,
    /// Tracks to predict summed over the scenarios.
    pub tracks_to_predict: usize,
    /// Valid states summed over the scenarios' tracks.
    pub valid_states: usize,
}

impl FilterSummary {
    /// Adds another summary's counts.
    pub fn merge(&mut self, o: &FilterSummary) {
        self.tracks_in += o.tracks_in;
        self.too_short += o.too_short;
        self.off_road += o.off_road;
        self.lateral_jump += o.lateral_jump;
        self.tracks_kept += o.tracks_kept;
        self.windows += o.windows;
        self.empty_windows += o.empty_windows;
        self.overlapping += o.overlapping;
        self.small_groups += o.small_groups;
        self.scenarios += o.scenarios;
        self.vehicles_kept += o.vehicles_kept;
        self.tracks_to_predict += o.tracks_to_predict;
        self.valid_states += o.valid_states;
    }

    fn rows(&self) -> [(&'static str, usize); 13] {
        [
            ("tracks in", self.tracks_in),
            ("removed: too short", self.too_short),
            ("removed: off road", self.off_road),
            ("removed: lateral jump", self.lateral_jump),
            ("tracks kept", self.tracks_kept),
            ("windows", self.windows),
            ("empty windows", self.empty_windows),
            ("dropped: overlapping", self.overlapping),
            ("groups below min agents", self.small_groups),
            ("scenarios", self.scenarios),
            ("vehicles kept", self.vehicles_kept),
            ("tracks to predict", self.tracks_to_predict),
            ("valid states", self.valid_states),
        ]
    }
}

impl fmt::Display for FilterSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (name, n) in self.rows() {
            writeln!(f, "  {name:<26}{n:>10}")?;
        }
        if self.scenarios > 0 {
            writeln!(
                f,
                "  {:<26}{:>10.1}",
                "vehicles per scenario",
                self.vehicles_kept as f64 / self.scenarios as f64
            )?;
        }
        Ok(())
    }
}
