//! Per-state components: position jitter, calibration drift, heading and size noise, dropped
//! frames and occlusion bursts. Each touches only the fields it names.

use super::drift::Poles;
use super::rng::{exponential, normal, poisson, stream};
use super::{Component, NoiseConfig};
use crate::data::RawTrack;
use crate::scenario::STEP_SECONDS;
use rand::Rng;

/// Stream key of a track.
pub(crate) fn track_key(id: i32) -> u64 {
    u64::from(id as u32)
}

/// A stationary Ornstein–Uhlenbeck process sampled every step.
struct Ou {
    phi: f64,
    kick: f64,
    x: f64,
}

impl Ou {
    fn new(rng: &mut impl Rng, sigma: f64, correlation_s: f64) -> Self {
        let phi = (-STEP_SECONDS / correlation_s).exp();
        Ou {
            phi,
            kick: sigma * (1.0 - phi * phi).sqrt(),
            x: sigma * normal(rng),
        }
    }

    fn next(&mut self, rng: &mut impl Rng) -> f64 {
        let v = self.x;
        self.x = self.phi * self.x + self.kick * normal(rng);
        v
    }
}

pub(crate) fn corrupt_track(t: &mut RawTrack, cfg: &NoiseConfig, seed: u64, poles: Option<&Poles>) {
    let key = track_key(t.id);
    let rng = |c: Component| stream(seed, c.stream_id(), key);

    let j = cfg.position_jitter;
    if j.sigma_m > 0.0 {
        let mut r = rng(Component::PositionJitter);
        let mut lon = Ou::new(&mut r, j.sigma_m, j.correlation_s);
        let mut lat = Ou::new(&mut r, j.sigma_m * j.lateral_ratio, j.correlation_s);
        for s in &mut t.states {
            let (a, b) = (lon.next(&mut r), lat.next(&mut r));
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
        let mut ou = Ou::new(&mut r, h.sigma_rad, h.correlation_s);
        for s in &mut t.states {
            let e = ou.next(&mut r);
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
