//! Constant-speed baseline: every agent keeps the velocity and heading of the last history step.

use super::{Controller, Policy, Pose, SimTrace};
use crate::error::Error;
use crate::scenario::{Presence, STEP_SECONDS, Scenario, Track};
use glam::{DVec2, DVec3};

/// Velocity at `step` (m/s): the logged velocity when present, else the position difference to
/// the previous valid step, else zero.
pub fn last_velocity(track: &Track, step: usize, timestamps: &[f64]) -> DVec2 {
    let Some(s) = track.valid_state(step) else {
        return DVec2::ZERO;
    };
    if s.present.has(Presence::VELOCITY_X) && s.present.has(Presence::VELOCITY_Y) {
        let v = s.velocity.as_dvec2();
        if v.is_finite() {
            return v;
        }
    }
    let Some(p) = step.checked_sub(1).and_then(|k| track.valid_state(k)) else {
        return DVec2::ZERO;
    };
    let dt = match (timestamps.get(step), timestamps.get(step - 1)) {
        (Some(a), Some(b)) if a - b > 1e-6 => a - b,
        _ => STEP_SECONDS,
    };
    let v = (s.center - p.center).truncate() / dt;
    if v.is_finite() { v } else { DVec2::ZERO }
}

/// The constant-speed (constant-velocity) policy.
#[derive(Debug, Clone, Copy, Default)]
pub struct ConstantSpeed;

struct Straight {
    start: Vec<(DVec3, DVec2, f64)>,
    current: usize,
}

impl Policy for ConstantSpeed {
    fn name(&self) -> String {
        "constant_speed".into()
    }

    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        _seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error> {
        let now = scenario.current_index;
        let start = agents
            .iter()
            .map(|&a| {
                let (track, s) = super::agent_at_current(scenario, a)?;
                let v = last_velocity(track, now, &scenario.timestamps);
                Ok((s.center, v, f64::from(s.heading)))
            })
            .collect::<Result<Vec<_>, Error>>()?;
        Ok(Box::new(Straight {
            start,
            current: now,
        }))
    }
}

impl Controller for Straight {
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
        let k = (trace.last_step() + 1).saturating_sub(self.current) as f64;
        self.start
            .iter()
            .map(|&(c, v, heading)| Pose {
                position: c + (v * (k * STEP_SECONDS)).extend(0.0),
                heading,
            })
            .collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::scenario::{ObjectState, ObjectType};
    use glam::{Vec2, Vec3};

    pub(crate) fn straight_scenario(speeds: &[(f64, bool)]) -> Scenario {
        let steps = 91;
        let tracks = speeds
            .iter()
            .enumerate()
            .map(|(i, &(v, with_velocity))| {
                let states = (0..steps)
                    .map(|t| {
                        let mut s = ObjectState {
                            center: DVec3::new(v * t as f64 * 0.1, 4.0 * i as f64, 0.5),
                            size: Vec3::new(4.5, 2.0, 1.5),
                            heading: 0.0,
                            velocity: Vec2::new(v as f32, 0.0),
                            valid: true,
                            present: Presence::ALL,
                        };
                        if !with_velocity {
                            s.present = Presence(Presence::ALL.0 & !Presence::VELOCITY_X);
                        }
                        s
                    })
                    .collect();
                Track::new(100 + i as i32, ObjectType::Vehicle, states)
            })
            .collect();
        let timestamps = (0..steps).map(|t| t as f64 * 0.1).collect();
        Scenario {
            sdc_track_index: Some(0),
            ..Scenario::new("straight", timestamps, 10, tracks)
        }
    }

    #[test]
    fn keeps_last_velocity_from_log_or_differences() {
        let sc = straight_scenario(&[(10.0, true), (5.0, false)]);
        let agents = sc.sim_agent_indices();
        // future steps 0..80 are scenario steps 11..=90
        let future = crate::rollout::rollout_once(&ConstantSpeed, &sc, &agents, 0, 80).unwrap();
        let end0 = future[0][79].position;
        let end1 = future[1][79].position;
        assert!((end0.x - 90.0).abs() < 1e-9, "{end0}");
        assert!((end1.x - 45.0).abs() < 1e-9, "{end1}");
        assert_eq!(end1.y, 4.0);
        assert_eq!(future[0][46].heading, 0.0);
    }
}
