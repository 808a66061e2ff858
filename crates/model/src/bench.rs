//! Throughput measurements behind `stopgo train --bench`: training scenes/s, rollout
//! milliseconds per token step for 32 agents, and the wall time of 32 rollouts of one scenario,
//! with achieved GFLOP/s from [`crate::flops`].

use crate::batch::SceneSample;
#[cfg(feature = "train")]
use crate::batch::build_batch;
use crate::bundle::{Bundle, BundleMeta};
use crate::config::SmartConfig;
use crate::flops::{ForwardShape, forward_flops};
use crate::policy::SmartPolicy;
use crate::sampling::Sampling;
use crate::smart::Smart;
use crate::testdata::freeway;
use burn::tensor::Device;
#[cfg(feature = "train")]
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use stopgo_core::tokenizer::{MapTokenConfig, MotionVocab, VocabConfig};

/// Results of one backend.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    pub backend: String,
    pub config: String,
    pub params: usize,
    pub train_scenes_per_s: Option<f64>,
    pub train_gflops: Option<f64>,
    pub agents: usize,
    pub step_ms: f64,
    pub step_gflops: f64,
    pub rollouts: usize,
    /// Wall time of the rollouts one after another on this thread.
    pub rollouts_s: f64,
    /// Wall time of the same rollouts through the rollout engine (batched, every core).
    pub rollouts_batched_s: f64,
}

/// Synthetic scenes with 32 vehicles (4 lanes × 8) and a vocabulary built from them.
pub fn bench_data(scenes: usize, vocab_size: usize) -> (MotionVocab, Vec<stopgo_core::Scenario>) {
    let sc: Vec<_> = (0..scenes as u64)
        .map(|s| freeway(1000 + s, 4, 8))
        .collect();
    let vocab = MotionVocab::build(
        &sc,
        &VocabConfig {
            size: vocab_size,
            ..VocabConfig::default()
        },
    )
    .expect("synthetic data builds a vocabulary");
    (vocab, sc)
}

/// Runs the inference benchmarks (and training, with the `train` feature) on `device`.
pub fn run(
    cfg: &SmartConfig,
    device: &Device,
    backend: &str,
    train_steps: usize,
    rollouts: usize,
) -> BenchReport {
    let (vocab, scenarios) = bench_data(8, cfg.vocab_size);
    let mut cfg = cfg.clone();
    cfg.vocab_size = vocab.len();
    let map_cfg = MapTokenConfig::default();
    let samples: Vec<SceneSample> = scenarios
        .iter()
        .map(|s| SceneSample::from_scenario(s, &vocab, &map_cfg))
        .collect();
    let model = Smart::new(&cfg, device);
    let params = burn::module::Module::num_params(&model);

    let (train_scenes_per_s, train_gflops) =
        train_bench(&cfg, &vocab, &samples, device, train_steps);

    let bundle = Bundle {
        meta: BundleMeta {
            model: cfg.clone(),
            map_tokens: map_cfg.clone(),
            loss: "bench".into(),
            steps: 0,
            precision: "f32".into(),
            sampling: None,
        },
        vocab: vocab.clone(),
        model,
    };
    let policy = SmartPolicy::new(bundle, Sampling::default(), device.clone());
    let sc = &scenarios[0];
    let agents = sc.sim_agent_indices();
    let future = sc.num_steps() - sc.current_index - 1;
    let t0 = Instant::now();
    for r in 0..rollouts {
        stopgo_core::rollout::rollout_once(&policy, sc, &agents, r as u64, future)
            .expect("synthetic scene rolls out");
    }
    let rollouts_s = t0.elapsed().as_secs_f64();
    // the same rollouts through the rollout engine: batches of the policy's preferred size
    let t0 = Instant::now();
    let cfg_r = stopgo_core::rollout::RolloutConfig {
        rollouts,
        ..Default::default()
    };
    let batched =
        stopgo_core::rollout::run(&policy, sc, &cfg_r).expect("synthetic scene rolls out");
    let rollouts_batched_s = t0.elapsed().as_secs_f64();
    assert_eq!(batched.len(), rollouts);
    // 16 token steps + 1 extra history node per rollout
    let token_steps = (future / 5 + 1) * rollouts;
    let step_ms = 1e3 * rollouts_s / token_steps.max(1) as f64;
    let step_flops = forward_flops(
        &cfg,
        ForwardShape {
            nodes: agents.len(),
            map_tokens: 0,
            map_sources: 0,
            token_rows: 0,
        },
    );
    BenchReport {
        backend: backend.into(),
        config: cfg.name.clone(),
        params,
        train_scenes_per_s,
        train_gflops,
        agents: agents.len(),
        step_ms,
        step_gflops: step_flops / (step_ms * 1e-3) / 1e9,
        rollouts,
        rollouts_s,
        rollouts_batched_s,
    }
}

