//! The rules of a run's folder: claiming OUT, resuming (which flags a checkpoint keeps),
//! fine-tuning and warm-start records.

use super::*;

/// Files and folders of a run in OUT (what `--overwrite` deletes).
pub(super) const RUN_FILES: [&str; 13] = [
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
pub(super) fn claim_out(out: &Path, resume: bool, overwrite: bool) -> Result<()> {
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

/// The error for a flag given with `--resume` whose value differs from the run's: it would
/// change the run's trajectory, so a resumed run keeps the saved value.
pub(super) fn kept(flag: &str, given: &str, what: &str, saved: &str, ckpt: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{flag}{given} differs from the {what} of the run in {} ({saved}): a resumed run keeps \
         its {what} (drop {flag}, or train into a new folder)",
        ckpt.display()
    )
}

/// ` v` when `given` is set and differs from `saved`: the text a refused flag's value gets.
fn differs<T: PartialEq + std::fmt::Display>(given: Option<T>, saved: T) -> Option<String> {
    given.filter(|g| *g != saved).map(|g| format!(" {g}"))
}

/// The first flag given with `--resume` that would change what has been trained (loss, model,
/// batch size, seed, vocabulary, dropout, loss terms, training set, closed loop), as
/// `(flag, given value, what, saved value)`.
fn changed_kept_flag(
    args: &Args,
    t: &Trainer,
) -> Option<(&'static str, String, &'static str, String)> {
    let switch = |on: bool| on.then(String::new);
    let (cfg, model) = (&t.cfg, &t.model_cfg);
    let kept_flags = [
        (
            "--loss",
            differs(args.loss.as_ref().map(|l| l.name()), cfg.loss.name()),
            "loss",
            cfg.loss.name().to_string(),
        ),
        (
            "--config",
            differs(args.config.as_deref(), model.name.as_str()),
            "model",
            model.name.clone(),
        ),
        (
            "--batch-size",
            differs(args.batch_size, cfg.batch_size),
            "batch size",
            cfg.batch_size.to_string(),
        ),
        (
            "--seed",
            differs(args.seed, cfg.seed),
            "seed",
            cfg.seed.to_string(),
        ),
        (
            "--vocab-size",
            differs(args.vocab_size, t.vocab.config.size),
            "vocabulary size",
            format!("{}, {} tokens built", t.vocab.config.size, t.vocab.len()),
        ),
        (
            "--no-dropout",
            switch(args.no_dropout && (model.dropout != 0.0 || model.hist_drop_prob != 0.0)),
            "dropout",
            format!(
                "dropout {}, history dropout {}",
                model.dropout, model.hist_drop_prob
            ),
        ),
        (
            "--token-ids",
            switch(args.token_ids && !model.token_ids),
            "model",
            "a model without per-token rows".to_string(),
        ),
        (
            "--a2a-velocity",
            switch(args.a2a_velocity && !model.a2a_velocity),
            "model",
            "a model without agent↔agent velocity features".to_string(),
        ),
        (
            "--keyframe-weight",
            differs(
                args.keyframe_weight,
                cfg.keyframes.map_or(1.0, |k| k.weight),
            ),
            "loss",
            cfg.keyframes
                .map_or("no keyframe weighting".to_string(), |k| {
                    format!("keyframe weight {}", k.weight)
                }),
        ),
        (
            "--safety-weight",
            args.safety_weight
                .filter(|&w| cfg.safety.map(|s| s.weight) != Some(w))
                .map(|w| format!(" {w}")),
            "loss",
            cfg.safety.map_or("no safety term".to_string(), |s| {
                format!("safety weight {}", s.weight)
            }),
        ),
        (
            "--braking-scenes",
            differs(
                args.braking_scenes,
                cfg.braking_scenes.map_or(1, |b| b.repeat),
            ),
            "training set",
            cfg.braking_scenes
                .map_or("no braking-scene repeats".to_string(), |b| {
                    format!("braking scenes ×{}", b.repeat)
                }),
        ),
        (
            "--brake-teacher",
            differs(
                args.brake_teacher,
                cfg.brake_teacher.map_or(0.0, |b| b.share),
            ),
            "training",
            cfg.brake_teacher
                .map_or("no braked leaders".to_string(), |b| {
                    format!("braked leaders in a share {} of the scenes", b.share)
                }),
        ),
        (
            "--brake-teacher-weight",
            differs(
                args.brake_teacher_weight,
                cfg.brake_teacher.map_or(1.0, |b| b.weight),
            ),
            "training",
            format!(
                "the teacher's targets weighing {}",
                cfg.brake_teacher.map_or(1.0, |b| b.weight)
            ),
        ),
        (
            "--brake-teacher-top-k",
            differs(
                args.brake_teacher_top_k.map(|k| k.to_string()),
                cfg.brake_teacher
                    .and_then(|b| b.top_k)
                    .map_or("the closed loop's".to_string(), |k| k.to_string()),
            ),
            "training",
            format!(
                "the taught followers rolling on among the model's top {}",
                cfg.brake_teacher
                    .and_then(|b| b.top_k)
                    .map_or("K of the closed loop".to_string(), |k| k.to_string())
            ),
        ),
        (
            "--brake-teacher-only",
            switch(args.brake_teacher_only && !cfg.brake_teacher.is_some_and(|b| b.teacher_only)),
            "training",
            "the safety term judging the teacher's nodes too".to_string(),
        ),
        (
            "--closed-loop",
            switch(args.closed_loop && cfg.closed_loop.is_none()),
            "training",
            "teacher forcing".to_string(),
        ),
    ];
    kept_flags
        .into_iter()
        .find_map(|(flag, given, what, saved)| given.map(|g| (flag, g, what, saved)))
}

/// Applies the flags given with `--resume` to the loaded run: those that would change what
/// has been trained ([`changed_kept_flag`]) are refused unless they equal the saved values;
/// --lr, --epochs and --max-steps take effect with a line saying so and how the learning-rate
/// schedule moves ([`apply_schedule_flags`]). --checkpoint-every, --backend, --devices and
/// --quiet are not saved and simply apply; the training set is checked after loading it.
pub(super) fn apply_resume_flags(args: &Args, t: &mut Trainer, ckpt: &Path) -> Result<()> {
    if let Some((flag, given, what, saved)) = changed_kept_flag(args, t) {
        return Err(kept(flag, &given, what, &saved, ckpt));
    }
    for n in apply_schedule_flags(args, t, ckpt)? {
        eprintln!("note: {n}");
    }
    Ok(())
}

/// --lr, --epochs and --max-steps on a resumed run: applied, with the notes that say what
/// changed and where the learning-rate schedule goes; an end before the checkpoint's step is
/// refused.
fn apply_schedule_flags(args: &Args, t: &mut Trainer, ckpt: &Path) -> Result<Vec<String>> {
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
    Ok(notes)
}

/// A resumed run must see the training set it started with: another set (other --data or
/// --max-scenarios) would silently change the epochs' scene order.
pub(super) fn check_resumed_data(
    job: &TrainJob,
    t: &Trainer,
    n_train: usize,
    ckpt: &Path,
) -> Result<()> {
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

pub(super) const FINE_TUNE_FILE: &str = "fine_tune.json";

/// What `fine_tune.json` in a fine-tuning run records.
#[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq)]
pub(crate) struct FineTune {
    /// The model the run started from, as given.
    pub from: PathBuf,
    /// Its optimizer steps (`config.json`).
    pub from_steps: u64,
}

/// Optimizer steps a model folder's `config.json` records.
pub(super) fn model_steps(dir: &Path) -> Option<u64> {
    let p = dir.join(stopgo_model::bundle::CONFIG_FILE);
    let bytes = std::fs::read(&p).ok()?;
    stopgo_model::bundle::parse_meta(&bytes, &p)
        .ok()
        .map(|m| m.steps)
}

/// Whether OUT already holds a fine-tuning run from `from` to continue (otherwise a new one
/// starts, or OUT holding another run is refused by [`claim_out`]).
pub(super) fn fine_tune_continues(job: &TrainJob, from: &Path) -> Result<bool> {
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

pub(super) const WARM_START_FILE: &str = "warm_start.json";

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
pub(super) fn branch_from(job: &TrainJob, from: &Path, loss_given: bool) -> Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh ls run (nano without per-token rows, batch 2, seed 817, safety weight 16,
    /// teacher-forced) as a checkpoint would load it.
    fn saved_run() -> Trainer {
        let (vocab, _) = stopgo_model::testdata::tokenized(2, 32);
        let model = SmartConfig {
            vocab_size: vocab.len(),
            token_ids: false,
            ..SmartConfig::nano()
        };
        let cfg = TrainConfig {
            loss: Loss::parse("ls").expect("ls"),
            batch_size: 2,
            seed: 817,
            safety: Some(Safety::with_weight(16.0)),
            ..TrainConfig::default()
        };
        let dev = device(Backend::Flex).expect("flex");
        Trainer::new(model, cfg, vocab, MapTokenConfig::default(), &dev)
    }

    fn resume_args(words: &[&str]) -> Args {
        let base = ["train", "--data", "d", "--out", "o", "--resume"];
        match crate::parse_words(&[&base[..], words].concat()) {
            crate::Command::Train(a) => *a,
            _ => unreachable!(),
        }
    }

    /// Every flag a resumed run keeps is refused with the value given and the saved one,
    /// first in the table's order; the saved values themselves pass.
    #[test]
    fn every_kept_flag_is_refused_with_its_saved_value_and_the_saved_values_pass() {
        let t = saved_run();
        let ckpt = Path::new("o/checkpoint");
        let refusal = |words: &[&str]| {
            changed_kept_flag(&resume_args(words), &t)
                .map(|(flag, given, what, saved)| kept(flag, &given, what, &saved, ckpt))
                .map(|e| e.to_string())
        };
        assert_eq!(
            refusal(&["--loss", "ce"]).as_deref(),
            Some(
                "--loss ce differs from the loss of the run in o/checkpoint (ls): a resumed run \
                 keeps its loss (drop --loss, or train into a new folder)"
            )
        );
        let vocab = format!("(32, {} tokens built)", t.vocab.len());
        let cases: [(&[&str], &str, &str); 11] = [
            (
                &["--config", "tiny"],
                "--config tiny differs from the model",
                "(nano)",
            ),
            (
                &["--batch-size", "4"],
                "--batch-size 4 differs from the batch size",
                "(2)",
            ),
            (&["--seed", "1"], "--seed 1 differs from the seed", "(817)"),
            (
                &["--vocab-size", "64"],
                "--vocab-size 64 differs from the vocabulary size",
                &vocab,
            ),
            (
                &["--no-dropout"],
                "--no-dropout differs from the dropout",
                "(dropout 0.1, history dropout",
            ),
            (
                &["--token-ids"],
                "--token-ids differs from the model",
                "(a model without per-token rows)",
            ),
            (
                &["--a2a-velocity"],
                "--a2a-velocity differs from the model",
                "velocity features)",
            ),
            (
                &["--keyframe-weight", "10"],
                "--keyframe-weight 10 differs from the loss",
                "(no keyframe weighting)",
            ),
            (
                &["--safety-weight", "4"],
                "--safety-weight 4 differs from the loss",
                "(safety weight 16)",
            ),
            (
                &["--braking-scenes", "6"],
                "--braking-scenes 6 differs from the training set",
                "(no braking-scene repeats)",
            ),
            (
                &["--closed-loop"],
                "--closed-loop differs from the training",
                "(teacher forcing)",
            ),
        ];
        for (words, head, saved) in cases {
            let e = refusal(words).unwrap_or_else(|| panic!("{words:?} accepted"));
            assert!(e.starts_with(head) && e.contains(saved), "{words:?}: {e}");
        }
        // two at once: the first in the table is named
        let e = refusal(&["--seed", "1", "--loss", "ce"]).expect("refused");
        assert!(e.starts_with("--loss ce"), "{e}");
        for words in [
            &["--loss", "ls"][..],
            &["--config", "nano"],
            &["--batch-size", "2"],
            &["--seed", "817"],
            &["--vocab-size", "32"],
            &["--keyframe-weight", "1"],
            &["--safety-weight", "16"],
            &["--braking-scenes", "1"],
            &["--lr", "1e-4", "--max-steps", "9"],
        ] {
            assert_eq!(refusal(words), None, "{words:?}");
        }
    }
}
