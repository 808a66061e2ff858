//! `stopgo demo`: the paper's experiment end to end, on the built-in data or on user data.
//!
//! Stages: data → IDM calibration → SMART with each loss → motion vocabulary and token trigram
//! → 32 × 80 rollouts of every method (with the reference rows log replay, the log through the
//! vocabulary and the trigram) on a seeded sample of the clean test split, on its noisy
//! observation (`data/observed/`, when present) and on real I-24 data (`--real-test`) → WOSAC
//! scores with bootstrap intervals → the what-if braking benchmark (`stopgo whatif`) of IDM,
//! constant speed and every SMART model on the clean test split → Table 2 (markdown, JSON, PNG),
//! the what-if table and plot, and a report → web assets (exported `nano` model, sample
//! scenarios, IDM parameters). Each stage calls the function its own subcommand runs, with
//! typed arguments.

mod braking;
mod data;
mod report;
mod stages;
mod web_assets;

pub(crate) use braking::*;
pub(crate) use data::*;
pub(crate) use report::*;
use stages::*;
pub(crate) use web_assets::*;

use crate::experiment::{
    Experiment, Plan, all_losses, data_is_current, prepare_data, record_data_key, smart_label,
    split_files, train, train_in_processes, trained_already,
};
use crate::scoring::{MethodScores, evaluate, read_limited, sample_scenarios, slug};
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use stopgo_core::Scenario;
use stopgo_model::loss::Loss;

/// Run the whole experiment into one output folder and print how to open the explorer.
///
/// The default budget fits about an hour on 2 cores; `--budget` scales data, training and
/// evaluation; `--full` uses the paper's settings (paper-size model, all test scenarios).
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Output folder (created). A rerun into the same folder keeps the data and the trained
    /// models when they were made with the same settings, and redoes the rest.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// User data instead of the built-in set: a directory or files of I24-MSD / WOMD scenario
    /// TFRecords (split by file name train*/val*/test*, else 80/10/10 in order) or I-24 MOTION
    /// JSON trajectory files.
    #[arg(long, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Scale of data size, training steps and evaluated scenarios (1.0 ≈ one hour on 2 cores).
    #[arg(long, default_value_t = 1.0)]
    pub budget: f64,
    /// The paper's settings: `paper` model (≈ 8 M parameters), full epochs, every test scenario.
    #[arg(long)]
    pub full: bool,
    /// Losses to train, comma separated.
    #[arg(long, default_value = all_losses(), value_delimiter = ',', value_parser = crate::experiment::LossParser)]
    pub losses: Vec<Loss>,
    /// SMART size for the table (default: nano, or paper with --full).
    #[arg(long)]
    pub config: Option<String>,
    /// Noise preset of the built-in train/val splits (test stays clean).
    #[arg(long, default_value = "i24-like")]
    pub noise: String,
    /// Rollouts per scenario.
    #[arg(long, default_value_t = 32)]
    pub rollouts: usize,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Where the browser assets go.
    #[arg(long, default_value = "web/assets")]
    pub web_assets: PathBuf,
    /// Evaluate shipped models instead of training: DIR/<loss>/ (default `models/`) holds each
    /// loss's exported SMART (`stopgo export` of a run: config.json, vocab.json, model.bpk,
    /// with the run's metrics.csv, val.csv and RUN.md naming its command, commit and data
    /// seed). Losses without a folder there are left out with a notice. DIR/reactive/, when
    /// there, adds the fine-tune that stops for a braking leader as one more row. The models were
    /// trained on the built-in data of `--budget 1 --seed 7`; other data or seeds are
    /// evaluated but warned about.
    #[arg(long, value_name = "DIR", num_args = 0..=1, default_missing_value = "models",
          conflicts_with = "baselines_only")]
    pub pretrained: Option<PathBuf>,
    /// Skip SMART: compare the baselines and reference rows only (minutes instead of an hour).
    #[arg(long)]
    pub baselines_only: bool,
    /// Also score every method on real data, as a separate table (`table2_real_i24.md/json`):
    /// I-24 MOTION JSON files (imported, every scenario a test scenario) or scenario TFRecords.
    /// Models, IDM and the trigram stay fitted on the training data.
    #[arg(long, num_args = 1..)]
    pub real_test: Vec<PathBuf>,
    /// Top-k sampling of the token trigram.
    #[arg(long, default_value_t = 5)]
    pub ngram_top_k: usize,
    /// NGSIM platoon CSV to fit IDM on as well as the training split (used only when given;
    /// the report says which data the fit used).
    #[arg(long)]
    pub ngsim: Option<PathBuf>,
    /// Losses trained at once, each in its own `stopgo train` process (its log in
    /// `<model dir>/train.log`). Burn's autodiff serialises the threads of one process, so
    /// separate processes are what put both cores to work; 1 trains the losses one after
    /// another inside this process.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub train_jobs: u32,
    /// Scenarios of the what-if braking benchmark (`stopgo whatif` with its defaults on the
    /// clean test split: IDM, constant speed and every SMART model; whatif.md/json/png); 0
    /// skips it.
    #[arg(long, default_value_t = stopgo_core::whatif::WhatifConfig::default().scenarios)]
    pub whatif_scenarios: usize,
    #[arg(long)]
    pub quiet: bool,
}

