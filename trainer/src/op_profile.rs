//! Where a training step's time goes, by kind of operation (`stopgo train --bench --data`).
//!
//! The steps run under a sampling profiler (pprof, 997 Hz of CPU time) and every sample is
//! named by what its stack is doing: the backward op Burn's autodiff is running, else the
//! forward call site (a model layer or a backend op). Under autodiff Burn 0.22 records a layer
//! norm and a softmax as their element-wise parts, so their backward is counted in element-wise.

use anyhow::Result;

/// What a sampled stack was doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum OpKind {
    Matmul,
    LayerNorm,
    Fourier,
    Softmax,
    Dropout,
    GatherScatter,
    Copies,
    Elementwise,
    Autodiff,
    Optimizer,
    Batch,
    Other,
}

impl OpKind {
    pub const ALL: [OpKind; 12] = [
        OpKind::Matmul,
        OpKind::LayerNorm,
        OpKind::Fourier,
        OpKind::Softmax,
        OpKind::Dropout,
        OpKind::GatherScatter,
        OpKind::Copies,
        OpKind::Elementwise,
        OpKind::Autodiff,
        OpKind::Optimizer,
        OpKind::Batch,
        OpKind::Other,
    ];

    pub fn label(self) -> &'static str {
        match self {
            OpKind::Matmul => "matmul",
            OpKind::LayerNorm => "layer norm",
            OpKind::Fourier => "Fourier features (sin, cos, phases)",
            OpKind::Softmax => "softmax",
            OpKind::Dropout => "dropout",
            OpKind::GatherScatter => "gather / select / scatter",
            OpKind::Copies => "cat, slice, reshape copies",
            OpKind::Elementwise => "element-wise and reductions",
            OpKind::Autodiff => "autodiff bookkeeping",
            OpKind::Optimizer => "optimizer (AdamW)",
            OpKind::Batch => "batch building",
            OpKind::Other => "other",
        }
    }
}

/// Forward (including the loss) or backward pass; the optimizer and batch building count as
/// forward.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    Forward,
    Backward,
}

/// Names a backward op of burn-autodiff by its op, e.g. `float_matmul` → matmul.
fn backward_kind(op: &str) -> OpKind {
    let has = |w: &[&str]| w.iter().any(|x| op.contains(x));
    if has(&["matmul"]) {
        OpKind::Matmul
    } else if has(&["float_sin", "float_cos"]) {
        OpKind::Fourier
    } else if has(&["select", "gather", "scatter", "index"]) {
        OpKind::GatherScatter
    } else if has(&[
        "slice", "cat", "reshape", "swap", "permute", "expand", "repeat",
    ]) {
        OpKind::Copies
    } else {
        OpKind::Elementwise
    }
}

/// Names a forward backend op of burn-flex by its module and function.
fn forward_op_kind(module: &str, func: &str) -> OpKind {
    let has = |w: &[&str]| w.iter().any(|x| func.contains(x));
    match module {
        "matmul" => OpKind::Matmul,
        "gather_scatter" => OpKind::GatherScatter,
        "unary" if func == "sin" || func == "cos" => OpKind::Fourier,
        "cat" | "slice" | "reshape" | "layout" | "repeat" | "expand" => OpKind::Copies,
        _ if has(&["select", "gather", "scatter"]) => OpKind::GatherScatter,
        _ => OpKind::Elementwise,
    }
}

/// The op segment after `prefix` in a frame name (paths also sit inside generic arguments):
/// `burn_autodiff::ops::tensor::{impl#0}::float_matmul::Matmul` → `float_matmul`.
fn op_after(frame: &str, prefix: &str) -> Option<(String, String)> {
    let rest = &frame[frame.find(prefix)? + prefix.len()..];
    let mut segs = rest.split("::").filter(|s| !s.starts_with('{')).map(|s| {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect::<String>()
    });
    let module = segs.next()?;
    let func = segs.next().unwrap_or_default();
    Some((module, func))
}

/// Frames of the optimizer's work: AdamW, its per-parameter mapper, the gradient conversion and
/// clipping.
const OPTIMIZER_FRAMES: [&str; 5] = [
    "burn_optim::optim::adam",
    "ModuleOptimizerMapper",
    "GradientsParamsConverter",
    "burn_optim::grad_clipping",
    "burn_optim::optim::simple",
];

