//! Submission checks (wosac.md §2, the official `submission_specs` rules): every problem of a
//! scenario's rollouts is listed, not just the first.

use crate::scenario::Scenario;
use crate::submission::ScenarioRollouts;
use std::fmt;

/// Number of joint rollouts the challenge requires per scenario.
pub const CHALLENGE_ROLLOUTS: usize = 32;

/// How strictly to check rollouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ValidationMode {
    /// The challenge rules: exactly 32 joint scenes.
    #[default]
    Strict,
    /// Any number of joint scenes ≥ 1 (quick evaluations, the browser).
    Lenient,
}

/// One thing wrong with a submission. `scene` is the joint-scene index.
#[derive(Debug, Clone, PartialEq)]
pub enum SubmissionProblem {
    MissingScenarioId,
    ScenarioIdMismatch {
        expected: String,
        found: String,
    },
    WrongRolloutCount {
        expected: String,
        found: usize,
    },
    WrongStepCount {
        scene: usize,
        object_id: i32,
        field: &'static str,
        expected: usize,
        found: usize,
    },
    NotASimAgent {
        scene: usize,
        object_id: i32,
    },
    MissingAgent {
        scene: usize,
        object_id: i32,
    },
    DuplicateAgent {
        scene: usize,
        object_id: i32,
    },
    NonFinite {
        scene: usize,
        object_id: i32,
        field: &'static str,
        step: usize,
        value: f32,
    },
}

impl fmt::Display for SubmissionProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use SubmissionProblem::*;
        match self {
            MissingScenarioId => write!(f, "scenario_id is not set"),
            ScenarioIdMismatch { expected, found } => {
                write!(f, "scenario_id is {found:?}, the scenario is {expected:?}")
            }
            WrongRolloutCount { expected, found } => {
                write!(f, "{found} joint scenes, expected {expected}")
            }
            WrongStepCount {
                scene,
                object_id,
                field,
                expected,
                found,
            } => write!(
                f,
                "joint scene {scene}, object {object_id}: {field} has {found} steps, expected {expected}"
            ),
            NotASimAgent { scene, object_id } => write!(
                f,
                "joint scene {scene}: object {object_id} is not a sim agent (not valid at the current step)"
            ),
            MissingAgent { scene, object_id } => {
                write!(f, "joint scene {scene}: sim agent {object_id} is missing")
            }
            DuplicateAgent { scene, object_id } => {
                write!(
                    f,
                    "joint scene {scene}: object {object_id} appears more than once"
                )
            }
            NonFinite {
                scene,
                object_id,
                field,
                step,
                value,
            } => write!(
                f,
                "joint scene {scene}, object {object_id}: {field}[{step}] is {value}"
            ),
        }
    }
}

/// Every problem found in one scenario's rollouts.
#[derive(Debug, Clone, PartialEq)]
pub struct SubmissionErrors {
    pub scenario_id: String,
    pub problems: Vec<SubmissionProblem>,
}

impl fmt::Display for SubmissionErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 20;
        write!(
            f,
            "rollouts for scenario {:?} break the submission rules ({} problem{}):",
            self.scenario_id,
            self.problems.len(),
            if self.problems.len() == 1 { "" } else { "s" }
        )?;
        for p in self.problems.iter().take(SHOWN) {
            write!(f, "\n  - {p}")?;
        }
        if self.problems.len() > SHOWN {
            write!(f, "\n  ... and {} more", self.problems.len() - SHOWN)?;
        }
        Ok(())
    }
}

impl std::error::Error for SubmissionErrors {}

/// Checks rollouts against the official rules ([`ValidationMode::Strict`]).
pub fn validate_rollouts(
    scenario: &Scenario,
    rollouts: &ScenarioRollouts,
) -> Result<(), SubmissionErrors> {
    validate_rollouts_with(scenario, rollouts, ValidationMode::Strict)
}

/// Checks rollouts: scenario id, number of joint scenes, 80 (= future) steps in each pose
/// field, exactly the sim agents once each, and finite values.
pub fn validate_rollouts_with(
    scenario: &Scenario,
    rollouts: &ScenarioRollouts,
    mode: ValidationMode,
) -> Result<(), SubmissionErrors> {
    use SubmissionProblem::*;
    let mut problems = vec![];
    if rollouts.scenario_id.is_empty() {
        problems.push(MissingScenarioId);
    } else if rollouts.scenario_id != scenario.id {
        problems.push(ScenarioIdMismatch {
            expected: scenario.id.clone(),
            found: rollouts.scenario_id.clone(),
        });
    }
    let n = rollouts.joint_scenes.len();
    match mode {
        ValidationMode::Strict if n != CHALLENGE_ROLLOUTS => problems.push(WrongRolloutCount {
            expected: CHALLENGE_ROLLOUTS.to_string(),
            found: n,
        }),
        ValidationMode::Lenient if n == 0 => problems.push(WrongRolloutCount {
            expected: "at least 1".into(),
            found: 0,
        }),
        _ => {}
    }
    let sim_ids: Vec<i32> = scenario
        .sim_agent_indices()
        .into_iter()
        .map(|i| scenario.tracks[i].id)
        .collect();
    let expected_steps = scenario
        .num_steps()
        .saturating_sub(scenario.current_index + 1);
    for (scene, joint) in rollouts.joint_scenes.iter().enumerate() {
        let mut seen = vec![0u32; sim_ids.len()];
        for traj in &joint.trajectories {
            let object_id = traj.object_id;
            match sim_ids.iter().position(|id| *id == object_id) {
                Some(k) => {
                    seen[k] += 1;
                    if seen[k] == 2 {
                        problems.push(DuplicateAgent { scene, object_id });
                    }
                }
                None => problems.push(NotASimAgent { scene, object_id }),
            }
            for (field, values) in [
                ("center_x", &traj.x),
                ("center_y", &traj.y),
                ("center_z", &traj.z),
                ("heading", &traj.heading),
            ] {
                if values.len() != expected_steps {
                    problems.push(WrongStepCount {
                        scene,
                        object_id,
                        field,
                        expected: expected_steps,
                        found: values.len(),
                    });
                }
                if let Some((step, value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite())
                {
                    problems.push(NonFinite {
                        scene,
                        object_id,
                        field,
                        step,
                        value: *value,
                    });
                }
            }
        }
        for (k, count) in seen.iter().enumerate() {
            if *count == 0 {
                problems.push(MissingAgent {
                    scene,
                    object_id: sim_ids[k],
                });
            }
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(SubmissionErrors {
            scenario_id: rollouts.scenario_id.clone(),
            problems,
        })
    }
}
