//! One scoring path for many scenarios: each scenario's features are computed once and scored
//! under every config asked for (the 2025 challenge and the freeway variant, say), then
//! aggregated over scenarios with bootstrap intervals. `stopgo eval`, the demo, sweep, curve,
//! tune and the page all score through [`Evaluation`].

use super::bootstrap::{self, BucketIntervals};
use super::{
    DatasetMetrics, MetricsConfig, ScenarioMetrics, aggregate, scenario_features, score_features,
};
use crate::error::Result;
use crate::scenario::Scenario;
use crate::submission::ScenarioRollouts;

/// Per-scenario scores under several configs, in the order the scenarios were pushed.
#[derive(Debug, Clone)]
pub struct Evaluation {
    configs: Vec<MetricsConfig>,
    /// `[config][scenario]`.
    scores: Vec<Vec<ScenarioMetrics>>,
    parallel: bool,
}

impl Evaluation {
    /// An empty evaluation under `configs` (each checked). Features use rayon over rollouts
    /// when the `parallel` feature is on.
    pub fn new(configs: Vec<MetricsConfig>) -> Result<Self> {
        for c in &configs {
            c.validate()?;
        }
        Ok(Evaluation {
            scores: vec![Vec::new(); configs.len()],
            configs,
            parallel: cfg!(feature = "parallel"),
        })
    }

    /// The WOSAC 2025 config and the freeway variant (speed histogram to 40 m/s), in that order.
    pub fn challenge_and_freeway() -> Self {
        Evaluation::new(vec![
            MetricsConfig::challenge_2025(),
            MetricsConfig::freeway(),
        ])
        .expect("the built-in configs are valid")
    }

    /// Computes features on the calling thread only (the page's workers).
    pub fn single_threaded(mut self) -> Self {
        self.parallel = false;
        self
    }

    pub fn configs(&self) -> &[MetricsConfig] {
        &self.configs
    }

    /// Scores one scenario's rollouts under every config (its features computed once) and
    /// returns those scores, one per config. A scenario that cannot be scored leaves the
    /// evaluation as it was.
    pub fn push(
        &mut self,
        scenario: &Scenario,
        rollouts: &ScenarioRollouts,
    ) -> Result<Vec<ScenarioMetrics>> {
        let f = scenario_features(scenario, rollouts, self.parallel)?;
        let scored: Vec<ScenarioMetrics> = self
            .configs
            .iter()
            .map(|c| score_features(&scenario.id, &f, c))
            .collect();
        for (all, s) in self.scores.iter_mut().zip(&scored) {
            all.push(s.clone());
        }
        Ok(scored)
    }

    /// Scenarios scored so far.
    pub fn len(&self) -> usize {
        self.scores.first().map_or(0, Vec::len)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every scenario's scores under config `i`.
    pub fn per_scenario(&self, i: usize) -> &[ScenarioMetrics] {
        &self.scores[i]
    }

    /// The dataset scores under config `i`.
    pub fn aggregate(&self, i: usize) -> DatasetMetrics {
        aggregate(&self.scores[i], &self.configs[i])
    }

    /// Percentile-bootstrap 95 % intervals of the bucket scores under config `i`.
    pub fn intervals(&self, i: usize, resamples: usize, seed: u64) -> BucketIntervals {
        bootstrap::bucket_intervals(&self.scores[i], &self.configs[i], resamples, seed)
    }

    /// The per-scenario scores, one list per config.
    pub fn into_per_scenario(self) -> Vec<Vec<ScenarioMetrics>> {
        self.scores
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{fixture, score_scenario};

    /// One feature pass scores each config as scoring it alone does, and the aggregates and
    /// intervals are those of the per-scenario lists.
    #[test]
    fn one_feature_pass_scores_every_config_as_scoring_each_alone() {
        let (scenario, rollouts) = (fixture::scenario(), fixture::rollouts(4));
        let mut e = Evaluation::challenge_and_freeway();
        assert!(e.is_empty());
        let scored = e.push(&scenario, &rollouts).unwrap();
        e.push(&scenario, &rollouts).unwrap();
        assert_eq!(e.len(), 2);
        for (i, c) in e.configs().to_vec().iter().enumerate() {
            let alone = score_scenario(&scenario, &rollouts, c).unwrap();
            assert_eq!(scored[i], alone, "config {i}");
            assert_eq!(e.per_scenario(i), [alone.clone(), alone.clone()]);
            assert_eq!(e.aggregate(i), aggregate(&[alone.clone(), alone], c));
        }
        assert_ne!(
            scored[0].metametric, scored[1].metametric,
            "the freeway variant scores differently"
        );
        let iv = e.intervals(0, 200, 1);
        let m = iv.realism_meta_metric.expect("an interval");
        let realism = f64::from(e.aggregate(0).bucketed_metrics.realism_meta_metric);
        // two copies of one scenario: no spread
        assert!((m.lo - realism).abs() < 1e-6 && (m.hi - realism).abs() < 1e-6);
        let mut single = Evaluation::challenge_and_freeway().single_threaded();
        assert_eq!(single.push(&scenario, &rollouts).unwrap(), scored);
    }

    #[test]
    fn a_scenario_that_cannot_be_scored_changes_nothing() {
        let (scenario, mut rollouts) = (fixture::scenario(), fixture::rollouts(4));
        let mut e = Evaluation::challenge_and_freeway();
        rollouts.joint_scenes.clear();
        assert!(e.push(&scenario, &rollouts).is_err());
        assert!(e.is_empty());
        assert_eq!(e.into_per_scenario(), vec![Vec::new(), Vec::new()]);
    }
}
