//! Table 2 (markdown, JSON, chart), the time-space figures and `report.md`.

use super::*;
use crate::plots;
use crate::scoring::paired;
use anyhow::{Context, Result};
use glam::DVec2;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use stopgo_core::Scenario;
use stopgo_core::metrics::bootstrap::{self};
use stopgo_core::rollout::{self};
use stopgo_model::loss::LOSSES;

/// `0.1234 [0.1100, 0.1300]`: a mean with its 95 % interval.
pub(crate) fn with_interval(mean: f32, iv: Option<bootstrap::Interval>) -> String {
    match iv {
        Some(i) => format!("{mean:.4} [{:.4}, {:.4}]", i.lo, i.hi),
        None => format!("{mean:.4}"),
    }
}

/// The markdown table of one target.
pub(crate) fn markdown_rows(scores: &[MethodScores]) -> String {
    let mut md = String::from(
        "| method | realism | kinematic | interactive | map-based | minADE | realism (freeway variant) | scenarios |\n|---|---|---|---|---|---|---|---|\n",
    );
    for s in scores {
        let b = &s.challenge_2025.bucketed_metrics;
        let iv = &s.intervals;
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            s.method,
            with_interval(b.realism_meta_metric, iv.realism_meta_metric),
            with_interval(b.kinematic_metrics, iv.kinematic_metrics),
            with_interval(b.interactive_metrics, iv.interactive_metrics),
            with_interval(b.map_based_metrics, iv.map_based_metrics),
            with_interval(b.min_ade, iv.min_ade),
            with_interval(
                s.freeway.bucketed_metrics.realism_meta_metric,
                s.freeway_intervals.realism_meta_metric
            ),
            s.challenge_2025.num_scenarios
        ));
    }
    md
}

#[derive(Serialize)]
pub(crate) struct TargetTable<'a> {
    title: &'a str,
    scenarios: usize,
    methods: BTreeMap<&'a str, &'a MethodScores>,
}

/// Table 2 as markdown (`STEM.md`, one section per target), JSON (`STEM.json`, keyed by target,
/// then method) and a bar chart of the first target (`STEM.png`).
pub(crate) fn write_table(
    out: &Path,
    stem: &str,
    targets: &[(&Target, &[MethodScores])],
) -> Result<()> {
    let mut md = String::new();
    let mut json = BTreeMap::new();
    for (t, scores) in targets {
        md.push_str(&format!("### {}\n\n", t.title));
        md.push_str(&markdown_rows(scores));
        md.push('\n');
        json.insert(
            t.key,
            TargetTable {
                title: &t.title,
                scenarios: t.scenarios.len(),
                methods: scores.iter().map(|s| (s.method.as_str(), s)).collect(),
            },
        );
    }
    md.push_str(&format!(
        "Means over scenarios with percentile-bootstrap 95 % intervals ({} resamples).\n",
        bootstrap::DEFAULT_RESAMPLES
    ));
    std::fs::write(out.join(format!("{stem}.md")), &md)?;
    std::fs::write(
        out.join(format!("{stem}.json")),
        serde_json::to_string_pretty(&json)?,
    )?;
    match targets.first() {
        Some((t, scores)) => table_chart(&out.join(format!("{stem}.png")), &t.title, scores),
        None => Ok(()),
    }
}

