//! `stopgo vocab build|report|ngram`: the k-disks motion vocabulary, its reconstruction error,
//! and a token n-gram over it.

use crate::progress;
use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use stopgo_core::Scenario;
use stopgo_core::io;
use stopgo_core::policy::TokenNgram;
use stopgo_core::policy::ngram::CrossEntropy;
use stopgo_core::tokenizer::{
    MapTokenConfig, MotionVocab, VocabConfig, reconstruction_error, synthetic, tokenize_agents,
    tokenize_map, vehicle_agents,
};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: VocabCommand,
}

#[derive(clap::Subcommand)]
enum VocabCommand {
    /// Build a vocabulary by k-disks over the 0.5 s vehicle motions of the data, save it as JSON
    /// and print its reconstruction error (tokenize → detokenize) with timings.
    Build(BuildArgs),
    /// Print the reconstruction error of a saved vocabulary on some data.
    Report(ReportArgs),
    /// Fit a token trigram (back-off to bigram and unigram, top-k sampling) on the vehicle
    /// tokens of the training data, for `stopgo rollout --policy ngram:FILE`; prints the
    /// held-out cross-entropy of the unigram, bigram and trigram.
    Ngram(NgramArgs),
}

#[derive(clap::Args)]
pub(crate) struct NgramArgs {
    /// Vocabulary JSON (`stopgo vocab build`, or a model's vocab.json).
    #[arg(long)]
    pub vocab: PathBuf,
    /// Training scenario TFRecord files or directories.
    #[arg(required = true)]
    pub data: Vec<PathBuf>,
    /// Held-out scenario files for the cross-entropy (default: none).
    #[arg(long, num_args = 1..)]
    pub val: Vec<PathBuf>,
    /// Sample from the k most frequent next tokens.
    #[arg(long, default_value_t = 5)]
    pub top_k: usize,
    /// Read at most this many training (and held-out) scenarios.
    #[arg(long)]
    pub max_scenarios: Option<usize>,
    /// Output JSON (counts and the vocabulary).
    #[arg(long, short)]
    pub out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What `vocab ngram` fitted.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct NgramSummary {
    pub train_scenarios: usize,
    pub token_runs: usize,
    pub bigram_contexts: usize,
    pub trigram_contexts: usize,
    pub top_k: usize,
    pub val_scenarios: usize,
    /// Nats per held-out token; absent without `--val`.
    pub val_cross_entropy: Option<CrossEntropy>,
}

/// Fits, saves and summarises a token n-gram (`stopgo vocab ngram`; the demo calls it too).
pub(crate) fn fit_ngram(a: &NgramArgs) -> Result<NgramSummary> {
    let vocab = MotionVocab::load(&a.vocab)?;
    let capped = |files: &[PathBuf]| -> Result<Vec<Scenario>> {
        let cap = a.max_scenarios.unwrap_or(usize::MAX);
        let mut out = Vec::new();
        for f in io::scenario_files(files)? {
            read_file(&f, cap, &mut out).with_context(|| format!("reading {}", f.display()))?;
            if out.len() >= cap {
                break;
            }
        }
        Ok(out)
    };
    let train = capped(&a.data)?;
    if train.is_empty() {
        bail!("the training data holds no scenarios");
    }
    let model = TokenNgram::fit(&train, vocab, a.top_k).context("fitting the token n-gram")?;
    // An empty held-out split leaves the cross-entropy out.
    let val = if a.val.is_empty() {
        vec![]
    } else {
        capped(&a.val)?
    };
    let (bigram_contexts, trigram_contexts) = model.contexts();
    let summary = NgramSummary {
        train_scenarios: train.len(),
        token_runs: model.sequences(),
        bigram_contexts,
        trigram_contexts,
        top_k: a.top_k,
        val_scenarios: val.len(),
        val_cross_entropy: (!val.is_empty()).then(|| model.cross_entropy_on(&val)),
    };
    model.save(&a.out)?;
    Ok(summary)
}

fn ngram(a: NgramArgs) -> Result<()> {
    let s = fit_ngram(&a)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&s)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "token trigram from {} scenarios: {} token runs, {} bigram and {} trigram contexts, top-{} sampling → {}",
        s.train_scenarios,
        s.token_runs,
        s.bigram_contexts,
        s.trigram_contexts,
        s.top_k,
        a.out.display()
    )?;
    if let Some(ce) = s.val_cross_entropy {
        writeln!(
            out,
            "held-out cross-entropy over {} tokens of {} scenarios (nats/token): unigram {:.4}, bigram {:.4}, trigram {:.4}",
            ce.tokens, s.val_scenarios, ce.unigram, ce.bigram, ce.trigram
        )?;
    }
    Ok(())
}

/// Where scenarios come from.
#[derive(clap::Args)]
struct DataArgs {
    /// Scenario TFRecord files (plain or .gz) or directories of them.
    data: Vec<PathBuf>,
    /// Use N synthetic freeway scenarios (25–36 m/s, lane changes, braking) instead of files.
    #[arg(long, value_name = "N")]
    synthetic: Option<usize>,
    /// Read at most this many scenarios.
    #[arg(long, value_name = "N")]
    max_scenarios: Option<usize>,
}

