//! Agent tracks → motion tokens by closed-loop ("rolling") matching (smart.md §2.4), after the
//! preprocessing of §2.6 (heading clean, short-gap filling, backward extrapolation), and tokens
//! → 10 Hz poses.

use super::vocab::MotionVocab;
use super::{STEPS_PER_TOKEN, TokenPose, wrap_angle};
use crate::scenario::{ObjectType, Presence, Scenario, Track};

/// Tokens of every agent of one scenario. Boundaries at steps 0, 5, …, 5K
/// (K = (num_steps − 1) / 5 = 18 for 91 steps); the current step 10 is boundary 2.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct AgentTokens {
    /// Index into `Scenario::tracks` of each agent.
    pub track_indices: Vec<usize>,
    pub object_type: Vec<ObjectType>,
    /// Mean length, width, height over the valid steps, metres.
    pub size: Vec<[f32; 3]>,
    /// `[agent][k]`, k < K: the token moving boundary k → k+1 (0 where invalid).
    pub tokens: Vec<Vec<u32>>,
    /// `[agent][k]`: both boundary states observed (after preprocessing), so the token is real.
    pub valid: Vec<Vec<bool>>,
    /// `[agent][k]`, k ≤ K: the closed-loop pose at boundary k: the accumulated token pose, or
    /// the observed pose where matching restarts after a gap. Where `pose_valid` is false the
    /// last known pose is carried (finite, but meaningless).
    pub poses: Vec<Vec<TokenPose>>,
    /// `[agent][k]`, k ≤ K: whether the agent has a pose at boundary k.
    pub pose_valid: Vec<Vec<bool>>,
}

impl AgentTokens {
    /// Number of agents.
    pub fn len(&self) -> usize {
        self.track_indices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.track_indices.is_empty()
    }

    /// Number of tokens per agent (K).
    pub fn num_tokens(&self) -> usize {
        self.tokens.first().map_or(0, |t| t.len())
    }
}

/// Boundary index of a raw step (`step / 5`); the current step 10 is boundary 2.
pub fn boundary_of_step(step: usize) -> usize {
    step / STEPS_PER_TOKEN
}

/// Number of whole tokens in a scenario of `num_steps` steps: (num_steps − 1) / 5.
pub fn tokens_per_scenario(num_steps: usize) -> usize {
    num_steps.saturating_sub(1) / STEPS_PER_TOKEN
}

/// Vehicles valid at the current step (the agents a freeway model simulates), ascending.
pub fn vehicle_agents(scenario: &Scenario) -> Vec<usize> {
    scenario
        .sim_agent_indices()
        .into_iter()
        .filter(|&i| scenario.tracks[i].object_type == ObjectType::Vehicle)
        .collect()
}

/// Preprocessing choices for [`tokenize_agents_with`].
#[derive(Clone, Debug, PartialEq)]
pub struct TokenizeOptions {
    /// Gaps of at most this many missing steps between two observations are filled by linear
    /// interpolation (heading unwrapped); longer gaps stay invalid and matching restarts from
    /// the next observed pose. CAT-K fills every gap; noisy camera data argues for a bound.
    pub max_fill_gap: usize,
    /// Extend a track that starts off a token boundary back to that boundary at constant
    /// velocity; a track first seen at the current step gets one history token (smart.md §2.6).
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
    pub poses: Vec<TokenPose>,
    pub valid: Vec<bool>,
}