pub(crate) fn table_chart(path: &Path, title: &str, scores: &[MethodScores]) -> Result<()> {
    use plotters::prelude::*;
    let text = plots::text_available();
    let root = BitMapBackend::new(path, (1100, 520)).into_drawing_area();
    let e = |e: &dyn std::fmt::Display| anyhow::anyhow!("plotting {}: {e}", path.display());
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let n = scores.len().max(1) as f64;
    let mut b = ChartBuilder::on(&root);
    b.margin(14);
    if text {
        let caption = format!(
            "WOSAC scores (2025 config): {}",
            title.split(':').next().unwrap_or(title)
        );
        b.caption(caption, ("sans-serif", 22))
            .x_label_area_size(60)
            .y_label_area_size(50);
    }
    let mut chart = b.build_cartesian_2d(0.0..n, 0.0..1.0).map_err(|x| e(&x))?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_x_mesh().x_labels(0);
    if !text {
        mesh.y_labels(0);
    }
    mesh.draw().map_err(|x| e(&x))?;
    let colors = [
        RGBColor(33, 102, 172),
        RGBColor(103, 169, 207),
        RGBColor(239, 138, 98),
        RGBColor(178, 24, 43),
    ];
    let names = ["realism", "kinematic", "interactive", "map-based"];
    for (k, (name, color)) in names.iter().zip(colors).enumerate() {
        let series = scores.iter().enumerate().map(|(i, s)| {
            let b = &s.challenge_2025.bucketed_metrics;
            let v = [
                b.realism_meta_metric,
                b.kinematic_metrics,
                b.interactive_metrics,
                b.map_based_metrics,
            ][k] as f64;
            let x0 = i as f64 + 0.1 + 0.2 * k as f64;
            Rectangle::new([(x0, 0.0), (x0 + 0.18, v.clamp(0.0, 1.0))], color.filled())
        });
        let drawn = chart.draw_series(series).map_err(|x| e(&x))?;
        if text {
            drawn.label(*name).legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
            });
        }
    }
    if text {
        for (i, s) in scores.iter().enumerate() {
            let mut short = s.method.replace("SMART ", "");
            for e in &LOSSES {
                short = short.replace(&format!("({})", e.label), &format!("({})", e.short));
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    short,
                    (i as f64 + 0.1, -0.04),
                    ("sans-serif", 14),
                )))
                .map_err(|x| e(&x))?;
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.9))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// `(t seconds, s metres along the travel axis, speed)` of every valid state.
pub(crate) fn timespace_points(
    tracks: &[(Vec<Option<DVec2>>, bool)],
    axis: DVec2,
) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    for (poses, _) in tracks {
        for k in 1..poses.len() {
            if let (Some(a), Some(b)) = (poses[k - 1], poses[k]) {
                out.push((k as f64 * 0.1, b.dot(axis), (b - a).length() / 0.1));
            }
        }
    }
    out
}

/// Time-space PNGs of one test scenario: the log and rollout 0 of each method (same axes).
pub(crate) fn timespace_pngs(
    out: &Path,
    s: &Scenario,
    methods: &[(String, String)],
    seed: u64,
) -> Result<Vec<(String, PathBuf)>> {
    let axis = stopgo_core::geometry::logged_travel_axis(s);
    let log: Vec<(Vec<Option<DVec2>>, bool)> = s
        .tracks
        .iter()
        .map(|t| {
            (
                t.states
                    .iter()
                    .map(|x| x.valid.then(|| x.center.truncate()))
                    .collect(),
                true,
            )
        })
        .collect();
    let log_pts = timespace_points(&log, axis);
    let lo = log_pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min) - 20.0;
    let hi = log_pts
        .iter()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max)
        + 20.0;
    let opts = plots::Scatter {
        point_size: 2,
        x_range: Some((0.0, 9.0)),
        y_range: Some((lo, hi)),
        ..Default::default()
    };
    let mut files = Vec::new();
    let mut draw = |name: &str, pts: &[(f64, f64, f64)]| -> Result<()> {
        let p = out.join(format!("timespace-{}.png", slug(name)));
        plots::speed_scatter(
            &p,
            (640, 420),
            &plots::Labels {
                title: &format!("{name}: scenario {}", s.id),
                x: "time (s)",
                y: "position along the road (m)",
            },
            pts,
            &opts,
        )?;
        files.push((name.to_string(), p));
        Ok(())
    };
    draw("logged", &log_pts)?;
    let agents = s.sim_agent_indices();
    for (label, spec) in methods {
        let policy = crate::rollout::policy_from_spec(spec)?;
        let future = rollout::rollout_once(
            policy.as_ref(),
            s,
            &agents,
            rollout::rollout_seed(seed, 0),
            80,
        )?;
        let sim: Vec<(Vec<Option<DVec2>>, bool)> = agents
            .iter()
            .zip(&future)
            .map(|(&a, fut)| {
                let hist = s.tracks[a].states[..=s.current_index]
                    .iter()
                    .map(|x| x.valid.then(|| x.center.truncate()));
                (
                    hist.chain(fut.iter().map(|p| Some(p.position.truncate())))
                        .collect(),
                    true,
                )
            })
            .collect();
        draw(&format!("simulated {label}"), &timespace_points(&sim, axis))?;
    }
    Ok(files)
}

