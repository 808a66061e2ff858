//! What-if perturbations: wrap any policy and override one agent, e.g. brake hard at a chosen
//! time ([`Braking`]) or drive exactly its logged future ([`LogLeader`]); every other agent
//! keeps reacting through the wrapped policy, which sees the overridden poses in the trace.

use super::{BatchController, Controller, Policy, Pose, SimTrace};
use crate::error::Error;
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// Step of the rollout engine, seconds.
const DT: f64 = 0.1;

/// Make object `object_id` brake at `decel` m/s² from global step `from_step` until it stops,
/// then hold it still for `hold_steps` steps (0 = until the end of the rollout).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HardBrake {
    pub object_id: i32,
    pub from_step: usize,
    pub decel: f64,
    pub hold_steps: usize,
}

/// A policy with one agent overridden by a [`HardBrake`].
pub struct Braking<P> {
    pub inner: P,
    pub brake: HardBrake,
}

/// A policy with object `object_id` driving exactly its logged future: at every simulated step
/// where the log holds a valid state the agent is put at that logged pose; across a gap in the
/// log it keeps the velocity of its last two poses.
pub struct LogLeader<P> {
    pub inner: P,
    pub object_id: i32,
}

/// The per-rollout state of an override: replaces one agent's pose in the policy's output.
trait Override: Clone {
    fn apply(&mut self, trace: &SimTrace, next: Vec<Pose>) -> Vec<Pose>;
}

/// Slot (index into the sim agents) of object `id`, or a typed error naming it.
fn slot_of(scenario: &Scenario, agents: &[usize], id: i32) -> Result<usize, Error> {
    agents
        .iter()
        .position(|&a| scenario.tracks.get(a).is_some_and(|t| t.id == id))
        .ok_or_else(|| {
            Error::invalid(
                format!("what-if on scenario {}", scenario.id),
                format!("object {id} is not simulated (not valid at the current step)"),
            )
        })
}

/// Starts the wrapped policy's rollout(s) with the override `state` on top.
fn begin_one<'a, S: Override + 'a>(
    inner: &'a dyn Policy,
    scenario: &'a Scenario,
    agents: &[usize],
    seed: u64,
    state: S,
) -> Result<Box<dyn Controller + 'a>, Error> {
    Ok(Box::new(OverrideController {
        inner: inner.begin(scenario, agents, seed)?,
        state,
    }))
}

fn begin_many<'a, S: Override + 'a>(
    inner: &'a dyn Policy,
    scenario: &'a Scenario,
    agents: &[usize],
    seeds: &[u64],
    state: S,
) -> Result<Box<dyn BatchController + 'a>, Error> {
    Ok(Box::new(OverrideBatch {
        inner: inner.begin_batch(scenario, agents, seeds)?,
        states: vec![state; seeds.len()],
    }))
}

/// `Policy` for an override wrapper `$wrapper<P>` whose `state(scenario, agents)` checks the
/// override and starts its per-rollout state; the name is the wrapped policy's, `+$tag#id`.
macro_rules! override_policy {
    ($wrapper:ident, $tag:literal, |$me:ident| $id:expr) => {
        impl<P: Policy> Policy for $wrapper<P> {
            fn name(&self) -> String {
                let $me = self;
                format!("{}+{}#{}", self.inner.name(), $tag, $id)
            }

            fn begin<'a>(
                &'a self,
                scenario: &'a Scenario,
                agents: &[usize],
                seed: u64,
            ) -> Result<Box<dyn Controller + 'a>, Error> {
                let state = self.state(scenario, agents)?;
                begin_one(&self.inner, scenario, agents, seed, state)
            }

            fn preferred_batch(&self) -> usize {
                self.inner.preferred_batch()
            }

            fn begin_batch<'a>(
                &'a self,
                scenario: &'a Scenario,
                agents: &[usize],
                seeds: &[u64],
            ) -> Result<Box<dyn BatchController + 'a>, Error> {
                let state = self.state(scenario, agents)?;
                begin_many(&self.inner, scenario, agents, seeds, state)
            }
        }
    };
}

override_policy!(Braking, "brake", |b| b.brake.object_id);
override_policy!(LogLeader, "log", |l| l.object_id);

impl<P> Braking<P> {
    /// The override's state at the start of a rollout, after checking the brake.
    fn state(&self, scenario: &Scenario, agents: &[usize]) -> Result<BrakeState, Error> {
        let slot = slot_of(scenario, agents, self.brake.object_id)?;
        if !(self.brake.decel.is_finite() && self.brake.decel > 0.0) {
            return Err(Error::invalid(
                "what-if brake",
                format!(
                    "deceleration must be a positive number of m/s², got {}",
                    self.brake.decel
                ),
            ));
        }
        Ok(BrakeState {
            brake: self.brake,
            slot,
            speed: None,
            stopped_at: None,
        })
    }
}

