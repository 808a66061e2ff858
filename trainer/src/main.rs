//! `stopgo`: generative microscopic traffic simulation on noisy infrastructure-camera data.
//! One file per subcommand; each parses its arguments and calls into the libraries.

mod allocator;
mod calibrate;
mod compare;
mod curve;
mod data;
mod data_compare;
mod data_synth;
mod demo;
mod eval;
mod experiment;
mod export;
mod inspect;
mod op_profile;
mod output_lock;
mod plots;
mod progress;
mod rollout;
mod run_log;
mod scoring;
mod sweep;
mod timespace;
mod train;
mod tune;
mod vocab;
mod whatif;

use clap::{Parser, Subcommand};

/// stopgo: train and evaluate generative traffic models (SMART) against IDM and constant-speed
/// baselines on Waymo-format scenarios (I24-MSD, WOMD), with WOSAC realism metrics.
#[derive(Parser)]
#[command(name = "stopgo", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise scenario TFRecord files: counts, ids, steps, tracks and map features by type.
    Inspect(inspect::Args),
    /// Score a submission's rollouts with the WOSAC realism metrics (2025/2024/custom config).
    Eval(eval::Args),
    /// Paired difference of two evaluations of the same scenarios (e.g. a loss against CE),
    /// with a bootstrap interval; also differences of differences.
    Compare(compare::Args),
    /// Roll out a policy (cv, idm, smart, log, log-via-vocab, ngram) and write a WOSAC submission.
    Rollout(rollout::Args),
    /// Calibrate a baseline (IDM) to logged car following.
    Calibrate(calibrate::Args),
    /// Train SMART (next-token motion model) with a noise-aware loss on scenario shards.
    Train(Box<train::Args>),
    /// Export a trained SMART model (burnpack record, vocabulary) for the web explorer.
    Export(export::Args),
    /// Build the k-disks motion vocabulary (SMART tokens), report its reconstruction error, fit
    /// a token n-gram.
    Vocab(vocab::Args),
    /// Build datasets: import I-24 MOTION JSON into scenario shards, dataset statistics.
    Data(data::Args),
    /// The whole experiment: data → vocabulary → IDM calibration → SMART ×4 losses →
    /// rollouts → WOSAC scores → Table 2, report and web assets.
    Demo(demo::Args),
    /// Noise-robustness sweep: train each loss on clean / i24-like / heavy observations and
    /// plot realism on the clean test split against the noise level.
    Sweep(sweep::Args),
    /// Learning curves of a training run: validation cross-entropy and test realism of its
    /// snapshots against training scenes seen, beside the trigram, constant speed and IDM.
    Curve(curve::Args),
    /// Choose SMART's sampling (top-k, top-p, temperature) on the validation split.
    Tune(tune::Args),
    /// What-if braking benchmark: a leader brakes hard (or replays its logged slow-down) and
    /// the platoon behind it is scored per policy (collisions, stops, delays, gaps, waves).
    Whatif(whatif::Args),
}

fn main() -> std::process::ExitCode {
    allocator::keep_freed_memory();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("STOPGO_LOG")
                .unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Whether this build has the subcommand `name` (e.g. `train`).
pub fn has_subcommand(name: &str) -> bool {
    use clap::CommandFactory;
    Cli::command().find_subcommand(name).is_some()
}

fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Inspect(a) => inspect::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Rollout(a) => rollout::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Train(a) => train::run(*a),
        Command::Export(a) => export::run(a),
        Command::Vocab(a) => vocab::run(a),
        Command::Data(a) => data::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Curve(a) => curve::run(a),
        Command::Tune(a) => tune::run(a),
        Command::Whatif(a) => whatif::run(a),
    }
}

/// The error and its causes on one line, `: `-separated, leaving out a cause whose text the
/// line already ends with (errors such as `PATH: CAUSE` that also return CAUSE as their source
/// would otherwise print it twice).
fn error_line(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if !out.is_empty() && out.ends_with(&s) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&s);
    }
    if out.contains("os error 28") {
        // ENOSPC, however deep it was wrapped: say what to do
        out.push_str(
            " — the disk is full: free some space and run the same command again (what was \
             already written is kept)",
        );
    }
    out
}

/// The subcommand of command-line words (without the program name).
#[cfg(test)]
fn parse_words(words: &[&str]) -> Command {
    try_parse_words(words).expect("valid words")
}

/// The subcommand of command-line words, or clap's error.
#[cfg(test)]
fn try_parse_words(words: &[&str]) -> Result<Command, clap::Error> {
    let argv = std::iter::once("stopgo").chain(words.iter().copied());
    Cli::try_parse_from(argv).map(|c| c.command)
}

/// The long `--help` of a subcommand.
#[cfg(test)]
fn help_of(path: &[&str]) -> String {
    use clap::CommandFactory;
    let mut cmd = Cli::command();
    for p in path {
        cmd = cmd.find_subcommand(p).expect("subcommand").clone();
    }
    cmd.render_long_help().to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_error_line_names_each_cause_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(stopgo_core::Error::io("/x.csv", io)).context("reading NGSIM");
        assert_eq!(super::error_line(&e), "reading NGSIM: /x.csv: no such file");
    }
}
