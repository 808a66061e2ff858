//! `stopgo train`: teacher-forced training of SMART on a directory of scenario shards.

use crate::progress;
use crate::run_log::RunLog;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use stopgo_core::Scenario;
use stopgo_core::data::SplitFiles;
use stopgo_core::tokenizer::{MapTokenConfig, MotionVocab, VocabConfig};
use stopgo_model::SmartConfig;
use stopgo_model::backend::{Backend, device, devices};
use stopgo_model::batch::{SceneSample, braking_epoch, keyframe_share};
use stopgo_model::closed_loop::ClosedLoop;
use stopgo_model::loss::Loss;
use stopgo_model::safety::{Safety, shortfalls};
use stopgo_model::train::run::{RunEnd, RunError, RunSettings};
use stopgo_model::train::{BrakingScenes, Keyframes, ModelChanges, TrainConfig, Trainer};

/// Train the SMART next-token model (AdamW, cosine schedule, gradient clipping 0.5).
///
/// Reads `train*` shards for training and `val*` shards for validation from `--data`; builds
/// the motion vocabulary from the training scenarios (saved with the model); writes
/// `metrics.csv` (per step), `val.csv` (per epoch), `loss.png`, checkpoints in
/// `OUT/checkpoint/` every `--checkpoint-every` steps, on Ctrl-C and at the end, and the final
/// inference bundle in `OUT/model/`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory of scenario TFRecord shards (train*, val*).
    #[arg(long, required_unless_present = "bench")]
    pub data: Option<PathBuf>,
    /// Loss: ce, ls (label smoothing 0.1, the default; ce with --closed-loop), focal (γ 2) or
    /// sce (symmetric CE). A resumed run keeps its loss.
    #[arg(long, value_parser = crate::experiment::parse_loss)]
    pub loss: Option<Loss>,
    /// Model size: paper (≈ 8 M parameters), tiny (the default), nano (≈ 1 M) or freeway
    /// (nano with 16 Fourier bands and 8 map tokens per agent: cheaper per scene). A resumed
    /// run keeps its model.
    #[arg(long, value_parser = ["paper", "tiny", "nano", "freeway"])]
    pub config: Option<String>,
    /// Output directory. One that already holds a run is refused unless `--resume` continues
    /// it or `--overwrite` replaces it.
    #[arg(long, default_value = "runs/smart")]
    pub out: PathBuf,
    /// Passes over the training data (default 32). Given with --resume it replaces the saved
    /// count: the run, and its cosine schedule, then end at the new total.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Scenes per optimizer step (default 2: per scene seen, batches of 2 learn far faster
    /// than 8 at the same speed, runs/RECIPE.md). A resumed run keeps its batch size.
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Peak learning rate (default 1e-3); given with --resume it replaces the saved one.
    #[arg(long, allow_negative_numbers = true)]
    pub lr: Option<f64>,
    /// Seed of the initialisation, the epoch shuffles and dropout (default 817). A resumed run
    /// keeps its seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Motion vocabulary size (default 512; built from the training data). A resumed run
    /// keeps its vocabulary.
    #[arg(long)]
    pub vocab_size: Option<usize>,
    /// Steps between checkpoints (may change on --resume: it does not change the run).
    #[arg(long, default_value_t = TrainJob::CHECKPOINT_EVERY)]
    pub checkpoint_every: u64,
    /// Also keep an f16 snapshot of the model every N steps in OUT/snapshots/step-NNNNNN (one
    /// is always kept after each epoch's validation pass; 0: only those). Snapshots are what
    /// `stopgo curve` scores to draw learning curves; each is about 2.5 MB for nano. May
    /// change on --resume.
    #[arg(long, default_value_t = 0)]
    pub snapshot_every: u64,
    /// Continue from OUT/checkpoint (bit-identical to an uninterrupted run).
    #[arg(long, conflicts_with = "overwrite")]
    pub resume: bool,
    /// Delete the run already in OUT (checkpoint, model, metrics) and start afresh.
    #[arg(long)]
    pub overwrite: bool,
    /// Start this run from another run's checkpoint (RUN/checkpoint): its model, optimizer
    /// state, step, vocabulary, seed and learning-rate schedule, then train on from there with
    /// --loss (the one setting it changes; --lr, --epochs and --max-steps act as with
    /// --resume). OUT gets the source's metrics up to that step and `warm_start.json` naming
    /// it. The same command continues the branch later, like --resume. Used to compare losses
    /// from one shared start.
    #[arg(long, value_name = "RUN", conflicts_with_all = ["resume", "validate", "bench"])]
    pub warm_start: Option<PathBuf>,
    /// Fine-tune a trained model: a new run (step 0, fresh AdamW, this command's schedule,
    /// 1 epoch by default) that starts from the parameters, model and vocabulary of MODEL (an
    /// exported model folder such as models/ls, or RUN/checkpoint). The data is tokenized with
    /// MODEL's vocabulary. OUT gets `fine_tune.json` naming MODEL; the same command continues
    /// the run later, like --resume. Usually with --closed-loop and a small --lr (5e-5).
    #[arg(long, value_name = "MODEL", conflicts_with_all = ["resume", "warm_start", "validate", "bench", "config", "vocab_size", "token_ids"])]
    pub fine_tune: Option<PathBuf>,
    /// Closed-loop supervised fine-tuning as in CAT-K: at every token step the model drives
    /// the scene on its own rollout, rolls on with the one of its top-k tokens nearest the
    /// logged next pose, and is trained (cross-entropy) on the token nearest the log from the
    /// rollout's pose. Only the agent blocks' attention and the head are trained unless
    /// --closed-loop-all-params. A resumed run keeps its setting.
    #[arg(long)]
    pub closed_loop: bool,
    /// With --fine-tune: agent↔agent neighbours per agent (the model's own otherwise; nano
    /// has 8). The attention weights do not depend on it; more slots let a follower see its
    /// leader past the vehicles beside it.
    #[arg(long, requires = "fine_tune")]
    pub a2a_neighbours: Option<usize>,
    /// Give every agent↔agent edge the neighbour's velocity relative to the agent (closing
    /// speed), besides SMART's relative pose: a new run's model, or with --fine-tune added to
    /// the source model, starting silent (its predictions are the source's until training
    /// moves them). A resumed run keeps its model.
    #[arg(long)]
    pub a2a_velocity: bool,
    /// Candidate tokens per closed-loop step (CAT-K: 32).
    #[arg(long, default_value_t = 32, requires = "closed_loop")]
    pub closed_loop_top_k: usize,
    /// Closed-loop training updates every parameter, not only attention and head.
    #[arg(long, requires = "closed_loop")]
    pub closed_loop_all_params: bool,
    /// Keyframe weighting against the copycat shortcut: targets whose speed differs from the
    /// input token's by at least --keyframe-change m/s weigh W times the others (the onsets
    /// of braking and starting, which repeating the last motion gets wrong); with
    /// --closed-loop, measured from the rollout's pose to its target.
    /// 1 weighs all alike. A resumed run keeps its setting.
    #[arg(long, value_name = "W")]
    pub keyframe_weight: Option<f32>,
    /// Speed change per token step (0.5 s) that makes a keyframe, in m/s (1 m/s is 2 m/s²).
    #[arg(
        long,
        value_name = "M_PER_S",
        default_value_t = 1.0,
        requires = "keyframe_weight"
    )]
    pub keyframe_change: f32,
    /// Oversampling of the rare hard brakes: every training scene in which some vehicle's
    /// logged future slows at --braking-decel m/s² or harder appears N times per epoch (1:
    /// once, as every other scene). A resumed run keeps its setting.
    #[arg(long, value_name = "N")]
    pub braking_scenes: Option<usize>,
    /// Deceleration between consecutive token steps that makes a braking scene, m/s².
    #[arg(
        long,
        value_name = "M_PER_S2",
        default_value_t = 3.0,
        requires = "braking_scenes"
    )]
    pub braking_decel: f32,
    /// Safety term: the loss also pays W per metre of expected shortfall of the one-step safe
    /// gap to the leader under the predicted distribution (a token falls short when, after it,
    /// follower and leader braking at --safety-decel could not both stop --safety-gap apart).
    /// It teaches the consequence of the tokens a logged follower did not take. With
    /// --closed-loop it judges the rollout's own gaps. A resumed run keeps its setting.
    #[arg(long, value_name = "W")]
    pub safety_weight: Option<f32>,
    /// Deceleration the safety term assumes both vehicles can stop with, m/s².
    #[arg(long, value_name = "M_PER_S2", default_value_t = Safety::DEFAULT_DECEL, requires = "safety_weight")]
    pub safety_decel: f32,
    /// Gap the safety term keeps at a stop, m.
    #[arg(long, value_name = "M", default_value_t = Safety::DEFAULT_STANDSTILL_M, requires = "safety_weight")]
    pub safety_gap: f32,
    /// Reaction time the safety term allows at the token's end speed before braking, s (one
    /// token: the model sees its leader's last token and commits to its own for 0.5 s).
    #[arg(long, value_name = "S", default_value_t = Safety::DEFAULT_REACTION_S, requires = "safety_weight")]
    pub safety_reaction: f32,
    /// Reaction time while the leader brakes (its last token sheds speed at ≥
    /// --safety-braking-decel), s; 0 (default): --safety-reaction always. A longer one asks
    /// for the answer to a braking leader without asking for longer gaps in steady following.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.0,
        requires = "safety_weight"
    )]
    pub safety_braking_reaction: f32,
    /// Leader deceleration (m/s²) from which --safety-braking-reaction applies.
    #[arg(
        long,
        value_name = "M_PER_S2",
        default_value_t = 2.0,
        requires = "safety_weight"
    )]
    pub safety_braking_decel: f32,
    /// CPU backend: flex (default: measured 2.3× faster than ndarray, see `--bench`) or
    /// ndarray; wgpu needs a build with the `wgpu` feature.
    #[arg(long, default_value = "flex", value_parser = ["ndarray", "flex", "wgpu"])]
    pub backend: String,
    /// Data-parallel training: each step's scenes are split into this many shards, trained
    /// at once and their gradients summed (default 1). wgpu: discrete GPUs 0..N; CPU
    /// backends: one thread per shard (measured 0.66–1.15× on 2 cores: burn's autodiff
    /// serialises much of the threads' work; see `--bench --data`).
    #[arg(long)]
    pub devices: Option<usize>,
    /// Use at most this many training scenarios. A resumed run must see the training set it
    /// started with (same --data and --max-scenarios).
    #[arg(long)]
    pub max_scenarios: Option<usize>,
    /// Train for at most this many optimizer steps; the cosine schedule spans them, and the
    /// run ends with a validation pass. Saved in the checkpoint; given with --resume it
    /// replaces the saved cap (changing the schedule from there on).
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Disable dropout (and history dropout), e.g. to overfit. A resumed run keeps its dropout.
    #[arg(long)]
    pub no_dropout: bool,
    /// Give every motion token a learned embedding row of its own, added to the one computed
    /// from its contour (a new run's model; a resumed run keeps its model).
    #[arg(long)]
    pub token_ids: bool,
    #[arg(long)]
    pub quiet: bool,
    /// Measure instead of training (synthetic 32-vehicle scenes, every compiled CPU backend):
    /// training scenes/s, rollout ms per token step, 32 rollouts' wall time, GFLOP/s.
    #[arg(long)]
    pub bench: bool,
    /// Train nothing: load OUT/checkpoint and print its validation loss, plain cross-entropy
    /// (comparable with `stopgo vocab ngram`'s held-out trigram) and token accuracy over the
    /// `val*` shards of --data. Writes no file, so it may run beside the training of OUT.
    #[arg(long, conflicts_with_all = ["resume", "overwrite", "bench"])]
    pub validate: bool,
    /// Optimizer steps timed by --bench.
    #[arg(long, default_value_t = 5)]
    pub bench_steps: usize,
}

