//! `stopgo data ...`: import real data, build scenario datasets, dataset statistics.

use crate::plots::{self, Labels, Scatter};
use crate::progress;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use stopgo_core::data::i24::{ImportConfig, ImportSummary, import_i24_file};
use stopgo_core::data::pipeline::{SplitScenarios, build_split_scenarios};
use stopgo_core::data::{
    DatasetStats, FilterSummary, PipelineConfig, Split, SplitConfig, shifted_trajectory,
    write_shards,
};
use stopgo_core::io;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: DataCommand,
}

#[derive(clap::Subcommand)]
pub enum DataCommand {
    /// Import I-24 MOTION trajectory JSON (plain or .gz) and write I24-MSD-style scenario
    /// shards (train/val/test split by time) that `stopgo inspect` reads.
    #[command(name = "import-i24")]
    ImportI24(ImportArgs),
    /// Print and plot dataset statistics (the paper's Figure 2): vehicles per scenario,
    /// speed distribution, trajectories shifted to the origin coloured by speed.
    Stats(StatsArgs),
    /// Driving-behaviour and track-noise statistics of datasets side by side (real I-24 vs
    /// built-in truth vs its ψ observation): acceleration, jerk, headways, lane changes,
    /// platoon speed spread, residual noise; markdown, JSON and histograms.
    Compare(crate::data_compare::Args),
    /// Generate the built-in I-24-like synthetic dataset (simulated freeway with stop-and-go
    /// waves; train/val noisy through ψ, test clean), with summary.json and timespace.png.
    Synth(crate::data_synth::Args),
}

/// Scenario-pipeline options shared by the dataset builders.
#[derive(clap::Args, Clone, Debug)]
pub struct PipelineArgs {
    /// Steps per scenario (10 Hz).
    #[arg(long, default_value_t = 91)]
    pub steps: usize,
    /// Index of the current step (history = this many steps).
    #[arg(long, default_value_t = 10)]
    pub current_index: usize,
    /// Most vehicles per scenario.
    #[arg(long, default_value_t = 32)]
    pub max_agents: usize,
    /// Steps between window starts (91: windows do not overlap).
    #[arg(long, default_value_t = 91)]
    pub stride: usize,
    /// Tracks with fewer valid 10 Hz steps are removed.
    #[arg(long, default_value_t = 10)]
    pub min_valid_steps: usize,
    /// Lateral-jump filter: this many lane widths ...
    #[arg(long, default_value_t = 2.0)]
    pub jump_lanes: f64,
    /// ... within this many metres of travel removes a track.
    #[arg(long, default_value_t = 15.0)]
    pub jump_distance: f64,
    /// Shares of train, val and test, comma-separated.
    #[arg(long, default_value = "0.8,0.1,0.1", value_parser = parse_fractions)]
    pub split: [f64; 3],
    /// Seconds of absolute time per split block (a block goes to one split as a whole).
    #[arg(long, default_value_t = 60.0)]
    pub block_seconds: f64,
    /// Scenarios per shard file.
    #[arg(long, default_value_t = Import::PER_SHARD)]
    pub per_shard: usize,
}

fn parse_fractions(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<std::result::Result<_, _>>()?;
    match v.as_slice() {
        [a, b, c] if v.iter().all(|x| *x >= 0.0) && a + b + c > 0.0 => Ok([*a, *b, *c]),
        _ => Err("expected three non-negative shares like 0.8,0.1,0.1".into()),
    }
}

impl PipelineArgs {
    pub fn pipeline(&self) -> PipelineConfig {
        PipelineConfig {
            steps: self.steps,
            current_index: self.current_index,
            max_agents: self.max_agents,
            window_stride: self.stride,
            min_valid_steps: self.min_valid_steps,
            lateral_jump_lanes: self.jump_lanes,
            lateral_jump_distance: self.jump_distance,
            ..Default::default()
        }
    }

    pub fn split_config(&self) -> SplitConfig {
        SplitConfig {
            fractions: self.split,
            block_seconds: self.block_seconds,
            ..Default::default()
        }
    }
}

