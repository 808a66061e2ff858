//! Percentile-bootstrap intervals of scenario means: how far a dataset score could move with
//! another draw of the same number of scenarios.

use super::{MetricsConfig, ScenarioMetrics, aggregate};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Resamples used by [`bucket_intervals`] unless told otherwise.
pub const DEFAULT_RESAMPLES: usize = 1000;

/// A mean with its bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Interval {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
    /// Number of values (scenarios) the mean is over.
    pub n: usize,
}

impl Interval {
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    /// Whether `x` lies in `[lo, hi]`.
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
}

/// Percentile bootstrap of the mean of `values`: `resamples` resamples with replacement
/// (seeded), the `(1 − level) / 2` and `(1 + level) / 2` quantiles of their means. `None` for
/// no values, no resamples, a level outside (0, 1) or a non-finite value.
pub fn bootstrap_mean(values: &[f64], resamples: usize, level: f64, seed: u64) -> Option<Interval> {
    let n = values.len() as f64;
    bootstrap(values, resamples, level, seed, |v| {
        v.iter().sum::<f64>() / n
    })
}

/// Percentile bootstrap of the median of `values`, for measures with heavy tails (the
/// interval's `mean` field holds the median). `None` as for [`bootstrap_mean`].
pub fn bootstrap_median(
    values: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
) -> Option<Interval> {
    bootstrap(values, resamples, level, seed, |v| {
        median(v).unwrap_or(f64::NAN)
    })
}

/// The median of `values` (the mean of the middle two for an even count); `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

fn bootstrap(
    values: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
    stat: impl Fn(&[f64]) -> f64,
) -> Option<Interval> {
    let n = values.len();
    if n == 0 || resamples == 0 || !(level > 0.0 && level < 1.0) {
        return None;
    }
    if values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mean = stat(values);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draw = vec![0.0; n];
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| {
            draw.iter_mut()
                .for_each(|d| *d = values[rng.random_range(0..n)]);
            stat(&draw)
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let pos = q * (resamples - 1) as f64;
        let (i, f) = (pos.floor() as usize, pos.fract());
        let j = (i + 1).min(resamples - 1);
        means[i] + f * (means[j] - means[i])
    };
    Some(Interval {
        mean,
        lo: at((1.0 - level) / 2.0),
        hi: at((1.0 + level) / 2.0),
        n,
    })
}

/// 95 % intervals of Table 2's columns over scenarios.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BucketIntervals {
    pub resamples: usize,
    pub level: f64,
    pub realism_meta_metric: Option<Interval>,
    pub kinematic_metrics: Option<Interval>,
    pub interactive_metrics: Option<Interval>,
    pub map_based_metrics: Option<Interval>,
    pub min_ade: Option<Interval>,
}

