//! `stopgo data synth`: the built-in I-24-like dataset.

use crate::progress;
use anyhow::{Context, Result};
use std::path::PathBuf;
use stopgo_core::data::synth::Incidents;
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
    #[arg(long, default_value_t = Synth::PER_SHARD)]
    pub per_shard: usize,
    /// Vehicles per scenario at most.
    #[arg(long, default_value_t = Synth::MAX_AGENTS)]
    pub max_agents: usize,
    /// Unprovoked hard brakes to a stop per km of road and hour (3–8 m/s², standing 1–6 s,
    /// then driving on), so that a model sees leaders stop and followers react; the default
    /// traffic never brakes harder than about 2 m/s². 0 (the default) adds none.
    #[arg(long, default_value_t = 0.0, value_name = "PER_KM_HOUR")]
    pub incidents: f64,
    /// Range of the incidents' decelerations, m/s², drawn uniformly (default 3,8; at most 9).
    #[arg(long, value_name = "MIN,MAX", value_parser = parse_range, requires = "incidents")]
    pub incident_decel: Option<(f64, f64)>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `MIN,MAX` as two numbers.
pub(crate) fn parse_range(text: &str) -> Result<(f64, f64), String> {
    let bad = || format!("expected MIN,MAX in m/s² (e.g. 5,8), got {text:?}");
    let (a, b) = text.split_once(',').ok_or_else(bad)?;
    let a: f64 = a.trim().parse().map_err(|_| bad())?;
    let b: f64 = b.trim().parse().map_err(|_| bad())?;
    Ok((a, b))
}

/// The time-space plot of a generated dataset.
const TIMESPACE_PNG: &str = "timespace.png";

/// What `data synth` writes into its folder (replaced as a whole; anything else is kept).
fn is_synth_output(name: &str) -> bool {
    crate::data::is_dataset_file(name)
        || name == TIMESPACE_PNG
        || name == stopgo_core::data::synth::dataset::OBSERVED_TEST_DIR
}

/// One built-in dataset to generate into `out`.
#[derive(Debug, Clone, PartialEq)]
pub struct Synth {
    pub out: PathBuf,
    /// Hours of recorded traffic.
    pub hours: f64,
    pub seed: u64,
    /// Noise model ψ of the train and val splits.
    pub noise: NoiseConfig,
    pub per_shard: usize,
    pub max_agents: usize,
    /// Hard brakes per km and hour (0: none).
    pub incidents: f64,
    /// Deceleration range of the incidents, m/s² (`None`: [`Incidents`]' default).
    pub incident_decel: Option<(f64, f64)>,
    pub quiet: bool,
}

impl Synth {
    /// Scenarios per shard file by default.
    pub const PER_SHARD: usize = 500;
    /// Vehicles per scenario at most by default.
    pub const MAX_AGENTS: usize = 32;

    /// A dataset with the command line's shard size and agent cap.
    pub fn new(out: PathBuf, hours: f64, seed: u64, noise: NoiseConfig) -> Self {
        Synth {
            out,
            hours,
            seed,
            noise,
            per_shard: Self::PER_SHARD,
            max_agents: Self::MAX_AGENTS,
            incidents: 0.0,
            incident_decel: None,
            quiet: false,
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    synthesize(&args.synth()?)
}

impl Args {
    /// The dataset these arguments describe (`--noise-config` read).
    pub fn synth(&self) -> Result<Synth> {
        let noise = match &self.noise_config {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("reading noise config {}", p.display()))?;
                serde_json::from_str::<NoiseConfig>(&text)
                    .with_context(|| format!("{} is not a valid noise config", p.display()))?
            }
            None => NoiseConfig::preset(&self.noise)?,
        };
        Ok(Synth {
            out: self.out.clone(),
            hours: self.hours,
            seed: self.seed,
            noise,
            per_shard: self.per_shard,
            max_agents: self.max_agents,
            incidents: self.incidents,
            incident_decel: self.incident_decel,
            quiet: self.quiet,
        })
    }
}