/// A fresh trainer for timing: `batch_size` scenes per step, a schedule that never ends.
#[cfg(feature = "train")]
fn bench_trainer(
    cfg: &SmartConfig,
    vocab: &MotionVocab,
    batch_size: usize,
    device: &Device,
) -> crate::train::Trainer {
    use crate::train::{TrainConfig, Trainer};
    let tc = TrainConfig {
        batch_size,
        epochs: 1000,
        ..TrainConfig::default()
    };
    Trainer::new(
        cfg.clone(),
        tc,
        vocab.clone(),
        MapTokenConfig::default(),
        device,
    )
}

#[cfg(feature = "train")]
fn train_bench(
    cfg: &SmartConfig,
    vocab: &MotionVocab,
    samples: &[SceneSample],
    device: &Device,
    steps: usize,
) -> (Option<f64>, Option<f64>) {
    if steps == 0 {
        return (None, None);
    }
    let mut t = bench_trainer(cfg, vocab, samples.len(), device);
    t.train_step(samples); // warm-up
    let t0 = Instant::now();
    for _ in 0..steps {
        t.train_step(samples);
    }
    let dt = t0.elapsed().as_secs_f64();
    let refs: Vec<&SceneSample> = samples.iter().collect();
    let b = build_batch::<ChaCha8Rng>(&refs, cfg, None, device);
    let shape = ForwardShape {
        nodes: b.agents.token.dims()[0],
        map_tokens: b.map.kind.dims()[0],
        map_sources: b.map.kind.dims()[0],
        token_rows: cfg.vocab_size * cfg.token_tables,
    };
    let flops = 3.0 * forward_flops(cfg, shape) * steps as f64;
    (
        Some((samples.len() * steps) as f64 / dt),
        Some(flops / dt / 1e9),
    )
}

#[cfg(not(feature = "train"))]
fn train_bench(
    _: &SmartConfig,
    _: &MotionVocab,
    _: &[SceneSample],
    _: &Device,
    _: usize,
) -> (Option<f64>, Option<f64>) {
    (None, None)
}

/// `steps` optimizer steps of `batch_size` scenes each, on a fresh trainer after one warm-up
/// step (what `stopgo train --bench --data` samples for its op profile). Returns the scenes
/// trained in the counted steps.
#[cfg(feature = "train")]
pub fn train_steps(
    cfg: &SmartConfig,
    vocab: &MotionVocab,
    samples: &[SceneSample],
    device: &Device,
    batch_size: usize,
    steps: usize,
) -> (usize, impl FnOnce() -> usize) {
    let batch_size = batch_size.clamp(1, samples.len().max(1));
    let mut t = bench_trainer(cfg, vocab, batch_size, device);
    let train = samples.to_vec();
    t.train_step(&train);
    let run = move || {
        for _ in 0..steps {
            t.train_step(&train);
        }
        batch_size * steps
    };
    (batch_size * steps, run)
}

