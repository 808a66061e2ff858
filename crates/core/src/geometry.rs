//! Plane geometry shared across the crate: poses, angle wrapping, oriented boxes, travel
//! direction.
//!
//! Angles are radians, lengths metres. Two wrapping conventions exist on purpose:
//! [`wrap_angle`] is the float32 one TensorFlow computes (`wrap(π) = −π`, range [−π, π)),
//! which the WOSAC metrics and the tokenizer need bit for bit; [`wrap_angle_incl_pi`] maps to
//! (−π, π] in float64 for map and policy geometry.

use crate::scenario::{ObjectState, Scenario};
use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Where an object is: box centre (metres, scenario frame, with height) and yaw (radians, CCW
/// from +x), in float64. What policies produce and the rollout engine integrates (positions
/// lie kilometres from the origin, where float32 steps are a fraction of a millimetre and
/// would drift over a rollout) and what the page draws.
///
/// [`PlanePose`] is the same pose in the ground plane in float32, as the tokenizer and SMART
/// compute (SMART's reference runs in float32): drop the height and round, usually after
/// moving the origin near the agents ([`Pose::plane`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: DVec3,
    pub heading: f64,
}

impl Pose {
    /// The ground-plane position, metres.
    pub fn xy(self) -> DVec2 {
        self.position.truncate()
    }

    /// This pose as a [`PlanePose`] relative to `origin` (metres), rounded to float32.
    pub fn plane(self, origin: DVec2) -> PlanePose {
        PlanePose {
            x: (self.position.x - origin.x) as f32,
            y: (self.position.y - origin.y) as f32,
            heading: self.heading as f32,
        }
    }
}

/// A pose in the ground plane in float32: position `x`, `y` (metres) and heading (radians,
/// CCW from +x). Motion tokens, their contours and SMART's relative features are computed on
/// it; [`Pose`] (float64, with height) is the rollout engine's pose it is taken from.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanePose {
    pub x: f32,
    pub y: f32,
    pub heading: f32,
}

impl PlanePose {
    pub const fn new(x: f32, y: f32, heading: f32) -> Self {
        PlanePose { x, y, heading }
    }

    /// `local` (given in this pose's frame) expressed in the frame this pose lives in.
    pub fn compose(self, local: PlanePose) -> PlanePose {
        let (s, c) = self.heading.sin_cos();
        PlanePose {
            x: self.x + c * local.x - s * local.y,
            y: self.y + s * local.x + c * local.y,
            heading: wrap_angle(self.heading + local.heading),
        }
    }

    /// `global` expressed in this pose's frame (inverse of [`PlanePose::compose`]).
    pub fn to_local(self, global: PlanePose) -> PlanePose {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (global.x - self.x, global.y - self.y);
        PlanePose {
            x: c * dx + s * dy,
            y: -s * dx + c * dy,
            heading: wrap_angle(global.heading - self.heading),
        }
    }

    /// Euclidean distance between the positions, metres.
    pub fn distance(self, other: PlanePose) -> f32 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// Box corners in the fixed order left-front, right-front, right-back, left-back.
    pub fn contour(self, length: f32, width: f32) -> [[f32; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (0.5 * length, 0.5 * width);
        [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)]
            .map(|(lx, ly)| [self.x + c * lx - s * ly, self.y + s * lx + c * ly])
    }

    /// Whether every field is finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.heading.is_finite()
    }
}

/// `((a + π) floormod 2π) − π` in float32, as TensorFlow computes it (wrap(π) = −π).
pub fn wrap_angle(a: f32) -> f32 {
    let two_pi = 2.0 * std::f32::consts::PI;
    let x = a + std::f32::consts::PI;
    let m = x % two_pi;
    let m = if m != 0.0 && (m < 0.0) != (two_pi < 0.0) {
        m + two_pi
    } else {
        m
    };
    m - std::f32::consts::PI
}

