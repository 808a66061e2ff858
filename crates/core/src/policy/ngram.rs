//! A token trigram: the next motion token of every agent drawn from counts of what followed its
//! last two tokens in the training data, backing off to the last token, then to token
//! frequencies, where a context was never seen. No map, no neighbours: an honest floor for a
//! learned next-token model.
//!
//! Sampling uses the raw counts of the highest-order seen context, cut to the `top_k` most
//! frequent next tokens. [`TokenNgram::cross_entropy`] scores held-out tokens with Witten–Bell
//! interpolation instead (a proper distribution: every token keeps some probability).

use super::token_replay::tokenize_sim_agents;
use super::{Controller, Policy, Pose, SimTrace};
use crate::error::Error;
use crate::scenario::{ObjectType, Scenario};
use crate::tokenizer::{AgentTokens, MotionVocab, PlanePose, STEPS_PER_TOKEN, tokenize_agents};
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Tag of the JSON file format.
pub const NGRAM_FORMAT: &str = "stopgo-token-ngram-1";

/// Next tokens after one context, most frequent first (ties by token id).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NextCounts {
    pub next: Vec<u32>,
    pub counts: Vec<u64>,
    pub total: u64,
}

impl NextCounts {
    fn from_map(m: HashMap<u32, u64>) -> Self {
        let mut v: Vec<(u32, u64)> = m.into_iter().filter(|&(_, c)| c > 0).collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        NextCounts {
            total: v.iter().map(|p| p.1).sum(),
            next: v.iter().map(|p| p.0).collect(),
            counts: v.iter().map(|p| p.1).collect(),
        }
    }

    fn count_of(&self, token: u32) -> u64 {
        self.next
            .iter()
            .position(|&t| t == token)
            .map_or(0, |i| self.counts[i])
    }

    /// Draws from the `k` most frequent, proportional to their counts.
    fn sample_top_k<R: Rng>(&self, k: usize, rng: &mut R) -> u32 {
        let k = k.clamp(1, self.next.len());
        let total: u64 = self.counts[..k].iter().sum();
        let mut u = rng.random_range(0..total);
        for (t, &c) in self.next[..k].iter().zip(&self.counts[..k]) {
            if u < c {
                return *t;
            }
            u -= c;
        }
        self.next[k - 1]
    }
}

/// Counts n-grams (n ≤ 3) over token sequences.
#[derive(Debug, Clone, Default)]
pub struct NgramCounter {
    vocab_size: usize,
    unigram: HashMap<u32, u64>,
    bigram: HashMap<u32, HashMap<u32, u64>>,
    trigram: HashMap<[u32; 2], HashMap<u32, u64>>,
    sequences: usize,
}

impl NgramCounter {
    pub fn new(vocab_size: usize) -> Self {
        NgramCounter {
            vocab_size,
            ..Default::default()
        }
    }

    /// Adds one run of consecutive tokens. Tokens outside the vocabulary are an error.
    pub fn add_sequence(&mut self, seq: &[u32]) -> Result<(), Error> {
        if let Some(bad) = seq.iter().find(|&&t| t as usize >= self.vocab_size) {
            return Err(Error::invalid(
                "token n-gram",
                format!(
                    "token {bad} is outside the {}-token vocabulary",
                    self.vocab_size
                ),
            ));
        }
        self.sequences += 1;
        for (i, &t) in seq.iter().enumerate() {
            *self.unigram.entry(t).or_default() += 1;
            if i >= 1 {
                *self
                    .bigram
                    .entry(seq[i - 1])
                    .or_default()
                    .entry(t)
                    .or_default() += 1;
            }
            if i >= 2 {
                *self
                    .trigram
                    .entry([seq[i - 2], seq[i - 1]])
                    .or_default()
                    .entry(t)
                    .or_default() += 1;
            }
        }
        Ok(())
    }

    /// Adds every valid run of tokens of every agent.
    pub fn add_agents(&mut self, tokens: &AgentTokens) -> Result<(), Error> {
        for seq in token_runs(tokens) {
            self.add_sequence(&seq)?;
        }
        Ok(())
    }

