//! SMART as a [`Policy`]: every 5 steps (one token) all agents sample their next motion token
//! jointly; the 5 poses of the token are emitted one 0.1 s step at a time. Temporal keys and
//! values are cached per block ([`StepCache`]), so each token step runs only the new nodes.

use crate::batch::{
    MapCpu, NodeCpu, SceneSample, agent_input, motion_feature, token_features, token_row,
};
use crate::bundle::Bundle;
use crate::neighbour_slots::{SlotBuilder, relative};
use crate::sampling::sample_top_k;
use crate::smart::{StepCache, StepTables};
use burn::module::Module;
use burn::tensor::{Device, Tensor};
use glam::{DVec2, DVec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use stopgo_core::Scenario;
use stopgo_core::error::Error;
use stopgo_core::geometry::{PlanePose, Pose};
use stopgo_core::policy::registry::Argument;
use stopgo_core::policy::{BatchController, Controller, Policy, PolicyEntry, SimTrace};
use stopgo_core::tokenizer::{STEPS_PER_TOKEN, tokenize_agents, tokenize_map};

/// The sampling settings live in [`crate::sampling`]; re-exported where `SmartPolicy` takes them.
pub use crate::sampling::Sampling;

/// A trained SMART model driving every agent.
#[derive(Clone)]
pub struct SmartPolicy {
    pub bundle: Bundle,
    pub sampling: Sampling,
    pub device: Device,
    token_table: Tensor<2>,
    /// The step's edge and motion embeddings tabulated ([`crate::smart::Smart::step_tables`]);
    /// `None`: computed for every edge ([`SmartPolicy::with_exact_embeddings`]).
    tables: Option<StepTables>,
    name: String,
}

impl SmartPolicy {
    pub fn new(bundle: Bundle, sampling: Sampling, device: Device) -> Self {
        let model = bundle.model.valid();
        let feats = token_features(&bundle.vocab, &device);
        let token_table = model.token_table(feats);
        let tables = Some(model.step_tables(&bundle.meta.model));
        let name = format!("smart-{}", bundle.meta.loss);
        SmartPolicy {
            bundle: Bundle { model, ..bundle },
            sampling,
            device,
            token_table,
            tables,
            name,
        }
    }

    /// The same model sampling with `sampling` (its token table and embedding tables shared,
    /// not rebuilt).
    pub fn with_sampling(&self, sampling: Sampling) -> Self {
        SmartPolicy {
            sampling,
            ..self.clone()
        }
    }

    /// This policy computing every edge's Fourier embedding in each step, as training does,
    /// instead of reading it from the tables (slower; the reference the tables are checked
    /// against).
    pub fn with_exact_embeddings(mut self) -> Self {
        self.tables = None;
        self
    }
}

#[derive(Debug, Clone)]
struct AgentState {
    /// Node poses of the last `time_span` token steps, newest last (`None` = invalid node).
    history: VecDeque<Option<PlanePose>>,
    /// Pose at the newest boundary, and whether it was observed (training zeroes the motion
    /// feature of a node that starts from an unobserved pose; so does the rollout).
    pose: PlanePose,
    pose_valid: bool,
    type_row: usize,
    size: [f32; 3],
    z: f64,
}

/// `rollouts` rollouts of one scene stepped together: node `r·A + a` is agent `a` of
/// rollout `r`, every token step runs all of them as one batch through the network, the map is
/// encoded once, and agents attend only to agents of their own rollout.
struct SmartController<'a> {
    policy: &'a SmartPolicy,
    sample: SceneSample,
    cache: StepCache,
    rollouts: usize,
    /// `rollouts · A` states, rollout-major.
    agents: Vec<AgentState>,
    /// Poses still to emit, per node.
    pending: Vec<VecDeque<PlanePose>>,
    /// Next token of every node (input of the next node step).
    next_token: Vec<u32>,
    /// The pose each node emitted last (scene frame).
    emitted: Vec<Option<PlanePose>>,
    started: bool,
    /// One stream per rollout, seeded by its seed.
    rngs: Vec<ChaCha8Rng>,
}

/// Moves smaller than this between the pose a token ended at and the pose the rollout
/// actually holds are float rounding; larger ones are overrides (a what-if).
const OVERRIDE_TOLERANCE_M: f32 = 1e-3;

