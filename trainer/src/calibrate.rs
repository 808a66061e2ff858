//! `stopgo calibrate idm [DATA...] [--ngsim CSV] --out params.json`

use anyhow::{Result, bail};
use std::path::PathBuf;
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
    #[arg(long, default_value_t = 4.5, allow_negative_numbers = true)]
    vehicle_length: f64,
    /// Shortest scenario pair kept, steps.
    #[arg(long, default_value_t = 30)]
    min_steps: usize,
    /// Stop after this many scenarios.
    #[arg(long)]
    max_scenarios: Option<usize>,
    /// Nelder–Mead iteration budget.
    #[arg(long, default_value_t = 3000)]
    max_iters: u64,
}

pub fn run(args: Args) -> Result<()> {
    match args.model {
        Model::Idm(a) => run_idm(a),
    }
}

fn run_idm(args: IdmArgs) -> Result<()> {
    if args.data.is_empty() && args.ngsim.is_none() {
        bail!("give scenario files/directories and/or --ngsim CSV");
    }
    let mut pairs: Vec<FollowingPair> = Vec::new();
    if !args.data.is_empty() {
        let mut scenarios = 0usize;
        'files: for f in io::scenario_files(&args.data)? {
            for sc in io::open_scenarios(&f)?.0 {
                if args.max_scenarios.is_some_and(|m| scenarios >= m) {
                    break 'files;
                }
                pairs.extend(calibrate::pairs_from_scenario(&sc?, args.min_steps));
                scenarios += 1;
            }
        }
        println!(
            "{scenarios} scenarios: {} leader–follower pairs",
            pairs.len()
        );
    }
    if let Some(csv) = &args.ngsim {
        let n = calibrate::pairs_from_ngsim_csv(csv, args.vehicle_length)?;
        println!("{}: {} platoon pairs", csv.display(), n.len());
        pairs.extend(n);
    }
    let cfg = FitConfig {
        max_iters: args.max_iters,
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
    io::write_atomic(&args.out, serde_json::to_string_pretty(p)?.as_bytes())?;
    println!("wrote {}", args.out.display());
    Ok(())
}
