//! How SMART draws its next motion token: the top-k / top-p / temperature settings
//! ([`Sampling`], stored in a model's `config.json`) and the draw itself ([`sample_top_k`]).

use rand::Rng;
use serde::{Deserialize, Serialize};
use stopgo_core::error::Error;

/// How next tokens are drawn. Stored in a model's `config.json` as
/// `{"top_k": 5, "temperature": 1.0, "top_p": 1.0}` (a missing field takes the default; the
/// ranges are checked on load).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StoredSampling")]
pub struct Sampling {
    /// Keep the `top_k` most likely tokens (docs/smart.md §7: 5 by default; WOSAC runs used 48–64).
    pub top_k: usize,
    /// Softmax temperature (1 = the model's distribution).
    pub temperature: f32,
    /// Nucleus: keep the smallest set of the top-k tokens whose probability reaches `top_p`
    /// (1 = all of the top-k).
    pub top_p: f32,
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling {
            top_k: 5,
            temperature: 1.0,
            top_p: 1.0,
        }
    }
}

/// [`Sampling`] as read, before its ranges are checked.
#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct StoredSampling {
    top_k: usize,
    temperature: f32,
    top_p: f32,
}

impl Default for StoredSampling {
    fn default() -> Self {
        let s = Sampling::default();
        StoredSampling {
            top_k: s.top_k,
            temperature: s.temperature,
            top_p: s.top_p,
        }
    }
}

impl TryFrom<StoredSampling> for Sampling {
    type Error = Error;

    fn try_from(v: StoredSampling) -> Result<Self, Error> {
        let s = Sampling {
            top_k: v.top_k,
            temperature: v.temperature,
            top_p: v.top_p,
        };
        s.validate()?;
        Ok(s)
    }
}

impl Sampling {
    /// Parses `top_k=8,top_p=0.95,temperature=0.9` (any subset; the rest default) and checks
    /// the ranges.
    pub fn parse(text: &str) -> Result<Sampling, Error> {
        Sampling::parse_over(text, Sampling::default())
    }

    /// Like [`Sampling::parse`], but the settings not given keep `base`'s values (a model's
    /// stored sampling).
    pub fn parse_over(text: &str, base: Sampling) -> Result<Sampling, Error> {
        let mut s = base;
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let bad = |why: String| Error::invalid("sampling", why);
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| bad(format!("{part:?}: expected name=value")))?;
            let num = |v: &str| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| bad(format!("{k}: {v:?} is not a number")))
            };
            match k.trim() {
                "top_k" | "top-k" => {
                    s.top_k = v
                        .trim()
                        .parse()
                        .map_err(|_| bad(format!("top_k: {v:?} is not a whole number")))?
                }
                "top_p" | "top-p" => s.top_p = num(v)? as f32,
                "temperature" | "t" => s.temperature = num(v)? as f32,
                other => {
                    return Err(bad(format!(
                        "unknown setting {other:?}: expected top_k, top_p or temperature"
                    )));
                }
            }
        }
        s.validate()?;
        Ok(s)
    }

    /// The settings that differ from `base`, as [`Sampling::parse`] reads them
    /// (`top_k=1,temperature=0.5`); empty when none does.
    pub fn changes_from(&self, base: &Sampling) -> String {
        let mut parts = Vec::new();
        if self.top_k != base.top_k {
            parts.push(format!("top_k={}", self.top_k));
        }
        if self.top_p != base.top_p {
            parts.push(format!("top_p={}", self.top_p));
        }
        if self.temperature != base.temperature {
            parts.push(format!("temperature={}", self.temperature));
        }
        parts.join(",")
    }

    /// Checks the ranges: top-k ≥ 1, temperature > 0, top-p in (0, 1].
    pub fn validate(&self) -> Result<(), Error> {
        if self.top_k == 0 {
            return Err(Error::invalid("sampling", "top-k must be at least 1"));
        }
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(Error::invalid(
                "sampling",
                format!("temperature must be positive, got {}", self.temperature),
            ));
        }
        if !(self.top_p > 0.0 && self.top_p <= 1.0) {
            return Err(Error::invalid(
                "sampling",
                format!("top-p must be in (0, 1], got {}", self.top_p),
            ));
        }
        Ok(())
    }
}

