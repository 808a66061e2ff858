//! Calibration drift: camera poles along the road whose tilt error wanders slowly. A pitch error
//! δθ of a camera at height h moves a ground point at distance d radially by (h² + d²)/h · δθ.

use super::{Component, NoiseConfig};
use crate::rng::{normal, stream};
use crate::scenario::RawTrack;
use crate::scenario::{MapFeature, MapFeatureKind, STEP_SECONDS};
use glam::{DVec2, DVec3};
use rustc_hash::FxHashMap;

/// Tilt series are sampled at this interval and interpolated linearly.
const SERIES_DT_S: f64 = 1.0;

pub(crate) struct Poles {
    positions: Vec<DVec2>,
    /// Per pole: tilt error (radians) every `SERIES_DT_S`.
    tilt: Vec<Vec<f64>>,
    cell: f64,
    grid: FxHashMap<(i64, i64), Vec<usize>>,
    height: f64,
    stitched: bool,
}

/// The longest lane centre (else any polyline) of the map: where the poles stand.
fn reference_line(features: &[MapFeature]) -> Option<Vec<DVec3>> {
    let len = |p: &[DVec3]| p.windows(2).map(|w| w[0].distance(w[1])).sum::<f64>();
    let longest = |lanes_only: bool| {
        features
            .iter()
            .filter(|f| !lanes_only || matches!(f.kind, MapFeatureKind::Lane(_)))
            .map(|f| f.kind.points())
            .filter(|p| p.len() >= 2)
            .max_by(|a, b| len(a).total_cmp(&len(b)))
            .map(<[DVec3]>::to_vec)
    };
    longest(true).or_else(|| longest(false))
}

/// Without a map: the long axis of the tracks' bounding box.
fn line_from_tracks(tracks: &[RawTrack]) -> Option<Vec<DVec3>> {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for s in tracks.iter().flat_map(|t| &t.states).filter(|s| s.valid) {
        lo = lo.min(s.center.truncate());
        hi = hi.max(s.center.truncate());
    }
    if !lo.is_finite() {
        return None;
    }
    let mid = (lo + hi) / 2.0;
    let (a, b) = if hi.x - lo.x >= hi.y - lo.y {
        (DVec2::new(lo.x, mid.y), DVec2::new(hi.x, mid.y))
    } else {
        (DVec2::new(mid.x, lo.y), DVec2::new(mid.x, hi.y))
    };
    Some(vec![a.extend(0.0), b.extend(0.0)])
}

/// Poles stand this far to the right of the reference line, beside the road: no vehicle
/// drives over a pole's foot, where the radial error would flip direction.
pub(crate) const POLE_SETBACK_M: f64 = 20.0;

/// Pole sites every `spacing` metres of arc length along a polyline (both ends included),
/// set back [`POLE_SETBACK_M`] to its right.
fn sample_line(line: &[DVec3], spacing: f64) -> Vec<DVec2> {
    let right = |a: DVec2, b: DVec2| -(b - a).try_normalize().unwrap_or(DVec2::X).perp();
    let (a0, b0) = (line[0].truncate(), line[line.len() - 1].truncate());
    let first = line.get(1).map_or(b0, |p| p.truncate());
    let mut out = vec![a0 + POLE_SETBACK_M * right(a0, first)];
    let mut next = spacing;
    let mut run = 0.0;
    let mut last_dir = right(a0, first);
    for w in line.windows(2) {
        let (a, b) = (w[0].truncate(), w[1].truncate());
        let l = a.distance(b);
        if l > 0.0 {
            last_dir = right(a, b);
        }
        while l > 0.0 && next <= run + l {
            out.push(a.lerp(b, (next - run) / l) + POLE_SETBACK_M * last_dir);
            next += spacing;
        }
        run += l;
    }
    let end = b0 + POLE_SETBACK_M * last_dir;
    if out.last().is_some_and(|p| p.distance(end) > spacing * 0.25) {
        out.push(end);
    }
    out
}