/// What the report is written from.
pub(crate) struct ReportInputs<'a> {
    pub(crate) data_dir: &'a Path,
    pub(crate) test: &'a [Scenario],
    pub(crate) methods: &'a [(String, String)],
    pub(crate) synthetic: &'a [(&'a Target, &'a [MethodScores])],
    pub(crate) real: Option<(&'a Target, &'a [MethodScores])>,
    pub(crate) ngram: &'a crate::vocab::NgramSummary,
    /// The what-if braking benchmark, unless skipped or without a scene.
    pub(crate) whatif: Option<&'a stopgo_core::whatif::WhatifReport>,
    pub(crate) stages: &'a Stages,
}

pub(crate) fn write_report(a: &Args, plan: &Plan, inp: &ReportInputs) -> Result<()> {
    let (data_dir, test, methods, stages) = (inp.data_dir, inp.test, inp.methods, inp.stages);
    let scores = inp.synthetic.first().map_or(&[][..], |t| t.1);
    let mut r = String::from("# stopgo demo report\n\n");
    r.push_str(&format!(
        "Budget {} ({}), SMART config `{}`, {} rollouts × 80 steps, seed {}. Test scenarios are a \
         seeded uniform sample over the whole test split ({} at this budget{}).\n\n",
        a.budget,
        if a.full {
            "full paper settings"
        } else {
            "scaled"
        },
        plan.config,
        a.rollouts,
        a.seed,
        test.len(),
        if a.full { ": all of them" } else { "" }
    ));
    if let Some(p) = &a.pretrained {
        r.push_str(&format!(
            "SMART rows evaluate the shipped models in `{}` (`--pretrained`), not models \
             trained by this run; each model's folder holds its RUN.md (command, commit, data \
             seed), metrics.csv and val.csv.\n\n",
            p.display()
        ));
    }
    r.push_str(&match &a.ngsim {
        Some(p) => format!(
            "IDM fit: training split plus NGSIM platoons `{}` (`--ngsim`).\n\n",
            p.display()
        ),
        None => "IDM fit: training split only (no `--ngsim`).\n\n".into(),
    });
    r.push_str("## Table 2 (WOSAC 2025 config; last column: freeway variant)\n\n");
    r.push_str(
        "Reference rows: *log replay* is the metric's ceiling; *log via vocabulary* replays the \
         logged future tokenized with the run's motion vocabulary and decoded back (the \
         tokenizer's ceiling: what a model predicting every logged token would score); *token \
         trigram* draws each agent's next token from trigram counts of the training tokens \
         (back-off to bigram and unigram, top-k sampling), a floor for any learned model.\n\n",
    );
    if inp.synthetic.iter().any(|(t, _)| t.key == "observed") {
        r.push_str(
            "Two targets side by side: the clean truth, and the noisy observation of the same \
             test blocks (ψ applied as to the training data). **The observed target is the \
             paper's setting**: its test data are real, noisy I24-MSD observations, so history \
             and scored future are both observed, not true, motion.\n\n",
        );
    } else {
        r.push_str("(No `data/observed/` test split: only the clean target is scored.)\n\n");
    }
    r.push_str(&std::fs::read_to_string(a.out.join("table2.md"))?);
    r.push_str("\n![Table 2](table2.png)\n\n");
    for (t, rows) in inp.synthetic {
        r.push_str(&format!(
            "Headroom on the {} target: {}\n\n",
            t.key,
            headroom(rows)
        ));
    }
    r.push_str(&ordering_verdict(scores));
    if let Some(ce) = &inp.ngram.val_cross_entropy {
        r.push_str(&format!(
            "\nToken trigram: {} token runs of {} training scenarios, {} trigram contexts, top-{}; \
             held-out cross-entropy on {} validation tokens (nats/token): unigram {:.3}, bigram \
             {:.3}, trigram {:.3}.\n",
            inp.ngram.token_runs,
            inp.ngram.train_scenarios,
            inp.ngram.trigram_contexts,
            inp.ngram.top_k,
            ce.tokens,
            ce.unigram,
            ce.bigram,
            ce.trigram
        ));
    }
    if let Some((t, rows)) = inp.real {
        r.push_str(&format!(
            "\n## Table 2 on real I-24 data (separate; never merged with the synthetic table)\n\n\
             {} scenarios imported from `--real-test`. Every method was trained or fitted on the \
             built-in training data. Headroom: {}\n\n",
            t.scenarios.len(),
            headroom(rows)
        ));
        r.push_str(&std::fs::read_to_string(a.out.join("table2_real_i24.md"))?);
        r.push_str("\n![Table 2 on real I-24](table2_real_i24.png)\n");
    }
    r.push_str(&whatif_section(a, inp.whatif));
    r.push_str("\n## Dataset\n\n");
    match std::fs::read_to_string(data_dir.join("summary.json")) {
        Ok(s) => {
            let v: serde_json::Value = serde_json::from_str(&s).unwrap_or_default();
            for key in [
                "hours",
                "vehicles",
                "mean_speed_mps",
                "share_below_3mps",
                "wave_speed",
                "splits",
            ] {
                if let Some(x) = v.get(key) {
                    r.push_str(&format!("- {key}: `{x}`\n"));
                }
            }
            if data_dir.join("timespace.png").exists() {
                r.push_str("\n![time-space diagram of the synthetic run](data/timespace.png)\n");
            }
        }
        Err(_) => r.push_str("(no summary.json: user data)\n"),
    }
    if let Ok(md) = std::fs::read_to_string(a.out.join("driving_stats.md")) {
        r.push_str(
            "\n## Driving and track-noise statistics (`stopgo data compare`)\n\n\
             Finite differences of positions at 10 Hz over consecutive valid states; histograms \
             in `driving_stats/`.\n\n",
        );
        r.push_str(&md);
    }
    r.push_str("\n## Training curves\n\n");
    for &loss in &a.losses {
        let png = PathBuf::from("models")
            .join(format!("{}-{}", loss.name(), plan.config))
            .join("loss.png");
        if a.out.join(&png).exists() {
            r.push_str(&format!(
                "- {}: ![]({})\n",
                smart_label(loss),
                png.display()
            ));
        }
    }
    r.push_str("\n## Logged vs simulated (time-space, one test scenario)\n\n");
    let busiest = test
        .iter()
        .max_by_key(|s| s.sim_agent_indices().len())
        .context("no test scenario")?;
    for (name, p) in timespace_pngs(&a.out, busiest, methods, a.seed)? {
        let rel = p.strip_prefix(&a.out).unwrap_or(&p);
        r.push_str(&format!("- {name}: ![]({})\n", rel.display()));
    }
    r.push_str("\n## Stage wall times\n\n| stage | seconds |\n|---|---|\n");
    for (name, s) in &stages.0 {
        r.push_str(&format!("| {name} | {s:.1} |\n"));
    }
    std::fs::write(a.out.join("report.md"), r)?;
    Ok(())
}

