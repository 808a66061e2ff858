//! Policies decide the next pose of every simulated agent, one 0.1 s step at a time.
//!
//! A [`Policy`] is shared, immutable configuration (parameters, a trained model); for every
//! rollout it hands out a [`Controller`] that may keep per-rollout state (an RNG, a token
//! buffer, cached attention keys). The rollout engine owns the [`SimTrace`].

#[cfg(feature = "calibrate")]
pub mod calibrate;
pub mod constant_speed;
pub mod idm;
pub mod log_replay;
pub mod ngram;
pub mod registry;
pub mod token_replay;

pub use constant_speed::ConstantSpeed;
pub use idm::{IdmParams, IdmPolicy, PositionUpdate};
pub use log_replay::LogReplay;
pub use ngram::TokenNgram;
pub use registry::{PolicyEntry, PolicyError, PolicyRegistry};
pub use token_replay::TokenizedLog;

use crate::error::Error;
pub use crate::geometry::Pose;
use crate::scenario::Scenario;

/// Poses of the simulated agents for global steps `0..=last_step()`: logged history up to the
/// scenario's current index, then whatever the controller produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SimTrace {
    /// Track indices (into `Scenario::tracks`) of the simulated agents, in output order.
    pub agents: Vec<usize>,
    /// `[agent][step]` poses.
    pub poses: Vec<Vec<Pose>>,
    /// `[agent][step]`: logged validity in the history, `true` for simulated steps.
    pub valid: Vec<Vec<bool>>,
}

impl SimTrace {
    /// The logged history (steps `0..=current_index`) of the given agents.
    pub fn from_history(scenario: &Scenario, agents: &[usize]) -> Self {
        let upto = scenario.current_index;
        let mut poses = Vec::with_capacity(agents.len());
        let mut valid = Vec::with_capacity(agents.len());
        for &a in agents {
            let states = &scenario.tracks[a].states;
            poses.push(
                (0..=upto)
                    .map(|t| {
                        states.get(t).map_or(Pose::default(), |s| Pose {
                            position: s.center,
                            heading: f64::from(s.heading),
                        })
                    })
                    .collect(),
            );
            valid.push(
                (0..=upto)
                    .map(|t| states.get(t).is_some_and(|s| s.valid))
                    .collect(),
            );
        }
        SimTrace {
            agents: agents.to_vec(),
            poses,
            valid,
        }
    }

    /// Index of the newest step in the trace.
    pub fn last_step(&self) -> usize {
        self.poses.first().map_or(0, |p| p.len().saturating_sub(1))
    }

    /// Appends one simulated step (one pose per agent, in `agents` order).
    pub fn push(&mut self, next: &[Pose]) {
        assert_eq!(next.len(), self.agents.len(), "one pose per agent");
        for (i, p) in next.iter().enumerate() {
            self.poses[i].push(*p);
            self.valid[i].push(true);
        }
    }
}

/// The track of sim agent `a` (a track index) and its state at the current step, or a typed
/// error when the index is out of range or the object is not observed then.
pub fn agent_at_current(
    scenario: &Scenario,
    a: usize,
) -> Result<(&crate::scenario::Track, &crate::scenario::ObjectState), Error> {
    let now = scenario.current_index;
    let track = scenario
        .tracks
        .get(a)
        .ok_or_else(|| Error::invalid("sim agents", format!("track index {a} out of range")))?;
    let state = track.valid_state(now).ok_or_else(|| {
        Error::invalid(
            format!("scenario {}", scenario.id),
            format!("object {} is not valid at step {now}", track.id),
        )
    })?;
    Ok((track, state))
}

/// A way of driving agents (log replay, constant speed, IDM, SMART, ...).
pub trait Policy: Sync {
    /// Short name used in reports and submissions (e.g. `idm`, `smart-ls`).
    fn name(&self) -> String;

    /// Starts one rollout of `agents` (track indices valid at the current step) in `scenario`;
    /// `seed` makes stochastic policies reproducible per rollout.
    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error>;

    /// Rollouts this policy runs best as one batch (a network evaluates them in one pass);
    /// 1 means each on its own.
    fn preferred_batch(&self) -> usize {
        1
    }

    /// Starts one rollout per seed, stepped together. Rollout r must be the rollout that
    /// [`Policy::begin`] gives for `seeds[r]` (up to float rounding where a batch evaluates
    /// differently); the default steps per-rollout controllers one after another.
    fn begin_batch<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        seeds: &[u64],
    ) -> Result<Box<dyn BatchController + 'a>, Error> {
        let each = seeds
            .iter()
            .map(|&s| self.begin(scenario, agents, s))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Box::new(EachController(each)))
    }
}

/// A box of, or a reference to, a policy is that policy.
macro_rules! forward_policy {
    ($($wrapper:ty),*) => {$(
        impl<P: Policy + ?Sized> Policy for $wrapper {
            fn name(&self) -> String {
                (**self).name()
            }

            fn begin<'a>(
                &'a self,
                scenario: &'a Scenario,
                agents: &[usize],
                seed: u64,
            ) -> Result<Box<dyn Controller + 'a>, Error> {
                (**self).begin(scenario, agents, seed)
            }

            fn preferred_batch(&self) -> usize {
                (**self).preferred_batch()
            }

            fn begin_batch<'a>(
                &'a self,
                scenario: &'a Scenario,
                agents: &[usize],
                seeds: &[u64],
            ) -> Result<Box<dyn BatchController + 'a>, Error> {
                (**self).begin_batch(scenario, agents, seeds)
            }
        }
    )*};
}

forward_policy!(Box<P>, &P);

/// Per-rollout driver handed out by a [`Policy`].
pub trait Controller {
    /// Poses of every agent (in `trace.agents` order) for global step `trace.last_step() + 1`.
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose>;
}

/// Driver of several rollouts stepped together ([`Policy::begin_batch`]).
pub trait BatchController {
    /// Next poses of every rollout: `traces[r]` is rollout r's trace, the result `[r][agent]`.
    fn step(&mut self, traces: &[SimTrace]) -> Vec<Vec<Pose>>;
}

/// Per-rollout controllers stepped one after another (the default batch).
pub struct EachController<'a>(pub Vec<Box<dyn Controller + 'a>>);

impl BatchController for EachController<'_> {
    fn step(&mut self, traces: &[SimTrace]) -> Vec<Vec<Pose>> {
        self.0
            .iter_mut()
            .zip(traces)
            .map(|(c, t)| c.step(t))
            .collect()
    }
}

pub mod whatif;
