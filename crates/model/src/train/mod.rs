//! Training: the [`Trainer`] (one optimizer step, validation, checkpoints; `trainer.rs`) and
//! the [`run`] that steps it to the end, validating, snapshotting and checkpointing on
//! schedule, and reporting to a [`run::RunObserver`] (the CLI's run log writes the CSVs, the
//! plot and the progress bar).

pub mod run;
mod trainer;

pub use trainer::*;
