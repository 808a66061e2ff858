//! Teacher-forced training (docs/smart.md §5): AdamW, per-step cosine schedule, global gradient-norm
//! clipping, seeded everything, and checkpoints from which training resumes bit-identically.
//!
//! Determinism: the model is initialised eagerly after `device.seed(seed)`; the scene order of epoch e
//! is a ChaCha8 shuffle seeded by (seed, e); history-node dropout and the backend RNG (dropout)
//! are re-seeded from (seed, step) before every step, all under
//! [`backend_rng_lock`](crate::backend::backend_rng_lock). A checkpoint stores parameters, AdamW
//! moments and the step counter, so step s after a resume sees exactly what it would have seen.

use crate::batch::{Batch, SceneSample, build_batch, token_features};
use crate::brake_teacher::{BrakeTeacher, plan};
use crate::bundle::{Bundle, BundleError, BundleMeta, load_model, write_atomic};
use crate::closed_loop::{ClosedLoop, DriftStats, closed_loop_sample_braked};
use crate::config::SmartConfig;
use crate::loss::{Loss, ScalarExt, token_accuracy};
use crate::safety::{Safety, shortfalls_judging};
use crate::smart::Smart;
use crate::smart::layers::with_dropout_seed;
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamWConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::tensor::{Bytes, Device, Tensor};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use stopgo_core::io::manifest::{Manifest, read_checked};
use stopgo_core::rng::sub_seed;
use stopgo_core::tokenizer::{MapTokenConfig, MotionVocab};

/// Optimisation settings (CAT-K BC pre-training defaults, docs/smart.md §5.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub loss: Loss,
    pub lr: f64,
    /// Final learning rate as a fraction of `lr` (cosine after the warm-up).
    pub min_lr_ratio: f64,
    /// Linear warm-up steps, at most a tenth of the run (old checkpoints: none).
    #[serde(default)]
    pub warmup_steps: u64,
    pub weight_decay: f32,
    /// Global L2 norm the gradients are clipped to.
    pub grad_clip: f64,
    /// Scenes per optimizer step.
    pub batch_size: usize,
    pub epochs: usize,
    /// Caps the run at this many optimizer steps; the cosine schedule then spans the capped
    /// run (so a short run still decays to the final learning rate).
    #[serde(default)]
    pub max_steps: Option<u64>,
    pub seed: u64,
    /// Closed-loop fine-tuning (CAT-K, [`crate::closed_loop`]) instead of teacher forcing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closed_loop: Option<ClosedLoop>,
    /// Keyframe weighting of the loss ([`Keyframes`]); none weighs every target alike.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keyframes: Option<Keyframes>,
    /// Training scenes where some agent brakes hard, repeated ([`BrakingScenes`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub braking_scenes: Option<BrakingScenes>,
    /// The one-step safe-gap term ([`crate::safety`]), teacher-forced runs only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<Safety>,
    /// Braked leaders with an IDM teacher for their followers ([`crate::brake_teacher`]),
    /// closed-loop runs only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub brake_teacher: Option<BrakeTeacher>,
}

/// What a fine-tuning run changes in the source model's architecture.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ModelChanges {
    /// Agent↔agent slots per node (the weights do not depend on it).
    pub a2a_neighbours: Option<usize>,
    /// Add the agent↔agent velocity features ([`crate::Smart::with_a2a_velocity`]: they
    /// start silent, so the run starts from the source's predictions).
    pub a2a_velocity: bool,
}

/// Oversampling of the rare scenes where a vehicle brakes hard: each training scene in which
/// some agent's logged future slows at `min_decel` m/s² or harder appears `repeat` times per
/// epoch ([`crate::batch::repeat_braking_scenes`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrakingScenes {
    pub repeat: usize,
    /// m/s² between consecutive token steps.
    pub min_decel: f32,
}

impl BrakingScenes {
    fn validate(&self) -> Result<(), String> {
        if self.repeat < 1 {
            return Err("braking scenes must repeat at least once".into());
        }
        if !(self.min_decel.is_finite() && self.min_decel > 0.0) {
            return Err(format!(
                "braking-scene deceleration must be a positive number of m/s², got {}",
                self.min_decel
            ));
        }
        Ok(())
    }
}

/// Keyframe weighting against the copycat shortcut (a model that repeats its last motion
/// predicts most targets well and never reacts): targets whose speed differs from the input
/// token's by at least `min_change` m/s weigh `weight` times the others in the masked mean.
/// Onsets of braking and starting are such targets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Keyframes {
    pub weight: f32,
    /// m/s per token step (0.5 s): 1 m/s is 2 m/s².
    pub min_change: f32,
}

impl Keyframes {
    fn validate(&self) -> Result<(), String> {
        if !(self.weight.is_finite() && self.weight >= 1.0) {
            return Err(format!(
                "keyframe weight must be a number ≥ 1, got {}",
                self.weight
            ));
        }
        if !(self.min_change.is_finite() && self.min_change > 0.0) {
            return Err(format!(
                "keyframe speed change must be a positive number of m/s, got {}",
                self.min_change
            ));
        }
        Ok(())
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            loss: Loss::default(),
            lr: 1e-3,
            min_lr_ratio: 0.01,
            warmup_steps: 100,
            weight_decay: 0.01,
            grad_clip: 0.5,
            batch_size: 2,
            epochs: 32,
            max_steps: None,
            seed: 817,
            closed_loop: None,
            keyframes: None,
            braking_scenes: None,
            safety: None,
            brake_teacher: None,
        }
    }
}

impl TrainConfig {
    /// One line naming the first setting that cannot train.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!(
                "learning rate must be a positive number, got {}",
                self.lr
            ));
        }
        if !(self.min_lr_ratio.is_finite() && (0.0..=1.0).contains(&self.min_lr_ratio)) {
            return Err(format!(
                "min_lr_ratio must be in [0, 1], got {}",
                self.min_lr_ratio
            ));
        }
        if !(self.grad_clip.is_finite() && self.grad_clip > 0.0) {
            return Err(format!(
                "grad_clip must be positive, got {}",
                self.grad_clip
            ));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(format!(
                "weight_decay must be non-negative, got {}",
                self.weight_decay
            ));
        }
        if self.batch_size == 0 {
            return Err("batch size must be at least 1".into());
        }
        if self.epochs == 0 {
            return Err("epochs must be at least 1".into());
        }
        if self.max_steps == Some(0) {
            return Err("max_steps must be at least 1".into());
        }
        if self.closed_loop.is_some_and(|c| c.top_k == 0) {
            return Err("closed-loop top-k must be at least 1".into());
        }
        if let Some(k) = &self.keyframes {
            k.validate()?;
        }
        if let Some(b) = &self.braking_scenes {
            b.validate()?;
        }
        if let Some(s) = &self.safety {
            s.validate()?;
        }
        if let Some(b) = &self.brake_teacher {
            if self.closed_loop.is_none() {
                return Err("braked leaders with a teacher need closed-loop training".into());
            }
            b.validate()?;
        }
        Ok(())
    }
}

/// Progress counters saved with a checkpoint.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Optimizer steps done.
    pub step: u64,
    /// Steps per epoch for the training set the run started with.
    pub steps_per_epoch: u64,
    /// Scenes of that training set (checkpoints before this field: unknown), so that a resume
    /// on other data is refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_scenes: Option<usize>,
}