/// [`wrap_angle`]'s convention, [−π, π), in float64.
pub fn wrap_angle_f64(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Wraps an angle to (−π, π] (π stays π), float64.
pub fn wrap_angle_incl_pi(a: f64) -> f64 {
    let r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r - std::f64::consts::TAU
    } else {
        r
    }
}

/// [`wrap_angle_incl_pi`] computed as `(a + π) mod 2π − π`, which rounds small angles
/// differently (by about 1e-16). The synthetic freeway map and generator use it so that their
/// output stays the same bit for bit; fold it into [`wrap_angle_incl_pi`] when the synthetic
/// fixtures are next regenerated.
pub fn wrap_angle_incl_pi_shifted(a: f64) -> f64 {
    use std::f64::consts::PI;
    let r = (a + PI).rem_euclid(2.0 * PI) - PI;
    if r <= -PI { r + 2.0 * PI } else { r }
}

/// Box corners of a state in the ground plane, metres: front-left, front-right, rear-right,
/// rear-left.
pub fn box_corners(s: &ObjectState) -> [DVec2; 4] {
    let c = s.center.truncate();
    let (sin, cos) = f64::from(s.heading).sin_cos();
    let f = DVec2::new(cos, sin) * f64::from(s.length()) / 2.0;
    let l = DVec2::new(-sin, cos) * f64::from(s.width()) / 2.0;
    [c + f + l, c + f - l, c - f - l, c - f + l]
}

/// Whether two oriented boxes intersect (separating axis theorem).
pub fn boxes_overlap(a: &ObjectState, b: &ObjectState) -> bool {
    let reach = (f64::from(a.length())
        + f64::from(a.width())
        + f64::from(b.length())
        + f64::from(b.width()))
        / 2.0;
    if (a.center.truncate() - b.center.truncate()).length() > reach {
        return false;
    }
    let (ca, cb) = (box_corners(a), box_corners(b));
    for poly in [&ca, &cb] {
        for i in 0..2 {
            let axis = (poly[i + 1] - poly[i]).perp();
            let (mut amin, mut amax) = (f64::INFINITY, f64::NEG_INFINITY);
            for p in &ca {
                let v = p.dot(axis);
                amin = amin.min(v);
                amax = amax.max(v);
            }
            let (mut bmin, mut bmax) = (f64::INFINITY, f64::NEG_INFINITY);
            for p in &cb {
                let v = p.dot(axis);
                bmin = bmin.min(v);
                bmax = bmax.max(v);
            }
            if amax <= bmin || bmax <= amin {
                return false;
            }
        }
    }
    true
}

/// Projection of `p` on the segment from `a` along `d` (`= b − a`): the ratio `t` of the foot
/// `a + t·d` on the line (unclamped; NaN on a point segment) and the segment's point nearest
/// to `p` (`t` clamped to [0, 1]). Float64, for map geometry.
pub fn project_on_segment(p: DVec2, a: DVec2, d: DVec2) -> (f64, DVec2) {
    let t = (p - a).dot(d) / d.length_squared();
    (t, a + d * t.clamp(0.0, 1.0))
}

/// The ratio `t` of [`project_on_segment`] in float32, in the WOSAC metrics' order of
/// operations, from `ps = p − a`; 0 on a point segment.
pub fn segment_ratio_f32(ps: [f32; 2], d: [f32; 2]) -> f32 {
    let den = d[0] * d[0] + d[1] * d[1];
    if den == 0.0 {
        0.0
    } else {
        (ps[0] * d[0] + ps[1] * d[1]) / den
    }
}

/// Unit vector of the dominant direction of travel, from each track's (first, last) valid
/// position; opposite directions fold onto one axis (both carriageways count). +x when
/// nothing moves.
pub fn travel_axis(spans: impl IntoIterator<Item = (DVec2, DVec2)>) -> DVec2 {
    let mut sum = DVec2::ZERO;
    for (a, b) in spans {
        let d = b - a;
        sum += if d.dot(sum) < 0.0 { -d } else { d };
    }
    sum.try_normalize().unwrap_or(DVec2::X)
}

