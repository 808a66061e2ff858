//! Training an experiment's SMART models, in this process or one child process per loss.

use super::Experiment;
use crate::train::TrainJob;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use stopgo_model::loss::Loss;

/// Trains SMART with `loss` at size `config` on the experiment's data into `out`.
pub(crate) fn train(exp: &Experiment, loss: Loss, config: &str, out: &Path) -> Result<()> {
    let plan = &exp.plan;
    let mut job = TrainJob::new(exp.data_dir(), out.to_path_buf(), loss, config);
    job.train.epochs = plan.epochs;
    job.train.seed = exp.seed;
    job.train.max_steps = plan.train_steps;
    job.max_scenarios = plan.train_scenarios;
    // retrained only when the folder's model is stale
    job.overwrite = true;
    job.quiet = exp.quiet;
    crate::train::train(&job, None)
}

/// Trains every `(loss, dir)` of `group` at once, each in a child `stopgo train` process with
/// the settings of [`train`] (the child's output goes to `dir/train.log`). Waits for all; an
/// error names every loss whose process failed, with its log.
pub(crate) fn train_in_processes(
    exp: &Experiment,
    config: &str,
    group: &[(Loss, PathBuf)],
) -> Result<()> {
    let exe = std::env::current_exe().context("locating the stopgo binary")?;
    let plan = &exp.plan;
    let mut children = Vec::new();
    for (loss, dir) in group {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let log_path = dir.join("train.log");
        let log = std::fs::File::create(&log_path)
            .with_context(|| format!("creating {}", log_path.display()))?;
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg("train")
            .arg("--data")
            .arg(exp.data_dir())
            .arg("--out")
            .arg(dir)
            .args(["--loss", loss.name(), "--config", config])
            .args(["--epochs", &plan.epochs.to_string()])
            .args(["--seed", &exp.seed.to_string()])
            .args(["--overwrite", "--quiet"]);
        if let Some(steps) = plan.train_steps {
            cmd.args(["--max-steps", &steps.to_string()]);
        }
        if let Some(n) = plan.train_scenarios {
            cmd.args(["--max-scenarios", &n.to_string()]);
        }
        let child = cmd
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting `{} train`", exe.display()))?;
        if !exp.quiet {
            eprintln!(
                "   {}: process {}, log {}",
                loss.name(),
                child.id(),
                log_path.display()
            );
        }
        children.push((loss, log_path, child));
    }
    let mut failed = Vec::new();
    for (loss, log_path, mut child) in children {
        let status = child.wait().context("waiting for a training process")?;
        if !status.success() {
            failed.push(format!(
                "{} ({status}, see {})",
                loss.name(),
                log_path.display()
            ));
        }
    }
    if !failed.is_empty() {
        anyhow::bail!("training failed for {}", failed.join("; "));
    }
    Ok(())
}
