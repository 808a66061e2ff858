//! Methods on a test target: SMART training runs, rollouts and WOSAC scores of one method.

use super::*;
use crate::progress;
use crate::train::TrainJob;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use stopgo_core::Scenario;
use stopgo_core::metrics::bootstrap::{self, BucketIntervals};
use stopgo_core::metrics::{self, DatasetMetrics, MetricsConfig, ScenarioMetrics};
use stopgo_core::policy::Policy;
use stopgo_core::rollout::{self, RolloutConfig, SubmissionWriter};
use stopgo_core::submission::{ScenarioRollouts, SubmissionMeta};

/// One method's scores on a test target.
#[derive(Debug, Clone, Serialize)]
pub struct MethodScores {
    pub method: String,
    pub challenge_2025: DatasetMetrics,
    /// Freeway variant (speed histogram to 40 m/s), reported beside the standard numbers.
    pub freeway: DatasetMetrics,
    /// 95 % bootstrap intervals over scenarios (2025 config, then the freeway variant).
    pub intervals: BucketIntervals,
    pub freeway_intervals: BucketIntervals,
}

/// Scenarios every method is scored on, with where they come from.
pub(crate) struct Target {
    /// JSON key and submission folder: `clean`, `observed`, `real_i24`.
    pub key: &'static str,
    pub title: String,
    pub scenarios: Vec<Scenario>,
}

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

/// Rollouts of the method `spec` on `test` into `sub_dir/{slug}.binproto`, and its scores.
pub(crate) fn evaluate(
    exp: &Experiment,
    label: &str,
    spec: &str,
    test: &[Scenario],
    sub_dir: &Path,
) -> Result<MethodScores> {
    let policy = crate::rollout::policy_from_spec(spec)?;
    let file = sub_dir.join(format!("{}.binproto", slug(label)));
    let mut writer = SubmissionWriter::create(&file, &SubmissionMeta::for_method(label, 0))?;
    let (scores, _) = score_policy(
        policy.as_ref(),
        label,
        test,
        (exp.rollouts, exp.seed),
        exp.quiet,
        |r| Ok(writer.push(r)?),
    )?;
    writer.finish()?;
    Ok(scores)
}

/// Scores `rollouts` rollouts (seeded by `seed`) of `policy` on every scenario of `test`:
/// the 2025 and freeway metrics with 95 % bootstrap intervals; `keep` sees each scenario's
/// rollouts (e.g. to write a submission). Also returns each scenario's 2025 realism, in the
/// order of `test` (for paired comparisons).
pub(crate) fn score_policy(
    policy: &dyn Policy,
    label: &str,
    test: &[Scenario],
    (rollouts, seed): (usize, u64),
    quiet: bool,
    mut keep: impl FnMut(&ScenarioRollouts) -> Result<()>,
) -> Result<(MethodScores, Vec<f64>)> {
    let cfg = RolloutConfig {
        rollouts,
        seed,
        ..RolloutConfig::default()
    };
    let bar = progress::items(test.len() as u64, "scenarios");
    if quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let (std_cfg, fw_cfg) = (MetricsConfig::challenge_2025(), MetricsConfig::freeway());
    let mut standard: Vec<ScenarioMetrics> = Vec::new();
    let mut freeway: Vec<ScenarioMetrics> = Vec::new();
    for s in test {
        let r = rollout::run(policy, s, &cfg)?.to_scenario_rollouts();
        keep(&r)?;
        let features = metrics::scenario_features(s, &r, true)?;
        standard.push(metrics::score_features(&s.id, &features, &std_cfg));
        freeway.push(metrics::score_features(&s.id, &features, &fw_cfg));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let resamples = bootstrap::DEFAULT_RESAMPLES;
    let per_scenario = standard.iter().map(|m| f64::from(m.metametric)).collect();
    let scores = MethodScores {
        method: label.to_string(),
        challenge_2025: metrics::aggregate(&standard, &std_cfg),
        freeway: metrics::aggregate(&freeway, &fw_cfg),
        intervals: bootstrap::bucket_intervals(&standard, &std_cfg, resamples, seed),
        freeway_intervals: bootstrap::bucket_intervals(&freeway, &fw_cfg, resamples, seed),
    };
    Ok((scores, per_scenario))
}

pub(crate) fn slug(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}
