//! `stopgo data synth`: the built-in I-24-like dataset.

use crate::progress;
use anyhow::{Context, Result};
use std::path::PathBuf;
use stopgo_core::data::synth::dataset::{DatasetConfig, generate};
use stopgo_core::noise::NoiseConfig;

/// Simulate an I-24-like westbound freeway (4 lanes, 6.5 km, an on-ramp merge at 4.6 km) with
/// heterogeneous drivers and a rush-hour demand cycle, then write I24-MSD-style scenario shards:
/// train and val corrupted by the noise model ψ, test clean. Also writes `summary.json`
/// (scenarios per split, vehicles, mean speed, measured wave speed, filter counts) and
/// `timespace.png` (speed over time and position).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Hours of recorded traffic (one demand cycle per hour: free flow, rush, recovery).
    #[arg(long, default_value_t = 1.0)]
    pub hours: f64,
    /// Seed of the simulation and the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Noise preset for train and val: clean, i24-like or heavy.
    #[arg(long, default_value = "i24-like")]
    pub noise: String,
    /// JSON file with a full or partial NoiseConfig (overrides --noise; missing fields take
    /// the i24-like values).
    #[arg(long)]
    pub noise_config: Option<PathBuf>,
    /// Scenarios per shard file.
    #[arg(long, default_value_t = 500)]
    pub per_shard: usize,
    /// Vehicles per scenario at most.
    #[arg(long, default_value_t = 32)]
    pub max_agents: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> Result<()> {
    if !(args.hours.is_finite() && args.hours > 0.0 && args.hours <= 1000.0) {
        anyhow::bail!("--hours must be between 0 and 1000, got {}", args.hours);
    }
    let noise = match &args.noise_config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading noise config {}", p.display()))?;
            serde_json::from_str::<NoiseConfig>(&text)
                .with_context(|| format!("{} is not a valid noise config", p.display()))?
        }
        None => NoiseConfig::preset(&args.noise)?,
    };
    let mut cfg = DatasetConfig::i24(args.seed, args.hours, noise);
    cfg.per_shard = args.per_shard.max(1);
    cfg.pipeline.max_agents = args.max_agents.max(1);
    let bar = progress::items(1000, "simulating");
    if args.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let (summary, outcome) = generate(&cfg, &args.out, |f| bar.set_position((f * 1000.0) as u64))?;
    bar.finish_and_clear();

    let png = args.out.join("timespace.png");
    let mut marks = Vec::new();
    if let Some(r) = cfg.synth.road.on_ramp {
        marks.push((r.position, "on-ramp merge"));
    }
    let title = format!(
        "synthetic I-24 WB, seed {}: mean speed over all lanes (m/s)",
        args.seed
    );
    crate::timespace::write_png(&png, &outcome.field, &title, &marks)?;

    println!("wrote {}", args.out.display());
    for (name, c) in &summary.splits {
        println!(
            "  {name:<5} {:>6} scenarios in {} shards ({:.0} s of traffic, {}); truth {:.1} m/s \
             (p10 / p50 / p90 {:.1} / {:.1} / {:.1}), {:.1} % below 3 m/s",
            c.scenarios,
            c.shards,
            c.seconds,
            if c.noisy { "noisy" } else { "clean" },
            c.mean_speed_mps,
            c.speed_p10_p50_p90_mps[0],
            c.speed_p10_p50_p90_mps[1],
            c.speed_p10_p50_p90_mps[2],
            100.0 * c.share_below_3mps
        );
    }
    println!(
        "  {} vehicles, mean speed {:.1} m/s, {:.1} % of samples below 3 m/s",
        summary.vehicles,
        summary.mean_speed_mps,
        100.0 * summary.share_below_3mps
    );
    match summary.wave_speed {
        Some(w) => println!(
            "  stop-and-go wave speed {:.1} km/h (IQR {:.1} … {:.1}, {} detector pairs)",
            w.kmh, w.iqr_kmh.0, w.iqr_kmh.1, w.pairs
        ),
        None => println!("  no stop-and-go waves measured (free flow only?)"),
    }
    println!(
        "  generated in {:.1} s; summary.json and timespace.png written",
        summary.generation_seconds
    );
    Ok(())
}