/// [`travel_axis`] of a scenario's log: each track from its first to its last valid position.
pub fn logged_travel_axis(s: &Scenario) -> DVec2 {
    travel_axis(s.tracks.iter().filter_map(|t| {
        let mut valid = t
            .states
            .iter()
            .filter(|x| x.valid)
            .map(|x| x.center.truncate());
        let first = valid.next()?;
        Some((first, valid.next_back().unwrap_or(first)))
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_projection_is_bit_identical_to_the_formulas_it_replaced() {
        use rand::Rng;
        let mut rng = crate::rng::stream(1, 2, 3);
        let mut r = |k: f64| rng.random_range(-k..k);
        for n in 0..2000 {
            // some point segments, some far from the origin
            let scale = if n % 3 == 0 { 5e3 } else { 50.0 };
            let (p, a) = (
                DVec2::new(r(scale), r(scale)),
                DVec2::new(r(scale), r(scale)),
            );
            let d = if n % 50 == 0 {
                DVec2::ZERO
            } else {
                DVec2::new(r(40.0), r(40.0))
            };
            let (t, foot) = project_on_segment(p, a, d);
            // map/lanes.rs and map/edges.rs
            let t0 = (p - a).dot(d) / d.length_squared();
            assert_eq!(t.to_bits(), t0.to_bits());
            let (c, e) = (a + d * t0.clamp(0.0, 1.0), a + t0.clamp(0.0, 1.0) * d);
            for q in [c, e] {
                assert_eq!(
                    (foot.x.to_bits(), foot.y.to_bits()),
                    (q.x.to_bits(), q.y.to_bits())
                );
            }
            // metrics/features/{map,traffic_light}.rs
            let (ps, d32) = (
                [(p.x - a.x) as f32, (p.y - a.y) as f32],
                [d.x as f32, d.y as f32],
            );
            let den = d32[0] * d32[0] + d32[1] * d32[1];
            let t32 = if den == 0.0 {
                0.0
            } else {
                (ps[0] * d32[0] + ps[1] * d32[1]) / den
            };
            assert_eq!(segment_ratio_f32(ps, d32).to_bits(), t32.to_bits());
        }
        let (t, foot) = project_on_segment(DVec2::new(3.0, 4.0), DVec2::ZERO, DVec2::X * 2.0);
        assert_eq!((t, foot), (1.5, DVec2::new(2.0, 0.0)));
        assert_eq!(segment_ratio_f32([1.0, 1.0], [0.0, 0.0]), 0.0);
    }

    #[test]
    fn the_two_conventions_differ_only_at_pi() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(std::f32::consts::PI), -std::f32::consts::PI);
        assert_eq!(wrap_angle_f64(PI), -PI);
        assert_eq!(wrap_angle_incl_pi(PI), PI);
        assert_eq!(wrap_angle_incl_pi(-PI), PI);
        for a in [0.3, -2.0, 3.0 * PI / 2.0, -7.0] {
            assert!(
                (wrap_angle_f64(a) - wrap_angle_incl_pi(a)).abs() < 1e-12,
                "{a}"
            );
            assert!((f64::from(wrap_angle(a as f32)) - wrap_angle_f64(a)).abs() < 1e-5);
        }
    }

    #[test]
    fn the_f32_wrap_matches_rem_euclid_bit_for_bit() {
        use std::f32::consts::PI;
        for k in -2000..2000 {
            let a = k as f32 * 0.00731;
            assert_eq!(wrap_angle(a), -PI + (a + PI).rem_euclid(2.0 * PI), "{a}");
        }
    }

    #[test]
    fn travel_axis_folds_both_directions() {
        let spans = [
            (DVec2::ZERO, DVec2::new(10.0, 0.0)),
            (DVec2::new(50.0, 4.0), DVec2::new(30.0, 4.0)),
        ];
        assert_eq!(travel_axis(spans), DVec2::X);
        assert_eq!(travel_axis([]), DVec2::X);
    }
}
