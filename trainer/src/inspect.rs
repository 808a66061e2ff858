//! `stopgo inspect FILE...`

use crate::progress;
use anyhow::Result;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use stopgo_core::io;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TFRecord files (plain or .gz) or directories of them.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print one JSON document on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// List every scenario id (the table otherwise shows the first few).
    #[arg(long)]
    all_ids: bool,
}

#[derive(Serialize, Default)]
struct FileReport {
    file: String,
    bytes: u64,
    scenarios: usize,
    ids: Vec<String>,
    steps: BTreeMap<usize, usize>,
    current_index: BTreeMap<usize, usize>,
    tracks_by_type: BTreeMap<String, usize>,
    map_features_by_type: BTreeMap<String, usize>,
    duration_s_total: f64,
    duration_s_min: Option<f64>,
    duration_s_max: Option<f64>,
    /// First bad record, if any; the counts above cover the records before it.
    error: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    let files = io::scenario_files(&args.files)?;
    let mut reports = Vec::new();
    for f in &files {
        reports.push(inspect_file(f)?);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    } else {
        for r in &reports {
            print_report(r, args.all_ids);
        }
    }
    if reports.iter().any(|r| r.error.is_some()) {
        anyhow::bail!("some files have bad records (see above)");
    }
    Ok(())
}

fn inspect_file(path: &std::path::Path) -> Result<FileReport> {
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let (reader, counter) = io::open_scenarios(path)?;
    let pb = progress::bytes(bytes, "reading");
    if bytes < 50_000_000 {
        pb.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut r = FileReport {
        file: path.display().to_string(),
        bytes,
        ..Default::default()
    };
    for s in reader {
        pb.set_position(counter.get());
        let s = match s {
            Ok(s) => s,
            Err(e) => {
                r.error = Some(e.to_string());
                break;
            }
        };
        r.scenarios += 1;
        r.ids.push(s.id.clone());
        *r.steps.entry(s.num_steps()).or_default() += 1;
        *r.current_index.entry(s.current_index).or_default() += 1;
        for (t, n) in s.tracks_by_type() {
            *r.tracks_by_type.entry(t.name().to_string()).or_default() += n;
        }
        for (k, n) in s.map_features_by_kind() {
            *r.map_features_by_type.entry(k.to_string()).or_default() += n;
        }
        let d = s.duration();
        r.duration_s_total += d;
        r.duration_s_min = Some(r.duration_s_min.map_or(d, |m: f64| m.min(d)));
        r.duration_s_max = Some(r.duration_s_max.map_or(d, |m: f64| m.max(d)));
    }
    pb.finish_and_clear();
    Ok(r)
}

fn fmt_counts<K: std::fmt::Display>(m: &BTreeMap<K, usize>) -> String {
    if m.is_empty() {
        return "-".into();
    }
    m.iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn print_report(r: &FileReport, all_ids: bool) {
    println!("{} ({} bytes)", r.file, r.bytes);
    println!("  scenarios      {}", r.scenarios);
    let shown: Vec<&str> = if all_ids {
        r.ids.iter().map(String::as_str).collect()
    } else {
        r.ids.iter().take(5).map(String::as_str).collect()
    };
    let more = r.ids.len().saturating_sub(shown.len());
    let suffix = if more > 0 {
        format!(" … (+{more}, --all-ids)")
    } else {
        String::new()
    };
    println!("  ids            {}{suffix}", shown.join(", "));
    println!("  steps          {}", fmt_counts(&r.steps));
    println!("  current index  {}", fmt_counts(&r.current_index));
    println!("  tracks         {}", fmt_counts(&r.tracks_by_type));
    println!("  map features   {}", fmt_counts(&r.map_features_by_type));
    if let (Some(lo), Some(hi)) = (r.duration_s_min, r.duration_s_max) {
        println!(
            "  duration       {:.1} s total ({lo:.2}–{hi:.2} s per scenario)",
            r.duration_s_total
        );
    }
    if let Some(e) = &r.error {
        println!("  ERROR          {e}");
    }
}