pub(crate) fn prepare_track(
    track: &Track,
    num_steps: usize,
    current_index: usize,
    opts: &TokenizeOptions,
) -> PreparedTrack {
    let mut poses = vec![TokenPose::default(); num_steps];
    let mut valid = vec![false; num_steps];
    let mut last_heading: Option<f32> = None;
    for (t, s) in track.states.iter().enumerate().take(num_steps) {
        let p = TokenPose::new(s.center.x as f32, s.center.y as f32, s.heading);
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
            poses[t] = TokenPose::new(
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
    poses: &mut [TokenPose],
    valid: &mut [bool],
    current_index: usize,
) {
    let n = poses.len();
    for s in 1..n {
        if !(valid[s] && !valid[s - 1]) {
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
            poses[t] = TokenPose::new(
                p.x - velocity[0] * dt * j as f32,
                p.y - velocity[1] * dt * j as f32,
                p.heading,
            );
            valid[t] = true;
        }
    }
}

/// Closed-loop matching with the default [`TokenizeOptions`].
pub fn tokenize_agents(scenario: &Scenario, vocab: &MotionVocab, agents: &[usize]) -> AgentTokens {
    tokenize_agents_with(scenario, vocab, agents, &TokenizeOptions::default())
}

/// Closed-loop matching: each token is matched from the accumulated pose of the tokens before
/// it (not the observed pose), so the tokenized track cannot drift away from the data; after a
/// gap matching restarts from the next valid pose. Agent indices outside the scenario are
/// skipped.
pub fn tokenize_agents_with(
    scenario: &Scenario,
    vocab: &MotionVocab,
    agents: &[usize],
    opts: &TokenizeOptions,
) -> AgentTokens {
    let n = scenario.num_steps();
    let k_max = tokens_per_scenario(n);
    let mut out = AgentTokens::default();
    for &a in agents {
        let Some(track) = scenario.tracks.get(a) else {
            continue;
        };
        let prep = prepare_track(track, n, scenario.current_index, opts);
        let mut tokens = vec![0u32; k_max];
        let mut valid = vec![false; k_max];
        let mut poses = vec![TokenPose::default(); k_max + 1];
        let mut pose_valid = vec![false; k_max + 1];
        let mut current: Option<TokenPose> = prep
            .valid
            .first()
            .copied()
            .unwrap_or(false)
            .then(|| prep.poses[0]);
        let mut carried = current.unwrap_or_else(|| first_valid_pose(&prep));
        poses[0] = carried;
        pose_valid[0] = current.is_some();
        for k in 0..k_max {
            let end = (k + 1) * STEPS_PER_TOKEN;
            let next = match current {
                Some(from) if prep.valid[end] => {
                    let idx = vocab.nearest_end(from, prep.poses[end]);
                    tokens[k] = idx as u32;
                    valid[k] = true;
                    Some(vocab.end_pose(idx, from))
                }
                _ => prep.valid[end].then(|| prep.poses[end]),
            };
            current = next;
            if let Some(p) = next {
                carried = p;
            }
            poses[k + 1] = carried;
            pose_valid[k + 1] = next.is_some();
        }
        out.track_indices.push(a);
        out.object_type.push(track.object_type);
        out.size.push(mean_size(track));
        out.tokens.push(tokens);
        out.valid.push(valid);
        out.poses.push(poses);
        out.pose_valid.push(pose_valid);
    }
    out
}

fn first_valid_pose(prep: &PreparedTrack) -> TokenPose {
    prep.valid
        .iter()
        .position(|v| *v)
        .map_or(TokenPose::default(), |t| prep.poses[t])
}

fn mean_size(track: &Track) -> [f32; 3] {
    let mut acc = [0f64; 3];
    let mut n = 0usize;
    for s in track
        .states
        .iter()
        .filter(|s| s.valid && s.size.is_finite())
    {
        acc[0] += s.size.x as f64;
        acc[1] += s.size.y as f64;
        acc[2] += s.size.z as f64;
        n += 1;
    }
    if n == 0 {
        return [0.0; 3];
    }
    acc.map(|v| (v / n as f64) as f32)
}

/// Poses at every 0.1 s step after `start`, 5 per token. Token ids outside the vocabulary end
/// the trajectory (the output then holds the poses up to the last good token).
pub fn detokenize(vocab: &MotionVocab, start: TokenPose, tokens: &[u32]) -> Vec<TokenPose> {
    let mut out = Vec::with_capacity(tokens.len() * STEPS_PER_TOKEN);
    let mut pose = start;
    for &t in tokens {
        let t = t as usize;
        if t >= vocab.len() {
            break;
        }
        let steps = vocab.apply(t, pose);
        out.extend_from_slice(&steps);
        pose = steps[STEPS_PER_TOKEN - 1];
    }
    out
}
