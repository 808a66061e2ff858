//! `stopgo sweep`: the noise-robustness sweep. For each ψ intensity (clean, i24-like, heavy)
//! the built-in dataset is generated with the same seed (so the traffic and the clean test split
//! are identical and only the train/val observations differ), SMART is trained with each loss,
//! and every model is scored on the clean test split. Writes `sweep.json`, `sweep.md` and
//! `sweep.png` (realism against noise level, one line per loss).

use crate::experiment::{self, Experiment, Plan, all_losses, smart_label, trained_already};
use crate::plots;
use crate::scoring::{self, MethodScores};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use stopgo_model::loss::Loss;

/// Train each loss on clean / i24-like / heavy observations and score on the clean test split.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Noise presets, in increasing intensity.
    #[arg(long, default_value = "clean,i24-like,heavy", value_delimiter = ',')]
    pub noise: Vec<String>,
    #[arg(long, default_value = all_losses(), value_delimiter = ',', value_parser = crate::experiment::LossParser)]
    pub losses: Vec<Loss>,
    /// Same meaning as for `stopgo demo`.
    #[arg(long, default_value_t = 1.0)]
    pub budget: f64,
    #[arg(long)]
    pub config: Option<String>,
    #[arg(long, default_value_t = 32)]
    pub rollouts: usize,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Losses trained at once, each in its own `stopgo train` process (as for `stopgo
    /// demo`); 1 trains them one after another inside this process.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub train_jobs: u32,
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Serialize)]
struct Cell {
    noise: String,
    loss: String,
    scores: MethodScores,
}

pub fn run(a: Args) -> Result<()> {
    let _lock = crate::output_lock::lock_output(&a.out, "sweep")?;
    let mut cells = Vec::new();
    let mut md = String::new();
    for noise in &a.noise {
        let exp = Experiment {
            out: a.out.join(noise),
            data: vec![],
            noise: noise.clone(),
            seed: a.seed,
            rollouts: a.rollouts,
            quiet: a.quiet,
            plan: Plan::new(a.budget, false, a.config.as_deref())?,
        };
        let data = exp.data_dir();
        // a folder made by `stopgo demo` (or an earlier sweep) with the same settings keeps
        // its data and its finished models
        let same_data = experiment::data_is_current(&exp);
        if same_data {
            eprintln!("== noise {noise}: reusing the data in {}", data.display());
        } else {
            eprintln!("== noise {noise}: data");
            experiment::prepare_data(&exp, &data)?;
            experiment::record_data_key(&exp)?;
        }
        let splits = experiment::split_files(&data)?;
        let test = scoring::sample_scenarios(&splits.test, exp.plan.eval_scenarios, a.seed)?;
        let config = exp.plan.config.clone();
        let mut to_train = Vec::new();
        for &loss in &a.losses {
            let dir = exp.model_dir(loss, &config);
            if same_data && trained_already(&dir, loss, &exp.plan) {
                eprintln!(
                    "== noise {noise}: reusing {} ({})",
                    dir.display(),
                    loss.name()
                );
            } else {
                to_train.push((loss, dir));
            }
        }
        for group in to_train.chunks(a.train_jobs as usize) {
            let names: Vec<&str> = group.iter().map(|(l, _)| l.name()).collect();
            eprintln!("== noise {noise}: train {}", names.join(", "));
            if let [(loss, dir)] = group
                && a.train_jobs == 1
            {
                experiment::train(&exp, *loss, &config, dir)?;
            } else {
                experiment::train_in_processes(&exp, &config, group)?;
            }
        }
        for &loss in &a.losses {
            let dir = exp.model_dir(loss, &config);
            let spec = format!("smart:{}", dir.join("model").display());
            let subs = exp.out.join("submissions");
            std::fs::create_dir_all(&subs)?;
            let scores = scoring::evaluate(&exp, &smart_label(loss), &spec, &test, &subs)
                .with_context(|| format!("scoring {} trained on {noise}", loss.name()))?;
            cells.push(Cell {
                noise: noise.clone(),
                loss: loss.name().to_string(),
                scores,
            });
        }
        md = write_outputs(&a, &cells)?;
    }
    println!("realism on the clean test split by training noise:\n\n{md}");
    Ok(())
}

