//! `stopgo demo`: the paper's experiment end to end, on the built-in data or on user data.
//!
//! Stages: data → IDM calibration → SMART with each loss → motion vocabulary and token trigram
//! → 32 × 80 rollouts of every method (with the reference rows log replay, the log through the
//! vocabulary and the trigram) on a seeded sample of the clean test split, on its noisy
//! observation (`data/observed/`, when present) and on real I-24 data (`--real-test`) → WOSAC
//! scores with bootstrap intervals → Table 2 (markdown, JSON, PNG) and a report → web assets
//! (exported `nano` model, sample scenarios, IDM parameters). Each stage runs the same code as
//! its own subcommand, in process.

use crate::{plots, progress, run_words};
use anyhow::{Context, Result, bail};
use glam::DVec2;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use stopgo_core::Scenario;
use stopgo_core::data::Split;
use stopgo_core::io;
use stopgo_core::metrics::bootstrap::{self, BucketIntervals};
use stopgo_core::metrics::{self, DatasetMetrics, MetricsConfig, ScenarioMetrics};
use stopgo_core::rollout::{self, RolloutConfig, SubmissionWriter};
use stopgo_core::submission::SubmissionMeta;
use stopgo_core::tokenizer::{MotionVocab, VocabConfig};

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
    #[arg(long, default_value = "ce,ls,focal,sce", value_delimiter = ',')]
    pub losses: Vec<String>,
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
    #[arg(long)]
    pub quiet: bool,
}

/// Sizes derived from the budget.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Plan {
    pub(crate) synth_hours: f64,
    pub(crate) train_steps: Option<u64>,
    pub(crate) train_scenarios: Option<usize>,
    pub(crate) epochs: usize,
    pub(crate) eval_scenarios: Option<usize>,
    pub(crate) config: String,
}

impl Plan {
    pub(crate) fn new(a: &Args) -> Result<Self> {
        if !(a.budget.is_finite() && a.budget > 0.0) {
            bail!("--budget must be a positive number, got {}", a.budget);
        }
        let b = a.budget;
        Ok(if a.full {
            Plan {
                synth_hours: 10.0 * b,
                train_steps: None,
                train_scenarios: None,
                epochs: 32,
                eval_scenarios: None,
                config: a.config.clone().unwrap_or_else(|| "paper".into()),
            }
        } else {
            Plan {
                // at least half an hour: three cycles of ten 60 s blocks, so three test blocks
                synth_hours: b.clamp(0.5, 100.0),
                // flex trains nano at ≈ 1.3 scenes/s on 2 cores: 100 steps × 8 ≈ 10 min per loss
                train_steps: Some(((100.0 * b).round() as u64).max(4)),
                train_scenarios: Some(((3000.0 * b).round() as usize).max(8)),
                epochs: 32,
                // a seeded sample over the whole test split (48 at budget 1)
                eval_scenarios: Some(((48.0 * b).round() as usize).max(2)),
                config: a.config.clone().unwrap_or_else(|| "nano".into()),
            }
        })
    }
}

#[derive(Debug, Default, Serialize)]
struct Stages(Vec<(String, f64)>);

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

fn path_str(p: &Path) -> String {
    p.display().to_string()
}

