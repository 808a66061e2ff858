//! Intelligent Driver Model, stepped exactly as SUMO 1.28 does (docs/idm.md): internal
//! sub-steps with the leader's speed held, then the vMin/vMax clamps, then an Euler or
//! ballistic position update. [`law`] is the acceleration law itself (also used by the data
//! generator's IDM+ drivers); [`IdmPolicy`] drives scenarios.

pub mod law;
mod policy;

pub use law::IdmLaw;
pub use policy::IdmPolicy;

use crate::error::{Error, Result};
use crate::scenario::STEP_SECONDS;
use serde::{Deserialize, Serialize};

/// How positions follow speeds (SUMO's `--step-method.ballistic`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionUpdate {
    /// Semi-implicit Euler: x' = x + v'·dt (SUMO's default).
    #[default]
    Euler,
    /// x' = x + dt·(v + v')/2.
    Ballistic,
}

/// IDM parameters in SUMO's terms. Missing JSON fields take the defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdmParams {
    /// Desired speed (SUMO `maxSpeed`), m/s; capped by lane limit × `speed_factor` where known.
    pub v0: f64,
    /// Multiplier on the lane speed limit (SUMO `speedFactor`).
    pub speed_factor: f64,
    /// Time headway (SUMO `tau`), s.
    pub t: f64,
    /// Standstill gap (SUMO `minGap`), m.
    pub s0: f64,
    /// Maximum acceleration (SUMO `accel`), m/s².
    pub a: f64,
    /// Comfortable deceleration (SUMO `decel`), m/s².
    pub b: f64,
    /// Acceleration exponent δ.
    pub delta: f64,
    /// Hard braking bound (SUMO `emergencyDecel`), m/s².
    pub b_emergency: f64,
    /// Internal step length (SUMO `stepping`), s; n = max(1, round(dt / stepping)).
    pub stepping: f64,
    pub position_update: PositionUpdate,
    /// How far ahead a leader is searched, m (policy only).
    pub look_ahead: f64,
    /// Seconds between a driver's decisions (SUMO `actionStepLength`; policy only): the
    /// acceleration chosen at a decision is held until the next one. A multiple of the 0.1 s
    /// step; 0.1 (the default) decides at every step. 0.5 decides at SMART's token cadence.
    #[serde(skip_serializing_if = "decides_every_step")]
    pub action_step: f64,
}

fn decides_every_step(action_step: &f64) -> bool {
    *action_step == STEP_SECONDS
}

impl Default for IdmParams {
    /// SUMO's passenger-car IDM defaults, with a freeway desired speed of 30 m/s.
    fn default() -> Self {
        IdmParams {
            v0: 30.0,
            speed_factor: 1.0,
            t: 1.0,
            s0: 2.5,
            a: 2.6,
            b: 4.5,
            delta: 4.0,
            b_emergency: 9.0,
            stepping: 0.25,
            position_update: PositionUpdate::Euler,
            look_ahead: 100.0,
            action_step: STEP_SECONDS,
        }
    }
}

/// Shortest internal step (`stepping`) accepted: 100 sub-steps per 0.1 s step.
pub const MIN_STEPPING: f64 = 1e-3;

impl IdmParams {
    /// Checks every parameter is finite and in its physical range.
    pub fn validate(&self) -> Result<()> {
        let checks: [(&str, f64, bool); 11] = [
            ("v0", self.v0, self.v0 > 0.0),
            ("speed_factor", self.speed_factor, self.speed_factor > 0.0),
            ("t", self.t, self.t >= 0.0),
            ("s0", self.s0, self.s0 > 0.0),
            ("a", self.a, self.a > 0.0),
            ("b", self.b, self.b > 0.0),
            ("delta", self.delta, self.delta > 0.0),
            ("b_emergency", self.b_emergency, self.b_emergency > 0.0),
            ("stepping", self.stepping, self.stepping > 0.0),
            ("look_ahead", self.look_ahead, self.look_ahead >= 0.0),
            ("action_step", self.action_step, self.action_step > 0.0),
        ];
        for (name, value, ok) in checks {
            if !value.is_finite() || !ok {
                return Err(Error::invalid(
                    "IDM parameters",
                    format!("{name} = {value} is out of range (must be finite and positive)"),
                ));
            }
        }
        if self.stepping < MIN_STEPPING {
            return Err(Error::invalid(
                "IDM parameters",
                format!(
                    "stepping = {:e} s is below the limit of {MIN_STEPPING} s (each 0.1 s step \
                     would take {:.0} internal steps)",
                    self.stepping,
                    (0.1 / self.stepping).min(1e300)
                ),
            ));
        }
        let per_step = self.action_step / STEP_SECONDS;
        if per_step < 1.0 - 1e-9 || (per_step - per_step.round()).abs() > 1e-6 {
            return Err(Error::invalid(
                "IDM parameters",
                format!(
                    "action_step = {} s must be a whole multiple of the {STEP_SECONDS} s step",
                    self.action_step
                ),
            ));
        }
        Ok(())
    }