#[derive(clap::Args)]
pub struct ImportArgs {
    /// I-24 MOTION trajectory files (JSON arrays, plain or gzip).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output directory for the shards and summary.json. One that already holds shards or a
    /// summary is refused unless `--overwrite` replaces that set.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the shards and summary.json already in `--out` (the new set is written aside
    /// first and moved in only when complete).
    #[arg(long)]
    pub overwrite: bool,
    /// Seconds: longer gaps between samples stay invalid instead of being interpolated.
    #[arg(long, default_value_t = 0.5)]
    pub max_gap: f64,
    /// Which direction to import.
    #[arg(long, value_enum, default_value_t = Direction::Both)]
    pub direction: Direction,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    Both,
    /// Westbound (direction −1), as in I24-MSD.
    Wb,
    /// Eastbound (direction +1).
    Eb,
}

#[derive(clap::Args)]
pub struct StatsArgs {
    /// Scenario TFRecord files or directories of them.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Directory for the PNG plots (default: `stats/` inside the first input directory, or
    /// beside the first file).
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Tracks drawn in the trajectory plot at most.
    #[arg(long, default_value_t = 4000)]
    pub max_tracks: usize,
    /// Print the statistics as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        DataCommand::ImportI24(a) => import_i24(&a.import()),
        DataCommand::Stats(a) => stats(a),
        DataCommand::Compare(a) => crate::data_compare::run(a),
        DataCommand::Synth(a) => crate::data_synth::run(a),
    }
}

#[derive(Serialize)]
struct ImportReport {
    import: ImportSummary,
    filters: FilterSummary,
    scenarios: std::collections::BTreeMap<String, usize>,
    shards: Vec<String>,
    pipeline: PipelineConfig,
    split: SplitConfig,
}

/// Writes the splits as shards; returns the paths.
pub fn write_splits(out: &Path, scen: &SplitScenarios, per_shard: usize) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for s in Split::ALL {
        paths.extend(write_shards(out, s, scen.get(s), per_shard)?);
    }
    Ok(paths)
}

/// The shard files and summary.json of a dataset folder.
fn dataset_files(dir: &Path) -> Result<Vec<PathBuf>> {
    if !dir.exists() {
        return Ok(vec![]);
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(is_dataset_file)
        })
        .collect();
    v.sort();
    Ok(v)
}

/// Whether a file name belongs to a dataset (shards, summary), not to what else a folder holds.
pub fn is_dataset_file(name: &str) -> bool {
    name.contains(".tfrecord") || name == "summary.json"
}

/// Writes a complete dataset into `OUT.tmp`, then swaps it in for the old set in one step
/// (the folder's other files are kept): a reader or a crash sees the old set or the new one.
fn replace_dataset(
    out: &Path,
    write: impl FnOnce(&Path) -> Result<Vec<PathBuf>>,
) -> Result<Vec<PathBuf>> {
    let mut moved = Vec::new();
    io::replace_dir_keeping(out, is_dataset_file, |tmp| -> Result<()> {
        moved = write(tmp)?
            .iter()
            .filter_map(|p| p.file_name().map(|n| out.join(n)))
            .collect();
        Ok(())
    })?;
    Ok(moved)
}

/// One I-24 MOTION import: trajectory files into the scenario shards of `out`.
#[derive(Debug, Clone, PartialEq)]
pub struct Import {
    pub files: Vec<PathBuf>,
    pub out: PathBuf,
    /// Replace a dataset already in `out`.
    pub overwrite: bool,
    pub import: ImportConfig,
    pub pipeline: PipelineConfig,
    pub split: SplitConfig,
    /// Scenarios per shard file.
    pub per_shard: usize,
}

impl Import {
    /// Scenarios per shard file by default.
    pub const PER_SHARD: usize = 1000;

    /// An import with the command line's defaults.
    pub fn new(files: Vec<PathBuf>, out: PathBuf) -> Self {
        Import {
            files,
            out,
            overwrite: false,
            import: ImportConfig::default(),
            pipeline: PipelineConfig::default(),
            split: SplitConfig::default(),
            per_shard: Self::PER_SHARD,
        }
    }

    fn check(&self) -> Result<()> {
        let p = &self.pipeline;
        if p.current_index >= p.steps {
            bail!(
                "--current-index {} must be below --steps {}",
                p.current_index,
                p.steps
            );
        }
        if p.max_agents == 0 || p.window_stride == 0 || self.per_shard == 0 {
            bail!("--max-agents, --stride and --per-shard must be positive");
        }
        Ok(())
    }
}

