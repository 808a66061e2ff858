//! Agent tracks → motion tokens by closed-loop ("rolling") matching (docs/smart.md §2.4), after the
//! preprocessing in [`super::prepare`], and tokens → 10 Hz poses.

use super::prepare::{PreparedTrack, TokenizeOptions, prepare_track};
use super::vocab::MotionVocab;
use super::{PlanePose, STEPS_PER_TOKEN};
use crate::scenario::{ObjectType, Scenario, Track};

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
    pub poses: Vec<Vec<PlanePose>>,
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
        let mut poses = vec![PlanePose::default(); k_max + 1];
        let mut pose_valid = vec![false; k_max + 1];
        let mut current: Option<PlanePose> = prep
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

fn first_valid_pose(prep: &PreparedTrack) -> PlanePose {
    prep.valid
        .iter()
        .position(|v| *v)
        .map_or(PlanePose::default(), |t| prep.poses[t])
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
pub fn detokenize(vocab: &MotionVocab, start: PlanePose, tokens: &[u32]) -> Vec<PlanePose> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::synthetic::freeway_scenario;
    use crate::tokenizer::vocab::{MotionToken, VocabConfig};
    use crate::tokenizer::{VEHICLE_BOX, contour_distance};

    /// Straight tokens at 0, 1, …, 40 m/s.
    fn straight_vocab() -> MotionVocab {
        let tokens = (0..=40)
            .map(|v| MotionToken {
                poses: std::array::from_fn(|f| {
                    PlanePose::new(v as f32 * 0.1 * (f + 1) as f32, 0.0, 0.0)
                }),
            })
            .collect();
        MotionVocab::from_tokens(tokens, VocabConfig::default()).unwrap()
    }

    /// One vehicle at `speed` m/s along heading `heading`.
    fn straight_scenario(speed: f64, heading: f32) -> Scenario {
        let mut sc = freeway_scenario(1, 1, (30.0, 30.0));
        let (s, c) = (heading as f64).sin_cos();
        for (i, st) in sc.tracks[0].states.iter_mut().enumerate() {
            let d = speed * 0.1 * i as f64;
            st.center.x = 10.0 + c * d;
            st.center.y = -5.0 + s * d;
            st.heading = heading;
            st.velocity = glam::Vec2::new((c * speed) as f32, (s * speed) as f32);
        }
        sc
    }

    fn truth(sc: &Scenario, a: usize, step: usize) -> PlanePose {
        let s = &sc.tracks[a].states[step];
        PlanePose::new(s.center.x as f32, s.center.y as f32, s.heading)
    }

    #[test]
    fn closed_loop_matching_does_not_drift_unlike_open_loop() {
        // 30.3 m/s: 15.15 m per token, between the 15.0 and 15.5 m tokens.
        let sc = straight_scenario(30.3, 0.3);
        let vocab = straight_vocab();
        let toks = tokenize_agents(&sc, &vocab, &[0]);
        assert_eq!(toks.num_tokens(), 18);
        assert!(toks.valid[0].iter().all(|v| *v));
        let mut closed_max = 0f32;
        for k in 0..=18 {
            closed_max = closed_max.max(toks.poses[0][k].distance(truth(&sc, 0, 5 * k)));
        }
        // Closed loop alternates 15.0 / 15.5 m tokens: never more than half a step (0.25 m) off.
        assert!(closed_max <= 0.25 + 1e-3, "closed-loop error {closed_max}");
        let used: std::collections::BTreeSet<u32> = toks.tokens[0].iter().copied().collect();
        assert_eq!(used, [30u32, 31].into_iter().collect());

        // Open loop: match every token from the raw pose, then chain the tokens.
        let open: Vec<u32> = (0..18)
            .map(|k| vocab.nearest_end(truth(&sc, 0, 5 * k), truth(&sc, 0, 5 * k + 5)) as u32)
            .collect();
        let poses = detokenize(&vocab, truth(&sc, 0, 0), &open);
        let open_end = poses[89].distance(truth(&sc, 0, 90));
        assert!(
            (open_end - 18.0 * 0.15).abs() < 0.01,
            "open-loop drift {open_end}"
        );
        assert!(open_end > 10.0 * closed_max);
    }

    #[test]
    fn closed_loop_error_stays_bounded_on_freeway_manoeuvres() {
        let train: Vec<Scenario> = (0..6)
            .map(|i| freeway_scenario(100 + i, 30, (25.0, 36.0)))
            .collect();
        let vocab = MotionVocab::build(
            &train,
            &VocabConfig {
                size: 256,
                max_samples: 20_000,
                ..Default::default()
            },
        )
        .unwrap();
        let test = freeway_scenario(999, 40, (25.0, 36.0));
        let agents = vehicle_agents(&test);
        let toks = tokenize_agents(&test, &vocab, &agents);
        let [l, w] = VEHICLE_BOX;
        let mut worst = 0f32;
        let (mut early, mut late) = (0f32, 0f32);
        for a in 0..toks.len() {
            for k in 0..=18 {
                let t = truth(&test, toks.track_indices[a], 5 * k);
                let d = contour_distance(&toks.poses[a][k].contour(l, w), &t.contour(l, w)) / 4.0;
                worst = worst.max(d);
                if k <= 6 {
                    early = early.max(d);
                } else if k >= 12 {
                    late = late.max(d);
                }
            }
        }
        let bound = 2.0 * vocab.disk_radius_used + 0.05;
        assert!(worst <= bound, "worst mean corner error {worst} > {bound}");
        assert!(late <= early + bound, "late {late} vs early {early}: drift");
    }

    #[test]
    fn gaps_restart_from_the_next_observed_pose() {
        let mut sc = straight_scenario(30.3, 0.0);
        // Long gap 30..=49 (20 steps), short gap 61..=63, track first seen at step 3.
        for t in (0..3).chain(30..50).chain(61..64) {
            sc.tracks[0].states[t].valid = false;
        }
        let vocab = straight_vocab();
        let toks = tokenize_agents(&sc, &vocab, &[0]);
        let v = &toks.valid[0];
        // Boundary 0 is extrapolated back from step 3; boundaries 6..=9 (steps 30..45) are missing.
        assert!(toks.pose_valid[0][0]);
        assert!(
            (toks.poses[0][0].x - 10.0).abs() < 1e-3,
            "{:?}",
            toks.poses[0][0]
        );
        let expect: Vec<bool> = (0..18).map(|k| !(5..=9).contains(&k)).collect();
        assert_eq!(v, &expect);
        assert_eq!(
            toks.pose_valid[0][5..=10],
            [true, false, false, false, false, true]
        );
        // The restart pose is the observed pose at step 50, exactly.
        assert_eq!(toks.poses[0][10], truth(&sc, 0, 50));
        // The short gap was filled: tokens 12 (60→65) valid and closed loop continues.
        assert!(v[12]);
        assert!(toks.poses[0][13].distance(truth(&sc, 0, 65)) <= 0.26);
    }

    #[test]
    fn track_first_seen_at_current_step_gets_a_history_token() {
        let mut sc = straight_scenario(20.0, 0.0);
        for t in 0..10 {
            sc.tracks[0].states[t].valid = false;
        }
        let toks = tokenize_agents(&sc, &straight_vocab(), &[0]);
        assert_eq!(toks.valid[0][..3], [false, true, true]);
        assert_eq!(toks.tokens[0][1], 20, "extrapolated at the observed 20 m/s");
        assert!(!toks.pose_valid[0][0] && toks.pose_valid[0][1]);
    }

    #[test]
    fn detokenize_chains_tokens_and_stops_at_bad_ids() {
        let vocab = straight_vocab();
        let p = detokenize(&vocab, PlanePose::new(0.0, 0.0, 0.0), &[10, 20, 99, 5]);
        assert_eq!(p.len(), 10);
        assert!((p[4].x - 5.0).abs() < 1e-5 && (p[9].x - 15.0).abs() < 1e-5);
        assert!((p[5].x - 7.0).abs() < 1e-5);
    }

    #[test]
    fn heading_flips_are_cleaned_and_sizes_averaged() {
        let mut sc = straight_scenario(20.0, 0.0);
        sc.tracks[0].states[20].heading = std::f32::consts::PI; // a 180° tracker flip
        let prep = prepare_track(&sc.tracks[0], 91, 10, &TokenizeOptions::default());
        assert_eq!(prep.poses[20].heading, 0.0);
        let toks = tokenize_agents(&sc, &straight_vocab(), &[0, 7]);
        assert_eq!(toks.len(), 1, "index 7 does not exist and is skipped");
        assert!((toks.size[0][0] - 4.6).abs() < 1e-5);
        assert_eq!(toks.object_type[0], ObjectType::Vehicle);
    }

    #[test]
    fn vehicle_agents_are_vehicles_valid_now() {
        let mut sc = freeway_scenario(3, 4, (30.0, 30.0));
        sc.tracks[1].states[10].valid = false;
        sc.tracks[2].object_type = ObjectType::Pedestrian;
        assert_eq!(vehicle_agents(&sc), vec![0, 3]);
    }
}
