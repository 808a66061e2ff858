//! Track preprocessing before tokenization (docs/smart.md §2.6): heading clean, short-gap filling,
//! backward extrapolation to a token boundary. Used by the agent tokenizer and by the
//! vocabulary builder.

use super::{PlanePose, STEPS_PER_TOKEN};
use crate::geometry::wrap_angle;
use crate::scenario::{Presence, Track};

/// Preprocessing choices for [`super::agent::tokenize_agents_with`].
#[derive(Clone, Debug, PartialEq)]
pub struct TokenizeOptions {
    /// Gaps of at most this many missing steps between two observations are filled by linear
    /// interpolation (heading unwrapped); longer gaps stay invalid and matching restarts from
    /// the next observed pose. CAT-K fills every gap; noisy camera data argues for a bound.
    pub max_fill_gap: usize,
    /// Extend a track that starts off a token boundary back to that boundary at constant
    /// velocity; a track first seen at the current step gets one history token (docs/smart.md §2.6).
    pub extrapolate_back: bool,
    /// Heading jumps larger than this (rad) between consecutive observations are replaced by
    /// the previous heading (CAT-K: 1.5).
    pub heading_jump: f32,
}

impl Default for TokenizeOptions {
    fn default() -> Self {
        TokenizeOptions {
            max_fill_gap: 10,
            extrapolate_back: true,
            heading_jump: 1.5,
        }
    }
}

/// A track after preprocessing: one pose per step, `valid` where observed, filled or
/// extrapolated, `observed` only where the raw state was valid.
pub(crate) struct PreparedTrack {
    pub poses: Vec<PlanePose>,
    pub valid: Vec<bool>,
}

pub(crate) fn prepare_track(
    track: &Track,
    num_steps: usize,
    current_index: usize,
    opts: &TokenizeOptions,
) -> PreparedTrack {
    let mut poses = vec![PlanePose::default(); num_steps];
    let mut valid = vec![false; num_steps];
    let mut last_heading: Option<f32> = None;
    for (t, s) in track.states.iter().enumerate().take(num_steps) {
        let p = PlanePose::new(s.center.x as f32, s.center.y as f32, s.heading);
        if !s.valid || !p.is_finite() {
            continue;
        }
        let mut p = p;
        if let Some(h) = last_heading
            && wrap_angle(p.heading - h).abs() > opts.heading_jump
        {
            p.heading = h;
        }
        last_heading = Some(p.heading);
        poses[t] = p;
        valid[t] = true;
    }
    // Fill short gaps.
    let observed: Vec<usize> = (0..num_steps).filter(|&t| valid[t]).collect();
    for w in observed.windows(2) {
        let (a, b) = (w[0], w[1]);
        let missing = b - a - 1;
        if missing == 0 || missing > opts.max_fill_gap {
            continue;
        }
        let (pa, pb) = (poses[a], poses[b]);
        let dh = wrap_angle(pb.heading - pa.heading);
        for t in a + 1..b {
            let f = (t - a) as f32 / (b - a) as f32;
            poses[t] = PlanePose::new(
                pa.x + f * (pb.x - pa.x),
                pa.y + f * (pb.y - pa.y),
                wrap_angle(pa.heading + f * dh),
            );
            valid[t] = true;
        }
    }
    if opts.extrapolate_back {
        extrapolate_back(track, &mut poses, &mut valid, current_index);
    }
    PreparedTrack { poses, valid }
}

/// Every run of valid steps that starts off a boundary is extended back to it at constant
/// velocity (over invalid steps only); a run starting at the current step gets 5 more steps.
fn extrapolate_back(
    track: &Track,
    poses: &mut [PlanePose],
    valid: &mut [bool],
    current_index: usize,
) {
    let n = poses.len();
    for s in 1..n {
        if !valid[s] || valid[s - 1] {
            continue;
        }
        let mut back = s % STEPS_PER_TOKEN;
        if back == 0 && s == current_index {
            back = STEPS_PER_TOKEN;
        }
        if back == 0 {
            continue;
        }
        let velocity = track
            .states
            .get(s)
            .filter(|st| st.present.has(Presence::VELOCITY_X) && st.velocity.is_finite())
            .map(|st| [st.velocity.x, st.velocity.y])
            .or_else(|| {
                (s + 1 < n && valid[s + 1]).then(|| {
                    [
                        (poses[s + 1].x - poses[s].x) * 10.0,
                        (poses[s + 1].y - poses[s].y) * 10.0,
                    ]
                })
            })
            .unwrap_or([0.0, 0.0]);
        let dt = crate::scenario::STEP_SECONDS as f32;
        for j in 1..=back.min(s) {
            let t = s - j;
            if valid[t] {
                break;
            }
            let p = poses[s];
            poses[t] = PlanePose::new(
                p.x - velocity[0] * dt * j as f32,
                p.y - velocity[1] * dt * j as f32,
                p.heading,
            );
            valid[t] = true;
        }
    }
}
