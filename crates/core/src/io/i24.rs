//! I-24 MOTION trajectory JSON (data.md §1) → 10 Hz [`TrajectorySet`]s, one per direction.
//!
//! The file is streamed: one trajectory is parsed, checked, converted (feet → metres, back
//! centre → box centre) and resampled onto the absolute 10 Hz grid (`k / 10` epoch seconds)
//! before the next is read, so memory holds the resampled states only. Bad trajectories are
//! skipped and counted by reason; only malformed JSON (where parsing cannot go on) is an error.
//!
//! Scenario frame per direction (right-handed, lanes to the right of travel):
//! westbound `(x, y) = (x_ft, y_ft) · 0.3048`, travelling towards −x; eastbound
//! `(x, y) = (x_ft, −y_ft) · 0.3048`, travelling towards +x. The map is a [`Freeway`] whose left
//! road edge is the left yellow line found from the data (12 ft lanes).

use super::{ByteCounter, Counting, GZIP_MAGIC};
use crate::error::{Error, Result};
use crate::map::{Freeway, FreewaySpec};
use crate::scenario::{ObjectState, ObjectType, Presence};
use crate::scenario::{RawTrack, TrajectorySet};
use glam::{DVec2, DVec3, Vec2, Vec3};
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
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

/// What the import read, kept and skipped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImportSummary {
    pub bytes_read: u64,
    /// Array elements seen.
    pub trajectories_read: usize,
    /// Trajectories that became tracks.
    pub trajectories_imported: usize,
    /// Skipped trajectories by reason.
    pub skipped: BTreeMap<String, usize>,
    /// The first few skips with the element index and id, for the user to look at.
    pub skip_examples: Vec<String>,
    pub samples_read: usize,
    /// Samples dropped because a value was null / not finite.
    pub samples_non_finite: usize,
    /// Samples dropped because their timestamp did not increase.
    pub samples_out_of_order: usize,
    /// Trajectories whose missing direction was taken from their motion.
    pub direction_inferred: usize,
    /// Trajectories without a usable size that got `default_size_ft`.
    pub default_size: usize,
    /// 10 Hz states written (valid and invalid).
    pub states: usize,
    /// Of these, steps left invalid because they fall in a gap longer than `max_gap_s`.
    pub states_in_gaps: usize,
    /// Tracks per direction name (`eb`, `wb`).
    pub tracks_by_direction: BTreeMap<String, usize>,
    /// Lane count found per direction.
    pub lanes_by_direction: BTreeMap<String, usize>,
}

impl ImportSummary {
    fn skip(&mut self, element: usize, id: &str, reason: &str) {
        *self.skipped.entry(reason.to_string()).or_default() += 1;
        if self.skip_examples.len() < 20 {
            self.skip_examples
                .push(format!("trajectory #{element} (id {id}): {reason}"));
        }
    }

    /// Total skipped trajectories.
    pub fn skipped_total(&self) -> usize {
        self.skipped.values().sum()
    }

    /// Adds another file's summary to this one.
    pub fn merge(&mut self, o: &ImportSummary) {
        self.bytes_read += o.bytes_read;
        self.trajectories_read += o.trajectories_read;
        self.trajectories_imported += o.trajectories_imported;
        for (k, v) in &o.skipped {
            *self.skipped.entry(k.clone()).or_default() += v;
        }
        for e in &o.skip_examples {
            if self.skip_examples.len() < 20 {
                self.skip_examples.push(e.clone());
            }
        }
        self.samples_read += o.samples_read;
        self.samples_non_finite += o.samples_non_finite;
        self.samples_out_of_order += o.samples_out_of_order;
        self.direction_inferred += o.direction_inferred;
        self.default_size += o.default_size;
        self.states += o.states;
        self.states_in_gaps += o.states_in_gaps;
        for (k, v) in &o.tracks_by_direction {
            *self.tracks_by_direction.entry(k.clone()).or_default() += v;
        }
        for (k, v) in &o.lanes_by_direction {
            self.lanes_by_direction.insert(k.clone(), *v);
        }
    }
}