/// Where a training step's time goes on real scenes (`stopgo train --bench --data`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainProfile {
    pub scenes: usize,
    pub batch_size: usize,
    pub agents_per_scene: f64,
    pub nodes_per_scene: f64,
    pub map_tokens_per_scene: f64,
    /// Map tokens encoded per scene after keeping those within reach of an agent node.
    pub map_tokens_kept_per_scene: f64,
    /// Building the batch on the CPU (neighbour slots, tensors), ms per scene.
    pub batch_ms: f64,
    /// Forward + backward, whole map, ms per scene.
    pub grad_ms_full: f64,
    /// Forward + backward, reachable map only, ms per scene.
    pub grad_ms: f64,
    /// Analytic training FLOPs (3 × forward) per scene, whole map and reachable map.
    pub gflop_full: f64,
    pub gflop: f64,
    /// Share of the forward FLOPs in the map encoder (whole map, reachable map).
    pub map_share_full: f64,
    pub map_share: f64,
    /// Whole optimizer steps through [`crate::train::Trainer::train_step`] on one thread, ms
    /// per scene.
    pub step_ms: f64,
    /// CPU time / wall time over those steps (2.0 = both of two cores busy).
    pub cores_used: f64,
    /// The same steps with one shard per core on as many threads.
    pub threads: usize,
    pub step_ms_threads: f64,
    pub cores_used_threads: f64,
    /// Largest |logit| difference between the whole and the reachable map (no dropout).
    pub max_logit_gap: f64,
    /// Same-backend matrix products: `[4096, 64] × [64, 256]` (SMART's feed-forward shape) and
    /// `[1024, 1024]²`, GFLOP/s.
    pub gemm_small_gflops: f64,
    pub gemm_large_gflops: f64,
}

/// Process CPU time (user + system) in seconds, from /proc (0 where unavailable).
pub fn process_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // fields after the parenthesised command name: state is field 3, utime 14, stime 15
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

/// GFLOP/s of `reps` products `[n, k] × [k, m]` on `device`.
pub fn gemm_gflops(device: &Device, n: usize, k: usize, m: usize, reps: usize) -> f64 {
    use burn::tensor::{Distribution, Tensor};
    let a = Tensor::<2>::random([n, k], Distribution::Default, device);
    let b = Tensor::<2>::random([k, m], Distribution::Default, device);
    let _ = a.clone().matmul(b.clone()).into_data();
    let t0 = Instant::now();
    for _ in 0..reps {
        let _ = a.clone().matmul(b.clone()).into_data();
    }
    2.0 * (n * k * m * reps) as f64 / t0.elapsed().as_secs_f64() / 1e9
}

