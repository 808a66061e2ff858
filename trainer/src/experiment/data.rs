//! An experiment's data folder: the built-in or user data prepared into split shards, and the
//! record of how it was made (so a rerun with the same settings keeps it).

use super::Experiment;
use crate::data::{Import, import_i24};
use crate::data_synth::{Synth, synthesize};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use stopgo_core::data::SplitFiles;
use stopgo_core::io;

/// What the data of `exp` is made from: source, hours, seed and noise.
fn data_key(exp: &Experiment) -> serde_json::Value {
    serde_json::json!({
        "data": exp.data, "hours": exp.plan.synth_hours, "seed": exp.seed, "noise": exp.noise,
    })
}

const DATA_KEY_FILE: &str = "demo_data.json";

/// Whether `exp`'s data folder holds data made the way `exp` makes it (recorded by
/// [`record_data_key`] after it was made).
pub(crate) fn data_is_current(exp: &Experiment) -> bool {
    std::fs::read_to_string(exp.data_dir().join(DATA_KEY_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|k| k == data_key(exp))
}

/// Drops the record of how `exp`'s data folder was made (before it is remade).
pub(crate) fn forget_data_key(exp: &Experiment) -> Result<()> {
    let path = exp.data_dir().join(DATA_KEY_FILE);
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", path.display()))
        }
        _ => Ok(()),
    }
}

/// Records how `exp`'s data folder was made, once it is complete.
pub(crate) fn record_data_key(exp: &Experiment) -> Result<()> {
    let path = exp.data_dir().join(DATA_KEY_FILE);
    std::fs::write(&path, data_key(exp).to_string())
        .with_context(|| format!("writing {}", path.display()))
}

/// The shards of `dir` by split ([`SplitFiles`]); the demo needs training and test shards.
pub fn split_files(dir: &Path) -> Result<SplitFiles> {
    let s = SplitFiles::in_dir(dir)?;
    if s.training().is_empty() || s.test.is_empty() {
        bail!(
            "{} needs train* and test* shards (found {} train, {} val, {} test)",
            dir.display(),
            s.training().len(),
            s.val.len(),
            s.test.len()
        );
    }
    Ok(s)
}

/// The experiment's data as split shards in `dir`: the built-in set generated, or the user's
/// data imported and split.
pub(crate) fn prepare_data(exp: &Experiment, dir: &Path) -> Result<()> {
    // the folder is being remade: it is no longer the data its old key names, even if this fails
    forget_data_key(exp)?;
    let plan = &exp.plan;
    if exp.data.is_empty() {
        let noise = stopgo_core::noise::NoiseConfig::preset(&exp.noise)?;
        let mut synth = Synth::new(dir.to_path_buf(), plan.synth_hours, exp.seed, noise);
        synth.quiet = true;
        return synthesize(&synth);
    }
    let mut json = Vec::new();
    let mut tfrecords = Vec::new();
    for p in &exp.data {
        let entries: Vec<PathBuf> = if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            v.sort();
            v
        } else {
            vec![p.clone()]
        };
        for e in entries {
            let name = e
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or("")
                .to_string();
            if name.ends_with(".json") || name.ends_with(".json.gz") {
                json.push(e);
            } else if name.contains(".tfrecord") {
                tfrecords.push(e);
            }
        }
    }
    if !json.is_empty() {
        // I-24 MOTION JSON: import into scenario shards next to `dir`, then split those like
        // user TFRecords (one recording gives one shard, so 80/10/10 in time order).
        let staging = dir.with_extension("imported");
        let mut import = Import::new(json, staging.clone());
        import.overwrite = true;
        import_i24(&import)?;
        tfrecords.extend(io::scenario_files(std::slice::from_ref(&staging))?);
    }
    if tfrecords.is_empty() {
        bail!("--data names no I-24 JSON or scenario TFRecord files");
    }
    std::fs::create_dir_all(dir)?;
    let named = SplitFiles::group(tfrecords.iter().cloned());
    if !named.train.is_empty() && !named.test.is_empty() {
        for f in &tfrecords {
            let target = dir.join(f.file_name().context("file name")?);
            std::fs::copy(f, &target).with_context(|| format!("copying {}", f.display()))?;
        }
        return Ok(());
    }
    // No split names: 80 / 10 / 10 in file order.
    let mut all = Vec::new();
    for f in &tfrecords {
        all.extend(io::read_scenarios(f)?);
    }
    if all.len() < 3 {
        bail!(
            "--data holds {} scenarios; at least 3 are needed for train/val/test",
            all.len()
        );
    }
    let n = all.len();
    let (a_end, b_end) = ((n * 8 / 10).max(1), (n * 9 / 10).max(2));
    io::write_scenarios(&dir.join("train.tfrecord"), &all[..a_end])?;
    io::write_scenarios(&dir.join("val.tfrecord"), &all[a_end..b_end])?;
    io::write_scenarios(&dir.join("test.tfrecord"), &all[b_end..])?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Plan;

    /// The data key says a folder is current only between a completed make and the next remake.
    #[test]
    fn the_data_key_is_dropped_when_the_folder_is_remade() {
        let out = std::env::temp_dir().join(format!("stopgo-data-key-{}", std::process::id()));
        let exp = Experiment {
            out: out.clone(),
            data: vec![out.join("missing.tfrecord")],
            noise: "i24-like".into(),
            seed: 7,
            rollouts: 2,
            quiet: true,
            plan: Plan::new(0.02, false, None).unwrap(),
        };
        std::fs::create_dir_all(exp.data_dir()).unwrap();
        assert!(!data_is_current(&exp));
        record_data_key(&exp).unwrap();
        assert!(data_is_current(&exp));
        // a remake that fails (here: the user file does not exist) leaves the folder not current
        assert!(prepare_data(&exp, &exp.data_dir()).is_err());
        assert!(!data_is_current(&exp));
        std::fs::remove_dir_all(&out).ok();
    }
}