impl ImportArgs {
    /// The import these arguments describe.
    pub fn import(&self) -> Import {
        Import {
            files: self.files.clone(),
            out: self.out.clone(),
            overwrite: self.overwrite,
            import: ImportConfig {
                max_gap_s: self.max_gap,
                direction: match self.direction {
                    Direction::Both => None,
                    Direction::Wb => Some(-1),
                    Direction::Eb => Some(1),
                },
                ..Default::default()
            },
            pipeline: self.pipeline.pipeline(),
            split: self.pipeline.split_config(),
            per_shard: self.pipeline.per_shard,
        }
    }
}

/// Imports `job.files` and writes their scenarios as split shards with a `summary.json`.
pub fn import_i24(job: &Import) -> Result<()> {
    job.check()?;
    let _lock = crate::output_lock::lock_output(&job.out, "data import-i24")?;
    let old = dataset_files(&job.out)?;
    if !old.is_empty() && !job.overwrite {
        bail!(
            "{} already holds a dataset ({} shard and summary files): pass --overwrite to \
             replace it, or choose another --out",
            job.out.display(),
            old.len()
        );
    }
    let max_gap = job.import.max_gap_s;
    if max_gap.is_nan() || max_gap <= 0.0 {
        bail!("--max-gap must be positive");
    }
    let cfg = &job.import;
    let pcfg = job.pipeline.clone();
    let scfg = job.split.clone();
    let mut total_import = ImportSummary::default();
    let mut filters = FilterSummary::default();
    let mut all = SplitScenarios::default();
    for f in &job.files {
        let size = std::fs::metadata(f).map(|m| m.len()).unwrap_or(0);
        let pb = progress::bytes(size, "importing");
        let (sets, sum) = import_i24_file(f, cfg, &mut |read, _| pb.set_position(read))
            .with_context(|| format!("importing {}", f.display()))?;
        pb.finish_and_clear();
        eprintln!(
            "{}: {} trajectories, {} skipped",
            f.display(),
            sum.trajectories_read,
            sum.skipped_total()
        );
        total_import.merge(&sum);
        for set in &sets {
            let (scen, fs) = build_split_scenarios(set, &pcfg, &scfg);
            filters.merge(&fs);
            for s in Split::ALL {
                all.get_mut(s).extend(scen.get(s).iter().cloned());
            }
        }
    }
    let report_imported = total_import.trajectories_imported;
    println!("import\n{total_import}");
    if !total_import.skip_examples.is_empty() {
        println!("  first skips:");
        for e in &total_import.skip_examples {
            println!("    {e}");
        }
    }
    println!("scenario pipeline\n{filters}");
    let n_scenarios: usize = Split::ALL.iter().map(|s| all.get(*s).len()).sum();
    if n_scenarios == 0 {
        bail!(
            "no scenarios: {} trajectories imported, but no {}-step window kept a vehicle (see \
             the scenario pipeline counts above); nothing was written",
            report_imported,
            job.pipeline.steps
        );
    }
    let scenarios = Split::ALL
        .iter()
        .map(|s| (s.name().to_string(), all.get(*s).len()))
        .collect();
    for s in Split::ALL {
        println!(
            "  {:<26}{:>10}",
            format!("{} scenarios", s.name()),
            all.get(s).len()
        );
    }
    let mut report = ImportReport {
        import: total_import,
        filters,
        scenarios,
        shards: vec![],
        pipeline: pcfg,
        split: scfg,
    };
    let mut shards = 0;
    replace_dataset(&job.out, |tmp| {
        let mut paths = write_splits(tmp, &all, job.per_shard)?;
        shards = paths.len();
        report.shards = paths
            .iter()
            .filter_map(|p| p.file_name())
            .map(|n| job.out.join(n).display().to_string())
            .collect();
        let summary = tmp.join("summary.json");
        io::write_atomic(&summary, serde_json::to_string_pretty(&report)?.as_bytes())?;
        paths.push(summary);
        Ok(paths)
    })?;
    println!(
        "wrote {shards} shard files and {} to {}",
        job.out.join("summary.json").display(),
        job.out.display()
    );
    Ok(())
}

#[derive(Serialize)]
struct StatsReport {
    files: usize,
    scenarios: usize,
    mean_vehicles: f64,
    max_vehicles: usize,
    valid_states: usize,
    mean_speed: f64,
    max_speed: f64,
    speed_p10: f64,
    speed_p50: f64,
    speed_p90: f64,
    fraction_below_3_mps: f64,
    dt_min: f64,
    dt_max: f64,
    plots: Vec<String>,
}

