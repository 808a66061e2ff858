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
use stopgo_core::policy::IdmParams;
use stopgo_core::tokenizer::{MapTokenConfig, MotionVocab, VocabConfig};
use stopgo_model::SmartConfig;
use stopgo_model::backend::{Backend, device, devices};
use stopgo_model::batch::{SceneSample, braking_epoch, keyframe_share};
use stopgo_model::brake_teacher::BrakeTeacher;
use stopgo_model::closed_loop::ClosedLoop;
use stopgo_model::loss::Loss;
use stopgo_model::safety::{Safety, shortfalls};
use stopgo_model::train::run::{RunEnd, RunError, RunSettings};
use stopgo_model::train::{BrakingScenes, Keyframes, ModelChanges, TrainConfig, Trainer};

mod bench;
mod resume;
mod start;

use bench::*;
use resume::*;
pub(crate) use resume::{WarmStart, warm_start_of};
use start::*;
pub use start::{split_files, train};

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
    /// Loss (default: ls; ce with --closed-loop). A resumed run keeps its loss.
    #[arg(long, value_parser = crate::experiment::LossParser)]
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
    /// The hardest brake the safety term believes (m/s², token to token); 0 (default): no
    /// limit. A token that sheds more speed counts as one that sheds just this much and
    /// falls short by the distance it pretends to save.
    #[arg(
        long,
        value_name = "M_PER_S2",
        default_value_t = 0.0,
        requires = "safety_weight"
    )]
    pub safety_max_decel: f32,
    /// Room (m) a slow follower (below --safety-close-up-speed) may leave behind a stopped
    /// leader; 0 (default): no limit. Tokens that would stop further back pay the excess as a
    /// shortfall, so the term asks for closing up as well as for stopping in time (loose jams
    /// send their wave upstream too fast: `stopgo whatif`'s jam gap).
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        requires = "safety_weight"
    )]
    pub safety_close_up: f32,
    /// Followers slower than this (m/s) close up behind a stopped leader under
    /// --safety-close-up. Above the default the term already asks a follower that is still
    /// braking, when its leader stops, to stop no further back than the limit.
    #[arg(
        long,
        value_name = "M_PER_S",
        default_value_t = stopgo_model::safety::CLOSE_UP_SPEED,
        requires = "safety_close_up"
    )]
    pub safety_close_up_speed: f32,
    /// Room (m) beyond which a follower behind a braking leader (one shedding speed at ≥
    /// --safety-braking-decel) may not brake harder than it; 0 (default): no limit. Tokens
    /// that shed more speed than the leader's while they leave more room pay the excess speed
    /// × 0.5 s, so the term asks for a progressive brake instead of an early hard one and a
    /// long coast (a loose jam: `stopgo whatif`'s jam gap).
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        requires = "safety_weight"
    )]
    pub safety_progressive: f32,
    /// Braked leaders with a car-following teacher (closed loop only): in this share of the
    /// training scenes one vehicle (at ≥ 10 m/s with an in-lane follower 8–60 m behind,
    /// seeded per step) brakes at a deceleration drawn from --brake-teacher-decel from 0.5–2 s
    /// on until it stops, and holds; from then on its in-lane followers are trained towards
    /// the pose IDM (--brake-teacher-idm) reaches from the rollout's own state, not towards
    /// the log, which drives through the stopped car. A resumed run keeps its setting.
    #[arg(long, value_name = "SHARE", requires = "closed_loop")]
    pub brake_teacher: Option<f32>,
    /// Range of the braked leaders' decelerations, m/s², drawn uniformly.
    #[arg(long, value_name = "MIN,MAX", default_value = "4,8", value_parser = crate::data_synth::parse_range, requires = "brake_teacher")]
    pub brake_teacher_decel: (f64, f64),
    /// The teacher's IDM parameters, JSON as `stopgo calibrate` writes them (default: SUMO's
    /// passenger-car IDM with a 30 m/s desired speed).
    #[arg(long, value_name = "FILE", requires = "brake_teacher")]
    pub brake_teacher_idm: Option<PathBuf>,
    /// The safety term (--safety-weight) leaves the nodes the teacher drives to the teacher:
    /// it does not judge the braked leaders' followers, so the teacher's progressive brake is
    /// not overruled by the term's early hard one. A resumed run keeps its setting.
    #[arg(long, requires = "brake_teacher")]
    pub brake_teacher_only: bool,
    /// Loss weight of the teacher's targets against the log's (default 1). The braked
    /// leaders' followers are a few percent of a batch's targets; a larger weight lets the
    /// teacher's brake outweigh the model's habits. A resumed run keeps its setting.
    #[arg(long, value_name = "W", requires = "brake_teacher")]
    pub brake_teacher_weight: Option<f32>,
    /// The taught followers roll on with the token nearest the teacher's pose among the
    /// model's K most likely (default: --closed-loop-top-k). 1 rolls them on with the model's
    /// own most likely token, as DAgger does, so training visits the states the model's own
    /// answer leads to (a late brake, a short gap) and the teacher says what to do there. A
    /// resumed run keeps its setting.
    #[arg(long, value_name = "K", requires = "brake_teacher")]
    pub brake_teacher_top_k: Option<usize>,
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
        let default_loss = if self.closed_loop {
            "ce"
        } else {
            stopgo_model::loss::DEFAULT_LOSS
        };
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
            max_decel: self.safety_max_decel,
            close_up_m: self.safety_close_up,
            close_up_speed: self.safety_close_up_speed,
            progressive_m: self.safety_progressive,
        });
        t.brake_teacher = self.brake_teacher().map_err(anyhow::Error::msg)?;
        Ok(job)
    }
}

