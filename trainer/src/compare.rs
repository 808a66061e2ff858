//! `stopgo compare A.json B.json [--less C.json D.json]`: paired difference of two evaluations
//! of the same scenarios (the per-scenario reports of `stopgo eval --json --per-scenario`),
//! with a percentile-bootstrap interval over scenarios.

use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use stopgo_core::metrics::bootstrap::{self, Interval};

/// Paired comparison of two methods scored on the same scenarios.
///
/// Each file is the output of `stopgo eval --json --per-scenario` (the same scenarios and
/// rollout seeds make the comparison paired). Prints the mean per-scenario difference A − B with
/// its 95 % bootstrap interval. With `--less C D`, also the difference of differences
/// (A − B) − (C − D), e.g. whether label smoothing loses less realism to noise than CE:
/// `compare ls-noisy ls-clean --less ce-noisy ce-clean`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Evaluation report of method A (`stopgo eval --json --per-scenario`).
    a: PathBuf,
    /// Evaluation report of method B (the reference).
    b: PathBuf,
    /// Two more reports C D: also report (A − B) − (C − D) over scenarios all four share.
    #[arg(long, num_args = 2, value_names = ["C", "D"])]
    less: Vec<PathBuf>,
    /// Per-scenario score compared: `realism` (the meta-metric, default), `minade`, `ade`, or
    /// any per-scenario field of the report (e.g. `collision_indication_likelihood`).
    #[arg(long, default_value = "realism")]
    metric: String,
    /// Bootstrap resamples of the mean difference.
    #[arg(long, default_value_t = bootstrap::DEFAULT_RESAMPLES as u32, value_parser = clap::value_parser!(u32).range(1..))]
    bootstrap: u32,
    /// Seed of the bootstrap resampling.
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

/// One report's per-scenario values of the compared field, by scenario id.
#[derive(Debug)]
struct Scores {
    path: PathBuf,
    by_id: HashMap<String, f64>,
}

#[derive(Debug, Serialize)]
struct Difference {
    label: String,
    means: Vec<f64>,
    difference: Interval,
}

#[derive(Debug, Serialize)]
struct Report {
    metric: String,
    scenarios: usize,
    resamples: usize,
    differences: Vec<Difference>,
}

/// The report's field name for a `--metric` value.
fn field_name(metric: &str) -> &str {
    match metric {
        "realism" | "metametric" => "metametric",
        "minade" | "min_ade" => "min_average_displacement_error",
        "ade" => "average_displacement_error",
        other => other,
    }
}

fn load(path: &Path, field: &str) -> Result<Scores> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let doc: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a JSON evaluation report", path.display()))?;
    parse(path, &doc, field)
}

fn parse(path: &Path, doc: &serde_json::Value, field: &str) -> Result<Scores> {
    let Some(rows) = doc.get("per_scenario").and_then(|v| v.as_array()) else {
        bail!(
            "{} has no per-scenario scores: write it with `stopgo eval --json --per-scenario`",
            path.display()
        );
    };
    let mut by_id = HashMap::new();
    for (i, row) in rows.iter().enumerate() {
        let id = row
            .get("scenario_id")
            .and_then(|v| v.as_str())
            .filter(|s| !s.is_empty())
            .with_context(|| {
                format!(
                    "{}: per-scenario row {i} has no scenario_id",
                    path.display()
                )
            })?;
        let value = row.get(field).and_then(|v| v.as_f64()).with_context(|| {
            format!(
                "{}: scenario {id} has no numeric field {field:?} (fields: realism, minade, ade \
                 or a per-scenario field name)",
                path.display()
            )
        })?;
        if !value.is_finite() {
            bail!("{}: scenario {id} has a non-finite {field}", path.display());
        }
        if by_id.insert(id.to_string(), value).is_some() {
            bail!("{}: scenario {id} is listed twice", path.display());
        }
    }
    if by_id.is_empty() {
        bail!("{} scores no scenarios", path.display());
    }
    Ok(Scores {
        path: path.to_path_buf(),
        by_id,
    })
}

