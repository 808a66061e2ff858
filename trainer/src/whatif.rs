//! `stopgo whatif --policy SPEC [--policy SPEC ...] --data DIR|FILE`: the what-if braking
//! benchmark ([`stopgo_core::whatif`]) as a table, a JSON report and a speed plot.

use crate::plots;
use crate::progress;
use crate::rollout::policy_from_spec;
use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use stopgo_core::data::SplitFiles;
use stopgo_core::io;
use stopgo_core::policy::Policy;
use stopgo_core::whatif::{
    self, CurveKind, LeaderMode, Selection, WhatifConfig, WhatifReport,
    evaluate_policy_with_progress,
};
use stopgo_core::{Error, Scenario};

/// Hard-brake a leader in front of a platoon (or replay its logged slow-down) while a policy
/// drives everyone else, and report how the platoon copes: first-follower collisions and
/// stops, response delay, gaps, peak decelerations, speed drops, the upstream wave and the
/// realism of the traffic outside the platoon, with 95 % bootstrap intervals over scenarios.
///
/// The leader of each scenario is chosen at its current step by a seeded rule: a simulated
/// vehicle at >= 10 m/s whose nearest follower in lane (< 1.8 m across the travel axis) is
/// 8-45 m behind (bumper gap), preferring leaders with >= 2 followers; up to 3 followers.
/// IDM and constant speed are always included as reference rows.
#[derive(clap::Args)]
pub struct Args {
    /// Policy, as `stopgo rollout --policy`: `cv`, `idm`, `idm:PARAMS.json`, `smart:MODEL_DIR`
    /// (`smart:DIR@top_k=...`), `ngram:FILE`, ... Repeat for several. `idm` and `cv` are added
    /// when not given.
    #[arg(long = "policy", value_name = "SPEC")]
    policies: Vec<String>,
    /// Calibrated IDM parameters (`stopgo calibrate idm`) for the IDM reference row
    /// (same as `--policy idm:FILE`).
    #[arg(long, value_name = "FILE")]
    idm: Option<PathBuf>,
    /// A dataset directory (its `test*` shards are used) or one scenario TFRecord file.
    #[arg(long, value_name = "DIR|FILE")]
    data: PathBuf,
    /// Scenarios sampled (seeded) among those with a leader.
    #[arg(long, default_value_t = 24)]
    scenarios: usize,
    /// Rollouts per scenario and policy (each also run without the brake).
    #[arg(long, default_value_t = 16)]
    rollouts: usize,
    /// Simulated seconds (2-60; with `--leader log` capped to the log's future).
    #[arg(long, default_value_t = 8.0, value_name = "SECONDS")]
    horizon: f64,
    /// Brake deceleration, m/s² (0-20).
    #[arg(long, default_value_t = 6.0, value_name = "M_PER_S2")]
    decel: f64,
    /// `brake`: the leader brakes 1 s after the current step until it stops; `log`: it drives
    /// its logged future, in scenes where its logged speed drops by >= 4 m/s.
    #[arg(long, value_enum, default_value = "brake")]
    leader: Leader,
    /// Seeds the scenario sample, the leader draw and the rollouts.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Run this scenario only.
    #[arg(long, value_name = "ID")]
    scenario_id: Option<String>,
    /// Force this object as the leader (with `--scenario-id`).
    #[arg(long, value_name = "ID")]
    leader_id: Option<i32>,
    /// Print the JSON report instead of the table.
    #[arg(long)]
    json: bool,
    /// Also write whatif.md, whatif.json and whatif.png (followers' speeds) into this folder.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Skip the WOSAC realism of the agents outside the platoon (faster).
    #[arg(long)]
    no_realism: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Leader {
    Brake,
    Log,
}

/// The policies to run, by spec: the user's, then IDM and constant speed where missing.
pub fn method_specs(given: &[String], idm: Option<&Path>) -> Vec<String> {
    let mut specs = given.to_vec();
    let head = |s: &str| s.split(':').next().unwrap_or("").to_string();
    if !specs.iter().any(|s| head(s) == "idm") {
        specs.push(match idm {
            Some(p) => format!("idm:{}", p.display()),
            None => "idm".into(),
        });
    }
    if !specs
        .iter()
        .any(|s| matches!(head(s).as_str(), "cv" | "constant_speed" | "constant-speed"))
    {
        specs.push("cv".into());
    }
    specs
}

/// Scenario files of `--data`: a file as given; a directory's `test*` shards, or where it has
/// no split-named shards at all, every shard.
pub fn scenario_files(data: &Path) -> Result<Vec<PathBuf>> {
    if !data.exists() {
        bail!("--data {}: no such file or directory", data.display());
    }
    if !data.is_dir() {
        return Ok(vec![data.to_path_buf()]);
    }
    let split = SplitFiles::in_dir(data).with_context(|| format!("--data {}", data.display()))?;
    if !split.test.is_empty() {
        return Ok(split.test);
    }
    if split.train.is_empty() && split.val.is_empty() {
        return Ok(split.unnamed);
    }
    bail!(
        "--data {}: no test* shards (found {} train, {} val); name one file to use it",
        data.display(),
        split.train.len(),
        split.val.len()
    )
}

/// Every scenario of `files`, read lazily in order.
pub fn read_all(files: &[PathBuf]) -> impl Iterator<Item = Result<Scenario, Error>> + '_ {
    files.iter().flat_map(|f| {
        let it: Box<dyn Iterator<Item = Result<Scenario, Error>>> = match io::open_scenarios(f) {
            Ok((reader, _)) => Box::new(reader),
            Err(e) => Box::new(std::iter::once(Err(e))),
        };
        it
    })
}

