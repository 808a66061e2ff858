//! The rollout engine: N seeded rollouts × 80 steps of a policy, and submission output.
//!
//! Every agent valid at the scenario's current step is simulated (WOSAC §2). Rollout `i` gets
//! the seed [`rollout_seed`]`(base, i)`, so results do not depend on scheduling; with the
//! `parallel` feature the rollouts run on rayon's pool.

mod writer;

pub use writer::{SubmissionFormat, SubmissionWriter, read_rollouts_tfrecord};

use crate::error::Error;
use crate::policy::{Policy, Pose, SimTrace};
use crate::scenario::Scenario;
use crate::submission::{JointScene, ScenarioRollouts, SimulatedTrajectory};

/// WOSAC's rollout count and horizon.
pub const DEFAULT_ROLLOUTS: usize = 32;
pub const DEFAULT_STEPS: usize = 80;
/// Most rollouts per scenario (all are held in memory at once).
pub const MAX_ROLLOUTS: usize = 1024;
/// Most simulated steps per rollout (10 minutes at 10 Hz).
pub const MAX_STEPS: usize = 6000;

/// How many rollouts of how many steps, from which base seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RolloutConfig {
    pub rollouts: usize,
    pub steps: usize,
    pub seed: u64,
}

impl RolloutConfig {
    /// Rollouts and steps within 1..=[`MAX_ROLLOUTS`] and 1..=[`MAX_STEPS`].
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v, max) in [
            ("rollouts", self.rollouts, MAX_ROLLOUTS),
            ("steps", self.steps, MAX_STEPS),
        ] {
            if v == 0 || v > max {
                return Err(Error::invalid(
                    "rollout config",
                    format!("{name} = {v} is outside 1..={max}"),
                ));
            }
        }
        Ok(())
    }
}

impl Default for RolloutConfig {
    fn default() -> Self {
        RolloutConfig {
            rollouts: DEFAULT_ROLLOUTS,
            steps: DEFAULT_STEPS,
            seed: 0,
        }
    }
}

/// Seed of rollout `index` ([`crate::rng::nth_seed`]: distinct, well-mixed streams).
pub fn rollout_seed(base: u64, index: usize) -> u64 {
    crate::rng::nth_seed(base, index as u64)
}

/// The simulated futures of one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollouts {
    pub scenario_id: String,
    /// Track indices of the sim agents, in scenario order.
    pub agents: Vec<usize>,
    /// Object ids of the sim agents.
    pub object_ids: Vec<i32>,
    /// `[rollout][agent][step]` poses for global steps `current + 1 ..= current + steps`.
    pub poses: Vec<Vec<Vec<Pose>>>,
}

impl Rollouts {
    /// Number of rollouts.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no rollouts.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// WOSAC's per-scenario message: one joint scene per rollout, float32, headings wrapped.
    pub fn to_scenario_rollouts(&self) -> ScenarioRollouts {
        ScenarioRollouts {
            scenario_id: self.scenario_id.clone(),
            joint_scenes: self
                .poses
                .iter()
                .map(|agents| JointScene {
                    trajectories: agents
                        .iter()
                        .zip(&self.object_ids)
                        .map(|(steps, &id)| SimulatedTrajectory {
                            object_id: id,
                            x: steps.iter().map(|p| p.position.x as f32).collect(),
                            y: steps.iter().map(|p| p.position.y as f32).collect(),
                            z: steps.iter().map(|p| p.position.z as f32).collect(),
                            heading: steps
                                .iter()
                                .map(|p| crate::geometry::wrap_angle_incl_pi(p.heading) as f32)
                                .collect(),
                            ..Default::default()
                        })
                        .collect(),
                })
                .collect(),
        }
    }
}

/// Runs `cfg.rollouts` rollouts of `policy` on `scenario`.
pub fn run(
    policy: &dyn Policy,
    scenario: &Scenario,
    cfg: &RolloutConfig,
) -> Result<Rollouts, Error> {
    run_with_progress(policy, scenario, cfg, &|| {})
}