/// Classifies one sampled stack, innermost frame first. Frame names are as the unwinder gives
/// them: full paths for real functions, bare names (with generic arguments) for inlined ones.
pub fn classify(stack: &[String]) -> (OpKind, Pass) {
    let any = |needle: &str| stack.iter().any(|f| f.contains(needle));
    let named = |name: &str| {
        stack.iter().any(|f| {
            let f = f.trim_start_matches('<');
            f.starts_with(name)
                || f.contains(&format!("::{name}<"))
                || f.ends_with(&format!("::{name}"))
        })
    };
    // the optimizer's own frames (burn_optim's types also appear in the generic arguments of
    // frames that wrap a whole step, e.g. `with_dropout_seed<(GradientsParams, _), _>`)
    if OPTIMIZER_FRAMES.iter().any(|n| any(n)) {
        return (OpKind::Optimizer, Pass::Forward);
    }
    if any("execute_steps") || any("as burn_autodiff::ops::backward::Backward") {
        let op = stack
            .iter()
            .find_map(|f| op_after(f, "burn_autodiff::ops::"))
            .map(|(_, func)| func);
        return match op {
            Some(op) if !op.is_empty() => (backward_kind(&op), Pass::Backward),
            _ => (OpKind::Autodiff, Pass::Backward),
        };
    }
    if any("stopgo_model::batch::") && !any("burn_flex::") {
        return (OpKind::Batch, Pass::Forward);
    }
    let flex_op = stack.iter().find_map(|f| op_after(f, "burn_flex::ops::"));
    let flex_kind = flex_op.as_ref().map(|(m, f)| forward_op_kind(m, f));
    let kind = if named("dropout") || any("modules::dropout") {
        OpKind::Dropout
    } else if named("softmax") {
        OpKind::Softmax
    } else if flex_kind == Some(OpKind::Matmul) || named("matmul") {
        OpKind::Matmul
    } else if named("layer_norm") || named("layer_norm_impl") {
        OpKind::LayerNorm
    } else if flex_kind == Some(OpKind::Fourier)
        || any("burn_flex::ops::unary::sin")
        || any("burn_flex::ops::unary::cos")
        || named("forward3")
    {
        OpKind::Fourier
    } else if let Some(k) = flex_kind {
        k
    } else if any("burn_autodiff::") {
        OpKind::Autodiff
    } else {
        OpKind::Other
    };
    (kind, Pass::Forward)
}

/// Samples per kind and pass, over the profiled work.
#[derive(Debug, Clone, Default)]
pub struct OpProfile {
    /// `(kind, forward samples, backward samples)` in [`OpKind::ALL`] order.
    pub rows: Vec<(OpKind, u64, u64)>,
    pub samples: u64,
    pub wall_s: f64,
}

impl OpProfile {
    /// A table: share of samples per kind, forward / backward, and ms per `units`.
    pub fn table(&self, units: usize, unit: &str) -> String {
        let total = self.samples.max(1) as f64;
        let ms = 1e3 * self.wall_s / units.max(1) as f64;
        let mut out = format!(
            "  op profile ({} samples over {:.1} s; share of step time, forward + backward):\n",
            self.samples, self.wall_s
        );
        for &(k, f, b) in &self.rows {
            if f + b == 0 {
                continue;
            }
            let share = (f + b) as f64 / total;
            let split = if matches!(k, OpKind::Optimizer | OpKind::Batch) {
                " ".repeat(15)
            } else {
                format!(
                    "({:4.1} + {:4.1})",
                    100.0 * f as f64 / total,
                    100.0 * b as f64 / total
                )
            };
            out.push_str(&format!(
                "    {:<38} {:5.1} %  {split}  {:7.1} ms per {unit}\n",
                k.label(),
                100.0 * share,
                share * ms
            ));
        }
        out
    }
}

