//! I-24 MOTION trajectory JSON (docs/data.md §1) → 10 Hz [`TrajectorySet`]s, one per direction.
//!
//! The file is streamed: one trajectory is parsed, checked, converted (feet → metres, back
//! centre → box centre) and resampled onto the absolute 10 Hz grid (`k / 10` epoch seconds)
//! before the next is read, so memory holds the resampled states only. Bad trajectories are
//! skipped and counted by reason; only malformed JSON (where parsing cannot go on) is an error.
//!
//! Scenario frame per direction (right-handed, lanes to the right of travel):
//! westbound `(x, y) = (x_ft, y_ft) · 0.3048`, travelling towards −x; eastbound
//! `(x, y) = (x_ft, −y_ft) · 0.3048`, travelling towards +x. The map is a [`crate::map::Freeway`] whose left
//! road edge is the left yellow line found from the data (12 ft lanes).
//!
//! Files: `json.rs` (lenient JSON fields, the streaming visitor), `non_finite.rs` (`NaN` as
//! `null`), `resample.rs` (one trajectory onto the 10 Hz grid), `summary.rs` (what was read and
//! skipped); the lane grid and the road are fitted in [`crate::map::lane_fit`].

mod json;
mod non_finite;
mod resample;
mod summary;

pub use non_finite::NonFiniteAsNull;
pub use summary::ImportSummary;

use crate::error::{Error, Result};
use crate::io::{ByteCounter, Counting, GZIP_MAGIC};
use crate::map::lane_fit::{direction_freeway, fit_lanes};
use crate::scenario::{ObjectType, RawTrack, TrajectorySet};
use json::{Element, TopLevel};
use resample::{DirectionAcc, convert, dir_name};
use serde::de::Deserializer;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufReader, Read};
use std::path::Path;

/// Feet → metres.
pub const FT: f64 = 0.3048;

/// Limits that keep a small absurd file from allocating gigabytes or looping for minutes.
/// A trajectory outside one is skipped (the reason names value and limit); a file whose
/// trajectories together exceed one is an error.
pub mod limits {
    /// Timestamps are epoch seconds: at most this far from 0 (year 2286).
    pub const MAX_ABS_TIME_S: f64 = 1e10;
    /// Seconds one trajectory may span.
    pub const MAX_TRACK_SECONDS: f64 = 3600.0;
    /// Feet a position may lie from the origin.
    pub const MAX_ABS_POSITION_FT: f64 = 1e7;
    /// Feet a vehicle box may measure (length, width, height).
    pub const MAX_SIZE_FT: f64 = 500.0;
    /// Seconds all trajectories of one direction may span together.
    pub const MAX_SET_SECONDS: f64 = 86_400.0;
    /// Feet of road all trajectories of one direction may span together (100 km).
    pub const MAX_ROAD_FT: f64 = 328_084.0;
}
use limits::*;

/// Options of the import.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImportConfig {
    /// Seconds: a gap between consecutive samples longer than this leaves the 10 Hz steps
    /// inside it invalid instead of interpolating across it.
    pub max_gap_s: f64,
    /// Lane width in feet (12 on I-24).
    pub lane_width_ft: f64,
    /// Bounds on the lane count read from the data's lateral range.
    pub min_lanes: usize,
    pub max_lanes: usize,
    /// Below this speed (m/s) the heading is held from the last moving step.
    pub heading_min_speed: f64,
    /// Metres of road added before the first and after the last observed position.
    pub road_margin_m: f64,
    /// Keep only this direction (+1 eastbound, −1 westbound).
    pub direction: Option<i32>,
    /// Box size (length, width, height, feet) used where a trajectory has none.
    pub default_size_ft: [f64; 3],
}

impl Default for ImportConfig {
    fn default() -> Self {
        ImportConfig {
            max_gap_s: 0.5,
            lane_width_ft: 12.0,
            min_lanes: 1,
            max_lanes: 6,
            heading_min_speed: 0.5,
            road_margin_m: 30.0,
            direction: None,
            default_size_ft: [15.0, 6.0, 5.0],
        }
    }
}

