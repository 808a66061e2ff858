//! `stopgo train --bench`: the throughput runs and, with `--data`, the op profile.

use super::*;

pub(super) fn bench(args: &Args) -> Result<()> {
    let name = args.config.as_deref().unwrap_or(DEFAULT_CONFIG);
    let mut cfg = SmartConfig::preset(name).context("unknown config")?;
    cfg.vocab_size = args.vocab_size.unwrap_or(DEFAULT_VOCAB_SIZE);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!(
        "bench: config {}, {threads} hardware threads, release={}",
        cfg.name,
        !cfg!(debug_assertions)
    );
    if let Some(data) = &args.data {
        return profile(args, cfg, data);
    }
    for b in Backend::available() {
        if b == Backend::Wgpu {
            continue;
        }
        let Some(dev) = device(b) else { continue };
        let r = stopgo_model::bench::run(&cfg, &dev, b.name(), args.bench_steps, 32);
        println!(
            "{:8} {:6} params {:>9} | train {} scenes/s ({} GFLOP/s) | rollout step ({} agents) {:.2} ms ({:.2} GFLOP/s) | {} rollouts {:.2} s one by one, {:.2} s batched",
            r.backend,
            r.config,
            r.params,
            r.train_scenes_per_s
                .map_or("-".into(), |v| format!("{v:.2}")),
            r.train_gflops.map_or("-".into(), |v| format!("{v:.2}")),
            r.agents,
            r.step_ms,
            r.step_gflops,
            r.rollouts,
            r.rollouts_s,
            r.rollouts_batched_s
        );
    }
    Ok(())
}

/// `--bench --data`: where a training step's time goes on real scenes.
pub(super) fn profile(args: &Args, mut cfg: SmartConfig, data: &Path) -> Result<()> {
    let (train_files, _) = split_files(data)?;
    let scenes = args.max_scenarios.unwrap_or(8 * args.bench_steps.max(1));
    let sc = load_split(&train_files, "training", Some(scenes))?;
    let vocab = MotionVocab::build(
        &sc,
        &VocabConfig {
            size: args.vocab_size.unwrap_or(DEFAULT_VOCAB_SIZE),
            ..VocabConfig::default()
        },
    )
    .context("building the motion vocabulary")?;
    cfg.vocab_size = vocab.len();
    let map_cfg = MapTokenConfig::default();
    let samples = tokenize_all(&sc, &vocab, &map_cfg, "tokenize", args.quiet);
    let backend = Backend::parse(&args.backend).context("unknown backend")?;
    let dev = device(backend).context("backend not compiled in")?;
    let batch_size = args.batch_size.unwrap_or(DEFAULT_BATCH_SIZE);
    // the one-thread figures run on a one-thread pool (the backend's own loops included); the
    // GEMM they are held against uses every core, as PyTorch's reference did
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("building a one-thread pool")?;
    // the GEMM is timed before and after the steps, its best taken: on a shared host one
    // reading can catch a busy moment, and a low denominator would flatter the bar
    let gemm_best = || {
        (0..3)
            .map(|_| stopgo_model::bench::gemm_gflops(&dev, 1024, 1024, 1024, 3))
            .fold(0.0f64, f64::max)
    };
    let gemm_before = gemm_best();
    let p = one_thread.install(|| {
        stopgo_model::bench::profile_training(
            &cfg,
            &vocab,
            &samples,
            &dev,
            batch_size,
            args.bench_steps,
        )
    });
    let gemm_after = gemm_best();
    let gemm_all = gemm_before.max(gemm_after);
    let (scenes, steps) = stopgo_model::bench::train_steps(
        &cfg,
        &vocab,
        &samples,
        &dev,
        batch_size,
        args.bench_steps,
    );
    let (_, ops) = one_thread.install(|| crate::op_profile::profile(steps))?;
    println!(
        "profile: {} on {}, {} scenes in batches of {} from {}",
        cfg.name,
        backend.name(),
        p.scenes,
        p.batch_size,
        data.display()
    );
    if let Some(k) = backend.matmul_kernels() {
        println!("  matrix kernels: {k} (the GEMMs below and the step's products)");
    }
    println!(
        "  per scene: {:.1} agents, {:.0} agent nodes, {:.0} map tokens ({:.0} within reach of an agent)",
        p.agents_per_scene, p.nodes_per_scene, p.map_tokens_per_scene, p.map_tokens_kept_per_scene
    );
    println!(
        "  training FLOP per scene: {:.2} G with the whole map (map encoder {:.0} %), {:.2} G with the reachable map ({:.0} %)",
        p.gflop_full,
        100.0 * p.map_share_full,
        p.gflop,
        100.0 * p.map_share
    );
    println!(
        "  largest logit difference, whole vs reachable map: {:.2e}",
        p.max_logit_gap
    );
    println!(
        "  ms per scene: batch building {:.1}, forward+backward {:.1} whole map / {:.1} reachable map, whole step {:.1}",
        p.batch_ms, p.grad_ms_full, p.grad_ms, p.step_ms
    );
    println!(
        "  achieved {:.2} GFLOP/s (whole map {:.2}); one-thread GEMM on the same backend: {:.1} GFLOP/s [4096×64·64×256], {:.1} GFLOP/s [1024³]",
        p.gflop / (p.grad_ms * 1e-3),
        p.gflop_full / (p.grad_ms_full * 1e-3),
        p.gemm_small_gflops,
        p.gemm_large_gflops
    );
    let achieved = p.gflop / (p.grad_ms * 1e-3);
    println!(
        "  bar: one-thread forward+backward {achieved:.2} GFLOP/s against the {gemm_all:.1} GFLOP/s of a 1024³ GEMM on {} threads (best of 3 before the steps, {gemm_before:.1}, and 3 after, {gemm_after:.1}) = {:.3} (goal ≥ 0.16; PyTorch eager 0.157)",
        rayon::current_num_threads(),
        achieved / gemm_all.max(1e-9)
    );
    print!("{}", ops.table(scenes, "scene"));
    println!(
        "  whole steps: one thread {:.1} ms per scene ({:.2} cores busy), {} threads {:.1} ms per scene ({:.2} cores busy): {:.2}×",
        p.step_ms,
        p.cores_used,
        p.threads,
        p.step_ms_threads,
        p.cores_used_threads,
        p.step_ms / p.step_ms_threads.max(1e-9)
    );
    Ok(())
}
