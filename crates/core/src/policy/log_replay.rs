//! Log replay: every agent follows its logged future; where the log has a gap the agent holds
//! its last pose. The realism ceiling a learned policy is compared against.

use super::{Controller, Policy, Pose, SimTrace};
use crate::error::Error;
use crate::scenario::Scenario;

/// Replays the logged trajectories.
#[derive(Debug, Clone, Copy, Default)]
pub struct LogReplay;

struct Replay<'a> {
    scenario: &'a Scenario,
    agents: Vec<usize>,
}

impl Policy for LogReplay {
    fn name(&self) -> String {
        "log_replay".into()
    }

    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        _seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error> {
        if let Some(&bad) = agents.iter().find(|&&a| a >= scenario.tracks.len()) {
            return Err(Error::invalid(
                format!("scenario {}", scenario.id),
                format!("track index {bad} out of range"),
            ));
        }
        Ok(Box::new(Replay {
            scenario,
            agents: agents.to_vec(),
        }))
    }
}

impl Controller for Replay<'_> {
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
        let t = trace.last_step() + 1;
        self.agents
            .iter()
            .enumerate()
            .map(|(i, &a)| match self.scenario.tracks[a].valid_state(t) {
                Some(s) => Pose {
                    position: s.center,
                    heading: f64::from(s.heading),
                },
                None => trace.poses[i][t - 1],
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{ObjectState, ObjectType, Track};
    use glam::DVec3;

    #[test]
    fn replays_the_log_and_holds_across_gaps() {
        let states = (0..20)
            .map(|t| ObjectState {
                center: DVec3::new(t as f64, 1.0, 0.0),
                valid: !(14..16).contains(&t),
                ..Default::default()
            })
            .collect();
        let timestamps = (0..20).map(|t| t as f64 * 0.1).collect();
        let s = Scenario {
            sdc_track_index: Some(0),
            ..Scenario::new(
                "replay",
                timestamps,
                10,
                vec![Track::new(3, ObjectType::Vehicle, states)],
            )
        };
        let mut trace = SimTrace::from_history(&s, &[0]);
        let mut c = LogReplay.begin(&s, &[0], 1).unwrap();
        for _ in 11..20 {
            let next = c.step(&trace);
            trace.push(&next);
        }
        let xs: Vec<f64> = trace.poses[0].iter().map(|p| p.position.x).collect();
        assert_eq!(
            &xs[11..20],
            &[11.0, 12.0, 13.0, 13.0, 13.0, 16.0, 17.0, 18.0, 19.0]
        );
    }
}
