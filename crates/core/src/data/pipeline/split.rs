//! Train / val / test by absolute time: blocks of time go to one split as a whole.

use super::{FilterSummary, PipelineConfig, build_scenarios_with};
use crate::scenario::{STEP_SECONDS, Scenario, TrajectorySet};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Dataset split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// File-name prefix: `train`, `val`, `test`.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// The split of a shard by its file-name prefix (`train*`, `val*`, `test*`), as
    /// [`super::write_shards`] names them; `None` for other names.
    pub fn of_file_name(name: &str) -> Option<Split> {
        Split::ALL.into_iter().find(|s| name.starts_with(s.name()))
    }

    /// [`Split::of_file_name`] of a path's file name.
    pub fn of_path(path: &Path) -> Option<Split> {
        Split::of_file_name(path.file_name()?.to_str()?)
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Shard files grouped by the split their names give ([`Split::of_path`]): the one rule the
/// demo, `stopgo train` and the sweep find their shards by.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SplitFiles {
    pub train: Vec<PathBuf>,
    pub val: Vec<PathBuf>,
    pub test: Vec<PathBuf>,
    /// Files named for no split.
    pub unnamed: Vec<PathBuf>,
}

impl SplitFiles {
    /// `files` by split, each group in the given order.
    pub fn group(files: impl IntoIterator<Item = PathBuf>) -> Self {
        let mut s = SplitFiles::default();
        for f in files {
            match Split::of_path(&f) {
                Some(Split::Train) => s.train.push(f),
                Some(Split::Val) => s.val.push(f),
                Some(Split::Test) => s.test.push(f),
                None => s.unnamed.push(f),
            }
        }
        s
    }

    /// The scenario shards of `dir` ([`crate::io::scenario_files`], sorted by name), grouped.
    pub fn in_dir(dir: &Path) -> crate::Result<Self> {
        Ok(Self::group(crate::io::scenario_files(
            &[dir.to_path_buf()],
        )?))
    }

    /// The shards to train on: the `train*` ones, or where there are none, every shard named
    /// for no split; never a `val*` or `test*` shard.
    pub fn training(&self) -> &[PathBuf] {
        if self.train.is_empty() {
            &self.unnamed
        } else {
            &self.train
        }
    }

    /// Whether no file was found at all.
    pub fn is_empty(&self) -> bool {
        self.train.is_empty()
            && self.val.is_empty()
            && self.test.is_empty()
            && self.unnamed.is_empty()
    }
}

/// How time is divided among the splits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitConfig {
    /// Shares of train, val and test (normalised; realised in tenths).
    pub fractions: [f64; 3],
    /// Seconds of absolute time per block; each block goes to one split as a whole.
    pub block_seconds: f64,
    /// Seeds the order of the splits inside each cycle of ten blocks.
    pub offset: f64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig {
            fractions: [0.8, 0.1, 0.1],
            block_seconds: 60.0,
            offset: 0.0,
        }
    }
}

/// Blocks per interleaving cycle: every ten consecutive blocks hold each split's share.
pub const SPLIT_CYCLE_BLOCKS: usize = 10;