/// Runs `work` under the sampling profiler and shares its samples out by [`classify`]. With
/// `STOPGO_PROFILE_STACKS=FILE` the samples are also written there as folded stacks.
#[cfg(target_os = "linux")]
pub fn profile<T>(work: impl FnOnce() -> T) -> Result<(T, OpProfile)> {
    use std::collections::HashMap;
    let guard = pprof::ProfilerGuardBuilder::default()
        .frequency(997)
        .blocklist(&["libc", "libgcc", "pthread", "vdso"])
        .build()?;
    let t0 = std::time::Instant::now();
    let out = work();
    let wall_s = t0.elapsed().as_secs_f64();
    let report = guard.report().build()?;
    let dump = std::env::var("STOPGO_PROFILE_STACKS").ok();
    let mut counts: HashMap<(OpKind, bool), u64> = HashMap::new();
    let mut samples = 0u64;
    let mut folded = String::new();
    for (frames, &n) in &report.data {
        let stack: Vec<String> = frames
            .frames
            .iter()
            .flat_map(|f| f.iter().map(|s| s.name()))
            .collect();
        if dump.is_some() {
            let names: Vec<&str> = stack.iter().rev().map(String::as_str).collect();
            folded.push_str(&format!("{} {n}\n", names.join(";")));
        }
        let (kind, pass) = classify(&stack);
        let n = n.max(0) as u64;
        *counts.entry((kind, pass == Pass::Backward)).or_default() += n;
        samples += n;
    }
    if let Some(path) = dump {
        std::fs::write(&path, folded)?;
        eprintln!("op profile: folded stacks in {path} (flame graph input)");
    }
    let rows = OpKind::ALL
        .iter()
        .map(|&k| {
            (
                k,
                counts.get(&(k, false)).copied().unwrap_or(0),
                counts.get(&(k, true)).copied().unwrap_or(0),
            )
        })
        .collect();
    Ok((
        out,
        OpProfile {
            rows,
            samples,
            wall_s,
        },
    ))
}