impl Policy for SmartPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error> {
        Ok(Box::new(OneRollout(self.controller(
            scenario,
            agents,
            &[seed],
        )?)))
    }

    /// 32 rollouts per batch: a batch evaluates in about the time of a few single rollouts.
    fn preferred_batch(&self) -> usize {
        32
    }

    fn begin_batch<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        seeds: &[u64],
    ) -> Result<Box<dyn BatchController + 'a>, Error> {
        Ok(Box::new(self.controller(scenario, agents, seeds)?))
    }
}

/// [`SmartController`] of one rollout as a [`Controller`].
struct OneRollout<'a>(SmartController<'a>);

impl Controller for OneRollout<'_> {
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
        self.0
            .step(std::slice::from_ref(trace))
            .pop()
            .unwrap_or_default()
    }
}

impl SmartPolicy {
    fn controller<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        seeds: &[u64],
    ) -> Result<SmartController<'a>, Error> {
        let cur = scenario.current_index;
        if !cur.is_multiple_of(STEPS_PER_TOKEN) || cur < STEPS_PER_TOKEN {
            return Err(Error::invalid(
                format!("scenario {}", scenario.id),
                format!("SMART needs the current index on a token boundary ≥ 5, got {cur}"),
            ));
        }
        for &a in agents {
            if scenario
                .tracks
                .get(a)
                .and_then(|t| t.valid_state(cur))
                .is_none()
            {
                return Err(Error::invalid(
                    format!("scenario {}", scenario.id),
                    format!("agent track {a} is not valid at the current step {cur}"),
                ));
            }
        }
        let tokens = tokenize_agents(scenario, &self.bundle.vocab, agents);
        let map = tokenize_map(scenario, &self.bundle.meta.map_tokens);
        let sample = SceneSample::from_tokens(&tokens, &map);
        let cfg = &self.bundle.meta.model;
        let map_cpu = MapCpu::new(vec![&sample.map]);
        let map_in = map_cpu.tensors(cfg, &self.device);
        let map_feat = self.bundle.model.encode_map(&map_in);
        let mut cache = self.bundle.model.begin_steps(map_feat, cfg.time_span);
        if let Some(t) = &self.tables {
            cache = cache.with_tables(t.clone());
        }
        let one: Vec<AgentState> = agents
            .iter()
            .zip(&sample.agents)
            .map(|(&a, s)| {
                let z = scenario.tracks[a]
                    .valid_state(cur)
                    .map_or(0.0, |st| st.center.z);
                AgentState {
                    history: VecDeque::new(),
                    pose: s.poses[0],
                    pose_valid: s.pose_valid[0],
                    type_row: s.type_row,
                    size: s.size,
                    z,
                }
            })
            .collect();
        let n = seeds.len() * one.len();
        Ok(SmartController {
            policy: self,
            pending: vec![VecDeque::new(); n],
            next_token: vec![0; n],
            emitted: vec![None; n],
            cache,
            rollouts: seeds.len(),
            agents: (0..seeds.len()).flat_map(|_| one.iter().cloned()).collect(),
            sample,
            started: false,
            rngs: seeds
                .iter()
                .map(|&s| ChaCha8Rng::seed_from_u64(s))
                .collect(),
        })
    }
}