    /// Simulation steps per decision ([`IdmParams::action_step`]), at least 1.
    pub fn steps_per_action(&self) -> usize {
        ((self.action_step / STEP_SECONDS).round() as usize).max(1)
    }

    /// Reads parameters from a JSON file (fields missing from the file keep their defaults).
    pub fn from_json_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let p: IdmParams = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// Number of internal sub-steps per simulation step `dt`.
    pub fn substeps(&self, dt: f64) -> usize {
        ((dt / self.stepping).round() as usize).max(1)
    }

    /// Desired speed on a lane with the given limit (m/s): min(limit × speedFactor, v0).
    pub fn desired_speed(&self, lane_limit: Option<f64>) -> f64 {
        match lane_limit {
            Some(l) if l > 0.0 && l.is_finite() => (l * self.speed_factor).min(self.v0),
            _ => self.v0,
        }
    }

    /// The acceleration law these parameters define.
    pub fn law(&self) -> IdmLaw {
        IdmLaw::new(self.a, self.b, self.t, self.s0, self.delta)
    }

    /// Speed after one step of `dt` from speed `v` with desired speed `v0`.
    /// `leader` = (bumper-to-bumper gap m, leader speed m/s) from the previous step.
    #[inline]
    pub fn next_speed(&self, v: f64, v0: f64, leader: Option<(f64, f64)>, dt: f64) -> f64 {
        let n = self.substeps(dt);
        let h = dt / n as f64;
        let law = self.law();
        let mut w = v;
        match leader {
            Some((mut g, vl)) => {
                for _ in 0..n {
                    let acc = law.acceleration(w, v0, Some((g, vl)));
                    w = (w + acc * h).max(0.0);
                    g -= ((w - vl) * h).max(0.0);
                }
            }
            None => {
                for _ in 0..n {
                    w = (w + law.acceleration(w, v0, None) * h).max(0.0);
                }
            }
        }
        self.clamp(v, v0, w, dt)
    }

    /// SUMO's vMin/vMax clamp of the IDM speed `w` reached from `v`.
    #[inline]
    fn clamp(&self, v: f64, v0: f64, w: f64, dt: f64) -> f64 {
        let b_prime = self.b.max(self.b_emergency.min(1.5));
        let v_min = (v - b_prime * dt)
            .max(0.0)
            .min(w.max((v - self.b_emergency * dt).max(0.0)));
        v_min.max(v0.min(v + self.a * dt).min(w))
    }

    /// Distance travelled in one step from speed `v` to speed `v_next`.
    #[inline]
    pub fn advance(&self, v: f64, v_next: f64, dt: f64) -> f64 {
        match self.position_update {
            PositionUpdate::Euler => v_next * dt,
            PositionUpdate::Ballistic => 0.5 * dt * (v + v_next),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.1;

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-12, "{a} != {b}");
    }

    #[test]
    fn free_road_step_matches_hand_computation() {
        let p = IdmParams::default();
        // acc = 2.6·(1 − (10/30)^4) = 2.6·80/81; n = round(0.1/0.25) → 1.
        let w = 10.0 + 0.1 * 2.6 * 80.0 / 81.0;
        close(p.next_speed(10.0, 30.0, None, DT), w);
        close(p.advance(10.0, w, DT), w * DT);
        let ballistic = IdmParams {
            position_update: PositionUpdate::Ballistic,
            ..p
        };
        close(ballistic.advance(10.0, w, DT), 0.05 * (10.0 + w));
        // At the desired speed the model neither accelerates nor exceeds v0.
        close(p.next_speed(30.0, 30.0, None, DT), 30.0);
    }