fn config(args: &Args) -> Result<WhatifConfig> {
    if !(args.horizon.is_finite() && args.horizon > 0.0) {
        bail!(
            "--horizon {} must be a number of seconds in 2-60",
            args.horizon
        );
    }
    let cfg = WhatifConfig {
        scenarios: args.scenarios,
        rollouts: args.rollouts,
        horizon_steps: (args.horizon * 10.0).round() as usize,
        decel: args.decel,
        leader: match args.leader {
            Leader::Brake => LeaderMode::Brake,
            Leader::Log => LeaderMode::Log,
        },
        seed: args.seed,
        scenario_id: args.scenario_id.clone(),
        leader_id: args.leader_id,
        realism: !args.no_realism,
        ..Default::default()
    };
    cfg.validate()?;
    Ok(cfg)
}

/// Runs every policy on the selection with one progress bar; methods are labelled by policy
/// name, or by spec where two policies share a name.
pub fn evaluate(
    policies: &[(String, Box<dyn Policy>)],
    selection: &Selection,
    cfg: &WhatifConfig,
    quiet: bool,
) -> Result<WhatifReport> {
    let names: Vec<String> = policies.iter().map(|(_, p)| p.name()).collect();
    let bar = progress::items((policies.len() * selection.scenes.len()) as u64, "what-if");
    if quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut methods = Vec::with_capacity(policies.len());
    for (i, (spec, policy)) in policies.iter().enumerate() {
        bar.set_message(names[i].clone());
        let mut m =
            evaluate_policy_with_progress(policy.as_ref(), &selection.scenes, cfg, &|| bar.inc(1))
                .with_context(|| format!("what-if with policy {spec}"))?;
        if names.iter().filter(|n| **n == names[i]).count() > 1 {
            m.method = spec.clone();
        }
        methods.push(m);
    }
    bar.finish_and_clear();
    Ok(WhatifReport::new(cfg, selection, methods))
}

pub fn run(args: Args) -> Result<()> {
    let text = execute(&args)?;
    print_stdout(&text)
}