/// Streams I-24 MOTION trajectories from `reader`, calling `progress` after each element.
/// Returns the trajectory sets (one per direction present, westbound first) and the summary.
pub fn read_i24(
    reader: impl Read,
    source_name: &str,
    cfg: &ImportConfig,
    progress: &mut dyn FnMut(usize),
) -> Result<(Vec<TrajectorySet>, ImportSummary)> {
    let mut sum = ImportSummary::default();
    let mut acc: BTreeMap<i32, DirectionAcc> = BTreeMap::new();
    let mut count = 0usize;
    let mut each = |i: usize, e: Element| {
        sum.trajectories_read += 1;
        match e {
            Element::NotObject(found) => {
                sum.skip(i, "-", &format!("element is {found}, not an object"))
            }
            Element::Trajectory(t) => {
                let id = t.id.clone().unwrap_or_else(|| "-".into());
                match convert(&t, cfg, &mut sum) {
                    Err(reason) => sum.skip(i, &id, &reason),
                    Ok((r, ys, xmin, xmax)) => {
                        let a = acc.entry(r.direction).or_insert_with(|| DirectionAcc {
                            x_min_ft: f64::INFINITY,
                            x_max_ft: f64::NEG_INFINITY,
                            ..Default::default()
                        });
                        for y in ys {
                            *a.y_hist.entry((y * 2.0).floor() as i64).or_default() += 1;
                        }
                        a.x_min_ft = a.x_min_ft.min(xmin);
                        a.x_max_ft = a.x_max_ft.max(xmax);
                        a.tracks.push(r);
                        sum.trajectories_imported += 1;
                    }
                }
            }
        }
        progress(i);
    };
    let mut de = serde_json::Deserializer::from_reader(NonFiniteAsNull::new(reader));
    let parsed = de
        .deserialize_seq(TopLevel {
            each: &mut each,
            count: &mut count,
        })
        .and_then(|()| de.end());
    if let Err(e) = parsed {
        let mut reason = e.to_string();
        if let Some(cut) = reason.find(" at line ") {
            reason.truncate(cut);
        }
        if e.is_syntax() {
            reason
                .push_str(" (note: NaN and Infinity are not JSON; write null for a missing value)");
        }
        return Err(Error::Json {
            source_name: source_name.to_string(),
            line: e.line(),
            column: e.column(),
            element: count,
            reason,
        });
    }
    if sum.trajectories_imported == 0 {
        let why = if sum.trajectories_read == 0 {
            "the array holds no trajectories".to_string()
        } else {
            format!(
                "none of its {} trajectories could be imported (first skips: {})",
                sum.trajectories_read,
                sum.skip_examples
                    .iter()
                    .take(3)
                    .cloned()
                    .collect::<Vec<_>>()
                    .join("; ")
            )
        };
        return Err(Error::invalid(source_name, why));
    }
    for (dir, a) in &acc {
        let k0 = a.tracks.iter().map(|t| t.first_k).min().unwrap_or(0);
        let k1 = a
            .tracks
            .iter()
            .map(|t| t.first_k + t.states.len() as i64)
            .max()
            .unwrap_or(0);
        let seconds = (k1 - k0) as f64 / 10.0;
        if seconds > MAX_SET_SECONDS {
            return Err(Error::invalid(
                source_name,
                format!(
                    "{} trajectories span {seconds:.0} s, more than the limit of \
                     {MAX_SET_SECONDS} s",
                    dir_name(*dir)
                ),
            ));
        }
        let road = a.x_max_ft - a.x_min_ft;
        if road > MAX_ROAD_FT {
            return Err(Error::invalid(
                source_name,
                format!(
                    "{} trajectories span {road:.0} ft of road, more than the limit of \
                     {MAX_ROAD_FT} ft (100 km)",
                    dir_name(*dir)
                ),
            ));
        }
    }
    let stem = Path::new(source_name)
        .file_name()
        .and_then(|n| n.to_str())
        .map(|n| n.split('.').next().unwrap_or(n).to_string())
        .unwrap_or_else(|| source_name.to_string());
    let mut sets = Vec::new();
    for direction in [-1, 1] {
        let Some(a) = acc.remove(&direction) else {
            continue;
        };
        let name = dir_name(direction);
        let (set, lanes) = build_set(&format!("{stem}-{name}"), direction, a, cfg);
        sum.tracks_by_direction
            .insert(name.into(), set.tracks.len());
        sum.lanes_by_direction.insert(name.into(), lanes);
        sets.push(set);
    }
    Ok((sets, sum))
}

fn build_set(
    name: &str,
    direction: i32,
    a: DirectionAcc,
    cfg: &ImportConfig,
) -> (TrajectorySet, usize) {
    let (yellow_ft, lanes) = fit_lanes(&a.y_hist, cfg.lane_width_ft, cfg.min_lanes, cfg.max_lanes);
    let margin = cfg.road_margin_m;
    let (xmin, xmax) = (a.x_min_ft * FT - margin, a.x_max_ft * FT + margin);
    let map = direction_freeway(
        direction,
        lanes,
        cfg.lane_width_ft * FT,
        yellow_ft * FT,
        xmin,
        xmax,
    );
    let k_start = a.tracks.iter().map(|t| t.first_k).min().unwrap_or(0);
    let tracks = a
        .tracks
        .into_iter()
        .enumerate()
        .map(|(i, t)| RawTrack {
            id: i as i32 + 1,
            object_type: ObjectType::Vehicle,
            first_step: (t.first_k - k_start) as usize,
            states: t.states,
        })
        .collect();
    (
        TrajectorySet {
            name: name.to_string(),
            start_time: k_start as f64 / 10.0,
            map_features: map.features,
            tracks,
        },
        lanes,
    )
}

/// Opens and imports an I-24 MOTION JSON file (plain or gzip). `progress` gets the raw file
/// bytes read so far and the file size.
pub fn import_i24_file(
    path: &Path,
    cfg: &ImportConfig,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<(Vec<TrajectorySet>, ImportSummary)> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let total = file.metadata().map(|m| m.len()).unwrap_or(0);
    let mut magic = [0u8; 2];
    let got = file.read(&mut magic).map_err(|e| Error::io(path, e))?;
    #[allow(clippy::drop_non_drop)] // wasm32's File has no Drop
    drop(file);
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let counter = ByteCounter::default();
    let counted = Counting {
        inner: BufReader::with_capacity(1 << 20, file),
        counter: counter.clone(),
    };
    let src: Box<dyn Read> = if got == 2 && magic == GZIP_MAGIC {
        Box::new(BufReader::with_capacity(
            1 << 20,
            flate2::read::MultiGzDecoder::new(counted),
        ))
    } else {
        Box::new(counted)
    };
    let name = path.display().to_string();
    let (sets, mut sum) = read_i24(src, &name, cfg, &mut |_| progress(counter.get(), total))?;
    sum.bytes_read = counter.get();
    Ok((sets, sum))
}

#[cfg(test)]
mod tests;