const DEFAULT_LOSS: &str = "ls";
const DEFAULT_CONFIG: &str = "tiny";
pub(crate) const DEFAULT_BATCH_SIZE: usize = 2;
const DEFAULT_VOCAB_SIZE: usize = 512;

/// One training run, typed: what `stopgo train` runs once its flags have their defaults, and
/// what `stopgo demo` and `stopgo sweep` build directly.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainJob {
    /// Directory of scenario shards (train*, val*).
    pub data: PathBuf,
    pub out: PathBuf,
    /// Model preset of a new run (paper, tiny, nano).
    pub config: String,
    /// Loss, learning rate, batch size, epochs, step cap and seed of a new run.
    pub train: TrainConfig,
    /// Motion vocabulary size of a new run.
    pub vocab_size: usize,
    /// Dropout and history dropout as the preset has them (off: both zero).
    pub dropout: bool,
    /// Per-token learned embedding rows (`SmartConfig::token_ids`) in a new run's model.
    pub token_ids: bool,
    /// Training scenarios used at most.
    pub max_scenarios: Option<usize>,
    pub checkpoint_every: u64,
    /// Extra snapshot interval in steps (0: a snapshot after each epoch only).
    pub snapshot_every: u64,
    pub backend: Backend,
    /// Data-parallel shards per step.
    pub devices: usize,
    /// Delete a run already in `out` and start afresh.
    pub overwrite: bool,
    pub quiet: bool,
    /// Start a new run from this model's parameters ([`Trainer::fine_tune`]).
    pub fine_tune: Option<PathBuf>,
    /// Agent↔agent slots of the fine-tuned model (the source's when `None`).
    pub a2a_neighbours: Option<usize>,
    /// Agent↔agent velocity features (`SmartConfig::a2a_velocity`) in the new or fine-tuned
    /// model.
    pub a2a_velocity: bool,
}

