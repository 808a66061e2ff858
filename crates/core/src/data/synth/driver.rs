//! Heterogeneous drivers: per-driver parameters drawn from distributions, a mix of
//! car-following laws (IDM+ after Schakel et al. 2010, the free and interaction terms combined
//! by `min`; and Gipps 1981), bounded rationality through action points (a driver keeps its
//! acceleration until the perceived situation changes past a threshold), a Krauss-type safe
//! speed as collision guard, and MOBIL lane-change incentives. The IDM baseline therefore
//! does not own the generator: a share of drivers follow another law, and none of them
//! re-plans every step.

use crate::policy::idm::IdmLaw;
use crate::rng::normal;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// A normal distribution clipped to `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Clipped {
    pub mean: f64,
    pub sd: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Clipped {
    pub const fn new(mean: f64, sd: f64, lo: f64, hi: f64) -> Self {
        Clipped { mean, sd, lo, hi }
    }

    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        (self.mean + self.sd * normal(rng)).clamp(self.lo, self.hi)
    }
}

/// Parameter distributions of one vehicle class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassParams {
    /// Desired speed, m/s.
    pub desired_speed: Clipped,
    /// Desired time headway, s.
    pub time_headway: Clipped,
    /// Standstill gap, m.
    pub min_gap: Clipped,
    /// Maximum acceleration, m/s².
    pub accel: Clipped,
    /// Comfortable deceleration, m/s².
    pub decel: Clipped,
    /// Box length, m.
    pub length: Clipped,
    /// Box width, m.
    pub width: Clipped,
    /// Box height, m.
    pub height: Clipped,
}

/// All driver distributions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriverMix {
    pub car: ClassParams,
    pub truck: ClassParams,
    /// Share of trucks in the inflow.
    pub truck_share: f64,
    /// Perception delay, s (uniform).
    pub reaction_delay_s: (f64, f64),
    /// Standard deviation of the acceleration noise, m/s² (uniform per driver).
    pub accel_noise: (f64, f64),
    /// Correlation time of the acceleration noise, s.
    pub accel_noise_correlation_s: f64,
    /// MOBIL politeness (uniform per driver).
    pub politeness: (f64, f64),
    /// MOBIL switching threshold, m/s² (uniform per driver).
    pub change_threshold: (f64, f64),
    /// Spread of the per-decision random term in the MOBIL incentive, m/s².
    pub change_randomness: f64,
    /// Duration of a lane change, s (uniform per driver).
    pub change_duration_s: (f64, f64),
    /// Share of drivers following Gipps' law instead of IDM+.
    #[serde(default)]
    pub gipps_share: f64,
    /// Perception threshold of an action point: change of the relative speed to the leader,
    /// m/s (uniform per driver); zero re-plans every step.
    #[serde(default)]
    pub action_point_dv: (f64, f64),
    /// Longest time between action points, s (uniform per driver).
    #[serde(default)]
    pub action_point_max_s: (f64, f64),
    /// Lane keeping: s.d. of the smooth lateral wander about the lane centre, metres.
    #[serde(default)]
    pub lane_wander_m: f64,
    /// Time scale of the wander, seconds.
    #[serde(default)]
    pub lane_wander_s: f64,
}

/// A driver's car-following law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FollowingLaw {
    IdmPlus,
    Gipps,
}

impl Default for DriverMix {
    /// Freeway drivers in the ranges of Treiber & Kesting (v0 29–36 m/s free flow on I-24).
    /// The wave speed is about −(jam spacing)/(departure interval out of a jam): with a mean
    /// jam spacing l + s0 ≈ 8 m (12 % trucks), vehicles must leave a jam every ≈ 1.6 s for
    /// −18 km/h. The departure interval grows with the perception delay and shrinks with the
    /// acceleration, so those two were set (delay 0.1–0.4 s, car a ≈ 1.8 m/s²) until the
    /// measured speed sat inside the empirical 15–20 km/h (−17.8 km/h on the 1 h default).
    fn default() -> Self {
        DriverMix {
            car: ClassParams {
                desired_speed: Clipped::new(32.5, 1.8, 29.0, 36.5),
                time_headway: Clipped::new(1.4, 0.25, 0.9, 2.2),
                min_gap: Clipped::new(2.2, 0.5, 1.2, 3.5),
                accel: Clipped::new(1.8, 0.3, 1.0, 2.6),
                decel: Clipped::new(1.8, 0.35, 1.2, 3.0),
                length: Clipped::new(4.7, 0.4, 3.8, 5.8),
                width: Clipped::new(1.85, 0.1, 1.6, 2.1),
                height: Clipped::new(1.6, 0.2, 1.3, 2.1),
            },
            truck: ClassParams {
                desired_speed: Clipped::new(28.0, 1.2, 25.0, 31.0),
                time_headway: Clipped::new(1.7, 0.25, 1.2, 2.4),
                min_gap: Clipped::new(3.0, 0.5, 2.0, 4.5),
                accel: Clipped::new(0.8, 0.15, 0.5, 1.1),
                decel: Clipped::new(1.5, 0.2, 1.0, 2.0),
                length: Clipped::new(15.5, 2.5, 9.0, 19.0),
                width: Clipped::new(2.55, 0.05, 2.4, 2.6),
                height: Clipped::new(3.8, 0.3, 3.0, 4.2),
            },
            truck_share: 0.12,
            reaction_delay_s: (0.1, 0.4),
            accel_noise: (0.08, 0.25),
            accel_noise_correlation_s: 1.5,
            politeness: (0.0, 0.6),
            change_threshold: (0.1, 0.35),
            change_randomness: 0.1,
            change_duration_s: (3.0, 5.0),
            gipps_share: 0.3,
            action_point_dv: (0.15, 0.6),
            action_point_max_s: (0.8, 2.5),
            lane_wander_m: 0.3,
            lane_wander_s: 4.0,
        }
    }
}