/// The report's what-if braking section: what was run, links, the table and the plot.
pub(crate) fn whatif_section(
    a: &Args,
    whatif: Option<&stopgo_core::whatif::WhatifReport>,
) -> String {
    let mut r = String::from("\n## What-if braking (`stopgo whatif`)\n\n");
    let Some(w) = whatif else {
        r.push_str(&if a.whatif_scenarios == 0 {
            "Skipped (`--whatif-scenarios 0`).\n".to_string()
        } else {
            let cfg = whatif_config(a.whatif_scenarios, a.seed);
            format!(
                "Left out: no scenario of the clean test split has a leader ({}).\n",
                cfg.rule.describe(cfg.leader)
            )
        });
        return r;
    };
    r.push_str(&format!(
        "On the clean test split, {} while each method drives everyone else; F1 is the first \
         follower. Table: [whatif.md](whatif.md) (every number in [whatif.json](whatif.json)); \
         followers' speed against time, one panel per method: [whatif.png](whatif.png).\n\n",
        leader_words(w)
    ));
    r.push_str(&w.to_markdown());
    r.push_str("\n![What-if braking: followers' speed against time](whatif.png)\n");
    r
}

/// IDM's realism against log replay's, in words.
pub(crate) fn headroom(scores: &[MethodScores]) -> String {
    let realism = |m: &str| {
        scores
            .iter()
            .find(|s| s.method == m)
            .map(|s| s.challenge_2025.bucketed_metrics.realism_meta_metric)
    };
    match (realism("IDM"), realism(LOG_REPLAY)) {
        (Some(idm), Some(log)) if log > 0.0 => format!(
            "IDM {idm:.4} against log replay {log:.4}: {:.1} % of the ceiling (log replay − IDM = {:+.4}).",
            100.0 * idm / log,
            log - idm
        ),
        _ => "n/a (IDM or log replay missing).".into(),
    }
}

