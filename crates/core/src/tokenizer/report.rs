//! Tokenize → detokenize position error: how well a vocabulary represents the data.

use super::agent::{tokenize_agents, vehicle_agents};
use super::vocab::MotionVocab;
use super::{PlanePose, STEPS_PER_TOKEN};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Speed (m/s) above which a step counts as freeway-fast in [`ReconstructionReport`].
pub const FAST_SPEED: f32 = 25.0;

/// Position error of the detokenized tracks against the observed states, metres.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct ReconstructionReport {
    pub mean_error_m: f64,
    pub p95_error_m: f64,
    pub max_error_m: f64,
    /// Observed steps compared.
    pub samples: usize,
    /// Mean error over the steps observed at ≥ 25 m/s.
    pub fast_mean_error_m: f64,
    pub fast_samples: usize,
}

impl fmt::Display for ReconstructionReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "reconstruction error over {} steps: mean {:.3} m, p95 {:.3} m, max {:.3} m",
            self.samples, self.mean_error_m, self.p95_error_m, self.max_error_m
        )?;
        if self.fast_samples > 0 {
            write!(
                f,
                "; at ≥ {FAST_SPEED} m/s ({} steps): mean {:.3} m",
                self.fast_samples, self.fast_mean_error_m
            )?;
        }
        Ok(())
    }
}

impl ReconstructionReport {
    /// Summary of raw per-step errors (errors and the fast flag, same length).
    pub fn from_errors(mut errors: Vec<f64>, fast: &[bool]) -> Self {
        let n = errors.len();
        if n == 0 {
            return Self::default();
        }
        let (fast_sum, fast_n) = errors
            .iter()
            .zip(fast)
            .filter(|(_, f)| **f)
            .fold((0.0, 0usize), |(s, c), (e, _)| (s + e, c + 1));
        let mean = errors.iter().sum::<f64>() / n as f64;
        errors.sort_by(f64::total_cmp);
        let p95 = errors[((0.95 * n as f64).ceil() as usize).clamp(1, n) - 1];
        ReconstructionReport {
            mean_error_m: mean,
            p95_error_m: p95,
            max_error_m: errors[n - 1],
            samples: n,
            fast_mean_error_m: if fast_n > 0 {
                fast_sum / fast_n as f64
            } else {
                0.0
            },
            fast_samples: fast_n,
        }
    }
}

/// Tokenizes every vehicle valid at the current step (closed loop), detokenizes each valid
/// token from its boundary pose and measures the position error at every observed step.
pub fn reconstruction_error(scenarios: &[Scenario], vocab: &MotionVocab) -> ReconstructionReport {
    let mut errors = Vec::new();
    let mut fast = Vec::new();
    for sc in scenarios {
        let agents = vehicle_agents(sc);
        let toks = tokenize_agents(sc, vocab, &agents);
        for a in 0..toks.len() {
            let track = &sc.tracks[toks.track_indices[a]];
            for k in 0..toks.num_tokens() {
                if !toks.valid[a][k] {
                    continue;
                }
                let steps = vocab.apply(toks.tokens[a][k] as usize, toks.poses[a][k]);
                for (f, p) in steps.iter().enumerate() {
                    let t = k * STEPS_PER_TOKEN + f + 1;
                    let Some(s) = track.valid_state(t) else {
                        continue;
                    };
                    let truth = PlanePose::new(s.center.x as f32, s.center.y as f32, s.heading);
                    errors.push(p.distance(truth) as f64);
                    fast.push(s.speed() >= FAST_SPEED);
                }
            }
        }
    }
    ReconstructionReport::from_errors(errors, &fast)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::synthetic::freeway_scenario;
    use crate::tokenizer::vocab::VocabConfig;

    #[test]
    fn summary_statistics() {
        let errors: Vec<f64> = (1..=100).map(|i| i as f64 / 100.0).collect();
        let fast: Vec<bool> = (1..=100).map(|i| i > 50).collect();
        let r = ReconstructionReport::from_errors(errors, &fast);
        assert_eq!(r.samples, 100);
        assert!((r.mean_error_m - 0.505).abs() < 1e-12);
        assert!((r.p95_error_m - 0.95).abs() < 1e-12);
        assert!((r.max_error_m - 1.0).abs() < 1e-12);
        assert_eq!(r.fast_samples, 50);
        assert!((r.fast_mean_error_m - 0.755).abs() < 1e-12);
        assert!(r.to_string().contains("p95 0.950 m"));
        assert_eq!(ReconstructionReport::from_errors(vec![], &[]).samples, 0);
    }

    #[test]
    fn womd_fixture_vehicles_reconstruct() {
        let Some(scenarios) = crate::tokenizer::womd_fixture() else {
            return;
        };
        let vocab = MotionVocab::build(&scenarios, &VocabConfig::default()).unwrap();
        let r = reconstruction_error(&scenarios, &vocab);
        eprintln!(
            "WOMD fixture: vocab {} tokens, radius {:.3} m, {} samples, max speed {:.1} m/s; {r}",
            vocab.len(),
            vocab.disk_radius_used,
            vocab.samples,
            vocab.max_speed()
        );
        assert!(r.samples > 3000, "{r}");
        assert!(r.mean_error_m < 0.05, "{r}");
        assert!(r.p95_error_m < 0.15, "{r}");
    }

    #[test]
    fn synthetic_freeway_reconstructs_on_held_out_scenarios() {
        let train: Vec<Scenario> = (0..12)
            .map(|i| freeway_scenario(i, 40, (25.0, 36.0)))
            .collect();
        let test: Vec<Scenario> = (100..104)
            .map(|i| freeway_scenario(i, 40, (25.0, 36.0)))
            .collect();
        let vocab = MotionVocab::build(&train, &VocabConfig::default()).unwrap();
        let r = reconstruction_error(&test, &vocab);
        eprintln!(
            "synthetic freeway: vocab {} tokens, radius {:.3} m, max speed {:.1} m/s; {r}",
            vocab.len(),
            vocab.disk_radius_used,
            vocab.max_speed()
        );
        assert_eq!(r.samples, 4 * 40 * 90);
        assert!(r.fast_samples > r.samples / 2);
        assert!(r.mean_error_m < 0.08, "{r}");
        assert!(r.p95_error_m < 0.15, "{r}");
        assert!(r.max_error_m < 0.5, "{r}");
        assert!(vocab.max_speed() >= 36.0);
    }
}
