//! Likelihood estimators (docs/wosac.md §5.2–5.4): how the simulated samples of a feature become a
//! probability for each logged value. All histogram arithmetic is float32 like the reference.

use super::config::Estimator;

/// The `num_bins + 1` float32 edges: `e_i = min + i·Δ`, `Δ = (max − min)/K`, `e_K = max`.
pub fn bin_edges(min_val: f32, max_val: f32, num_bins: u32) -> Vec<f32> {
    let k = num_bins as usize;
    let delta = (max_val - min_val) / num_bins as f32;
    (0..=k)
        .map(|i| {
            if i == k {
                max_val
            } else {
                min_val + i as f32 * delta
            }
        })
        .collect()
}

/// Bin of `x` after clipping to the edge range: half-open bins, last bin closed, values on an
/// interior edge go up, NaN goes to the last bin (as TFP's histogram does).
pub fn bin_index(edges: &[f32], x: f32) -> usize {
    let k = edges.len() - 1;
    if x.is_nan() {
        return k - 1;
    }
    let x = x.clamp(edges[0], edges[k]);
    // searchsorted right: number of edges <= x.
    let right = edges.partition_point(|e| *e <= x);
    right.saturating_sub(1).min(k - 1)
}

/// How samples are grouped into distributions.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub n_rollouts: usize,
    pub n_objects: usize,
    /// 1 for scenario-level (boolean-per-object) features.
    pub n_steps: usize,
    pub independent_timesteps: bool,
    pub aggregate_objects: bool,
}

impl Layout {
    /// Group of the log entry (object, step): entries of one group share one distribution.
    fn group(&self, o: usize, t: usize) -> usize {
        match (self.aggregate_objects, self.independent_timesteps) {
            (false, true) => o,
            (false, false) => o * self.n_steps + t,
            (true, true) => 0,
            (true, false) => t,
        }
    }

    fn n_groups(&self) -> usize {
        match (self.aggregate_objects, self.independent_timesteps) {
            (false, true) => self.n_objects,
            (false, false) => self.n_objects * self.n_steps,
            (true, true) => 1,
            (true, false) => self.n_steps,
        }
    }
}

/// Log-likelihood of every logged value, `log[o·T + t]`, under the distribution estimated
/// from the simulated samples `sim[(r·O + o)·T + t]`. Returns `O·T` float32 values.
pub fn log_likelihoods(est: &Estimator, log: &[f32], sim: &[f32], layout: Layout) -> Vec<f32> {
    let Layout {
        n_rollouts: r_n,
        n_objects: o_n,
        n_steps: t_n,
        ..
    } = layout;
    debug_assert_eq!(log.len(), o_n * t_n);
    debug_assert_eq!(sim.len(), r_n * o_n * t_n);
    match *est {
        Estimator::Histogram {
            min_val,
            max_val,
            num_bins,
            pseudocount,
        } => histogram_ll(
            &bin_edges(min_val, max_val, num_bins),
            pseudocount,
            log,
            sim,
            layout,
        ),
        Estimator::Bernoulli { pseudocount } => {
            histogram_ll(&bin_edges(-0.5, 1.5, 2), pseudocount, log, sim, layout)
        }
        Estimator::KernelDensity { bandwidth } => {
            let mut groups: Vec<Vec<f32>> = vec![Vec::new(); layout.n_groups()];
            for r in 0..r_n {
                for o in 0..o_n {
                    for t in 0..t_n {
                        let v = sim[(r * o_n + o) * t_n + t];
                        if !v.is_nan() {
                            groups[layout.group(o, t)].push(v);
                        }
                    }
                }
            }
            let mut out = Vec::with_capacity(o_n * t_n);
            for o in 0..o_n {
                for t in 0..t_n {
                    out.push(kde_ll(
                        &groups[layout.group(o, t)],
                        log[o * t_n + t],
                        bandwidth,
                    ));
                }
            }
            out
        }
    }
}

fn histogram_ll(edges: &[f32], alpha: f32, log: &[f32], sim: &[f32], layout: Layout) -> Vec<f32> {
    let k = edges.len() - 1;
    let (r_n, o_n, t_n) = (layout.n_rollouts, layout.n_objects, layout.n_steps);
    let mut counts = vec![0u32; layout.n_groups() * k];
    let mut totals = vec![0u32; layout.n_groups()];
    for r in 0..r_n {
        for o in 0..o_n {
            for t in 0..t_n {
                let g = layout.group(o, t);
                counts[g * k + bin_index(edges, sim[(r * o_n + o) * t_n + t])] += 1;
                totals[g] += 1;
            }
        }
    }
    let mut out = Vec::with_capacity(o_n * t_n);
    for o in 0..o_n {
        for t in 0..t_n {
            let g = layout.group(o, t);
            let c = counts[g * k + bin_index(edges, log[o * t_n + t])] as f32;
            let p = (c + alpha) / (totals[g] as f32 + k as f32 * alpha);
            out.push(p.ln());
        }
    }
    out
}

/// Gaussian KDE log-likelihood normalised like the reference: `log_density − ln(1/(√(2π)·b))`,
/// i.e. `ln mean_s exp(−½((x − s)/b)²)`. NaN samples are ignored; NaN or no samples → NaN.
fn kde_ll(samples: &[f32], x: f32, bandwidth: f32) -> f32 {
    if samples.is_empty() || x.is_nan() {
        return f32::NAN;
    }
    let b = bandwidth as f64;
    let zs: Vec<f64> = samples
        .iter()
        .map(|s| -0.5 * ((x as f64 - *s as f64) / b).powi(2))
        .collect();
    let m = zs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = zs.iter().map(|z| (z - m).exp()).sum();
    (m + (sum / samples.len() as f64).ln()) as f32
}