/// No sampling profiler off Linux.
#[cfg(not(target_os = "linux"))]
pub fn profile<T>(work: impl FnOnce() -> T) -> Result<(T, OpProfile)> {
    let _ = work;
    anyhow::bail!("the op profile needs Linux (pprof's SIGPROF sampler)")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stack(frames: &[&str]) -> Vec<String> {
        frames.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn stacks_are_named_by_their_backward_op_else_their_forward_call_site() {
        // as pprof names frames: bare names for inlined functions, paths in generic arguments
        let execute = "{closure#0}<alloc::boxed::Box<dyn burn_autodiff::graph::base::Step>, burn_autodiff::runtime::server::{impl#0}::execute_steps::{closure_env#0}>";
        let bw = stack(&[
            "gemm_f32::microkernel::fma::f32::x2x6",
            "matmul_gemm<f32>",
            "binary<burn_flex::backend::Flex, burn_autodiff::ops::tensor::{impl#0}::float_matmul::{impl#0}::backward::{closure_env#2}<burn_flex::backend::Flex>>",
            "backward<burn_flex::backend::Flex>",
            execute,
        ]);
        assert_eq!(classify(&bw), (OpKind::Matmul, Pass::Backward));
        let sin_bw = stack(&[
            "__cosf_fma",
            "step<burn_flex::backend::Flex, burn_autodiff::ops::tensor::{impl#0}::float_sin::Sin, (), 1>",
            execute,
        ]);
        assert_eq!(classify(&sin_bw), (OpKind::Fourier, Pass::Backward));
        let mul_bw = stack(&[
            "burn_flex::ops::binary::binary_op",
            "step<burn_flex::backend::Flex, burn_autodiff::ops::tensor::{impl#0}::float_mul::Mul, (), 2>",
            execute,
        ]);
        assert_eq!(classify(&mul_bw), (OpKind::Elementwise, Pass::Backward));
        let relu_bw = stack(&[
            "step<burn_flex::backend::Flex, burn_autodiff::ops::activation::{impl#0}::relu::Relu, (), 2>",
            execute,
        ]);
        assert_eq!(classify(&relu_bw), (OpKind::Elementwise, Pass::Backward));
        // a step run inside a wrapper whose generic arguments name burn_optim's types is not
        // the optimizer's work; AdamW's own frames are
        let seeded = "with_dropout_seed<(burn_optim::optim::grads::GradientsParams, stopgo_model::train::trainer::StepStats), stopgo_model::train::trainer::{impl#1}::gradients::{closure_env#1}>";
        assert_eq!(
            classify(&stack(&[
                "gemm_f32::microkernel::fma::f32::x2x6",
                "burn_flex::ops::matmul::matmul_gemm",
                "forward<2>",
                seeded,
            ])),
            (OpKind::Matmul, Pass::Forward)
        );
        assert_eq!(
            classify(&stack(&[
                "burn_flex::ops::binary::binary_op",
                "step_dyn<burn_optim::optim::adamw::AdamW>",
                "map<burn_optim::optim::module::module_optimizer::ModuleOptimizerMapper>",
            ])),
            (OpKind::Optimizer, Pass::Forward)
        );
        let select_bw = stack(&[
            "burn_flex::ops::gather_scatter::select_add",
            "step<burn_flex::backend::Flex, burn_autodiff::ops::tensor::{impl#0}::float_select::Select, (), 1>",
            execute,
        ]);
        assert_eq!(
            classify(&select_bw),
            (OpKind::GatherScatter, Pass::Backward)
        );
        assert_eq!(
            classify(&stack(&["drop_in_place<Node>", execute])),
            (OpKind::Autodiff, Pass::Backward)
        );
        let ln_fw = stack(&[
            "burn_flex::ops::reduce::reduce_dim_f32",
            "layer_norm_impl",
            "layer_norm<burn_autodiff::backend::Autodiff<burn_flex::backend::Flex>>",
            "forward<2>",
            "forward3",
        ]);
        assert_eq!(classify(&ln_fw), (OpKind::LayerNorm, Pass::Forward));
        let sin_fw = stack(&[
            "__sinf_fma",
            "from_iter<f32, Map<Iter<f32>, burn_flex::ops::unary::unary_op_typed::{closure_env#1}<f32, burn_flex::ops::unary::sin::{closure_env#0}>>>",
            "forward",
        ]);
        assert_eq!(classify(&sin_fw), (OpKind::Fourier, Pass::Forward));
        let cat_in_fourier = stack(&[
            "__memcpy_avx_unaligned_erms",
            "burn_flex::ops::cat::cat",
            "forward3",
        ]);
        assert_eq!(classify(&cat_in_fourier), (OpKind::Fourier, Pass::Forward));
        let mm_fw = stack(&[
            "matmul_gemm<f32>",
            "burn_flex::ops::matmul::matmul",
            "forward3",
        ]);
        assert_eq!(classify(&mm_fw), (OpKind::Matmul, Pass::Forward));
        let drop_fw = stack(&["rand_chacha::guts::refill_wide", "dropout<2>", "forward"]);
        assert_eq!(classify(&drop_fw), (OpKind::Dropout, Pass::Forward));
        let soft = stack(&["burn_flex::ops::unary::exp", "softmax<3>", "forward"]);
        assert_eq!(classify(&soft), (OpKind::Softmax, Pass::Forward));
        let adam = stack(&[
            "burn_flex::ops::binary::binary_op",
            "step<burn_optim::optim::adamw::AdamW, 1>",
        ]);
        assert_eq!(classify(&adam), (OpKind::Optimizer, Pass::Forward));
        let batch = stack(&[
            "stopgo_model::neighbour_slots::PoseGrid::near",
            "reached<Map<Filter<Iter<stopgo_model::batch::NodeCpu>>>>",
        ]);
        assert_eq!(classify(&batch), (OpKind::Batch, Pass::Forward));
        let cat = stack(&[
            "__memcpy_avx_unaligned_erms",
            "burn_flex::ops::cat::cat",
            "forward",
        ]);
        assert_eq!(classify(&cat), (OpKind::Copies, Pass::Forward));
        let book = stack(&["burn_autodiff::graph::node::NodeId::new"]);
        assert_eq!(classify(&book), (OpKind::Autodiff, Pass::Forward));
        assert_eq!(classify(&stack(&["main"])), (OpKind::Other, Pass::Forward));
    }

    #[test]
    fn the_table_shares_samples_and_skips_empty_kinds() {
        let p = OpProfile {
            rows: vec![
                (OpKind::Matmul, 30, 50),
                (OpKind::Fourier, 10, 10),
                (OpKind::Dropout, 0, 0),
            ],
            samples: 100,
            wall_s: 2.0,
        };
        let t = p.table(4, "scene");
        assert!(t.contains("matmul"), "{t}");
        assert!(t.contains(" 80.0 %"), "{t}");
        assert!(t.contains("400.0 ms per scene"), "{t}");
        assert!(t.contains(" 20.0 %"), "{t}");
        assert!(!t.contains("dropout"), "{t}");
    }
}
