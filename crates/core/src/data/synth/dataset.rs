//! The built-in dataset end to end: simulate, split in time, corrupt train/val with ψ, keep test
//! clean, cut scenarios with the I24-MSD pipeline and write TFRecord shards plus `summary.json`.
//! Shards are written chunk by chunk, so memory stays bounded for long runs.

use super::{Incidents, SynthConfig, SynthOutcome, run};
use crate::data::pipeline::{
    FilterSummary, PipelineConfig, Split, SplitConfig, build_scenarios_with, split_by_time,
};
use crate::data::waves::{WaveConfig, WaveSpeed, wave_speed};
use crate::error::{Error, Result};
use crate::io::tfrecord::RecordWriter;
use crate::noise::{NoiseConfig, apply_to_set};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Options of [`generate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    pub synth: SynthConfig,
    /// ψ for train and val, and for the observed copy of test (`observed/`); `test*` stays
    /// clean.
    pub noise: NoiseConfig,
    pub pipeline: PipelineConfig,
    pub split: SplitConfig,
    /// Scenarios per shard file.
    pub per_shard: usize,
}

impl DatasetConfig {
    /// The I-24-like default for `hours` of recorded traffic.
    pub fn i24(seed: u64, hours: f64, noise: NoiseConfig) -> Self {
        let synth = SynthConfig::i24(seed, hours);
        DatasetConfig {
            pipeline: PipelineConfig {
                lane_width: synth.road.lane_width,
                ..PipelineConfig::default()
            },
            split: SplitConfig::default(),
            synth,
            noise,
            per_shard: 500,
        }
    }
}

/// Counts per split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SplitCounts {
    pub scenarios: usize,
    pub shards: usize,
    /// Seconds of recorded time assigned to the split.
    pub seconds: f64,
    pub noisy: bool,
    /// Mean speed of the clean truth in the split's time, m/s.
    #[serde(default)]
    pub mean_speed_mps: f64,
    /// Share of the truth's states below 3 m/s.
    #[serde(default)]
    pub share_below_3mps: f64,
    /// Speed distribution of the truth's states: 10th, 50th and 90th percentile, m/s
    /// (0.5 m/s resolution).
    #[serde(default)]
    pub speed_p10_p50_p90_mps: [f64; 3],
}

/// Speeds in 0.5 m/s bins; quantiles at the bin's upper edge.
#[derive(Debug, Clone, Default)]
struct SpeedHistogram(Vec<usize>);

impl SpeedHistogram {
    const BIN: f64 = 0.5;

    fn add(&mut self, v: f64) {
        let b = (v.max(0.0) / Self::BIN) as usize;
        if b < 200 {
            if self.0.len() <= b {
                self.0.resize(b + 1, 0);
            }
            self.0[b] += 1;
        }
    }

    fn quantile(&self, q: f64) -> f64 {
        let total: usize = self.0.iter().sum();
        let target = ((q * total as f64).ceil() as usize).max(1);
        let mut seen = 0;
        for (i, n) in self.0.iter().enumerate() {
            seen += n;
            if seen >= target {
                return (i + 1) as f64 * Self::BIN;
            }
        }
        self.0.len() as f64 * Self::BIN
    }

    fn p10_p50_p90(&self) -> [f64; 3] {
        [0.1, 0.5, 0.9].map(|q| self.quantile(q))
    }
}

/// Folder (inside the dataset folder) of the test split as the noisy observation ψ gives.
pub const OBSERVED_TEST_DIR: &str = "observed";

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    pub seed: u64,
    pub hours: f64,
    pub splits: BTreeMap<String, SplitCounts>,
    /// Distinct simulated vehicles.
    pub vehicles: usize,
    /// Mean speed over all simulated samples, m/s.
    pub mean_speed_mps: f64,
    /// Share of simulated samples below 3 m/s.
    pub share_below_3mps: f64,
    /// Measured upstream speed of stop-and-go waves (None when no waves were found).
    pub wave_speed: Option<WaveSpeed>,
    /// Pipeline filter counts, all splits together.
    pub filters: FilterSummary,
    pub noise: NoiseConfig,
    /// Wall-clock seconds the generation took.
    pub generation_seconds: f64,
    /// Hard brakes the generator injected and their settings (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub incidents: Option<(u64, Incidents)>,
}

/// A shard writer that rolls over every `per_shard` scenarios; files get their final
/// `{split}.tfrecord-{i:05}-of-{n:05}` names once the total is known.
struct ShardSink {
    dir: PathBuf,
    split: Split,
    per_shard: usize,
    current: Option<(RecordWriter<BufWriter<File>>, PathBuf)>,
    done: Vec<PathBuf>,
    count: usize,
}

impl ShardSink {
    fn new(dir: &Path, split: Split, per_shard: usize) -> Self {
        ShardSink {
            dir: dir.to_path_buf(),
            split,
            per_shard: per_shard.max(1),
            current: None,
            done: Vec::new(),
            count: 0,
        }
    }

    fn push(&mut self, payload: &[u8]) -> Result<()> {
        if self.current.is_none() {
            let path = self
                .dir
                .join(format!(".{}.part{:05}", self.split.name(), self.done.len()));
            let f = File::create(&path).map_err(|e| Error::io(&path, e))?;
            self.current = Some((RecordWriter::new(BufWriter::new(f)), path));
        }
        let (w, path) = self.current.as_mut().expect("opened above");
        w.write_record(payload)
            .map_err(|e| Error::io(path.as_path(), e))?;
        self.count += 1;
        if w.records() >= self.per_shard {
            self.close()?;
        }
        Ok(())
    }

    fn close(&mut self) -> Result<()> {
        if let Some((w, path)) = self.current.take() {
            let mut f = w.finish().map_err(|e| Error::io(&path, e))?;
            f.flush().map_err(|e| Error::io(&path, e))?;
            self.done.push(path);
        }
        Ok(())
    }

    /// Renames the parts to their final names; returns the shard count.
    fn finish(mut self) -> Result<usize> {
        self.close()?;
        let n = self.done.len();
        for (i, part) in self.done.iter().enumerate() {
            let name = format!("{}.tfrecord-{i:05}-of-{n:05}", self.split.name());
            let dst = self.dir.join(name);
            std::fs::rename(part, &dst).map_err(|e| Error::io(&dst, e))?;
        }
        Ok(n)
    }
}

/// Simulates, corrupts and writes the dataset into `dir`; `progress` gets 0..1.
/// Returns the summary (also written as `dir/summary.json`) and the run's speed field.
pub fn generate(
    cfg: &DatasetConfig,
    dir: &Path,
    progress: impl FnMut(f64),
) -> Result<(DatasetSummary, SynthOutcome)> {
    let started = std::time::Instant::now();
    cfg.noise.validate()?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut sinks: Vec<ShardSink> = Split::ALL
        .iter()
        .map(|&s| ShardSink::new(dir, s, cfg.per_shard))
        .collect();
    let mut seconds = [0.0f64; 3];
    let (mut speed_sum, mut speed_n, mut slow) = ([0.0f64; 3], [0usize; 3], [0usize; 3]);
    let mut hist: [SpeedHistogram; 3] = Default::default();
    let observed_dir = dir.join(OBSERVED_TEST_DIR);
    let mut observed = if cfg.noise.is_clean() {
        None
    } else {
        std::fs::create_dir_all(&observed_dir).map_err(|e| Error::io(&observed_dir, e))?;
        Some(ShardSink::new(&observed_dir, Split::Test, cfg.per_shard))
    };
    let mut filters = FilterSummary::default();
    let outcome = run(
        &cfg.synth,
        |chunk| {
            let clean = chunk.clean;
            let ranges = split_by_time(&clean, &cfg.split);
            let needs_noise = !cfg.noise.is_clean();
            let noisy = if needs_noise {
                Some(apply_to_set(
                    &clean,
                    &cfg.noise,
                    cfg.synth.seed ^ chunk.index as u64,
                )?)
            } else {
                None
            };
            for (split, range) in ranges {
                let k = split as usize;
                seconds[k] += range.len() as f64 * crate::scenario::STEP_SECONDS;
                for t in &clean.tracks {
                    for step in range.clone() {
                        if let Some(st) = t.state_at(step) {
                            let v = f64::from(st.speed());
                            speed_sum[k] += v;
                            speed_n[k] += 1;
                            slow[k] += usize::from(v < 3.0);
                            hist[k].add(v);
                        }
                    }
                }
                let source = match (split, &noisy) {
                    (Split::Test, _) | (_, None) => &clean,
                    (_, Some(n)) => n,
                };
                let pc = PipelineConfig {
                    step_range: Some(range.clone()),
                    ..cfg.pipeline.clone()
                };
                let mut failure = None;
                let sum = build_scenarios_with(source, &pc, &mut |scn| {
                    if failure.is_none() {
                        failure = sinks[k].push(&scn.encode()).err();
                    }
                });
                if let Some(e) = failure.take() {
                    return Err(e);
                }
                filters.merge(&sum);
                if let (Split::Test, Some(n), Some(sink)) = (split, &noisy, observed.as_mut()) {
                    let pc = PipelineConfig {
                        step_range: Some(range),
                        ..cfg.pipeline.clone()
                    };
                    build_scenarios_with(n, &pc, &mut |scn| {
                        if failure.is_none() {
                            failure = sink.push(&scn.encode()).err();
                        }
                    });
                    if let Some(e) = failure {
                        return Err(e);
                    }
                }
            }
            Ok(())
        },
        progress,
    )?;
    let mut splits = BTreeMap::new();
    let ratio = |a: f64, n: usize| if n > 0 { a / n as f64 } else { 0.0 };
    if let Some(sink) = observed {
        let scenarios = sink.count;
        let shards = sink.finish()?;
        let k = Split::Test as usize;
        splits.insert(
            format!("{OBSERVED_TEST_DIR}/test"),
            SplitCounts {
                scenarios,
                shards,
                seconds: seconds[k],
                noisy: true,
                mean_speed_mps: ratio(speed_sum[k], speed_n[k]),
                share_below_3mps: ratio(slow[k] as f64, speed_n[k]),
                speed_p10_p50_p90_mps: hist[k].p10_p50_p90(),
            },
        );
    }
    for (k, sink) in sinks.into_iter().enumerate() {
        let split = sink.split;
        let scenarios = sink.count;
        let shards = sink.finish()?;
        splits.insert(
            split.name().to_string(),
            SplitCounts {
                scenarios,
                shards,
                seconds: seconds[k],
                noisy: split != Split::Test && !cfg.noise.is_clean(),
                mean_speed_mps: ratio(speed_sum[k], speed_n[k]),
                share_below_3mps: ratio(slow[k] as f64, speed_n[k]),
                speed_p10_p50_p90_mps: hist[k].p10_p50_p90(),
            },
        );
    }
    let summary = DatasetSummary {
        seed: cfg.synth.seed,
        hours: cfg.synth.duration_s / 3600.0,
        splits,
        vehicles: outcome.vehicles,
        mean_speed_mps: outcome.mean_speed,
        share_below_3mps: outcome.share_below_3,
        wave_speed: measure_waves(&cfg.synth, &outcome),
        filters,
        noise: cfg.noise,
        generation_seconds: started.elapsed().as_secs_f64(),
        incidents: (cfg.synth.incidents.per_km_hour > 0.0)
            .then_some((outcome.incidents, cfg.synth.incidents)),
    };
    let json = serde_json::to_vec_pretty(&summary)
        .map_err(|e| Error::invalid("summary", e.to_string()))?;
    crate::io::write_atomic(&dir.join("summary.json"), &json)?;
    Ok((summary, outcome))
}

/// Wave speed upstream of the merge (the stretch where the queue and its waves live).
pub fn measure_waves(cfg: &SynthConfig, outcome: &SynthOutcome) -> Option<WaveSpeed> {
    let to = cfg.road.on_ramp.map_or(cfg.road.length, |r| r.position) - 100.0;
    wave_speed(
        &outcome.field,
        &WaveConfig {
            to_m: to,
            ..WaveConfig::default()
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::freeway::RampSpec;

    fn small(noise: NoiseConfig) -> DatasetConfig {
        let mut c = DatasetConfig::i24(11, 7.0 / 60.0, noise);
        c.synth.road.length = 2000.0;
        c.synth.road.on_ramp = Some(RampSpec {
            position: 1400.0,
            length: 200.0,
            taper: 60.0,
        });
        c.synth.warmup_s = 120.0;
        c.synth.chunk_s = 60.0;
        c.split.block_seconds = 30.0;
        c.per_shard = 40;
        c
    }

    fn scenarios(dir: &Path, split: &str) -> Vec<crate::Scenario> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with(&format!("{split}.tfrecord-"))
            })
            .collect();
        files.sort();
        files
            .iter()
            .flat_map(|f| crate::io::read_scenarios(f).unwrap())
            .collect()
    }

    /// Whether every track keeps one box size (no size noise).
    fn sizes_constant(s: &crate::Scenario) -> bool {
        s.tracks.iter().all(|t| {
            let mut v = t.states.iter().filter(|x| x.valid).map(|x| x.size);
            v.next().is_none_or(|first| v.all(|x| x == first))
        })
    }

    #[test]
    fn writes_noisy_train_val_and_clean_test_with_summary() {
        let dir = std::env::temp_dir().join(format!("stopgo-synth-ds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (summary, _) = generate(&small(NoiseConfig::heavy()), &dir, |_| {}).unwrap();
        let read: DatasetSummary =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(read.splits, summary.splits);
        for split in ["train", "val", "test"] {
            let scn = scenarios(&dir, split);
            let counts = &summary.splits[split];
            assert!(!scn.is_empty(), "{split} has scenarios");
            assert_eq!(scn.len(), counts.scenarios, "{split}");
            assert!(
                scn.iter()
                    .all(|s| s.num_steps() == 91 && s.tracks.len() <= 32)
            );
            let clean = scn.iter().filter(|s| sizes_constant(s)).count();
            if split == "test" {
                assert!(!counts.noisy);
                assert_eq!(clean, scn.len(), "test is the clean truth");
            } else {
                assert!(counts.noisy);
                assert!(
                    clean < scn.len() / 2,
                    "{split}: {clean} of {} look clean",
                    scn.len()
                );
            }
        }
        // The observed test copy: the same time blocks through ψ.
        let observed = scenarios(&dir.join(OBSERVED_TEST_DIR), "test");
        let counts = &summary.splits["observed/test"];
        assert_eq!(observed.len(), counts.scenarios);
        assert!(counts.noisy && !observed.is_empty());
        let looks_clean = observed.iter().filter(|s| sizes_constant(s)).count();
        assert!(looks_clean < observed.len() / 2, "{looks_clean} clean");
        // Every split sees its share of the time, with speeds reported.
        for split in ["train", "val", "test"] {
            let c = &summary.splits[split];
            assert!(c.mean_speed_mps > 1.0 && c.mean_speed_mps < 40.0, "{split}");
            assert!((0.0..=1.0).contains(&c.share_below_3mps));
            let [p10, p50, p90] = c.speed_p10_p50_p90_mps;
            assert!(
                p10 <= p50 && p50 <= p90 && p90 < 45.0 && p10 >= 0.5,
                "{split}: {p10} {p50} {p90}"
            );
        }
        assert!(summary.vehicles > 100);
        assert!(
            summary.filters.scenarios
                >= ["train", "val", "test"]
                    .iter()
                    .map(|k| summary.splits[*k].scenarios)
                    .sum()
        );
        assert!(
            !dir.read_dir().unwrap().any(|e| e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.'))
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
