//! `stopgo data compare`: driving-behaviour and track-noise statistics of several datasets side
//! by side (real I-24 trajectories, the built-in truth, its ψ observation), as a markdown table,
//! JSON and one PNG histogram per quantity.

use crate::plots::{self, Labels};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use stopgo_core::Scenario;
use stopgo_core::data::PipelineConfig;
use stopgo_core::data::build_scenarios;
use stopgo_core::data::driving_stats::{DrivingStats, DrivingStatsConfig, QUANTITIES, StatRow};
use stopgo_core::data::i24::{ImportConfig, import_i24_file};
use stopgo_core::io;

/// Compare driving statistics of datasets: speed, acceleration, jerk, yaw rate, time headway,
/// standstill gap, lane-change rate, platoon speed spread and track noise (residual from a
/// smooth fit).
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Datasets as LABEL=PATH[,PATH...]: scenario TFRecord files or folders, or I-24 MOTION
    /// JSON files (imported on the fly, every time block), e.g.
    /// `real=../shared/data/i24/REC_ii_Bhat.json truth=data/test.tfrecord-00000-of-00001`.
    #[arg(required = true)]
    pub datasets: Vec<String>,
    /// Folder for driving_stats.md/json and the histograms.
    #[arg(long, default_value = "out/driving_stats")]
    pub out: PathBuf,
    /// Scenarios read per dataset at most.
    #[arg(long, default_value_t = 600)]
    pub max_scenarios: usize,
    /// Lane width for lane membership and lane changes, metres.
    #[arg(long, default_value_t = 3.66)]
    pub lane_width: f64,
}

/// One dataset's statistics.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Column {
    pub label: String,
    pub scenarios: usize,
    pub vehicles: usize,
    pub mean_speed_mps: f64,
    pub share_below_3mps: f64,
    pub rows: Vec<StatRow>,
    #[serde(skip)]
    pub stats: DrivingStats,
}

/// Reads scenarios from TFRecords or I-24 JSON.
pub fn load(paths: &[PathBuf], limit: usize, lane_width: f64) -> Result<Vec<Scenario>> {
    let mut out = Vec::new();
    for p in paths {
        let name = p.to_string_lossy();
        if name.ends_with(".json") || name.ends_with(".json.gz") {
            let (sets, _) = import_i24_file(p, &ImportConfig::default(), &mut |_, _| {})
                .with_context(|| format!("importing {}", p.display()))?;
            let cfg = PipelineConfig {
                lane_width,
                ..PipelineConfig::default()
            };
            for set in &sets {
                out.extend(build_scenarios(set, &cfg).0);
            }
        } else {
            for f in io::scenario_files(std::slice::from_ref(p))? {
                for s in io::open_scenarios(&f)?.0 {
                    if out.len() >= limit {
                        break;
                    }
                    out.push(s?);
                }
            }
        }
        if out.len() >= limit {
            out.truncate(limit);
            break;
        }
    }
    Ok(out)
}

/// Statistics of one labelled dataset.
pub fn column(label: &str, scenarios: &[Scenario], lane_width: f64) -> Column {
    let cfg = DrivingStatsConfig {
        lane_width_m: lane_width,
        ..DrivingStatsConfig::default()
    };
    let mut st = DrivingStats::new();
    for s in scenarios {
        st.add(s, &cfg);
    }
    Column {
        label: label.to_string(),
        scenarios: st.scenarios,
        vehicles: st.vehicles,
        mean_speed_mps: st.mean_speed(),
        share_below_3mps: st.share_below_3mps(),
        rows: st.table_rows(),
        stats: st,
    }
}