impl TrainJob {
    /// Steps between checkpoints by default.
    pub const CHECKPOINT_EVERY: u64 = 500;

    /// A new run with the command line's defaults for everything but the loss and the model.
    pub fn new(data: PathBuf, out: PathBuf, loss: Loss, config: &str) -> Self {
        TrainJob {
            data,
            out,
            config: config.to_string(),
            train: TrainConfig {
                loss,
                batch_size: DEFAULT_BATCH_SIZE,
                ..TrainConfig::default()
            },
            vocab_size: DEFAULT_VOCAB_SIZE,
            dropout: true,
            token_ids: false,
            max_scenarios: None,
            checkpoint_every: Self::CHECKPOINT_EVERY,
            snapshot_every: 0,
            backend: Backend::Flex,
            devices: 1,
            overwrite: false,
            quiet: false,
            fine_tune: None,
            a2a_neighbours: None,
            a2a_velocity: false,
        }
    }
}

impl Args {
    /// The run these arguments describe (for `--resume`, the flags are applied to the
    /// checkpoint separately).
    fn job(&self) -> Result<TrainJob> {
        let data = self.data.clone().context("--data is required")?;
        // CAT-K fine-tunes with plain cross-entropy
        let default_loss = if self.closed_loop { "ce" } else { DEFAULT_LOSS };
        let loss = match self.loss {
            Some(l) => l,
            None => crate::experiment::parse_loss(default_loss).map_err(anyhow::Error::msg)?,
        };
        let config = self.config.as_deref().unwrap_or(DEFAULT_CONFIG);
        let mut job = TrainJob::new(data, self.out.clone(), loss, config);
        let t = &mut job.train;
        t.lr = self.lr.unwrap_or(t.lr);
        t.batch_size = self.batch_size.unwrap_or(t.batch_size);
        t.epochs = self.epochs.unwrap_or(t.epochs);
        t.max_steps = self.max_steps;
        t.seed = self.seed.unwrap_or(t.seed);
        job.vocab_size = self.vocab_size.unwrap_or(job.vocab_size);
        job.dropout = !self.no_dropout;
        job.token_ids = self.token_ids;
        job.max_scenarios = self.max_scenarios;
        job.checkpoint_every = self.checkpoint_every;
        job.snapshot_every = self.snapshot_every;
        job.backend = Backend::parse(&self.backend).context("unknown backend")?;
        // One shard by default: threaded shards on a CPU backend measured 0.66–1.15× here
        // (burn's autodiff registers every operation under one process-wide lock;
        // `--bench --data`).
        job.devices = self.devices.unwrap_or(1);
        job.overwrite = self.overwrite;
        job.quiet = self.quiet;
        job.fine_tune = self.fine_tune.clone();
        job.a2a_neighbours = self.a2a_neighbours;
        job.a2a_velocity = self.a2a_velocity;
        let t = &mut job.train;
        if self.fine_tune.is_some() && self.epochs.is_none() {
            t.epochs = 1;
        }
        t.closed_loop = self.closed_loop.then_some(ClosedLoop {
            top_k: self.closed_loop_top_k,
            all_params: self.closed_loop_all_params,
        });
        t.keyframes = self
            .keyframe_weight
            .filter(|&w| w != 1.0)
            .map(|weight| Keyframes {
                weight,
                min_change: self.keyframe_change,
            });
        t.braking_scenes = self
            .braking_scenes
            .filter(|&n| n > 1)
            .map(|repeat| BrakingScenes {
                repeat,
                min_decel: self.braking_decel,
            });
        t.safety = self.safety_weight.map(|weight| Safety {
            weight,
            decel: self.safety_decel,
            standstill_m: self.safety_gap,
            reaction_s: self.safety_reaction,
            braking_reaction_s: self.safety_braking_reaction,
            braking_decel: self.safety_braking_decel,
        });
        Ok(job)
    }
}

/// Training scenes the safety term's start-up line is measured on.
const SAFETY_SHARE_SCENES: usize = 300;

/// Files and folders of a run in OUT (what `--overwrite` deletes).
const RUN_FILES: [&str; 13] = [
    SNAPSHOTS_DIR,
    "checkpoint",
    "checkpoint.old",
    WARM_START_FILE,
    FINE_TUNE_FILE,
    "checkpoint.tmp",
    "model",
    "model.old",
    "model.tmp",
    "metrics.csv",
    "val.csv",
    "loss.png",
    "loss.tmp.png",
];

/// Refuses to start over a run in `out` unless it is resumed or `overwrite` deletes it.
fn claim_out(out: &Path, resume: bool, overwrite: bool) -> Result<()> {
    let found: Vec<&str> = RUN_FILES
        .iter()
        .copied()
        .filter(|f| out.join(f).exists())
        .collect();
    if resume || found.is_empty() {
        return Ok(());
    }
    if !overwrite {
        bail!(
            "{} already holds a training run ({}): pass --resume to continue it or --overwrite \
             to replace it",
            out.display(),
            found.join(", ")
        );
    }
    for f in found {
        let p = out.join(f);
        let r = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        r.with_context(|| format!("--overwrite: removing {}", p.display()))?;
    }
    Ok(())
}

