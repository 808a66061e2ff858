//! One trajectory checked, converted (feet → metres, back centre → box centre) and resampled
//! onto the absolute 10 Hz grid (`k / 10` epoch seconds), in its direction's frame.

use super::json::{Field, NumOrList, RawTrajectory};
use super::limits::*;
use super::{FT, ImportConfig, ImportSummary};
use crate::scenario::{ObjectState, Presence};
use glam::{DVec2, DVec3, Vec2, Vec3};
use std::collections::BTreeMap;

/// One trajectory converted to metres and the 10 Hz grid, in its direction's frame.
#[derive(Debug, Clone)]
pub(super) struct Resampled {
    pub(super) direction: i32,
    /// Absolute grid index (`k / 10` epoch seconds) of `states[0]`.
    pub(super) first_k: i64,
    pub(super) states: Vec<ObjectState>,
}

/// Per-direction accumulators.
#[derive(Default)]
pub(super) struct DirectionAcc {
    pub(super) tracks: Vec<Resampled>,
    /// Lateral centre positions (feet) in 0.5 ft bins.
    pub(super) y_hist: BTreeMap<i64, u64>,
    pub(super) x_min_ft: f64,
    pub(super) x_max_ft: f64,
}

pub(super) fn dir_name(direction: i32) -> &'static str {
    if direction < 0 { "wb" } else { "eb" }
}

pub(super) fn per_sample(
    f: &Field<NumOrList>,
    n: usize,
) -> std::result::Result<Option<Vec<f64>>, String> {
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
pub(super) fn convert(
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
