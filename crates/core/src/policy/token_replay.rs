//! The logged future through the motion vocabulary: every agent's log is tokenized (closed-loop
//! matching, as SMART's training targets are) and decoded back, 5 poses per token. The
//! tokenizer's ceiling: a model that predicted every logged token would score this.

use super::{Controller, Policy, Pose, SimTrace};
use crate::error::Error;
use crate::scenario::Scenario;
use crate::tokenizer::{AgentTokens, MotionVocab, STEPS_PER_TOKEN, tokenize_agents};
use glam::DVec3;
use std::path::Path;

/// Replays the tokenized log (deterministic); where a token is missing the agent holds its pose.
#[derive(Debug, Clone)]
pub struct TokenizedLog {
    vocab: MotionVocab,
}

impl TokenizedLog {
    pub fn new(vocab: MotionVocab) -> Result<Self, Error> {
        if vocab.is_empty() {
            return Err(Error::invalid("motion vocabulary", "it has no tokens"));
        }
        Ok(TokenizedLog { vocab })
    }

    /// From a vocabulary JSON (`stopgo vocab build`, or a model's `vocab.json`).
    pub fn load(path: &Path) -> Result<Self, Error> {
        Self::new(MotionVocab::load(path)?)
    }
}

/// Checks the agents and the current index for the token policies, and tokenizes the agents.
pub(crate) fn tokenize_sim_agents(
    scenario: &Scenario,
    vocab: &MotionVocab,
    agents: &[usize],
) -> Result<(AgentTokens, Vec<f64>), Error> {
    let cur = scenario.current_index;
    if !cur.is_multiple_of(STEPS_PER_TOKEN) {
        return Err(Error::invalid(
            format!("scenario {}", scenario.id),
            format!("token policies need the current index on a token boundary, got {cur}"),
        ));
    }
    let z = agents
        .iter()
        .map(|&a| super::agent_at_current(scenario, a).map(|(_, s)| s.center.z))
        .collect::<Result<Vec<_>, Error>>()?;
    Ok((tokenize_agents(scenario, vocab, agents), z))
}

struct Replay<'a> {
    vocab: &'a MotionVocab,
    tokens: AgentTokens,
    z: Vec<f64>,
    /// Boundary the next token starts from.
    boundary: usize,
    pending: Vec<Vec<Pose>>,
}

impl Policy for TokenizedLog {
    fn name(&self) -> String {
        "log_via_vocab".into()
    }

    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        _seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error> {
        let (tokens, z) = tokenize_sim_agents(scenario, &self.vocab, agents)?;
        Ok(Box::new(Replay {
            vocab: &self.vocab,
            tokens,
            z,
            boundary: scenario.current_index / STEPS_PER_TOKEN,
            pending: vec![Vec::new(); agents.len()],
        }))
    }
}

impl Controller for Replay<'_> {
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
        let t = trace.last_step() + 1;
        if self.pending.iter().all(Vec::is_empty) {
            let k = self.boundary;
            self.boundary += 1;
            for i in 0..self.pending.len() {
                let known = self.tokens.valid[i].get(k).copied().unwrap_or(false);
                if !known {
                    continue;
                }
                let from = self.tokens.poses[i][k];
                let tok = self.tokens.tokens[i][k] as usize;
                // Reversed so `pop` yields them in time order.
                self.pending[i] = self
                    .vocab
                    .apply(tok, from)
                    .iter()
                    .rev()
                    .map(|p| Pose {
                        position: DVec3::new(f64::from(p.x), f64::from(p.y), self.z[i]),
                        heading: f64::from(p.heading),
                    })
                    .collect();
            }
            // Agents without a token this boundary hold still for its 5 steps.
            for i in 0..self.pending.len() {
                if self.pending[i].is_empty() {
                    self.pending[i] = vec![trace.poses[i][t - 1]; STEPS_PER_TOKEN];
                }
            }
        }
        self.pending
            .iter_mut()
            .enumerate()
            .map(|(i, p)| p.pop().unwrap_or(trace.poses[i][t - 1]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::constant_speed::tests::straight_scenario;
    use crate::rollout::rollout_once;
    use crate::tokenizer::{MotionToken, PlanePose, VocabConfig};

    /// Tokens: stationary, and straight motions of 0.5 … 20 m per 0.5 s in 0.5 m steps.
    fn straight_vocab() -> MotionVocab {
        let mut tokens = vec![MotionToken::stationary()];
        for k in 1..=40 {
            let d = 0.5 * k as f32;
            tokens.push(MotionToken {
                poses: std::array::from_fn(|j| {
                    PlanePose::new(d * (j + 1) as f32 / STEPS_PER_TOKEN as f32, 0.0, 0.0)
                }),
            });
        }
        MotionVocab::from_tokens(tokens, VocabConfig::default()).unwrap()
    }

    #[test]
    fn reproduces_a_log_the_vocabulary_can_express() {
        // 10 m/s = 5 m per token: exactly token 10, so the replay is the log.
        let sc = straight_scenario(&[(10.0, true), (12.0, true)]);
        let agents = sc.sim_agent_indices();
        let policy = TokenizedLog::new(straight_vocab()).unwrap();
        let fut = rollout_once(&policy, &sc, &agents, 1, 80).unwrap();
        for (i, &a) in agents.iter().enumerate() {
            for (k, p) in fut[i].iter().enumerate() {
                let log = sc.tracks[a].states[11 + k].center;
                assert!(
                    (p.position - log).length() < 1e-3,
                    "agent {i} step {k}: {p:?}"
                );
            }
        }
        // Past the log's 91 steps the agents hold their last pose.
        let long = rollout_once(&policy, &sc, &agents, 1, 90).unwrap();
        assert_eq!(long[0][85].position, long[0][79].position);
    }

    #[test]
    fn quantizes_motions_between_tokens() {
        // 10.3 m/s is 5.15 m per token; the closest tokens move 5.0 or 5.5 m, and closed-loop
        // matching keeps the decoded track within one token step of the log.
        let sc = straight_scenario(&[(10.3, true)]);
        let policy = TokenizedLog::new(straight_vocab()).unwrap();
        let fut = rollout_once(&policy, &sc, &[0], 1, 80).unwrap();
        let mut max_err: f64 = 0.0;
        let mut exact = true;
        for (k, p) in fut[0].iter().enumerate() {
            let err = (p.position - sc.tracks[0].states[11 + k].center).length();
            max_err = max_err.max(err);
            exact &= err < 1e-3;
        }
        assert!(!exact && max_err < 0.55, "max error {max_err}");
        let off = Scenario {
            current_index: 11,
            ..sc
        };
        let e = policy.begin(&off, &[0], 0).err().unwrap().to_string();
        assert!(e.contains("token boundary"), "{e}");
    }
}