/// Generates the dataset `job` describes, with its `summary.json` and `timespace.png`, and
/// prints a summary per split.
pub fn synthesize(job: &Synth) -> Result<()> {
    if !(job.hours.is_finite() && job.hours > 0.0 && job.hours <= 1000.0) {
        anyhow::bail!("--hours must be between 0 and 1000, got {}", job.hours);
    }
    let mut cfg = DatasetConfig::i24(job.seed, job.hours, job.noise);
    cfg.per_shard = job.per_shard.max(1);
    cfg.pipeline.max_agents = job.max_agents.max(1);
    cfg.synth.incidents = Incidents::at_rate(job.incidents);
    if let Some(d) = job.incident_decel {
        cfg.synth.incidents.decel = d;
    }
    cfg.synth.validate().map_err(|e| {
        let decel = job
            .incident_decel
            .map_or(String::new(), |(a, b)| format!(" --incident-decel {a},{b}"));
        anyhow::anyhow!("--incidents {}{decel}: {e}", job.incidents)
    })?;
    let _lock = crate::output_lock::lock_output(&job.out, "data synth")?;
    let bar = progress::items(1000, "simulating");
    if job.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    // the whole dataset is written aside and swapped in at once: a crash leaves the old set
    let mut summary = None;
    stopgo_core::io::replace_dir_keeping(&job.out, is_synth_output, |tmp| -> Result<()> {
        let (s, outcome) = generate(&cfg, tmp, |f| bar.set_position((f * 1000.0) as u64))?;
        let mut marks = Vec::new();
        if let Some(r) = cfg.synth.road.on_ramp {
            marks.push((r.position, "on-ramp merge"));
        }
        let title = format!(
            "synthetic I-24 WB, seed {}: mean speed over all lanes (m/s)",
            job.seed
        );
        crate::timespace::write_png(&tmp.join(TIMESPACE_PNG), &outcome.field, &title, &marks)?;
        summary = Some(s);
        Ok(())
    })?;
    bar.finish_and_clear();
    let summary = summary.context("the dataset was not written")?;

    println!("wrote {}", job.out.display());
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_typed_defaults_are_the_command_lines() {
        let crate::Command::Data(d) = crate::parse_words(&["data", "synth", "--out", "o"]) else {
            unreachable!()
        };
        let crate::data::DataCommand::Synth(a) = d.command else {
            unreachable!()
        };
        let want = Synth::new("o".into(), 1.0, 1, NoiseConfig::preset("i24-like").unwrap());
        assert_eq!(a.synth().unwrap(), want);
    }

    #[test]
    fn incident_decelerations_are_set_and_bad_ranges_named() {
        let synth = |words: &[&str]| {
            let mut all = vec!["data", "synth", "--out"];
            all.extend_from_slice(words);
            let crate::Command::Data(d) = crate::parse_words(&all) else {
                unreachable!()
            };
            let crate::data::DataCommand::Synth(a) = d.command else {
                unreachable!()
            };
            a.synth().unwrap()
        };
        let dir = std::env::temp_dir().join(format!("stopgo-synth-decel-{}", std::process::id()));
        let d = dir.to_str().unwrap();
        let job = synth(&[d, "--incidents", "50", "--incident-decel", "5,8"]);
        assert_eq!(job.incident_decel, Some((5.0, 8.0)));
        for (range, _) in [("8,5", "low > high"), ("5,12", "above 9")] {
            let job = synth(&[d, "--incidents", "50", "--incident-decel", range]);
            let e = synthesize(&job).unwrap_err().to_string();
            assert!(
                e.contains(&format!("--incident-decel {range}")) && e.contains("(0, 9]"),
                "{e}"
            );
            assert!(!dir.exists(), "nothing is written for a bad range");
        }
        assert!(parse_range("5").unwrap_err().contains("MIN,MAX"));
        assert!(parse_range("a,8").is_err());
    }
}