    /// The model (an error when nothing was counted).
    pub fn finish(self, vocab: MotionVocab, top_k: usize) -> Result<TokenNgram, Error> {
        if self.vocab_size != vocab.len() {
            return Err(Error::invalid(
                "token n-gram",
                format!(
                    "counted over {} tokens but the vocabulary has {}",
                    self.vocab_size,
                    vocab.len()
                ),
            ));
        }
        let unigram = NextCounts::from_map(self.unigram);
        if unigram.total == 0 {
            return Err(Error::invalid("token n-gram", "no tokens were counted"));
        }
        TokenNgram::check_top_k(top_k)?;
        Ok(TokenNgram {
            vocab,
            top_k,
            sequences: self.sequences,
            unigram,
            bigram: self
                .bigram
                .into_iter()
                .map(|(c, m)| (c, NextCounts::from_map(m)))
                .collect(),
            trigram: self
                .trigram
                .into_iter()
                .map(|(c, m)| (c, NextCounts::from_map(m)))
                .collect(),
        })
    }
}

/// Maximal runs of valid consecutive tokens, per agent.
pub fn token_runs(tokens: &AgentTokens) -> Vec<Vec<u32>> {
    let mut out = Vec::new();
    for (toks, valid) in tokens.tokens.iter().zip(&tokens.valid) {
        let mut run = Vec::new();
        for (&t, &v) in toks.iter().zip(valid) {
            if v {
                run.push(t);
            } else if !run.is_empty() {
                out.push(std::mem::take(&mut run));
            }
        }
        if !run.is_empty() {
            out.push(run);
        }
    }
    out
}

/// Vehicle tracks of a scenario (every one, not only those valid at the current step).
pub fn vehicle_tracks(scenario: &Scenario) -> Vec<usize> {
    (0..scenario.tracks.len())
        .filter(|&i| scenario.tracks[i].object_type == ObjectType::Vehicle)
        .collect()
}

/// Mean negative log-likelihood (nats per token) of held-out tokens under each order.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CrossEntropy {
    pub tokens: usize,
    pub unigram: f64,
    pub bigram: f64,
    pub trigram: f64,
}

/// A fitted token trigram with its vocabulary.
#[derive(Debug, Clone)]
pub struct TokenNgram {
    vocab: MotionVocab,
    top_k: usize,
    sequences: usize,
    unigram: NextCounts,
    bigram: HashMap<u32, NextCounts>,
    trigram: HashMap<[u32; 2], NextCounts>,
}

#[derive(Serialize, Deserialize)]
struct ContextRow {
    context: Vec<u32>,
    next: Vec<u32>,
    counts: Vec<u64>,
}

#[derive(Serialize, Deserialize)]
struct NgramFile {
    format: String,
    top_k: usize,
    sequences: usize,
    vocab: MotionVocab,
    unigram: ContextRow,
    bigram: Vec<ContextRow>,
    trigram: Vec<ContextRow>,
}

impl ContextRow {
    fn new(context: Vec<u32>, c: &NextCounts) -> Self {
        ContextRow {
            context,
            next: c.next.clone(),
            counts: c.counts.clone(),
        }
    }

    fn counts(self, vocab_size: usize, order: usize) -> Result<(Vec<u32>, NextCounts), Error> {
        let bad = |why: String| Err(Error::invalid("token n-gram file", why));
        if self.context.len() + 1 != order {
            return bad(format!(
                "a {order}-gram row has a context of {} tokens",
                self.context.len()
            ));
        }
        if self.next.len() != self.counts.len() {
            return bad(format!(
                "context {:?}: {} next tokens but {} counts",
                self.context,
                self.next.len(),
                self.counts.len()
            ));
        }
        if let Some(t) = self
            .context
            .iter()
            .chain(&self.next)
            .find(|&&t| t as usize >= vocab_size)
        {
            return bad(format!(
                "token {t} is outside the {vocab_size}-token vocabulary"
            ));
        }
        let context = self.context;
        let m: HashMap<u32, u64> = self.next.into_iter().zip(self.counts).collect();
        let counts = NextCounts::from_map(m);
        if counts.total == 0 {
            return bad(format!("context {context:?} has no counted next token"));
        }
        Ok((context, counts))
    }
}

impl TokenNgram {
    fn check_top_k(top_k: usize) -> Result<(), Error> {
        if top_k == 0 {
            return Err(Error::invalid("token n-gram", "top-k must be at least 1"));
        }
        Ok(())
    }

    /// Counts every valid token run of the vehicles of `scenarios`.
    pub fn fit(scenarios: &[Scenario], vocab: MotionVocab, top_k: usize) -> Result<Self, Error> {
        let mut c = NgramCounter::new(vocab.len());
        for s in scenarios {
            c.add_agents(&tokenize_agents(s, &vocab, &vehicle_tracks(s)))?;
        }
        c.finish(vocab, top_k)
    }

    pub fn vocab(&self) -> &MotionVocab {
        &self.vocab
    }

    pub fn top_k(&self) -> usize {
        self.top_k
    }