fn fmt(v: f64) -> String {
    if !v.is_finite() {
        "–".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// The side-by-side table: one row per quantity, `p50 / p90 / p99` per dataset.
pub fn markdown(cols: &[Column]) -> String {
    let mut md = String::from("| quantity |");
    for c in cols {
        md.push_str(&format!(" {} ({} scenarios) |", c.label, c.scenarios));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(cols.len()));
    md.push('\n');
    md.push_str("| mean speed (m/s), share below 3 m/s |");
    for c in cols {
        md.push_str(&format!(
            " {} , {:.1} % |",
            fmt(c.mean_speed_mps),
            100.0 * c.share_below_3mps
        ));
    }
    md.push('\n');
    let n = cols.first().map_or(0, |c| c.rows.len());
    for i in 0..n {
        let r0 = &cols[0].rows[i];
        if r0.key == "lane_change_rate" {
            md.push_str(&format!("| {} ({}) |", r0.description, r0.unit));
            for c in cols {
                md.push_str(&format!(
                    " {} ({} changes) |",
                    fmt(c.rows[i].mean),
                    c.rows[i].samples
                ));
            }
        } else {
            md.push_str(&format!(
                "| {} ({}), p50 / p90 / p99 |",
                r0.description, r0.unit
            ));
            for c in cols {
                let r = &c.rows[i];
                md.push_str(&format!(
                    " {} / {} / {} (n {}) |",
                    fmt(r.p50),
                    fmt(r.p90),
                    fmt(r.p99),
                    r.samples
                ));
            }
        }
        md.push('\n');
    }
    md
}

/// Histograms (density per quantity, every dataset on one chart).
pub fn histograms(cols: &[Column], dir: &Path) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for (key, desc, unit) in QUANTITIES {
        // Range up to the largest p99 so one outlier does not squash the rest.
        let hi = cols
            .iter()
            .filter_map(|c| c.stats.get(key))
            .map(|s| s.quantile(0.99))
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        if hi <= 0.0 {
            continue;
        }
        let bins = 60usize;
        let w = hi / bins as f64;
        let series: Vec<(String, Vec<(f64, f64)>)> = cols
            .iter()
            .filter_map(|c| c.stats.get(key).map(|s| (c, s)))
            .filter(|(_, s)| !s.is_empty())
            .map(|(c, s)| {
                let mut h = vec![0usize; bins];
                for &v in &s.0 {
                    let b = (f64::from(v) / w) as usize;
                    if b < bins {
                        h[b] += 1;
                    }
                }
                let n = s.len() as f64;
                let pts = h
                    .iter()
                    .enumerate()
                    .map(|(i, &k)| ((i as f64 + 0.5) * w, k as f64 / n / w))
                    .collect();
                (c.label.clone(), pts)
            })
            .collect();
        let path = dir.join(format!("{key}.png"));
        plots::line_chart(
            &path,
            (800, 500),
            &Labels {
                title: desc,
                x: unit,
                y: "density (log)",
            },
            &series,
            true,
        )?;
        paths.push(path);
    }
    Ok(paths)
}

pub fn run(a: Args) -> Result<()> {
    if !(a.lane_width.is_finite() && a.lane_width > 0.5) {
        bail!("--lane-width must be above 0.5 m, got {}", a.lane_width);
    }
    let mut cols = Vec::new();
    for spec in &a.datasets {
        let Some((label, paths)) = spec.split_once('=') else {
            bail!("dataset {spec:?}: expected LABEL=PATH[,PATH...]");
        };
        let paths: Vec<PathBuf> = paths.split(',').map(PathBuf::from).collect();
        let scenarios = load(&paths, a.max_scenarios, a.lane_width)?;
        if scenarios.is_empty() {
            bail!("dataset {label}: no scenarios in {paths:?}");
        }
        eprintln!("{label}: {} scenarios", scenarios.len());
        cols.push(column(label, &scenarios, a.lane_width));
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let md = markdown(&cols);
    std::fs::write(a.out.join("driving_stats.md"), &md)?;
    std::fs::write(
        a.out.join("driving_stats.json"),
        serde_json::to_string_pretty(&cols)?,
    )?;
    let plots = histograms(&cols, &a.out)?;
    println!("{md}");
    println!(
        "wrote {} (+ .json, {} histograms)",
        a.out.join("driving_stats.md").display(),
        plots.len()
    );
    Ok(())
}