/// The argument checks that need no data.
fn check_args(args: &Args) -> Result<()> {
    if args.batch_size == Some(0) {
        bail!("--batch-size must be at least 1");
    }
    if args.epochs == Some(0) {
        bail!("--epochs must be at least 1");
    }
    if args.max_steps == Some(0) {
        bail!("--max-steps must be at least 1");
    }
    if args.checkpoint_every == 0 {
        bail!("--checkpoint-every must be at least 1");
    }
    if let Some(v) = args.vocab_size
        && v < 2
    {
        bail!("--vocab-size must be at least 2, got {v}");
    }
    if let Some(lr) = args.lr
        && !(lr.is_finite() && lr > 0.0)
    {
        bail!("--lr must be a positive number, got {lr}");
    }
    if args.a2a_neighbours.is_some_and(|k| !(1..=64).contains(&k)) {
        bail!("--a2a-neighbours must be in 1..=64");
    }
    if args.closed_loop && args.closed_loop_top_k == 0 {
        bail!("--closed-loop-top-k must be at least 1");
    }
    if let Some(w) = args.keyframe_weight
        && !(w.is_finite() && w >= 1.0)
    {
        bail!("--keyframe-weight must be a number ≥ 1, got {w}");
    }
    if !(args.keyframe_change.is_finite() && args.keyframe_change > 0.0) {
        bail!(
            "--keyframe-change must be a positive number of m/s, got {}",
            args.keyframe_change
        );
    }
    if let Some(weight) = args.safety_weight {
        let s = Safety {
            weight,
            decel: args.safety_decel,
            standstill_m: args.safety_gap,
            reaction_s: args.safety_reaction,
            braking_reaction_s: args.safety_braking_reaction,
            braking_decel: args.safety_braking_decel,
        };
        s.validate()
            .map_err(|e| anyhow::anyhow!("--safety-weight: {e}"))?;
    }
    if args.braking_scenes == Some(0) {
        bail!("--braking-scenes must be at least 1 (1 repeats nothing)");
    }
    if !(args.braking_decel.is_finite() && args.braking_decel > 0.0) {
        bail!(
            "--braking-decel must be a positive number of m/s², got {}",
            args.braking_decel
        );
    }
    Ok(())
}

/// The error for a flag given with `--resume` whose value differs from the run's: it would
/// change the run's trajectory, so a resumed run keeps the saved value.
fn kept(flag: &str, given: &str, what: &str, saved: &str, ckpt: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{flag}{given} differs from the {what} of the run in {} ({saved}): a resumed run keeps \
         its {what} (drop {flag}, or train into a new folder)",
        ckpt.display()
    )
}

/// Applies the flags given with `--resume` to the loaded run: those that would change what
/// has been trained (loss, model, batch size, seed, vocabulary, dropout) are refused unless they
/// equal the saved values; --lr, --epochs and --max-steps take effect with a line saying so and
/// how the learning-rate schedule moves. --checkpoint-every, --backend, --devices and --quiet
/// are not saved and simply apply; the training set is checked after loading it.
fn apply_resume_flags(args: &Args, t: &mut Trainer, ckpt: &Path) -> Result<()> {
    if let Some(l) = &args.loss
        && l.name() != t.cfg.loss.name()
    {
        return Err(kept(
            "--loss",
            &format!(" {}", l.name()),
            "loss",
            t.cfg.loss.name(),
            ckpt,
        ));
    }
    if let Some(c) = &args.config
        && *c != t.model_cfg.name
    {
        return Err(kept(
            "--config",
            &format!(" {c}"),
            "model",
            &t.model_cfg.name,
            ckpt,
        ));
    }
    if let Some(b) = args.batch_size
        && b != t.cfg.batch_size
    {
        let saved = t.cfg.batch_size.to_string();
        return Err(kept(
            "--batch-size",
            &format!(" {b}"),
            "batch size",
            &saved,
            ckpt,
        ));
    }
    if let Some(seed) = args.seed
        && seed != t.cfg.seed
    {
        let saved = t.cfg.seed.to_string();
        return Err(kept("--seed", &format!(" {seed}"), "seed", &saved, ckpt));
    }
    if let Some(v) = args.vocab_size
        && v != t.vocab.config.size
    {
        let saved = format!("{}, {} tokens built", t.vocab.config.size, t.vocab.len());
        return Err(kept(
            "--vocab-size",
            &format!(" {v}"),
            "vocabulary size",
            &saved,
            ckpt,
        ));
    }
    if args.no_dropout && (t.model_cfg.dropout != 0.0 || t.model_cfg.hist_drop_prob != 0.0) {
        let saved = format!(
            "dropout {}, history dropout {}",
            t.model_cfg.dropout, t.model_cfg.hist_drop_prob
        );
        return Err(kept("--no-dropout", "", "dropout", &saved, ckpt));
    }
    if args.token_ids && !t.model_cfg.token_ids {
        let saved = "a model without per-token rows";
        return Err(kept("--token-ids", "", "model", saved, ckpt));
    }
    if args.a2a_velocity && !t.model_cfg.a2a_velocity {
        let saved = "a model without agent↔agent velocity features";
        return Err(kept("--a2a-velocity", "", "model", saved, ckpt));
    }
    if let Some(w) = args.keyframe_weight
        && t.cfg.keyframes.map_or(1.0, |k| k.weight) != w
    {
        let saved = t
            .cfg
            .keyframes
            .map_or("no keyframe weighting".to_string(), |k| {
                format!("keyframe weight {}", k.weight)
            });
        return Err(kept(
            "--keyframe-weight",
            &format!(" {w}"),
            "loss",
            &saved,
            ckpt,
        ));
    }
    if let Some(w) = args.safety_weight
        && t.cfg.safety.map(|s| s.weight) != Some(w)
    {
        let saved = t.cfg.safety.map_or("no safety term".to_string(), |s| {
            format!("safety weight {}", s.weight)
        });
        return Err(kept(
            "--safety-weight",
            &format!(" {w}"),
            "loss",
            &saved,
            ckpt,
        ));
    }
    if let Some(n) = args.braking_scenes
        && t.cfg.braking_scenes.map_or(1, |b| b.repeat) != n
    {
        let saved = t
            .cfg
            .braking_scenes
            .map_or("no braking-scene repeats".to_string(), |b| {
                format!("braking scenes ×{}", b.repeat)
            });
        return Err(kept(
            "--braking-scenes",
            &format!(" {n}"),
            "training set",
            &saved,
            ckpt,
        ));
    }
    if args.closed_loop && t.cfg.closed_loop.is_none() {
        return Err(kept(
            "--closed-loop",
            "",
            "training",
            "teacher forcing",
            ckpt,
        ));
    }
    let step = t.state.step;
    let (old_total, old_lr) = (t.total_steps(), t.lr_at(step, t.total_steps()));
    let mut notes = Vec::new();
    if let Some(lr) = args.lr
        && lr != t.cfg.lr
    {
        notes.push(format!(
            "--lr {lr:e} replaces the checkpoint's peak learning rate ({:e})",
            t.cfg.lr
        ));
        t.cfg.lr = lr;
    }
    let mut length = Vec::new();
    if let Some(e) = args.epochs
        && e != t.cfg.epochs
    {
        notes.push(format!(
            "--epochs {e} replaces the checkpoint's {}",
            t.cfg.epochs
        ));
        t.cfg.epochs = e;
        length.push(format!("--epochs {e}"));
    }
    if let Some(m) = args.max_steps
        && Some(m) != t.cfg.max_steps
    {
        notes.push(format!(
            "--max-steps {m} replaces the checkpoint's cap ({})",
            t.cfg.max_steps.map_or("none".into(), |c| c.to_string())
        ));
        t.cfg.max_steps = Some(m);
        length.push(format!("--max-steps {m}"));
    }
    if t.state.steps_per_epoch > 0 {
        let total = t.total_steps();
        if !length.is_empty() && total <= step && total != old_total {
            bail!(
                "{} ends the run at step {total}, but the checkpoint in {} is already at step \
                 {step} (of {old_total}): give a later end, or drop the flag",
                length.join(" "),
                ckpt.display()
            );
        }
        let lr = t.lr_at(step, total);
        if total != old_total || lr != old_lr {
            let end = if total == old_total {
                format!("the run still ends at step {total}")
            } else {
                format!("the run now ends at step {total} (was {old_total})")
            };
            notes.push(format!(
                "{end}; the learning rate at step {step} goes from {old_lr:.3e} to {lr:.3e} (the \
                 schedule spans the new total)"
            ));
        }
    }
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok(())
}