    #[test]
    fn approaching_a_stopped_leader_brakes_by_the_idm_term() {
        let p = IdmParams::default();
        let (v, g) = (10.0, 25.0);
        let s_star = 2.5 + 10.0 * 1.0 + 10.0 * 10.0 / (2.0 * (2.6f64 * 4.5).sqrt());
        let acc = 2.6 * (1.0 - (10.0f64 / 30.0).powi(4) - (s_star / g).powi(2));
        assert!(acc < 0.0 && acc > -4.5, "mild braking expected, got {acc}");
        close(p.next_speed(v, 30.0, Some((g, 0.0)), DT), v + acc * DT);
    }

    #[test]
    fn emergency_braking_is_bounded_by_b_emergency() {
        let p = IdmParams::default();
        // Gap 1 m at 20 m/s: IDM wants far more than 9 m/s², the clamp allows v − b_e·dt.
        let v1 = p.next_speed(20.0, 30.0, Some((1.0, 0.0)), DT);
        close(v1, 20.0 - 9.0 * DT);
        // Overlapping boxes (gap ≤ 0) still only brake at the bound.
        close(p.next_speed(20.0, 30.0, Some((-0.5, 0.0)), DT), 20.0 - 0.9);
        // Near standstill the bound stops at 0, never negative.
        close(p.next_speed(0.5, 30.0, Some((0.1, 0.0)), DT), 0.0);
    }

    #[test]
    fn four_internal_steps_match_hand_iteration() {
        let p = IdmParams {
            stepping: 0.025,
            ..IdmParams::default()
        };
        assert_eq!(p.substeps(DT), 4);
        let (v, vl, mut g) = (15.0f64, 10.0f64, 25.0f64);
        let h = 0.025;
        let mut w = v;
        for _ in 0..4 {
            let s_star = 2.5 + (w * 1.0 + w * (w - vl) / (2.0 * (2.6f64 * 4.5).sqrt())).max(0.0);
            let acc = 2.6 * (1.0 - (w / 30.0).powi(4) - (s_star / g).powi(2));
            w = (w + acc * h).max(0.0);
            g -= ((w - vl) * h).max(0.0);
        }
        // Braking milder than b_e·dt and no acceleration: neither clamp is active.
        assert!(w < v && w > v - 0.9, "w = {w}");
        close(p.next_speed(v, 30.0, Some((25.0, vl)), DT), w);
        // One internal step differs from four: the sub-stepping is real.
        let one = IdmParams::default().next_speed(v, 30.0, Some((25.0, vl)), DT);
        assert!((one - w).abs() > 1e-4);
    }

    #[test]
    fn braking_harder_than_b_is_allowed_up_to_b_emergency() {
        let p = IdmParams::default();
        // Gap 15 m at 10 m/s to a stopped leader: IDM asks for about −5.9 m/s² (> b = 4.5).
        let (v, g) = (10.0f64, 15.0f64);
        let s_star = 2.5 + v + v * v / (2.0 * (2.6f64 * 4.5).sqrt());
        let acc = 2.6 * (1.0 - (v / 30.0).powi(4) - (s_star / g).powi(2));
        assert!(acc < -4.5 && acc > -9.0, "acc = {acc}");
        close(p.next_speed(v, 30.0, Some((g, 0.0)), DT), v + acc * DT);
    }

    #[test]
    fn params_round_trip_json_and_reject_bad_values() {
        let p = IdmParams {
            v0: 28.0,
            position_update: PositionUpdate::Ballistic,
            ..IdmParams::default()
        };
        let s = serde_json::to_string(&p).unwrap();
        assert!(s.contains("\"ballistic\""));
        assert_eq!(serde_json::from_str::<IdmParams>(&s).unwrap(), p);
        let partial: IdmParams = serde_json::from_str(r#"{"v0": 25.0}"#).unwrap();
        assert_eq!(partial.v0, 25.0);
        assert_eq!(partial.t, 1.0);
        assert!(serde_json::from_str::<IdmParams>(r#"{"vzero": 25.0}"#).is_err());
        let bad = IdmParams { a: -1.0, ..p };
        assert!(bad.validate().is_err());
        assert!(IdmParams { s0: f64::NAN, ..p }.validate().is_err());
        // 1e-9 s would be 1e8 internal steps per step: a hang, refused naming value and limit
        let e = IdmParams {
            stepping: 1e-9,
            ..p
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("1e-9") && e.contains("limit of 0.001"), "{e}");
        assert_eq!(p.desired_speed(Some(20.0)), 20.0);
        assert_eq!(p.desired_speed(None), 28.0);
    }
}
