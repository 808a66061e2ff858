//! The demo's data beyond the experiment's shards: the observed and real test targets, the
//! run's vocabulary.

use super::*;
use crate::data::{Import, import_i24};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use stopgo_core::Scenario;
use stopgo_core::data::SplitFiles;
use stopgo_core::io;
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