/// Statistics of one step or one evaluation pass.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepStats {
    /// Masked mean of the run's loss (nats per target token).
    pub loss: f64,
    /// Plain cross-entropy (nats per target token), whatever the run's loss: filled by
    /// [`Trainer::evaluate`], so every loss is compared on one scale (and with the token
    /// trigram's held-out cross-entropy).
    pub ce: f64,
    pub correct: f64,
    pub counted: f64,
    pub scenes: usize,
    /// Closed-loop steps: mean distance of the rollouts from the log, metres (0 when
    /// teacher-forced).
    pub drift_m: f64,
}

impl StepStats {
    pub fn accuracy(&self) -> f64 {
        if self.counted > 0.0 {
            self.correct / self.counted
        } else {
            0.0
        }
    }
}

/// Model, optimizer and schedule.
pub struct Trainer {
    pub model: Smart,
    pub optim: ModuleOptimizer,
    pub model_cfg: SmartConfig,
    pub cfg: TrainConfig,
    pub state: TrainState,
    pub vocab: MotionVocab,
    pub map_tokens: MapTokenConfig,
    /// Autodiff device the model and optimizer state live on.
    pub device: Device,
    /// Data parallel: with two or more devices, each step's scenes are split into one shard
    /// per device, every shard runs forward and backward on its device with a forked copy of
    /// the model, and the gradients are summed on `device` before clipping and AdamW.
    pub shard_devices: Vec<Device>,
    /// Scene indices of one epoch when scenes repeat ([`Trainer::set_epoch_scenes`]); `None`:
    /// every training scene once.
    epoch_scenes: Option<Vec<usize>>,
    token_feats: Tensor<2>,
}

/// Splits `scenes` into `n` contiguous shards whose sizes differ by at most one.
fn shards<'a>(scenes: &[&'a SceneSample], n: usize) -> Vec<Vec<&'a SceneSample>> {
    let n = n.max(1);
    let (q, r) = (scenes.len() / n, scenes.len() % n);
    let mut out = Vec::with_capacity(n);
    let mut at = 0;
    for i in 0..n {
        let len = q + usize::from(i < r);
        out.push(scenes[at..at + len].to_vec());
        at += len;
    }
    out
}

struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    sum: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let s = g.square().sum();
            self.sum = Some(match self.sum.take() {
                Some(acc) => acc + s,
                None => s,
            });
        }
    }
}

struct ScaleGrads<'a> {
    grads: &'a mut GradientsParams,
    factor: f64,
}

impl ModuleVisitor for ScaleGrads<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g * self.factor);
        }
    }
}

/// Clips gradients to a global L2 norm (what PyTorch Lightning's `gradient_clip_val` does);
/// returns the norm before clipping.
pub fn clip_global_norm(model: &Smart, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let mut v = SquaredNorm { grads, sum: None };
    model.visit(&mut v);
    let norm = v.sum.map_or(0.0, |s| s.into_scalar_f64().sqrt());
    if norm > max_norm && norm.is_finite() {
        let mut s = ScaleGrads {
            grads,
            factor: max_norm / (norm + 1e-6),
        };
        model.visit(&mut s);
    }
    norm
}

/// The burnpack `bytes` with their tensors in name order. burn writes an optimizer record in
/// the order of a hash map, so the same state gave different bytes from run to run (issue 28).
fn canonical_burnpack(bytes: Bytes) -> Result<Vec<u8>, burn_pack::Error> {
    let reader = burn_pack::Reader::from_bytes(bytes)?;
    let scalars = reader.scalars().clone();
    let metadata = reader.metadata().clone();
    let mut tensors = reader.into_tensors()?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut writer = burn_pack::Writer::new(tensors);
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    Ok(writer.into_bytes()?.to_vec())
}

/// Checkpoint files besides the bundle ones.
pub const OPTIM_FILE: &str = "optim.bpk";
pub const STATE_FILE: &str = "train_state.json";
pub const TRAIN_CONFIG_FILE: &str = "train_config.json";

impl Trainer {
    /// A fresh model (initialised from `cfg.seed`) on the autodiff version of `device`.
    pub fn new(
        model_cfg: SmartConfig,
        cfg: TrainConfig,
        vocab: MotionVocab,
        map_tokens: MapTokenConfig,
        device: &Device,
    ) -> Self {
        let device = device.clone().autodiff();
        let model = Smart::seeded(&model_cfg, &device, cfg.seed);
        Self::with_model(model, model_cfg, cfg, vocab, map_tokens, device)
    }

    /// A new run (step 0, fresh optimizer, `cfg`'s schedule) that starts from the parameters,
    /// model settings, vocabulary and map tokens of the bundle in `dir` (an exported model or
    /// a checkpoint): fine-tuning.
    pub fn fine_tune(
        dir: &Path,
        cfg: TrainConfig,
        changes: ModelChanges,
        device: &Device,
    ) -> Result<Self, BundleError> {
        let device = device.clone().autodiff();
        let b = Bundle::load(dir, &device)?;
        let mut model_cfg = b.meta.model;
        let mut model = b.model;
        if let Some(k) = changes.a2a_neighbours {
            model_cfg.a2a_neighbours = k;
        }
        if changes.a2a_velocity && !model_cfg.a2a_velocity {
            model_cfg.a2a_velocity = true;
            model = model.with_a2a_velocity(&device, cfg.seed);
        }
        Ok(Self::with_model(
            model.train(),
            model_cfg,
            cfg,
            b.vocab,
            b.meta.map_tokens,
            device,
        ))
    }

    fn with_model(
        model: Smart,
        model_cfg: SmartConfig,
        cfg: TrainConfig,
        vocab: MotionVocab,
        map_tokens: MapTokenConfig,
        device: Device,
    ) -> Self {
        let optim = AdamWConfig::new()
            .with_weight_decay(cfg.weight_decay)
            .init();
        let token_feats = token_features(&vocab, &device);
        Trainer {
            model,
            optim,
            model_cfg,
            cfg,
            state: TrainState::default(),
            vocab,
            map_tokens,
            device,
            shard_devices: Vec::new(),
            epoch_scenes: None,
            token_feats,
        }
    }

    /// Trains data-parallel over `devices` (their autodiff versions); one device or none
    /// turns it off.
    pub fn set_data_parallel(&mut self, devices: &[Device]) {
        self.shard_devices = if devices.len() > 1 {
            devices.iter().map(|d| d.clone().autodiff()).collect()
        } else {
            Vec::new()
        };
    }

    /// Learning rate at `step` of `total`: a linear warm-up over `warmup_steps` (at most a
    /// tenth of the run), then a cosine from `lr` to `lr · min_lr_ratio` at `total`.
    pub fn lr_at(&self, step: u64, total: u64) -> f64 {
        let hi = self.cfg.lr;
        let lo = hi * self.cfg.min_lr_ratio;
        let warm = self.cfg.warmup_steps.min(total / 10);
        if step < warm {
            return hi * (step + 1) as f64 / warm as f64;
        }
        let u = if total <= warm {
            0.0
        } else {
            ((step - warm) as f64 / (total - warm) as f64).min(1.0)
        };
        lo + (hi - lo) * 0.5 * (1.0 + (std::f64::consts::PI * u).cos())
    }