impl<P> LogLeader<P> {
    fn state<'a>(&self, scenario: &'a Scenario, agents: &[usize]) -> Result<LogState<'a>, Error> {
        let slot = slot_of(scenario, agents, self.object_id)?;
        Ok(LogState {
            track: &scenario.tracks[agents[slot]],
            slot,
        })
    }
}

/// One rollout's brake.
#[derive(Debug, Clone)]
struct BrakeState {
    brake: HardBrake,
    slot: usize,
    /// Speed of the braking agent once the manoeuvre has started, m/s.
    speed: Option<f64>,
    stopped_at: Option<usize>,
}

/// One rollout's log override.
#[derive(Debug, Clone)]
struct LogState<'a> {
    track: &'a crate::scenario::Track,
    slot: usize,
}

struct OverrideController<'a, S> {
    inner: Box<dyn Controller + 'a>,
    state: S,
}

impl<S: Override> Controller for OverrideController<'_, S> {
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
        let next = self.inner.step(trace);
        self.state.apply(trace, next)
    }
}

struct OverrideBatch<'a, S> {
    inner: Box<dyn BatchController + 'a>,
    states: Vec<S>,
}

impl<S: Override> BatchController for OverrideBatch<'_, S> {
    fn step(&mut self, traces: &[SimTrace]) -> Vec<Vec<Pose>> {
        let next = self.inner.step(traces);
        next.into_iter()
            .zip(traces)
            .zip(&mut self.states)
            .map(|((n, t), s)| s.apply(t, n))
            .collect()
    }
}

impl Override for BrakeState {
    /// Replaces the braking agent's pose in `next` while the manoeuvre lasts.
    fn apply(&mut self, trace: &SimTrace, mut next: Vec<Pose>) -> Vec<Pose> {
        let t = trace.last_step() + 1;
        if t < self.brake.from_step || self.slot >= next.len() {
            return next;
        }
        let released = self
            .stopped_at
            .is_some_and(|s| self.brake.hold_steps > 0 && t > s + self.brake.hold_steps);
        if released {
            return next;
        }
        let poses = &trace.poses[self.slot];
        let here = poses[t - 1];
        let speed = *self.speed.get_or_insert_with(|| {
            let prev = poses[t.saturating_sub(2)];
            (here.position - prev.position).truncate().length() / DT
        });
        let v = (speed - self.brake.decel * DT).max(0.0);
        self.speed = Some(v);
        if v == 0.0 && self.stopped_at.is_none() {
            self.stopped_at = Some(t);
        }
        let dir = glam::DVec3::new(here.heading.cos(), here.heading.sin(), 0.0);
        next[self.slot] = Pose {
            position: here.position + dir * v * DT,
            heading: here.heading,
        };
        next
    }
}

