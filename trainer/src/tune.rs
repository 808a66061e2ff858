//! `stopgo tune`: choose SMART's sampling (top-k, top-p, temperature) on the validation split.

use crate::scoring::{paired, sample_scenarios, score_policy};
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use stopgo_core::data::SplitFiles;
use stopgo_core::metrics::bootstrap::Interval;

/// Roll out a SMART model with every combination of the given sampling settings on a seeded
/// sample of the **validation** split (the test split is never read), and rank them by WOSAC
/// 2025 realism, each with its 95 % interval and its paired difference to the model's own
/// setting (same scenarios, same seeds). Prints the `stopgo export --sampling` line that
/// ships the best one with the model.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model folder (`stopgo train`'s OUT/model or a snapshot, or an export).
    #[arg(long)]
    pub model: PathBuf,
    /// Data folder with `val*` shards.
    #[arg(long)]
    pub data: PathBuf,
    /// Validation scenarios (a seeded sample over every val shard).
    #[arg(long, default_value_t = 48)]
    pub scenarios: usize,
    /// Rollouts per scenario.
    #[arg(long, default_value_t = 32)]
    pub rollouts: usize,
    /// Seed of the sample and of the rollouts.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Top-k values tried.
    #[arg(long, value_delimiter = ',', default_values_t = [3, 5, 10, 20])]
    pub top_k: Vec<usize>,
    /// Temperatures tried.
    #[arg(long, value_delimiter = ',', default_values_t = [0.7, 0.85, 1.0])]
    pub temperature: Vec<f64>,
    /// Top-p values tried (1: off).
    #[arg(long, value_delimiter = ',', default_values_t = [1.0])]
    pub top_p: Vec<f64>,
    /// Also write the ranking as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long)]
    pub quiet: bool,
}

/// One setting's scores on the validation sample.
#[derive(Debug, Clone, Serialize)]
pub struct Tried {
    pub sampling: String,
    pub realism: f64,
    pub interval: Option<Interval>,
    pub min_ade: f64,
    /// Paired difference to the model's own setting: mean and 95 % interval.
    pub vs_default: Option<Interval>,
    /// Realism of every scenario, in the sample's order (the same for every model tuned with
    /// the same data, `--scenarios` and `--seed`): for paired differences between models.
    pub per_scenario: Vec<f64>,
}

/// The settings of the grid as `@` suffixes (`top_k=5,top_p=1,temperature=0.85`).
pub fn grid(top_k: &[usize], top_p: &[f64], temperature: &[f64]) -> Vec<String> {
    let mut out = Vec::new();
    for &k in top_k {
        for &p in top_p {
            for &t in temperature {
                out.push(format!("top_k={k},top_p={p},temperature={t}"));
            }
        }
    }
    out
}