/// The scenario ids of `reports`, which must all score the same scenarios (sorted).
fn common_ids(reports: &[Scores]) -> Result<Vec<String>> {
    let first = &reports[0];
    for r in &reports[1..] {
        if let Some(id) = first.by_id.keys().find(|id| !r.by_id.contains_key(*id)) {
            bail!(
                "{} and {} do not score the same scenarios ({} vs {}; {id} is missing from the \
                 second): a paired comparison needs the same scenarios",
                first.path.display(),
                r.path.display(),
                first.by_id.len(),
                r.by_id.len()
            );
        }
        if r.by_id.len() != first.by_id.len() {
            bail!(
                "{} scores {} scenarios, {} scores {}: a paired comparison needs the same scenarios",
                first.path.display(),
                first.by_id.len(),
                r.path.display(),
                r.by_id.len()
            );
        }
    }
    let mut ids: Vec<String> = first.by_id.keys().cloned().collect();
    ids.sort();
    Ok(ids)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// A − B and, given C and D, C − D and (A − B) − (C − D), over the same scenarios.
fn differences(
    reports: &[Scores],
    resamples: usize,
    seed: u64,
) -> Result<(usize, Vec<Difference>)> {
    let ids = common_ids(reports)?;
    let column = |r: &Scores| -> Vec<f64> { ids.iter().map(|id| r.by_id[id]).collect() };
    let cols: Vec<Vec<f64>> = reports.iter().map(column).collect();
    let gap = |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x - y).collect() };
    let interval = |d: &[f64]| {
        bootstrap::bootstrap_mean(d, resamples, 0.95, seed).context("no bootstrap interval")
    };
    let mut out = Vec::new();
    let ab = gap(&cols[0], &cols[1]);
    out.push(Difference {
        label: "A − B".into(),
        means: vec![mean(&cols[0]), mean(&cols[1])],
        difference: interval(&ab)?,
    });
    if cols.len() == 4 {
        let cd = gap(&cols[2], &cols[3]);
        out.push(Difference {
            label: "C − D".into(),
            means: vec![mean(&cols[2]), mean(&cols[3])],
            difference: interval(&cd)?,
        });
        out.push(Difference {
            label: "(A − B) − (C − D)".into(),
            means: vec![mean(&ab), mean(&cd)],
            difference: interval(&gap(&ab, &cd))?,
        });
    }
    Ok((ids.len(), out))
}