/// A resumed run must see the training set it started with: another set (other --data or
/// --max-scenarios) would silently change the epochs' scene order.
fn check_resumed_data(job: &TrainJob, t: &Trainer, n_train: usize, ckpt: &Path) -> Result<()> {
    let spe = t.state.steps_per_epoch;
    let differs = match t.state.train_scenes {
        Some(n) => n != n_train,
        // a checkpoint from before the scene count was saved: its steps per epoch
        None => spe != 0 && t.steps_for(n_train) != spe,
    };
    if differs {
        let saved = t.state.train_scenes.map_or_else(
            || format!("{spe} steps per epoch of {} scenes", t.cfg.batch_size),
            |n| format!("{n} scenes"),
        );
        let data = job.data.display();
        let given = match job.max_scenarios {
            Some(m) => format!("--data {data} --max-scenarios {m}"),
            None => format!("--data {data}"),
        };
        bail!(
            "{given} gives {n_train} training scenes ({} steps per epoch), but the run in {} was \
             trained on {saved}: a resumed run keeps its training set (the same --data and \
             --max-scenarios)",
            t.steps_for(n_train),
            ckpt.display()
        );
    }
    Ok(())
}

fn bench(args: &Args) -> Result<()> {
    let name = args.config.as_deref().unwrap_or(DEFAULT_CONFIG);
    let mut cfg = SmartConfig::preset(name).context("unknown config")?;
    cfg.vocab_size = args.vocab_size.unwrap_or(DEFAULT_VOCAB_SIZE);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!(
        "bench: config {}, {threads} hardware threads, release={}",
        cfg.name,
        !cfg!(debug_assertions)
    );
    if let Some(data) = &args.data {
        return profile(args, cfg, data);
    }
    for b in Backend::available() {
        if b == Backend::Wgpu {
            continue;
        }
        let Some(dev) = device(b) else { continue };
        let r = stopgo_model::bench::run(&cfg, &dev, b.name(), args.bench_steps, 32);
        println!(
            "{:8} {:6} params {:>9} | train {} scenes/s ({} GFLOP/s) | rollout step ({} agents) {:.2} ms ({:.2} GFLOP/s) | {} rollouts {:.2} s one by one, {:.2} s batched",
            r.backend,
            r.config,
            r.params,
            r.train_scenes_per_s
                .map_or("-".into(), |v| format!("{v:.2}")),
            r.train_gflops.map_or("-".into(), |v| format!("{v:.2}")),
            r.agents,
            r.step_ms,
            r.step_gflops,
            r.rollouts,
            r.rollouts_s,
            r.rollouts_batched_s
        );
    }
    Ok(())
}

/// `--bench --data`: where a training step's time goes on real scenes.
fn profile(args: &Args, mut cfg: SmartConfig, data: &Path) -> Result<()> {
    let (train_files, _) = split_files(data)?;
    let scenes = args.max_scenarios.unwrap_or(8 * args.bench_steps.max(1));
    let sc = load_split(&train_files, "training", Some(scenes))?;
    let vocab = MotionVocab::build(
        &sc,
        &VocabConfig {
            size: args.vocab_size.unwrap_or(DEFAULT_VOCAB_SIZE),
            ..VocabConfig::default()
        },
    )
    .context("building the motion vocabulary")?;
    cfg.vocab_size = vocab.len();
    let map_cfg = MapTokenConfig::default();
    let samples = tokenize_all(&sc, &vocab, &map_cfg, "tokenize", args.quiet);
    let backend = Backend::parse(&args.backend).context("unknown backend")?;
    let dev = device(backend).context("backend not compiled in")?;
    let batch_size = args.batch_size.unwrap_or(DEFAULT_BATCH_SIZE);
    // the one-thread figures run on a one-thread pool (the backend's own loops included); the
    // GEMM they are held against uses every core, as PyTorch's reference did
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("building a one-thread pool")?;
    let p = one_thread.install(|| {
        stopgo_model::bench::profile_training(
            &cfg,
            &vocab,
            &samples,
            &dev,
            batch_size,
            args.bench_steps,
        )
    });
    let gemm_all = (0..3)
        .map(|_| stopgo_model::bench::gemm_gflops(&dev, 1024, 1024, 1024, 3))
        .fold(0.0f64, f64::max);
    let (scenes, steps) = stopgo_model::bench::train_steps(
        &cfg,
        &vocab,
        &samples,
        &dev,
        batch_size,
        args.bench_steps,
    );
    let (_, ops) = one_thread.install(|| crate::op_profile::profile(steps))?;
    println!(
        "profile: {} on {}, {} scenes in batches of {} from {}",
        cfg.name,
        backend.name(),
        p.scenes,
        p.batch_size,
        data.display()
    );
    println!(
        "  per scene: {:.1} agents, {:.0} agent nodes, {:.0} map tokens ({:.0} within reach of an agent)",
        p.agents_per_scene, p.nodes_per_scene, p.map_tokens_per_scene, p.map_tokens_kept_per_scene
    );
    println!(
        "  training FLOP per scene: {:.2} G with the whole map (map encoder {:.0} %), {:.2} G with the reachable map ({:.0} %)",
        p.gflop_full,
        100.0 * p.map_share_full,
        p.gflop,
        100.0 * p.map_share
    );
    println!(
        "  largest logit difference, whole vs reachable map: {:.2e}",
        p.max_logit_gap
    );
    println!(
        "  ms per scene: batch building {:.1}, forward+backward {:.1} whole map / {:.1} reachable map, whole step {:.1}",
        p.batch_ms, p.grad_ms_full, p.grad_ms, p.step_ms
    );
    println!(
        "  achieved {:.2} GFLOP/s (whole map {:.2}); one-thread GEMM on the same backend: {:.1} GFLOP/s [4096×64·64×256], {:.1} GFLOP/s [1024³]",
        p.gflop / (p.grad_ms * 1e-3),
        p.gflop_full / (p.grad_ms_full * 1e-3),
        p.gemm_small_gflops,
        p.gemm_large_gflops
    );
    let achieved = p.gflop / (p.grad_ms * 1e-3);
    println!(
        "  bar: one-thread forward+backward {achieved:.2} GFLOP/s against the {gemm_all:.1} GFLOP/s of a 1024³ GEMM on {} threads (best of 3) = {:.3} (goal ≥ 0.16; PyTorch eager 0.157)",
        rayon::current_num_threads(),
        achieved / gemm_all.max(1e-9)
    );
    print!("{}", ops.table(scenes, "scene"));
    println!(
        "  whole steps: one thread {:.1} ms per scene ({:.2} cores busy), {} threads {:.1} ms per scene ({:.2} cores busy): {:.2}×",
        p.step_ms,
        p.cores_used,
        p.threads,
        p.step_ms_threads,
        p.cores_used_threads,
        p.step_ms / p.step_ms_threads.max(1e-9)
    );
    Ok(())
}