pub fn run(a: Args) -> Result<()> {
    let plan = Plan::new(&a)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut stages = Stages::default();
    let data_dir = a.out.join("data");

    // 1. data (kept from an earlier run into the same folder when made the same way)
    let data_key = serde_json::json!({
        "data": a.data, "hours": plan.synth_hours, "seed": a.seed, "noise": a.noise,
    });
    let key_file = data_dir.join("demo_data.json");
    let same_data = std::fs::read_to_string(&key_file)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|k| k == data_key);
    if same_data {
        eprintln!(
            "== data: reusing {} (same source, hours, seed, noise)",
            data_dir.display()
        );
    } else {
        stages.time("data", || prepare_data(&a, &plan, &data_dir))?;
        std::fs::write(&key_file, data_key.to_string())?;
    }
    let splits = split_files(&data_dir)?;
    let test = sample_scenarios(&splits.test, plan.eval_scenarios, a.seed)?;
    if test.is_empty() {
        bail!("the test split of {} has no scenarios", data_dir.display());
    }
    let mut targets = vec![Target {
        key: "clean",
        title: format!(
            "clean test split (truth): {} of {} scenarios",
            test.len(),
            count_scenarios(&splits.test)?
        ),
        scenarios: test.clone(),
    }];
    let observed_files = observed_test_files(&data_dir)?;
    if !observed_files.is_empty() {
        let sample = sample_scenarios(&observed_files, plan.eval_scenarios, a.seed)?;
        let (observed, dropped) = evaluable_in_observation(sample);
        if observed.is_empty() {
            bail!("no observed test scenario has an evaluated object observed at its current step");
        }
        targets.push(Target {
            key: "observed",
            title: format!(
                "observed test split (ψ {} applied to the test blocks; the paper's setting): {} of {} scenarios{}",
                a.noise,
                observed.len(),
                count_scenarios(&observed_files)?,
                if dropped > 0 {
                    format!(
                        "; {dropped} evaluated objects unobserved at the current step left out"
                    )
                } else {
                    String::new()
                }
            ),
            scenarios: observed,
        });
    }
    let real = if a.real_test.is_empty() {
        None
    } else {
        let files = stages.time("real test data", || prepare_real_test(&a, &a.out))?;
        // Real data is scarce: every scenario is scored, whatever the budget.
        let scenarios = read_limited(&files, None)?;
        if scenarios.is_empty() {
            bail!("--real-test holds no scenarios");
        }
        Some(Target {
            key: "real_i24",
            title: format!(
                "real I-24 data (--real-test, imported): {} of {} scenarios",
                scenarios.len(),
                count_scenarios(&files)?
            ),
            scenarios,
        })
    };

    // Driving and noise statistics: real data (if given) beside the truth and its observation.
    stages.time("driving statistics", || {
        let lane = 3.66;
        let mut cols = Vec::new();
        if let Some(r) = &real {
            cols.push(crate::data_compare::column("real I-24", &r.scenarios, lane));
        }
        let train = read_limited(&splits.train, Some(400))?;
        cols.push(crate::data_compare::column(
            "train (as trained on)",
            &train,
            lane,
        ));
        for t in &targets {
            cols.push(crate::data_compare::column(
                &format!("test, {}", t.key),
                &t.scenarios,
                lane,
            ));
        }
        let dir = a.out.join("driving_stats");
        std::fs::create_dir_all(&dir)?;
        crate::data_compare::histograms(&cols, &dir)?;
        std::fs::write(
            a.out.join("driving_stats.md"),
            crate::data_compare::markdown(&cols),
        )?;
        Ok(())
    })?;

    // 2. IDM calibration on the training split
    let idm_params = a.out.join("idm_params.json");
    stages.time("calibrate IDM", || {
        let mut words = vec!["calibrate".to_string(), "idm".into()];
        words.extend(splits.train.iter().map(|p| path_str(p)));
        words.extend([
            "--out".into(),
            path_str(&idm_params),
            "--max-scenarios".into(),
            "400".into(),
        ]);
        if let Some(ngsim) = &a.ngsim {
            words.extend(["--ngsim".into(), path_str(ngsim)]);
        }
        run_words(&words)
    })?;

    // 3. SMART, one model per loss
    let mut smart_methods: Vec<(String, String)> = vec![];
    let mut run_vocab: Option<PathBuf> = None;
    if !a.baselines_only {
        for loss in &a.losses {
            let dir = a.out.join("models").join(format!("{loss}-{}", plan.config));
            if same_data && trained_already(&dir, loss, &plan) {
                eprintln!("== train SMART ({loss}): reusing {}", dir.display());
            } else {
                stages.time(&format!("train SMART ({loss})"), || {
                    train(&a, &plan, &data_dir, loss, &plan.config, &dir)
                })?;
            }
            smart_methods.push((
                smart_label(loss),
                format!("smart:{}", dir.join("model").display()),
            ));
            run_vocab.get_or_insert(dir.join("model").join("vocab.json"));
        }
    }

    // 3b. the run's motion vocabulary (the models' own, else built like theirs) and the trigram
    let vocab_file = match run_vocab {
        Some(v) => v,
        None => stages.time("motion vocabulary", || {
            build_vocab(&splits.train, plan.train_scenarios, &a.out)
        })?,
    };
    let ngram_file = a.out.join("ngram.json");
    let ngram = stages.time("token trigram", || {
        crate::vocab::fit_ngram(&crate::vocab::NgramArgs {
            vocab: vocab_file.clone(),
            data: splits.train.clone(),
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
    let mut methods: Vec<(String, String)> = vec![
        (LOG_REPLAY.into(), "log".into()),
        (
            LOG_VIA_VOCAB.into(),
            format!("log-via-vocab:{}", vocab_file.display()),
        ),
        ("constant speed".into(), "cv".into()),
        ("IDM".into(), format!("idm:{}", idm_params.display())),
        (TRIGRAM.into(), format!("ngram:{}", ngram_file.display())),
    ];
    methods.extend(smart_methods);

    // 4. rollouts + 5. scores, on every target
    let mut scores: Vec<Vec<MethodScores>> = Vec::new();
    let all_targets: Vec<&Target> = targets.iter().chain(real.as_ref()).collect();
    for t in &all_targets {
        let sub_dir = if t.key == "clean" {
            a.out.join("submissions")
        } else {
            a.out.join("submissions").join(t.key)
        };
        std::fs::create_dir_all(&sub_dir)?;
        let mut rows = Vec::new();
        for (label, spec) in &methods {
            let s = stages.time(&format!("rollouts + WOSAC ({label}, {})", t.key), || {
                evaluate(
                    label,
                    spec,
                    &t.scenarios,
                    a.rollouts,
                    a.seed,
                    &sub_dir,
                    a.quiet,
                )
            })?;
            rows.push(s);
        }
        scores.push(rows);
    }
    let synthetic: Vec<(&Target, &[MethodScores])> = targets
        .iter()
        .zip(&scores)
        .map(|(t, s)| (t, s.as_slice()))
        .collect();
    let real_table: Option<(&Target, &[MethodScores])> =
        real.as_ref().map(|t| (t, scores[targets.len()].as_slice()));

    // 6. table, chart, report (the report lists the stage times so far)
    eprintln!("== table + report");
    let started = Instant::now();
    write_table(&a.out, "table2", &synthetic)?;
    if let Some(r) = real_table {
        write_table(&a.out, "table2_real_i24", &[r])?;
    }
    let report = ReportInputs {
        data_dir: &data_dir,
        test: &test,
        methods: &methods,
        synthetic: &synthetic,
        real: real_table,
        ngram: &ngram,
        stages: &stages,
    };
    write_report(&a, &plan, &report)?;
    stages
        .0
        .push(("table + report".into(), started.elapsed().as_secs_f64()));

    // 7. browser assets
    if !a.baselines_only {
        stages.time("export nano + web assets", || {
            export_web(&a, &plan, &data_dir, &test, &idm_params)
        })?;
    } else {
        stages.time("web assets", || write_web_samples(&a, &test, &idm_params))?;
    }

    std::fs::write(
        a.out.join("stages.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "plan": plan, "stages": stages }))?,
    )?;
    print_summary(&a, &scores[0], &stages);
    Ok(())
}

/// Labels of the reference rows.
pub(crate) const LOG_REPLAY: &str = "log replay";
pub(crate) const LOG_VIA_VOCAB: &str = "log via vocabulary";
pub(crate) const TRIGRAM: &str = "token trigram";

/// `DATA/observed/test*`: the noisy observation of the test split, when the data has one.
fn observed_test_files(data_dir: &Path) -> Result<Vec<PathBuf>> {
    let dir = data_dir.join("observed");
    if !dir.is_dir() {
        return Ok(vec![]);
    }
    Ok(io::scenario_files(&[dir])?
        .into_iter()
        .filter(|f| Split::of_path(f) == Some(Split::Test))
        .collect())
}

/// Observed scenarios as a scorer sees them: evaluated objects (SDC, tracks to predict) that
/// the observation lost at the current step cannot be simulated, so they are left out, and a
/// scenario with none left is skipped. Returns the scenarios and the objects left out.
fn evaluable_in_observation(scenarios: Vec<Scenario>) -> (Vec<Scenario>, usize) {
    let mut dropped = 0;
    let kept = scenarios
        .into_iter()
        .filter_map(|mut s| {
            let now = s.current_index;
            let seen = |s: &Scenario, i: usize| {
                s.tracks
                    .get(i)
                    .is_some_and(|t| t.valid_state(now).is_some())
            };
            if let Some(i) = s.sdc_track_index
                && !seen(&s, i)
            {
                s.sdc_track_index = None;
                dropped += 1;
            }
            let before = s.tracks_to_predict.len();
            let keep: Vec<_> = s
                .tracks_to_predict
                .iter()
                .filter(|r| seen(&s, r.track_index))
                .cloned()
                .collect();
            s.tracks_to_predict = keep;
            dropped += before - s.tracks_to_predict.len();
            (!s.evaluated_object_ids().is_empty()).then_some(s)
        })
        .collect();
    (kept, dropped)
}

/// The motion vocabulary `stopgo train` would build from the same training scenarios.
fn build_vocab(train: &[PathBuf], limit: Option<usize>, out: &Path) -> Result<PathBuf> {
    let scenarios = read_limited(train, limit)?;
    let vocab = MotionVocab::build(&scenarios, &VocabConfig::default())
        .context("building the motion vocabulary")?;
    let file = out.join("vocab.json");
    vocab.save(&file)?;
    Ok(file)
}

/// Scenario files of `--real-test`: I-24 MOTION JSON imported into `OUT/real_i24/` (all its
/// shards, whatever split they were given), TFRecord files or folders as they are.
fn prepare_real_test(a: &Args, out: &Path) -> Result<Vec<PathBuf>> {
    let (json, other): (Vec<&PathBuf>, Vec<&PathBuf>) = a.real_test.iter().partition(|p| {
        let n = p.to_string_lossy();
        n.ends_with(".json") || n.ends_with(".json.gz")
    });
    let mut files = if other.is_empty() {
        vec![]
    } else {
        io::scenario_files(&other.into_iter().cloned().collect::<Vec<_>>())?
    };
    if !json.is_empty() {
        let dir = out.join("real_i24");
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("clearing {}", dir.display()))?;
        }
        let mut words = vec!["data".to_string(), "import-i24".into()];
        words.extend(json.iter().map(|p| path_str(p)));
        words.extend(["--out".into(), path_str(&dir)]);
        run_words(&words)?;
        files.extend(io::scenario_files(&[dir])?);
    }
    Ok(files)
}

/// Scenarios in `files`.
fn count_scenarios(files: &[PathBuf]) -> Result<usize> {
    let mut n = 0;
    for f in files {
        for s in io::open_scenarios(f)?.0 {
            s.with_context(|| format!("reading {}", f.display()))?;
            n += 1;
        }
    }
    Ok(n)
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

pub(crate) fn smart_label(loss: &str) -> String {
    match loss {
        "ce" => "SMART (CE)".into(),
        "ls" => "SMART (CE + label smoothing)".into(),
        "focal" => "SMART (focal)".into(),
        "sce" => "SMART (SCE)".into(),
        other => format!("SMART ({other})"),
    }
}

/// Files of each split.
#[derive(Debug, Default)]
pub struct SplitFiles {
    pub train: Vec<PathBuf>,
    pub val: Vec<PathBuf>,
    pub test: Vec<PathBuf>,
}

/// Shards of `dir` by name prefix `train*`, `val*`, `test*`.
pub fn split_files(dir: &Path) -> Result<SplitFiles> {
    let mut s = SplitFiles::default();
    for f in io::scenario_files(&[dir.to_path_buf()])? {
        match Split::of_path(&f) {
            Some(Split::Train) => s.train.push(f),
            Some(Split::Val) => s.val.push(f),
            Some(Split::Test) => s.test.push(f),
            None => {}
        }
    }
    if s.train.is_empty() || s.test.is_empty() {
        bail!(
            "{} needs train* and test* shards (found {} train, {} val, {} test)",
            dir.display(),
            s.train.len(),
            s.val.len(),
            s.test.len()
        );
    }
    Ok(s)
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

pub(crate) fn prepare_data(a: &Args, plan: &Plan, dir: &Path) -> Result<()> {
    if a.data.is_empty() {
        return run_words(&[
            "data".to_string(),
            "synth".into(),
            "--out".into(),
            path_str(dir),
            "--hours".into(),
            format!("{}", plan.synth_hours),
            "--seed".into(),
            a.seed.to_string(),
            "--noise".into(),
            a.noise.clone(),
            "--quiet".into(),
        ]);
    }
    let mut json = Vec::new();
    let mut tfrecords = Vec::new();
    for p in &a.data {
        let entries: Vec<PathBuf> = if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            v.sort();
            v
        } else {
            vec![p.clone()]
        };
        for e in entries {
            let name = e
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or("")
                .to_string();
            if name.ends_with(".json") || name.ends_with(".json.gz") {
                json.push(e);
            } else if name.contains(".tfrecord") {
                tfrecords.push(e);
            }
        }
    }
    if !json.is_empty() {
        // I-24 MOTION JSON: import into scenario shards next to `dir`, then split those like
        // user TFRecords (one recording gives one shard, so 80/10/10 in time order).
        let staging = dir.with_extension("imported");
        let mut words = vec!["data".to_string(), "import-i24".into()];
        words.extend(json.iter().map(|p| path_str(p)));
        words.extend(["--out".into(), path_str(&staging), "--overwrite".into()]);
        run_words(&words)?;
        tfrecords.extend(io::scenario_files(std::slice::from_ref(&staging))?);
    }
    if tfrecords.is_empty() {
        bail!("--data names no I-24 JSON or scenario TFRecord files");
    }
    std::fs::create_dir_all(dir)?;
    let named = |split: Split| tfrecords.iter().any(|f| Split::of_path(f) == Some(split));
    if named(Split::Train) && named(Split::Test) {
        for f in &tfrecords {
            let target = dir.join(f.file_name().context("file name")?);
            std::fs::copy(f, &target).with_context(|| format!("copying {}", f.display()))?;
        }
        return Ok(());
    }
    // No split names: 80 / 10 / 10 in file order.
    let mut all = Vec::new();
    for f in &tfrecords {
        all.extend(io::read_scenarios(f)?);
    }
    if all.len() < 3 {
        bail!(
            "--data holds {} scenarios; at least 3 are needed for train/val/test",
            all.len()
        );
    }
    let n = all.len();
    let (a_end, b_end) = ((n * 8 / 10).max(1), (n * 9 / 10).max(2));
    io::write_scenarios(&dir.join("train.tfrecord"), &all[..a_end])?;
    io::write_scenarios(&dir.join("val.tfrecord"), &all[a_end..b_end])?;
    io::write_scenarios(&dir.join("test.tfrecord"), &all[b_end..])?;
    Ok(())
}

/// Whether `dir` holds a finished model of this loss, config and step budget.
fn trained_already(dir: &Path, loss: &str, plan: &Plan) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("model").join("config.json")) else {
        return false;
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    v["loss"] == loss
        && v["model"]["name"] == plan.config.as_str()
        && plan
            .train_steps
            .is_some_and(|s| v["steps"].as_u64() == Some(s))
}

pub(crate) fn train(
    a: &Args,
    plan: &Plan,
    data: &Path,
    loss: &str,
    config: &str,
    out: &Path,
) -> Result<()> {
    let mut words = vec![
        "train".to_string(),
        "--data".into(),
        path_str(data),
        "--loss".into(),
        loss.into(),
        "--config".into(),
        config.into(),
        "--out".into(),
        path_str(out),
        "--epochs".into(),
        plan.epochs.to_string(),
        "--seed".into(),
        a.seed.to_string(),
        // retrained only when the folder's model is stale
        "--overwrite".into(),
    ];
    if let Some(s) = plan.train_steps {
        words.extend(["--max-steps".into(), s.to_string()]);
    }
    if let Some(n) = plan.train_scenarios {
        words.extend(["--max-scenarios".into(), n.to_string()]);
    }
    if a.quiet {
        words.push("--quiet".into());
    }
    run_words(&words)
}

pub(crate) fn evaluate(
    label: &str,
    spec: &str,
    test: &[Scenario],
    rollouts: usize,
    seed: u64,
    sub_dir: &Path,
    quiet: bool,
) -> Result<MethodScores> {
    let policy = crate::rollout::policy_from_spec(spec)?;
    let file = sub_dir.join(format!("{}.binproto", slug(label)));
    let mut writer = SubmissionWriter::create(&file, &SubmissionMeta::for_method(label, 0))?;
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
        let r = rollout::run(policy.as_ref(), s, &cfg)?.to_scenario_rollouts();
        writer.push(&r)?;
        let features = metrics::scenario_features(s, &r, true)?;
        standard.push(metrics::score_features(&s.id, &features, &std_cfg));
        freeway.push(metrics::score_features(&s.id, &features, &fw_cfg));
        bar.inc(1);
    }
    bar.finish_and_clear();
    writer.finish()?;
    let resamples = bootstrap::DEFAULT_RESAMPLES;
    Ok(MethodScores {
        method: label.to_string(),
        challenge_2025: metrics::aggregate(&standard, &std_cfg),
        freeway: metrics::aggregate(&freeway, &fw_cfg),
        intervals: bootstrap::bucket_intervals(&standard, &std_cfg, resamples, seed),
        freeway_intervals: bootstrap::bucket_intervals(&freeway, &fw_cfg, resamples, seed),
    })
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

/// `0.1234 [0.1100, 0.1300]`: a mean with its 95 % interval.
fn with_interval(mean: f32, iv: Option<bootstrap::Interval>) -> String {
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
struct TargetTable<'a> {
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

fn table_chart(path: &Path, title: &str, scores: &[MethodScores]) -> Result<()> {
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
            let short = s
                .method
                .replace("SMART ", "")
                .replace("CE + label smoothing", "LS");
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
fn timespace_points(tracks: &[(Vec<Option<DVec2>>, bool)], axis: DVec2) -> Vec<(f64, f64, f64)> {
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

fn travel_axis(s: &Scenario) -> DVec2 {
    stopgo_core::geometry::travel_axis(s.tracks.iter().filter_map(|t| {
        let mut valid = t
            .states
            .iter()
            .filter(|x| x.valid)
            .map(|x| x.center.truncate());
        let first = valid.next()?;
        Some((first, valid.next_back().unwrap_or(first)))
    }))
}

/// Time-space PNGs of one test scenario: the log and rollout 0 of each method (same axes).
fn timespace_pngs(
    out: &Path,
    s: &Scenario,
    methods: &[(String, String)],
    seed: u64,
) -> Result<Vec<(String, PathBuf)>> {
    let axis = travel_axis(s);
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
struct ReportInputs<'a> {
    data_dir: &'a Path,
    test: &'a [Scenario],
    methods: &'a [(String, String)],
    synthetic: &'a [(&'a Target, &'a [MethodScores])],
    real: Option<(&'a Target, &'a [MethodScores])>,
    ngram: &'a crate::vocab::NgramSummary,
    stages: &'a Stages,
}

fn write_report(a: &Args, plan: &Plan, inp: &ReportInputs) -> Result<()> {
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
    for loss in &a.losses {
        let png = PathBuf::from("models")
            .join(format!("{loss}-{}", plan.config))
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

/// IDM's realism against log replay's, in words.
fn headroom(scores: &[MethodScores]) -> String {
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
fn ordering_verdict(scores: &[MethodScores]) -> String {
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

fn write_web_samples(a: &Args, test: &[Scenario], idm_params: &Path) -> Result<()> {
    std::fs::create_dir_all(&a.web_assets)?;
    let n = test.len().min(16);
    io::write_scenarios(&a.web_assets.join("sample.tfrecord"), &test[..n])?;
    std::fs::copy(idm_params, a.web_assets.join("idm_params.json"))?;
    Ok(())
}

fn export_web(
    a: &Args,
    plan: &Plan,
    data: &Path,
    test: &[Scenario],
    idm_params: &Path,
) -> Result<()> {
    write_web_samples(a, test, idm_params)?;
    // The browser model is always `nano`, trained with label smoothing.
    let nano = a.out.join("models").join("ls-nano");
    if plan.config != "nano" || !a.losses.iter().any(|l| l == "ls") {
        train(a, plan, data, "ls", "nano", &nano)?;
    }
    run_words(&[
        "export".to_string(),
        "--checkpoint".into(),
        path_str(&nano.join("model")),
        "--out".into(),
        path_str(&a.web_assets.join("smart")),
        "--half".into(),
    ])
}

fn print_summary(a: &Args, scores: &[MethodScores], stages: &Stages) {
    println!("\nTable 2 (WOSAC 2025 config):\n");
    if let Ok(md) = std::fs::read_to_string(a.out.join("table2.md")) {
        println!("{md}");
    }
    if let Ok(md) = std::fs::read_to_string(a.out.join("table2_real_i24.md")) {
        println!("Table 2 on real I-24 data (separate):\n\n{md}");
    }
    print!("{}", ordering_verdict(scores));
    println!("\nstage wall times:");
    for (name, s) in &stages.0 {
        println!("  {name:<40} {s:>8.1} s");
    }
    println!(
        "\nartefacts in {}: table2.md/json/png, report.md, submissions/, models/, data/",
        a.out.display()
    );
    println!(
        "open the explorer: scripts/build-web.sh && python3 -m http.server 8000 -d web/dist  →  http://127.0.0.1:8000/\n(or, with trunk installed by scripts/tools.sh --trunk: cd web && trunk serve)"
    );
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

    #[test]
    fn unobserved_evaluated_objects_are_left_out() {
        use stopgo_core::scenario::{Difficulty, RequiredPrediction};
        let mut s = stopgo_core::tokenizer::synthetic::freeway_scenario(1, 3, (20.0, 25.0));
        s.sdc_track_index = Some(0);
        s.tracks_to_predict = [1, 2]
            .map(|i| RequiredPrediction {
                track_index: i,
                difficulty: Difficulty::None,
            })
            .to_vec();
        s.tracks[1].states[s.current_index].valid = false;
        let mut lost = s.clone();
        for t in &mut lost.tracks {
            t.states[lost.current_index].valid = false;
        }
        let (kept, dropped) = evaluable_in_observation(vec![s, lost]);
        assert_eq!((kept.len(), dropped), (1, 4));
        assert_eq!(kept[0].sdc_track_index, Some(0));
        let left: Vec<usize> = kept[0]
            .tracks_to_predict
            .iter()
            .map(|r| r.track_index)
            .collect();
        assert_eq!(left, [2]);
    }

    #[test]
    fn budget_scales_the_plan() {
        let mut a = Args {
            out: "x".into(),
            data: vec![],
            budget: 1.0,
            full: false,
            losses: vec!["ce".into()],
            config: None,
            noise: "i24-like".into(),
            rollouts: 32,
            seed: 1,
            web_assets: "w".into(),
            baselines_only: false,
            real_test: vec![],
            ngram_top_k: 5,
            ngsim: None,
            quiet: true,
        };
        let p1 = Plan::new(&a).unwrap();
        a.budget = 0.1;
        let p2 = Plan::new(&a).unwrap();
        assert!(p2.train_steps < p1.train_steps && p2.synth_hours < p1.synth_hours);
        assert_eq!(p1.eval_scenarios, Some(48));
        a.budget = f64::NAN;
        assert!(Plan::new(&a).is_err());
        a.budget = 1.0;
        a.full = true;
        assert_eq!(Plan::new(&a).unwrap().config, "paper");
    }
}