    /// Total optimizer steps of the run: the epochs, capped by `max_steps`.
    pub fn total_steps(&self) -> u64 {
        let full = self.state.steps_per_epoch * self.cfg.epochs as u64;
        self.cfg.max_steps.map_or(full, |m| m.min(full))
    }

    /// Scene indices of the batch used at `step` (epoch shuffles seeded by (seed, epoch)).
    pub fn batch_indices(&self, step: u64, n_train: usize) -> Vec<usize> {
        let spe = self.state.steps_per_epoch.max(1);
        let epoch = step / spe;
        let within = (step % spe) as usize;
        let mut order: Vec<usize> = (0..n_train).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(sub_seed(
            self.cfg.seed,
            epoch,
        )));
        let bs = self.cfg.batch_size.max(1);
        order.into_iter().skip(within * bs).take(bs).collect()
    }

    /// Steps per epoch for `n_train` scenes.
    pub fn steps_for(&self, n_train: usize) -> u64 {
        n_train.div_ceil(self.cfg.batch_size.max(1)) as u64
    }

    /// An epoch that visits the training scenes in `order` (indices, repeats allowed, e.g.
    /// [`crate::batch::braking_epoch`]) instead of each once; shuffled per epoch as usual.
    pub fn set_epoch_scenes(&mut self, order: Vec<usize>) {
        self.epoch_scenes = Some(order);
    }

    /// Scenes per epoch of `train`.
    pub fn epoch_len(&self, train: &[SceneSample]) -> usize {
        self.epoch_scenes.as_ref().map_or(train.len(), Vec::len)
    }

    /// One optimizer step on the scenes chosen for the current step.
    pub fn train_step(&mut self, train: &[SceneSample]) -> StepStats {
        let n = self.epoch_len(train);
        if self.state.steps_per_epoch == 0 {
            self.state.steps_per_epoch = self.steps_for(n);
            self.state.train_scenes = Some(n);
        }
        let step = self.state.step;
        let mut idx = self.batch_indices(step, n);
        if let Some(order) = &self.epoch_scenes {
            idx.iter_mut().for_each(|i| *i = order[*i]);
        }
        let (rolled, drift) = self.closed_loop_samples(&idx, train);
        let scenes: Vec<&SceneSample> = match &rolled {
            Some(r) => r.iter().collect(),
            None => idx.iter().map(|&i| &train[i]).collect(),
        };
        let step_seed = sub_seed(self.cfg.seed ^ 0x5EED, step);
        let _rng = crate::backend::backend_rng_lock();
        self.device.seed(step_seed);
        let mut rng = ChaCha8Rng::seed_from_u64(step_seed);
        let batches: Vec<Batch> = if self.shard_devices.len() > 1 {
            shards(&scenes, self.shard_devices.len())
                .iter()
                .zip(&self.shard_devices)
                .filter(|(s, _)| !s.is_empty())
                .map(|(s, d)| {
                    let b = build_batch(s, &self.model_cfg, Some(&mut rng), d);
                    self.with_shortfalls(b, s)
                })
                .collect()
        } else {
            let b = build_batch(&scenes, &self.model_cfg, Some(&mut rng), &self.device);
            vec![self.with_shortfalls(b, &scenes)]
        };
        let lr = self.lr_at(step, self.total_steps());
        let mut stats = self.step_on_shards(&batches, lr);
        stats.drift_m = drift.mean_m();
        self.state.step += 1;
        stats
    }

    /// `batch` of `scenes` with the safety term's shortfalls when the run has one.
    fn with_shortfalls(&self, mut batch: Batch, scenes: &[&SceneSample]) -> Batch {
        if let Some(safety) = &self.cfg.safety {
            let judge_taught = !self.cfg.brake_teacher.is_some_and(|b| b.teacher_only);
            let s = shortfalls_judging(scenes, &self.vocab, safety, judge_taught);
            let n = s.metres.len() / self.vocab.len().max(1);
            let device = batch.mask.device();
            batch.shortfall = Some(Tensor::from_data(
                burn::tensor::TensorData::new(s.metres, [n, self.vocab.len()]),
                &device,
            ));
        }
        batch
    }

    /// With closed-loop training on, the scenes `idx` of `train` rolled out by the current
    /// model ([`closed_loop_sample`]) and how far the rollouts drifted from the log.
    fn closed_loop_samples(
        &self,
        idx: &[usize],
        train: &[SceneSample],
    ) -> (Option<Vec<SceneSample>>, DriftStats) {
        let mut drift = DriftStats::default();
        let Some(setting) = self.cfg.closed_loop else {
            return (None, drift);
        };
        let model = self.model.valid();
        let device = self.device.clone().without_autodiff();
        let table = model.token_table(token_features(&self.vocab, &device));
        let rolled = idx
            .iter()
            .enumerate()
            .map(|(j, &i)| {
                let brake = self.cfg.brake_teacher.and_then(|b| {
                    let seed = sub_seed(self.cfg.seed ^ 0xB4A7E, self.state.step * 64 + j as u64);
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    (rng.random::<f32>() < b.share)
                        .then(|| plan(&train[i], &b, &mut rng))
                        .flatten()
                });
                let (s, d) = closed_loop_sample_braked(
                    &model,
                    &table,
                    &self.vocab,
                    &self.model_cfg,
                    &train[i],
                    setting,
                    brake.as_ref(),
                    &device,
                );
                drift.add(d);
                s
            })
            .collect();
        (Some(rolled), drift)
    }

    /// Forward, backward, clip and AdamW update on one batch.
    pub fn step_on(&mut self, batch: &Batch, lr: f64) -> StepStats {
        self.step_on_shards(std::slice::from_ref(batch), lr)
    }

    /// One update from the shards of one batch (each on its own device).
    pub fn step_on_shards(&mut self, shards: &[Batch], lr: f64) -> StepStats {
        let (mut grads, stats) = self.gradients(shards);
        clip_global_norm(&self.model, &mut grads, self.cfg.grad_clip);
        let model = self.model.clone();
        self.model = self.optim.step(lr, model, grads);
        stats
    }

    /// Gradients of the batch made of `shards`, summed on the model's device. Each shard's
    /// masked mean loss is weighted by its share of the targets, so the sum is the gradient
    /// of the whole batch's masked mean, however the scenes were split.
    ///
    /// Two or more shards run at once, one thread each (one per device, or one per CPU core
    /// on a CPU backend). Their dropout masks come from a stream seeded by (seed, step,
    /// shard), so the result does not depend on the scheduling; one shard keeps the backend
    /// RNG seeded per step.
    pub fn gradients(&self, shards: &[Batch]) -> (GradientsParams, StepStats) {
        let total: usize = shards.iter().map(|b| b.targets_counted).sum();
        let seed =
            |i: usize| sub_seed(self.cfg.seed ^ 0xD809_0D7A, self.state.step * 64 + i as u64);
        if shards.len() == 1 {
            // one shard: the seeded masks too (drawn in one fill, a tenth of the time burn's
            // per-element Bernoulli draws take)
            return with_dropout_seed(seed(0), || self.shard_gradients(&shards[0], 1.0, false));
        }
        let parts: Vec<(Option<GradientsParams>, StepStats)> = std::thread::scope(|sc| {
            let handles: Vec<_> = shards
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    sc.spawn(move || {
                        if b.targets_counted == 0 {
                            let stats = StepStats {
                                scenes: b.scenes,
                                ..StepStats::default()
                            };
                            return (None, stats);
                        }
                        let share = b.targets_counted as f64 / total.max(1) as f64;
                        let (g, s) =
                            with_dropout_seed(seed(i), || self.shard_gradients(b, share, true));
                        (Some(g), s)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                .collect()
        });
        let mut stats = StepStats::default();
        let mut sum = GradientsAccumulator::<Smart>::new();
        // summed in shard order, so the float sum is the same on every run
        for (g, s) in parts {
            stats.scenes += s.scenes;
            stats.correct += s.correct;
            stats.counted += s.counted;
            stats.loss += s.loss;
            if let Some(g) = g {
                sum.accumulate(&self.model, g);
            }
        }
        (sum.grads(), stats)
    }

    /// Forward and backward of one shard, its masked mean loss weighted by `share`; the
    /// gradients are moved to the model's device.
    fn shard_gradients(
        &self,
        b: &Batch,
        share: f64,
        weighted: bool,
    ) -> (GradientsParams, StepStats) {
        let dev = b.mask.device();
        let local = dev == self.device;
        // A shard of a threaded step works on its own fork (fresh autodiff leaves with the
        // same parameter ids): burn's autodiff graph registry deadlocks when two threads build
        // and run backward on graphs that share the parameter leaves.
        let model = if local && !weighted {
            self.model.clone()
        } else {
            self.model.clone().fork(&dev)
        };
        let table = model.token_table(self.token_feats.clone().to_device(&dev));
        let map_feat = model.encode_map(&b.map);
        let logits = model.forward(map_feat, &table, &b.agents);
        let (correct, counted) =
            token_accuracy(logits.clone().detach(), b.targets.clone(), b.mask.clone());
        let mask = match self.cfg.keyframes {
            Some(k) => b.keyframe_mask(k.weight, k.min_change),
            None => b.mask.clone(),
        };
        let mask = match self.cfg.brake_teacher {
            Some(t) => b.weigh_taught(mask, t.weight),
            None => mask,
        };
        let safety_logits = b.shortfall.as_ref().map(|_| logits.clone());
        let mut loss = self.cfg.loss.masked_mean(logits, b.targets.clone(), mask);
        if let (Some(safety), Some(short), Some(l)) = (self.cfg.safety, &b.shortfall, safety_logits)
        {
            let expected = (burn::tensor::activation::softmax(l, 1) * short.clone()).sum();
            let per_target = f64::from(safety.weight) / b.targets_counted.max(1) as f64;
            loss = loss + expected * per_target;
        }
        if weighted {
            loss = loss * share;
        }
        let stats = StepStats {
            scenes: b.scenes,
            correct,
            counted,
            loss: loss.clone().detach().into_scalar_f64(),
            ce: 0.0,
            drift_m: 0.0,
        };
        let mut raw = loss.backward();
        let mut g = match self.cfg.closed_loop {
            // CAT-K trains the attention of every agent block and the head only
            Some(c) if !c.all_params => {
                GradientsParams::from_params(&mut raw, &model, &model.closed_loop_params())
            }
            _ => GradientsParams::from_grads(raw, &model),
        };
        if !local {
            g = g.to_device(&self.device, &model);
        }
        (g, stats)
    }

    /// Loss and accuracy over `scenes` without gradients (batches of `batch_size`).
    pub fn evaluate(&self, scenes: &[SceneSample]) -> StepStats {
        let model = self.model.valid();
        let device = self.device.clone().without_autodiff();
        let feats = token_features(&self.vocab, &device);
        let table = model.token_table(feats);
        let mut total = StepStats::default();
        let (mut weighted, mut weighted_ce) = (0.0, 0.0);
        for chunk in scenes.chunks(self.cfg.batch_size.max(1)) {
            let refs: Vec<&SceneSample> = chunk.iter().collect();
            let b = build_batch::<ChaCha8Rng>(&refs, &self.model_cfg, None, &device);
            let map_feat = model.encode_map(&b.map);
            let logits = model.forward(map_feat, &table, &b.agents);
            let (c, n) = token_accuracy(logits.clone(), b.targets.clone(), b.mask.clone());
            let ce = Loss::Ce
                .masked_mean(logits.clone(), b.targets.clone(), b.mask.clone())
                .into_scalar_f64();
            weighted_ce += ce * n;
            let l = self
                .cfg
                .loss
                .masked_mean(logits, b.targets, b.mask)
                .into_scalar_f64();
            weighted += l * n;
            total.correct += c;
            total.counted += n;
            total.scenes += chunk.len();
        }
        if total.counted > 0.0 {
            total.loss = weighted / total.counted;
            total.ce = weighted_ce / total.counted;
        }
        total
    }

    /// The inference bundle of the current parameters.
    pub fn bundle(&self) -> Bundle {
        Bundle {
            meta: BundleMeta {
                model: self.model_cfg.clone(),
                map_tokens: self.map_tokens.clone(),
                loss: self.cfg.loss.name().into(),
                steps: self.state.step,
                precision: "f32".into(),
                sampling: None,
            },
            vocab: self.vocab.clone(),
            model: self.model.valid(),
        }
    }

    /// Writes a checkpoint directory as a whole: files and their checksums go to `DIR.tmp`,
    /// then the directory is swapped in (the previous one survives as `DIR.old` until the swap
    /// is done).
    pub fn save_checkpoint(&self, dir: &Path) -> Result<(), BundleError> {
        if !self.parameters_finite() {
            return Err(BundleError::Format {
                path: dir.display().to_string(),
                reason: format!(
                    "parameters are not finite after step {} (training diverged); the last \
                     checkpoint was kept",
                    self.state.step
                ),
            });
        }
        stopgo_core::io::replace_dir(dir, |tmp| {
            self.bundle().write_files(tmp, false)?;
            let fmt = |e: String| BundleError::Format {
                path: tmp.display().to_string(),
                reason: e,
            };
            let optim = self.optim.into_bytes().map_err(|e| fmt(e.to_string()))?;
            let optim = canonical_burnpack(optim).map_err(|e| fmt(e.to_string()))?;
            write_atomic(&tmp.join(OPTIM_FILE), &optim)?;
            let state =
                serde_json::to_string_pretty(&self.state).map_err(|e| fmt(e.to_string()))?;
            write_atomic(&tmp.join(STATE_FILE), state.as_bytes())?;
            let tc = serde_json::to_string_pretty(&self.cfg).map_err(|e| fmt(e.to_string()))?;
            write_atomic(&tmp.join(TRAIN_CONFIG_FILE), tc.as_bytes())?;
            let mut files = crate::bundle::FILES.to_vec();
            files.extend([OPTIM_FILE, STATE_FILE, TRAIN_CONFIG_FILE]);
            Manifest::of_files(tmp, &files)?.write(tmp)?;
            Ok(())
        })
    }

    /// Resumes from a checkpoint written by [`Trainer::save_checkpoint`] (falls back to
    /// `DIR.old` if a crash interrupted the swap); every file is checked against the
    /// checkpoint's checksums.
    pub fn load_checkpoint(dir: &Path, device: &Device) -> Result<Self, BundleError> {
        let dir = if dir.exists() {
            dir.to_path_buf()
        } else {
            stopgo_core::io::sibling(dir, ".old")
        };
        let device = device.clone().autodiff();
        let sums = stopgo_core::io::manifest::read_or_warn(&dir)?;
        let read = |name: &str| read_checked(&dir, name, sums.as_ref());
        let fmt = |name: &str, e: String| BundleError::Format {
            path: dir.join(name).display().to_string(),
            reason: e,
        };
        let meta = crate::bundle::parse_meta(
            &read(crate::bundle::CONFIG_FILE)?,
            &dir.join(crate::bundle::CONFIG_FILE),
        )?;
        let cfg: TrainConfig = serde_json::from_slice(&read(TRAIN_CONFIG_FILE)?)
            .map_err(|e| fmt(TRAIN_CONFIG_FILE, e.to_string()))?;
        cfg.validate().map_err(|e| fmt(TRAIN_CONFIG_FILE, e))?;
        let state: TrainState = serde_json::from_slice(&read(STATE_FILE)?)
            .map_err(|e| fmt(STATE_FILE, e.to_string()))?;
        let vocab = crate::bundle::parse_vocab(
            &read(crate::bundle::VOCAB_FILE)?,
            &dir.join(crate::bundle::VOCAB_FILE),
        )?;
        if vocab.len() != meta.model.vocab_size {
            return Err(fmt(
                crate::bundle::VOCAB_FILE,
                format!(
                    "vocabulary has {} tokens but the model predicts {}",
                    vocab.len(),
                    meta.model.vocab_size
                ),
            ));
        }
        let model = load_model(
            &meta.model,
            read(crate::bundle::MODEL_FILE)?,
            &device,
            &dir.join(crate::bundle::MODEL_FILE),
        )?
        .train();
        let mut t = Self::with_model(model, meta.model, cfg, vocab, meta.map_tokens, device);
        t.optim = t
            .optim
            .from_bytes(Bytes::from_bytes_vec(read(OPTIM_FILE)?))
            .map_err(|e| fmt(OPTIM_FILE, crate::bundle::one_line(&e.to_string())))?;
        t.state = state;
        Ok(t)
    }

    /// Every gradient value of `grads` in module order (0 where a parameter has none).
    pub fn gradient_values(&self, grads: &GradientsParams) -> Vec<f32> {
        struct Values<'a>(&'a GradientsParams, Vec<f32>);
        impl ModuleVisitor for Values<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                match self.0.get::<D>(param.id) {
                    Some(g) => self.1.extend(g.into_data().convert::<f32>().iter::<f32>()),
                    None => self
                        .1
                        .extend(std::iter::repeat_n(0.0, param.shape().num_elements())),
                }
            }
        }
        let mut v = Values(grads, Vec::new());
        self.model.visit(&mut v);
        v.1
    }

    /// Whether every parameter is finite (false after a diverged step).
    pub fn parameters_finite(&self) -> bool {
        struct Finite(bool);
        impl ModuleVisitor for Finite {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if self.0 {
                    let data = param.val().into_data().convert::<f32>();
                    self.0 = data.iter::<f32>().all(f32::is_finite);
                }
            }
        }
        let mut f = Finite(true);
        self.model.visit(&mut f);
        f.0
    }

    /// Every parameter value's f32 bits in module order (for bit-identity checks; records
    /// also hold parameter ids, which differ between runs).
    pub fn parameter_bytes(&self) -> Vec<u8> {
        struct Bits(Vec<u8>);
        impl ModuleVisitor for Bits {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let data = param.val().into_data().convert::<f32>();
                for v in data.iter::<f32>() {
                    self.0.extend_from_slice(&v.to_bits().to_le_bytes());
                }
            }
        }
        let mut b = Bits(Vec::new());
        self.model.visit(&mut b);
        b.0
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::safety::shortfalls;
    use crate::testdata::freeway;
    use stopgo_core::tokenizer::VocabConfig;

    pub(crate) fn data(n: usize, vocab: usize) -> (MotionVocab, Vec<SceneSample>) {
        let sc: Vec<_> = (0..n as u64).map(|s| freeway(s, 2, 3)).collect();
        let vocab = MotionVocab::build(
            &sc,
            &VocabConfig {
                size: vocab,
                ..VocabConfig::default()
            },
        )
        .expect("vocab");
        let m = MapTokenConfig::default();
        let s = sc
            .iter()
            .map(|s| SceneSample::from_scenario(s, &vocab, &m))
            .collect();
        (vocab, s)
    }

    /// The validation pass reports plain cross-entropy on one scale for every loss: the
    /// same parameters give the same CE under a CE run and a focal run, while the focal loss
    /// itself differs.
    #[test]
    fn evaluation_reports_plain_cross_entropy_for_every_loss() {
        let (vocab, scenes) = data(2, 48);
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let device = default_device().expect("backend");
        let trainer = |loss: Loss| {
            let tc = TrainConfig {
                loss,
                batch_size: 2,
                ..TrainConfig::default()
            };
            Trainer::new(
                cfg.clone(),
                tc,
                vocab.clone(),
                MapTokenConfig::default(),
                &device,
            )
        };
        let ce = trainer(Loss::Ce).evaluate(&scenes);
        let focal = trainer(Loss::Focal { gamma: 2.0 }).evaluate(&scenes);
        assert!(ce.counted > 0.0 && ce.ce > 1.0, "{ce:?}");
        assert!(
            (ce.ce - ce.loss).abs() < 1e-9,
            "a CE run: ce {} loss {}",
            ce.ce,
            ce.loss
        );
        assert!(
            (focal.ce - ce.ce).abs() < 1e-6 * ce.ce,
            "{} vs {}",
            focal.ce,
            ce.ce
        );
        assert!(
            focal.loss < ce.ce - 0.05,
            "focal {} ce {}",
            focal.loss,
            focal.ce
        );
    }

    /// Memorises 8 scenes (6 vehicles each, 768 targets). The model is nano with 16 Fourier
    /// bands, one map layer, two agent blocks and halved neighbour caps (4 map→map, 8
    /// map→agent: the 600 m synthetic roads make map edges most of the cost), so it passes
    /// 93 % in ≈ 130 steps, about a minute on 2 cores in the dev profile.
    /// nano with fewer layers and bands and no dropout: quick to train in a test.
    pub(crate) fn small_nano(vocab_size: usize) -> SmartConfig {
        SmartConfig {
            vocab_size,
            dropout: 0.0,
            hist_drop_prob: 0.0,
            fourier_bands: 16,
            map_layers: 1,
            agent_layers: 2,
            ..SmartConfig::nano()
        }
    }

    /// Every float parameter's values by id.
    fn params_by_id(m: &Smart) -> Vec<(burn::module::ParamId, Vec<f32>)> {
        struct All(Vec<(burn::module::ParamId, Vec<f32>)>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let v = p
                    .val()
                    .into_data()
                    .convert::<f32>()
                    .try_to_vec::<f32>()
                    .unwrap();
                self.0.push((p.id, v));
            }
        }
        let mut all = All(Vec::new());
        m.visit(&mut all);
        all.0
    }

    #[test]
    fn closed_loop_fine_tuning_trains_only_attention_and_head_and_cuts_the_drift() {
        let (vocab, scenes) = data(2, 64);
        let cfg = small_nano(vocab.len());
        let tc = TrainConfig {
            loss: Loss::Ce,
            lr: 3e-3,
            warmup_steps: 0,
            min_lr_ratio: 1.0,
            batch_size: 2,
            epochs: 200,
            closed_loop: Some(ClosedLoop {
                top_k: 8,
                all_params: false,
            }),
            ..TrainConfig::default()
        };
        let device = default_device().expect("backend");
        let mut t = Trainer::new(cfg, tc, vocab, MapTokenConfig::default(), &device);
        let before = params_by_id(&t.model);
        let first = t.train_step(&scenes);
        let mut last = first;
        for _ in 0..60 {
            last = t.train_step(&scenes);
        }
        println!(
            "closed loop: drift {:.2} m → {:.2} m",
            first.drift_m, last.drift_m
        );
        assert!(first.drift_m > 0.3, "{first:?}");
        assert!(last.drift_m < 0.6 * first.drift_m, "{first:?} → {last:?}");
        let trained = t.model.closed_loop_params();
        let after = params_by_id(&t.model);
        let (mut moved, mut kept) = (0, 0);
        for ((id, a), (_, b)) in before.iter().zip(&after) {
            if trained.contains(id) {
                moved += usize::from(a != b);
            } else {
                assert_eq!(a, b, "a frozen parameter changed");
                kept += 1;
            }
        }
        assert!(
            moved * 2 > trained.len() && kept > 10,
            "{moved} of {}, {kept}",
            trained.len()
        );
    }

    /// Logits of every node of `scenes` under `model` (with `cfg`'s edge features), and the
    /// same with the agent↔agent velocity channels zeroed (when there are any).
    fn logits_with_and_without_velocity(
        model: &Smart,
        cfg: &SmartConfig,
        vocab: &MotionVocab,
        scenes: &[SceneSample],
        device: &Device,
    ) -> (Vec<f32>, Vec<f32>) {
        let table = model.token_table(token_features(vocab, device));
        let refs: Vec<&SceneSample> = scenes.iter().collect();
        let b = crate::batch::build_batch::<rand_chacha::ChaCha8Rng>(&refs, cfg, None, device);
        let map = model.encode_map(&b.map);
        let run = |a: &crate::smart::AgentInput| {
            model
                .forward(map.clone(), &table, a)
                .into_data()
                .convert::<f32>()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let with = run(&b.agents);
        let mut zeroed = b.agents.clone();
        let c = cfg.a2a_channels();
        let keep: Vec<f32> = (0..c).map(|i| if i < 3 { 1.0 } else { 0.0 }).collect();
        zeroed.agent.rel = zeroed.agent.rel.clone()
            * Tensor::<3>::from_data(burn::tensor::TensorData::new(keep, [1, 1, c]), device);
        (with, run(&zeroed))
    }

    fn max_gap(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    /// `--fine-tune --a2a-velocity`: the fine-tuned model starts from the source's logits
    /// exactly (the new inputs are silent), training makes the logits depend on the closing
    /// speed, and the grown model saves and loads as it is.
    #[test]
    fn velocity_features_start_silent_in_a_fine_tune_and_then_reach_the_logits() {
        let (vocab, scenes) = data(2, 48);
        let cfg = small_nano(vocab.len());
        let device = default_device().expect("backend");
        let tc = TrainConfig {
            loss: Loss::Ce,
            lr: 3e-3,
            warmup_steps: 0,
            min_lr_ratio: 1.0,
            batch_size: 2,
            epochs: 100,
            ..TrainConfig::default()
        };
        let mut src = Trainer::new(
            cfg.clone(),
            tc.clone(),
            vocab.clone(),
            MapTokenConfig::default(),
            &device,
        );
        src.train_step(&scenes);
        let dir = std::env::temp_dir().join(format!("stopgo-a2a-vel-{}", std::process::id()));
        let (from, grown) = (dir.join("from"), dir.join("grown"));
        src.save_checkpoint(&from).expect("save");
        let (before, _) =
            logits_with_and_without_velocity(&src.model, &cfg, &vocab, &scenes, &device);

        let changes = ModelChanges {
            a2a_velocity: true,
            ..ModelChanges::default()
        };
        let mut t = Trainer::fine_tune(&from, tc, changes, &device).expect("fine-tune");
        assert!(t.model_cfg.a2a_velocity && t.model_cfg.a2a_channels() == 5);
        let (start, start_zeroed) =
            logits_with_and_without_velocity(&t.model, &t.model_cfg, &vocab, &scenes, &device);
        assert!(
            max_gap(&before, &start) < 1e-5,
            "{}",
            max_gap(&before, &start)
        );
        assert_eq!(max_gap(&start, &start_zeroed), 0.0, "silent at the start");

        for _ in 0..6 {
            t.train_step(&scenes);
        }
        let (after, after_zeroed) =
            logits_with_and_without_velocity(&t.model, &t.model_cfg, &vocab, &scenes, &device);
        let uses = max_gap(&after, &after_zeroed);
        println!("velocity channels move the logits by up to {uses:.4}");
        assert!(uses > 1e-3, "{uses}");

        t.save_checkpoint(&grown).expect("save the grown model");
        let back = Trainer::load_checkpoint(&grown, &device).expect("load the grown model");
        assert!(back.model_cfg.a2a_velocity);
        let (loaded, _) = logits_with_and_without_velocity(
            &back.model,
            &back.model_cfg,
            &vocab,
            &scenes,
            &device,
        );
        assert!(
            max_gap(&after, &loaded) < 1e-6,
            "{}",
            max_gap(&after, &loaded)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Expected shortfall (m per node with a leader) of the one-step safe gap under `t`'s
    /// current predictions on `scenes`.
    fn expected_shortfall(t: &Trainer, scenes: &[SceneSample], safety: &Safety) -> f64 {
        let refs: Vec<&SceneSample> = scenes.iter().collect();
        let s = shortfalls(&refs, &t.vocab, safety);
        let model = t.model.valid();
        let device = t.device.clone().without_autodiff();
        let table = model.token_table(token_features(&t.vocab, &device));
        let b = build_batch::<ChaCha8Rng>(&refs, &t.model_cfg, None, &device);
        let p = burn::tensor::activation::softmax(
            model.forward(model.encode_map(&b.map), &table, &b.agents),
            1,
        )
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap();
        assert_eq!(p.len(), s.metres.len());
        let sum: f64 = p.iter().zip(&s.metres).map(|(a, b)| f64::from(a * b)).sum();
        sum / s.with_leader.max(1) as f64
    }

    /// A trainer for the safety tests: plain CE at a high constant rate, batches of 2, the
    /// safety term and closed loop as given.
    fn safety_trainer(
        cfg: &SmartConfig,
        vocab: &MotionVocab,
        safety: Option<Safety>,
        closed_loop: Option<ClosedLoop>,
    ) -> Trainer {
        let tc = TrainConfig {
            loss: Loss::Ce,
            lr: 2e-3,
            warmup_steps: 0,
            min_lr_ratio: 1.0,
            batch_size: 2,
            epochs: 100,
            safety,
            closed_loop,
            ..TrainConfig::default()
        };
        assert!(tc.validate().is_ok());
        let device = default_device().expect("backend");
        Trainer::new(
            cfg.clone(),
            tc,
            vocab.clone(),
            MapTokenConfig::default(),
            &device,
        )
    }

    /// The safety term moves probability off the tokens that would leave no room to stop:
    /// after the same steps on the same scenes, the run with it expects a smaller shortfall
    /// than the run without. (What it costs in realism is measured on validation, not here:
    /// from an untrained model the term competes with the first steps of imitation.)
    #[test]
    fn the_safety_term_moves_probability_off_tokens_that_cannot_stop_in_time() {
        let (vocab, scenes) = data(2, 48);
        let cfg = small_nano(vocab.len());
        let safety = Safety::with_weight(1.0);
        let run = |with: bool| {
            let mut t = safety_trainer(&cfg, &vocab, with.then_some(safety), None);
            for _ in 0..12 {
                t.train_step(&scenes);
            }
            let ce = t.evaluate(&scenes).ce;
            (expected_shortfall(&t, &scenes, &safety), ce)
        };
        let (plain, plain_ce) = run(false);
        let (safe, safe_ce) = run(true);
        println!("expected shortfall {plain:.3} m → {safe:.3} m; CE {plain_ce:.3} → {safe_ce:.3}");
        assert!(
            plain > 0.05,
            "the scenes give the term something to act on: {plain}"
        );
        assert!(safe < 0.7 * plain, "{plain} → {safe}");
    }

    /// In closed loop the term judges the rollout's own gaps: the follower's rolled pose against
    /// its rolled leader, the states a late-braking model reaches. Those differ from the log's,
    /// and training on them lowers the expected shortfall of the model's own rollouts.
    #[test]
    fn in_closed_loop_the_safety_term_acts_on_the_rollouts_own_gaps() {
        let (vocab, scenes) = data(2, 48);
        let cfg = small_nano(vocab.len());
        let safety = Safety::with_weight(1.0);
        let closed = Some(ClosedLoop {
            top_k: 4,
            all_params: true,
        });
        let run = |with: bool| safety_trainer(&cfg, &vocab, with.then_some(safety), closed);
        let rolled = |t: &Trainer| t.closed_loop_samples(&[0, 1], &scenes).0.expect("rolled");
        // before training: the rollout's shortfalls are not the log's
        let fresh = run(true);
        let logged: Vec<&SceneSample> = scenes.iter().collect();
        let start = rolled(&fresh);
        let on_rollout = shortfalls(&start.iter().collect::<Vec<_>>(), &fresh.vocab, &safety);
        let on_log = shortfalls(&logged, &fresh.vocab, &safety);
        assert_eq!(on_rollout.metres.len(), on_log.metres.len());
        let differ = on_rollout
            .metres
            .iter()
            .zip(&on_log.metres)
            .filter(|(a, b)| (*a - *b).abs() > 0.1)
            .count();
        assert!(differ > 50, "{differ} token shortfalls differ");
        let trained = |with: bool| {
            let mut t = run(with);
            for _ in 0..12 {
                t.train_step(&scenes);
            }
            let r = rolled(&t);
            expected_shortfall(&t, &r, &safety)
        };
        let (plain, safe) = (trained(false), trained(true));
        println!("closed loop: expected shortfall {plain:.3} m → {safe:.3} m");
        assert!(plain > 0.05, "something to act on: {plain}");
        assert!(safe < 0.7 * plain, "{plain} → {safe}");
    }

    #[test]
    fn overfits_eight_scenarios() {
        let (vocab, scenes) = data(8, 128);
        let mut cfg = small_nano(vocab.len());
        cfg.pl2pl_neighbours = 4;
        cfg.pl2a_neighbours = 8;
        let max_steps = 260;
        let tc = TrainConfig {
            loss: Loss::Ce,
            lr: 2e-3,
            min_lr_ratio: 0.1,
            batch_size: 8,
            epochs: max_steps,
            ..TrainConfig::default()
        };
        let device = default_device().expect("backend");
        let mut t = Trainer::new(cfg, tc, vocab, MapTokenConfig::default(), &device);
        let first = t.train_step(&scenes);
        let mut last = first;
        while t.state.step < max_steps as u64 {
            last = t.train_step(&scenes);
            if last.accuracy() > 0.93 {
                break;
            }
        }
        let eval = t.evaluate(&scenes);
        println!(
            "overfit: step {} loss {:.3} → {:.3}, train acc {:.3}, eval acc {:.3} over {} targets",
            t.state.step,
            first.loss,
            last.loss,
            last.accuracy(),
            eval.accuracy(),
            eval.counted
        );
        assert!(
            first.accuracy() < 0.2,
            "starts near chance: {}",
            first.accuracy()
        );
        assert!(eval.counted > 700.0);
        assert!(eval.accuracy() > 0.9, "accuracy {}", eval.accuracy());
        assert!(last.loss < first.loss * 0.2);
    }

    #[test]
    fn an_epoch_of_repeated_indices_trains_as_the_repeated_copies_would() {
        let (vocab, scenes) = data(3, 48);
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let tc = TrainConfig {
            batch_size: 2,
            ..TrainConfig::default()
        };
        let device = default_device().expect("backend");
        let new = || {
            Trainer::new(
                cfg.clone(),
                tc.clone(),
                vocab.clone(),
                MapTokenConfig::default(),
                &device,
            )
        };
        let order = vec![0, 1, 1, 1, 2];
        let copies: Vec<SceneSample> = order.iter().map(|&i| scenes[i].clone()).collect();
        let mut a = new();
        let la: Vec<f64> = (0..4).map(|_| a.train_step(&copies).loss).collect();
        let mut b = new();
        b.set_epoch_scenes(order);
        assert_eq!(b.epoch_len(&scenes), 5);
        let lb: Vec<f64> = (0..4).map(|_| b.train_step(&scenes).loss).collect();
        assert_eq!(la, lb);
        assert_eq!(a.state, b.state);
        assert!(
            a.parameter_bytes() == b.parameter_bytes(),
            "parameters differ"
        );
    }

    #[test]
    fn resume_continues_bit_identically() {
        let (vocab, scenes) = data(3, 48);
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let tc = TrainConfig {
            batch_size: 2,
            epochs: 3,
            ..TrainConfig::default()
        };
        let device = default_device().expect("backend");
        let mut a = Trainer::new(
            cfg.clone(),
            tc.clone(),
            vocab.clone(),
            MapTokenConfig::default(),
            &device,
        );
        let la: Vec<f64> = (0..4).map(|_| a.train_step(&scenes).loss).collect();

        let mut b = Trainer::new(cfg, tc, vocab, MapTokenConfig::default(), &device);
        let mut lb: Vec<f64> = (0..2).map(|_| b.train_step(&scenes).loss).collect();
        let dir = std::env::temp_dir().join(format!("stopgo-resume-{}", std::process::id()));
        let ckpt = dir.join("checkpoint");
        b.save_checkpoint(&ckpt).expect("save");
        b.save_checkpoint(&ckpt)
            .expect("save over an existing checkpoint");
        drop(b);
        let mut c = Trainer::load_checkpoint(&ckpt, &device).expect("load");
        assert_eq!(c.state.step, 2);
        lb.extend((0..2).map(|_| c.train_step(&scenes).loss));
        assert_eq!(la, lb, "losses after resume differ");
        assert!(
            a.parameter_bytes() == c.parameter_bytes(),
            "parameters differ"
        );
        let init = |seed: u64| {
            let tc = TrainConfig {
                seed,
                ..c.cfg.clone()
            };
            let (cfg, vocab) = (c.model_cfg.clone(), c.vocab.clone());
            Trainer::new(cfg, tc, vocab, MapTokenConfig::default(), &device)
        };
        let (fresh, again, other) = (init(c.cfg.seed), init(c.cfg.seed), init(c.cfg.seed + 1));
        assert_eq!(
            fresh.parameter_bytes(),
            again.parameter_bytes(),
            "same seed, same init"
        );
        assert_ne!(
            fresh.parameter_bytes(),
            other.parameter_bytes(),
            "seed changes the init"
        );
        // one flipped byte in the optimizer state: an error naming the file, not a resume
        let optim = ckpt.join(OPTIM_FILE);
        let mut bytes = std::fs::read(&optim).expect("optim");
        let mid = bytes.len() / 2;
        bytes[mid] ^= 1;
        std::fs::write(&optim, bytes).expect("write");
        let err = Trainer::load_checkpoint(&ckpt, &device)
            .err()
            .expect("corrupt checkpoint")
            .to_string();
        assert!(
            err.contains(OPTIM_FILE) && err.contains("checksum mismatch"),
            "{err}"
        );
        assert!(!stopgo_core::io::sibling(&ckpt, ".tmp").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Two shards (here both on the CPU device, as two GPUs would be) give the gradient of
    /// the whole batch, and a data-parallel step trains.
    #[test]
    fn data_parallel_shards_sum_to_the_batch_gradient() {
        let (vocab, mut scenes) = data(2, 48);
        // a smaller third scene, so the two shards hold different numbers of targets
        let small = freeway(9, 1, 2);
        scenes.push(SceneSample::from_scenario(
            &small,
            &vocab,
            &MapTokenConfig::default(),
        ));
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        cfg.dropout = 0.0;
        cfg.hist_drop_prob = 0.0;
        let device = default_device().expect("backend");
        let mut t = Trainer::new(
            cfg.clone(),
            TrainConfig {
                batch_size: 3,
                ..TrainConfig::default()
            },
            vocab,
            MapTokenConfig::default(),
            &device,
        );
        let refs: Vec<&SceneSample> = scenes.iter().collect();
        let none = None::<&mut ChaCha8Rng>;
        let whole = build_batch(&refs, &cfg, none, &t.device);
        let parts = shards(&refs, 2);
        assert_eq!(parts.iter().map(Vec::len).collect::<Vec<_>>(), [2, 1]);
        let split: Vec<Batch> = parts
            .iter()
            .map(|p| build_batch::<ChaCha8Rng>(p, &cfg, None, &t.device))
            .collect();
        assert_ne!(split[0].targets_counted, split[1].targets_counted * 2);
        let (g1, s1) = t.gradients(std::slice::from_ref(&whole));
        let (g2, s2) = t.gradients(&split);
        let (a, b) = (t.gradient_values(&g1), t.gradient_values(&g2));
        let scale = a.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = a
            .iter()
            .zip(&b)
            .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(scale > 1e-3, "gradients are not trivially zero: {scale}");
        assert!(worst <= 1e-4 * scale, "max diff {worst} vs max |g| {scale}");
        assert!(
            (s1.loss - s2.loss).abs() < 1e-5 * s1.loss,
            "{} vs {}",
            s1.loss,
            s2.loss
        );
        assert_eq!(
            (s1.counted, s1.correct, s1.scenes),
            (s2.counted, s2.correct, s2.scenes)
        );

        t.set_data_parallel(&[device.clone(), device.clone()]);
        assert_eq!(t.shard_devices.len(), 2);
        let before = t.parameter_bytes();
        let s = t.train_step(&scenes);
        assert_eq!(s.scenes, 3);
        assert!(s.loss.is_finite() && s.loss > 0.0);
        assert_ne!(before, t.parameter_bytes(), "the step updates the model");
    }

    #[test]
    fn threaded_shards_with_dropout_train_the_same_on_every_run() {
        let (vocab, scenes) = data(4, 48);
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        assert!(cfg.dropout > 0.0 && cfg.hist_drop_prob > 0.0);
        let device = default_device().expect("backend");
        let run = |threads: usize| {
            let mut t = Trainer::new(
                cfg.clone(),
                TrainConfig {
                    batch_size: 4,
                    ..TrainConfig::default()
                },
                vocab.clone(),
                MapTokenConfig::default(),
                &device,
            );
            t.set_data_parallel(&vec![device.clone(); threads]);
            let losses: Vec<f64> = (0..2).map(|_| t.train_step(&scenes).loss).collect();
            (losses, t.parameter_bytes())
        };
        let (la, pa) = run(2);
        let (lb, pb) = run(2);
        assert_eq!(la, lb, "losses of two threaded runs differ");
        assert!(pa == pb, "parameters of two threaded runs differ");
        // one thread draws other dropout masks over another batch split: a different run
        let (_, p1) = run(1);
        assert!(p1 != pa);
    }

    #[test]
    fn cosine_schedule_and_batches() {
        let (vocab, _) = data(1, 16);
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let device = default_device().expect("backend");
        let mut t = Trainer::new(
            cfg,
            TrainConfig {
                lr: 5e-4,
                // batches of 8: 20 scenes make 3 steps per epoch
                batch_size: 8,
                ..TrainConfig::default()
            },
            vocab,
            MapTokenConfig::default(),
            &device,
        );
        t.cfg.warmup_steps = 0;
        assert!((t.lr_at(0, 100) - 5e-4).abs() < 1e-12);
        assert!((t.lr_at(50, 100) - 0.5 * (5e-4 + 5e-6)).abs() < 1e-12);
        assert!((t.lr_at(100, 100) - 5e-6).abs() < 1e-12);
        t.cfg.warmup_steps = 100;
        // A 100-step run warms up over its first 10 steps only.
        assert!((t.lr_at(0, 100) - 5e-5).abs() < 1e-12);
        // 100 warm-up steps in a 2000-step run: linear to the peak, then the cosine.
        assert!((t.lr_at(0, 2000) - 5e-6).abs() < 1e-12);
        assert!((t.lr_at(99, 2000) - 5e-4).abs() < 1e-12);
        assert!((t.lr_at(49, 2000) - 2.5e-4).abs() < 1e-12);
        assert!((t.lr_at(100, 2000) - 5e-4).abs() < 1e-12);
        assert!((t.lr_at(1050, 2000) - 0.5 * (5e-4 + 5e-6)).abs() < 1e-12);
        t.state.steps_per_epoch = t.steps_for(20);
        assert_eq!(t.state.steps_per_epoch, 3);
        let mut seen: Vec<usize> = (0..3).flat_map(|s| t.batch_indices(s, 20)).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..20).collect::<Vec<_>>());
        assert_ne!(t.batch_indices(0, 20), t.batch_indices(3, 20));
        // 32 epochs of 3 steps = 96; a 10-step cap makes the schedule decay within 10 steps
        assert_eq!(t.total_steps(), 96);
        t.cfg.max_steps = Some(10);
        assert_eq!(t.total_steps(), 10);
        assert!((t.lr_at(10, t.total_steps()) - 5e-6).abs() < 1e-12);
        t.cfg.max_steps = Some(1000);
        assert_eq!(t.total_steps(), 96);
    }
}