impl SplitConfig {
    /// Blocks of each split per cycle (largest remainder of the shares in tenths).
    pub fn blocks_per_cycle(&self) -> [usize; 3] {
        let total: f64 = self.fractions.iter().map(|f| f.max(0.0)).sum();
        if !(total > 0.0 && total.is_finite()) {
            return [SPLIT_CYCLE_BLOCKS, 0, 0];
        }
        let c = SPLIT_CYCLE_BLOCKS as f64;
        let exact: Vec<f64> = self
            .fractions
            .iter()
            .map(|f| f.max(0.0) / total * c)
            .collect();
        let mut n: [usize; 3] = [0, 1, 2].map(|i| exact[i].floor() as usize);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| {
            (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor()))
        });
        let mut k = 0;
        while n.iter().sum::<usize>() < SPLIT_CYCLE_BLOCKS {
            n[order[k % 3]] += 1;
            k += 1;
        }
        n
    }

    /// The split of absolute time block `block`: blocks come in cycles of ten consecutive
    /// blocks holding each split's share, in a seeded order per cycle, so every split sees
    /// the whole period (free flow and congestion alike) and stays separated in time.
    pub fn split_of_block(&self, block: i64) -> Split {
        let counts = self.blocks_per_cycle();
        let mut slots: Vec<Split> = Vec::with_capacity(SPLIT_CYCLE_BLOCKS);
        for (split, n) in Split::ALL.iter().zip(counts) {
            slots.extend(std::iter::repeat_n(*split, n));
        }
        let cycle = block.div_euclid(SPLIT_CYCLE_BLOCKS as i64);
        let pos = block.rem_euclid(SPLIT_CYCLE_BLOCKS as i64) as usize;
        let mut h = crate::rng::mix64(self.offset.to_bits() ^ crate::rng::mix64(cycle as u64));
        for i in (1..slots.len()).rev() {
            h = crate::rng::mix64(h);
            slots.swap(i, (h % (i as u64 + 1)) as usize);
        }
        slots[pos]
    }
}

/// Step ranges of `set` per split: consecutive time blocks (in absolute time, so sets of the
/// same hours agree) with the same split are merged. Windows placed inside one range never
/// share a time step with a window of another split.
pub fn split_by_time(set: &TrajectorySet, cfg: &SplitConfig) -> Vec<(Split, Range<usize>)> {
    let end = set.end_step();
    let b = cfg.block_seconds.max(STEP_SECONDS);
    let mut out: Vec<(Split, Range<usize>)> = Vec::new();
    let mut step = 0usize;
    while step < end {
        let t = set.start_time + step as f64 * STEP_SECONDS;
        let block = (t / b + 1e-9).floor() as i64;
        let next_t = (block + 1) as f64 * b;
        let next = (((next_t - set.start_time) / STEP_SECONDS) - 1e-6)
            .ceil()
            .max(step as f64 + 1.0) as usize;
        let next = next.min(end);
        let split = cfg.split_of_block(block);
        match out.last_mut() {
            Some((s, r)) if *s == split && r.end == step => r.end = next,
            _ => out.push((split, step..next)),
        }
        step = next;
    }
    out
}

/// Scenarios of each split.
#[derive(Debug, Clone, Default)]
pub struct SplitScenarios {
    pub train: Vec<Scenario>,
    pub val: Vec<Scenario>,
    pub test: Vec<Scenario>,
}

impl SplitScenarios {
    pub fn get(&self, s: Split) -> &[Scenario] {
        match s {
            Split::Train => &self.train,
            Split::Val => &self.val,
            Split::Test => &self.test,
        }
    }

    pub fn get_mut(&mut self, s: Split) -> &mut Vec<Scenario> {
        match s {
            Split::Train => &mut self.train,
            Split::Val => &mut self.val,
            Split::Test => &mut self.test,
        }
    }
}

/// Runs the pipeline separately inside each split's time ranges.
pub fn build_split_scenarios(
    set: &TrajectorySet,
    cfg: &PipelineConfig,
    split: &SplitConfig,
) -> (SplitScenarios, FilterSummary) {
    let mut out = SplitScenarios::default();
    let mut total = FilterSummary::default();
    let mut first = true;
    for (s, range) in split_by_time(set, split) {
        let c = PipelineConfig {
            step_range: Some(range),
            ..cfg.clone()
        };
        let part = build_scenarios_with(set, &c, &mut |sc| out.get_mut(s).push(sc));
        if first {
            total.merge(&part);
            first = false;
        } else {
            // Track filters ran again on the same tracks: count them once.
            let windows_only = FilterSummary {
                windows: part.windows,
                empty_windows: part.empty_windows,
                overlapping: part.overlapping,
                small_groups: part.small_groups,
                scenarios: part.scenarios,
                vehicles_kept: part.vehicles_kept,
                tracks_to_predict: part.tracks_to_predict,
                valid_states: part.valid_states,
                ..Default::default()
            };
            total.merge(&windows_only);
        }
    }
    if first {
        total.tracks_in = set.tracks.len();
    }
    (out, total)
}