impl SmartController<'_> {
    fn agents_per_rollout(&self) -> usize {
        self.agents.len() / self.rollouts.max(1)
    }

    /// Runs one node per agent and rollout: `tokens` (moving to `poses`, valid flags) and
    /// returns the logits `[rollouts·A·V]`.
    fn run_node(&mut self, tokens: &[u32], poses: &[PlanePose], valid: &[bool]) -> Vec<f32> {
        let cfg = &self.policy.bundle.meta.model;
        let map_cpu = MapCpu::new(vec![&self.sample.map]);
        let mut temporal = SlotBuilder::new(cfg.time_span, 4);
        let mut nodes = Vec::with_capacity(tokens.len());
        for (i, st) in self.agents.iter().enumerate() {
            let mut row = Vec::new();
            if valid[i] {
                for o in 1..=cfg.time_span {
                    if let Some(Some(p)) = st.history.len().checked_sub(o).map(|j| st.history[j]) {
                        let r = relative(poses[i], p);
                        row.push((o - 1, 0, [r[0], r[1], r[2], -(o as f32), 0.0]));
                    }
                }
            }
            temporal.push_slots(&row);
            nodes.push(NodeCpu {
                scene: 0,
                pose: poses[i],
                valid: valid[i],
                token_row: token_row(cfg, st.type_row, tokens[i].min(cfg.vocab_size as u32 - 1)),
                type_row: st.type_row as i64,
                size: st.size,
                motion: if valid[i] && st.pose_valid {
                    motion_feature(st.pose, poses[i])
                } else {
                    [0.0, 0.0]
                },
            });
        }
        let a = self.agents_per_rollout();
        let groups: Vec<Vec<usize>> = (0..self.rollouts)
            .map(|r| (r * a..(r + 1) * a).collect())
            .collect();
        let input = agent_input(
            &nodes,
            &temporal,
            &groups,
            &map_cpu,
            cfg,
            &self.policy.device,
        );
        let logits =
            self.policy
                .bundle
                .model
                .step(&mut self.cache, &self.policy.token_table, &input);
        for (i, st) in self.agents.iter_mut().enumerate() {
            st.history.push_back(valid[i].then_some(poses[i]));
            if st.history.len() > cfg.time_span {
                st.history.pop_front();
            }
            st.pose = poses[i];
            st.pose_valid = valid[i];
        }
        logits
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap_or_default()
    }

    /// Samples every node's next token from `logits` `[N·V]` and queues its 5 poses.
    fn sample_next(&mut self, logits: &[f32]) {
        let v = self.policy.bundle.meta.model.vocab_size;
        let vocab = &self.policy.bundle.vocab;
        let a = self.agents_per_rollout().max(1);
        for i in 0..self.agents.len() {
            let Some(row) = logits.get(i * v..(i + 1) * v) else {
                break;
            };
            let rng = &mut self.rngs[i / a];
            let tok = sample_top_k(row, self.policy.sampling, rng).min(vocab.len() - 1);
            self.next_token[i] = tok as u32;
            self.pending[i] = vocab.apply(tok, self.agents[i].pose).into_iter().collect();
        }
    }

    /// History nodes 0 and 1 (tokens 0→1 and 1→2); the current node is forced valid. The
    /// history is the log in every rollout, so it runs once, as one rollout, and its states,
    /// cached keys/values and logits are then copied to all of them.
    fn start(&mut self) -> Vec<f32> {
        let rollouts = self.rollouts;
        let a = self.agents_per_rollout();
        self.agents.truncate(a);
        self.rollouts = 1;
        let logits = self.run_history();
        self.agents = (0..rollouts)
            .flat_map(|_| self.agents.iter().cloned())
            .collect();
        self.rollouts = rollouts;
        self.cache.repeat_rows(rollouts);
        logits.repeat(rollouts)
    }

    /// The history nodes of one rollout: its logits `[A·V]` after the last of them.
    fn run_history(&mut self) -> Vec<f32> {
        let cur = crate::batch::FIRST_TARGET;
        let agents = self.sample.agents.clone();
        let vocab = &self.policy.bundle.vocab;
        let a = agents.len().max(1);
        for (i, st) in self.agents.iter_mut().enumerate() {
            st.pose = agents[i % a].poses[0];
        }
        let mut logits = Vec::new();
        for t in 0..cur {
            // Each history node starts from the logged pose, valid or not, as in training.
            for (i, st) in self.agents.iter_mut().enumerate() {
                st.pose = agents[i % a].poses[t];
                st.pose_valid = agents[i % a].pose_valid[t];
            }
            let mut tokens = Vec::with_capacity(agents.len());
            let mut poses = Vec::with_capacity(agents.len());
            let mut valid = Vec::with_capacity(agents.len());
            for a in &agents {
                let end = a.poses[t + 1];
                let mut ok = a.token_valid[t] && a.pose_valid[t + 1];
                let mut tok = a.tokens[t];
                if t + 1 == cur && !ok && a.pose_valid[cur] {
                    // Seen at the current step only: guess the last token from the heading.
                    let from = if a.pose_valid[t] { a.poses[t] } else { end };
                    tok = vocab.nearest_end(from, end) as u32;
                    ok = true;
                }
                tokens.push(tok);
                poses.push(end);
                valid.push(ok);
            }
            logits = self.run_node(&tokens, &poses, &valid);
        }
        logits
    }

    /// Next poses of every rollout. At a token boundary each node moves to where its token
    /// ended, unless the trace says otherwise (a what-if override): then the node takes the
    /// pose the trace holds and the vocabulary token closest to that motion.
    fn step(&mut self, traces: &[SimTrace]) -> Vec<Vec<Pose>> {
        let [ox, oy] = self.sample.origin;
        let a = self.agents_per_rollout();
        // an override between boundaries moves the rest of the token with the node
        for i in 0..self.agents.len() {
            let (Some(e), Some(h)) = (self.emitted[i], self.held(traces, i)) else {
                continue;
            };
            if (h.x - e.x).hypot(h.y - e.y) > OVERRIDE_TOLERANCE_M {
                let (c, sn) = ((h.heading - e.heading).cos(), (h.heading - e.heading).sin());
                for q in self.pending[i].iter_mut() {
                    let (dx, dy) = (q.x - e.x, q.y - e.y);
                    *q = PlanePose {
                        x: h.x + c * dx - sn * dy,
                        y: h.y + sn * dx + c * dy,
                        heading: q.heading + h.heading - e.heading,
                    };
                }
            }
        }
        if !self.started {
            self.started = true;
            let logits = self.start();
            self.sample_next(&logits);
        } else if self.pending.iter().all(VecDeque::is_empty) {
            let vocab = &self.policy.bundle.vocab;
            let mut tokens = self.next_token.clone();
            let poses: Vec<PlanePose> = (0..self.agents.len())
                .map(|i| {
                    let from = self.agents[i].pose;
                    let end = vocab.end_pose(self.next_token[i] as usize, from);
                    let Some(held) = self.held(traces, i) else {
                        return end;
                    };
                    if (held.x - end.x).hypot(held.y - end.y) <= OVERRIDE_TOLERANCE_M {
                        return end;
                    }
                    tokens[i] = vocab.nearest_end(from, held) as u32;
                    held
                })
                .collect();
            let n = self.agents.len();
            let logits = self.run_node(&tokens, &poses, &vec![true; n]);
            self.sample_next(&logits);
        }
        (0..self.rollouts)
            .map(|r| {
                (r * a..(r + 1) * a)
                    .map(|i| {
                        let p = self.pending[i].pop_front().unwrap_or(self.agents[i].pose);
                        self.emitted[i] = Some(p);
                        Pose {
                            position: DVec3::new(
                                f64::from(p.x) + ox,
                                f64::from(p.y) + oy,
                                self.agents[i].z,
                            ),
                            heading: f64::from(p.heading),
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

impl SmartController<'_> {
    /// The newest pose of node `i` in its rollout's trace, in the scene frame.
    fn held(&self, traces: &[SimTrace], i: usize) -> Option<PlanePose> {
        let a = self.agents_per_rollout().max(1);
        let p = traces.get(i / a)?.poses.get(i % a)?.last()?;
        let [ox, oy] = self.sample.origin;
        Some(p.plane(DVec2::new(ox, oy)))
    }
}

impl BatchController for SmartController<'_> {
    fn step(&mut self, traces: &[SimTrace]) -> Vec<Vec<Pose>> {
        SmartController::step(self, traces)
    }
}

impl SmartPolicy {
    /// Loads a bundle directory (a `stopgo train` checkpoint/model or a `stopgo export`).
    pub fn load(
        dir: &std::path::Path,
        sampling: Sampling,
        device: Device,
    ) -> Result<Self, crate::bundle::BundleError> {
        Ok(Self::new(Bundle::load(dir, &device)?, sampling, device))
    }

    /// The policy of a spec `MODEL_DIR[@top_k=K,top_p=P,temperature=T]`: the model's stored
    /// sampling (top-5 at temperature 1 where it has none), with the settings after `@`
    /// replacing its values one by one.
    pub fn from_spec(spec: &str, device: Device) -> Result<Self, String> {
        let (dir, settings) = match spec.rsplit_once('@') {
            Some((d, opts)) if opts.contains('=') => (d, Some(opts)),
            _ => (spec, None),
        };
        // a bad setting is named before the model loads (the ranges do not depend on it)
        if let Some(opts) = settings {
            Sampling::parse(opts).map_err(|e| e.to_string())?;
        }
        let bundle = Bundle::load(std::path::Path::new(dir), &device)
            .map_err(|e| format!("loading the SMART model: {e}"))?;
        let stored = bundle.meta.sampling.unwrap_or_default();
        let sampling = match settings {
            Some(opts) => Sampling::parse_over(opts, stored).map_err(|e| e.to_string())?,
            None => stored,
        };
        Ok(Self::new(bundle, sampling, device))
    }
}

/// The registry entry `smart:MODEL_DIR[@top_k=K,top_p=P,temperature=T]`: a model of `stopgo
/// train` or an export, on this build's default CPU backend, sampling as the model stores it
/// (`stopgo export --sampling`; top-5 at temperature 1 where it stores none); settings after
/// `@` replace the model's, each one given (the others keep the model's values).
pub fn registry_entry() -> PolicyEntry {
    PolicyEntry::new(
        "smart",
        &[],
        Argument::Required {
            placeholder: "MODEL_DIR[@top_k=K,top_p=P,temperature=T]",
            what: "a model directory (e.g. `smart:RUN/model`)",
        },
        "SMART next-token rollouts from a trained or exported model (sampling: the model's \
         stored setting, else top-5 at temperature 1; each setting after `@` replaces the \
         model's)",
        |arg| {
            let device = crate::backend::default_device()
                .ok_or("this build has no CPU backend for SMART")?;
            Ok(Box::new(SmartPolicy::from_spec(
                arg.unwrap_or_default(),
                device,
            )?))
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::testdata::freeway;

    pub(crate) fn untrained_policy(scenarios: &[Scenario]) -> SmartPolicy {
        let device = default_device().expect("backend");
        let bundle = crate::testdata::untrained_bundle(scenarios, 64, &device);
        SmartPolicy::new(bundle, Sampling::default(), device)
    }

    /// One rollout of `p` from `seed` to the scenario's end: `[agent][future step]` poses (the
    /// engine checks one finite pose per agent each step).
    fn rollout(p: &SmartPolicy, sc: &Scenario, seed: u64) -> Vec<Vec<Pose>> {
        let agents = sc.sim_agent_indices();
        let steps = sc.num_steps() - sc.current_index - 1;
        stopgo_core::rollout::rollout_once(p, sc, &agents, seed, steps).expect("rollout")
    }

    /// The shipped `models/ls` on a synthetic three-lane freeway (18 vehicles, two rollouts):
    /// the logits of the history nodes and of three more token steps (every node taking its
    /// most likely token) with the tabulated embeddings are the ones computed edge by edge,
    /// within the bound below, and the most likely token is the same for nearly every node.
    #[test]
    fn tabulated_embeddings_give_the_computed_logits() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/ls");
        let device = default_device().expect("backend");
        let sc = freeway(5, 3, 6);
        let agents = sc.sim_agent_indices();
        let tabulated = SmartPolicy::load(&dir, Sampling::default(), device.clone()).expect("ls");
        let exact = SmartPolicy::load(&dir, Sampling::default(), device)
            .expect("ls")
            .with_exact_embeddings();
        let mut a = tabulated
            .controller(&sc, &agents, &[7, 8])
            .expect("controller");
        let mut b = exact.controller(&sc, &agents, &[7, 8]).expect("controller");
        let (mut la, mut lb) = (a.start(), b.start());
        let v = tabulated.bundle.meta.model.vocab_size;
        let (mut worst, mut same, mut nodes) = (0.0f32, 0, 0);
        for step in 0..4 {
            assert_eq!(la.len(), lb.len());
            for (x, y) in la.iter().zip(&lb) {
                worst = worst.max((x - y).abs());
            }
            let best = |l: &[f32]| {
                l.chunks(v)
                    .map(|r| {
                        (0..r.len())
                            .max_by(|&i, &j| r[i].total_cmp(&r[j]))
                            .unwrap_or(0) as u32
                    })
                    .collect::<Vec<u32>>()
            };
            let (ta, tb) = (best(&la), best(&lb));
            same += ta.iter().zip(&tb).filter(|(x, y)| x == y).count();
            nodes += ta.len();
            if step == 3 {
                break;
            }
            let vocab = &tabulated.bundle.vocab;
            let poses: Vec<PlanePose> = ta
                .iter()
                .zip(&a.agents)
                .map(|(&t, st)| vocab.end_pose(t as usize, st.pose))
                .collect();
            let valid = vec![true; ta.len()];
            la = a.run_node(&ta, &poses, &valid);
            lb = b.run_node(&ta, &poses, &valid);
        }
        println!("largest logit difference {worst:.2e}; same most likely token {same} of {nodes}");
        // measured: 2.1e-3 at the 0.01 rad phase step (1.5e-4 at 0.002, 1.1e-4 at 0.001); the
        // validation realism of 24 scenes × 16 rollouts moves by −0.0000 [−0.0003, +0.0003]
        assert!(worst < 5e-3, "largest logit difference {worst}");
        assert!(same * 100 >= nodes * 98, "{same} of {nodes}");
    }

    #[test]
    fn rollouts_are_seeded_continuous_and_follow_the_vocabulary() {
        let sc = freeway(3, 2, 3);
        let p = untrained_policy(std::slice::from_ref(&sc));
        let a = rollout(&p, &sc, 7);
        let b = rollout(&p, &sc, 7);
        let c = rollout(&p, &sc, 8);
        let agents = sc.sim_agent_indices();
        assert_eq!(a.len(), agents.len());
        assert!(a.iter().all(|poses| poses.len() == 80));
        assert_eq!(a, b, "same seed, same rollout");
        assert_ne!(a, c, "different seed, different rollout");
        let max_step = p.bundle.vocab.max_speed() as f64 * 0.1 * 1.5 + 0.5;
        for (poses, &ag) in a.iter().zip(&agents) {
            let mut prev = sc.tracks[ag].states[sc.current_index].center;
            for pose in poses {
                let d = (pose.position - prev).truncate().length();
                assert!(
                    d.is_finite() && d <= max_step,
                    "jump {d} m in 0.1 s (max {max_step})"
                );
                assert_eq!(pose.position.z, sc.tracks[ag].states[10].center.z);
                prev = pose.position;
            }
        }
    }

    #[test]
    fn a_batch_of_rollouts_equals_the_rollouts_one_by_one() {
        use stopgo_core::rollout::{rollout_batch, rollout_once};
        let sc = freeway(5, 2, 3);
        let p = untrained_policy(std::slice::from_ref(&sc));
        let agents = sc.sim_agent_indices();
        let seeds = [3u64, 11, 12, 40];
        let batch = rollout_batch(&p, &sc, &agents, &seeds, 80).expect("batch");
        assert_eq!(batch.len(), seeds.len());
        for (r, &seed) in seeds.iter().enumerate() {
            let one = rollout_once(&p, &sc, &agents, seed, 80).expect("one");
            for (a, (x, y)) in one.iter().zip(&batch[r]).enumerate() {
                for (k, (p1, p2)) in x.iter().zip(y).enumerate() {
                    let d = (p1.position - p2.position).length();
                    assert!(d < 1e-3, "rollout {r} agent {a} step {k}: {d} m apart");
                }
            }
        }
        assert_ne!(batch[0], batch[1], "rollouts of different seeds differ");
    }

    #[test]
    fn a_what_if_override_is_what_smart_continues_from() {
        use stopgo_core::policy::whatif::{Braking, HardBrake};
        use stopgo_core::rollout::rollout_once;
        let sc = freeway(6, 1, 3);
        let p = untrained_policy(std::slice::from_ref(&sc));
        let agents = sc.sim_agent_indices();
        let lead = agents.len() - 1;
        // the leader brakes at 6 m/s² from step 20 to a stop, waits 0.1 s, then SMART
        // drives it again
        let braking = Braking {
            inner: &p,
            brake: HardBrake {
                object_id: sc.tracks[agents[lead]].id,
                from_step: 20,
                decel: 6.0,
                hold_steps: 1,
            },
        };
        let free = rollout_once(&p, &sc, &agents, 9, 80).expect("free");
        let braked = rollout_once(&braking, &sc, &agents, 9, 80).expect("braked");
        // continuity: no jump back to where its own tokens would have taken it
        let max_step = p.bundle.vocab.max_speed() as f64 * 0.1 * 1.5 + 0.5;
        let track = &braked[lead];
        for k in 1..track.len() {
            let d = (track[k].position - track[k - 1].position)
                .truncate()
                .length();
            assert!(d <= max_step, "step {k}: jump of {d} m");
        }
        // the brake is seen: the braked rollout leaves the free one behind for good
        let gap = (free[lead][79].position - track[79].position).length();
        assert!(gap > 5.0, "{gap}");
        // and the others get a different input, so a different rollout
        assert!((0..lead).any(|a| free[a] != braked[a]));
    }

    /// `smart:DIR` samples as the model stores it; `@...` replaces only the settings given.
    #[test]
    fn a_spec_uses_the_stored_sampling_and_overrides_it_setting_by_setting() {
        let sc = freeway(3, 2, 3);
        let p = untrained_policy(std::slice::from_ref(&sc));
        let root = std::env::temp_dir().join(format!("stopgo-spec-{}", std::process::id()));
        let (plain, tuned) = (root.join("plain"), root.join("tuned"));
        p.bundle.save(&plain, false).expect("save");
        let stored = Sampling::parse("top_k=3,top_p=0.9,temperature=0.8").expect("parse");
        let mut b = p.bundle.clone();
        b.meta.sampling = Some(stored);
        b.save(&tuned, false).expect("save");
        let spec = |s: String| SmartPolicy::from_spec(&s, p.device.clone()).map(|q| q.sampling);
        let (plain, tuned) = (plain.display(), tuned.display());
        assert_eq!(spec(format!("{plain}")), Ok(Sampling::default()));
        assert_eq!(spec(format!("{tuned}")), Ok(stored));
        assert_eq!(
            spec(format!("{tuned}@temperature=0.5")),
            Ok(Sampling {
                temperature: 0.5,
                ..stored
            })
        );
        assert_eq!(
            spec(format!("{plain}@temperature=0.5")),
            Ok(Sampling {
                temperature: 0.5,
                ..Sampling::default()
            })
        );
        let e = spec(format!("{tuned}@top_k=0")).unwrap_err();
        assert!(e.contains("top-k must be at least 1"), "{e}");
        let e = spec("/no/such/model@top_k=0".into()).unwrap_err();
        assert!(e.contains("top-k"), "a bad setting is named first: {e}");
        let e = spec("/no/such/model".into()).unwrap_err();
        assert!(e.contains("/no/such/model"), "{e}");
        let s = Sampling::parse_over("top_k=1,temperature=0.5,top_p=0.9", stored).expect("parse");
        assert_eq!(s.changes_from(&stored), "top_k=1,temperature=0.5");
        assert_eq!(stored.changes_from(&stored), "");
        assert_eq!(
            Sampling::parse_over(&s.changes_from(&stored), stored).ok(),
            Some(s)
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn rejects_agents_invalid_now() {
        let mut sc = freeway(4, 1, 2);
        sc.tracks[1].states[10].valid = false;
        let p = untrained_policy(std::slice::from_ref(&sc));
        assert!(p.begin(&sc, &[0, 1], 0).is_err());
        assert!(p.begin(&sc, &[0], 0).is_ok());
    }

    #[test]
    fn runs_on_the_womd_fixture() {
        let Some(path) = stopgo_tests::fixture("womd/motion_data_one_scenario.tfrecord") else {
            return;
        };
        let sc = stopgo_core::io::read_scenarios(&path)
            .expect("fixture reads")
            .remove(0);
        let p = untrained_policy(std::slice::from_ref(&sc));
        let agents = sc.sim_agent_indices();
        let out = rollout(&p, &sc, 1);
        assert_eq!(out.len(), agents.len());
        assert!(
            out.iter()
                .all(|poses| poses.len() == sc.num_steps() - sc.current_index - 1)
        );
        assert!(
            out.iter()
                .flatten()
                .all(|q| q.position.is_finite() && q.heading.is_finite())
        );
    }
}
