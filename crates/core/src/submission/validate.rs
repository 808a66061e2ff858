//! Submission checks (docs/wosac.md §2, the official `submission_specs` rules): every problem of a
//! scenario's rollouts is listed, not just the first.

use super::ScenarioRollouts;
use crate::error::{SubmissionErrors, SubmissionProblem};
use crate::scenario::Scenario;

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