/// [`run`], calling `done` after each finished rollout (from any thread).
pub fn run_with_progress(
    policy: &dyn Policy,
    scenario: &Scenario,
    cfg: &RolloutConfig,
    done: &(dyn Fn() + Sync),
) -> Result<Rollouts, Error> {
    cfg.validate()?;
    if scenario.current_index >= scenario.num_steps() {
        return Err(Error::invalid(
            format!("scenario {}", scenario.id),
            format!(
                "current index {} is past its {} steps",
                scenario.current_index,
                scenario.num_steps()
            ),
        ));
    }
    let agents = scenario.sim_agent_indices();
    let batch = policy.preferred_batch().max(1);
    if batch > 1 {
        // batches of at most `batch` rollouts, enough of them to keep every thread busy
        #[cfg(feature = "parallel")]
        let threads = rayon::current_num_threads().max(1);
        #[cfg(not(feature = "parallel"))]
        let threads = 1;
        let size = batch.min(cfg.rollouts.div_ceil(threads)).max(1);
        let starts: Vec<usize> = (0..cfg.rollouts).step_by(size).collect();
        let chunk = |&start: &usize| {
            let seeds: Vec<u64> = (start..(start + size).min(cfg.rollouts))
                .map(|i| rollout_seed(cfg.seed, i))
                .collect();
            let r = rollout_batch(policy, scenario, &agents, &seeds, cfg.steps);
            seeds.iter().for_each(|_| done());
            r
        };
        #[cfg(feature = "parallel")]
        let parts: Result<Vec<_>, Error> = {
            use rayon::prelude::*;
            starts.par_iter().map(chunk).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let parts: Result<Vec<_>, Error> = starts.iter().map(chunk).collect();
        return Ok(Rollouts {
            scenario_id: scenario.id.clone(),
            object_ids: agents.iter().map(|&a| scenario.tracks[a].id).collect(),
            agents,
            poses: parts?.into_iter().flatten().collect(),
        });
    }
    let one = |i: usize| {
        let r = rollout_once(
            policy,
            scenario,
            &agents,
            rollout_seed(cfg.seed, i),
            cfg.steps,
        );
        done();
        r
    };
    #[cfg(feature = "parallel")]
    let poses: Result<Vec<_>, Error> = {
        use rayon::prelude::*;
        (0..cfg.rollouts).into_par_iter().map(one).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let poses: Result<Vec<_>, Error> = (0..cfg.rollouts).map(one).collect();
    Ok(Rollouts {
        scenario_id: scenario.id.clone(),
        object_ids: agents.iter().map(|&a| scenario.tracks[a].id).collect(),
        agents,
        poses: poses?,
    })
}

/// One closed-loop rollout: `[agent][step]` future poses.
pub fn rollout_once(
    policy: &dyn Policy,
    scenario: &Scenario,
    agents: &[usize],
    seed: u64,
    steps: usize,
) -> Result<Vec<Vec<Pose>>, Error> {
    let mut controller = policy.begin(scenario, agents, seed)?;
    let mut trace = new_trace(scenario, agents, steps);
    for k in 0..steps {
        let next = controller.step(&trace);
        check_poses(policy, scenario, agents, &next, k)?;
        trace.push(&next);
    }
    Ok(future_of(scenario, trace))
}

/// Rollouts of several seeds stepped together through [`Policy::begin_batch`]:
/// `[rollout][agent][step]` future poses.
pub fn rollout_batch(
    policy: &dyn Policy,
    scenario: &Scenario,
    agents: &[usize],
    seeds: &[u64],
    steps: usize,
) -> Result<Vec<Vec<Vec<Pose>>>, Error> {
    let mut controller = policy.begin_batch(scenario, agents, seeds)?;
    let mut traces: Vec<SimTrace> = seeds
        .iter()
        .map(|_| new_trace(scenario, agents, steps))
        .collect();
    for k in 0..steps {
        let next = controller.step(&traces);
        if next.len() != seeds.len() {
            return Err(Error::invalid(
                format!("policy {}", policy.name()),
                format!(
                    "stepped {} rollouts of a batch of {}",
                    next.len(),
                    seeds.len()
                ),
            ));
        }
        for (trace, poses) in traces.iter_mut().zip(&next) {
            check_poses(policy, scenario, agents, poses, k)?;
            trace.push(poses);
        }
    }
    Ok(traces.into_iter().map(|t| future_of(scenario, t)).collect())
}

fn new_trace(scenario: &Scenario, agents: &[usize], steps: usize) -> SimTrace {
    let mut trace = SimTrace::from_history(scenario, agents);
    trace.poses.iter_mut().for_each(|p| p.reserve(steps));
    trace.valid.iter_mut().for_each(|v| v.reserve(steps));
    trace
}

fn future_of(scenario: &Scenario, trace: SimTrace) -> Vec<Vec<Pose>> {
    let from = scenario.current_index + 1;
    trace
        .poses
        .into_iter()
        .map(|p| p[from..].to_vec())
        .collect()
}

/// One pose per agent, all finite.
fn check_poses(
    policy: &dyn Policy,
    scenario: &Scenario,
    agents: &[usize],
    next: &[Pose],
    k: usize,
) -> Result<(), Error> {
    if next.len() != agents.len() {
        return Err(Error::invalid(
            format!("policy {}", policy.name()),
            format!("returned {} poses for {} agents", next.len(), agents.len()),
        ));
    }
    if let Some((i, _)) = next
        .iter()
        .enumerate()
        .find(|(_, p)| !(p.position.is_finite() && p.heading.is_finite()))
    {
        return Err(Error::invalid(
            format!("policy {}", policy.name()),
            format!(
                "non-finite pose for object {} at future step {} of scenario {}",
                scenario.tracks[agents[i]].id,
                k + 1,
                scenario.id
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::constant_speed::tests::straight_scenario;
    use crate::policy::{ConstantSpeed, Controller};

    #[test]
    fn seeds_are_distinct_and_stable() {
        let s: Vec<u64> = (0..1000).map(|i| rollout_seed(42, i)).collect();
        let mut d = s.clone();
        d.sort_unstable();
        d.dedup();
        assert_eq!(d.len(), 1000);
        assert_eq!(rollout_seed(42, 3), s[3]);
        assert_ne!(rollout_seed(43, 3), s[3]);
    }

    #[test]
    fn constant_speed_rollouts_have_the_wosac_shape() {
        let sc = straight_scenario(&[(10.0, true), (0.0, true), (3.0, false)]);
        let r = run(&ConstantSpeed, &sc, &RolloutConfig::default()).unwrap();
        assert_eq!(r.len(), 32);
        assert_eq!(r.object_ids, vec![100, 101, 102]);
        let sr = r.to_scenario_rollouts();
        assert_eq!(sr.joint_scenes.len(), 32);
        for scene in &sr.joint_scenes {
            assert_eq!(scene.trajectories.len(), 3);
            for t in &scene.trajectories {
                assert_eq!(t.num_steps(), Some(80));
            }
            assert!((scene.trajectories[0].x[79] - 90.0).abs() < 1e-4);
        }
    }

    /// A policy whose controller misbehaves in a chosen way.
    struct Broken(bool);
    struct BrokenController(bool, usize);
    impl Policy for Broken {
        fn name(&self) -> String {
            "broken".into()
        }
        fn begin<'a>(
            &'a self,
            _: &'a Scenario,
            agents: &[usize],
            _: u64,
        ) -> Result<Box<dyn Controller + 'a>, Error> {
            Ok(Box::new(BrokenController(self.0, agents.len())))
        }
    }
    impl Controller for BrokenController {
        fn step(&mut self, _: &SimTrace) -> Vec<Pose> {
            if self.0 {
                vec![Pose::default(); self.1 + 1]
            } else {
                let mut p = vec![Pose::default(); self.1];
                p[0].heading = f64::NAN;
                p
            }
        }
    }

    #[test]
    fn bad_policy_output_is_a_typed_error() {
        let sc = straight_scenario(&[(1.0, true), (1.0, true)]);
        let cfg = RolloutConfig::default();
        let e = run(&Broken(true), &sc, &cfg).unwrap_err().to_string();
        assert!(e.contains("returned 3 poses for 2 agents"), "{e}");
        let e = run(&Broken(false), &sc, &cfg).unwrap_err().to_string();
        assert!(e.contains("non-finite pose for object 100"), "{e}");
        let huge = RolloutConfig {
            rollouts: 100_000_000,
            ..cfg
        };
        let e = run(&Broken(false), &sc, &huge).unwrap_err().to_string();
        assert!(
            e.contains("rollouts = 100000000 is outside 1..=1024"),
            "{e}"
        );
    }
}
