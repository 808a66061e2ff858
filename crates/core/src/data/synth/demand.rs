//! Time-varying demand: a repeating cycle of free flow, a rush (main-line and ramp inflow above
//! the merge capacity, so a queue with stop-and-go waves grows upstream) and recovery.

use serde::{Deserialize, Serialize};

/// A piecewise-linear profile over one cycle: (minute in cycle, fraction of the way from the
/// free-flow to the peak demand).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demand {
    pub cycle_min: f64,
    pub shape: Vec<(f64, f64)>,
    /// Main-line inflow per lane, vehicles/h.
    pub main_free_vph: f64,
    pub main_peak_vph: f64,
    /// On-ramp inflow, vehicles/h.
    pub ramp_free_vph: f64,
    pub ramp_peak_vph: f64,
}

impl Default for Demand {
    fn default() -> Self {
        Demand {
            cycle_min: 60.0,
            shape: vec![
                (0.0, 0.0),
                (8.0, 0.0),
                (14.0, 1.0),
                (38.0, 1.0),
                (46.0, 0.0),
                (60.0, 0.0),
            ],
            main_free_vph: 1000.0,
            main_peak_vph: 1750.0,
            ramp_free_vph: 250.0,
            ramp_peak_vph: 900.0,
        }
    }
}

impl Demand {
    /// Constant peak demand (for short congested test runs).
    pub fn constant_peak(main_vph: f64, ramp_vph: f64) -> Self {
        Demand {
            cycle_min: 1.0,
            shape: vec![(0.0, 1.0), (1.0, 1.0)],
            main_free_vph: main_vph,
            main_peak_vph: main_vph,
            ramp_free_vph: ramp_vph,
            ramp_peak_vph: ramp_vph,
        }
    }

    /// Peak fraction at simulated time `t` seconds.
    pub fn level(&self, t: f64) -> f64 {
        let m = (t / 60.0).rem_euclid(self.cycle_min.max(1e-9));
        let mut prev = match self.shape.first() {
            Some(p) => *p,
            None => return 0.0,
        };
        for &(x, y) in &self.shape[1..] {
            if m <= x {
                let f = if x > prev.0 {
                    (m - prev.0) / (x - prev.0)
                } else {
                    1.0
                };
                return (prev.1 + (y - prev.1) * f).clamp(0.0, 1.0);
            }
            prev = (x, y);
        }
        prev.1.clamp(0.0, 1.0)
    }

    pub fn main_per_lane_vph(&self, t: f64) -> f64 {
        let l = self.level(t);
        self.main_free_vph + (self.main_peak_vph - self.main_free_vph) * l
    }

    pub fn ramp_vph(&self, t: f64) -> f64 {
        let l = self.level(t);
        self.ramp_free_vph + (self.ramp_peak_vph - self.ramp_free_vph) * l
    }

    /// Whether the profile's numbers make sense.
    pub fn validate(&self) -> crate::Result<()> {
        let ok = self.cycle_min > 0.0
            && self.shape.len() >= 2
            && self.shape.windows(2).all(|w| w[1].0 >= w[0].0)
            && [
                self.main_free_vph,
                self.main_peak_vph,
                self.ramp_free_vph,
                self.ramp_peak_vph,
            ]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0 && *v <= 36_000.0);
        if ok {
            Ok(())
        } else {
            Err(crate::Error::invalid(
                "synthetic demand",
                "cycle must be positive, shape sorted by minute, inflows between 0 and 36000 veh/h",
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_interpolates_and_repeats() {
        let d = Demand::default();
        assert_eq!(d.main_per_lane_vph(0.0), 1000.0);
        assert_eq!(d.main_per_lane_vph(20.0 * 60.0), 1750.0);
        assert!((d.level(11.0 * 60.0) - 0.5).abs() < 1e-9);
        assert_eq!(d.ramp_vph(80.0 * 60.0), d.ramp_vph(20.0 * 60.0));
        assert!(d.validate().is_ok());
        let bad = Demand {
            cycle_min: 0.0,
            ..Demand::default()
        };
        assert!(bad.validate().is_err());
    }
}