impl fmt::Display for ImportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "  bytes read              {}", self.bytes_read)?;
        writeln!(f, "  trajectories read       {}", self.trajectories_read)?;
        writeln!(
            f,
            "  imported                {}",
            self.trajectories_imported
        )?;
        writeln!(f, "  skipped                 {}", self.skipped_total())?;
        for (k, v) in &self.skipped {
            writeln!(f, "    {k:<36} {v}")?;
        }
        writeln!(f, "  samples read            {}", self.samples_read)?;
        writeln!(f, "  samples non-finite      {}", self.samples_non_finite)?;
        writeln!(f, "  samples out of order    {}", self.samples_out_of_order)?;
        writeln!(f, "  direction inferred      {}", self.direction_inferred)?;
        writeln!(f, "  default size            {}", self.default_size)?;
        writeln!(
            f,
            "  10 Hz states            {} ({} invalid in gaps)",
            self.states, self.states_in_gaps
        )?;
        for (d, n) in &self.tracks_by_direction {
            let lanes = self.lanes_by_direction.get(d).copied().unwrap_or(0);
            writeln!(f, "  direction {d}            {n} tracks, {lanes} lanes")?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Lenient field types: a wrong type becomes a value describing it, never a parse error.

/// What a JSON value was, for messages.
type Found = &'static str;

#[derive(Debug, Default)]
enum Field<T> {
    #[default]
    Missing,
    Wrong(Found),
    Ok(T),
}

/// Drains a map or sequence that is not wanted.
fn drain_map<'de, A: MapAccess<'de>>(mut m: A) -> Result<(), A::Error> {
    while m.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
    Ok(())
}
fn drain_seq<'de, A: SeqAccess<'de>>(mut s: A) -> Result<(), A::Error> {
    while s.next_element::<IgnoredAny>()?.is_some() {}
    Ok(())
}

/// A number, `null` (a missing value, NaN) or something else (`None`).
struct LenientNum(Option<f64>);

impl<'de> Deserialize<'de> for LenientNum {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = LenientNum;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E>(self, v: f64) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(v)))
            }
            fn visit_i64<E>(self, v: i64) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(v as f64)))
            }
            fn visit_u64<E>(self, v: u64) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(v as f64)))
            }
            fn visit_unit<E>(self) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(f64::NAN)))
            }
            fn visit_none<E>(self) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(f64::NAN)))
            }
            fn visit_bool<E>(self, _: bool) -> Result<LenientNum, E> {
                Ok(LenientNum(None))
            }
            fn visit_str<E>(self, _: &str) -> Result<LenientNum, E> {
                Ok(LenientNum(None))
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> Result<LenientNum, A::Error> {
                drain_map(m)?;
                Ok(LenientNum(None))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, s: A) -> Result<LenientNum, A::Error> {
                drain_seq(s)?;
                Ok(LenientNum(None))
            }
        }
        d.deserialize_any(V)
    }
}

/// A number or an array of numbers.
enum NumOrList {
    Scalar(f64),
    List(Vec<f64>),
}

/// Reads any JSON value as a [`Field`] of numbers: a scalar, an array, or a description of
/// what was found instead.
struct NumField {
    allow_scalar: bool,
}

impl<'de> DeserializeSeed<'de> for NumField {
    type Value = Field<NumOrList>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        struct V(bool);
        impl<'de> Visitor<'de> for V {
            type Value = Field<NumOrList>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of numbers")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
                Ok(if self.0 {
                    Field::Ok(NumOrList::Scalar(v))
                } else {
                    Field::Wrong("a number")
                })
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
                self.visit_f64(v as f64)
            }
            fn visit_unit<E>(self) -> Result<Self::Value, E> {
                Ok(Field::Wrong("null"))
            }
            fn visit_none<E>(self) -> Result<Self::Value, E> {
                Ok(Field::Wrong("null"))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Self::Value, E> {
                Ok(Field::Wrong("a boolean"))
            }
            fn visit_str<E>(self, _: &str) -> Result<Self::Value, E> {
                Ok(Field::Wrong("a string"))
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> Result<Self::Value, A::Error> {
                drain_map(m)?;
                Ok(Field::Wrong("an object"))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut s: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::with_capacity(s.size_hint().unwrap_or(256));
                let mut wrong = false;
                while let Some(LenientNum(v)) = s.next_element()? {
                    match v {
                        Some(v) => out.push(v),
                        None => wrong = true,
                    }
                }
                Ok(if wrong {
                    Field::Wrong("an array with non-number elements")
                } else {
                    Field::Ok(NumOrList::List(out))
                })
            }
        }
        d.deserialize_any(V(self.allow_scalar))
    }
}

/// `_id`: a string, `{"$oid": "..."}` or a number.
struct IdField;

impl<'de> DeserializeSeed<'de> for IdField {
    type Value = Option<String>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Option<String>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an id")
            }
            fn visit_str<E>(self, v: &str) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Self::Value, E> {
                Ok(None)
            }
            fn visit_unit<E>(self) -> Result<Self::Value, E> {
                Ok(None)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, s: A) -> Result<Self::Value, A::Error> {
                drain_seq(s)?;
                Ok(None)
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
                let mut id = None;
                while let Some(k) = m.next_key::<String>()? {
                    if k == "$oid" {
                        id = m.next_value_seed(IdField)?;
                    } else {
                        m.next_value::<IgnoredAny>()?;
                    }
                }
                Ok(id)
            }
        }
        d.deserialize_any(V)
    }
}

/// One array element as read.
#[derive(Default)]
struct RawTrajectory {
    id: Option<String>,
    timestamp: Field<NumOrList>,
    x: Field<NumOrList>,
    y: Field<NumOrList>,
    length: Field<NumOrList>,
    width: Field<NumOrList>,
    height: Field<NumOrList>,
    direction: Field<NumOrList>,
}

/// An element: a trajectory object, or what was found instead.
enum Element {
    Trajectory(Box<RawTrajectory>),
    NotObject(Found),
}