pub fn run(a: Args) -> Result<()> {
    let field = field_name(&a.metric);
    let mut paths = vec![a.a.clone(), a.b.clone()];
    paths.extend(a.less.iter().cloned());
    let reports = paths
        .iter()
        .map(|p| load(p, field))
        .collect::<Result<Vec<_>>>()?;
    let (scenarios, differences) = differences(&reports, a.bootstrap as usize, a.bootstrap_seed)?;
    let report = Report {
        metric: field.to_string(),
        scenarios,
        resamples: a.bootstrap as usize,
        differences,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let names = ["A", "B", "C", "D"];
    for (name, p) in names.iter().zip(&paths) {
        println!("{name}: {}", p.display());
    }
    println!(
        "{field}, paired over {scenarios} scenarios, 95 % bootstrap interval ({} resamples, seed {}):",
        a.bootstrap, a.bootstrap_seed
    );
    for d in &report.differences {
        let i = &d.difference;
        println!(
            "  {:<18} {:+.4} [{:+.4}, {:+.4}]{}",
            d.label,
            i.mean,
            i.lo,
            i.hi,
            if i.lo > 0.0 || i.hi < 0.0 {
                "  (excludes 0)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn report(rows: &[(&str, f64)]) -> serde_json::Value {
        let rows: Vec<_> = rows
            .iter()
            .map(|(id, m)| json!({"scenario_id": id, "metametric": m, "min_average_displacement_error": 2.0 * m}))
            .collect();
        json!({"config": "challenge_2025", "per_scenario": rows})
    }

    fn scores(name: &str, rows: &[(&str, f64)], field: &str) -> Result<Scores> {
        parse(Path::new(name), &report(rows), field)
    }

    #[test]
    fn the_difference_is_paired_by_scenario_id() {
        // B lists the scenarios in another order: pairing must follow the ids
        let a = scores(
            "a",
            &[("s1", 0.80), ("s2", 0.70), ("s3", 0.90), ("s4", 0.60)],
            "metametric",
        )
        .unwrap();
        let b = scores(
            "b",
            &[("s4", 0.58), ("s3", 0.88), ("s1", 0.79), ("s2", 0.67)],
            "metametric",
        )
        .unwrap();
        let (n, d) = differences(&[a, b], 1000, 0).unwrap();
        assert_eq!(n, 4);
        assert_eq!(d.len(), 1);
        let i = &d[0].difference;
        // gaps 0.01, 0.03, 0.02, 0.02: every resample mean lies in [0.01, 0.03]
        assert!((i.mean - 0.02).abs() < 1e-9, "{i:?}");
        assert!(
            i.lo >= 0.01 - 1e-9 && i.hi <= 0.03 + 1e-9 && i.lo < i.hi,
            "{i:?}"
        );
        assert!((d[0].means[0] - 0.75).abs() < 1e-9 && (d[0].means[1] - 0.73).abs() < 1e-9);
    }

    #[test]
    fn the_difference_of_differences_compares_two_gaps() {
        let ids = ["s1", "s2", "s3"];
        let rows = |v: [f64; 3]| -> Vec<(&str, f64)> { ids.iter().copied().zip(v).collect() };
        let r = |name, v| scores(name, &rows(v), "metametric").unwrap();
        // A − B = −0.02 everywhere, C − D = −0.05 everywhere: (A − B) − (C − D) = +0.03
        let reports = [
            r("a", [0.70, 0.75, 0.80]),
            r("b", [0.72, 0.77, 0.82]),
            r("c", [0.65, 0.70, 0.75]),
            r("d", [0.70, 0.75, 0.80]),
        ];
        let (n, d) = differences(&reports, 200, 3).unwrap();
        assert_eq!((n, d.len()), (3, 3));
        let close = |x: f64, y: f64| (x - y).abs() < 1e-9;
        assert!(close(d[0].difference.mean, -0.02));
        assert!(close(d[1].difference.mean, -0.05));
        let dd = &d[2].difference;
        assert!(
            close(dd.mean, 0.03) && close(dd.lo, 0.03) && close(dd.hi, 0.03),
            "{dd:?}"
        );
    }

    #[test]
    fn metric_names_select_report_fields() {
        let a = scores("a", &[("s1", 0.5)], field_name("minade")).unwrap();
        assert!((a.by_id["s1"] - 1.0).abs() < 1e-12);
        let e = scores("a", &[("s1", 0.5)], field_name("kinematic")).unwrap_err();
        assert!(
            e.to_string().contains("no numeric field \"kinematic\""),
            "{e}"
        );
    }

    #[test]
    fn reports_of_other_scenarios_or_without_rows_are_refused() {
        let a = scores("a", &[("s1", 0.8), ("s2", 0.7)], "metametric").unwrap();
        let b = scores("b", &[("s1", 0.8), ("s3", 0.7)], "metametric").unwrap();
        let e = differences(&[a, b], 100, 0).unwrap_err().to_string();
        assert!(
            e.contains("do not score the same scenarios") && e.contains("s2"),
            "{e}"
        );

        let a = scores("a", &[("s1", 0.8)], "metametric").unwrap();
        let b = scores("b", &[("s1", 0.8), ("s3", 0.7)], "metametric").unwrap();
        let e = differences(&[a, b], 100, 0).unwrap_err().to_string();
        assert!(e.contains("a scores 1 scenarios, b scores 2"), "{e}");

        let e = parse(
            Path::new("x.json"),
            &json!({"config": "challenge_2025"}),
            "metametric",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("--per-scenario"), "{e}");
        let twice = scores("t", &[("s1", 0.8), ("s1", 0.7)], "metametric").unwrap_err();
        assert!(twice.to_string().contains("listed twice"), "{twice}");
    }

    #[test]
    fn a_file_that_is_not_a_report_names_itself() {
        let dir = std::env::temp_dir().join(format!("stopgo-compare-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("truncated.json");
        std::fs::write(&bad, "{\"per_scenario\": [").unwrap();
        let e = format!("{:#}", load(&bad, "metametric").unwrap_err());
        assert!(
            e.contains("truncated.json is not a JSON evaluation report"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            load(&dir.join("missing.json"), "metametric").unwrap_err()
        );
        assert!(e.contains("reading") && e.contains("missing.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