fn stats(a: StatsArgs) -> Result<()> {
    let files = io::scenario_files(&a.inputs)?;
    let mut st = DatasetStats::default();
    let mut points: Vec<(f64, f64, f64)> = Vec::new();
    let mut drawn = 0usize;
    for f in &files {
        let (reader, _) = io::open_scenarios(f)?;
        for s in reader {
            let s = s?;
            st.add(&s);
            for t in &s.tracks {
                if drawn >= a.max_tracks {
                    break;
                }
                drawn += 1;
                points.extend(shifted_trajectory(t).into_iter().step_by(2));
            }
        }
    }
    if st.scenarios == 0 {
        bail!("no scenarios in {:?}", a.inputs);
    }
    let dir = a.plots.clone().unwrap_or_else(|| {
        let first = &a.inputs[0];
        if first.is_dir() {
            first.join("stats")
        } else {
            first.parent().unwrap_or(Path::new(".")).join("stats")
        }
    });
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let veh: Vec<(f64, f64, f64)> = st
        .vehicles_per_scenario
        .iter()
        .enumerate()
        .filter(|(n, _)| *n > 0)
        .map(|(n, &c)| (n as f64 - 0.4, n as f64 + 0.4, c as f64))
        .collect();
    let p_veh = dir.join("vehicles_per_scenario.png");
    plots::bar_chart(
        &p_veh,
        (800, 500),
        &Labels {
            title: "Vehicles per scenario",
            x: "vehicles",
            y: "scenarios",
        },
        &veh,
    )?;
    let total = st.valid_states.max(1) as f64;
    let bw = stopgo_core::data::stats::SPEED_BIN;
    let speeds: Vec<(f64, f64, f64)> = st
        .speed_bins
        .iter()
        .enumerate()
        .map(|(i, &c)| (i as f64 * bw, (i + 1) as f64 * bw, c as f64 / total / bw))
        .collect();
    let p_speed = dir.join("speed_distribution.png");
    plots::bar_chart(
        &p_speed,
        (800, 500),
        &Labels {
            title: "Speed distribution",
            x: "speed (m/s)",
            y: "density (1/(m/s))",
        },
        &speeds,
    )?;
    let p_traj = dir.join("trajectories.png");
    plots::speed_scatter(
        &p_traj,
        (1000, 600),
        &Labels {
            title: "Trajectories from the origin",
            x: "along the direction of travel (m)",
            y: "to the left (m)",
        },
        &points,
        &Scatter {
            vmax: 35.0,
            ..Default::default()
        },
    )?;
    let report = StatsReport {
        files: files.len(),
        scenarios: st.scenarios,
        mean_vehicles: st.mean_vehicles(),
        max_vehicles: st.vehicles_per_scenario.len().saturating_sub(1),
        valid_states: st.valid_states,
        mean_speed: st.mean_speed(),
        max_speed: st.speed_max,
        speed_p10: st.speed_quantile(0.1),
        speed_p50: st.speed_quantile(0.5),
        speed_p90: st.speed_quantile(0.9),
        fraction_below_3_mps: st.fraction_below(3.0),
        dt_min: st.dt_min,
        dt_max: st.dt_max,
        plots: [p_veh, p_speed, p_traj]
            .iter()
            .map(|p| p.display().to_string())
            .collect(),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{} scenarios in {} files", report.scenarios, report.files);
        println!(
            "  vehicles per scenario  mean {:.1}, max {}",
            report.mean_vehicles, report.max_vehicles
        );
        println!(
            "  speed                  mean {:.2} m/s, p10 {:.1}, p50 {:.1}, p90 {:.1}, max {:.1}",
            report.mean_speed,
            report.speed_p10,
            report.speed_p50,
            report.speed_p90,
            report.max_speed
        );
        println!(
            "  below 3 m/s            {:.1} %",
            100.0 * report.fraction_below_3_mps
        );
        println!(
            "  step                   {:.3}–{:.3} s",
            report.dt_min, report.dt_max
        );
        for p in &report.plots {
            println!("  wrote {p}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_typed_import_defaults_are_the_command_lines() {
        let words = ["data", "import-i24", "a.json", "--out", "o"];
        let crate::Command::Data(Args {
            command: DataCommand::ImportI24(a),
        }) = crate::parse_words(&words)
        else {
            unreachable!()
        };
        assert_eq!(a.import(), Import::new(vec!["a.json".into()], "o".into()));
    }
}
