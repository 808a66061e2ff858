//! `stopgo eval --scenarios DIR|FILE --submission FILE`: WOSAC realism metrics of a submission.

use crate::progress;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;
use stopgo_core::metrics::bootstrap::{self, BucketIntervals};
use stopgo_core::metrics::{self, DatasetMetrics, Evaluation, MetricsConfig, ScenarioMetrics};
use stopgo_core::submission::{CHALLENGE_ROLLOUTS, ValidationMode, validate_rollouts_with};
use stopgo_core::{ScenarioRollouts, io};

/// Score simulated rollouts against logged scenarios with the Waymo Sim Agents metrics.
///
/// Rollouts are matched to scenarios by scenario_id. Prints the paper's columns (realism
/// meta-metric, kinematic, interactive, map-based, minADE) and every likelihood, aggregated
/// over all matched scenarios, with percentile-bootstrap 95 % intervals over scenarios.
#[derive(clap::Args)]
pub struct Args {
    /// Scenario TFRecord files (plain or .gz) or directories of them.
    #[arg(long, required = true, num_args = 1..)]
    scenarios: Vec<PathBuf>,
    /// Submission .binproto files (SimAgentsChallengeSubmission; shards allowed, .gz allowed).
    #[arg(long, required = true, num_args = 1..)]
    submission: Vec<PathBuf>,
    /// Metrics config: `2025` (current challenge, default), `2024`, `freeway`, or the path of
    /// an official SimAgentMetricsConfig textproto.
    #[arg(long, default_value = "2025")]
    config: String,
    /// Also report the freeway variant (speed histogram to 40 m/s) beside the chosen config.
    #[arg(long)]
    freeway: bool,
    /// Require exactly 32 rollouts per scenario, as the challenge does.
    #[arg(long)]
    strict: bool,
    /// Print one JSON document on stdout (official field names) instead of tables.
    #[arg(long)]
    json: bool,
    /// Also list every scenario's scores.
    #[arg(long)]
    per_scenario: bool,
    /// Bootstrap resamples of the scenario means for the 95 % intervals (0: none).
    #[arg(long, default_value_t = bootstrap::DEFAULT_RESAMPLES)]
    bootstrap: usize,
    /// Seed of the bootstrap resampling.
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Serialize)]
struct Report {
    #[serde(flatten)]
    main: DatasetMetrics,
    #[serde(skip_serializing_if = "Option::is_none")]
    freeway: Option<DatasetMetrics>,
    /// 95 % bootstrap intervals over scenarios of the bucketed scores.
    #[serde(skip_serializing_if = "Option::is_none")]
    intervals: Option<BucketIntervals>,
    #[serde(skip_serializing_if = "Option::is_none")]
    freeway_intervals: Option<BucketIntervals>,
    unmatched_scenarios: usize,
    unmatched_rollouts: Vec<String>,
    failed: Vec<Failure>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    per_scenario: Vec<ScenarioMetrics>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    per_scenario_freeway: Vec<ScenarioMetrics>,
}

#[derive(Serialize)]
struct Failure {
    scenario_id: String,
    error: String,
}

fn load_config(spec: &str) -> Result<MetricsConfig> {
    if let Some(c) = MetricsConfig::builtin(spec) {
        return Ok(c);
    }
    let path = PathBuf::from(spec);
    if !path.exists() {
        bail!("--config {spec:?} is neither 2025, 2024, freeway nor an existing textproto file");
    }
    Ok(MetricsConfig::from_textproto_file(&path)?)
}

fn load_rollouts(files: &[PathBuf]) -> Result<HashMap<String, ScenarioRollouts>> {
    let mut by_id = HashMap::new();
    for f in files {
        let sub = io::read_submission(f)?;
        for r in sub.scenario_rollouts {
            if r.scenario_id.is_empty() {
                bail!("{}: a ScenarioRollouts has no scenario_id", f.display());
            }
            let id = r.scenario_id.clone();
            if by_id.insert(id.clone(), r).is_some() {
                bail!(
                    "{}: scenario {id} has rollouts twice in the submission",
                    f.display()
                );
            }
        }
    }
    if by_id.is_empty() {
        bail!("the submission contains no scenario rollouts");
    }
    Ok(by_id)
}