fn load_split(files: &[PathBuf], what: &str, limit: Option<usize>) -> Result<Vec<Scenario>> {
    let mut out = Vec::new();
    for f in files {
        let s = stopgo_core::io::read_scenarios(f)
            .with_context(|| format!("reading {what} shard {}", f.display()))?;
        out.extend(s);
        if limit.is_some_and(|l| out.len() >= l) {
            break;
        }
    }
    if let Some(l) = limit {
        out.truncate(l);
    }
    Ok(out)
}

/// The training and validation shards of `data` by the split rule ([`SplitFiles`]): `val*`
/// validates, `train*` (or without any, every shard named for no split) trains, and `test*`
/// shards are never read (they are the held-out split).
pub fn split_files(data: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let files = SplitFiles::in_dir(data)
        .with_context(|| format!("listing shards in {}", data.display()))?;
    if files.is_empty() {
        bail!("no scenario shards found in {}", data.display());
    }
    if files.training().is_empty() {
        bail!(
            "no training shards in {} (names starting with `train`; `test*` shards are held out)",
            data.display()
        );
    }
    Ok((files.training().to_vec(), files.val))
}

fn tokenize_all(
    scenarios: &[Scenario],
    vocab: &MotionVocab,
    map_cfg: &MapTokenConfig,
    label: &str,
    quiet: bool,
) -> Vec<SceneSample> {
    let pb = progress::items(scenarios.len() as u64, label);
    if quiet {
        pb.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let out = scenarios
        .iter()
        .map(|s| {
            pb.inc(1);
            SceneSample::from_scenario(s, vocab, map_cfg)
        })
        .filter(|s| !s.agents.is_empty())
        .collect();
    pb.finish_and_clear();
    out
}

/// `--validate`: the validation pass of the checkpoint in OUT, printed; trains and writes
/// nothing.
fn validate_only(job: &TrainJob) -> Result<()> {
    let data = &job.data;
    let dev = devices(job.backend, 1).map_err(anyhow::Error::msg)?[0].clone();
    let ckpt = job.out.join("checkpoint");
    // a live run may swap in a new checkpoint while its files are read: read it again
    let mut loaded = Trainer::load_checkpoint(&ckpt, &dev);
    for _ in 0..3 {
        if loaded.is_ok() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        loaded = Trainer::load_checkpoint(&ckpt, &dev);
    }
    let trainer = loaded.with_context(|| format!("validating the run in {}", job.out.display()))?;
    let (_, val_files) = split_files(data)?;
    let val_sc = load_split(&val_files, "validation", None)?;
    if val_sc.is_empty() {
        bail!(
            "no validation scenarios (val* shards) in {}",
            data.display()
        );
    }
    let map_cfg = trainer.map_tokens.clone();
    let val = tokenize_all(&val_sc, &trainer.vocab, &map_cfg, "tokenize val", job.quiet);
    let t0 = Instant::now();
    let v = trainer.evaluate(&val);
    println!(
        "step {}: val {} loss {:.4}, cross-entropy {:.4} nats/token, accuracy {:.1}% over {} \
         targets of {} scenarios ({:.0} s)",
        trainer.state.step,
        trainer.cfg.loss.name(),
        v.loss,
        v.ce,
        100.0 * v.accuracy(),
        v.counted,
        v.scenes,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Set by Ctrl-C; the handler is installed once per process (the demo trains several models).
fn interrupt_flag() -> Result<Arc<AtomicBool>> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || f.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    Ok(FLAG.get_or_init(|| flag).clone())
}

pub fn run(args: Args) -> Result<()> {
    if args.bench {
        return bench(&args);
    }
    let job = args.job()?;
    check_args(&args)?;
    if args.validate {
        return validate_only(&job);
    }
    if let Some(from) = &args.warm_start {
        branch_from(&job, from, args.loss.is_some())?;
        return train(&job, Some(&args));
    }
    if let Some(from) = &args.fine_tune
        && fine_tune_continues(&job, from)?
    {
        return train(&job, Some(&args));
    }
    train(&job, args.resume.then_some(&args))
}

const FINE_TUNE_FILE: &str = "fine_tune.json";

/// What `fine_tune.json` in a fine-tuning run records.
#[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq)]
pub(crate) struct FineTune {
    /// The model the run started from, as given.
    pub from: PathBuf,
    /// Its optimizer steps (`config.json`).
    pub from_steps: u64,
}

/// Optimizer steps a model folder's `config.json` records.
fn model_steps(dir: &Path) -> Option<u64> {
    let p = dir.join(stopgo_model::bundle::CONFIG_FILE);
    let bytes = std::fs::read(&p).ok()?;
    stopgo_model::bundle::parse_meta(&bytes, &p)
        .ok()
        .map(|m| m.steps)
}

/// Whether OUT already holds a fine-tuning run from `from` to continue (otherwise a new one
/// starts, or OUT holding another run is refused by [`claim_out`]).
fn fine_tune_continues(job: &TrainJob, from: &Path) -> Result<bool> {
    let path = job.out.join(FINE_TUNE_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(false);
    };
    let record: FineTune =
        serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?;
    if job.overwrite {
        return Ok(false);
    }
    if record.from != from {
        bail!(
            "{} is fine-tuning {}, not {}: give that model, another --out, or --overwrite",
            job.out.display(),
            record.from.display(),
            from.display()
        );
    }
    let go_on = job.out.join("checkpoint").exists();
    if go_on {
        eprintln!(
            "continuing the fine-tuning in {} (from {})",
            job.out.display(),
            from.display()
        );
    }
    Ok(go_on)
}

/// What `warm_start.json` in a branched run records.
#[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq)]
pub(crate) struct WarmStart {
    /// The source run's folder, as given.
    pub from: PathBuf,
    /// The source checkpoint's step, where the branch starts.
    pub step: u64,
    /// The source's loss and the branch's.
    pub from_loss: String,
    pub loss: String,
}

const WARM_START_FILE: &str = "warm_start.json";

/// The warm start a run was branched from (`None` for a run trained from scratch).
pub(crate) fn warm_start_of(run: &Path) -> Result<Option<WarmStart>> {
    let path = run.join(WARM_START_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(
            serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?,
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// `--warm-start FROM`: writes `job.out/checkpoint` as a copy of FROM's checkpoint with the
/// job's loss (the source's when `loss_given` is false), with FROM's metrics up to its step, so
/// that [`train`] resumes it. A branch already in OUT from the same source is left as it is and
/// continued.
fn branch_from(job: &TrainJob, from: &Path, loss_given: bool) -> Result<()> {
    let record_path = job.out.join(WARM_START_FILE);
    let ckpt = job.out.join("checkpoint");
    if let Ok(text) = std::fs::read_to_string(&record_path) {
        let record: WarmStart = serde_json::from_str(&text)
            .with_context(|| format!("reading {}", record_path.display()))?;
        if record.from == from && !job.overwrite && ckpt.exists() {
            eprintln!(
                "continuing the branch in {} (warm-started from {} at step {})",
                job.out.display(),
                from.display(),
                record.step
            );
            return Ok(());
        }
    }
    claim_out(&job.out, false, job.overwrite)?;
    let src = from.join("checkpoint");
    let dev = device(job.backend).context("no device for the backend")?;
    let mut t = Trainer::load_checkpoint(&src, &dev)
        .with_context(|| format!("--warm-start: loading {}", src.display()))?;
    let from_loss = t.cfg.loss.name().to_string();
    if loss_given {
        t.cfg.loss = job.train.loss;
    }
    std::fs::create_dir_all(&job.out).with_context(|| format!("creating {}", job.out.display()))?;
    for f in ["metrics.csv", "val.csv"] {
        let p = from.join(f);
        if p.exists() {
            std::fs::copy(&p, job.out.join(f))
                .with_context(|| format!("--warm-start: copying {}", p.display()))?;
        }
    }
    t.save_checkpoint(&ckpt)
        .with_context(|| format!("writing {}", ckpt.display()))?;
    let record = WarmStart {
        from: from.to_path_buf(),
        step: t.state.step,
        from_loss,
        loss: t.cfg.loss.name().to_string(),
    };
    std::fs::write(&record_path, serde_json::to_string_pretty(&record)?)?;
    eprintln!(
        "warm start: {} continues {} from step {} with loss {} (was {})",
        job.out.display(),
        from.display(),
        record.step,
        record.loss,
        record.from_loss
    );
    Ok(())
}

/// Trains `job`: a new run, or with `resumed_with` (the flags given with `--resume`) the run
/// in `job.out/checkpoint` continued.
pub fn train(job: &TrainJob, resumed_with: Option<&Args>) -> Result<()> {
    let _lock = crate::output_lock::lock_output(&job.out, "train")?;
    claim_out(&job.out, resumed_with.is_some(), job.overwrite)?;
    let backend = job.backend;
    let devs = devices(backend, job.devices).map_err(anyhow::Error::msg)?;
    let dev = devs[0].clone();
    let data = &job.data;
    let (train_files, val_files) = split_files(data)?;
    let train_sc = load_split(&train_files, "training", job.max_scenarios)?;
    let val_sc = load_split(&val_files, "validation", None)?;
    if train_sc.is_empty() {
        bail!("no training scenarios in {}", data.display());
    }
    std::fs::create_dir_all(&job.out).with_context(|| format!("creating {}", job.out.display()))?;
    let ckpt = job.out.join("checkpoint");
    let mut trainer = if let Some(args) = resumed_with {
        let mut t = Trainer::load_checkpoint(&ckpt, &dev)
            .with_context(|| format!("resuming from {}", ckpt.display()))?;
        apply_resume_flags(args, &mut t, &ckpt)?;
        t
    } else if let Some(from) = &job.fine_tune {
        let changes = ModelChanges {
            a2a_neighbours: job.a2a_neighbours,
            a2a_velocity: job.a2a_velocity,
        };
        let t = Trainer::fine_tune(from, job.train.clone(), changes, &dev)
            .with_context(|| format!("--fine-tune: loading {}", from.display()))?;
        let record = FineTune {
            from: from.clone(),
            from_steps: model_steps(from).unwrap_or(0),
        };
        std::fs::write(
            job.out.join(FINE_TUNE_FILE),
            serde_json::to_string_pretty(&record)?,
        )
        .with_context(|| format!("writing {}", job.out.join(FINE_TUNE_FILE).display()))?;
        eprintln!(
            "fine-tuning {} (step {}){}",
            from.display(),
            record.from_steps,
            if t.cfg.closed_loop.is_some() {
                ", closed loop (CAT-K)"
            } else {
                ""
            }
        );
        t
    } else {
        let vocab = MotionVocab::build(
            &train_sc,
            &VocabConfig {
                size: job.vocab_size,
                ..VocabConfig::default()
            },
        )
        .context("building the motion vocabulary")?;
        let mut model_cfg = SmartConfig::preset(&job.config).context("unknown config")?;
        model_cfg.vocab_size = vocab.len();
        if !job.dropout {
            model_cfg.dropout = 0.0;
            model_cfg.hist_drop_prob = 0.0;
        }
        model_cfg.token_ids = job.token_ids;
        model_cfg.a2a_velocity = job.a2a_velocity;
        Trainer::new(
            model_cfg,
            job.train.clone(),
            vocab,
            MapTokenConfig::default(),
            &dev,
        )
    };
    trainer.set_data_parallel(&devs);
    eprintln!(
        "model {} ({} parameters), vocabulary {} tokens (max {:.1} m/s), backend {} × {}",
        trainer.model_cfg.name,
        burn_params(&trainer),
        trainer.vocab.len(),
        trainer.vocab.max_speed(),
        backend.name(),
        devs.len()
    );
    let map_cfg = trainer.map_tokens.clone();
    let train = tokenize_all(&train_sc, &trainer.vocab, &map_cfg, "tokenize", job.quiet);
    let val = tokenize_all(&val_sc, &trainer.vocab, &map_cfg, "tokenize val", job.quiet);
    if let Some(b) = trainer.cfg.braking_scenes {
        let (order, braking) = braking_epoch(&train, b.repeat, b.min_decel);
        trainer.set_epoch_scenes(order);
        eprintln!(
            "braking scenes: {braking} of {} training scenes brake at ≥ {} m/s², each \
             seen {}× per epoch ({} scenes)",
            train.len(),
            b.min_decel,
            b.repeat,
            trainer.epoch_len(&train)
        );
    }
    let epoch_len = trainer.epoch_len(&train);
    drop(train_sc);
    drop(val_sc);
    if resumed_with.is_some() {
        check_resumed_data(job, &trainer, epoch_len, &ckpt)?;
    }
    if trainer.state.steps_per_epoch == 0 {
        trainer.state.steps_per_epoch = trainer.steps_for(epoch_len);
    }
    trainer.state.train_scenes.get_or_insert(epoch_len);
    if let Some(k) = trainer.cfg.keyframes {
        eprintln!(
            "keyframes: {:.1} % of the training targets change speed by ≥ {} m/s and weigh {}×",
            100.0 * keyframe_share(&train, k.min_change),
            k.min_change,
            k.weight
        );
    }
    if let Some(safety) = trainer.cfg.safety {
        let sample: Vec<&SceneSample> = train.iter().take(SAFETY_SHARE_SCENES).collect();
        let s = shortfalls(&sample, &trainer.vocab, &safety);
        let pct = |n: usize| 100.0 * n as f64 / s.with_leader.max(1) as f64;
        eprintln!(
            "safety term (weight {}, {} m/s², {} s reaction{}, {} m at a stop): in {} training \
             scenes, {} \
             targets have a leader; some token falls short for {:.1} % of them, the logged \
             one for {:.2} %",
            safety.weight,
            safety.decel,
            safety.reaction_s,
            if safety.braking_reaction_s > 0.0 {
                format!(
                    " ({} s behind a leader braking at ≥ {} m/s²)",
                    safety.braking_reaction_s, safety.braking_decel
                )
            } else {
                String::new()
            },
            safety.standstill_m,
            sample.len(),
            s.with_leader,
            pct(s.constrained),
            pct(s.logged_unsafe)
        );
    }
    let interrupted = interrupt_flag()?;
    interrupted.store(false, Ordering::SeqCst);
    let mut log = RunLog::open(&job.out, &trainer, job.quiet)?;
    let settings = RunSettings {
        checkpoint: ckpt.clone(),
        checkpoint_every: job.checkpoint_every,
        snapshots: job.out.join(SNAPSHOTS_DIR),
        snapshot_every: job.snapshot_every,
    };
    let end = stopgo_model::train::run::run(
        &mut trainer,
        &train,
        &val,
        &settings,
        &mut log,
        &interrupted,
    );
    match end {
        Err(RunError::Diverged { step, loss }) => bail!(
            "loss became {loss} at step {step}: training diverged and stopped without saving; \
             the last good checkpoint in {} is untouched (resume with a lower --lr)",
            ckpt.display()
        ),
        Err(e) => Err(e).with_context(|| format!("training {}", job.out.display())),
        Ok(RunEnd::Interrupted { step }) => {
            log.abandon();
            eprintln!(
                "interrupted at step {step}: checkpoint saved to {} (continue with --resume)",
                ckpt.display()
            );
            Ok(())
        }
        Ok(RunEnd::Finished { step }) => {
            log.finish()?;
            let model_dir = job.out.join("model");
            trainer.bundle().save_dir(&model_dir, false)?;
            eprintln!(
                "done: {step} steps; model in {}, metrics in {}",
                model_dir.display(),
                log.metrics_path().display()
            );
            Ok(())
        }
    }
}

/// Folder of a run's model snapshots (`step-NNNNNN`, f16 bundles).
pub const SNAPSHOTS_DIR: &str = "snapshots";

fn burn_params(t: &Trainer) -> usize {
    use stopgo_model::burn::module::Module;
    t.model.num_params()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_typed_defaults_are_the_command_lines() {
        let crate::Command::Train(a) = crate::parse_words(&["train", "--data", "d", "--out", "o"])
        else {
            unreachable!()
        };
        let ls = Loss::parse("ls").unwrap();
        let want = TrainJob::new("d".into(), "o".into(), ls, "tiny");
        assert_eq!(a.job().unwrap(), want);
        assert_eq!(
            want.train,
            TrainConfig {
                loss: ls,
                ..TrainConfig::default()
            }
        );
    }

    #[test]
    fn test_shards_are_never_training_data() {
        let dir = std::env::temp_dir().join(format!("stopgo-split-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sc = vec![stopgo_model::testdata::freeway(1, 1, 1)];
        for f in [
            "test.tfrecord",
            "train-00000.tfrecord",
            "train-00001.tfrecord",
            "val.tfrecord",
        ] {
            stopgo_core::io::write_scenarios(&dir.join(f), &sc).unwrap();
        }
        let (train, val) = split_files(&dir).unwrap();
        let names = |v: &[PathBuf]| -> Vec<String> {
            v.iter()
                .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
                .collect()
        };
        assert_eq!(
            names(&train),
            ["train-00000.tfrecord", "train-00001.tfrecord"]
        );
        assert_eq!(names(&val), ["val.tfrecord"]);
        std::fs::remove_file(dir.join("train-00000.tfrecord")).unwrap();
        std::fs::remove_file(dir.join("train-00001.tfrecord")).unwrap();
        let err = split_files(&dir).unwrap_err().to_string();
        assert!(err.contains("held out"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