impl Poles {
    /// `None` when drift is off or there is nowhere to put poles.
    pub(crate) fn new(
        cfg: &NoiseConfig,
        features: &[MapFeature],
        tracks: &[RawTrack],
        end_step: usize,
        seed: u64,
    ) -> Option<Poles> {
        let c = cfg.calibration_drift;
        if c.tilt_rad <= 0.0 {
            return None;
        }
        let line = reference_line(features).or_else(|| line_from_tracks(tracks))?;
        let positions = sample_line(&line, c.pole_spacing_m);
        let n = (end_step as f64 * STEP_SECONDS / SERIES_DT_S).ceil() as usize + 2;
        let phi = (-SERIES_DT_S / c.correlation_s).exp();
        let kick = c.tilt_rad * (1.0 - phi * phi).sqrt();
        let tilt = (0..positions.len())
            .map(|i| {
                let mut r = stream(seed, Component::CalibrationDrift.stream_id(), i as u64);
                let mut x = c.tilt_rad * normal(&mut r);
                (0..n)
                    .map(|_| {
                        let v = x;
                        x = phi * x + kick * normal(&mut r);
                        v
                    })
                    .collect()
            })
            .collect();
        let cell = c.pole_spacing_m;
        let mut grid: FxHashMap<(i64, i64), Vec<usize>> = FxHashMap::default();
        for (i, p) in positions.iter().enumerate() {
            grid.entry(cell_of(*p, cell)).or_default().push(i);
        }
        Some(Poles {
            positions,
            tilt,
            cell,
            grid,
            height: c.pole_height_m,
            stitched: c.stitched,
        })
    }

    fn nearest(&self, p: DVec2) -> usize {
        let (cx, cy) = cell_of(p, self.cell);
        let near = (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy)))
            .filter_map(|k| self.grid.get(&k))
            .flatten()
            .copied()
            .min_by(|&a, &b| {
                p.distance_squared(self.positions[a])
                    .total_cmp(&p.distance_squared(self.positions[b]))
            });
        near.unwrap_or_else(|| {
            (0..self.positions.len())
                .min_by(|&a, &b| {
                    p.distance_squared(self.positions[a])
                        .total_cmp(&p.distance_squared(self.positions[b]))
                })
                .unwrap_or(0)
        })
    }

    /// Displacement of a point observed at grid step `step`: by the nearest camera, or for
    /// stitched tracks a blend of the cameras within one pole spacing (weights fall to zero
    /// at that distance, so the error has no jump at a camera handover).
    pub(crate) fn offset(&self, p: DVec2, step: usize) -> DVec2 {
        if !self.stitched {
            return self.offset_from(self.nearest(p), p, step);
        }
        let (cx, cy) = cell_of(p, self.cell);
        let (mut sum, mut wsum) = (DVec2::ZERO, 0.0);
        for i in (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy)))
            .filter_map(|k| self.grid.get(&k))
            .flatten()
            .copied()
        {
            let w = (self.cell - p.distance(self.positions[i])).max(0.0).powi(2);
            if w > 0.0 {
                sum += w * self.offset_from(i, p, step);
                wsum += w;
            }
        }
        if wsum > 0.0 {
            sum / wsum
        } else {
            self.offset_from(self.nearest(p), p, step)
        }
    }

    fn offset_from(&self, i: usize, p: DVec2, step: usize) -> DVec2 {
        let rel = p - self.positions[i];
        let d = rel.length();
        if d < 1e-9 {
            return DVec2::ZERO;
        }
        let series = &self.tilt[i];
        let x = step as f64 * STEP_SECONDS / SERIES_DT_S;
        let k = (x.floor() as usize).min(series.len().saturating_sub(2));
        let f = (x - k as f64).clamp(0.0, 1.0);
        let theta = series[k] * (1.0 - f) + series[k + 1] * f;
        rel / d * ((self.height * self.height + d * d) / self.height * theta)
    }
}

fn cell_of(p: DVec2, cell: f64) -> (i64, i64) {
    ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
}
