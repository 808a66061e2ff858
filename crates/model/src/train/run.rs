//! A training run: [`run`] steps a [`Trainer`] from its current step to
//! [`Trainer::total_steps`], validates after every epoch (and after the last step of a run
//! capped mid-epoch), keeps snapshots and checkpoints on schedule, and stops cleanly when the
//! interrupt flag is set. What it did goes to a [`RunObserver`]: the loop knows nothing of
//! files of its own, the observer nothing of the schedule.
//!
//! Crash safety: the observer is flushed before every checkpoint, so the rows on disk never
//! run behind the checkpoint a resume starts from; a step whose loss is not finite stops the
//! run before anything is saved, leaving the last good checkpoint as it was.

use super::{StepStats, Trainer};
use crate::batch::SceneSample;
use crate::bundle::BundleError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Where and how often a run saves.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// The checkpoint folder a resume starts from.
    pub checkpoint: PathBuf,
    /// Steps between checkpoints (≥ 1).
    pub checkpoint_every: u64,
    /// Folder of the f16 model snapshots ([`snapshot_dir`]).
    pub snapshots: PathBuf,
    /// Steps between snapshots besides the one after every epoch; 0: epochs only.
    pub snapshot_every: u64,
}

/// One optimizer step, as the run saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Steps done, this one included (1-based).
    pub step: u64,
    /// Epoch of the step (0-based).
    pub epoch: u64,
    /// Learning rate the step used.
    pub lr: f64,
    pub stats: StepStats,
    /// Wall time of the step, s.
    pub seconds: f64,
}

impl StepRecord {
    /// Training scenes per second of wall time.
    pub fn scenes_per_s(&self) -> f64 {
        self.stats.scenes as f64 / self.seconds.max(1e-9)
    }
}

/// The end of an epoch: the training figures of its steps and the validation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochRecord {
    /// Epochs done (1-based).
    pub epoch: u64,
    pub step: u64,
    /// Target-weighted mean training loss of the epoch's steps.
    pub train_loss: f64,
    pub train_accuracy: f64,
    /// Validation; `None` when the run has no validation scenes.
    pub val: Option<StepStats>,
}