pub fn run(a: Args) -> Result<()> {
    if a.scenarios == 0 || a.rollouts == 0 {
        bail!("--scenarios and --rollouts must be at least 1");
    }
    let settings = grid(&a.top_k, &a.top_p, &a.temperature);
    if settings.is_empty() {
        bail!("the grid is empty: give at least one --top-k, --top-p and --temperature");
    }
    let model = a.model.display().to_string();
    // every setting is checked before any rollout runs
    for s in &settings {
        crate::rollout::policy_from_spec(&format!("smart:{model}@{s}"))
            .with_context(|| format!("sampling {s}"))?;
    }
    let splits = SplitFiles::in_dir(&a.data)?;
    if splits.val.is_empty() {
        bail!(
            "{} has no val* shards: sampling is chosen on the validation split only",
            a.data.display()
        );
    }
    let val = sample_scenarios(&splits.val, Some(a.scenarios), a.seed)?;
    let score = |label: &str, spec: &str| -> Result<(f64, Option<Interval>, f64, Vec<f64>)> {
        let policy = crate::rollout::policy_from_spec(spec)?;
        let (s, per) = score_policy(
            policy.as_ref(),
            label,
            &val,
            (a.rollouts, a.seed),
            a.quiet,
            |_| Ok(()),
        )?;
        let b = &s.challenge_2025.bucketed_metrics;
        Ok((
            f64::from(b.realism_meta_metric),
            s.intervals.realism_meta_metric,
            f64::from(b.min_ade),
            per,
        ))
    };
    if !a.quiet {
        eprintln!(
            "{} settings + the model's own on {} validation scenarios × {} rollouts",
            settings.len(),
            val.len(),
            a.rollouts
        );
    }
    let (r0, i0, ade0, base) = score("model's own", &format!("smart:{model}"))?;
    let mut tried = vec![Tried {
        sampling: "model's own".into(),
        realism: r0,
        interval: i0,
        min_ade: ade0,
        vs_default: None,
        per_scenario: base.clone(),
    }];
    for s in &settings {
        let (r, i, ade, per) = score(s, &format!("smart:{model}@{s}"))?;
        if !a.quiet {
            eprintln!("{s}: realism {r:.4}");
        }
        tried.push(Tried {
            sampling: s.clone(),
            realism: r,
            interval: i,
            min_ade: ade,
            vs_default: paired(&per, &base, a.seed),
            per_scenario: per,
        });
    }
    tried.sort_by(|x, y| y.realism.total_cmp(&x.realism));
    print!("{}", table(&a, val.len(), &tried));
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&tried)?;
        stopgo_core::io::write_atomic(path, text.as_bytes())?;
    }
    Ok(())
}

fn table(a: &Args, n: usize, tried: &[Tried]) -> String {
    let iv = |i: &Option<Interval>| {
        i.as_ref()
            .map_or("".into(), |i| format!("[{:.3}, {:.3}]", i.lo, i.hi))
    };
    let mut t = String::new();
    let _ = writeln!(
        t,
        "Sampling of {} on {n} validation scenarios (seed {}), {} rollouts, WOSAC 2025:\n",
        a.model.display(),
        a.seed,
        a.rollouts
    );
    let _ = writeln!(
        t,
        "| sampling | realism | 95 % interval | minADE | vs model's own (paired) |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|");
    for x in tried {
        let d = x.vs_default.as_ref().map_or("—".into(), |d| {
            format!("{:+.4} [{:+.4}, {:+.4}]", d.mean, d.lo, d.hi)
        });
        let _ = writeln!(
            t,
            "| {} | {:.4} | {} | {:.2} | {d} |",
            x.sampling,
            x.realism,
            iv(&x.interval),
            x.min_ade
        );
    }
    if let Some(best) = tried.first().filter(|b| b.vs_default.is_some()) {
        let _ = writeln!(
            t,
            "\nbest: {}; ship it with `stopgo export --checkpoint {} --out DIR --half --sampling {}`",
            best.sampling,
            a.model.display(),
            best.sampling
        );
    } else {
        let _ = writeln!(t, "\nbest: the model's own setting");
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_every_combination() {
        let g = grid(&[5, 10], &[1.0], &[0.7, 1.0]);
        assert_eq!(
            g,
            [
                "top_k=5,top_p=1,temperature=0.7",
                "top_k=5,top_p=1,temperature=1",
                "top_k=10,top_p=1,temperature=0.7",
                "top_k=10,top_p=1,temperature=1"
            ]
        );
        assert!(grid(&[], &[1.0], &[1.0]).is_empty());
    }

    #[test]
    fn paired_difference_is_the_mean_gap_with_an_interval() {
        let base = [0.70, 0.80, 0.75, 0.90];
        let better: Vec<f64> = base.iter().map(|b| b + 0.02).collect();
        let d = paired(&better, &base, 1).expect("interval");
        assert!(
            (d.mean - 0.02).abs() < 1e-12 && (d.lo - 0.02).abs() < 1e-9,
            "{d:?}"
        );
        assert!(paired(&better[..3], &base, 1).is_none());
    }
}