impl<'de> Deserialize<'de> for Element {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Element;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a trajectory object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Element, A::Error> {
                let mut t = RawTrajectory::default();
                let nums = |allow_scalar| NumField { allow_scalar };
                while let Some(k) = m.next_key::<String>()? {
                    match k.as_str() {
                        "_id" => t.id = m.next_value_seed(IdField)?,
                        "timestamp" => t.timestamp = m.next_value_seed(nums(false))?,
                        "x_position" => t.x = m.next_value_seed(nums(false))?,
                        "y_position" => t.y = m.next_value_seed(nums(false))?,
                        "length" => t.length = m.next_value_seed(nums(true))?,
                        "width" => t.width = m.next_value_seed(nums(true))?,
                        "height" => t.height = m.next_value_seed(nums(true))?,
                        "direction" => t.direction = m.next_value_seed(nums(true))?,
                        _ => {
                            m.next_value::<IgnoredAny>()?;
                        }
                    }
                }
                Ok(Element::Trajectory(Box::new(t)))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, s: A) -> Result<Element, A::Error> {
                drain_seq(s)?;
                Ok(Element::NotObject("an array"))
            }
            fn visit_str<E>(self, _: &str) -> Result<Element, E> {
                Ok(Element::NotObject("a string"))
            }
            fn visit_f64<E>(self, _: f64) -> Result<Element, E> {
                Ok(Element::NotObject("a number"))
            }
            fn visit_i64<E>(self, _: i64) -> Result<Element, E> {
                Ok(Element::NotObject("a number"))
            }
            fn visit_u64<E>(self, _: u64) -> Result<Element, E> {
                Ok(Element::NotObject("a number"))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Element, E> {
                Ok(Element::NotObject("a boolean"))
            }
            fn visit_unit<E>(self) -> Result<Element, E> {
                Ok(Element::NotObject("null"))
            }
        }
        d.deserialize_any(V)
    }
}

/// Calls `each` with every element of the top-level array, counting them in `count`.
struct TopLevel<'a, F> {
    each: &'a mut F,
    count: &'a mut usize,
}

impl<'de, F: FnMut(usize, Element)> Visitor<'de> for TopLevel<'_, F> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON array of trajectory objects")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut s: A) -> Result<(), A::Error> {
        while let Some(e) = s.next_element::<Element>()? {
            (self.each)(*self.count, e);
            *self.count += 1;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Conversion and resampling.

/// One trajectory converted to metres and the 10 Hz grid, in its direction's frame.
#[derive(Debug, Clone)]
struct Resampled {
    direction: i32,
    /// Absolute grid index (`k / 10` epoch seconds) of `states[0]`.
    first_k: i64,
    states: Vec<ObjectState>,
}

/// Per-direction accumulators.
#[derive(Default)]
struct DirectionAcc {
    tracks: Vec<Resampled>,
    /// Lateral centre positions (feet) in 0.5 ft bins.
    y_hist: BTreeMap<i64, u64>,
    x_min_ft: f64,
    x_max_ft: f64,
}

fn dir_name(direction: i32) -> &'static str {
    if direction < 0 { "wb" } else { "eb" }
}

fn per_sample(f: &Field<NumOrList>, n: usize) -> std::result::Result<Option<Vec<f64>>, String> {
    match f {
        Field::Missing => Ok(None),
        Field::Wrong(w) => Err(format!("is {w}")),
        Field::Ok(NumOrList::Scalar(v)) => Ok(Some(vec![*v; n])),
        Field::Ok(NumOrList::List(v)) if v.len() == n => Ok(Some(v.clone())),
        Field::Ok(NumOrList::List(v)) if v.len() == 1 => Ok(Some(vec![v[0]; n])),
        Field::Ok(NumOrList::List(v)) => Err(format!("has {} values for {n} timestamps", v.len())),
    }
}