/// `exp(mean of ll over the entries where mask is true)`; NaN when the mask is empty.
pub fn masked_mean_exp(ll: &[f32], mask: &[bool]) -> f32 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (v, m) in ll.iter().zip(mask) {
        if *m {
            sum += *v as f64;
            n += 1;
        }
    }
    ((sum / n as f64) as f32).exp()
}

#[cfg(test)]
#[allow(clippy::approx_constant, clippy::excessive_precision)] // reference's printed values
mod tests {
    use super::*;

    #[test]
    fn edges_match_reference_float32_values() {
        let e = bin_edges(-12.0, 12.0, 11);
        assert_eq!(e[1], -9.818181991577148);
        assert_eq!(e[6], 1.0909099578857422);
        assert_eq!(e[11], 12.0);
        let e = bin_edges(-0.628, 0.628, 11);
        assert_eq!(e[5], -0.0570908784866333);
        assert_eq!(e[10], 0.5138182640075684);
        let e = bin_edges(-3.14, 3.14, 11);
        assert_eq!(e[6], 0.28545451164245605);
        assert_eq!(bin_edges(0.0, 5.0, 10)[3], 1.5);
        assert_eq!(
            bin_edges(-20.0, 40.0, 10),
            [-20., -14., -8., -2., 4., 10., 16., 22., 28., 34., 40.]
        );
    }

    #[test]
    fn binning_clips_and_sends_nan_to_the_last_bin() {
        let e = bin_edges(0.0, 5.0, 10);
        assert_eq!(bin_index(&e, -3.0), 0);
        assert_eq!(bin_index(&e, 0.0), 0);
        assert_eq!(bin_index(&e, 0.5), 1); // interior edge goes up
        assert_eq!(bin_index(&e, 4.99), 9);
        assert_eq!(bin_index(&e, 5.0), 9); // last bin closed
        assert_eq!(bin_index(&e, 1e10), 9);
        assert_eq!(bin_index(&e, f32::NAN), 9);
    }

    #[test]
    fn bernoulli_hand_checkable_cases() {
        let est = Estimator::Bernoulli { pseudocount: 0.001 };
        let layout = Layout {
            n_rollouts: 4,
            n_objects: 1,
            n_steps: 1,
            independent_timesteps: false,
            aggregate_objects: false,
        };
        let p = log_likelihoods(&est, &[1.0], &[1.0, 0.0, 0.0, 0.0], layout)[0].exp();
        assert!((p - 1.001 / 4.002).abs() < 1e-6, "{p}");
        let same = log_likelihoods(&est, &[0.0], &[0.0; 4], layout)[0].exp();
        assert!((same - 4.001 / 4.002).abs() < 1e-6);
        let opposite = log_likelihoods(&est, &[1.0], &[0.0; 4], layout)[0].exp();
        assert!(opposite < 3e-4);
    }

    #[test]
    fn histogram_pools_all_steps_per_object_including_nans() {
        // 1 rollout, 2 objects, 3 steps; object 0 sims [1, 1, NaN], object 1 sims [4, 4, 4].
        let est = Estimator::Histogram {
            min_val: 0.0,
            max_val: 5.0,
            num_bins: 5,
            pseudocount: 0.1,
        };
        let layout = Layout {
            n_rollouts: 1,
            n_objects: 2,
            n_steps: 3,
            independent_timesteps: true,
            aggregate_objects: false,
        };
        let sim = [1.0, 1.0, f32::NAN, 4.0, 4.0, 4.0];
        let log = [1.5, 4.5, 0.0, 4.2, 0.0, 0.0];
        let ll = log_likelihoods(&est, &log, &sim, layout);
        let denom = 3.0 + 5.0 * 0.1;
        assert!((ll[0].exp() - 2.1 / denom).abs() < 1e-6);
        assert!((ll[1].exp() - 1.1 / denom).abs() < 1e-6); // the NaN sits in the last bin
        assert!((ll[2].exp() - 0.1 / denom).abs() < 1e-6);
        assert!((ll[3].exp() - 3.1 / denom).abs() < 1e-6);
        // Per-step distributions: each (object, step) has its single sample.
        let dep = Layout {
            independent_timesteps: false,
            ..layout
        };
        let ll = log_likelihoods(&est, &log, &sim, dep);
        assert!((ll[0].exp() - 1.1 / 1.5).abs() < 1e-6);
        // Step 2's only sample is NaN (last bin), so a logged 0.0 gets the smoothing mass only.
        assert!((ll[2].exp() - 0.1 / 1.5).abs() < 1e-6);
    }

    #[test]
    fn kde_is_one_at_a_point_mass() {
        let est = Estimator::KernelDensity { bandwidth: 1.0 };
        let layout = Layout {
            n_rollouts: 2,
            n_objects: 1,
            n_steps: 1,
            independent_timesteps: true,
            aggregate_objects: false,
        };
        let ll = log_likelihoods(&est, &[3.0], &[3.0, 3.0], layout);
        assert!(ll[0].abs() < 1e-6);
        let ll = log_likelihoods(&est, &[4.0], &[3.0, 3.0], layout);
        assert!((ll[0] + 0.5).abs() < 1e-6);
    }

    #[test]
    fn masked_mean_pools_entries() {
        let ll = [0.0f32.ln(), 1.0f32.ln(), 0.25f32.ln()];
        let v = masked_mean_exp(&ll, &[false, true, true]);
        assert!((v - 0.5).abs() < 1e-6);
        assert!(masked_mean_exp(&ll, &[false; 3]).is_nan());
    }
}
