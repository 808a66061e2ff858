//! The demo's data: the built-in or user data prepared into split shards, the test sample,
//! the observed and real test targets, the run's vocabulary.

use super::*;
use crate::data::{Import, import_i24};
use crate::data_synth::{Synth, synthesize};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use stopgo_core::Scenario;
use stopgo_core::data::SplitFiles;
use stopgo_core::io;
use stopgo_core::rollout::{self};
use stopgo_core::tokenizer::{MotionVocab, VocabConfig};

/// `DATA/observed/test*`: the noisy observation of the test split, when the data has one.
pub(crate) fn observed_test_files(data_dir: &Path) -> Result<Vec<PathBuf>> {
    let dir = data_dir.join("observed");
    if !dir.is_dir() {
        return Ok(vec![]);
    }
    Ok(SplitFiles::in_dir(&dir)?.test)
}

/// Observed scenarios as a scorer sees them: evaluated objects (SDC, tracks to predict) that
/// the observation lost at the current step cannot be simulated, so they are left out, and a
/// scenario with none left is skipped. Returns the scenarios and the objects left out.
pub(crate) fn evaluable_in_observation(scenarios: Vec<Scenario>) -> (Vec<Scenario>, usize) {
    let mut dropped = 0;
    let kept = scenarios
        .into_iter()
        .filter_map(|mut s| {
            let now = s.current_index;
            let seen = |s: &Scenario, i: usize| {
                s.tracks
                    .get(i)
                    .is_some_and(|t| t.valid_state(now).is_some())
            };
            if let Some(i) = s.sdc_track_index
                && !seen(&s, i)
            {
                s.sdc_track_index = None;
                dropped += 1;
            }
            let before = s.tracks_to_predict.len();
            let keep: Vec<_> = s
                .tracks_to_predict
                .iter()
                .filter(|r| seen(&s, r.track_index))
                .cloned()
                .collect();
            s.tracks_to_predict = keep;
            dropped += before - s.tracks_to_predict.len();
            (!s.evaluated_object_ids().is_empty()).then_some(s)
        })
        .collect();
    (kept, dropped)
}

/// The motion vocabulary `stopgo train` would build from the same training scenarios.
pub(crate) fn build_vocab(train: &[PathBuf], limit: Option<usize>, out: &Path) -> Result<PathBuf> {
    let scenarios = read_limited(train, limit)?;
    let vocab = MotionVocab::build(&scenarios, &VocabConfig::default())
        .context("building the motion vocabulary")?;
    let file = out.join("vocab.json");
    vocab.save(&file)?;
    Ok(file)
}

/// Scenario files of `--real-test`: I-24 MOTION JSON imported into `OUT/real_i24/` (all its
/// shards, whatever split they were given), TFRecord files or folders as they are.
pub(crate) fn prepare_real_test(a: &Args, out: &Path) -> Result<Vec<PathBuf>> {
    let (json, other): (Vec<&PathBuf>, Vec<&PathBuf>) = a.real_test.iter().partition(|p| {
        let n = p.to_string_lossy();
        n.ends_with(".json") || n.ends_with(".json.gz")
    });
    let mut files = if other.is_empty() {
        vec![]
    } else {
        io::scenario_files(&other.into_iter().cloned().collect::<Vec<_>>())?
    };
    if !json.is_empty() {
        let dir = out.join("real_i24");
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("clearing {}", dir.display()))?;
        }
        import_i24(&Import::new(
            json.into_iter().cloned().collect(),
            dir.clone(),
        ))?;
        files.extend(io::scenario_files(&[dir])?);
    }
    Ok(files)
}

/// Scenarios in `files`.
pub(crate) fn count_scenarios(files: &[PathBuf]) -> Result<usize> {
    let mut n = 0;
    for f in files {
        for s in io::open_scenarios(f)?.0 {
            s.with_context(|| format!("reading {}", f.display()))?;
            n += 1;
        }
    }
    Ok(n)
}

/// A seeded uniform sample of `limit` scenarios over all of `files` (reservoir sampling, so
/// only the sample is held), in file order; every scenario when `limit` is `None`.
pub(crate) fn sample_scenarios(
    files: &[PathBuf],
    limit: Option<usize>,
    seed: u64,
) -> Result<Vec<Scenario>> {
    let Some(n) = limit else {
        return read_limited(files, None);
    };
    let mut kept: Vec<(usize, Scenario)> = Vec::with_capacity(n);
    let mut i = 0usize;
    for f in files {
        for s in io::open_scenarios(f)?.0 {
            let s = s.with_context(|| format!("reading {}", f.display()))?;
            if kept.len() < n {
                kept.push((i, s));
            } else {
                let j = (rollout::rollout_seed(seed, i) % (i as u64 + 1)) as usize;
                if j < n {
                    kept[j] = (i, s);
                }
            }
            i += 1;
        }
    }
    kept.sort_by_key(|(k, _)| *k);
    Ok(kept.into_iter().map(|(_, s)| s).collect())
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

pub(crate) fn read_limited(files: &[PathBuf], limit: Option<usize>) -> Result<Vec<Scenario>> {
    let mut out = Vec::new();
    for f in files {
        for s in io::open_scenarios(f)?.0 {
            if limit.is_some_and(|l| out.len() >= l) {
                return Ok(out);
            }
            out.push(s?);
        }
    }
    Ok(out)
}

/// The experiment's data as split shards in `dir`: the built-in set generated, or the user's
/// data imported and split.
pub(crate) fn prepare_data(exp: &Experiment, dir: &Path) -> Result<()> {
    // the folder is being remade: it is no longer the data its old key names, even if this fails
    super::forget_data_key(exp)?;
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