/// Writes `sweep.json`, `sweep.md` and `sweep.png` with the cells scored so far (after each
/// noise level, so a sweep stopped later keeps them); returns the table.
fn write_outputs(a: &Args, cells: &[Cell]) -> Result<String> {
    std::fs::write(
        a.out.join("sweep.json"),
        serde_json::to_string_pretty(cells)?,
    )?;
    let mut md = format!(
        "| loss | {} |\n|---|{}\n",
        a.noise.join(" | "),
        "---|".repeat(a.noise.len())
    );
    for &loss in &a.losses {
        md.push_str(&format!("| {} |", smart_label(loss)));
        for noise in &a.noise {
            let cell = cells
                .iter()
                .find(|c| c.noise == *noise && c.loss == loss.name());
            md.push_str(&format!(
                " {} |",
                cell.map_or("-".into(), realism_with_interval)
            ));
        }
        md.push('\n');
    }
    std::fs::write(a.out.join("sweep.md"), &md)?;
    plot(&a.out.join("sweep.png"), a, cells)?;
    Ok(md)
}

/// A cell's realism with its 95 % bootstrap interval over the test scenarios.
fn realism_with_interval(c: &Cell) -> String {
    let r = c.scores.challenge_2025.bucketed_metrics.realism_meta_metric;
    match &c.scores.intervals.realism_meta_metric {
        Some(i) => format!("{r:.4} [{:.3}, {:.3}]", i.lo, i.hi),
        None => format!("{r:.4}"),
    }
}

fn realism(cells: &[Cell], noise: &str, loss: &str) -> Option<f32> {
    cells
        .iter()
        .find(|c| c.noise == noise && c.loss == loss)
        .map(|c| c.scores.challenge_2025.bucketed_metrics.realism_meta_metric)
}

fn plot(path: &Path, a: &Args, cells: &[Cell]) -> Result<()> {
    use plotters::prelude::*;
    let text = plots::text_available();
    let e = |x: &dyn std::fmt::Display| anyhow::anyhow!("plotting {}: {x}", path.display());
    let root = BitMapBackend::new(path, (800, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let values: Vec<f32> = cells
        .iter()
        .map(|c| c.scores.challenge_2025.bucketed_metrics.realism_meta_metric)
        .collect();
    let lo = values.iter().copied().fold(1.0f32, f32::min) as f64 - 0.02;
    let hi = values.iter().copied().fold(0.0f32, f32::max) as f64 + 0.02;
    let n = a.noise.len().max(2) as f64 - 1.0;
    let mut b = ChartBuilder::on(&root);
    b.margin(14);
    if text {
        b.caption(
            "realism vs training noise (clean test split)",
            ("sans-serif", 20),
        )
        .x_label_area_size(40)
        .y_label_area_size(56);
    }
    let mut chart = b
        .build_cartesian_2d(-0.1..n + 0.1, lo..hi)
        .map_err(|x| e(&x))?;
    let noise_names = a.noise.clone();
    let label = |x: &f64| {
        noise_names
            .get(x.round() as usize)
            .filter(|_| (x - x.round()).abs() < 1e-6)
            .cloned()
            .unwrap_or_default()
    };
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_labels(noise_names.len())
            .x_label_formatter(&label)
            .y_desc("realism (meta-metric)");
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|x| e(&x))?;
    let colors = [
        RGBColor(33, 102, 172),
        RGBColor(27, 158, 119),
        RGBColor(217, 95, 2),
        RGBColor(178, 24, 43),
    ];
    for (k, &loss) in a.losses.iter().enumerate() {
        let color = colors[k % colors.len()];
        let pts: Vec<(f64, f64)> = a
            .noise
            .iter()
            .enumerate()
            .filter_map(|(i, nz)| realism(cells, nz, loss.name()).map(|r| (i as f64, r as f64)))
            .collect();
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(|x| e(&x))?;
        let s = chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(|x| e(&x))?;
        if text {
            s.label(smart_label(loss)).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
            });
        }
    }
    if text {
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.9))
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
