//! Float32 trajectory tensors that features are computed from (docs/wosac.md §3): the logged scene
//! and one simulated scene per joint rollout, over all steps of the scenario, with evaluated
//! objects first (sorted by id) and the remaining sim agents after them.

use crate::error::{Error, Result};
use crate::scenario::{ObjectType, Scenario};
use crate::submission::JointScene;

/// All sim agents of one joint scene over all `n_steps` steps; index `o * n_steps + t`.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneTensors {
    pub n_objects: usize,
    pub n_steps: usize,
    /// Number of evaluated objects (the first ones).
    pub n_eval: usize,
    /// Index of the current step (the last logged one).
    pub current_index: usize,
    pub ids: Vec<i32>,
    pub object_type: Vec<ObjectType>,
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    pub heading: Vec<f32>,
    pub valid: Vec<bool>,
    /// Box size per object, frozen at the current step.
    pub length: Vec<f32>,
    pub width: Vec<f32>,
    pub height: Vec<f32>,
}

impl SceneTensors {
    /// Number of future (simulated) steps.
    pub fn n_future(&self) -> usize {
        self.n_steps - self.current_index - 1
    }

    /// First future step.
    pub fn future_start(&self) -> usize {
        self.current_index + 1
    }

    /// Index into the per-step arrays.
    #[inline]
    pub fn at(&self, o: usize, t: usize) -> usize {
        o * self.n_steps + t
    }

    fn row<'a, T>(&self, v: &'a [T], o: usize) -> &'a [T] {
        &v[o * self.n_steps..(o + 1) * self.n_steps]
    }

    pub fn x_of(&self, o: usize) -> &[f32] {
        self.row(&self.x, o)
    }
    pub fn y_of(&self, o: usize) -> &[f32] {
        self.row(&self.y, o)
    }
    pub fn z_of(&self, o: usize) -> &[f32] {
        self.row(&self.z, o)
    }
    pub fn heading_of(&self, o: usize) -> &[f32] {
        self.row(&self.heading, o)
    }
    pub fn valid_of(&self, o: usize) -> &[bool] {
        self.row(&self.valid, o)
    }

    /// The logged scene: every sim agent's logged states at all steps, placeholders included.
    pub fn logged(scenario: &Scenario) -> Result<SceneTensors> {
        let ct = scenario.current_index;
        let n_steps = scenario.num_steps();
        if ct + 1 >= n_steps {
            return Err(Error::invalid(
                format!("scenario {}", scenario.id),
                format!("current_time_index {ct} leaves no future steps of {n_steps}"),
            ));
        }
        let sim_agents = scenario.sim_agent_indices();
        let eval_ids = scenario.evaluated_object_ids();
        let mut order = Vec::with_capacity(sim_agents.len());
        for id in &eval_ids {
            let i = sim_agents
                .iter()
                .copied()
                .find(|i| scenario.tracks[*i].id == *id)
                .ok_or_else(|| {
                    Error::invalid(
                        format!("scenario {}", scenario.id),
                        format!("evaluated object {id} is not valid at the current step {ct}"),
                    )
                })?;
            order.push(i);
        }
        order.extend(
            sim_agents
                .iter()
                .copied()
                .filter(|i| !eval_ids.contains(&scenario.tracks[*i].id)),
        );
        let n = order.len();
        let mut s = SceneTensors {
            n_objects: n,
            n_steps,
            n_eval: eval_ids.len(),
            current_index: ct,
            ids: Vec::with_capacity(n),
            object_type: Vec::with_capacity(n),
            x: Vec::with_capacity(n * n_steps),
            y: Vec::with_capacity(n * n_steps),
            z: Vec::with_capacity(n * n_steps),
            heading: Vec::with_capacity(n * n_steps),
            valid: Vec::with_capacity(n * n_steps),
            length: Vec::with_capacity(n),
            width: Vec::with_capacity(n),
            height: Vec::with_capacity(n),
        };
        for &i in &order {
            let tr = &scenario.tracks[i];
            if tr.states.len() != n_steps {
                return Err(Error::invalid(
                    format!("scenario {} track {}", scenario.id, tr.id),
                    format!("{} states for {n_steps} timestamps", tr.states.len()),
                ));
            }
            s.ids.push(tr.id);
            s.object_type.push(tr.object_type);
            for st in &tr.states {
                s.x.push(st.center.x as f32);
                s.y.push(st.center.y as f32);
                s.z.push(st.center.z as f32);
                s.heading.push(st.heading);
                s.valid.push(st.valid);
            }
            let now = &tr.states[ct];
            s.length.push(now.size.x);
            s.width.push(now.size.y);
            s.height.push(now.size.z);
        }
        Ok(s)
    }

    /// A simulated scene: the log up to the current step, the joint scene's poses after it,
    /// valid at every future step. The joint scene must have passed validation.
    pub fn simulated(log: &SceneTensors, joint: &JointScene) -> Result<SceneTensors> {
        let mut s = log.clone();
        let start = log.future_start();
        let nf = log.n_future();
        let mut seen = vec![false; log.n_objects];
        for traj in &joint.trajectories {
            let o = log
                .ids
                .iter()
                .position(|id| *id == traj.object_id)
                .ok_or_else(|| {
                    Error::invalid(
                        "joint scene",
                        format!("object {} is not a sim agent", traj.object_id),
                    )
                })?;
            if traj.num_steps() != Some(nf) {
                return Err(Error::invalid(
                    "joint scene",
                    format!("object {} does not have {nf} steps", traj.object_id),
                ));
            }
            seen[o] = true;
            let base = s.at(o, start);
            s.x[base..base + nf].copy_from_slice(&traj.x);
            s.y[base..base + nf].copy_from_slice(&traj.y);
            s.z[base..base + nf].copy_from_slice(&traj.z);
            s.heading[base..base + nf].copy_from_slice(&traj.heading);
            s.valid[base..base + nf].fill(true);
        }
        if let Some(o) = seen.iter().position(|v| !v) {
            return Err(Error::invalid(
                "joint scene",
                format!("sim agent {} is missing", log.ids[o]),
            ));
        }
        Ok(s)
    }
}