/// Checks and converts one element; `Err` is the skip reason.
fn convert(
    t: &RawTrajectory,
    cfg: &ImportConfig,
    sum: &mut ImportSummary,
) -> std::result::Result<(Resampled, Vec<f64>, f64, f64), String> {
    let list = |f: &Field<NumOrList>, name: &str| -> std::result::Result<Vec<f64>, String> {
        match f {
            Field::Missing => Err(format!("missing {name}")),
            Field::Wrong(w) => Err(format!("{name} is {w}, not an array of numbers")),
            Field::Ok(NumOrList::List(v)) => Ok(v.clone()),
            Field::Ok(NumOrList::Scalar(_)) => Err(format!("{name} is a number, not an array")),
        }
    };
    let ts = list(&t.timestamp, "timestamp")?;
    let xs = list(&t.x, "x_position")?;
    let ys = list(&t.y, "y_position")?;
    if ts.is_empty() && xs.is_empty() && ys.is_empty() {
        return Err("zero-length trajectory".into());
    }
    if ts.len() != xs.len() || ts.len() != ys.len() {
        return Err("timestamp, x_position and y_position differ in length".into());
    }
    let n = ts.len();
    let dims: Vec<Option<Vec<f64>>> = [
        ("length", &t.length),
        ("width", &t.width),
        ("height", &t.height),
    ]
    .iter()
    .map(|(name, f)| per_sample(f, n).map_err(|e| format!("{name} {e}")))
    .collect::<std::result::Result<_, _>>()?;
    sum.samples_read += n;

    // Usable samples: finite values, strictly increasing time.
    let mut keep: Vec<usize> = Vec::with_capacity(n);
    let mut used_default = false;
    for i in 0..n {
        let dims_ok = dims
            .iter()
            .all(|d| d.as_ref().is_none_or(|d| d[i].is_finite()));
        if !(ts[i].is_finite() && xs[i].is_finite() && ys[i].is_finite() && dims_ok) {
            sum.samples_non_finite += 1;
            continue;
        }
        if let Some(&j) = keep.last()
            && ts[i] <= ts[j]
        {
            sum.samples_out_of_order += 1;
            continue;
        }
        keep.push(i);
    }
    if keep.is_empty() {
        return Err("no sample with finite values".into());
    }
    let (t0, t1) = (ts[keep[0]], ts[keep[keep.len() - 1]]);
    if let Some(t) = [t0, t1].into_iter().find(|t| t.abs() > MAX_ABS_TIME_S) {
        return Err(format!(
            "timestamp {t:e} s is outside the limit of ±{MAX_ABS_TIME_S:e} s"
        ));
    }
    if t1 - t0 > MAX_TRACK_SECONDS {
        return Err(format!(
            "spans {:.0} s, more than the limit of {MAX_TRACK_SECONDS} s per trajectory",
            t1 - t0
        ));
    }
    if let Some(&i) = keep
        .iter()
        .find(|&&i| xs[i].abs() > MAX_ABS_POSITION_FT || ys[i].abs() > MAX_ABS_POSITION_FT)
    {
        return Err(format!(
            "position ({:e}, {:e}) ft is outside the limit of ±{MAX_ABS_POSITION_FT:e} ft",
            xs[i], ys[i]
        ));
    }
    for (name, d) in ["length", "width", "height"].iter().zip(&dims) {
        if let Some(v) = d
            .as_ref()
            .and_then(|d| keep.iter().map(|&i| d[i]).find(|v| *v > MAX_SIZE_FT))
        {
            return Err(format!(
                "{name} {v:e} ft exceeds the limit of {MAX_SIZE_FT} ft"
            ));
        }
    }
    let direction = match &t.direction {
        Field::Ok(NumOrList::Scalar(d)) if *d == 1.0 || *d == -1.0 => *d as i32,
        Field::Ok(NumOrList::Scalar(d)) => return Err(format!("direction {d} is not +1 or -1")),
        Field::Wrong(w) => return Err(format!("direction is {w}")),
        Field::Ok(NumOrList::List(_)) => return Err("direction is an array".into()),
        Field::Missing => {
            let dx = xs[keep[keep.len() - 1]] - xs[keep[0]];
            if dx.abs() < 1.0 {
                return Err("missing direction and no motion to infer it from".into());
            }
            sum.direction_inferred += 1;
            dx.signum() as i32
        }
    };
    if let Some(want) = cfg.direction
        && want != direction
    {
        return Err(format!("direction {direction} not selected"));
    }
    let size_at = |k: usize, i: usize| -> f64 {
        match &dims[k] {
            Some(v) if v[i] > 0.0 => v[i],
            _ => cfg.default_size_ft[k],
        }
    };
    if dims
        .iter()
        .enumerate()
        .any(|(k, d)| d.as_ref().is_none_or(|d| keep.iter().any(|&i| d[i] <= 0.0)) && k < 2)
    {
        used_default = true;
    }
    // Box centre in feet along / across the road, and the box size in feet.
    let cx: Vec<f64> = keep
        .iter()
        .map(|&i| xs[i] + direction as f64 * size_at(0, i) / 2.0)
        .collect();
    let cy: Vec<f64> = keep.iter().map(|&i| ys[i]).collect();
    let tk: Vec<f64> = keep.iter().map(|&i| ts[i]).collect();
    let size: Vec<[f64; 3]> = keep
        .iter()
        .map(|&i| [size_at(0, i), size_at(1, i), size_at(2, i)])
        .collect();
    if used_default {
        sum.default_size += 1;
    }
    let y_sign = if direction < 0 { 1.0 } else { -1.0 };
    let travel_heading = if direction < 0 {
        std::f64::consts::PI
    } else {
        0.0
    };

    // Linear interpolation of the samples at time `g`, `None` outside or across a long gap.
    let mut cursor = 0usize;
    let mut interp = |g: f64| -> Option<(DVec2, [f64; 3])> {
        if g < tk[0] - 1e-9 || g > tk[tk.len() - 1] + 1e-9 {
            return None;
        }
        if tk.len() == 1 {
            return Some((DVec2::new(cx[0], cy[0]), size[0]));
        }
        while cursor > 0 && tk[cursor] > g {
            cursor -= 1;
        }
        while cursor + 2 < tk.len() && tk[cursor + 1] < g {
            cursor += 1;
        }
        let (a, b) = (cursor, cursor + 1);
        if tk[b] - tk[a] > cfg.max_gap_s {
            let near = |t: f64| (t - g).abs() < 1e-6;
            return if near(tk[a]) {
                Some((DVec2::new(cx[a], cy[a]), size[a]))
            } else if near(tk[b]) {
                Some((DVec2::new(cx[b], cy[b]), size[b]))
            } else {
                None
            };
        }
        let u = ((g - tk[a]) / (tk[b] - tk[a])).clamp(0.0, 1.0);
        let p = DVec2::new(cx[a] + u * (cx[b] - cx[a]), cy[a] + u * (cy[b] - cy[a]));
        let sz: [f64; 3] = std::array::from_fn(|k| size[a][k] + u * (size[b][k] - size[a][k]));
        Some((p, sz))
    };
    // Grid: k/10 seconds, k integer.
    let k0 = (tk[0] * 10.0 - 1e-6).ceil() as i64;
    let k1 = (tk[tk.len() - 1] * 10.0 + 1e-6).floor() as i64;
    if k1 < k0 {
        return Err("shorter than one 10 Hz step".into());
    }
    let to_frame = |p: DVec2| DVec2::new(p.x * FT, y_sign * p.y * FT);
    let h = 0.05;
    let mut states = Vec::with_capacity((k1 - k0 + 1) as usize);
    let mut heading = travel_heading;
    let mut in_gaps = 0usize;
    for k in k0..=k1 {
        let g = k as f64 / 10.0;
        let Some((p, sz)) = interp(g) else {
            states.push(ObjectState::invalid());
            in_gaps += 1;
            continue;
        };
        // Central difference over ±h, one-sided at the ends and next to gaps.
        let (before, after) = (interp(g - h), interp(g + h));
        let v = match (before, after) {
            (Some(a), Some(b)) => (b.0 - a.0) / (2.0 * h),
            (None, Some(b)) => (b.0 - p) / h,
            (Some(a), None) => (p - a.0) / h,
            (None, None) => DVec2::ZERO,
        };
        let v = DVec2::new(v.x * FT, y_sign * v.y * FT);
        if v.length() >= cfg.heading_min_speed {
            heading = v.y.atan2(v.x);
        }
        let c = to_frame(p);
        states.push(ObjectState {
            center: DVec3::new(c.x, c.y, sz[2] * FT / 2.0),
            size: Vec3::new(
                (sz[0] * FT) as f32,
                (sz[1] * FT) as f32,
                (sz[2] * FT) as f32,
            ),
            heading: heading as f32,
            velocity: Vec2::new(v.x as f32, v.y as f32),
            valid: true,
            present: Presence::ALL,
        });
    }
    // Leading slow steps took the travel direction; give them the first moving heading.
    if let Some(first_moving) = states
        .iter()
        .find(|s| s.valid && f64::from(s.speed()) >= cfg.heading_min_speed)
        .map(|s| s.heading)
    {
        for s in states.iter_mut() {
            if !s.valid {
                continue;
            }
            if f64::from(s.speed()) >= cfg.heading_min_speed {
                break;
            }
            s.heading = first_moving;
        }
    }
    sum.states += states.len();
    sum.states_in_gaps += in_gaps;
    let (xmin, xmax) = cx
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    Ok((
        Resampled {
            direction,
            first_k: k0,
            states,
        },
        cy,
        xmin,
        xmax,
    ))
}

