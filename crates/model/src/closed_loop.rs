//! Closed-loop supervised fine-tuning as in CAT-K (docs/smart.md §6): the model drives every
//! agent of a training scene on its own rollout, and is trained to steer that rollout back to
//! the log.
//!
//! From the current boundary on, every token step runs all agents one node at a time through
//! the temporal key/value cache (no gradients). Among the model's `top_k` most likely tokens
//! the one whose end contour, placed from the rollout's pose, lies nearest the logged next pose
//! (sum of corner distances) is taken and rolled on. The target of the step is the vocabulary
//! token nearest the logged next pose from the rollout's pose. The result is a [`SceneSample`]
//! whose inputs are the rollout and whose targets are those tokens: the ordinary teacher-forced
//! forward on it gives the gradients of the rollout's decoder passes (attention is causal, so
//! node t sees exactly the rollout's history up to t); the selection itself is not
//! differentiated.

use crate::batch::{
    FIRST_TARGET, MapCpu, NodeCpu, SceneSample, agent_input, motion_feature, token_row,
};
use crate::brake_teacher::{BrakePlan, teacher_pose};
use crate::config::SmartConfig;
use crate::neighbour_slots::{SlotBuilder, relative};
use crate::smart::Smart;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use stopgo_core::geometry::PlanePose;
use stopgo_core::tokenizer::{MotionVocab, contour_distance};

/// CAT-K settings (NVlabs/catk `clsft.yaml`: top-K 32).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// Candidates per step: the model's most likely tokens among which the one nearest the
    /// log is rolled on.
    pub top_k: usize,
    /// Train every parameter; CAT-K trains only the agent blocks' attention and the head
    /// ([`Smart::closed_loop_params`]).
    #[serde(default)]
    pub all_params: bool,
}

impl Default for ClosedLoop {
    fn default() -> Self {
        ClosedLoop {
            top_k: 32,
            all_params: false,
        }
    }
}

/// What one closed-loop pass did, for the run log.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriftStats {
    /// Sum over rolled-out agent boundaries (after the current one) with a logged pose of the
    /// rollout's distance from the log there, metres.
    pub drift_m: f64,
    /// Steps counted in `drift_m`.
    pub steps: usize,
}

impl DriftStats {
    pub fn add(&mut self, o: DriftStats) {
        self.drift_m += o.drift_m;
        self.steps += o.steps;
    }

    /// Mean distance of the rollout from the log, metres.
    pub fn mean_m(&self) -> f64 {
        if self.steps > 0 {
            self.drift_m / self.steps as f64
        } else {
            0.0
        }
    }
}

/// The closed-loop version of `sample` ([module docs](self)). `model` must be an inference
/// model (no autodiff, no dropout), `token_table` its stacked token table. Agents not valid
/// at the current boundary keep their logged inputs and targets.
pub fn closed_loop_sample(
    model: &Smart,
    token_table: &Tensor<2>,
    vocab: &MotionVocab,
    cfg: &SmartConfig,
    sample: &SceneSample,
    setting: ClosedLoop,
    device: &Device,
) -> (SceneSample, DriftStats) {
    closed_loop_sample_braked(
        model,
        token_table,
        vocab,
        cfg,
        sample,
        setting,
        None,
        device,
    )
}