#[derive(clap::Args)]
struct BuildArgs {
    #[command(flatten)]
    data: DataArgs,
    /// Output JSON file (the model saves it beside its checkpoint).
    #[arg(long, short)]
    out: PathBuf,
    /// Number of tokens.
    #[arg(long, default_value_t = 512)]
    size: usize,
    /// Smallest k-disks tolerance, metres of mean corner distance; it grows until --coverage.
    #[arg(long, default_value_t = 0.05)]
    radius: f32,
    /// Fraction of the sampled motions the tokens must cover.
    #[arg(long, default_value_t = 0.999)]
    coverage: f32,
    /// Most 0.5 s motions sampled for clustering.
    #[arg(long, default_value_t = 100_000)]
    max_samples: usize,
    #[arg(long, default_value_t = 2)]
    seed: u64,
    /// Held-out scenario files for the report (default: the build data).
    #[arg(long, num_args = 1..)]
    eval: Vec<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct ReportArgs {
    /// Vocabulary JSON written by `stopgo vocab build`.
    #[arg(long)]
    vocab: PathBuf,
    #[command(flatten)]
    data: DataArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        VocabCommand::Build(a) => build(a),
        VocabCommand::Report(a) => report(a),
        VocabCommand::Ngram(a) => ngram(a),
    }
}

fn build(a: BuildArgs) -> Result<()> {
    let scenarios = load(&a.data, 0)?;
    let cfg = VocabConfig {
        size: a.size,
        disk_radius: a.radius,
        coverage: a.coverage,
        max_samples: a.max_samples,
        seed: a.seed,
        ..Default::default()
    };
    let t = Instant::now();
    let vocab = MotionVocab::build(&scenarios, &cfg)?;
    let build_s = t.elapsed().as_secs_f64();
    vocab.save(&a.out)?;
    eprintln!(
        "built {} tokens from {} motions in {build_s:.2} s (tolerance {:.3} m, coverage {:.4}, max speed {:.1} m/s) → {}",
        vocab.len(),
        vocab.samples,
        vocab.disk_radius_used,
        vocab.coverage_reached,
        vocab.max_speed(),
        a.out.display()
    );
    let eval = if a.eval.is_empty() {
        scenarios
    } else {
        load(
            &DataArgs {
                data: a.eval,
                synthetic: None,
                max_scenarios: a.data.max_scenarios,
            },
            0,
        )?
    };
    print_report(&vocab, &eval, Some(build_s), a.json)
}

fn report(a: ReportArgs) -> Result<()> {
    let vocab = MotionVocab::load(&a.vocab)?;
    // Synthetic evaluation data must differ from what a synthetic build saw (seeds 0..N).
    let scenarios = load(&a.data, 1_000_000)?;
    print_report(&vocab, &scenarios, None, a.json)
}

fn load(d: &DataArgs, synthetic_seed: u64) -> Result<Vec<Scenario>> {
    let cap = d.max_scenarios.unwrap_or(usize::MAX);
    if let Some(n) = d.synthetic {
        if !d.data.is_empty() {
            bail!("give either scenario files or --synthetic, not both");
        }
        return Ok((0..n.min(cap) as u64)
            .map(|i| synthetic::freeway_scenario(synthetic_seed + i, 40, (25.0, 36.0)))
            .collect());
    }
    if d.data.is_empty() {
        bail!("no data: give scenario files or directories, or --synthetic N");
    }
    let mut out = Vec::new();
    for f in io::scenario_files(&d.data)? {
        read_file(&f, cap, &mut out).with_context(|| format!("reading {}", f.display()))?;
        if out.len() >= cap {
            break;
        }
    }
    if out.is_empty() {
        bail!("the data holds no scenarios");
    }
    Ok(out)
}

fn read_file(path: &Path, cap: usize, out: &mut Vec<Scenario>) -> Result<()> {
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let (reader, counter) = io::open_scenarios(path)?;
    let pb = progress::bytes(bytes, "reading");
    for s in reader {
        pb.set_position(counter.get());
        out.push(s?);
        if out.len() >= cap {
            break;
        }
    }
    pb.finish_and_clear();
    Ok(())
}

fn print_report(
    vocab: &MotionVocab,
    scenarios: &[Scenario],
    build_s: Option<f64>,
    json: bool,
) -> Result<()> {
    let t = Instant::now();
    let report = reconstruction_error(scenarios, vocab);
    let report_s = t.elapsed().as_secs_f64();
    // Throughput of agent tokenization (agents × tokens per second) and of map tokenization.
    let t = Instant::now();
    let mut agent_tokens = 0usize;
    for sc in scenarios {
        let toks = tokenize_agents(sc, vocab, &vehicle_agents(sc));
        agent_tokens += toks.len() * toks.num_tokens();
    }
    let tok_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let map_tokens: usize = scenarios
        .iter()
        .map(|sc| tokenize_map(sc, &MapTokenConfig::default()).len())
        .sum();
    let map_s = t.elapsed().as_secs_f64();
    // Written through a handle so a closed pipe (`| head`) is an error, not a panic.
    let mut out = std::io::stdout().lock();
    if json {
        let doc = serde_json::json!({
            "report": report,
            "vocab_tokens": vocab.len(),
            "vocab_max_speed_mps": vocab.max_speed(),
            "vocab_tolerance_m": vocab.disk_radius_used,
            "scenarios": scenarios.len(),
            "build_seconds": build_s,
            "agent_tokenize_seconds": tok_s,
            "map_tokenize_seconds": map_s,
            "agent_tokens": agent_tokens,
            "map_tokens": map_tokens,
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&doc)?)?;
    } else {
        writeln!(out, "{report}")?;
        writeln!(
            out,
            "{} scenarios: {agent_tokens} agent tokens in {tok_s:.2} s ({:.0}/s), {map_tokens} map tokens in {map_s:.2} s ({:.0}/s); report {report_s:.2} s",
            scenarios.len(),
            agent_tokens as f64 / tok_s.max(1e-9),
            map_tokens as f64 / map_s.max(1e-9)
        )?;
    }
    Ok(())
}
