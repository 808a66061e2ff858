//! Time-space speed fields and the propagation speed of stop-and-go waves.
//!
//! A [`SpeedField`] averages vehicle speeds on an (s, t) grid (like a dense line of loop
//! detectors). [`wave_speed`] cross-correlates the high-passed speed series of detector pairs
//! `spacing` metres apart: a wave travelling upstream reaches the upstream detector `lag`
//! seconds after the downstream one, so its speed is `-spacing / lag`.

use serde::{Deserialize, Serialize};

/// Mean speed per (position, time) cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedField {
    /// Position of the first cell's lower edge, metres.
    pub s0: f64,
    /// Cell size along the road, metres.
    pub ds: f64,
    /// Cell duration, seconds.
    pub dt: f64,
    pub n_s: usize,
    pub n_t: usize,
    sum: Vec<f32>,
    count: Vec<u32>,
}

impl SpeedField {
    /// An empty field covering `[s0, s1)` metres and `duration` seconds.
    pub fn new(s0: f64, s1: f64, ds: f64, duration: f64, dt: f64) -> Self {
        let n_s = ((s1 - s0) / ds).ceil().max(1.0) as usize;
        let n_t = (duration / dt).ceil().max(1.0) as usize;
        SpeedField {
            s0,
            ds,
            dt,
            n_s,
            n_t,
            sum: vec![0.0; n_s * n_t],
            count: vec![0; n_s * n_t],
        }
    }

    /// Adds one speed sample (m/s) at position `s` (m) and time `t` (s); outside samples are ignored.
    pub fn add(&mut self, s: f64, t: f64, v: f64) {
        let i = (s - self.s0) / self.ds;
        let j = t / self.dt;
        if i < 0.0 || j < 0.0 || !v.is_finite() {
            return;
        }
        let (i, j) = (i as usize, j as usize);
        if i < self.n_s && j < self.n_t {
            self.sum[j * self.n_s + i] += v as f32;
            self.count[j * self.n_s + i] += 1;
        }
    }

    /// Mean speed of a cell, if any vehicle was there.
    pub fn mean(&self, i: usize, j: usize) -> Option<f64> {
        let k = j * self.n_s + i;
        (self.count[k] > 0).then(|| f64::from(self.sum[k]) / f64::from(self.count[k]))
    }

    /// Speed series at cell row `i`, gaps filled from the previous value.
    fn series(&self, i: usize) -> Vec<Option<f64>> {
        (0..self.n_t).map(|j| self.mean(i, j)).collect()
    }

    /// Mean over all occupied cells.
    pub fn overall_mean(&self) -> Option<f64> {
        let n: u64 = self.count.iter().map(|&c| u64::from(c)).sum();
        (n > 0).then(|| self.sum.iter().map(|&x| f64::from(x)).sum::<f64>() / n as f64)
    }

    /// Share of occupied cells with mean speed below `v`.
    pub fn share_below(&self, v: f64) -> f64 {
        let (mut below, mut all) = (0usize, 0usize);
        for j in 0..self.n_t {
            for i in 0..self.n_s {
                if let Some(m) = self.mean(i, j) {
                    all += 1;
                    below += usize::from(m < v);
                }
            }
        }
        if all == 0 {
            0.0
        } else {
            below as f64 / all as f64
        }
    }
}

/// How the wave speed is measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WaveConfig {
    /// Distance between the two detectors of a pair, metres.
    pub spacing_m: f64,
    /// Only detectors in `[from_m, to_m]` are used (upstream of the bottleneck).
    pub from_m: f64,
    pub to_m: f64,
    /// Moving-average window removed before correlating (keeps the oscillations), seconds.
    pub detrend_s: f64,
    /// Cells faster than this count as free flow and are ignored, m/s.
    pub congested_below: f64,
    /// Wave speeds searched, m/s (absolute values).
    pub min_speed: f64,
    pub max_speed: f64,
    /// Pairs whose correlation peak is lower are discarded.
    pub min_correlation: f64,
}

impl Default for WaveConfig {
    fn default() -> Self {
        WaveConfig {
            spacing_m: 300.0,
            from_m: 0.0,
            to_m: f64::INFINITY,
            detrend_s: 240.0,
            congested_below: 18.0,
            min_speed: 2.0,
            max_speed: 15.0,
            min_correlation: 0.4,
        }
    }
}

/// The measured wave speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WaveSpeed {
    /// Median over detector pairs, km/h (negative: upstream).
    pub kmh: f64,
    /// Interquartile range over pairs, km/h.
    pub iqr_kmh: (f64, f64),
    /// Detector pairs that passed the correlation threshold.
    pub pairs: usize,
}

fn detrend(x: &[Option<f64>], window: usize, congested_below: f64) -> Vec<f64> {
    let filled: Vec<f64> = {
        let mut last = x.iter().flatten().next().copied().unwrap_or(0.0);
        x.iter()
            .map(|v| {
                if let Some(v) = v {
                    last = *v;
                }
                last
            })
            .collect()
    };
    let n = filled.len();
    let mut prefix = vec![0.0; n + 1];
    for (k, v) in filled.iter().enumerate() {
        prefix[k + 1] = prefix[k] + v;
    }
    let h = window / 2;
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(h), (k + h + 1).min(n));
            let mean = (prefix[b] - prefix[a]) / (b - a) as f64;
            // Free flow carries no waves: weight it out.
            if mean > congested_below {
                0.0
            } else {
                filled[k] - mean
            }
        })
        .collect()
}