/// [`closed_loop_sample`] with `brake`'s leader braked ([`crate::brake_teacher`]): its poses
/// are forced to the braked path (its tokens the nearest ones, its targets masked), and from
/// the onset its chain of followers aims at the teacher's pose instead of the logged one.
#[allow(clippy::too_many_arguments)]
pub fn closed_loop_sample_braked(
    model: &Smart,
    token_table: &Tensor<2>,
    vocab: &MotionVocab,
    cfg: &SmartConfig,
    sample: &SceneSample,
    setting: ClosedLoop,
    brake: Option<&BrakePlan>,
    device: &Device,
) -> (SceneSample, DriftStats) {
    let k = sample.num_tokens();
    let mut out = sample.clone();
    let mut drift = DriftStats::default();
    if k < FIRST_TARGET + 1 || sample.agents.is_empty() {
        return (out, drift);
    }
    let rolled: Vec<bool> = sample
        .agents
        .iter()
        .map(|a| a.pose_valid.get(FIRST_TARGET).copied().unwrap_or(false))
        .collect();
    for (a, r) in out.agents.iter_mut().zip(&rolled) {
        // targets default to the logged tokens; rolled-out agents get theirs below
        a.target_speed_delta = (0..k).map(|t| a.logged_speed_delta(t)).collect();
        a.targets = Some(
            (0..k)
                .map(|t| a.token_valid[t].then_some(a.tokens[t]))
                .collect(),
        );
        if *r {
            for t in FIRST_TARGET..k {
                a.token_valid[t] = true;
                a.pose_valid[t + 1] = true;
            }
        }
    }
    let map_cpu = MapCpu::new(vec![&sample.map]);
    let map_feat = model.encode_map(&map_cpu.tensors(cfg, device));
    let mut cache = model.begin_steps(map_feat, cfg.time_span);
    let n = sample.agents.len();
    let v = cfg.vocab_size.min(vocab.len());
    let [box_l, box_w] = vocab.config.box_size;
    // node t holds token t and the pose at boundary t + 1, and predicts token t + 1
    for t in 0..k - 1 {
        let mut temporal = SlotBuilder::new(cfg.time_span, 4);
        let mut nodes = Vec::with_capacity(n);
        for a in &out.agents {
            let valid = a.token_valid[t] && a.pose_valid[t + 1];
            let pose = a.poses[t + 1];
            let mut row = Vec::new();
            if valid {
                for o in 1..=cfg.time_span.min(t) {
                    let j = t - o;
                    if a.token_valid[j] && a.pose_valid[j + 1] {
                        let r = relative(pose, a.poses[j + 1]);
                        row.push((o - 1, 0, [r[0], r[1], r[2], -(o as f32), 0.0]));
                    }
                }
            }
            temporal.push_slots(&row);
            nodes.push(NodeCpu {
                scene: 0,
                pose,
                valid,
                token_row: token_row(cfg, a.type_row, a.tokens[t].min(v as u32 - 1)),
                type_row: a.type_row as i64,
                size: a.size,
                motion: if valid && a.pose_valid[t] {
                    motion_feature(a.poses[t], pose)
                } else {
                    [0.0, 0.0]
                },
            });
        }
        let input = agent_input(
            &nodes,
            &temporal,
            &[(0..n).collect()],
            &map_cpu,
            cfg,
            device,
        );
        let logits = model.step(&mut cache, token_table, &input);
        let next = t + 1;
        if next < FIRST_TARGET || next >= k {
            continue;
        }
        let logits: Vec<f32> = logits
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        let row_len = cfg.vocab_size;
        // the teacher's poses for the braked leader's followers, from the rollout so far
        let taught: Vec<Option<PlanePose>> = (0..n)
            .map(|ai| {
                let plan = brake?;
                plan.teaches(ai, next)?;
                teacher_pose(&out, plan, ai, next)
            })
            .collect();
        for (ai, a) in out.agents.iter_mut().enumerate() {
            if !rolled[ai] {
                continue;
            }
            let from = a.poses[next];
            if let Some(forced) = brake
                .filter(|p| p.leader == ai)
                .and_then(|p| p.leader_pose(next + 1))
            {
                a.tokens[next] = vocab.nearest_end(from, forced) as u32;
                if let Some(tg) = a.targets.as_mut() {
                    tg[next] = None;
                }
                a.target_speed_delta[next - 1] = None;
                a.poses[next + 1] = forced;
                continue;
            }
            let logged = match taught[ai] {
                Some(goal) => Some(goal),
                None => sample.agents[ai]
                    .pose_valid
                    .get(next + 1)
                    .copied()
                    .unwrap_or(false)
                    .then(|| sample.agents[ai].poses[next + 1]),
            };
            let log_agent = &sample.agents[ai];
            if taught[ai].is_some() {
                if a.taught.len() < k {
                    a.taught.resize(k, false);
                }
                a.taught[next] = true;
            }
            if taught[ai].is_none() && next > FIRST_TARGET && log_agent.pose_valid[next] {
                drift.add(DriftStats {
                    drift_m: f64::from(distance(from, log_agent.poses[next])),
                    steps: 1,
                });
            }
            let row = logits
                .get(ai * row_len..ai * row_len + v)
                .unwrap_or_default();
            let mut best: Vec<usize> = (0..row.len()).collect();
            best.sort_by(|&x, &y| row[y].total_cmp(&row[x]).then(x.cmp(&y)));
            let top_k = match (taught[ai], brake.and_then(|p| p.top_k)) {
                (Some(_), Some(k)) => k,
                _ => setting.top_k,
            };
            best.truncate(top_k.max(1));
            let (chosen, target) = match logged {
                Some(goal) => {
                    let want = from.to_local(goal).contour(box_l, box_w);
                    let contours = vocab.end_contours();
                    let chosen = best
                        .iter()
                        .copied()
                        .min_by(|&x, &y| {
                            contour_distance(&contours[x], &want)
                                .total_cmp(&contour_distance(&contours[y], &want))
                                .then(x.cmp(&y))
                        })
                        .unwrap_or(0);
                    (chosen, Some(vocab.nearest_end(from, goal) as u32))
                }
                None => (best.first().copied().unwrap_or(0), None),
            };
            a.tokens[next] = chosen as u32;
            if let Some(tg) = a.targets.as_mut() {
                tg[next] = target;
            }
            // the keyframe measure of node `next − 1`: its input is the motion into `from`
            let speed = |p: PlanePose, q: PlanePose| distance(p, q) / TOKEN_S;
            a.target_speed_delta[next - 1] = match (target, a.pose_valid[next - 1]) {
                (Some(tg), true) => Some(
                    speed(from, vocab.end_pose(tg as usize, from)) - speed(a.poses[next - 1], from),
                ),
                _ => None,
            };
            a.poses[next + 1] = vocab.end_pose(chosen, from);
        }
    }
    (out, drift)
}

