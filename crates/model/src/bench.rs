//! Throughput measurements behind `stopgo train --bench`: training scenes/s, rollout
//! milliseconds per token step for 32 agents, and the wall time of 32 rollouts of one scenario,
//! with achieved GFLOP/s from [`crate::flops`].

use crate::batch::SceneSample;
#[cfg(feature = "train")]
use crate::batch::build_batch;
use crate::bundle::{Bundle, BundleMeta};
use crate::config::SmartConfig;
use crate::flops::{ForwardShape, forward_flops};
use crate::policy::{Sampling, SmartPolicy};
use crate::smart::Smart;
use crate::testdata::freeway;
use burn::tensor::Device;
#[cfg(feature = "train")]
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use stopgo_core::policy::{Policy, SimTrace};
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
    pub rollouts_s: f64,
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
        let mut trace = SimTrace::from_history(sc, &agents);
        let mut ctl = policy
            .begin(sc, &agents, r as u64)
            .expect("synthetic scene is valid");
        for _ in 0..future {
            let next = ctl.step(&trace);
            trace.push(&next);
        }
    }
    let rollouts_s = t0.elapsed().as_secs_f64();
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
    }
}

#[cfg(feature = "train")]
fn train_bench(
    cfg: &SmartConfig,
    vocab: &MotionVocab,
    samples: &[SceneSample],
    device: &Device,
    steps: usize,
) -> (Option<f64>, Option<f64>) {
    use crate::train::{TrainConfig, Trainer};
    if steps == 0 {
        return (None, None);
    }
    let tc = TrainConfig {
        batch_size: samples.len(),
        epochs: 1000,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(
        cfg.clone(),
        tc,
        vocab.clone(),
        MapTokenConfig::default(),
        device,
    );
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