impl Args {
    /// The braked-leader teacher the flags ask for, its IDM parameters read and checked.
    fn brake_teacher(&self) -> std::result::Result<Option<BrakeTeacher>, String> {
        let Some(share) = self.brake_teacher else {
            return Ok(None);
        };
        let idm = match &self.brake_teacher_idm {
            Some(path) => {
                IdmParams::from_json_file(path).map_err(|e| format!("--brake-teacher-idm: {e}"))?
            }
            None => IdmParams::default(),
        };
        let (lo, hi) = self.brake_teacher_decel;
        let b = BrakeTeacher {
            decel: (lo as f32, hi as f32),
            teacher_only: self.brake_teacher_only,
            weight: self.brake_teacher_weight.unwrap_or(1.0),
            top_k: self.brake_teacher_top_k,
            ..BrakeTeacher::with_share(share, idm)
        };
        b.validate().map_err(|e| format!("--brake-teacher: {e}"))?;
        Ok(Some(b))
    }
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
            max_decel: args.safety_max_decel,
            close_up_m: args.safety_close_up,
            close_up_speed: args.safety_close_up_speed,
            progressive_m: args.safety_progressive,
        };
        s.validate()
            .map_err(|e| anyhow::anyhow!("--safety-weight: {e}"))?;
    }
    args.brake_teacher().map_err(anyhow::Error::msg)?;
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

/// Folder of a run's model snapshots (`step-NNNNNN`, f16 bundles).
pub const SNAPSHOTS_DIR: &str = "snapshots";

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

    fn train_args(extra: &[&str]) -> Args {
        let mut words = vec!["train", "--data", "d", "--out", "o", "--closed-loop"];
        words.extend_from_slice(extra);
        let crate::Command::Train(a) = crate::parse_words(&words) else {
            unreachable!()
        };
        *a
    }

    #[test]
    fn brake_teacher_flags_make_the_teacher_and_bad_ones_are_refused() {
        let a = train_args(&["--brake-teacher", "0.5", "--brake-teacher-decel", "3,7"]);
        check_args(&a).expect("valid");
        let want = BrakeTeacher {
            decel: (3.0, 7.0),
            ..BrakeTeacher::with_share(0.5, IdmParams::default())
        };
        assert_eq!(a.job().unwrap().train.brake_teacher, Some(want));
        assert_eq!(train_args(&[]).job().unwrap().train.brake_teacher, None);
        let only = train_args(&["--brake-teacher", "0.5", "--brake-teacher-only"]);
        let b = only.job().unwrap().train.brake_teacher.expect("a teacher");
        assert!(b.teacher_only);
        assert_eq!(b.weight, 1.0);
        let heavy = train_args(&["--brake-teacher", "0.5", "--brake-teacher-weight", "8"]);
        let b = heavy.job().unwrap().train.brake_teacher.expect("a teacher");
        assert_eq!(b.weight, 8.0);
        assert_eq!(b.top_k, None);
        let dagger = train_args(&["--brake-teacher", "0.5", "--brake-teacher-top-k", "1"]);
        let b = dagger
            .job()
            .unwrap()
            .train
            .brake_teacher
            .expect("a teacher");
        assert_eq!(b.top_k, Some(1));

        let refused = |extra: &[&str], says: &str| {
            let e = check_args(&train_args(extra))
                .expect_err("refused")
                .to_string();
            assert!(e.contains(says), "{e}");
        };
        refused(&["--brake-teacher", "0"], "share must be in (0, 1]");
        refused(
            &["--brake-teacher", "0.5", "--brake-teacher-top-k", "0"],
            "top-k must be at least 1",
        );
        refused(
            &["--brake-teacher", "0.5", "--brake-teacher-weight", "0"],
            "weight must be in (0, 100]",
        );
        refused(&["--brake-teacher", "1.5"], "share must be in (0, 1]");
        refused(
            &["--brake-teacher", "0.5", "--brake-teacher-decel", "8,4"],
            "0 < LO ≤ HI",
        );
        refused(
            &[
                "--brake-teacher",
                "0.5",
                "--brake-teacher-idm",
                "/no/such/idm.json",
            ],
            "--brake-teacher-idm",
        );
        // the teacher trains on rollouts: without --closed-loop clap refuses it
        let words = [
            "train",
            "--data",
            "d",
            "--out",
            "o",
            "--brake-teacher",
            "0.5",
        ];
        assert!(crate::try_parse_words(&words).is_err());
    }
}