/// Seconds per token step.
const TOKEN_S: f32 = stopgo_core::tokenizer::STEPS_PER_TOKEN as f32 * 0.1;

fn distance(a: PlanePose, b: PlanePose) -> f32 {
    (a.x - b.x).hypot(a.y - b.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::batch::token_features;
    use burn::module::Module;

    fn setup(vocab_size: usize) -> (MotionVocab, Vec<SceneSample>, SmartConfig, Smart) {
        let (vocab, samples) = crate::testdata::tokenized(2, vocab_size);
        let mut cfg = SmartConfig::tiny();
        cfg.vocab_size = vocab.len();
        let model = Smart::seeded(&cfg, &default_device().expect("backend"), 5).valid();
        (vocab, samples, cfg, model)
    }

    #[test]
    fn with_every_token_a_candidate_the_rollout_is_the_tokenized_log() {
        let device = default_device().expect("backend");
        let (vocab, samples, cfg, model) = setup(64);
        let table = model.token_table(token_features(&vocab, &device));
        let all = ClosedLoop {
            top_k: vocab.len(),
            all_params: false,
        };
        let (cl, drift) =
            closed_loop_sample(&model, &table, &vocab, &cfg, &samples[0], all, &device);
        let s = &samples[0];
        let (mut checked, mut deltas) = (0, 0);
        for (a, b) in cl.agents.iter().zip(&s.agents) {
            if !b.pose_valid[FIRST_TARGET] {
                continue;
            }
            for t in FIRST_TARGET..s.num_tokens() {
                if b.token_valid[t] && b.pose_valid[t + 1] {
                    assert_eq!(a.tokens[t], b.tokens[t], "token {t}");
                    assert_eq!(a.targets.as_ref().unwrap()[t], Some(b.tokens[t]));
                    let d = distance(a.poses[t + 1], b.poses[t + 1]);
                    assert!(d < 1e-3, "boundary {}: {d} m", t + 1);
                    // the keyframe measure of a target that is the log's is the log's
                    if let (Some(cl), Some(log)) =
                        (a.target_speed_delta[t - 1], b.logged_speed_delta(t - 1))
                    {
                        assert!((cl - log).abs() < 0.01, "node {}: {cl} vs {log}", t - 1);
                        deltas += 1;
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 20, "{checked}");
        assert!(deltas > 20, "{deltas}");
        assert!(drift.mean_m() < 1e-3, "{drift:?}");
    }

    #[test]
    fn an_untrained_models_rollout_drifts_and_its_targets_steer_back() {
        let device = default_device().expect("backend");
        let (vocab, samples, cfg, model) = setup(64);
        let table = model.token_table(token_features(&vocab, &device));
        let greedy = ClosedLoop {
            top_k: 1,
            all_params: false,
        };
        let s = &samples[1];
        let (cl, drift) = closed_loop_sample(&model, &table, &vocab, &cfg, s, greedy, &device);
        assert!(drift.mean_m() > 0.5, "{drift:?}");
        // history untouched; every rolled target's end pose is at least as near the log as
        // the token actually rolled on, and strictly nearer somewhere
        let mut nearer = 0;
        for (a, b) in cl.agents.iter().zip(&s.agents) {
            assert_eq!(a.tokens[..FIRST_TARGET], b.tokens[..FIRST_TARGET]);
            assert_eq!(a.poses[..=FIRST_TARGET], b.poses[..=FIRST_TARGET]);
            if !b.pose_valid[FIRST_TARGET] {
                continue;
            }
            for t in FIRST_TARGET..s.num_tokens() {
                let (Some(tg), true) = (a.targets.as_ref().unwrap()[t], b.pose_valid[t + 1]) else {
                    continue;
                };
                let goal = b.poses[t + 1];
                let via_target = distance(vocab.end_pose(tg as usize, a.poses[t]), goal);
                let rolled = distance(a.poses[t + 1], goal);
                assert!(via_target <= rolled + 0.05, "{via_target} vs {rolled}");
                if via_target + 0.1 < rolled {
                    nearer += 1;
                }
            }
        }
        assert!(nearer > 5, "{nearer}");
        // more candidates, closer to the log
        let (_, wide) = closed_loop_sample(
            &model,
            &table,
            &vocab,
            &cfg,
            s,
            ClosedLoop::default(),
            &device,
        );
        assert!(wide.mean_m() < drift.mean_m(), "{wide:?} vs {drift:?}");
    }

    /// A seeded tiny model over 8 tokenized scenes and the first of them with a leader to
    /// brake under `teacher` (plan seed 2): what the braked-leader tests roll out.
    struct BrakedScene {
        vocab: MotionVocab,
        cfg: SmartConfig,
        model: Smart,
        table: Tensor<2>,
        device: Device,
        scene: SceneSample,
        plan: BrakePlan,
    }

    impl BrakedScene {
        fn new(teacher: &crate::brake_teacher::BrakeTeacher) -> Self {
            use rand::SeedableRng;
            let device = default_device().expect("backend");
            let (vocab, samples) = crate::testdata::tokenized(8, 64);
            let mut cfg = SmartConfig::tiny();
            cfg.vocab_size = vocab.len();
            let model = Smart::seeded(&cfg, &device, 5).valid();
            let table = model.token_table(token_features(&vocab, &device));
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
            let (scene, plan) = samples
                .into_iter()
                .find_map(|s| {
                    let p = crate::brake_teacher::plan(&s, teacher, &mut rng)?;
                    Some((s, p))
                })
                .expect("a scene with a leader to brake");
            BrakedScene {
                vocab,
                cfg,
                model,
                table,
                device,
                scene,
                plan,
            }
        }

        /// The closed-loop sample under `plan` with the closed loop's top-K at `top_k`.
        fn roll(&self, top_k: usize, plan: &BrakePlan) -> SceneSample {
            let setting = ClosedLoop {
                top_k,
                all_params: false,
            };
            let (m, c, v) = (&self.model, &self.cfg, &self.vocab);
            closed_loop_sample_braked(
                m,
                &self.table,
                v,
                c,
                &self.scene,
                setting,
                Some(plan),
                &self.device,
            )
            .0
        }
    }

    /// A braked leader drives its braked path with its targets masked; from the onset its
    /// first follower rolls on with, and is trained towards, the token nearest the teacher's
    /// pose (every token a candidate), which asks for far less travel than the log; the other
    /// agents keep their logged targets.
    #[test]
    fn a_braked_leaders_follower_is_trained_towards_the_teachers_pose() {
        use crate::brake_teacher::{BrakeTeacher, teacher_pose};
        use stopgo_core::policy::IdmParams;
        let teacher = BrakeTeacher {
            decel: (8.0, 8.0),
            onset_tokens: (1, 1),
            ..BrakeTeacher::with_share(1.0, IdmParams::default())
        };
        let b = BrakedScene::new(&teacher);
        let (s, p, vocab) = (&b.scene, &b.plan, &b.vocab);
        let cl = b.roll(vocab.len(), p);
        let k = s.num_tokens();
        let lead = &cl.agents[p.leader];
        for b in FIRST_TARGET + 1..=k {
            assert_eq!(Some(lead.poses[b]), p.leader_pose(b), "boundary {b}");
        }
        let tg = lead.targets.as_ref().unwrap();
        assert!(tg[FIRST_TARGET..].iter().all(Option::is_none));

        let f = p.chain[0];
        let (a, log) = (&cl.agents[f], &s.agents[f]);
        let targets = a.targets.as_ref().unwrap();
        for (t, target) in targets.iter().enumerate().take(k).skip(p.onset) {
            let goal = teacher_pose(&cl, p, f, t).expect("a teacher pose");
            let want = vocab.nearest_end(a.poses[t], goal) as u32;
            assert_eq!(*target, Some(want), "token {t}");
            assert_eq!(a.tokens[t], want, "rolled on with it");
            assert!(a.taught[t], "token {t} is the teacher's");
        }
        assert!(
            a.taught[..p.onset].iter().all(|&x| !x),
            "the log's before the onset"
        );
        // the teacher asks for less than the logged travel (it brakes at up to 9 m/s²; this
        // vocabulary has no tokens that brake that hard, so the rollout lags behind it)
        let (mut taught, mut logged) = (0.0, 0.0);
        for t in p.onset..k {
            let goal = teacher_pose(&cl, p, f, t).expect("a teacher pose");
            taught += goal.distance(a.poses[t]);
            logged += log.poses[t + 1].distance(log.poses[t]);
        }
        assert!(taught + 20.0 < logged, "{taught} vs logged {logged} m");
        // an agent outside the plan keeps CAT-K's targets: the token nearest the log
        let other = (0..cl.agents.len())
            .find(|&i| i != p.leader && !p.chain.contains(&i) && s.agents[i].pose_valid[k])
            .expect("an agent outside the platoon");
        let (o, ol) = (&cl.agents[other], &s.agents[other]);
        for t in FIRST_TARGET..k {
            let want = vocab.nearest_end(o.poses[t], ol.poses[t + 1]) as u32;
            assert_eq!(o.targets.as_ref().unwrap()[t], Some(want));
        }
    }

    /// The batch of a braked scene marks the teacher's targets, and only those weigh the
    /// run's `--brake-teacher-weight` in the loss mask; every other trained target weighs 1.
    #[test]
    fn the_teachers_targets_weigh_the_teacher_weight_in_the_batch() {
        use crate::batch::build_batch;
        use crate::brake_teacher::BrakeTeacher;
        use stopgo_core::policy::IdmParams;
        let teacher = BrakeTeacher {
            onset_tokens: (1, 1),
            ..BrakeTeacher::with_share(1.0, IdmParams::default())
        };
        let bs = BrakedScene::new(&teacher);
        let (p, cfg) = (&bs.plan, &bs.cfg);
        let cl = bs.roll(8, p);
        let b = build_batch::<rand_chacha::ChaCha8Rng>(&[&cl], cfg, None, &bs.device);
        let steps = cl.num_tokens() - 1;
        let mask: Vec<f32> = b.mask.clone().into_data().try_to_vec::<f32>().unwrap();
        let weighed: Vec<f32> = b
            .weigh_taught(b.mask.clone(), 8.0)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let mut taught = 0;
        for (ai, a) in cl.agents.iter().enumerate() {
            for t in 0..steps {
                let i = ai * steps + t;
                let teachers = p.chain.contains(&ai) && t + 1 >= p.onset && mask[i] > 0.0;
                assert_eq!(b.taught[i], teachers, "agent {ai}, node {t}");
                assert_eq!(b.taught[i], a.taught.get(t + 1) == Some(&true));
                let want = if teachers { 8.0 } else { mask[i] };
                assert_eq!(weighed[i], want, "agent {ai}, node {t}");
                taught += usize::from(teachers);
            }
        }
        assert!(taught >= 4, "{taught} taught targets");
        let weight = |w: Vec<f32>| w.iter().sum::<f32>();
        assert_eq!(
            weight(weighed) - weight(mask),
            7.0 * taught as f32,
            "only the teacher's targets weigh more"
        );
    }

    /// With the teacher's top-K at 1 the taught follower rolls on with the model's own token,
    /// not the teacher's (DAgger), and its targets are still the teacher's pose from wherever
    /// that rollout has got to.
    #[test]
    fn with_the_teachers_top_k_at_one_the_follower_rolls_on_with_its_own_token() {
        use crate::brake_teacher::{BrakeTeacher, teacher_pose};
        use stopgo_core::policy::IdmParams;
        let teacher = BrakeTeacher {
            decel: (8.0, 8.0),
            onset_tokens: (1, 1),
            top_k: Some(1),
            ..BrakeTeacher::with_share(1.0, IdmParams::default())
        };
        let b = BrakedScene::new(&teacher);
        let (s, p, vocab) = (&b.scene, &b.plan, &b.vocab);
        let cl = b.roll(vocab.len(), p);
        let f = p.chain[0];
        let a = &cl.agents[f];
        let targets = a.targets.as_ref().unwrap();
        let mut own = 0;
        for (t, target) in targets
            .iter()
            .enumerate()
            .take(s.num_tokens())
            .skip(p.onset)
        {
            let goal = teacher_pose(&cl, p, f, t).expect("a teacher pose");
            let want = vocab.nearest_end(a.poses[t], goal) as u32;
            assert_eq!(*target, Some(want), "token {t}: the teacher's target");
            assert!(a.taught[t]);
            own += usize::from(a.tokens[t] != want);
        }
        assert!(
            own >= 2,
            "rolled on with the teacher's token at all but {own} steps"
        );
        // the same plan with the closed loop's top-K rolls on with the teacher's tokens
        let mut with_k = p.clone();
        with_k.top_k = None;
        let cl = b.roll(vocab.len(), &with_k);
        let a = &cl.agents[f];
        let targets = a.targets.as_ref().unwrap();
        for (t, target) in targets
            .iter()
            .enumerate()
            .take(s.num_tokens())
            .skip(p.onset)
        {
            assert_eq!(*target, Some(a.tokens[t]), "token {t}");
        }
    }
}