    /// The same counts, sampling from a different number of most frequent tokens.
    pub fn with_top_k(mut self, top_k: usize) -> Result<Self, Error> {
        Self::check_top_k(top_k)?;
        self.top_k = top_k;
        Ok(self)
    }

    /// Token runs counted.
    pub fn sequences(&self) -> usize {
        self.sequences
    }

    /// Number of distinct (bigram, trigram) contexts seen.
    pub fn contexts(&self) -> (usize, usize) {
        (self.bigram.len(), self.trigram.len())
    }

    /// The counts sampling draws from after `context` (oldest first; only the last two tokens
    /// matter): the trigram's when both were seen together, else the bigram's of the last
    /// token, else the unigram's. Returns the order used (3, 2 or 1).
    pub fn next_counts(&self, context: &[u32]) -> (usize, &NextCounts) {
        if let [.., a, b] = context
            && let Some(c) = self.trigram.get(&[*a, *b])
        {
            return (3, c);
        }
        if let Some(b) = context.last()
            && let Some(c) = self.bigram.get(b)
        {
            return (2, c);
        }
        (1, &self.unigram)
    }

    /// Witten–Bell probability of `next` after `context` under an n-gram of `order` (1–3); the
    /// unigram is add-one smoothed over the vocabulary.
    pub fn probability(&self, context: &[u32], next: u32, order: usize) -> f64 {
        let v = self.vocab.len() as f64;
        let uni = (self.unigram.count_of(next) as f64 + 1.0) / (self.unigram.total as f64 + v);
        let blend = |c: Option<&NextCounts>, lower: f64| match c {
            Some(c) if c.total > 0 => {
                let (t, u) = (c.total as f64, c.next.len() as f64);
                (c.count_of(next) as f64 + u * lower) / (t + u)
            }
            _ => lower,
        };
        if order <= 1 {
            return uni;
        }
        let bi = blend(context.last().and_then(|b| self.bigram.get(b)), uni);
        if order == 2 {
            return bi;
        }
        match context {
            [.., a, b] => blend(self.trigram.get(&[*a, *b]), bi),
            _ => bi,
        }
    }

    /// Mean −ln p of every token of `runs` given the tokens before it in its run.
    pub fn cross_entropy(&self, runs: &[Vec<u32>]) -> CrossEntropy {
        let mut ce = CrossEntropy::default();
        for run in runs {
            for (i, &t) in run.iter().enumerate() {
                let ctx = &run[i.saturating_sub(2)..i];
                ce.unigram -= self.probability(ctx, t, 1).ln();
                ce.bigram -= self.probability(ctx, t, 2).ln();
                ce.trigram -= self.probability(ctx, t, 3).ln();
                ce.tokens += 1;
            }
        }
        if ce.tokens > 0 {
            let n = ce.tokens as f64;
            ce.unigram /= n;
            ce.bigram /= n;
            ce.trigram /= n;
        }
        ce
    }

    /// Held-out cross-entropy of the vehicles of `scenarios`.
    pub fn cross_entropy_on(&self, scenarios: &[Scenario]) -> CrossEntropy {
        let runs: Vec<Vec<u32>> = scenarios
            .iter()
            .flat_map(|s| token_runs(&tokenize_agents(s, &self.vocab, &vehicle_tracks(s))))
            .collect();
        self.cross_entropy(&runs)
    }

    pub fn to_json(&self) -> Result<String, Error> {
        let mut bigram: Vec<ContextRow> = self
            .bigram
            .iter()
            .map(|(b, c)| ContextRow::new(vec![*b], c))
            .collect();
        bigram.sort_by(|a, b| a.context.cmp(&b.context));
        let mut trigram: Vec<ContextRow> = self
            .trigram
            .iter()
            .map(|(ab, c)| ContextRow::new(ab.to_vec(), c))
            .collect();
        trigram.sort_by(|a, b| a.context.cmp(&b.context));
        let file = NgramFile {
            format: NGRAM_FORMAT.into(),
            top_k: self.top_k,
            sequences: self.sequences,
            vocab: self.vocab.clone(),
            unigram: ContextRow::new(vec![], &self.unigram),
            bigram,
            trigram,
        };
        serde_json::to_string(&file).map_err(|e| Error::invalid("token n-gram", e.to_string()))
    }