/// Everything `run` does but print: the report as markdown (or JSON with `--json`), after
/// writing `--out`.
fn execute(args: &Args) -> Result<String> {
    let cfg = config(args)?;
    let specs = method_specs(&args.policies, args.idm.as_deref());
    let policies = specs
        .iter()
        .map(|s| {
            Ok((
                s.clone(),
                policy_from_spec(s).with_context(|| format!("--policy {s}"))?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let files = scenario_files(&args.data)?;
    let selection = whatif::select_scenes(read_all(&files), &cfg)?;
    if !args.quiet {
        eprintln!(
            "what-if: {} scenes ({} of {} scenarios read have a leader), {} policies",
            selection.scenes.len(),
            selection.eligible,
            selection.scanned,
            policies.len()
        );
    }
    let report = evaluate(&policies, &selection, &cfg, args.quiet)?;
    if let Some(dir) = &args.out {
        for f in write_outputs(&report, dir)? {
            if !args.quiet {
                eprintln!("wrote {}", f.display());
            }
        }
    }
    Ok(if args.json {
        serde_json::to_string_pretty(&report)? + "\n"
    } else {
        report.to_markdown()
    })
}

/// Writes `text` to stdout; a closed pipe (`| head`) ends the output quietly.
fn print_stdout(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

/// Writes `whatif.md`, `whatif.json` and `whatif.png` ([`plot_speeds`]) into `dir`.
pub fn write_outputs(report: &WhatifReport, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let md = dir.join("whatif.md");
    let json = dir.join("whatif.json");
    let png = dir.join("whatif.png");
    std::fs::write(&md, report.to_markdown()).with_context(|| md.display().to_string())?;
    std::fs::write(&json, serde_json::to_string_pretty(report)? + "\n")
        .with_context(|| json.display().to_string())?;
    plot_speeds(report, &png)?;
    Ok(vec![md, json, png])
}

fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("plotting failed: {e}")
}

/// Followers' (and the leader's) mean speed against time since the event, one panel per
/// method: with the brake in full colour, without it in a pale line of the same colour, the
/// log (log mode) in black. PNG.
pub fn plot_speeds(report: &WhatifReport, path: &Path) -> Result<()> {
    let n = report.methods.len().max(1);
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let (w, h) = (480 * cols as u32, 360 * rows as u32);
    let text = plots::text_available();
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let palette = [
        RGBColor(214, 39, 40),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
    ];
    let all = report
        .methods
        .iter()
        .flat_map(|m| &m.speed_profile)
        .flat_map(|c| &c.points);
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 1.0f64);
    for p in all {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1) = (0.0, 1.0);
    }
    for (m, area) in report.methods.iter().zip(root.split_evenly((rows, cols))) {
        let mut b = ChartBuilder::on(&area);
        b.margin(10);
        if text {
            b.caption(&m.method, ("sans-serif", 20))
                .x_label_area_size(36)
                .y_label_area_size(48);
        }
        let mut chart = b
            .build_cartesian_2d(x0..x1, 0.0..y1 * 1.05)
            .map_err(plot_err)?;
        let mut mesh = chart.configure_mesh();
        mesh.light_line_style(RGBColor(235, 235, 235));
        if text {
            mesh.x_desc("seconds since the brake")
                .y_desc("speed, m/s")
                .label_style(("sans-serif", 13));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(plot_err)?;
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (0.0, y1 * 1.05)],
                BLACK.mix(0.3).stroke_width(1),
            ))
            .map_err(plot_err)?;
        for c in &m.speed_profile {
            let base = palette[c.member % palette.len()];
            let style = match c.kind {
                CurveKind::Brake => base.stroke_width(2),
                CurveKind::NoBrake => base.mix(0.35).stroke_width(2),
                CurveKind::Log => BLACK.mix(0.4 + 0.15 * c.member as f64).stroke_width(1),
            };
            let s = chart
                .draw_series(LineSeries::new(
                    c.points.iter().map(|p| (p[0], p[1])),
                    style,
                ))
                .map_err(plot_err)?;
            // one legend entry stands for the pale no-brake lines
            if text && (c.kind != CurveKind::NoBrake || c.member == 1) {
                s.label(c.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
            }
        }
        if text {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_rows_are_added_once() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert_eq!(method_specs(&[], None), s(&["idm", "cv"]));
        assert_eq!(
            method_specs(&s(&["smart:m"]), Some(Path::new("idm.json"))),
            s(&["smart:m", "idm:idm.json", "cv"])
        );
        assert_eq!(
            method_specs(&s(&["idm:x.json", "constant_speed"]), None),
            s(&["idm:x.json", "constant_speed"])
        );
    }

    #[test]
    fn the_command_parses_with_the_documented_defaults() {
        let crate::Command::Whatif(a) = crate::parse_words(&["whatif", "--data", "d"]) else {
            panic!("not whatif");
        };
        let c = config(&a).unwrap();
        assert_eq!(
            (c.scenarios, c.rollouts, c.horizon_steps, c.decel, c.seed),
            (24, 16, 80, 6.0, 7)
        );
        assert_eq!(c.leader, LeaderMode::Brake);
        let bad = |words: &[&str]| {
            let crate::Command::Whatif(a) = crate::parse_words(words) else {
                panic!("not whatif");
            };
            format!("{:#}", config(&a).unwrap_err())
        };
        let e = bad(&["whatif", "--data", "d", "--decel", "25"]);
        assert!(e.contains("decel 25") && e.contains("(0, 20]"), "{e}");
        let e = bad(&["whatif", "--data", "d", "--decel", "NaN"]);
        assert!(e.contains("decel NaN"), "{e}");
        let e = bad(&["whatif", "--data", "d", "--horizon", "61"]);
        assert!(e.contains("2-60 s"), "{e}");
        let e = bad(&["whatif", "--data", "d", "--leader-id", "4"]);
        assert!(e.contains("--scenario-id"), "{e}");
    }

    #[test]
    fn missing_data_and_unknown_policies_are_clear_errors() {
        let e = format!(
            "{:#}",
            scenario_files(Path::new("/no/such/dir")).unwrap_err()
        );
        assert!(e.contains("/no/such/dir: no such file or directory"), "{e}");
        let e = format!("{:#}", policy_from_spec("sumo").err().unwrap());
        assert!(e.contains("unknown policy"), "{e}");
    }
    #[test]
    fn a_run_on_a_dataset_folder_reads_its_test_shards_and_writes_the_report() {
        use stopgo_core::tokenizer::synthetic::freeway_scenario;
        let dir = std::env::temp_dir().join(format!("stopgo-whatif-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let scenes = |seed: u64, n: usize| -> Vec<Scenario> {
            (0..n)
                .map(|i| {
                    let mut s = freeway_scenario(seed + i as u64, 40, (18.0, 30.0));
                    s.id = format!("s{seed}-{i}");
                    s
                })
                .collect()
        };
        let test = scenes(100, 5);
        io::write_scenarios(&dir.join("test.tfrecord-00000-of-00001"), &test).unwrap();
        io::write_scenarios(&dir.join("train.tfrecord-00000-of-00001"), &scenes(200, 3)).unwrap();
        let files = scenario_files(&dir).unwrap();
        assert_eq!(files, vec![dir.join("test.tfrecord-00000-of-00001")]);

        let out = dir.join("out");
        let words = [
            "whatif",
            "--data",
            dir.to_str().unwrap(),
            "--scenarios",
            "3",
        ];
        let crate::Command::Whatif(mut a) = crate::parse_words(&words) else {
            panic!("not whatif");
        };
        (a.rollouts, a.quiet, a.out) = (2, true, Some(out.clone()));
        let md = execute(&a).unwrap();
        assert!(
            md.starts_with("What-if braking: leader brakes at 6 m/s²"),
            "{md}"
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("whatif.json")).unwrap())
                .unwrap();
        // the five test scenes were read, none of the training ones
        assert_eq!(json["scanned"].as_u64(), Some(5));
        assert_eq!(json["scenes"].as_array().unwrap().len(), 3);
        for s in json["scenes"].as_array().unwrap() {
            let id = s["scenario_id"].as_str().unwrap();
            assert!(id.starts_with("s100-"), "{id}");
        }
        let methods: Vec<&str> = json["methods"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["method"].as_str().unwrap())
            .collect();
        assert_eq!(methods, vec!["idm", "constant_speed"]);
        for m in json["methods"].as_array().unwrap() {
            let c = m["first_follower_collision_rate"].as_f64().unwrap();
            let st = m["first_follower_stop_share"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&c) && (0.0..=1.0).contains(&st));
            assert_eq!(m["rollouts"].as_u64(), Some(6));
            // the synthetic map has no road edges: realism is not scored, and says why
            assert!(m["realism_non_platoon"].is_null());
            assert_eq!(m["realism_unscored"].as_u64(), Some(3));
        }
        // constant speed stops nobody; IDM stops follower 1 behind a leader braking to a stop
        assert_eq!(
            json["methods"][1]["first_follower_stop_share"].as_f64(),
            Some(0.0)
        );
        assert_eq!(
            json["methods"][0]["first_follower_stop_share"].as_f64(),
            Some(1.0)
        );
        assert_eq!(std::fs::read_to_string(out.join("whatif.md")).unwrap(), md);
        assert!(md.contains("| idm | 3 | 6 |"), "{md}");
        let png = std::fs::read(out.join("whatif.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
