//! Kinematic features (docs/wosac.md §4.1–4.4): linear speed and acceleration, angular speed and
//! acceleration, by central differences over the whole trajectory, plus their validity masks.

use crate::geometry::wrap_angle;

/// Seconds per step of WOSAC scenarios.
pub const DT: f32 = 0.1;

/// `(s[t+1] − s[t−1]) / 2`, `pad` at both ends.
pub fn central_diff(s: &[f32], pad: f32) -> Vec<f32> {
    let n = s.len();
    (0..n)
        .map(|t| {
            if t == 0 || t + 1 >= n {
                pad
            } else {
                (s[t + 1] - s[t - 1]) / 2.0
            }
        })
        .collect()
}

/// `v[t−1] ∧ v[t+1]`, `pad` at both ends.
pub fn central_and(v: &[bool], pad: bool) -> Vec<bool> {
    let n = v.len();
    (0..n)
        .map(|t| {
            if t == 0 || t + 1 >= n {
                pad
            } else {
                v[t - 1] && v[t + 1]
            }
        })
        .collect()
}

/// Per-step kinematics of one object over its full trajectory (NaN where undefined).
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// m/s, 3D.
    pub linear_speed: Vec<f32>,
    /// m/s², change of speed magnitude.
    pub linear_acceleration: Vec<f32>,
    /// rad/s.
    pub angular_speed: Vec<f32>,
    /// rad/s².
    pub angular_acceleration: Vec<f32>,
}

/// Kinematics from positions and headings sampled every [`DT`] seconds.
pub fn kinematics(x: &[f32], y: &[f32], z: &[f32], heading: &[f32]) -> Kinematics {
    let (dx, dy, dz) = (
        central_diff(x, f32::NAN),
        central_diff(y, f32::NAN),
        central_diff(z, f32::NAN),
    );
    let linear_speed: Vec<f32> = (0..x.len())
        .map(|t| (dx[t] * dx[t] + dy[t] * dy[t] + dz[t] * dz[t]).sqrt() / DT)
        .collect();
    let linear_acceleration = central_diff(&linear_speed, f32::NAN)
        .into_iter()
        .map(|d| d / DT)
        .collect();
    let dh_step: Vec<f32> = central_diff(heading, f32::NAN)
        .into_iter()
        .map(|d| wrap_angle(d * 2.0) / 2.0)
        .collect();
    let angular_speed = dh_step.iter().map(|d| d / DT).collect();
    let dt2 = 0.01f32; // f32(0.1 ** 2) as the reference computes it
    let angular_acceleration = central_diff(&dh_step, f32::NAN)
        .into_iter()
        .map(|d| wrap_angle(d * 2.0) / 2.0 / dt2)
        .collect();
    Kinematics {
        linear_speed,
        linear_acceleration,
        angular_speed,
        angular_acceleration,
    }
}

/// 2D speed `‖(Δx, Δy)‖/dt` by central differences (used by time-to-collision).
pub fn planar_speed(x: &[f32], y: &[f32]) -> Vec<f32> {
    let (dx, dy) = (central_diff(x, f32::NAN), central_diff(y, f32::NAN));
    dx.iter()
        .zip(&dy)
        .map(|(a, b)| (a * a + b * b).sqrt() / DT)
        .collect()
}

/// Speed validity on the future window: `V[f−1] ∧ V[f+1]`, false at both ends.
pub fn speed_validity(valid: &[bool]) -> Vec<bool> {
    central_and(valid, false)
}

/// Acceleration validity: speed validity applied twice (false at f ∈ {0, 1, n−2, n−1}).
pub fn acceleration_validity(valid: &[bool]) -> Vec<bool> {
    central_and(&speed_validity(valid), false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn central_difference_hand_case() {
        assert_eq!(
            central_diff(&[0.0, 0.5, 1.5, 2.0, 3.5], 7.0),
            [7.0, 0.75, 0.75, 1.0, 7.0]
        );
    }

    #[test]
    fn central_and_hand_case() {
        assert_eq!(
            central_and(&[true, false, true, true, false], true),
            [true, true, false, false, true]
        );
    }

    #[test]
    fn wrap_is_half_open() {
        let pi = std::f32::consts::PI;
        assert_eq!(wrap_angle(pi), -pi);
        assert_eq!(wrap_angle(0.0), 0.0);
        assert!((wrap_angle(3.0 * pi / 2.0) + pi / 2.0).abs() < 1e-6);
        assert!((wrap_angle(-3.0 * pi / 2.0) - pi / 2.0).abs() < 1e-6);
    }

    #[test]
    fn constant_acceleration_and_turn_rate() {
        // x = t²/2 · a with a = 2 m/s²; heading turning 0.3 rad/s across the ±π seam.
        let n = 12;
        let t: Vec<f32> = (0..n).map(|i| i as f32 * DT).collect();
        let x: Vec<f32> = t.iter().map(|t| t * t).collect();
        let zero = vec![0.0; n];
        let h: Vec<f32> = t.iter().map(|t| wrap_angle(3.0 + 0.3 * t)).collect();
        let k = kinematics(&x, &zero, &zero, &h);
        assert!(k.linear_speed[0].is_nan() && k.linear_speed[n - 1].is_nan());
        assert!((k.linear_speed[5] - 2.0 * t[5]).abs() < 1e-4);
        assert!((k.linear_acceleration[5] - 2.0).abs() < 1e-2);
        assert!(k.linear_acceleration[1].is_nan() && k.linear_acceleration[n - 2].is_nan());
        for i in 1..n - 1 {
            assert!(
                (k.angular_speed[i] - 0.3).abs() < 1e-3,
                "{i}: {}",
                k.angular_speed[i]
            );
        }
        assert!(k.angular_acceleration[5].abs() < 0.1);
        assert!(k.angular_acceleration[n - 2].is_nan());
    }

    #[test]
    fn validity_masks_pad_the_window() {
        let v = [true; 6];
        assert_eq!(speed_validity(&v), [false, true, true, true, true, false]);
        assert_eq!(
            acceleration_validity(&v),
            [false, false, true, true, false, false]
        );
        let gap = [true, true, false, true, true, true];
        // Speed at f needs f−1 and f+1 only (not f itself).
        assert_eq!(
            speed_validity(&gap),
            [false, false, true, false, true, false]
        );
    }
}
