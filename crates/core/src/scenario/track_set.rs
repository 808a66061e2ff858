//! Long trajectory sets: many vehicles on one road over a long 10 Hz grid, and the cut from
//! them into a [`Track`] of one scenario.
//!
//! A [`RawTrack`] is a [`Track`] placed on the long grid: the same id, type and states, plus the
//! grid step of its first state. [`RawTrack::window`] cuts a scenario's [`Track`] out of it and
//! [`RawTrack::from_track`] places a track back on the grid.

use super::{MapFeature, ObjectState, ObjectType, Track};
use serde::{Deserialize, Serialize};
use std::ops::Range;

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
    /// `track` with its first state at grid step `first_step`.
    pub fn from_track(track: Track, first_step: usize) -> Self {
        RawTrack {
            id: track.id,
            object_type: track.object_type,
            first_step,
            states: track.states,
        }
    }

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

    /// The states at grid steps `steps`, invalid where not covered or not valid.
    pub fn window_states(&self, steps: Range<usize>) -> Vec<ObjectState> {
        steps
            .map(|st| {
                self.state_at(st)
                    .copied()
                    .unwrap_or_else(ObjectState::invalid)
            })
            .collect()
    }

    /// The scenario track over grid steps `steps` (its state 0 is grid step `steps.start`).
    pub fn window(&self, steps: Range<usize>) -> Track {
        Track {
            id: self.id,
            object_type: self.object_type,
            states: self.window_states(steps),
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn state(x: f64, valid: bool) -> ObjectState {
        ObjectState {
            center: DVec3::new(x, 0.0, 0.0),
            valid,
            ..Default::default()
        }
    }

    #[test]
    fn window_and_from_track_are_inverse_on_the_covered_steps() {
        let states = vec![state(1.0, true), state(2.0, false), state(3.0, true)];
        let track = Track::new(7, ObjectType::Vehicle, states);
        let raw = RawTrack::from_track(track.clone(), 5);
        assert_eq!(raw.end_step(), 8);
        assert_eq!(raw.state_at(5).map(|s| s.center.x), Some(1.0));
        assert!(raw.state_at(6).is_none());
        let back = raw.window(5..8);
        assert_eq!(back.id, 7);
        assert_eq!(back.states[0], track.states[0]);
        assert_eq!(back.states[1], ObjectState::invalid());
        assert_eq!(back.states[2], track.states[2]);
        let wider = raw.window(4..9);
        assert_eq!(wider.states.len(), 5);
        assert!(!wider.states[0].valid && !wider.states[4].valid);
    }
}