/// Normalised cross-correlation of `up(t)` with `down(t - lag)`.
fn correlation(up: &[f64], down: &[f64], lag: usize) -> f64 {
    let (mut xy, mut xx, mut yy) = (0.0, 0.0, 0.0);
    for t in lag..up.len() {
        let (x, y) = (up[t], down[t - lag]);
        xy += x * y;
        xx += x * x;
        yy += y * y;
    }
    if xx <= 0.0 || yy <= 0.0 {
        0.0
    } else {
        xy / (xx * yy).sqrt()
    }
}

/// Measures the upstream propagation speed of stop-and-go waves; `None` when no detector pair
/// shows a clear wave (free flow only, or too short a run).
pub fn wave_speed(field: &SpeedField, cfg: &WaveConfig) -> Option<WaveSpeed> {
    let step = ((cfg.spacing_m / field.ds).round() as usize).max(1);
    let spacing = step as f64 * field.ds;
    let window = ((cfg.detrend_s / field.dt).round() as usize).max(3);
    let min_lag = ((spacing / cfg.max_speed / field.dt).floor() as usize).max(1);
    let max_lag = (spacing / cfg.min_speed / field.dt).ceil() as usize;
    let centre = |i: usize| field.s0 + (i as f64 + 0.5) * field.ds;
    let series: Vec<Vec<f64>> = (0..field.n_s)
        .map(|i| detrend(&field.series(i), window, cfg.congested_below))
        .collect();
    let mut speeds = Vec::new();
    for up in 0..field.n_s.saturating_sub(step) {
        let down = up + step;
        if centre(up) < cfg.from_m || centre(down) > cfg.to_m {
            continue;
        }
        let (x, y) = (&series[up], &series[down]);
        let mut best = (f64::NEG_INFINITY, 0usize);
        for lag in min_lag..=max_lag.min(field.n_t.saturating_sub(2)) {
            let c = correlation(x, y, lag);
            if c > best.0 {
                best = (c, lag);
            }
        }
        if best.0 >= cfg.min_correlation && best.1 > min_lag && best.1 < max_lag {
            // Parabolic refinement of the peak for sub-cell lag resolution.
            let (cm, cp) = (correlation(x, y, best.1 - 1), correlation(x, y, best.1 + 1));
            let denom = cm - 2.0 * best.0 + cp;
            let shift = if denom < 0.0 {
                0.5 * (cm - cp) / denom
            } else {
                0.0
            };
            let lag_s = (best.1 as f64 + shift.clamp(-0.5, 0.5)) * field.dt;
            speeds.push(-spacing / lag_s * 3.6);
        }
    }
    if speeds.is_empty() {
        return None;
    }
    speeds.sort_by(f64::total_cmp);
    let q = |f: f64| speeds[((speeds.len() - 1) as f64 * f).round() as usize];
    Some(WaveSpeed {
        kmh: q(0.5),
        iqr_kmh: (q(0.25), q(0.75)),
        pairs: speeds.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic field: irregular stop-and-go dips travelling at `c` m/s through 14 m/s traffic.
    fn travelling_wave(c: f64) -> SpeedField {
        let mut f = SpeedField::new(0.0, 3000.0, 25.0, 1800.0, 1.0);
        // Dip times at the road's far end, irregularly spaced (100–250 s apart).
        let dips: Vec<f64> = (0..40)
            .map(|k| -800.0 + k as f64 * 175.0 + 75.0 * ((k * 7 % 5) as f64 - 2.0) / 2.0)
            .collect();
        for j in 0..f.n_t {
            for i in 0..f.n_s {
                let (s, t) = (12.5 + 25.0 * i as f64, 0.5 + j as f64);
                let tau = t + (3000.0 - s) / c;
                let dip: f64 = dips
                    .iter()
                    .map(|d| (-((tau - d) / 25.0).powi(2)).exp())
                    .sum();
                f.add(s, t, 14.0 - 12.0 * dip.min(1.0));
            }
        }
        f
    }

    #[test]
    fn recovers_a_known_wave_speed() {
        for c in [-4.0, -5.0, -6.0] {
            let w = wave_speed(&travelling_wave(c), &WaveConfig::default()).unwrap();
            assert!((w.kmh - c * 3.6).abs() < 0.3, "{c}: {w:?}");
            assert!(w.pairs > 50);
        }
    }

    #[test]
    fn free_flow_has_no_wave() {
        let mut f = SpeedField::new(0.0, 2000.0, 25.0, 600.0, 1.0);
        for j in 0..f.n_t {
            for i in 0..f.n_s {
                f.add(
                    12.5 + 25.0 * i as f64,
                    j as f64,
                    30.0 + 0.1 * ((i * 7 + j * 3) % 5) as f64,
                );
            }
        }
        assert!(wave_speed(&f, &WaveConfig::default()).is_none());
        assert!((f.overall_mean().unwrap() - 30.2).abs() < 0.1);
        assert_eq!(f.share_below(20.0), 0.0);
    }
}
