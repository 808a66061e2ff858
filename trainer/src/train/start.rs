//! Starting a run: the data (split rule, loading, tokenizing), the trainer (new, fine-tuned
//! or resumed), the start-up lines, then the run loop of `stopgo_model::train::run` with the
//! run log.

use super::*;

/// Training scenes the safety term's start-up line is measured on.
pub(super) const SAFETY_SHARE_SCENES: usize = 300;

pub(super) fn load_split(
    files: &[PathBuf],
    what: &str,
    limit: Option<usize>,
) -> Result<Vec<Scenario>> {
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

pub(super) fn tokenize_all(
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
pub(super) fn validate_only(job: &TrainJob) -> Result<()> {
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
pub(super) fn interrupt_flag() -> Result<Arc<AtomicBool>> {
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
        Trainer::new(
            new_model_config(job, vocab.len())?,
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
    if let Some(b) = trainer.cfg.brake_teacher {
        let sample = &train[..train.len().min(SAFETY_SHARE_SCENES)];
        let with_leader = stopgo_model::brake_teacher::scenes_with_leader(sample, &b);
        eprintln!(
            "braked leaders: in a share {} of the closed-loop scenes a leader brakes at {}–{} \
             m/s² and IDM teaches its followers (v0 {:.1} m/s, T {:.2} s, s0 {:.2} m, a {:.2}, \
             b {:.2} m/s²), its targets weighing {}{}{}; {with_leader} of the first {} \
             training scenes have such a leader",
            b.share,
            b.decel.0,
            b.decel.1,
            b.idm.v0,
            b.idm.t,
            b.idm.s0,
            b.idm.a,
            b.idm.b,
            b.weight,
            if b.teacher_only {
                " and left to it by the safety term"
            } else {
                ""
            },
            b.top_k.map_or(String::new(), |k| format!(
                ", the taught followers rolling on among the model's top {k}"
            )),
            sample.len()
        );
    }
    if let Some(safety) = trainer.cfg.safety {
        let sample: Vec<&SceneSample> = train.iter().take(SAFETY_SHARE_SCENES).collect();
        let s = shortfalls(&sample, &trainer.vocab, &safety);
        let pct = |n: usize| 100.0 * n as f64 / s.with_leader.max(1) as f64;
        eprintln!(
            "safety term (weight {}, {} m/s², {} s reaction{}, {} m at a stop{}): in {} training \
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
            if safety.max_decel > 0.0 {
                format!(", brakes beyond {} m/s² not believed", safety.max_decel)
            } else {
                String::new()
            } + &if safety.close_up_m > 0.0 {
                format!(
                    ", at most {} m of room left behind a stopped leader below {} m/s",
                    safety.close_up_m, safety.close_up_speed
                )
            } else {
                String::new()
            } + &if safety.progressive_m > 0.0 {
                format!(
                    ", no harder brake than a leader braking at ≥ {} m/s² beyond {} m of room",
                    safety.braking_decel, safety.progressive_m
                )
            } else {
                String::new()
            },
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

/// The model of a new run: `job`'s preset with its vocabulary size; `--no-dropout` turns both
/// dropouts off, and `--token-ids` / `--a2a-velocity` turn those parts on (a preset that has
/// them keeps them: nano has per-token rows).
fn new_model_config(job: &TrainJob, vocab_len: usize) -> Result<SmartConfig> {
    let mut cfg = SmartConfig::preset(&job.config).context("unknown config")?;
    cfg.vocab_size = vocab_len;
    if !job.dropout {
        cfg.dropout = 0.0;
        cfg.hist_drop_prob = 0.0;
    }
    cfg.token_ids |= job.token_ids;
    cfg.a2a_velocity |= job.a2a_velocity;
    Ok(cfg)
}

pub(super) fn burn_params(t: &Trainer) -> usize {
    use stopgo_model::burn::module::Module;
    t.model.num_params()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A new nano run has the preset's per-token rows without `--token-ids` (they were dropped
    /// unless the flag was given); the flag adds them to a preset without them.
    #[test]
    fn a_new_run_keeps_its_presets_token_rows_and_flags_only_add() {
        let job = |config: &str, token_ids: bool| {
            let mut j = TrainJob::new(
                PathBuf::from("data"),
                PathBuf::from("out"),
                Loss::default(),
                config,
            );
            j.token_ids = token_ids;
            j
        };
        let nano = new_model_config(&job("nano", false), 500).unwrap();
        assert!(nano.token_ids && SmartConfig::nano().token_ids);
        assert_eq!(nano.vocab_size, 500);
        assert!(
            !new_model_config(&job("tiny", false), 512)
                .unwrap()
                .token_ids
        );
        assert!(new_model_config(&job("tiny", true), 512).unwrap().token_ids);
        let mut still = job("nano", false);
        still.dropout = false;
        let c = new_model_config(&still, 512).unwrap();
        assert_eq!((c.dropout, c.hist_drop_prob), (0.0, 0.0));
        assert!(new_model_config(&job("huge", false), 512).is_err());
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
