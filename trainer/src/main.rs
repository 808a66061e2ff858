//! `stopgo`: generative microscopic traffic simulation on noisy infrastructure-camera data.
//! One file per subcommand; each parses its arguments and calls into the libraries.

mod data;
mod data_synth;
mod inspect;
mod plots;
mod progress;
mod timespace;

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
    /// Build datasets: import I-24 MOTION JSON into scenario shards, dataset statistics.
    Data(data::Args),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("STOPGO_LOG")
                .unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Data(a) => data::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
