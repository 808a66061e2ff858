//! Per-state components: position jitter, calibration drift, heading and size noise, dropped
//! frames and occlusion bursts. Each touches only the fields it names.

use super::drift::Poles;
use super::{Component, NoiseConfig};
use crate::rng::{exponential, normal, poisson, stream};
use crate::scenario::RawTrack;
use crate::scenario::STEP_SECONDS;
use rand::Rng;

/// Stream key of a track.
pub(crate) fn track_key(id: i32) -> u64 {
    u64::from(id as u32)
}

/// A smooth stationary error: knots every `correlation_s` seconds drawn as an AR(1) sequence
/// with sd `sigma` (lag-one correlation 1/e), joined by Catmull–Rom cubics, so the error has a
/// continuous derivative and bounded second derivative (a reconstruction's error, not camera
/// jitter), plus independent per-frame noise of sd `frame_sigma`.
pub(crate) fn smooth_error(
    rng: &mut impl Rng,
    sigma: f64,
    correlation_s: f64,
    frame_sigma: f64,
    n: usize,
) -> Vec<f64> {
    let spacing = (correlation_s / STEP_SECONDS).max(1.0);
    let knots_n = (n as f64 / spacing).ceil() as usize + 4;
    let phi = (-1.0f64).exp();
    let kick = sigma * (1.0 - phi * phi).sqrt();
    let mut knots = Vec::with_capacity(knots_n);
    let mut x = sigma * normal(rng);
    for _ in 0..knots_n {
        knots.push(x);
        x = phi * x + kick * normal(rng);
    }
    (0..n)
        .map(|i| {
            let t = i as f64 / spacing;
            let j = t.floor() as usize;
            let u = t - j as f64;
            let (p0, p1, p2, p3) = (knots[j], knots[j + 1], knots[j + 2], knots[j + 3]);
            let smooth = 0.5
                * (2.0 * p1
                    + (p2 - p0) * u
                    + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u * u
                    + (3.0 * (p1 - p2) + p3 - p0) * u * u * u);
            let white = if frame_sigma > 0.0 {
                frame_sigma * normal(rng)
            } else {
                0.0
            };
            smooth + white
        })
        .collect()
}

pub(crate) fn corrupt_track(t: &mut RawTrack, cfg: &NoiseConfig, seed: u64, poles: Option<&Poles>) {
    let key = track_key(t.id);
    let rng = |c: Component| stream(seed, c.stream_id(), key);

    let j = cfg.position_jitter;
    if j.sigma_m > 0.0 {
        let mut r = rng(Component::PositionJitter);
        let n = t.states.len();
        let (fl, fr) = (j.frame_sigma_m, j.frame_sigma_m * j.lateral_ratio);
        let lon = smooth_error(&mut r, j.sigma_m, j.correlation_s, fl, n);
        let lat = smooth_error(&mut r, j.sigma_m * j.lateral_ratio, j.correlation_s, fr, n);
        for (s, (a, b)) in t.states.iter_mut().zip(lon.into_iter().zip(lat)) {
            if s.valid {
                let (sin, cos) = f64::from(s.heading).sin_cos();
                s.center.x += a * cos - b * sin;
                s.center.y += a * sin + b * cos;
            }
        }
    }

    if let Some(poles) = poles {
        for (i, s) in t.states.iter_mut().enumerate() {
            if s.valid {
                let d = poles.offset(s.center.truncate(), t.first_step + i);
                s.center.x += d.x;
                s.center.y += d.y;
            }
        }
    }

    let h = cfg.heading_noise;
    if h.sigma_rad > 0.0 {
        let mut r = rng(Component::HeadingNoise);
        let n = t.states.len();
        let err = smooth_error(&mut r, h.sigma_rad, h.correlation_s, h.frame_sigma_rad, n);
        for (s, e) in t.states.iter_mut().zip(err) {
            if s.valid {
                s.heading = (f64::from(s.heading) + e) as f32;
            }
        }
    }

    let z = cfg.size_noise;
    if z.rel_sigma > 0.0 {
        let mut r = rng(Component::SizeNoise);
        let bias = [normal(&mut r), normal(&mut r), normal(&mut r)].map(|b| b * z.rel_sigma);
        for s in &mut t.states {
            let f = bias.map(|b| (1.0 + b + 0.5 * z.rel_sigma * normal(&mut r)).max(0.3) as f32);
            if s.valid {
                s.size.x *= f[0];
                s.size.y *= f[1];
                s.size.z *= f[2];
            }
        }
    }

    let d = cfg.dropped_frames;
    if d.rate > 0.0 {
        let mut r = rng(Component::DroppedFrames);
        for s in &mut t.states {
            if r.random::<f64>() < d.rate {
                s.valid = false;
            }
        }
    }

    let o = cfg.occlusion;
    if o.rate_per_min > 0.0 && !t.states.is_empty() {
        let mut r = rng(Component::Occlusion);
        let n = t.states.len();
        let minutes = n as f64 * STEP_SECONDS / 60.0;
        for _ in 0..poisson(&mut r, o.rate_per_min * minutes) {
            let start = r.random_range(0..n);
            let len = (exponential(&mut r, o.mean_duration_s) / STEP_SECONDS).ceil() as usize;
            for s in t.states.iter_mut().skip(start).take(len.max(1)) {
                s.valid = false;
            }
        }
    }
}