/// Bootstrap intervals of the bucketed scores. A bucket is a fixed weighted sum of mean
/// likelihoods, so it equals the scenario mean of the per-scenario bucket scores.
pub fn bucket_intervals(
    scores: &[ScenarioMetrics],
    config: &MetricsConfig,
    resamples: usize,
    seed: u64,
) -> BucketIntervals {
    let level = 0.95;
    let per: Vec<_> = scores
        .iter()
        .map(|s| aggregate(std::slice::from_ref(s), config).bucketed_metrics)
        .collect();
    let column = |k: u64, pick: &dyn Fn(&super::BucketedMetrics) -> f32| {
        let v: Vec<f64> = per.iter().map(|b| f64::from(pick(b))).collect();
        bootstrap_mean(&v, resamples, level, seed.wrapping_add(k))
    };
    BucketIntervals {
        resamples,
        level,
        realism_meta_metric: column(0, &|b| b.realism_meta_metric),
        kinematic_metrics: column(1, &|b| b.kinematic_metrics),
        interactive_metrics: column(2, &|b| b.interactive_metrics),
        map_based_metrics: column(3, &|b| b.map_based_metrics),
        min_ade: column(4, &|b| b.min_ade),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    #[test]
    fn the_median_interval_ignores_a_few_wild_values_the_mean_does_not() {
        // 20 values near −18 and 3 near-simultaneous fits at ±180: the mean is dragged far
        // off, the median and its interval stay with the bulk
        let mut v: Vec<f64> = (0..20).map(|i| -20.0 + 0.2 * i as f64).collect();
        v.extend([181.0, -175.0, 170.0]);
        let mean = bootstrap_mean(&v, 2000, 0.95, 3).unwrap();
        let med = bootstrap_median(&v, 2000, 0.95, 3).unwrap();
        assert!(mean.mean > -10.0 && mean.width() > 40.0, "{mean:?}");
        assert!((med.mean - (-18.0)).abs() < 1e-9, "{med:?}");
        assert!(-20.0 <= med.lo && med.hi <= -15.0, "{med:?}");
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert!(bootstrap_median(&[1.0, f64::NAN], 10, 0.95, 1).is_none());
    }

    #[test]
    fn covers_the_true_mean_95_percent_of_the_time_with_the_normal_width() {
        // 400 samples of 60 draws from N(2, 0.5²): the interval should hold 2.0 about 95 % of
        // the time and be about 2 · 1.96 · 0.5 / √60 = 0.253 wide.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (trials, n) = (400, 60);
        let (mut covered, mut width) = (0usize, 0.0);
        for t in 0..trials {
            let v: Vec<f64> = (0..n).map(|_| 2.0 + 0.5 * normal(&mut rng)).collect();
            let iv = bootstrap_mean(&v, 1000, 0.95, t as u64).unwrap();
            assert_eq!(iv.n, n);
            assert!(iv.lo <= iv.mean && iv.mean <= iv.hi, "{iv:?}");
            covered += usize::from(iv.contains(2.0));
            width += iv.width();
        }
        let coverage = covered as f64 / trials as f64;
        let width = width / trials as f64;
        assert!((0.91..=0.98).contains(&coverage), "coverage {coverage}");
        let normal_width = 2.0 * 1.96 * 0.5 / (n as f64).sqrt();
        assert!(
            (width / normal_width - 1.0).abs() < 0.08,
            "width {width} vs {normal_width}"
        );
    }

    #[test]
    fn seeded_degenerate_and_invalid_cases() {
        let v = [0.1, 0.4, 0.35, 0.9, 0.2];
        assert_eq!(
            bootstrap_mean(&v, 500, 0.95, 3),
            bootstrap_mean(&v, 500, 0.95, 3)
        );
        assert_ne!(
            bootstrap_mean(&v, 500, 0.95, 3),
            bootstrap_mean(&v, 500, 0.95, 4)
        );
        let c = bootstrap_mean(&[0.7; 12], 200, 0.95, 1).unwrap();
        assert!(
            (c.lo - 0.7).abs() < 1e-12 && (c.hi - 0.7).abs() < 1e-12,
            "{c:?}"
        );
        assert!(bootstrap_mean(&[], 100, 0.95, 1).is_none());
        assert!(bootstrap_mean(&v, 0, 0.95, 1).is_none());
        assert!(bootstrap_mean(&v, 100, 1.0, 1).is_none());
        assert!(bootstrap_mean(&[1.0, f64::NAN], 100, 0.95, 1).is_none());
    }

    #[test]
    fn bucket_intervals_bracket_the_aggregate() {
        let c = MetricsConfig::challenge_2025();
        let scores: Vec<ScenarioMetrics> = (0..30)
            .map(|i| {
                let x = 0.5 + 0.01 * i as f32;
                ScenarioMetrics {
                    metametric: x,
                    linear_speed_likelihood: x,
                    linear_acceleration_likelihood: x,
                    angular_speed_likelihood: x,
                    angular_acceleration_likelihood: x,
                    min_average_displacement_error: 2.0 * x,
                    ..Default::default()
                }
            })
            .collect();
        let agg = aggregate(&scores, &c).bucketed_metrics;
        let iv = bucket_intervals(&scores, &c, 1000, 5);
        let r = iv.realism_meta_metric.unwrap();
        let k = iv.kinematic_metrics.unwrap();
        let m = iv.min_ade.unwrap();
        assert_eq!(r.n, 30);
        assert!((r.mean - f64::from(agg.realism_meta_metric)).abs() < 1e-6);
        assert!((k.mean - f64::from(agg.kinematic_metrics)).abs() < 1e-6);
        assert!((m.mean - f64::from(agg.min_ade)).abs() < 1e-6);
        // Values uniform on [0.5, 0.79]: sd 0.0880, so the interval is about ±0.031.
        assert!((r.width() / (2.0 * 1.96 * 0.0880 / 30f64.sqrt()) - 1.0).abs() < 0.15);
        assert!(r.lo < r.mean && r.mean < r.hi);
    }
}