/// Rewrites the non-JSON tokens `NaN`, `Infinity` and `-Infinity` (which Python's `json`
/// writes) outside strings as `null`, so such samples count as missing values instead of
/// failing the whole file. Error columns after a rewrite on the same line shift slightly.
pub struct NonFiniteAsNull<R> {
    inner: R,
    pending: Vec<u8>,
    out: Vec<u8>,
    out_pos: usize,
    in_string: bool,
    escape: bool,
    eof: bool,
}

const NON_FINITE: [&[u8]; 3] = [b"NaN", b"Infinity", b"-Infinity"];

impl<R: Read> NonFiniteAsNull<R> {
    pub fn new(inner: R) -> Self {
        NonFiniteAsNull {
            inner,
            pending: Vec::new(),
            out: Vec::new(),
            out_pos: 0,
            in_string: false,
            escape: false,
            eof: false,
        }
    }

    fn refill(&mut self) -> std::io::Result<()> {
        self.out.clear();
        self.out_pos = 0;
        while self.out.is_empty() && !(self.eof && self.pending.is_empty()) {
            if !self.eof {
                let mut chunk = [0u8; 1 << 16];
                let n = loop {
                    match self.inner.read(&mut chunk) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                };
                self.eof = n == 0;
                self.pending.extend_from_slice(&chunk[..n]);
            }
            let buf = &self.pending;
            let mut i = 0;
            while i < buf.len() {
                let b = buf[i];
                if self.in_string {
                    if self.escape {
                        self.escape = false;
                    } else if b == b'\\' {
                        self.escape = true;
                    } else if b == b'"' {
                        self.in_string = false;
                    }
                    self.out.push(b);
                    i += 1;
                    continue;
                }
                match b {
                    b'"' => {
                        self.in_string = true;
                        self.out.push(b);
                        i += 1;
                    }
                    b'N' | b'I' | b'-' => {
                        let rest = &buf[i..];
                        if let Some(t) = NON_FINITE.iter().find(|t| rest.starts_with(t)) {
                            self.out.extend_from_slice(b"null");
                            i += t.len();
                        } else if !self.eof && NON_FINITE.iter().any(|t| t.starts_with(rest)) {
                            break; // the token may continue in the next chunk
                        } else {
                            self.out.push(b);
                            i += 1;
                        }
                    }
                    _ => {
                        self.out.push(b);
                        i += 1;
                    }
                }
            }
            self.pending.drain(..i);
        }
        Ok(())
    }
}

