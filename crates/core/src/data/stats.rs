//! Dataset statistics of the paper's Figure 2: vehicles per scenario, speed distribution and
//! trajectories shifted to start at the origin.

use crate::scenario::Scenario;
use glam::DVec2;
use serde::{Deserialize, Serialize};

/// Accumulated statistics over scenarios.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    pub scenarios: usize,
    /// Scenario count by number of vehicles (index = vehicles).
    pub vehicles_per_scenario: Vec<usize>,
    /// Valid-state speeds in 0.5 m/s bins (index = floor(speed / 0.5)).
    pub speed_bins: Vec<usize>,
    pub valid_states: usize,
    pub states: usize,
    pub speed_sum: f64,
    pub speed_max: f64,
    /// Timestamp spacing seen, min and max (seconds).
    pub dt_min: f64,
    pub dt_max: f64,
}

/// Width of a speed bin, m/s.
pub const SPEED_BIN: f64 = 0.5;

impl DatasetStats {
    /// Adds one scenario.
    pub fn add(&mut self, s: &Scenario) {
        if self.scenarios == 0 {
            self.dt_min = f64::INFINITY;
            self.dt_max = f64::NEG_INFINITY;
        }
        self.scenarios += 1;
        let n = s.tracks.len();
        if self.vehicles_per_scenario.len() <= n {
            self.vehicles_per_scenario.resize(n + 1, 0);
        }
        self.vehicles_per_scenario[n] += 1;
        for w in s.timestamps.windows(2) {
            self.dt_min = self.dt_min.min(w[1] - w[0]);
            self.dt_max = self.dt_max.max(w[1] - w[0]);
        }
        for t in &s.tracks {
            self.states += t.states.len();
            for st in t.states.iter().filter(|st| st.valid) {
                let v = f64::from(st.speed());
                if !v.is_finite() {
                    continue;
                }
                self.valid_states += 1;
                self.speed_sum += v;
                self.speed_max = self.speed_max.max(v);
                let b = (v / SPEED_BIN) as usize;
                if self.speed_bins.len() <= b {
                    self.speed_bins.resize(b + 1, 0);
                }
                self.speed_bins[b] += 1;
            }
        }
    }

    /// Fraction of valid states slower than `v` m/s (bin resolution: `v` should be a
    /// multiple of [`SPEED_BIN`]).
    pub fn fraction_below(&self, v: f64) -> f64 {
        if self.valid_states == 0 {
            return 0.0;
        }
        let bins = (v / SPEED_BIN).round() as usize;
        let n: usize = self.speed_bins.iter().take(bins).sum();
        n as f64 / self.valid_states as f64
    }

    /// Speed below which a fraction `q` of valid states lie (bin upper edge).
    pub fn speed_quantile(&self, q: f64) -> f64 {
        let target = (q * self.valid_states as f64).ceil() as usize;
        let mut seen = 0;
        for (i, &n) in self.speed_bins.iter().enumerate() {
            seen += n;
            if seen >= target.max(1) {
                return (i + 1) as f64 * SPEED_BIN;
            }
        }
        self.speed_bins.len() as f64 * SPEED_BIN
    }

    pub fn mean_speed(&self) -> f64 {
        if self.valid_states == 0 {
            0.0
        } else {
            self.speed_sum / self.valid_states as f64
        }
    }

    pub fn mean_vehicles(&self) -> f64 {
        if self.scenarios == 0 {
            return 0.0;
        }
        let total: usize = self
            .vehicles_per_scenario
            .iter()
            .enumerate()
            .map(|(n, c)| n * c)
            .sum();
        total as f64 / self.scenarios as f64
    }

    /// Merges another accumulator.
    pub fn merge(&mut self, o: &DatasetStats) {
        if o.scenarios == 0 {
            return;
        }
        if self.scenarios == 0 {
            *self = o.clone();
            return;
        }
        self.scenarios += o.scenarios;
        for (dst, src) in [
            (&mut self.vehicles_per_scenario, &o.vehicles_per_scenario),
            (&mut self.speed_bins, &o.speed_bins),
        ] {
            if dst.len() < src.len() {
                dst.resize(src.len(), 0);
            }
            for (d, s) in dst.iter_mut().zip(src) {
                *d += s;
            }
        }
        self.valid_states += o.valid_states;
        self.states += o.states;
        self.speed_sum += o.speed_sum;
        self.speed_max = self.speed_max.max(o.speed_max);
        self.dt_min = self.dt_min.min(o.dt_min);
        self.dt_max = self.dt_max.max(o.dt_max);
    }
}

/// One track's valid positions relative to its first valid state, rotated so its overall
/// direction of travel (first to last valid position; the first heading when it barely
/// moves) points along +x, with the speed at each point: `(forward, left, speed)`.
pub fn shifted_trajectory(track: &crate::scenario::Track) -> Vec<(f64, f64, f64)> {
    let mut it = track.states.iter().filter(|s| s.valid);
    let Some(first) = it.next() else {
        return Vec::new();
    };
    let o = first.center.truncate();
    let last = track.states.iter().rev().find(|s| s.valid).unwrap_or(first);
    let travel = last.center.truncate() - o;
    let angle = if travel.length() > 1.0 {
        travel.y.atan2(travel.x)
    } else {
        f64::from(first.heading)
    };
    let (sin, cos) = angle.sin_cos();
    let rot = |p: DVec2| {
        let r = p - o;
        (r.x * cos + r.y * sin, -r.x * sin + r.y * cos)
    };
    std::iter::once(first)
        .chain(it)
        .map(|s| {
            let (x, y) = rot(s.center.truncate());
            (x, y, f64::from(s.speed()))
        })
        .collect()
}
