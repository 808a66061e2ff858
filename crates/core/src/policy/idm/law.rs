//! The IDM acceleration law (Treiber, Hennecke & Helbing 2000; docs/idm.md), written once:
//! [`IdmParams::next_speed`](super::IdmParams::next_speed) steps it with SUMO's sub-steps and
//! clamps for the policy, and the generator's IDM+ drivers combine the same two terms by `min`
//! (Schakel et al. 2010) with their own extras (gap floor, braking bound).

/// The car-following parameters the law reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdmLaw {
    a: f64,
    t: f64,
    s0: f64,
    delta: f64,
    /// 2·√(a·b), the braking-strategy denominator of s*.
    two_sqrt_ab: f64,
}

impl IdmLaw {
    /// The law with maximum acceleration `a` and comfortable deceleration `b` (m/s²), time
    /// headway `t` (s), standstill gap `s0` (m) and acceleration exponent `delta`.
    pub fn new(a: f64, b: f64, t: f64, s0: f64, delta: f64) -> Self {
        IdmLaw {
            a,
            t,
            s0,
            delta,
            two_sqrt_ab: 2.0 * (a * b).sqrt(),
        }
    }

    /// Desired gap s*(v, Δv) = s0 + max(0, v·T + v·(v − vl) / (2·√(a·b))), m.
    #[inline]
    pub fn desired_gap(&self, v: f64, vl: f64) -> f64 {
        self.s0 + (v * self.t + v * (v - vl) / self.two_sqrt_ab).max(0.0)
    }

    /// Free-road term (v / v0)^δ.
    #[inline]
    pub fn free_term(&self, v: f64, v0: f64) -> f64 {
        let r = v / v0;
        if self.delta == 4.0 {
            let r2 = r * r;
            r2 * r2
        } else {
            r.powf(self.delta)
        }
    }

    /// Interaction term (s* / s)² at bumper gap `gap` (m) behind a leader driving `vl`
    /// (m/s); infinite for a gap of zero or less.
    #[inline]
    pub fn interaction_term(&self, v: f64, vl: f64, gap: f64) -> f64 {
        if gap > 0.0 {
            let q = self.desired_gap(v, vl) / gap;
            q * q
        } else {
            f64::INFINITY
        }
    }

    /// IDM acceleration a·(1 − (v/v0)^δ − (s*/s)²), m/s²; `leader` = (bumper gap m, leader
    /// speed m/s), `None` on a free road.
    #[inline]
    pub fn acceleration(&self, v: f64, v0: f64, leader: Option<(f64, f64)>) -> f64 {
        let free = self.free_term(v, v0);
        match leader {
            Some((gap, vl)) => self.a * (1.0 - free - self.interaction_term(v, vl, gap)),
            None => self.a * (1.0 - free),
        }
    }

    /// IDM+ acceleration a·min(1 − (v/v0)^δ, 1 − (s*/s)²), m/s² (Schakel et al. 2010).
    #[inline]
    pub fn acceleration_plus(&self, v: f64, v0: f64, leader: Option<(f64, f64)>) -> f64 {
        let free = 1.0 - self.free_term(v, v0);
        match leader {
            Some((gap, vl)) => self.a * free.min(1.0 - self.interaction_term(v, vl, gap)),
            None => self.a * free,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terms_match_the_textbook_formulas() {
        // SUMO's passenger-car defaults: a 2.6, b 4.5, T 1.0, s0 2.5, δ 4
        let law = IdmLaw::new(2.6, 4.5, 1.0, 2.5, 4.0);
        let (v, vl, gap) = (10.0f64, 8.0f64, 20.0f64);
        let s_star = 2.5 + 10.0 * 1.0 + 10.0 * 2.0 / (2.0 * (2.6f64 * 4.5).sqrt());
        assert_eq!(law.desired_gap(v, vl), s_star);
        let free = (v / 30.0).powi(4);
        let inter = (s_star / gap).powi(2);
        assert!(
            (law.acceleration(v, 30.0, Some((gap, vl))) - 2.6 * (1.0 - free - inter)).abs() < 1e-12
        );
        assert!(
            (law.acceleration_plus(v, 30.0, Some((gap, vl))) - 2.6 * (1.0 - free).min(1.0 - inter))
                .abs()
                < 1e-12
        );
        // A faster leader never shrinks s* below s0; a closed gap brakes without bound.
        assert_eq!(law.desired_gap(0.0, 20.0), 2.5);
        assert_eq!(
            law.acceleration(v, 30.0, Some((0.0, vl))),
            f64::NEG_INFINITY
        );
        assert_eq!(law.acceleration(30.0, 30.0, None), 0.0);
    }
}