/// Draws one index from the top-k (then top-p) of `logits` at `temperature`.
pub fn sample_top_k<R: Rng>(logits: &[f32], s: Sampling, rng: &mut R) -> usize {
    let k = s.top_k.clamp(1, logits.len().max(1));
    let mut idx: Vec<usize> = (0..logits.len()).collect();
    // the k largest (ties to the lower index), in that order: a partial selection, then a
    // sort of those k alone (the order is total, so this is the full sort's prefix)
    let order = |&a: &usize, &b: &usize| logits[b].total_cmp(&logits[a]).then(a.cmp(&b));
    if k < idx.len() {
        idx.select_nth_unstable_by(k - 1, order);
        idx.truncate(k);
    }
    idx.sort_by(order);
    let t = s.temperature.max(1e-6);
    let top = logits[idx[0]];
    let mut w: Vec<f64> = idx
        .iter()
        .map(|&i| f64::from((logits[i] - top) / t).exp())
        .collect();
    if s.top_p < 1.0 {
        let total: f64 = w.iter().sum();
        let mut acc = 0.0;
        let keep = w
            .iter()
            .position(|x| {
                acc += x / total;
                acc >= f64::from(s.top_p)
            })
            .map_or(w.len(), |p| p + 1);
        w.truncate(keep);
        idx.truncate(keep);
    }
    let k = idx.len();
    let total: f64 = w.iter().sum();
    let mut u = rng.random::<f64>() * total;
    for (j, wj) in w.iter().enumerate() {
        if u < *wj {
            return idx[j];
        }
        u -= wj;
    }
    idx[k - 1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The partial selection draws what the full sort drew: the same tokens from the same
    /// stream, ties (here many) included, for every k up to the vocabulary.
    #[test]
    fn the_partial_top_k_draws_what_a_full_sort_draws() {
        fn by_full_sort(logits: &[f32], s: Sampling, rng: &mut ChaCha8Rng) -> usize {
            let mut idx: Vec<usize> = (0..logits.len()).collect();
            idx.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]).then(a.cmp(&b)));
            idx.truncate(s.top_k.clamp(1, logits.len()));
            let w: Vec<f64> = idx
                .iter()
                .map(|&i| f64::from((logits[i] - logits[idx[0]]) / s.temperature).exp())
                .collect();
            let mut u = rng.random::<f64>() * w.iter().sum::<f64>();
            for (j, wj) in w.iter().enumerate() {
                if u < *wj {
                    return idx[j];
                }
                u -= wj;
            }
            idx[idx.len() - 1]
        }
        let mut draw = ChaCha8Rng::seed_from_u64(3);
        for case in 0..200 {
            // coarse values: many exact ties
            let logits: Vec<f32> = (0..64)
                .map(|_| (draw.random::<f32>() * 8.0).round())
                .collect();
            let s = Sampling {
                top_k: 1 + case % 70,
                temperature: 0.7,
                top_p: 1.0,
            };
            let (mut a, mut b) = (
                ChaCha8Rng::seed_from_u64(case as u64),
                ChaCha8Rng::seed_from_u64(case as u64),
            );
            for _ in 0..5 {
                assert_eq!(
                    sample_top_k(&logits, s, &mut a),
                    by_full_sort(&logits, s, &mut b),
                    "case {case}"
                );
            }
        }
    }

    #[test]
    fn top_k_sampling_stays_in_top_k_and_follows_temperature() {
        let logits = [0.0f32, 5.0, 4.0, -1.0, 3.0];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = Sampling {
            top_k: 2,
            temperature: 1.0,
            top_p: 1.0,
        };
        let mut counts = [0usize; 5];
        for _ in 0..4000 {
            counts[sample_top_k(&logits, s, &mut rng)] += 1;
        }
        assert_eq!(counts[0] + counts[3] + counts[4], 0);
        // p(1) = e^5 / (e^5 + e^4) = 0.731
        let p1 = counts[1] as f64 / 4000.0;
        assert!((p1 - 0.731).abs() < 0.03, "{p1}");
        let greedy = Sampling {
            top_k: 5,
            temperature: 1e-4,
            top_p: 1.0,
        };
        assert!((0..50).all(|_| sample_top_k(&logits, greedy, &mut rng) == 1));
        // top-p 0.5 over probabilities 0.6 / 0.3 / 0.1 keeps only the first.
        let nucleus = Sampling {
            top_k: 3,
            temperature: 1.0,
            top_p: 0.5,
        };
        let p = [0.6f32.ln(), 0.3f32.ln(), 0.1f32.ln()];
        assert!((0..100).all(|_| sample_top_k(&p, nucleus, &mut rng) == 0));
        // top-p 0.85 keeps two: the third never comes, the second about a third of the time.
        let two = Sampling {
            top_p: 0.85,
            ..nucleus
        };
        let mut c = [0usize; 3];
        for _ in 0..3000 {
            c[sample_top_k(&p, two, &mut rng)] += 1;
        }
        assert_eq!(c[2], 0);
        assert!((c[1] as f64 / 3000.0 - 1.0 / 3.0).abs() < 0.04, "{c:?}");
        assert!(Sampling { top_p: 0.0, ..two }.validate().is_err());
        let parsed = Sampling::parse("top_k=8, top_p=0.9,temperature=0.7").unwrap();
        assert_eq!(
            (parsed.top_k, parsed.top_p, parsed.temperature),
            (8, 0.9, 0.7)
        );
        assert_eq!(Sampling::parse("").unwrap(), Sampling::default());
        assert!(Sampling::parse("top_k=0").is_err());
        assert!(Sampling::parse("beam=3").is_err());
        assert!(Sampling { top_k: 0, ..two }.validate().is_err());
    }
}