/// What a run tells the outside world. Errors stop the run (after the step that raised them,
/// before its checkpoint).
pub trait RunObserver {
    /// After every optimizer step.
    fn step(&mut self, r: &StepRecord) -> std::io::Result<()>;
    /// After each epoch's validation.
    fn epoch(&mut self, r: &EpochRecord) -> std::io::Result<()>;
    /// Everything recorded so far must reach the disk: called before every checkpoint and
    /// when the run stops for any reason.
    fn flush(&mut self) -> std::io::Result<()>;
    /// After a checkpoint of `step` was written.
    fn checkpointed(&mut self, _step: u64) {}
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// Reached the total; the checkpoint holds the last step.
    Finished { step: u64 },
    /// Stopped by the interrupt flag after `step`, checkpointed there.
    Interrupted { step: u64 },
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A step's loss was not finite: the parameters are damaged and nothing was saved after
    /// the last checkpoint.
    #[error("loss became {loss} at step {step}: training diverged")]
    Diverged { step: u64, loss: f64 },
    /// The observer failed (a run log could not be written).
    #[error("run log: {0}")]
    Log(#[from] std::io::Error),
    /// A checkpoint or snapshot could not be written.
    #[error(transparent)]
    Save(#[from] BundleError),
}

/// The snapshot folder of `step` in `snapshots` (`step-NNNNNN`).
pub fn snapshot_dir(snapshots: &Path, step: u64) -> PathBuf {
    snapshots.join(format!("step-{step:06}"))
}

/// Steps `trainer` on `train` to its total ([module docs](self)). `val` may be empty.
pub fn run(
    trainer: &mut Trainer,
    train: &[SceneSample],
    val: &[SceneSample],
    settings: &RunSettings,
    observer: &mut dyn RunObserver,
    interrupted: &AtomicBool,
) -> Result<RunEnd, RunError> {
    let total = trainer.total_steps();
    let spe = trainer.state.steps_per_epoch.max(1);
    let every = settings.checkpoint_every.max(1);
    let mut epoch_stats = StepStats::default();
    let mut epoch_loss_sum = 0.0;
    while trainer.state.step < total {
        let lr = trainer.lr_at(trainer.state.step, total);
        let t0 = Instant::now();
        let stats = trainer.train_step(train);
        let step = trainer.state.step;
        let record = StepRecord {
            step,
            epoch: (step - 1) / spe,
            lr,
            stats,
            seconds: t0.elapsed().as_secs_f64(),
        };
        observer.step(&record)?;
        epoch_loss_sum += stats.loss * stats.counted;
        epoch_stats.correct += stats.correct;
        epoch_stats.counted += stats.counted;
        if !stats.loss.is_finite() {
            observer.flush()?;
            return Err(RunError::Diverged {
                step,
                loss: stats.loss,
            });
        }
        let epoch_done = step.is_multiple_of(spe) || step == total;
        if epoch_done {
            let v = (!val.is_empty()).then(|| trainer.evaluate(val));
            observer.epoch(&EpochRecord {
                epoch: record.epoch + 1,
                step,
                train_loss: epoch_loss_sum / epoch_stats.counted.max(1.0),
                train_accuracy: epoch_stats.accuracy(),
                val: v,
            })?;
            epoch_stats = StepStats::default();
            epoch_loss_sum = 0.0;
        }
        if epoch_done
            || (settings.snapshot_every > 0 && step.is_multiple_of(settings.snapshot_every))
        {
            std::fs::create_dir_all(&settings.snapshots).map_err(|e| BundleError::Io {
                path: settings.snapshots.display().to_string(),
                source: e,
            })?;
            trainer
                .bundle()
                .save_dir(&snapshot_dir(&settings.snapshots, step), true)?;
        }
        if step.is_multiple_of(every) {
            checkpoint(trainer, settings, observer)?;
        }
        if interrupted.load(Ordering::SeqCst) {
            checkpoint(trainer, settings, observer)?;
            return Ok(RunEnd::Interrupted { step });
        }
    }
    checkpoint(trainer, settings, observer)?;
    Ok(RunEnd::Finished {
        step: trainer.state.step,
    })
}

fn checkpoint(
    trainer: &Trainer,
    settings: &RunSettings,
    observer: &mut dyn RunObserver,
) -> Result<(), RunError> {
    observer.flush()?;
    trainer.save_checkpoint(&settings.checkpoint)?;
    observer.checkpointed(trainer.state.step);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::trainer::tests::{data, small_nano};
    use super::*;
    use crate::backend::default_device;
    use crate::loss::Loss;
    use crate::train::TrainConfig;
    use std::sync::Arc;
    use stopgo_core::tokenizer::MapTokenConfig;

    /// Records what the run reported, in order; sets the interrupt flag after `stop_after`.
    #[derive(Default)]
    struct Recorder {
        events: Vec<String>,
        losses: Vec<f64>,
        stop_after: Option<(u64, Arc<AtomicBool>)>,
    }

    impl RunObserver for Recorder {
        fn step(&mut self, r: &StepRecord) -> std::io::Result<()> {
            self.events.push(format!("step {}", r.step));
            self.losses.push(r.stats.loss);
            if let Some((s, flag)) = &self.stop_after
                && r.step == *s
            {
                flag.store(true, Ordering::SeqCst);
            }
            Ok(())
        }
        fn epoch(&mut self, r: &EpochRecord) -> std::io::Result<()> {
            assert!(r.val.is_some_and(|v| v.ce.is_finite() && v.counted > 0.0));
            self.events.push(format!("epoch {} at {}", r.epoch, r.step));
            Ok(())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.events.push("flush".into());
            Ok(())
        }
        fn checkpointed(&mut self, step: u64) {
            self.events.push(format!("checkpoint {step}"));
        }
    }

    /// The schedule, the flush before every checkpoint, and an interrupted run that resumes
    /// from its checkpoint to the same losses as a run that never stopped.
    #[test]
    fn a_run_validates_saves_on_schedule_and_resumes_where_it_was_interrupted() {
        let (vocab, scenes) = data(3, 48);
        let (train, val) = scenes.split_at(2);
        let cfg = small_nano(vocab.len());
        let device = default_device().expect("backend");
        let dir = std::env::temp_dir().join(format!("stopgo-run-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let settings = RunSettings {
            checkpoint: dir.join("checkpoint"),
            checkpoint_every: 3,
            snapshots: dir.join("snapshots"),
            snapshot_every: 4,
        };
        let tc = TrainConfig {
            loss: Loss::Ce,
            lr: 1e-3,
            batch_size: 1,
            epochs: 3,
            ..TrainConfig::default()
        };
        let fresh = || {
            let mut t = Trainer::new(
                cfg.clone(),
                tc.clone(),
                vocab.clone(),
                MapTokenConfig::default(),
                &device,
            );
            t.state.steps_per_epoch = t.steps_for(train.len());
            t
        };
        let flag = AtomicBool::new(false);
        let mut whole = Recorder::default();
        let mut t = fresh();
        let end = run(&mut t, train, val, &settings, &mut whole, &flag).unwrap();
        assert_eq!(end, RunEnd::Finished { step: 6 });
        let want: Vec<&str> = vec![
            "step 1",
            "step 2",
            "epoch 1 at 2",
            "step 3",
            "flush",
            "checkpoint 3",
            "step 4",
            "epoch 2 at 4",
            "step 5",
            "step 6",
            "epoch 3 at 6",
            "flush",
            "checkpoint 6",
            "flush",
            "checkpoint 6",
        ];
        assert_eq!(whole.events, want);
        for s in [2, 4, 6] {
            assert!(
                snapshot_dir(&settings.snapshots, s)
                    .join("config.json")
                    .exists()
            );
        }
        assert!(!snapshot_dir(&settings.snapshots, 3).exists());

        // interrupted after step 4, then resumed from the checkpoint
        let _ = std::fs::remove_dir_all(&dir);
        let flag = Arc::new(AtomicBool::new(false));
        let mut first = Recorder {
            stop_after: Some((4, flag.clone())),
            ..Recorder::default()
        };
        let mut t = fresh();
        let end = run(&mut t, train, val, &settings, &mut first, &flag).unwrap();
        assert_eq!(end, RunEnd::Interrupted { step: 4 });
        assert_eq!(
            first.events.last().map(String::as_str),
            Some("checkpoint 4")
        );
        let mut t = Trainer::load_checkpoint(&settings.checkpoint, &device).unwrap();
        assert_eq!(t.state.step, 4);
        let mut rest = Recorder::default();
        flag.store(false, Ordering::SeqCst);
        let end = run(&mut t, train, val, &settings, &mut rest, &flag).unwrap();
        assert_eq!(end, RunEnd::Finished { step: 6 });
        let resumed: Vec<f64> = first.losses.iter().chain(&rest.losses).copied().collect();
        assert_eq!(resumed, whole.losses, "bit-identical after the resume");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