    pub fn from_json(text: &str) -> Result<Self, Error> {
        let f: NgramFile = serde_json::from_str(text)
            .map_err(|e| Error::invalid("token n-gram file", e.to_string()))?;
        if f.format != NGRAM_FORMAT {
            return Err(Error::invalid(
                "token n-gram file",
                format!("format {:?}, expected {NGRAM_FORMAT:?}", f.format),
            ));
        }
        let vocab = MotionVocab::from_json(
            &serde_json::to_string(&f.vocab)
                .map_err(|e| Error::invalid("token n-gram file", format!("vocabulary: {e}")))?,
        )?;
        let v = vocab.len();
        let (_, unigram) = f.unigram.counts(v, 1)?;
        let mut bigram = HashMap::new();
        for r in f.bigram {
            let (c, n) = r.counts(v, 2)?;
            bigram.insert(c[0], n);
        }
        let mut trigram = HashMap::new();
        for r in f.trigram {
            let (c, n) = r.counts(v, 3)?;
            trigram.insert([c[0], c[1]], n);
        }
        Self::check_top_k(f.top_k)?;
        Ok(TokenNgram {
            vocab,
            top_k: f.top_k,
            sequences: f.sequences,
            unigram,
            bigram,
            trigram,
        })
    }

    pub fn save(&self, path: &Path) -> Result<(), Error> {
        crate::io::write_atomic(path, self.to_json()?.as_bytes())
    }

    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_json(&text)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))
    }
}

struct NgramAgent {
    /// Last tokens, oldest first (at most 2 kept).
    context: Vec<u32>,
    /// Boundary pose relative to `origin`.
    pose: PlanePose,
    origin: [f64; 2],
    z: f64,
    /// Poses of the current token still to emit, reversed.
    pending: Vec<PlanePose>,
}

struct NgramController<'a> {
    model: &'a TokenNgram,
    agents: Vec<NgramAgent>,
    rng: ChaCha8Rng,
}

impl Policy for TokenNgram {
    fn name(&self) -> String {
        "token_trigram".into()
    }

    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error> {
        let (tokens, z) = tokenize_sim_agents(scenario, &self.vocab, agents)?;
        let b0 = scenario.current_index / STEPS_PER_TOKEN;
        let agents = (0..tokens.len())
            .map(|i| {
                let mut context = Vec::new();
                for k in b0.saturating_sub(2)..b0 {
                    if tokens.valid[i].get(k).copied().unwrap_or(false) {
                        context.push(tokens.tokens[i][k]);
                    } else {
                        context.clear();
                    }
                }
                let p = tokens.poses[i][b0];
                let origin = [f64::from(p.x), f64::from(p.y)];
                NgramAgent {
                    context,
                    pose: PlanePose::new(0.0, 0.0, p.heading),
                    origin,
                    z: z[i],
                    pending: Vec::new(),
                }
            })
            .collect();
        Ok(Box::new(NgramController {
            model: self,
            agents,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }))
    }
}