impl Override for LogState<'_> {
    /// Puts the agent at its logged pose of the step being simulated.
    fn apply(&mut self, trace: &SimTrace, mut next: Vec<Pose>) -> Vec<Pose> {
        let t = trace.last_step() + 1;
        if self.slot >= next.len() {
            return next;
        }
        next[self.slot] = match self.track.valid_state(t) {
            Some(s) => Pose {
                position: s.center,
                heading: f64::from(s.heading),
            },
            None => {
                let poses = &trace.poses[self.slot];
                let (here, prev) = (poses[t - 1], poses[t.saturating_sub(2)]);
                Pose {
                    position: here.position * 2.0 - prev.position,
                    heading: here.heading,
                }
            }
        };
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{ObjectState, ObjectType, Track};
    use glam::{DVec3, Vec2, Vec3};

    /// Keeps every agent at its last velocity (enough to test the override).
    struct Cruise;
    impl Policy for Cruise {
        fn name(&self) -> String {
            "cruise".into()
        }
        fn begin<'a>(
            &'a self,
            _: &'a Scenario,
            _: &[usize],
            _: u64,
        ) -> Result<Box<dyn Controller + 'a>, Error> {
            Ok(Box::new(CruiseController))
        }
    }
    struct CruiseController;
    impl Controller for CruiseController {
        fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
            let t = trace.last_step();
            trace
                .poses
                .iter()
                .map(|p| Pose {
                    position: p[t].position * 2.0 - p[t - 1].position,
                    heading: p[t].heading,
                })
                .collect()
        }
    }

    fn scenario() -> Scenario {
        let track = |id: i32, x0: f64| {
            let states = (0..91)
                .map(|t| ObjectState {
                    center: DVec3::new(x0 + 2.0 * t as f64, 0.0, 0.0),
                    size: Vec3::new(4.5, 1.8, 1.5),
                    velocity: Vec2::new(20.0, 0.0),
                    valid: true,
                    ..Default::default()
                })
                .collect();
            Track::new(id, ObjectType::Vehicle, states)
        };
        let timestamps = (0..91).map(|t| t as f64 * 0.1).collect();
        let tracks = vec![track(1, 0.0), track(2, 50.0)];
        Scenario {
            sdc_track_index: Some(0),
            ..Scenario::new("whatif", timestamps, 10, tracks)
        }
    }

    #[test]
    fn braking_agent_stops_after_v_over_b_seconds_and_others_are_untouched() {
        let s = scenario();
        let p = Braking {
            inner: Cruise,
            brake: HardBrake {
                object_id: 2,
                from_step: 20,
                decel: 8.0,
                hold_steps: 0,
            },
        };
        // the 80 future steps 11..=90 after the current step 10
        let future = crate::rollout::rollout_once(&p, &s, &[0, 1], 0, 80).unwrap();
        let x = |a: usize, t: usize| future[a][t - 11].position.x;
        // before the manoeuvre it cruises at 20 m/s
        assert!((x(1, 19) - (50.0 + 38.0)).abs() < 1e-9);
        // 20 m/s at 8 m/s² stops within 2.5 s = 25 steps, then stands still
        assert!((x(1, 46) - x(1, 45)).abs() < 1e-12);
        assert!(x(1, 43) - x(1, 42) > 0.0);
        // braking distance ≈ v²/(2b) = 25 m (Euler: a little less)
        let dist = x(1, 60) - x(1, 19);
        assert!((dist - 25.0).abs() < 1.5, "{dist}");
        // the other agent keeps cruising through the wrapped policy
        assert!((x(0, 90) - 180.0).abs() < 1e-9);
    }

    #[test]
    fn unknown_object_or_bad_decel_is_an_error() {
        let s = scenario();
        let bad = |object_id, decel| Braking {
            inner: Cruise,
            brake: HardBrake {
                object_id,
                from_step: 20,
                decel,
                hold_steps: 0,
            },
        };
        assert!(bad(99, 5.0).begin(&s, &[0, 1], 0).is_err());
        assert!(bad(2, f64::NAN).begin(&s, &[0, 1], 0).is_err());
        assert!(bad(2, -1.0).begin(&s, &[0, 1], 0).is_err());
    }
    #[test]
    fn log_leader_replays_its_logged_future_and_others_keep_the_policy() {
        let mut s = scenario();
        // object 2 slows in the log: 2 m per step until step 10, then 0.1 m less per step
        // down to a stop; steps 20..=22 are missing from the log
        let mut x = 50.0 + 20.0;
        for t in 11..91 {
            x += (2.0 - 0.1 * (t - 10) as f64).max(0.0);
            s.tracks[1].states[t].center.x = x;
            s.tracks[1].states[t].heading = 0.01 * t as f32;
        }
        for t in 20..=22 {
            s.tracks[1].states[t].valid = false;
        }
        let p = LogLeader {
            inner: Cruise,
            object_id: 2,
        };
        assert_eq!(p.name(), "cruise+log#2");
        let agents = [0, 1];
        let single = crate::rollout::rollout_once(&p, &s, &agents, 3, 80).unwrap();
        let batch = crate::rollout::rollout_batch(&p, &s, &agents, &[3, 4], 80).unwrap();
        assert_eq!(batch[0], single);
        for (k, pose) in single[1].iter().enumerate() {
            let t = k + 11;
            match s.tracks[1].valid_state(t) {
                Some(st) => {
                    assert_eq!(pose.position, st.center, "step {t}");
                    assert_eq!(pose.heading, f64::from(st.heading), "step {t}");
                }
                // across the gap it keeps the velocity of its last two poses
                None => {
                    let (a, b) = (single[1][k - 1].position, single[1][k - 2].position);
                    assert!((pose.position - (a * 2.0 - b)).length() < 1e-9, "step {t}");
                    assert!(pose.position.x - a.x > 0.5, "still moving at step {t}");
                }
            }
        }
        // the leader stopped where the log stops it; the other agent cruised on at 20 m/s
        assert!((single[1][79].position.x - s.tracks[1].states[90].center.x).abs() < 1e-12);
        assert!((single[0][79].position.x - 180.0).abs() < 1e-9);
        let e = LogLeader {
            inner: Cruise,
            object_id: 99,
        }
        .begin(&s, &agents, 0)
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("object 99 is not simulated"), "{e}");
    }
}
