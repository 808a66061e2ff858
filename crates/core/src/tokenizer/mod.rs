//! Motion and map tokenization for SMART: the k-disks motion vocabulary ([`vocab`]), closed-loop
//! ground-truth matching of agent tracks ([`agent`]), 5 m map segments ([`map_tokens`]) and the
//! tokenize → detokenize reconstruction error ([`report`]). Facts: docs/smart.md §1–§3.
//!
//! Frames: a [`PlanePose`] is in the scenario frame; a [`MotionToken`] stores poses in the frame
//! of the pose it starts from (x forward, y left), so [`MotionVocab::apply`] composes a token
//! with any start pose.

pub mod agent;
pub mod map_tokens;
pub mod prepare;
pub mod report;
#[cfg(any(test, feature = "testing"))]
pub mod synthetic;
pub mod vocab;

pub use agent::{AgentTokens, detokenize, tokenize_agents, vehicle_agents};
pub use map_tokens::{MapTokenConfig, MapTokenKind, MapTokens, tokenize_map};
pub use prepare::TokenizeOptions;
pub use report::{ReconstructionReport, reconstruction_error};
pub use vocab::{MotionToken, MotionVocab, VocabConfig};

pub use crate::geometry::PlanePose;

/// Raw steps per motion token: 0.5 s at 10 Hz.
pub const STEPS_PER_TOKEN: usize = 5;

/// Seconds covered by one motion token.
pub const TOKEN_SECONDS: f32 = 0.5;

/// Box used for contour matching of vehicles (docs/smart.md §2.1): length, width in metres.
pub const VEHICLE_BOX: [f32; 2] = [4.8, 2.0];

/// Sum of corner distances between two contours (docs/smart.md §1).
pub fn contour_distance(a: &[[f32; 2]; 4], b: &[[f32; 2]; 4]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum()
}

/// The WOMD fixture for tests: `None` (with a notice) when missing outside CI.
#[cfg(test)]
pub(crate) fn womd_fixture() -> Option<Vec<crate::Scenario>> {
    let p = crate::fixture::fixture("womd/motion_data_one_scenario.tfrecord")?;
    Some(crate::io::read_scenarios(&p).expect("fixture decodes"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::wrap_angle;
    use std::f32::consts::PI;

    #[test]
    fn compose_and_to_local_are_inverse() {
        let base = PlanePose::new(3.0, -2.0, 0.7);
        let local = PlanePose::new(4.0, 1.5, -0.2);
        let g = base.compose(local);
        let back = base.to_local(g);
        assert!((back.x - 4.0).abs() < 1e-5 && (back.y - 1.5).abs() < 1e-5);
        assert!((back.heading + 0.2).abs() < 1e-6);
        // A point 1 m ahead of a pose facing +y lies at +y.
        let up = PlanePose::new(0.0, 0.0, PI / 2.0).compose(PlanePose::new(1.0, 0.0, 0.0));
        assert!(up.x.abs() < 1e-6 && (up.y - 1.0).abs() < 1e-6);
    }

    #[test]
    fn wrap_and_contour() {
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-6);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-6);
        let c = PlanePose::new(1.0, 1.0, 0.0).contour(4.8, 2.0);
        let near =
            |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).abs() < 1e-5 && (p[1] - q[1]).abs() < 1e-5;
        assert!(near(c[0], [3.4, 2.0]) && near(c[1], [3.4, 0.0]), "{c:?}");
        assert!(near(c[2], [-1.4, 0.0]) && near(c[3], [-1.4, 2.0]), "{c:?}");
        let d = contour_distance(&c, &PlanePose::new(1.5, 1.0, 0.0).contour(4.8, 2.0));
        assert!((d - 2.0).abs() < 1e-5);
    }
}