impl Controller for NgramController<'_> {
    fn step(&mut self, _trace: &SimTrace) -> Vec<Pose> {
        let vocab = &self.model.vocab;
        if self.agents.iter().all(|a| a.pending.is_empty()) {
            for a in &mut self.agents {
                let (_, counts) = self.model.next_counts(&a.context);
                let tok = counts.sample_top_k(self.model.top_k, &mut self.rng);
                a.pending = vocab
                    .apply(tok as usize, a.pose)
                    .into_iter()
                    .rev()
                    .collect();
                a.pose = vocab.end_pose(tok as usize, a.pose);
                a.context.push(tok);
                if a.context.len() > 2 {
                    a.context.remove(0);
                }
            }
        }
        self.agents
            .iter_mut()
            .map(|a| {
                let p = a.pending.pop().unwrap_or(a.pose);
                Pose {
                    position: DVec3::new(
                        a.origin[0] + f64::from(p.x),
                        a.origin[1] + f64::from(p.y),
                        a.z,
                    ),
                    heading: f64::from(p.heading),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::{MotionToken, VocabConfig, synthetic};

    fn tiny_vocab(n: usize) -> MotionVocab {
        let tokens = (0..n)
            .map(|k| MotionToken {
                poses: std::array::from_fn(|j| {
                    PlanePose::new(0.2 * (k * (j + 1)) as f32, 0.0, 0.0)
                }),
            })
            .collect();
        MotionVocab::from_tokens(tokens, VocabConfig::default()).unwrap()
    }

    #[test]
    fn trigram_counts_are_the_next_token_distribution_and_back_off() {
        // After (1, 2): 3 twice, 4 once; after 2 alone also 5 (from 0 2 5).
        let mut c = NgramCounter::new(6);
        c.add_sequence(&[1, 2, 3]).unwrap();
        c.add_sequence(&[1, 2, 3, 1, 2, 4]).unwrap();
        c.add_sequence(&[0, 2, 5]).unwrap();
        assert!(c.add_sequence(&[6]).is_err());
        let m = c.finish(tiny_vocab(6), 5).unwrap();
        let (order, n) = m.next_counts(&[1, 2]);
        assert_eq!(order, 3);
        assert_eq!(
            (n.next.as_slice(), n.counts.as_slice(), n.total),
            (&[3, 4][..], &[2, 1][..], 3)
        );
        // (3, 2) never occurs, so the bigram of 2 answers.
        let (order, n) = m.next_counts(&[3, 2]);
        assert_eq!(order, 2);
        assert_eq!(
            (n.next.as_slice(), n.counts.as_slice()),
            (&[3, 4, 5][..], &[2, 1, 1][..])
        );
        // A token never followed by anything: the unigram (12 tokens counted).
        let (order, n) = m.next_counts(&[5]);
        assert_eq!((order, n.total), (1, 12));
        assert_eq!(m.next_counts(&[]).0, 1);
        // Sampling with top-2 after (1, 2) draws 3 about twice as often as 4, never anything else.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let m2 = m.clone().with_top_k(2).unwrap();
        let (_, n) = m2.next_counts(&[1, 2]);
        let draws: Vec<u32> = (0..3000)
            .map(|_| n.sample_top_k(m2.top_k(), &mut rng))
            .collect();
        let threes = draws.iter().filter(|&&t| t == 3).count() as f64 / 3000.0;
        assert!(draws.iter().all(|&t| t == 3 || t == 4));
        assert!((threes - 2.0 / 3.0).abs() < 0.03, "{threes}");
        // Top-1 after the bigram context 2 is always its most frequent token.
        let (_, n) = m.next_counts(&[2]);
        assert!((0..50).all(|_| n.sample_top_k(1, &mut rng) == 3));
    }

    #[test]
    fn witten_bell_probabilities_sum_to_one_and_round_trip() {
        let mut c = NgramCounter::new(6);
        c.add_sequence(&[1, 2, 3, 1, 2, 4, 0, 2, 5]).unwrap();
        let m = c.finish(tiny_vocab(6), 5).unwrap();
        for ctx in [&[1u32, 2][..], &[3, 2], &[2], &[5], &[]] {
            for order in 1..=3 {
                let s: f64 = (0..6).map(|t| m.probability(ctx, t, order)).sum();
                assert!((s - 1.0).abs() < 1e-12, "{ctx:?} order {order}: {s}");
            }
        }
        // The seen continuation gains probability with the context.
        assert!(m.probability(&[1, 2], 3, 3) > m.probability(&[1, 2], 3, 1));
        let back = TokenNgram::from_json(&m.to_json().unwrap()).unwrap();
        assert_eq!(back.next_counts(&[1, 2]), m.next_counts(&[1, 2]));
        assert_eq!(back.contexts(), m.contexts());
        assert_eq!(back.vocab(), m.vocab());
        let bad = m.to_json().unwrap().replace(NGRAM_FORMAT, "other");
        assert!(
            TokenNgram::from_json(&bad)
                .unwrap_err()
                .to_string()
                .contains("format")
        );
    }

    #[test]
    fn held_out_trigram_beats_the_unigram_and_rollouts_are_seeded() {
        let train: Vec<Scenario> = (0..40)
            .map(|i| synthetic::freeway_scenario(i, 30, (25.0, 36.0)))
            .collect();
        let held: Vec<Scenario> = (1000..1010)
            .map(|i| synthetic::freeway_scenario(i, 30, (25.0, 36.0)))
            .collect();
        let vocab = MotionVocab::build(
            &train,
            &VocabConfig {
                size: 128,
                max_samples: 20_000,
                ..Default::default()
            },
        )
        .unwrap();
        let m = TokenNgram::fit(&train, vocab, 5).unwrap();
        let ce = m.cross_entropy_on(&held);
        assert!(ce.tokens > 1000, "{ce:?}");
        assert!(ce.trigram < ce.bigram && ce.bigram < ce.unigram, "{ce:?}");
        let sc = &held[0];
        let agents = sc.sim_agent_indices();
        let a = crate::rollout::rollout_once(&m, sc, &agents, 9, 80).unwrap();
        let b = crate::rollout::rollout_once(&m, sc, &agents, 9, 80).unwrap();
        let c = crate::rollout::rollout_once(&m, sc, &agents, 10, 80).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Agents keep moving at freeway speed: 25–36 m/s over 8 s is 200–290 m.
        let moved = (a[0][79].position - sc.tracks[agents[0]].states[10].center).length();
        assert!((100.0..=400.0).contains(&moved), "moved {moved} m in 8 s");
    }
}
