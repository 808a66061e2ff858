//! WOSAC submissions as typed values: 32 joint scenes per scenario, one simulated trajectory
//! per sim agent, 80 future steps each (docs/wosac.md §1.3, §2). Values are float32 as on the wire.

pub mod validate;

pub use validate::{CHALLENGE_ROLLOUTS, ValidationMode, validate_rollouts, validate_rollouts_with};

use crate::error::RecordFault;
use crate::proto as pb;
use glam::Vec3;
use prost::Message;
use serde::{Deserialize, Serialize};

/// One agent's simulated future (global steps 11..=90 in WOSAC).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SimulatedTrajectory {
    pub object_id: i32,
    /// Box centre per step, metres.
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    /// Yaw per step, radians.
    pub heading: Vec<f32>,
    /// Only used by the scenario-generation challenge; usually empty.
    pub length: Vec<f32>,
    pub width: Vec<f32>,
    pub height: Vec<f32>,
    pub valid: Vec<bool>,
    pub object_type: Option<i32>,
}

impl SimulatedTrajectory {
    /// A trajectory from per-step centres and headings (the fields WOSAC reads).
    pub fn from_poses(object_id: i32, centers: &[Vec3], heading: Vec<f32>) -> Self {
        SimulatedTrajectory {
            object_id,
            x: centers.iter().map(|c| c.x).collect(),
            y: centers.iter().map(|c| c.y).collect(),
            z: centers.iter().map(|c| c.z).collect(),
            heading,
            ..Default::default()
        }
    }

    /// Number of steps if all four pose arrays agree in length.
    pub fn num_steps(&self) -> Option<usize> {
        let n = self.x.len();
        (self.y.len() == n && self.z.len() == n && self.heading.len() == n).then_some(n)
    }

    /// Centre at step `t` (panics if out of range; check [`Self::num_steps`] first).
    pub fn center(&self, t: usize) -> Vec3 {
        Vec3::new(self.x[t], self.y[t], self.z[t])
    }
}

/// One joint rollout of all sim agents.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointScene {
    pub trajectories: Vec<SimulatedTrajectory>,
}

/// All rollouts of one scenario.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ScenarioRollouts {
    pub scenario_id: String,
    pub joint_scenes: Vec<JointScene>,
}

/// Submission metadata (`SimAgentsChallengeSubmission` fields 2..14).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SubmissionMeta {
    pub submission_type: Option<i32>,
    pub account_name: Option<String>,
    pub unique_method_name: Option<String>,
    pub authors: Vec<String>,
    pub affiliation: Option<String>,
    pub description: Option<String>,
    pub method_link: Option<String>,
    pub uses_lidar_data: Option<bool>,
    pub uses_camera_data: Option<bool>,
    pub uses_public_model_pretraining: Option<bool>,
    pub public_model_names: Vec<String>,
    pub num_model_parameters: Option<String>,
    pub acknowledge_complies_with_closed_loop_requirement: Option<bool>,
}

impl SubmissionMeta {
    /// Metadata for a stopgo method, with the fields a valid submission needs.
    pub fn for_method(method: &str, num_model_parameters: u64) -> Self {
        SubmissionMeta {
            submission_type: Some(1),
            account_name: Some("stopgo".into()),
            unique_method_name: Some(method.into()),
            authors: vec!["stopgo".into()],
            affiliation: Some("stopgo".into()),
            description: Some(format!("stopgo {method} rollouts")),
            method_link: None,
            uses_lidar_data: Some(false),
            uses_camera_data: Some(false),
            uses_public_model_pretraining: Some(false),
            public_model_names: vec![],
            num_model_parameters: Some(format_param_count(num_model_parameters)),
            acknowledge_complies_with_closed_loop_requirement: Some(true),
        }
    }
}

/// Formats a parameter count as WOSAC wants it ("200K", "8.1M").
pub fn format_param_count(n: u64) -> String {
    match n {
        0..=999 => format!("{n}"),
        1_000..=999_999 => format!("{}K", n / 1_000),
        _ => format!("{:.1}M", n as f64 / 1e6),
    }
}

/// A `SimAgentsChallengeSubmission`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Submission {
    pub meta: SubmissionMeta,
    pub scenario_rollouts: Vec<ScenarioRollouts>,
}