impl Args {
    /// The run these arguments describe.
    pub(crate) fn experiment(&self) -> Result<Experiment> {
        Ok(Experiment {
            out: self.out.clone(),
            data: self.data.clone(),
            noise: self.noise.clone(),
            seed: self.seed,
            rollouts: self.rollouts,
            quiet: self.quiet,
            plan: Plan::new(self.budget, self.full, self.config.as_deref())?,
        })
    }
}

#[derive(Debug, Default, Serialize)]
pub(crate) struct Stages(pub(crate) Vec<(String, f64)>);

impl Stages {
    fn time<T>(&mut self, name: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        eprintln!("== {name}");
        let t = Instant::now();
        let r = f().with_context(|| format!("stage `{name}`"))?;
        let s = t.elapsed().as_secs_f64();
        eprintln!("   {name}: {s:.1} s");
        self.0.push((name.to_string(), s));
        Ok(r)
    }
}

pub fn run(a: Args) -> Result<()> {
    let exp = a.experiment()?;
    let plan = exp.plan.clone();
    let _lock = crate::output_lock::lock_output(&a.out, "demo")?;
    let mut stages = Stages::default();
    let data_dir = exp.data_dir();

    // 1. data (kept from an earlier run into the same folder when made the same way), the test
    // sets and their driving statistics
    let same_data = data_is_current(&exp);
    if same_data {
        eprintln!(
            "== data: reusing {} (same source, hours, seed, noise)",
            data_dir.display()
        );
    } else {
        stages.time("data", || prepare_data(&exp, &data_dir))?;
        record_data_key(&exp)?;
    }
    let splits = split_files(&data_dir)?;
    let (targets, real) = test_targets(&a, &plan, &splits, &data_dir, &mut stages)?;
    let test = &targets[0].scenarios;
    stages.time("driving statistics", || {
        driving_statistics(&a, &splits, &targets, real.as_ref())
    })?;

    // 2. IDM calibration on the training split
    let idm_params = a.out.join("idm_params.json");
    stages.time("calibrate IDM", || {
        let fit = crate::calibrate::IdmFit {
            max_scenarios: Some(400),
            ..crate::calibrate::IdmFit::DEFAULT
        };
        crate::calibrate::fit_idm(splits.training(), a.ngsim.as_deref(), &idm_params, &fit)
    })?;

    // 3. SMART, one model per loss; the run's motion vocabulary (the models' own, else built
    // like theirs) and the trigram
    let (smart_methods, run_vocab) = smart_models(&a, &exp, same_data, &mut stages)?;
    let vocab_file = match run_vocab {
        Some(v) => v,
        None => stages.time("motion vocabulary", || {
            build_vocab(splits.training(), plan.train_scenarios, &a.out)
        })?,
    };
    let ngram_file = a.out.join("ngram.json");
    let ngram = stages.time("token trigram", || {
        crate::vocab::fit_ngram(&crate::vocab::NgramArgs {
            vocab: vocab_file.clone(),
            data: splits.training().to_vec(),
            val: splits.val.clone(),
            top_k: a.ngram_top_k,
            max_scenarios: plan.train_scenarios,
            out: ngram_file.clone(),
            json: false,
        })
    })?;
    std::fs::write(
        a.out.join("ngram_summary.json"),
        serde_json::to_string_pretty(&ngram)?,
    )?;
    let rows = MethodRows::new(&idm_params, &vocab_file, &ngram_file, smart_methods);

    // 4. rollouts + 5. scores, on every target
    let all_targets: Vec<&Target> = targets.iter().chain(real.as_ref()).collect();
    let scores = score_targets(&exp, &rows.table, &all_targets, &a.out, &mut stages)?;
    let synthetic: Vec<(&Target, &[MethodScores])> = targets
        .iter()
        .zip(&scores)
        .map(|(t, s)| (t, s.as_slice()))
        .collect();
    let real_table: Option<(&Target, &[MethodScores])> =
        real.as_ref().map(|t| (t, scores[targets.len()].as_slice()));

    // 5b. the what-if braking benchmark on the clean test split (seeded on its own streams; it
    // writes only whatif.md/json/png)
    let whatif = if a.whatif_scenarios == 0 {
        eprintln!("== what-if braking: skipped (--whatif-scenarios 0)");
        None
    } else {
        let cfg = whatif_config(a.whatif_scenarios, a.seed);
        stages.time("what-if braking", || {
            whatif_stage(&data_dir, &rows.whatif, &cfg, &a.out, a.quiet)
        })?
    };

    // 6. table, chart, report (the report lists the stage times so far)
    eprintln!("== table + report");
    let started = Instant::now();
    write_table(&a.out, "table2", &synthetic)?;
    if let Some(r) = real_table {
        write_table(&a.out, "table2_real_i24", &[r])?;
    }
    let report = ReportInputs {
        data_dir: &data_dir,
        test,
        methods: &rows.table,
        synthetic: &synthetic,
        real: real_table,
        ngram: &ngram,
        whatif: whatif.as_ref(),
        stages: &stages,
    };
    write_report(&a, &plan, &report)?;
    stages
        .0
        .push(("table + report".into(), started.elapsed().as_secs_f64()));

    // 7. browser assets
    web_assets_stage(&a, &exp, test, &idm_params, &mut stages)?;

    std::fs::write(
        a.out.join("stages.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "plan": plan, "stages": stages }))?,
    )?;
    let keyed: Vec<(&str, &[MethodScores])> = all_targets
        .iter()
        .zip(&scores)
        .map(|(t, s)| (t.key, s.as_slice()))
        .collect();
    let verdict = headline(&keyed, whatif.as_ref(), a.seed);
    std::fs::write(a.out.join("headline.md"), &verdict)?;
    print_summary(&a, &scores[0], whatif.as_ref(), &stages);
    println!("\n{verdict}");
    Ok(())
}

/// The shipped model of each loss in `losses` found in `dir` (`DIR/<loss>/config.json`),
/// with a notice for each one missing; an error when none is there.
pub(crate) fn pretrained_models(dir: &Path, losses: &[Loss]) -> Result<Vec<(Loss, PathBuf)>> {
    let mut found = Vec::new();
    for &loss in losses {
        let d = dir.join(loss.name());
        let cfg = d.join(stopgo_model::bundle::CONFIG_FILE);
        match std::fs::read(&cfg) {
            Ok(bytes) => {
                let meta = stopgo_model::bundle::parse_meta(&bytes, &cfg)?;
                if Loss::parse(&meta.loss) != Some(loss) {
                    bail!(
                        "{} holds a model trained with loss {:?}, not {}",
                        d.display(),
                        meta.loss,
                        loss.name()
                    );
                }
                eprintln!(
                    "== SMART ({}): shipped model {} ({}, {} optimizer steps, {})",
                    loss.name(),
                    d.display(),
                    meta.model.name,
                    meta.steps,
                    meta.precision
                );
                found.push((loss, d));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                eprintln!(
                    "notice: no shipped {} model ({} is missing): its row is left out",
                    loss.name(),
                    cfg.display()
                );
            }
            Err(e) => return Err(e).with_context(|| format!("reading {}", cfg.display())),
        }
    }
    if found.is_empty() {
        bail!(
            "--pretrained: {} holds no model of the losses asked for ({}); ship one with \
             `stopgo export --checkpoint RUN/checkpoint --out {}/<loss> --half`",
            dir.display(),
            losses
                .iter()
                .map(|l| l.name())
                .collect::<Vec<_>>()
                .join(", "),
            dir.display()
        );
    }
    Ok(found)
}

/// Folder (under `--pretrained DIR`) and Table 2 label of the shipped fine-tune that reacts
/// to a braking leader (closed loop with braked leaders and an IDM teacher; its `RUN.md`).
pub(crate) const REACTIVE: (&str, &str) = ("reactive", "SMART (reactive fine-tune)");

/// The shipped reactive fine-tune in `dir` ([`REACTIVE`]), if there is one: its row follows
/// the losses' rows. A folder whose config cannot be read is an error, not a missing row.
pub(crate) fn pretrained_reactive(dir: &Path) -> Result<Option<PathBuf>> {
    let d = dir.join(REACTIVE.0);
    let cfg = d.join(stopgo_model::bundle::CONFIG_FILE);
    match std::fs::read(&cfg) {
        Ok(bytes) => {
            let meta = stopgo_model::bundle::parse_meta(&bytes, &cfg)?;
            eprintln!(
                "== {}: shipped model {} ({}, loss {}, {} optimizer steps, {})",
                REACTIVE.1,
                d.display(),
                meta.model.name,
                meta.loss,
                meta.steps,
                meta.precision
            );
            Ok(Some(d))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!(
                "notice: no shipped reactive fine-tune ({} is missing): its row is left out",
                cfg.display()
            );
            Ok(None)
        }
        Err(e) => Err(e).with_context(|| format!("reading {}", cfg.display())),
    }
}

/// Labels of the reference rows.
/// Scenarios every method is scored on, with where they come from.
pub(crate) struct Target {
    /// JSON key and submission folder: `clean`, `observed`, `real_i24`.
    pub key: &'static str,
    pub title: String,
    pub scenarios: Vec<Scenario>,
}

pub(crate) const LOG_REPLAY: &str = "log replay";
pub(crate) const LOG_VIA_VOCAB: &str = "log via vocabulary";
pub(crate) const TRIGRAM: &str = "token trigram";

pub(crate) fn print_summary(
    a: &Args,
    scores: &[MethodScores],
    whatif: Option<&stopgo_core::whatif::WhatifReport>,
    stages: &Stages,
) {
    println!("\nTable 2 (WOSAC 2025 config):\n");
    if let Ok(md) = std::fs::read_to_string(a.out.join("table2.md")) {
        println!("{md}");
    }
    if let Ok(md) = std::fs::read_to_string(a.out.join("table2_real_i24.md")) {
        println!("Table 2 on real I-24 data (separate):\n\n{md}");
    }
    print!("{}", ordering_verdict(scores));
    if let Some(w) = whatif {
        println!(
            "\nWhat-if braking ({}; {} scenarios × {} rollouts; whatif.md):",
            leader_words(w),
            w.scenes.len(),
            w.config.rollouts
        );
        for m in &w.methods {
            println!("  {}", first_follower_line(m));
        }
    }
    println!("\nstage wall times:");
    for (name, s) in &stages.0 {
        println!("  {name:<40} {s:>8.1} s");
    }
    println!(
        "\nartefacts in {}: table2.md/json/png, {}report.md, headline.md, submissions/, models/, data/",
        a.out.display(),
        if whatif.is_some() {
            "whatif.md/json/png, "
        } else {
            ""
        }
    );
    println!(
        "open the explorer: scripts/build-web.sh && python3 -m http.server 8000 -d web/dist  →  http://127.0.0.1:8000/\n(or, with trunk installed by scripts/tools.sh --trunk: cd web && trunk serve)"
    );
}

#[cfg(test)]
mod tests;