impl<R: Read> Read for NonFiniteAsNull<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.out_pos >= self.out.len() {
            self.refill()?;
        }
        let n = (self.out.len() - self.out_pos).min(buf.len());
        buf[..n].copy_from_slice(&self.out[self.out_pos..self.out_pos + n]);
        self.out_pos += n;
        Ok(n)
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

/// The left yellow line (feet) and lane count that best explain the lateral positions.
fn fit_lanes(hist: &BTreeMap<i64, u64>, cfg: &ImportConfig) -> (f64, usize) {
    let w = cfg.lane_width_ft.max(1.0);
    let total: u64 = hist.values().sum();
    if total == 0 {
        return (0.0, cfg.min_lanes.max(1));
    }
    // Offset of the lane grid: centres should collect the samples (score by distance to centre).
    let mut best = (f64::INFINITY, 0.0);
    for step in 0..(w * 4.0) as usize {
        let o = step as f64 * 0.25;
        let cost: f64 = hist
            .iter()
            .map(|(&b, &n)| {
                let y = b as f64 / 2.0 + 0.25;
                let r = (y - o).rem_euclid(w) - w / 2.0;
                n as f64 * r * r
            })
            .sum();
        // Prefer the documented convention (y = 0 at the yellow line) on near ties.
        let cost = cost * if step == 0 { 0.97 } else { 1.0 };
        if cost < best.0 {
            best = (cost, o);
        }
    }
    let o = best.1;
    let quantile = |q: f64| -> f64 {
        let target = (q * total as f64).ceil() as u64;
        let mut seen = 0;
        for (&b, &n) in hist {
            seen += n;
            if seen >= target.max(1) {
                return b as f64 / 2.0 + 0.25;
            }
        }
        hist.keys().next_back().map_or(0.0, |&b| b as f64 / 2.0)
    };
    let (lo, hi) = (quantile(0.005), quantile(0.995));
    let first = ((lo - o) / w).floor();
    let last = ((hi - o) / w).floor();
    let lanes = ((last - first) as usize + 1).clamp(cfg.min_lanes.max(1), cfg.max_lanes.max(1));
    (o + first * w, lanes)
}

