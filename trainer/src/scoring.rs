//! Scoring methods on test scenarios, shared by `demo`, `sweep`, `curve` and `tune`: the seeded
//! test sample, a policy's rollouts with WOSAC scores and bootstrap intervals, and file names
//! made from method labels.

use crate::experiment::Experiment;
use crate::progress;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use stopgo_core::Scenario;
use stopgo_core::io;
use stopgo_core::metrics::bootstrap::{self, BucketIntervals, Interval};
use stopgo_core::metrics::{DatasetMetrics, Evaluation};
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
    /// Each scenario's 2025 realism, in the order scored (for paired differences; not in the
    /// tables).
    #[serde(skip)]
    pub per_scenario: Vec<f64>,
}

/// A seeded uniform sample of `limit` scenarios over all of `files` (reservoir sampling, so
/// only the sample is held), in file order; every scenario when `limit` is `None`.
pub(crate) fn sample_scenarios(
    files: &[PathBuf],
    limit: Option<usize>,
    seed: u64,
) -> Result<Vec<Scenario>> {
    let Some(n) = limit else {
        return read_limited(files, None);
    };
    let mut kept: Vec<(usize, Scenario)> = Vec::with_capacity(n);
    let mut i = 0usize;
    for f in files {
        for s in io::open_scenarios(f)?.0 {
            let s = s.with_context(|| format!("reading {}", f.display()))?;
            if kept.len() < n {
                kept.push((i, s));
            } else {
                let j = (rollout::rollout_seed(seed, i) % (i as u64 + 1)) as usize;
                if j < n {
                    kept[j] = (i, s);
                }
            }
            i += 1;
        }
    }
    kept.sort_by_key(|(k, _)| *k);
    Ok(kept.into_iter().map(|(_, s)| s).collect())
}

pub(crate) fn read_limited(files: &[PathBuf], limit: Option<usize>) -> Result<Vec<Scenario>> {
    let mut out = Vec::new();
    for f in files {
        for s in io::open_scenarios(f)?.0 {
            if limit.is_some_and(|l| out.len() >= l) {
                return Ok(out);
            }
            out.push(s?);
        }
    }
    Ok(out)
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
    let mut eval = Evaluation::challenge_and_freeway();
    for s in test {
        let r = rollout::run(policy, s, &cfg)?.to_scenario_rollouts();
        keep(&r)?;
        eval.push(s, &r)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let resamples = bootstrap::DEFAULT_RESAMPLES;
    let per_scenario: Vec<f64> = eval
        .per_scenario(0)
        .iter()
        .map(|m| f64::from(m.metametric))
        .collect();
    let scores = MethodScores {
        method: label.to_string(),
        challenge_2025: eval.aggregate(0),
        freeway: eval.aggregate(1),
        intervals: eval.intervals(0, resamples, seed),
        freeway_intervals: eval.intervals(1, resamples, seed),
        per_scenario: per_scenario.clone(),
    };
    Ok((scores, per_scenario))
}

/// Bootstrap interval (95 %) of the mean of `a[i] − b[i]`: a paired difference over the same
/// scenarios. `None` when the lengths differ or there is nothing to resample.
pub fn paired(a: &[f64], b: &[f64], seed: u64) -> Option<Interval> {
    if a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    bootstrap::bootstrap_mean(&d, bootstrap::DEFAULT_RESAMPLES, 0.95, seed)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_are_file_names() {
        assert_eq!(
            slug("SMART (CE + label smoothing)"),
            "smart-ce-label-smoothing"
        );
        assert_eq!(slug("constant speed"), "constant-speed");
    }

    #[test]
    fn test_scenarios_are_a_seeded_sample_over_every_file() {
        let dir = std::env::temp_dir().join(format!("stopgo-sample-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut files = Vec::new();
        for f in 0..2 {
            let scenarios: Vec<Scenario> = (0..10)
                .map(|i| {
                    let mut s =
                        stopgo_core::tokenizer::synthetic::freeway_scenario(i, 2, (20.0, 25.0));
                    s.id = format!("{f}-{i:02}");
                    s
                })
                .collect();
            let p = dir.join(format!("test.tfrecord-0000{f}-of-00002"));
            io::write_scenarios(&p, &scenarios).unwrap();
            files.push(p);
        }
        let ids = |seed: u64| -> Vec<String> {
            sample_scenarios(&files, Some(5), seed)
                .unwrap()
                .into_iter()
                .map(|s| s.id)
                .collect()
        };
        let a = ids(7);
        assert_eq!(a.len(), 5);
        assert_eq!(a, ids(7));
        assert_ne!(a, ids(8));
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(a, sorted, "kept in file order");
        assert_ne!(
            a,
            ["0-00", "0-01", "0-02", "0-03", "0-04"],
            "not the first five"
        );
        assert!(a.iter().any(|id| id.starts_with("1-")), "both files: {a:?}");
        assert_eq!(sample_scenarios(&files, None, 7).unwrap().len(), 20);
        assert_eq!(sample_scenarios(&files, Some(50), 7).unwrap().len(), 20);
        std::fs::remove_dir_all(&dir).ok();
    }
}