/// Profiles training on `samples` (real tokenized scenes): `steps` optimizer steps of
/// `batch_size` scenes, plus the same batches' gradients with and without map pruning.
#[cfg(feature = "train")]
pub fn profile_training(
    cfg: &SmartConfig,
    vocab: &MotionVocab,
    samples: &[SceneSample],
    device: &Device,
    batch_size: usize,
    steps: usize,
) -> TrainProfile {
    use crate::batch::build_batch_with;
    use crate::loss::ScalarExt;
    use crate::train::Trainer;
    use burn::module::Module;
    let batch_size = batch_size.clamp(1, samples.len().max(1));
    let mut t = bench_trainer(cfg, vocab, batch_size, device);
    let groups: Vec<Vec<&SceneSample>> = samples
        .chunks(batch_size)
        .take(steps.max(1))
        .map(|c| c.iter().collect())
        .collect();
    let scenes: usize = groups.iter().map(Vec::len).sum();
    let mut agents = 0usize;
    let mut nodes = 0usize;
    let (mut m_full, mut m_kept) = (0usize, 0usize);
    let (mut f_full, mut f_kept, mut map_full, mut map_kept) = (0.0, 0.0, 0.0, 0.0);
    let mut batch_s = 0.0;
    let (mut grad_full_s, mut grad_s) = (0.0, 0.0);
    let mut max_logit_gap = 0.0f64;
    let shape = |b: &crate::batch::Batch| ForwardShape {
        nodes: b.agents.token.dims()[0],
        map_tokens: b.map.kind.dims()[0],
        map_sources: b.map.kind.dims()[0],
        token_rows: cfg.vocab_size * cfg.token_tables,
    };
    let map_only = |s: ForwardShape| {
        forward_flops(cfg, s) - forward_flops(cfg, ForwardShape { map_tokens: 0, ..s })
    };
    // warm-up (allocator, kernels)
    let _ = t.gradients(&[build_batch_with::<ChaCha8Rng>(
        &groups[0], cfg, None, &t.device, true,
    )]);
    for g in &groups {
        agents += g.iter().map(|s| s.agents.len()).sum::<usize>();
        m_full += g.iter().map(|s| s.map.pose.len()).sum::<usize>();
        let t0 = Instant::now();
        let near = build_batch_with::<ChaCha8Rng>(g, cfg, None, &t.device, true);
        batch_s += t0.elapsed().as_secs_f64();
        let all = build_batch_with::<ChaCha8Rng>(g, cfg, None, &t.device, false);
        nodes += near.agents.token.dims()[0];
        m_kept += near.map.kind.dims()[0];
        let (sn, sa) = (shape(&near), shape(&all));
        f_kept += 3.0 * forward_flops(cfg, sn);
        f_full += 3.0 * forward_flops(cfg, sa);
        map_kept += map_only(sn);
        map_full += map_only(sa);
        // the same logits either way (no dropout): the pruning is exact on real scenes too
        let valid = t.model.valid();
        let device = t.device.clone().without_autodiff();
        let table = valid.token_table(crate::batch::token_features(vocab, &device));
        let logits = |prune: bool| {
            let b = build_batch_with::<ChaCha8Rng>(g, cfg, None, &device, prune);
            valid.forward(valid.encode_map(&b.map), &table, &b.agents)
        };
        let gap = (logits(false) - logits(true)).abs().max().into_scalar_f64();
        max_logit_gap = max_logit_gap.max(gap);
        let t0 = Instant::now();
        let _ = t.gradients(std::slice::from_ref(&all));
        grad_full_s += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let _ = t.gradients(std::slice::from_ref(&near));
        grad_s += t0.elapsed().as_secs_f64();
    }
    let train: Vec<SceneSample> = groups.iter().flatten().map(|s| (*s).clone()).collect();
    let timed = |t: &mut Trainer| {
        let (w0, c0) = (Instant::now(), process_cpu_seconds());
        for _ in 0..groups.len() {
            t.train_step(&train);
        }
        (w0.elapsed().as_secs_f64(), process_cpu_seconds() - c0)
    };
    let (wall, cpu) = timed(&mut t);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    t.set_data_parallel(&vec![device.clone(); threads]);
    let (wall_threads, cpu_threads) = timed(&mut t);
    let per = |x: f64| x / scenes.max(1) as f64;
    TrainProfile {
        scenes,
        batch_size,
        agents_per_scene: per(agents as f64),
        nodes_per_scene: per(nodes as f64),
        map_tokens_per_scene: per(m_full as f64),
        map_tokens_kept_per_scene: per(m_kept as f64),
        batch_ms: per(1e3 * batch_s),
        grad_ms_full: per(1e3 * grad_full_s),
        grad_ms: per(1e3 * grad_s),
        gflop_full: per(f_full) / 1e9,
        gflop: per(f_kept) / 1e9,
        map_share_full: 3.0 * map_full / f_full.max(1.0),
        map_share: 3.0 * map_kept / f_kept.max(1.0),
        step_ms: per(1e3 * wall),
        cores_used: if wall > 0.0 { cpu / wall } else { 0.0 },
        threads,
        step_ms_threads: per(1e3 * wall_threads),
        cores_used_threads: if wall_threads > 0.0 {
            cpu_threads / wall_threads
        } else {
            0.0
        },
        max_logit_gap,
        gemm_small_gflops: gemm_gflops(device, 4096, 64, 256, 20),
        gemm_large_gflops: gemm_gflops(device, 1024, 1024, 1024, 3),
    }
}