/// One driver-vehicle unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Driver {
    pub truck: bool,
    pub v0: f64,
    pub t: f64,
    pub s0: f64,
    pub a: f64,
    pub b: f64,
    pub length: f64,
    pub width: f64,
    pub height: f64,
    /// Perception delay in simulation steps.
    pub delay_steps: usize,
    pub noise_sd: f64,
    pub politeness: f64,
    pub threshold: f64,
    pub change_duration_s: f64,
    pub law: FollowingLaw,
    /// Action point: relative-speed change that makes the driver re-plan, m/s.
    pub ap_dv: f64,
    /// Action point: steps after which the driver re-plans anyway.
    pub ap_max_steps: u32,
}

fn uniform(rng: &mut impl Rng, (lo, hi): (f64, f64)) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

impl DriverMix {
    /// Draws a driver; `dt` is the simulation step (for the delay in steps).
    pub fn sample(&self, rng: &mut impl Rng, dt: f64, max_delay_steps: usize) -> Driver {
        let truck = rng.random::<f64>() < self.truck_share;
        self.sample_class(rng, truck, dt, max_delay_steps)
    }

    /// Draws a driver of the given class.
    pub fn sample_class(
        &self,
        rng: &mut impl Rng,
        truck: bool,
        dt: f64,
        max_delay_steps: usize,
    ) -> Driver {
        let c = if truck { &self.truck } else { &self.car };
        let delay = uniform(rng, self.reaction_delay_s);
        let law = if rng.random::<f64>() < self.gipps_share {
            FollowingLaw::Gipps
        } else {
            FollowingLaw::IdmPlus
        };
        let ap_dv = uniform(rng, self.action_point_dv);
        let ap_max = uniform(rng, self.action_point_max_s);
        Driver {
            truck,
            v0: c.desired_speed.sample(rng),
            t: c.time_headway.sample(rng),
            s0: c.min_gap.sample(rng),
            a: c.accel.sample(rng),
            b: c.decel.sample(rng),
            length: c.length.sample(rng),
            width: c.width.sample(rng),
            height: c.height.sample(rng),
            delay_steps: ((delay / dt).round() as usize).min(max_delay_steps),
            noise_sd: uniform(rng, self.accel_noise),
            politeness: uniform(rng, self.politeness),
            threshold: uniform(rng, self.change_threshold),
            change_duration_s: uniform(rng, self.change_duration_s),
            law,
            ap_dv,
            ap_max_steps: ((ap_max / dt).round() as u32).max(1),
        }
    }
}

/// Physical braking limit, m/s².
pub const MAX_BRAKE: f64 = 9.0;

impl Driver {
    /// Acceleration by the driver's law at speed `v` behind a leader at bumper gap `gap`
    /// driving `vl` (`None`: free road). Bounded below by −[`MAX_BRAKE`].
    pub fn accel(&self, v: f64, gap: f64, vl: Option<f64>) -> f64 {
        match self.law {
            FollowingLaw::IdmPlus => self.idm_plus(v, gap, vl),
            FollowingLaw::Gipps => self.gipps(v, gap, vl),
        }
    }

    /// Gipps (1981): the lower of a free-road speed and the speed from which the driver can
    /// stop behind a leader braking at `b`, reached over the driver's planning time
    /// τ = 2/3 of the desired headway, as an acceleration.
    pub fn gipps(&self, v: f64, gap: f64, vl: Option<f64>) -> f64 {
        let tau = (0.66 * self.t).max(0.5);
        let r = (v / self.v0).max(0.0);
        let free = v + 2.5 * self.a * tau * (1.0 - r) * (0.025 + r).sqrt();
        let target = match vl {
            None => free,
            Some(vl) => {
                let b = self.b;
                let room = b * b * tau * tau + b * (2.0 * (gap - self.s0) - v * tau + vl * vl / b);
                free.min(-b * tau + room.max(0.0).sqrt())
            }
        };
        ((target - v) / tau).clamp(-MAX_BRAKE, self.a)
    }

    /// IDM+ acceleration: the IDM law's two terms combined by `min` ([`IdmLaw`]), with the
    /// gap floored at 0.1 m and braking bounded by −[`MAX_BRAKE`].
    pub fn idm_plus(&self, v: f64, gap: f64, vl: Option<f64>) -> f64 {
        let law = IdmLaw::new(self.a, self.b, self.t, self.s0, 4.0);
        let leader = vl.map(|vl| (gap.max(0.1), vl));
        law.acceleration_plus(v, self.v0, leader).max(-MAX_BRAKE)
    }

    /// Krauss safe speed: the highest speed from which the driver can still stop behind a
    /// leader braking at `MAX_BRAKE`-level emergency deceleration, with reaction time `tau`.
    pub fn safe_speed(&self, gap: f64, vl: f64, v: f64, tau: f64) -> f64 {
        let b = 6.0;
        vl + (gap - vl * tau) / ((v + vl) / (2.0 * b) + tau)
    }
}