/// Whether the paper's ordering holds, in words with the numbers.
pub(crate) fn ordering_verdict(scores: &[MethodScores]) -> String {
    let realism = |m: &str| {
        scores
            .iter()
            .find(|s| s.method == m)
            .map(|s| s.challenge_2025.bucketed_metrics.realism_meta_metric)
    };
    let baseline = ["constant speed", "IDM"]
        .iter()
        .filter_map(|m| realism(m))
        .fold(f32::NEG_INFINITY, f32::max);
    let smart: Vec<&MethodScores> = scores
        .iter()
        .filter(|s| s.method.starts_with("SMART"))
        .collect();
    if smart.is_empty() {
        return "SMART was not trained in this run; only the baselines are compared.\n".into();
    }
    let mut out = String::new();
    let above = smart
        .iter()
        .filter(|s| s.challenge_2025.bucketed_metrics.realism_meta_metric > baseline)
        .count();
    out.push_str(&format!(
        "- SMART above both baselines on realism: {above} of {} variants (best baseline {baseline:.4}).\n",
        smart.len()
    ));
    if let Some(ce) = realism("SMART (CE)") {
        for s in &smart {
            if s.method != "SMART (CE)" {
                let v = s.challenge_2025.bucketed_metrics.realism_meta_metric;
                out.push_str(&format!(
                    "- {} vs plain CE: {v:.4} vs {ce:.4} ({}).\n",
                    s.method,
                    if v >= ce { "at or above" } else { "below" }
                ));
            }
        }
    }
    out
}

/// Where a target's scenarios come from, in words for the headline.
fn target_words(key: &str) -> &'static str {
    match key {
        "clean" => "clean test",
        "observed" => "observed test",
        "real_i24" => "real I-24",
        _ => "test",
    }
}

/// The run's short verdict: each SMART's WOSAC 2025 realism on every target, with its paired
/// difference (95 % bootstrap over the same scenarios) from IDM and from constant speed, then
/// the what-if braking rates of every method.
pub(crate) fn headline(
    targets: &[(&str, &[MethodScores])],
    whatif: Option<&stopgo_core::whatif::WhatifReport>,
    seed: u64,
) -> String {
    let mut out = String::from(
        "Headline (WOSAC 2025 realism; SMART − baseline paired over the same scenarios, 95 % bootstrap):\n",
    );
    let realism = |m: &MethodScores| m.challenge_2025.bucketed_metrics.realism_meta_metric;
    let smart_labels: Vec<&str> = targets
        .first()
        .map(|(_, rows)| {
            rows.iter()
                .filter(|m| m.method.starts_with("SMART"))
                .map(|m| m.method.as_str())
                .collect()
        })
        .unwrap_or_default();
    if smart_labels.is_empty() {
        out.push_str("  no SMART model in this run: only the baselines were scored\n");
    }
    for label in &smart_labels {
        out.push_str(&format!("  {label}\n"));
        for (key, rows) in targets {
            let find = |name: &str| rows.iter().find(|m| m.method == name);
            let Some(m) = find(label) else { continue };
            let mut line = format!(
                "    {:<14} {:.4} ({} scenarios)",
                format!("{}:", target_words(key)),
                realism(m),
                m.per_scenario.len()
            );
            for base in ["IDM", "constant speed"] {
                let Some(b) = find(base) else { continue };
                let d = realism(m) - realism(b);
                match paired(&m.per_scenario, &b.per_scenario, seed) {
                    Some(iv) => line.push_str(&format!(
                        " | − {base} {d:+.4} [{:+.4}, {:+.4}]",
                        iv.lo, iv.hi
                    )),
                    None => line.push_str(&format!(" | − {base} {d:+.4}")),
                }
            }
            out.push_str(&line);
            out.push('\n');
        }
    }
    if let Some(w) = whatif {
        out.push_str(&format!(
            "What-if braking ({}; {} scenarios × {} rollouts):\n",
            leader_words(w),
            w.scenes.len(),
            w.config.rollouts
        ));
        for m in &w.methods {
            out.push_str(&format!("  {}\n", first_follower_line(m)));
        }
    }
    out
}