fn build_set(
    name: &str,
    direction: i32,
    a: DirectionAcc,
    cfg: &ImportConfig,
) -> (TrajectorySet, usize) {
    let (yellow_ft, lanes) = fit_lanes(&a.y_hist, cfg);
    let margin = cfg.road_margin_m;
    let (xmin, xmax) = (a.x_min_ft * FT - margin, a.x_max_ft * FT + margin);
    let y_sign = if direction < 0 { 1.0 } else { -1.0 };
    let spec = FreewaySpec {
        lanes,
        lane_width: cfg.lane_width_ft * FT,
        length: (xmax - xmin).max(1.0),
        curvature: 0.0,
        heading: if direction < 0 {
            std::f64::consts::PI
        } else {
            0.0
        },
        origin: DVec2::new(
            if direction < 0 { xmax } else { xmin },
            y_sign * yellow_ft * FT,
        ),
        ..Default::default()
    };
    let map = Freeway::build(spec);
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
mod tests {
    use super::*;

    fn read(json: &str) -> Result<(Vec<TrajectorySet>, ImportSummary)> {
        read_i24(
            json.as_bytes(),
            "test.json",
            &ImportConfig::default(),
            &mut |_| {},
        )
    }

    fn traj(n: usize, dt: f64, v_ftps: f64, dir: i32) -> String {
        let t: Vec<String> = (0..n)
            .map(|i| format!("{}", 1000.0 + i as f64 * dt))
            .collect();
        let x: Vec<String> = (0..n)
            .map(|i| format!("{}", 5000.0 + dir as f64 * v_ftps * i as f64 * dt))
            .collect();
        let y: Vec<String> = (0..n).map(|_| "18.0".to_string()).collect();
        format!(
            r#"{{"_id": {{"$oid": "abc"}}, "timestamp": [{}], "x_position": [{}], "y_position": [{}], "length": 15.0, "width": 6.0, "height": 5.0, "direction": {dir}, "flags": ["x"]}}"#,
            t.join(","),
            x.join(","),
            y.join(",")
        )
    }

    #[test]
    fn converts_units_centres_and_resamples_to_10_hz() {
        // 25 Hz, westbound at 50 ft/s, back centre at x = 5000 ft at t = 1000 s.
        let (sets, sum) = read(&format!("[{}]", traj(101, 0.04, 50.0, -1))).unwrap();
        assert_eq!(sum.trajectories_imported, 1);
        let set = &sets[0];
        assert_eq!(set.name, "test-wb");
        assert!((set.start_time - 1000.0).abs() < 1e-9);
        let tr = &set.tracks[0];
        assert_eq!(tr.states.len(), 41); // 4 s at 10 Hz, both ends
        let s0 = &tr.states[0];
        // Centre is half a length ahead of the back (towards -x for westbound).
        assert!((s0.center.x - (5000.0 - 7.5) * FT).abs() < 1e-6);
        assert!((s0.center.y - 18.0 * FT).abs() < 1e-9);
        let s10 = &tr.states[10];
        assert!((s10.center.x - (5000.0 - 7.5 - 50.0) * FT).abs() < 1e-6);
        assert!((s10.velocity.x as f64 + 50.0 * FT).abs() < 1e-3);
        assert!((s10.heading as f64 - std::f64::consts::PI).abs() < 1e-3);
        assert!((s0.length() as f64 - 15.0 * FT).abs() < 1e-5);
        // 12 ft lanes from y = 0: y = 18 ft is lane 1; one lane seen.
        assert_eq!(sum.lanes_by_direction["wb"], 1);
    }

    #[test]
    fn gaps_longer_than_the_limit_become_invalid_steps() {
        // Samples at 0..1 s and 2..3 s: the second between 1 and 2 s is a 1 s gap.
        let mut t = vec![];
        for i in 0..=10 {
            t.push(1000.0 + i as f64 * 0.1);
        }
        for i in 20..=30 {
            t.push(1000.0 + i as f64 * 0.1);
        }
        let x: Vec<f64> = t.iter().map(|t| 100.0 + (t - 1000.0) * 30.0).collect();
        let json = format!(
            r#"[{{"timestamp": {:?}, "x_position": {:?}, "y_position": {:?}, "length": 15, "width": 6, "height": 5, "direction": 1}}]"#,
            t,
            x,
            vec![6.0; t.len()]
        );
        let (sets, sum) = read(&json).unwrap();
        let st = &sets[0].tracks[0].states;
        assert_eq!(st.len(), 31);
        assert_eq!(st.iter().filter(|s| !s.valid).count(), 9);
        assert_eq!(sum.states_in_gaps, 9);
        assert!(st[10].valid && !st[11].valid && !st[19].valid && st[20].valid);
        // Eastbound: y mirrored so lanes lie right of travel.
        assert!((st[0].center.y + 6.0 * FT).abs() < 1e-9);
    }

    #[test]
    fn corrupt_elements_are_counted_skips() {
        let good = traj(30, 0.04, 40.0, -1);
        let json = format!(
            r#"[{good},
            {{"timestamp": [1, 2], "x_position": [1, 2]}},
            {{"timestamp": [1, 2, 3], "x_position": [1, 2], "y_position": [1, 2, 3], "direction": -1}},
            {{"timestamp": [], "x_position": [], "y_position": [], "direction": -1}},
            {{"timestamp": "soon", "x_position": [1], "y_position": [1], "direction": -1}},
            {{"timestamp": [1, 2], "x_position": [1, "a"], "y_position": [1, 2], "direction": -1}},
            {{"timestamp": [1, 2], "x_position": [1, 2], "y_position": [1, 2], "direction": 3}},
            {{"timestamp": [1000.0, 1000.1], "x_position": [null, null], "y_position": [1, 2], "direction": -1}},
            {{"timestamp": [1, 2], "x_position": [1, 2], "y_position": [1, 2], "length": [1], "width": [1, 2, 3], "direction": -1}},
            42, "text", null, [1, 2]]"#
        );
        let (sets, sum) = read(&json).unwrap();
        assert_eq!(sum.trajectories_read, 13);
        assert_eq!(sum.trajectories_imported, 1);
        assert_eq!(sets[0].tracks.len(), 1);
        assert_eq!(sum.skipped_total(), 12);
        let has = |k: &str| sum.skipped.get(k).copied().unwrap_or(0);
        assert_eq!(has("missing y_position"), 1);
        assert_eq!(
            has("timestamp, x_position and y_position differ in length"),
            1
        );
        assert_eq!(has("zero-length trajectory"), 1);
        assert_eq!(has("timestamp is a string, not an array of numbers"), 1);
        assert_eq!(
            has("x_position is an array with non-number elements, not an array of numbers"),
            1
        );
        assert_eq!(has("direction 3 is not +1 or -1"), 1);
        assert_eq!(has("no sample with finite values"), 1);
        assert_eq!(has("width has 3 values for 2 timestamps"), 1);
        assert_eq!(has("element is a number, not an object"), 1);
        assert_eq!(has("element is a string, not an object"), 1);
        assert_eq!(has("element is null, not an object"), 1);
        assert_eq!(has("element is an array, not an object"), 1);
        assert_eq!(sum.samples_non_finite, 2);
    }

    #[test]
    fn nulls_inside_arrays_drop_samples_and_missing_direction_is_inferred() {
        let json = r#"[{"timestamp": [1000.0, 1000.04, 1000.08, 1000.12, 1000.16, 1000.2],
            "x_position": [500, 498, null, 494, 492, 490], "y_position": [30, 30, 30, 30, 30, 30],
            "length": 15, "width": 6, "height": 5}]"#;
        let (sets, sum) = read(json).unwrap();
        assert_eq!(sum.samples_non_finite, 1);
        assert_eq!(sum.direction_inferred, 1);
        assert_eq!(sets[0].name, "test-wb");
        assert!(sets[0].tracks[0].states.iter().all(|s| s.valid));
    }

    #[test]
    fn malformed_json_is_a_typed_error_with_position() {
        for (json, what) in [
            (r#"{"timestamp": [1]}"#, "invalid type"),
            ("[{\"timestamp\": [1, 2],, }]", "key must be a string"),
            ("[{\"timestamp\": [1, Nope]}]", "expected"),
            ("[{\"timestamp\": [1, 2]", "EOF"),
            ("[] trailing", "trailing"),
        ] {
            match read(json) {
                Err(Error::Json { line, reason, .. }) => {
                    assert_eq!(line, 1);
                    assert!(reason.contains(what), "{json}: {reason}");
                }
                other => panic!("{json}: expected a JSON error, got {other:?}"),
            }
        }
    }

    #[test]
    fn python_nan_and_infinity_become_missing_samples() {
        let json = r#"[{"_id": "NaN-in-a-string", "timestamp": [1000.0, 1000.04, 1000.08, 1000.12],
            "x_position": [500, NaN, 496, -Infinity], "y_position": [30, 30, Infinity, 30],
            "length": 15, "width": 6, "height": 5, "direction": -1}]"#;
        let (sets, sum) = read(json).unwrap();
        assert_eq!(sum.samples_non_finite, 3);
        assert_eq!(sets[0].tracks.len(), 1);
        // Byte-at-a-time reads split every token across reads.
        struct OneByte<'a>(&'a [u8]);
        impl Read for OneByte<'_> {
            fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
                if self.0.is_empty() || buf.is_empty() {
                    return Ok(0);
                }
                buf[0] = self.0[0];
                self.0 = &self.0[1..];
                Ok(1)
            }
        }
        let mut out = String::new();
        NonFiniteAsNull::new(OneByte(br#"[NaN, -1.5, -Infinity, "a\"NaN", Infinity]"#))
            .read_to_string(&mut out)
            .unwrap();
        assert_eq!(out, r#"[null, -1.5, null, "a\"NaN", null]"#);
    }

    #[test]
    fn absurd_values_are_refused_naming_value_and_limit() {
        let one = |t: &str, x: &str| {
            format!(
                r#"{{"timestamp": {t}, "x_position": {x}, "y_position": [1, 1], "length": 15, "width": 6, "height": 5, "direction": 1}}"#
            )
        };
        // each alone: skipped with a reason, and a file of nothing but skips is an error
        for (t, x, want) in [
            ("[0, 1e6]", "[0, 10]", "more than the limit of 3600 s"),
            ("[-1e300, 1e300]", "[0, 10]", "outside the limit of ±1e10 s"),
            ("[1000, 1001]", "[0, 1e9]", "outside the limit of ±1e7 ft"),
        ] {
            let e = read(&format!("[{}]", one(t, x))).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("none of its 1"), "{e}");
        }
        let e = read(&format!(
            "[{}]",
            one("[1000, 1000.5]", "[0, 10]").replace("\"length\": 15", "\"length\": 1e300")
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("length 1e300 ft exceeds the limit"), "{e}");
        // together: two short trajectories a week or 1000 km apart
        let far_time = format!(
            "[{},{}]",
            one("[1000, 1001]", "[0, 10]"),
            one("[605800, 605801]", "[0, 10]")
        );
        let e = read(&far_time).unwrap_err().to_string();
        assert!(
            e.contains("eb trajectories span") && e.contains("86400"),
            "{e}"
        );
        let far_road = format!(
            "[{},{}]",
            one("[1000, 1001]", "[0, 10]"),
            one("[1000, 1001]", "[3e6, 3e6]")
        );
        let e = read(&far_road).unwrap_err().to_string();
        assert!(e.contains("ft of road") && e.contains("328084"), "{e}");
        let e = read("[]").unwrap_err().to_string();
        assert!(e.contains("no trajectories"), "{e}");
    }

    #[test]
    fn lane_fit_finds_yellow_line_and_count() {
        let mut h = BTreeMap::new();
        // Lanes 72..120 ft (centres 78, 90, 102, 114) as in the westbound fixtures.
        for c in [78.0, 90.0, 102.0, 114.0] {
            for k in -6..=6 {
                *h.entry(((c + k as f64 * 0.5) * 2.0) as i64).or_insert(0) +=
                    100 - 10 * (k as i64).unsigned_abs();
            }
        }
        let (yellow, lanes) = fit_lanes(&h, &ImportConfig::default());
        assert_eq!(lanes, 4);
        assert!((yellow - 72.0).abs() < 0.3, "{yellow}");
    }
}