impl Submission {
    /// Decodes a serialized `SimAgentsChallengeSubmission` (a `.binproto` file's bytes).
    pub fn decode(bytes: &[u8]) -> Result<Self, RecordFault> {
        pb::SimAgentsChallengeSubmission::decode(bytes)
            .map(Submission::from)
            .map_err(|e| RecordFault::Decode {
                message: "waymo.open_dataset.SimAgentsChallengeSubmission",
                reason: e.to_string(),
            })
    }

    /// Serializes to a `SimAgentsChallengeSubmission`.
    pub fn encode(&self) -> Vec<u8> {
        pb::SimAgentsChallengeSubmission::from(self).encode_to_vec()
    }
}

impl From<pb::SimulatedTrajectory> for SimulatedTrajectory {
    fn from(t: pb::SimulatedTrajectory) -> Self {
        SimulatedTrajectory {
            object_id: t.object_id(),
            x: t.center_x,
            y: t.center_y,
            z: t.center_z,
            heading: t.heading,
            length: t.length,
            width: t.width,
            height: t.height,
            valid: t.valid,
            object_type: t.object_type,
        }
    }
}

impl From<&SimulatedTrajectory> for pb::SimulatedTrajectory {
    fn from(t: &SimulatedTrajectory) -> Self {
        pb::SimulatedTrajectory {
            center_x: t.x.clone(),
            center_y: t.y.clone(),
            center_z: t.z.clone(),
            heading: t.heading.clone(),
            width: t.width.clone(),
            length: t.length.clone(),
            height: t.height.clone(),
            valid: t.valid.clone(),
            object_id: Some(t.object_id),
            object_type: t.object_type,
        }
    }
}

impl From<pb::ScenarioRollouts> for ScenarioRollouts {
    fn from(r: pb::ScenarioRollouts) -> Self {
        ScenarioRollouts {
            scenario_id: r.scenario_id().to_string(),
            joint_scenes: r
                .joint_scenes
                .into_iter()
                .map(|j| JointScene {
                    trajectories: j
                        .simulated_trajectories
                        .into_iter()
                        .map(Into::into)
                        .collect(),
                })
                .collect(),
        }
    }
}

impl From<&ScenarioRollouts> for pb::ScenarioRollouts {
    fn from(r: &ScenarioRollouts) -> Self {
        pb::ScenarioRollouts {
            scenario_id: Some(r.scenario_id.clone()),
            joint_scenes: r
                .joint_scenes
                .iter()
                .map(|j| pb::JointScene {
                    simulated_trajectories: j.trajectories.iter().map(Into::into).collect(),
                })
                .collect(),
        }
    }
}

impl From<pb::SimAgentsChallengeSubmission> for Submission {
    fn from(s: pb::SimAgentsChallengeSubmission) -> Self {
        Submission {
            meta: SubmissionMeta {
                submission_type: s.submission_type,
                account_name: s.account_name,
                unique_method_name: s.unique_method_name,
                authors: s.authors,
                affiliation: s.affiliation,
                description: s.description,
                method_link: s.method_link,
                uses_lidar_data: s.uses_lidar_data,
                uses_camera_data: s.uses_camera_data,
                uses_public_model_pretraining: s.uses_public_model_pretraining,
                public_model_names: s.public_model_names,
                num_model_parameters: s.num_model_parameters,
                acknowledge_complies_with_closed_loop_requirement: s
                    .acknowledge_complies_with_closed_loop_requirement,
            },
            scenario_rollouts: s.scenario_rollouts.into_iter().map(Into::into).collect(),
        }
    }
}

impl From<&Submission> for pb::SimAgentsChallengeSubmission {
    fn from(s: &Submission) -> Self {
        let m = &s.meta;
        pb::SimAgentsChallengeSubmission {
            scenario_rollouts: s.scenario_rollouts.iter().map(Into::into).collect(),
            submission_type: m.submission_type,
            account_name: m.account_name.clone(),
            unique_method_name: m.unique_method_name.clone(),
            authors: m.authors.clone(),
            affiliation: m.affiliation.clone(),
            description: m.description.clone(),
            method_link: m.method_link.clone(),
            uses_lidar_data: m.uses_lidar_data,
            uses_camera_data: m.uses_camera_data,
            uses_public_model_pretraining: m.uses_public_model_pretraining,
            public_model_names: m.public_model_names.clone(),
            num_model_parameters: m.num_model_parameters.clone(),
            acknowledge_complies_with_closed_loop_requirement: m
                .acknowledge_complies_with_closed_loop_requirement,
        }
    }
}