pub fn run(args: Args) -> Result<()> {
    let config = load_config(&args.config)?;
    let freeway = args.freeway.then(MetricsConfig::freeway);
    let mut rollouts = load_rollouts(&args.submission)?;
    let files = io::scenario_files(&args.scenarios)?;
    let bar = progress::items(rollouts.len() as u64, "scenarios");
    if args.quiet || args.json && !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mode = if args.strict {
        ValidationMode::Strict
    } else {
        ValidationMode::Lenient
    };
    let configs: Vec<MetricsConfig> = std::iter::once(config.clone())
        .chain(freeway.clone())
        .collect();
    let mut eval = Evaluation::new(configs)?;
    let mut failed = vec![];
    let mut unmatched_ids: Vec<String> = vec![];
    let mut odd_counts = 0;
    for file in &files {
        let (reader, _) = io::open_scenarios(file)?;
        for scenario in reader {
            let scenario = scenario.with_context(|| format!("reading {}", file.display()))?;
            let Some(r) = rollouts.remove(&scenario.id) else {
                unmatched_ids.push(scenario.id.clone());
                continue;
            };
            if r.joint_scenes.len() != CHALLENGE_ROLLOUTS {
                odd_counts += 1;
            }
            let result = validate_rollouts_with(&scenario, &r, mode)
                .map_err(stopgo_core::Error::from)
                .and_then(|()| eval.push(&scenario, &r));
            match result {
                Ok(_) => {}
                Err(e) => failed.push(Failure {
                    scenario_id: scenario.id.clone(),
                    error: e.to_string(),
                }),
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let mut unmatched_rollouts: Vec<String> = rollouts.into_keys().collect();
    unmatched_rollouts.sort();
    let unmatched_scenarios = unmatched_ids.len();
    let mismatch = unmatched_note(&unmatched_ids, &unmatched_rollouts);
    if odd_counts > 0 && !args.json {
        eprintln!(
            "note: {odd_counts} scenario(s) have a rollout count other than 32; the numbers are not comparable with the challenge's (use --strict to refuse them)"
        );
    }
    let intervals = |i: usize| {
        (args.bootstrap > 0).then(|| eval.intervals(i, args.bootstrap, args.bootstrap_seed))
    };
    let has_freeway = freeway.is_some();
    let (main, main_intervals) = (eval.aggregate(0), intervals(0));
    let (fw, fw_intervals) = if has_freeway {
        (Some(eval.aggregate(1)), intervals(1))
    } else {
        (None, None)
    };
    let mut per = eval.into_per_scenario().into_iter();
    let (scores, scores_fw) = (
        per.next().unwrap_or_default(),
        per.next().unwrap_or_default(),
    );
    let report = Report {
        main,
        freeway: fw,
        intervals: main_intervals,
        freeway_intervals: fw_intervals,
        unmatched_scenarios,
        unmatched_rollouts,
        failed,
        per_scenario: if args.per_scenario { scores } else { vec![] },
        per_scenario_freeway: if args.per_scenario { scores_fw } else { vec![] },
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_tables(&report, &config);
    }
    for f in &report.failed {
        eprintln!("error: scenario {}: {}", f.scenario_id, f.error);
    }
    if !report.failed.is_empty() {
        bail!(
            "{} scenario(s) could not be scored (see above)",
            report.failed.len()
        );
    }
    if report.main.num_scenarios == 0 {
        bail!(
            "no scenario was scored: no scenario_id of the submission was found among the scenarios ({mismatch})"
        );
    }
    if args.strict && !mismatch.is_empty() {
        bail!(
            "--strict: the submission must cover exactly the given scenarios ({} scored; {mismatch})",
            report.main.num_scenarios
        );
    }
    Ok(())
}

/// Both sides of an id mismatch, a few ids each; empty when every id matched.
fn unmatched_note(scenarios: &[String], rollouts: &[String]) -> String {
    let few = |v: &[String]| {
        let mut s = v.iter().take(3).cloned().collect::<Vec<_>>().join(", ");
        if v.len() > 3 {
            s.push_str(&format!(" and {} more", v.len() - 3));
        }
        s
    };
    let mut parts = vec![];
    if !scenarios.is_empty() {
        parts.push(format!(
            "{} scenario(s) without rollouts: {}",
            scenarios.len(),
            few(scenarios)
        ));
    }
    if !rollouts.is_empty() {
        parts.push(format!(
            "{} rollout set(s) without a scenario: {}",
            rollouts.len(),
            few(rollouts)
        ));
    }
    parts.join("; ")
}

fn print_tables(r: &Report, config: &MetricsConfig) {
    let sets: Vec<&DatasetMetrics> = std::iter::once(&r.main).chain(r.freeway.as_ref()).collect();
    println!(
        "WOSAC metrics over {} scenario(s); config {}",
        r.main.num_scenarios, config.name
    );
    if r.unmatched_scenarios > 0 || !r.unmatched_rollouts.is_empty() {
        println!(
            "({} scenario(s) without rollouts skipped; {} rollout set(s) without a scenario)",
            r.unmatched_scenarios,
            r.unmatched_rollouts.len()
        );
    }
    println!();
    println!(
        "{:<16} {:>9} {:>10} {:>12} {:>10} {:>8}",
        "config", "realism", "kinematic", "interactive", "map-based", "minADE"
    );
    for d in &sets {
        let b = &d.bucketed_metrics;
        println!(
            "{:<16} {:>9.4} {:>10.4} {:>12.4} {:>10.4} {:>8.4}",
            d.config,
            b.realism_meta_metric,
            b.kinematic_metrics,
            b.interactive_metrics,
            b.map_based_metrics,
            b.min_ade
        );
    }
    let ivs: Vec<&BucketIntervals> = std::iter::once(&r.intervals)
        .chain(std::iter::once(&r.freeway_intervals))
        .flatten()
        .collect();
    if !ivs.is_empty() {
        println!();
        println!(
            "95 % bootstrap intervals over {} scenarios ({} resamples):",
            r.main.num_scenarios, ivs[0].resamples
        );
        for (d, iv) in sets.iter().zip(&ivs) {
            println!(
                "{:<16} {:>19} {:>19} {:>19} {:>19} {:>19}",
                d.config,
                interval_text(iv.realism_meta_metric),
                interval_text(iv.kinematic_metrics),
                interval_text(iv.interactive_metrics),
                interval_text(iv.map_based_metrics),
                interval_text(iv.min_ade)
            );
        }
    }
    println!();
    print!("{:<40}", "field");
    for d in &sets {
        print!(" {:>16}", d.config);
    }
    println!();
    let rows: Vec<[(&str, f32); 16]> = sets.iter().map(|d| d.metrics.fields()).collect();
    for k in 0..16 {
        print!("{:<40}", rows[0][k].0);
        for row in &rows {
            print!(" {:>16.6}", row[k].1);
        }
        println!();
    }
    if !r.per_scenario.is_empty() {
        println!();
        println!(
            "{:<20} {:>9} {:>10} {:>12} {:>10} {:>8} {:>8}",
            "scenario", "realism", "kinematic", "interactive", "map-based", "minADE", "ADE"
        );
        for s in &r.per_scenario {
            let b = metrics::aggregate(std::slice::from_ref(s), config).bucketed_metrics;
            println!(
                "{:<20} {:>9.4} {:>10.4} {:>12.4} {:>10.4} {:>8.4} {:>8.4}",
                s.scenario_id,
                b.realism_meta_metric,
                b.kinematic_metrics,
                b.interactive_metrics,
                b.map_based_metrics,
                b.min_ade,
                s.average_displacement_error
            );
        }
    }
}

/// `[lo, hi]` with 4 decimals, or `n/a`.
pub(crate) fn interval_text(iv: Option<bootstrap::Interval>) -> String {
    iv.map_or("n/a".into(), |i| format!("[{:.4}, {:.4}]", i.lo, i.hi))
}
