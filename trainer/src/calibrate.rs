//! `stopgo calibrate idm [DATA...] [--ngsim CSV] --out params.json`

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};
use stopgo_core::io;
use stopgo_core::policy::calibrate::{self, FitConfig, FollowingPair};

/// Fit a baseline's parameters to logged car following.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    model: Model,
}

#[derive(clap::Subcommand)]
enum Model {
    /// Fit IDM v0, T, s0, a, b (δ = 4) by open-loop following: each leader's logged trajectory
    /// is replayed, the follower simulated with SUMO's IDM rule, and Nelder–Mead minimises the
    /// spacing RMSE. Writes the parameter file `stopgo rollout --policy idm:FILE` reads.
    Idm(IdmArgs),
}

#[derive(clap::Args)]
struct IdmArgs {
    /// Scenario TFRecord files or directories (leader–follower pairs are found per vehicle).
    data: Vec<PathBuf>,
    /// NGSIM platoon CSV (lane, order_in_platoon, ..., v_Vel_mps, Space_Headway_m) to fit too.
    #[arg(long)]
    ngsim: Option<PathBuf>,
    /// Where to write the fitted parameters (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Vehicle length assumed for NGSIM leaders (the CSV has none), m.
    #[arg(long, default_value_t = IdmFit::DEFAULT.vehicle_length, allow_negative_numbers = true)]
    vehicle_length: f64,
    /// Shortest scenario pair kept, steps.
    #[arg(long, default_value_t = IdmFit::DEFAULT.min_steps)]
    min_steps: usize,
    /// Stop after this many scenarios.
    #[arg(long)]
    max_scenarios: Option<usize>,
    /// Nelder–Mead iteration budget.
    #[arg(long, default_value_t = IdmFit::DEFAULT.max_iters)]
    max_iters: u64,
}

/// How [`fit_idm`] finds and fits the pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct IdmFit {
    /// Vehicle length assumed for NGSIM leaders, m.
    pub vehicle_length: f64,
    /// Shortest scenario pair kept, steps.
    pub min_steps: usize,
    /// Scenarios read at most.
    pub max_scenarios: Option<usize>,
    /// Nelder–Mead iteration budget.
    pub max_iters: u64,
}

impl IdmFit {
    /// The command line's defaults.
    pub const DEFAULT: IdmFit = IdmFit {
        vehicle_length: 4.5,
        min_steps: 30,
        max_scenarios: None,
        max_iters: 3000,
    };
}

pub fn run(args: Args) -> Result<()> {
    match args.model {
        Model::Idm(a) => run_idm(a),
    }
}

fn run_idm(args: IdmArgs) -> Result<()> {
    fit_idm(&args.data, args.ngsim.as_deref(), &args.out, &args.fit())
}

impl IdmArgs {
    fn fit(&self) -> IdmFit {
        IdmFit {
            vehicle_length: self.vehicle_length,
            min_steps: self.min_steps,
            max_scenarios: self.max_scenarios,
            max_iters: self.max_iters,
        }
    }
}

/// Fits IDM to the car following in `data` (scenario files or folders) and the NGSIM platoons
/// of `ngsim`, and writes the parameters to `out` (JSON).
pub fn fit_idm(data: &[PathBuf], ngsim: Option<&Path>, out: &Path, opts: &IdmFit) -> Result<()> {
    if data.is_empty() && ngsim.is_none() {
        bail!("give scenario files/directories and/or --ngsim CSV");
    }
    let mut pairs: Vec<FollowingPair> = Vec::new();
    if !data.is_empty() {
        let mut scenarios = 0usize;
        'files: for f in io::scenario_files(data)? {
            for sc in io::open_scenarios(&f)?.0 {
                if opts.max_scenarios.is_some_and(|m| scenarios >= m) {
                    break 'files;
                }
                pairs.extend(calibrate::pairs_from_scenario(&sc?, opts.min_steps));
                scenarios += 1;
            }
        }
        println!(
            "{scenarios} scenarios: {} leader–follower pairs",
            pairs.len()
        );
    }
    if let Some(csv) = ngsim {
        let n = calibrate::pairs_from_ngsim_csv(csv, opts.vehicle_length)?;
        println!("{}: {} platoon pairs", csv.display(), n.len());
        pairs.extend(n);
    }
    let cfg = FitConfig {
        max_iters: opts.max_iters,
        ..FitConfig::default()
    };
    let fit = calibrate::fit(&pairs, &cfg)?;
    let p = &fit.params;
    println!(
        "fit over {} pairs, {} samples, {} Nelder–Mead iterations:",
        fit.pairs, fit.samples, fit.iterations
    );
    println!(
        "  v0 {:.3} m/s  T {:.3} s  s0 {:.3} m  a {:.3} m/s²  b {:.3} m/s²  (δ {})",
        p.v0, p.t, p.s0, p.a, p.b, p.delta
    );
    println!(
        "  spacing RMSE {:.3} m (start {:.3} m), speed RMSE {:.3} m/s",
        fit.rmse_spacing, fit.initial_rmse_spacing, fit.rmse_speed
    );
    io::write_atomic(out, serde_json::to_string_pretty(p)?.as_bytes())?;
    println!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_typed_defaults_are_the_command_lines() {
        let words = ["calibrate", "idm", "d", "--out", "o"];
        let crate::Command::Calibrate(Args {
            model: Model::Idm(a),
        }) = crate::parse_words(&words)
        else {
            unreachable!()
        };
        assert_eq!(a.fit(), IdmFit::DEFAULT);
    }
}
