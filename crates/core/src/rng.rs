//! Random numbers of the crate: SplitMix64 mixing, one independent ChaCha stream per
//! (seed, component, key) so results do not depend on the order in which tracks, poles,
//! scenarios or rollouts are processed, and the three samplers the noise model and the
//! synthetic generator draw from.
//!
//! The samplers are hand-written on purpose: `rand_distr`'s `StandardNormal`, `Exp` and
//! `Poisson` use other algorithms (ziggurat, PTRS) and would change every sampled number, so
//! every synthetic and noised dataset for a given seed (and the demo's tables with it).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// SplitMix64 output for state `z`: the state advanced by one golden-ratio step, then
/// [`finalise`]d. A bijective 64-bit mix.
pub fn mix64(z: u64) -> u64 {
    finalise(z.wrapping_add(GOLDEN))
}

/// SplitMix64's output function (Stafford's mix 13) without the state step.
pub fn finalise(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Seed of sub-stream `key` of `seed` (the trainer's per-epoch and per-step seeds):
/// `finalise(seed ^ key · golden)`.
pub fn sub_seed(seed: u64, key: u64) -> u64 {
    finalise(seed ^ key.wrapping_mul(GOLDEN))
}

/// FNV-1a over bytes (stable across platforms and releases, unlike `DefaultHasher`).
pub fn hash_str(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Golden-ratio increment of SplitMix64.
const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// Seed of the `index`-th of a run of streams from `base` (the `index + 1`-th SplitMix64
/// output after `base`): distinct, well-mixed seeds.
pub fn nth_seed(base: u64, index: u64) -> u64 {
    mix64(base.wrapping_add(index.wrapping_mul(GOLDEN)))
}

/// The random stream of one component for one key (track id, pole index, ...).
pub fn stream(seed: u64, component: u64, key: u64) -> ChaCha8Rng {
    let a = mix64(seed ^ mix64(component.wrapping_add(0x5157)));
    let b = mix64(a ^ mix64(key.wrapping_mul(0x2545_f491_4f6c_dd1d)));
    let mut bytes = [0u8; 32];
    for (i, chunk) in bytes.chunks_exact_mut(8).enumerate() {
        chunk.copy_from_slice(&mix64(b.wrapping_add(i as u64)).to_le_bytes());
    }
    ChaCha8Rng::from_seed(bytes)
}

/// A standard normal sample (Box–Muller; avoids a distribution object per call site).
pub fn normal(rng: &mut impl rand::Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A Poisson sample with mean `lambda` (Knuth's method for small means, normal approx above 30).
pub fn poisson(rng: &mut impl rand::Rng, lambda: f64) -> usize {
    if lambda <= 0.0 || !lambda.is_finite() {
        return 0;
    }
    if lambda > 30.0 {
        return (lambda + lambda.sqrt() * normal(rng)).round().max(0.0) as usize;
    }
    let l = (-lambda).exp();
    let mut k = 0;
    let mut p = 1.0;
    loop {
        p *= rng.random::<f64>();
        if p <= l {
            return k;
        }
        k += 1;
    }
}

/// An exponential sample with the given mean.
pub fn exponential(rng: &mut impl rand::Rng, mean: f64) -> f64 {
    -mean * (1.0 - rng.random::<f64>()).ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(1, 2, 3).random();
        let b: u64 = stream(1, 2, 3).random();
        let c: u64 = stream(1, 2, 4).random();
        let d: u64 = stream(1, 3, 3).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn nth_seed_is_the_splitmix64_sequence() {
        // SplitMix64 written out: the state advances by GOLDEN before each output.
        let splitmix = |base: u64, index: u64| {
            let mut z = base.wrapping_add((index + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        for base in [0, 1, 42, u64::MAX] {
            for index in [0, 1, 3, 999, u64::MAX - 1] {
                assert_eq!(nth_seed(base, index), splitmix(base, index));
            }
        }
    }

    #[test]
    fn sub_seed_is_the_trainers_formula() {
        // The formula the trainer used before it moved here, written out.
        let trainer = |seed: u64, a: u64| {
            let mut z = seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        for seed in [0, 7, 7 ^ 0x5EED, u64::MAX] {
            for key in [0, 1, 64, 12_345] {
                assert_eq!(sub_seed(seed, key), trainer(seed, key));
            }
        }
    }

    #[test]
    fn samplers_have_the_right_moments() {
        let mut rng = stream(9, 9, 9);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
        let p = (0..n).map(|_| poisson(&mut rng, 2.5)).sum::<usize>() as f64 / n as f64;
        assert!((p - 2.5).abs() < 0.06, "{p}");
        let e = (0..n).map(|_| exponential(&mut rng, 4.0)).sum::<f64>() / n as f64;
        assert!((e - 4.0).abs() < 0.15, "{e}");
    }
}
