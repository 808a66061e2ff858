//! Building blocks of SMART (docs/smart.md §4.1): MLP layers, learnable Fourier embeddings and the
//! gated graph-attention layer, written for dense neighbour tensors `[N, K, ·]`.

use burn::module::{Module, Param};
use burn::nn::{
    Dropout, DropoutConfig, Embedding, EmbeddingConfig, Initializer, LayerNorm, LayerNormConfig,
    Linear, LinearConfig,
};
use burn::tensor::activation::{relu, sigmoid, softmax};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

thread_local! {
    static DROPOUT_RNG: std::cell::RefCell<Option<ChaCha8Rng>> = const { std::cell::RefCell::new(None) };
}

/// Runs `f` with the dropout masks of this thread drawn from a ChaCha8 stream seeded by
/// `seed`, instead of the backend's process-wide RNG: shards trained on parallel threads then
/// draw the same masks whatever the scheduling.
pub fn with_dropout_seed<T>(seed: u64, f: impl FnOnce() -> T) -> T {
    let old = DROPOUT_RNG.with_borrow_mut(|r| r.replace(ChaCha8Rng::seed_from_u64(seed)));
    let out = f();
    DROPOUT_RNG.with_borrow_mut(|r| *r = old);
    out
}

/// Dropout as burn's [`Dropout`] applies it (training, autodiff device, p > 0), with the mask
/// from [`with_dropout_seed`]'s stream when one is set.
fn dropout<const D: usize>(d: &Dropout, x: Tensor<D>) -> Tensor<D> {
    if d.prob <= 0.0 || !x.device().is_autodiff() || !d.training.val().is_enabled() {
        return x;
    }
    let dims = x.dims();
    let keep = 1.0 - d.prob;
    let mask = DROPOUT_RNG.with_borrow_mut(|r| {
        r.as_mut().map(|rng| {
            let threshold = (keep * 4_294_967_296.0).min(4_294_967_295.0) as u32;
            let scale = (1.0 / keep) as f32;
            TensorData::new(
                dropout_mask(rng, dims.iter().product(), threshold, scale),
                dims,
            )
        })
    });
    match mask {
        Some(m) => {
            let device = x.device();
            x * Tensor::<D>::from_data(m, &device)
        }
        None => d.forward(x),
    }
}

/// `n` mask values from `rng`'s next `n` words: `scale` where a word is below `threshold`, else
/// 0. The words are drawn in one fill, the same stream as `n` calls of `next_u32`.
fn dropout_mask(rng: &mut ChaCha8Rng, n: usize, threshold: u32, scale: f32) -> Vec<f32> {
    let mut words = vec![0u32; n];
    rng.fill(&mut words[..]);
    words
        .iter()
        .map(|&w| if w < threshold { scale } else { 0.0 })
        .collect()
}

fn linear(d_in: usize, d_out: usize, bias: bool, device: &Device) -> Linear {
    LinearConfig::new(d_in, d_out)
        .with_bias(bias)
        .with_initializer(Initializer::XavierUniform { gain: 1.0 })
        .init(device)
}

fn layer_norm(d: usize, device: &Device) -> LayerNorm {
    LayerNormConfig::new(d).init(device)
}

/// Embedding table initialised N(0, 0.02).
pub fn embedding(rows: usize, d: usize, device: &Device) -> Embedding {
    embedding_std(rows, d, 0.02, device)
}

/// Embedding table initialised N(0, std).
pub fn embedding_std(rows: usize, d: usize, std: f64, device: &Device) -> Embedding {
    EmbeddingConfig::new(rows, d)
        .with_initializer(Initializer::Normal { mean: 0.0, std })
        .init(device)
}

/// Linear → LayerNorm → ReLU → Linear.
#[derive(Module, Debug)]
pub struct MlpLayer {
    l1: Linear,
    ln: LayerNorm,
    l2: Linear,
}

impl MlpLayer {
    pub fn new(d_in: usize, d_hidden: usize, d_out: usize, device: &Device) -> Self {
        MlpLayer {
            l1: linear(d_in, d_hidden, true, device),
            ln: layer_norm(d_hidden, device),
            l2: linear(d_hidden, d_out, true, device),
        }
    }

    /// An MLP whose output layer starts at zero: added to a sum, it changes nothing until
    /// training moves it.
    pub fn silent(d_in: usize, d_hidden: usize, d_out: usize, device: &Device) -> Self {
        MlpLayer {
            l1: linear(d_in, d_hidden, true, device),
            ln: layer_norm(d_hidden, device),
            l2: LinearConfig::new(d_hidden, d_out)
                .with_initializer(Initializer::Zeros)
                .init(device),
        }
    }

    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.l2.forward(relu(self.ln.forward(self.l1.forward(x))))
    }
}

/// Linear(in,128) → LN → ReLU → Linear(128,d) → LN → ReLU → Linear(d,d).
#[derive(Module, Debug)]
pub struct MlpEmbedding {
    l1: Linear,
    ln1: LayerNorm,
    l2: Linear,
    ln2: LayerNorm,
    l3: Linear,
}

impl MlpEmbedding {
    pub fn new(d_in: usize, d: usize, device: &Device) -> Self {
        MlpEmbedding {
            l1: linear(d_in, 128, true, device),
            ln1: layer_norm(128, device),
            l2: linear(128, d, true, device),
            ln2: layer_norm(d, device),
            l3: linear(d, d, true, device),
        }
    }

    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let x = relu(self.ln1.forward(self.l1.forward(x)));
        let x = relu(self.ln2.forward(self.l2.forward(x)));
        self.l3.forward(x)
    }
}

/// QCNet-style Fourier embedding of `n_in` continuous inputs with learnable frequencies.
#[derive(Module, Debug)]
pub struct FourierEmbedding {
    freqs: Param<Tensor<2>>,
    mlps: Vec<MlpLayer>,
    out_ln: LayerNorm,
    out: Linear,
}

impl FourierEmbedding {
    pub fn new(n_in: usize, d: usize, bands: usize, device: &Device) -> Self {
        let freqs = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        }
        .init([n_in, bands], device);
        FourierEmbedding {
            freqs,
            mlps: (0..n_in)
                .map(|_| MlpLayer::new(2 * bands + 1, d, d, device))
                .collect(),
            out_ln: layer_norm(d, device),
            out: linear(d, d, true, device),
        }
    }

    /// Continuous inputs embedded.
    pub fn inputs(&self) -> usize {
        self.mlps.len()
    }

    /// This embedding with `extra` more inputs whose MLPs start silent ([`MlpLayer::silent`]):
    /// on inputs whose extra columns are anything, it gives what it gave before, so a trained
    /// model can learn to use new features from where it stands.
    pub fn with_silent_inputs(self, extra: usize, device: &Device) -> Self {
        if extra == 0 {
            return self;
        }
        let bands = self.freqs.dims()[1];
        let d = self.out_ln.gamma.dims()[0];
        let new_freqs: Tensor<2> = Initializer::Normal {
            mean: 0.0,
            std: 0.02,
        }
        .init([extra, bands], device)
        .val();
        let freqs = Tensor::cat(vec![self.freqs.val(), new_freqs], 0).detach();
        let mut mlps = self.mlps;
        mlps.extend((0..extra).map(|_| MlpLayer::silent(2 * bands + 1, d, d, device)));
        FourierEmbedding {
            freqs: Param::from_tensor(freqs),
            mlps,
            out_ln: self.out_ln,
            out: self.out,
        }
    }

    /// The embedding of input `i` alone, before the sum: `xi` `[N, 1]` → `[N, d]`.
    fn input_embedding(&self, i: usize, xi: Tensor<2>) -> Tensor<2> {
        let bands = self.freqs.dims()[1];
        let f = self.freqs.val().slice([i..i + 1, 0..bands]);
        let phase = xi.clone().matmul(f) * (2.0 * std::f64::consts::PI);
        let (cos, sin) = cos_sin(phase);
        let feat = Tensor::cat(vec![cos, sin, xi], 1);
        self.mlps[i].forward(feat)
    }

    /// `x`: `[N, n_in]`; `categorical`: optional `[N, d]` added before the output block.
    pub fn forward(&self, x: Tensor<2>, categorical: Option<Tensor<2>>) -> Tensor<2> {
        let [n, n_in] = x.dims();
        let mut sum: Option<Tensor<2>> = categorical;
        for i in 0..n_in.min(self.mlps.len()) {
            let e = self.input_embedding(i, x.clone().slice([0..n, i..i + 1]));
            sum = Some(match sum {
                Some(s) => s + e,
                None => e,
            });
        }
        let s = sum.expect("at least one input");
        self.out.forward(relu(self.out_ln.forward(s)))
    }

    /// `x`: `[N, K, n_in]` → `[N, K, d]`.
    pub fn forward3(&self, x: Tensor<3>) -> Tensor<3> {
        per_slot(x, |rows| self.forward(rows, None))
    }

    /// Per input, the fastest phase its Fourier features turn at: 2π · max |frequency|
    /// (radians per unit of the input).
    pub fn fastest_phase(&self) -> Vec<f32> {
        let [n_in, bands] = self.freqs.dims();
        let f: Vec<f32> = self
            .freqs
            .val()
            .into_data()
            .convert::<f32>()
            .iter::<f32>()
            .collect();
        (0..n_in)
            .map(|i| {
                let m = f[i * bands..(i + 1) * bands]
                    .iter()
                    .fold(0.0f32, |m, x| m.max(x.abs()));
                2.0 * std::f32::consts::PI * m
            })
            .collect()
    }

    /// This embedding for inference with every input's own part (Fourier features and its
    /// MLP, a function of that one number) tabulated over its range `ranges[i]` and read back
    /// by linear interpolation ([`FourierTable`]). Each input gets 2ᵏ + 1 evenly spaced points
    /// ([`MIN_TABLE_POINTS`] to [`MAX_TABLE_POINTS`]), enough that its fastest feature turns
    /// by at most `phase_step` radians from one to the next; a range of a power of two in
    /// length then puts its binary fractions down to 2⁻ᵏ of it on points.
    pub fn tabulate(&self, ranges: &[(f32, f32)], phase_step: f32) -> FourierTable {
        let device = self.freqs.device();
        let c = ranges.len().min(self.mlps.len());
        let ranges = &ranges[..c];
        let phase = self.fastest_phase();
        let points: Vec<usize> = ranges
            .iter()
            .zip(&phase)
            .map(|(&(lo, hi), &w)| {
                let steps = ((hi - lo) * w / phase_step).ceil().max(1.0) as usize;
                (steps.next_power_of_two() + 1).clamp(MIN_TABLE_POINTS, MAX_TABLE_POINTS)
            })
            .collect();
        let rows: Vec<Tensor<2>> = ranges
            .iter()
            .zip(&points)
            .enumerate()
            .map(|(i, (&(lo, hi), &p))| {
                let grid: Vec<f32> = (0..p)
                    .map(|k| lo + (hi - lo) * (k as f32 / (p - 1) as f32))
                    .collect();
                let xi = Tensor::from_data(TensorData::new(grid, [p, 1]), &device);
                self.input_embedding(i, xi)
            })
            .collect();
        let cols = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [1, c]), &device);
        let mut first = 0;
        let offsets: Vec<f32> = points
            .iter()
            .map(|&p| {
                first += p;
                (first - p) as f32
            })
            .collect();
        // each point's row beside the step to the next point (zero after an input's last)
        let steps: Vec<Tensor<2>> = rows
            .iter()
            .map(|r| {
                let [p, d] = r.dims();
                let next = Tensor::cat(
                    vec![
                        r.clone().slice([1..p, 0..d]),
                        r.clone().slice([p - 1..p, 0..d]),
                    ],
                    0,
                );
                next - r.clone()
            })
            .collect();
        FourierTable {
            table: Tensor::cat(rows, 0),
            steps: Tensor::cat(steps, 0),
            lo: cols(ranges.iter().map(|r| r.0).collect()),
            inv_step: cols(
                ranges
                    .iter()
                    .zip(&points)
                    .map(|(&(lo, hi), &p)| (p - 1) as f32 / (hi - lo))
                    .collect(),
            ),
            offset: cols(offsets),
            last: cols(points.iter().map(|&p| (p - 1) as f32).collect()),
            ranges: ranges.to_vec(),
            points,
            out_ln: self.out_ln.clone(),
            out: self.out.clone(),
        }
    }
}

/// Fewest and most points per input of a [`FourierTable`].
pub const MIN_TABLE_POINTS: usize = 1025;
pub const MAX_TABLE_POINTS: usize = 65537;

/// A [`FourierEmbedding`] for inference ([`FourierEmbedding::tabulate`]): each input's own
/// embedding is read from a table by linear interpolation instead of being computed (the
/// sin/cos of every band and a `2·bands+1 → d → d` MLP per input and edge). At the table's
/// points it is the embedding itself; between them it differs by the interpolation error
/// (the tests bound it on the logits); inputs beyond a range are clamped to it.
#[derive(Debug, Clone)]
pub struct FourierTable {
    /// Input i's values at its points, one row each, input after input.
    table: Tensor<2>,
    /// Each row's step to the next point's (zero after an input's last point).
    steps: Tensor<2>,
    /// `[1, inputs]` each range's start, points per unit, first row and last point.
    lo: Tensor<2>,
    inv_step: Tensor<2>,
    offset: Tensor<2>,
    last: Tensor<2>,
    ranges: Vec<(f32, f32)>,
    points: Vec<usize>,
    out_ln: LayerNorm,
    out: Linear,
}

impl FourierTable {
    /// Inputs tabulated (the columns `forward` reads).
    pub fn inputs(&self) -> usize {
        self.ranges.len()
    }

    /// Points of each input's table.
    pub fn points(&self) -> &[usize] {
        &self.points
    }

    /// As [`FourierEmbedding::forward`]: `x` `[N, inputs]`, `categorical` `[N, d]`.
    pub fn forward(&self, x: Tensor<2>, categorical: Option<Tensor<2>>) -> Tensor<2> {
        let [n, c] = x.dims();
        assert_eq!(c, self.inputs(), "a table of {} inputs", self.inputs());
        let d = self.table.dims()[1];
        let u = ((x - self.lo.clone()) * self.inv_step.clone())
            .clamp_min(0.0)
            .min_pair(self.last.clone());
        let below = u.clone().floor().min_pair(self.last.clone() - 1.0);
        let frac = (u - below.clone()).reshape([n * c, 1]);
        let idx = (below + self.offset.clone()).int().reshape([n * c]);
        let a = self.table.clone().select(0, idx.clone());
        let e = a + self.steps.clone().select(0, idx) * frac;
        let mut s = e.reshape([n, c, d]).sum_dim(1).reshape([n, d]);
        if let Some(cat) = categorical {
            s = cat + s;
        }
        self.out.forward(relu(self.out_ln.forward(s)))
    }

    /// `x`: `[N, K, inputs]` → `[N, K, d]`.
    pub fn forward3(&self, x: Tensor<3>) -> Tensor<3> {
        per_slot(x, |rows| self.forward(rows, None))
    }
}

/// `embed` applied to every (node, slot) row of `x` `[N, K, c]`: `[N, K, d]`.
fn per_slot(x: Tensor<3>, embed: impl FnOnce(Tensor<2>) -> Tensor<2>) -> Tensor<3> {
    let [n, k, c] = x.dims();
    let y = embed(x.reshape([n * k, c]));
    let d = y.dims()[1];
    y.reshape([n, k, d])
}

/// Keys and values projected from source nodes, before gathering: `[N_src, H·h]` each.
#[derive(Clone, Debug)]
pub struct SourceKv {
    pub k: Tensor<2>,
    pub v: Tensor<2>,
}

impl SourceKv {
    /// Gathers `k` rows for every (dst, slot): `idx` has `N·K` entries → `[N, K, H·h]`.
    pub fn gather(
        &self,
        idx: &Tensor<1, burn::tensor::Int>,
        n: usize,
        k: usize,
    ) -> (Tensor<3>, Tensor<3>) {
        let w = self.k.dims()[1];
        (
            self.k.clone().select(0, idx.clone()).reshape([n, k, w]),
            self.v.clone().select(0, idx.clone()).reshape([n, k, w]),
        )
    }
}

/// cos and sin of `phase`, each evaluated once: under autodiff their derivatives (−sin and
/// cos) are these values, kept for the backward pass instead of evaluated again there. The
/// values are the plain ones (`phase − phase` is exactly 0); only the gradient's route differs.
fn cos_sin(phase: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    if !phase.device().is_autodiff() {
        return (phase.clone().cos(), phase.sin());
    }
    let fixed = phase.clone().detach();
    let (c, s) = (fixed.clone().cos(), fixed.clone().sin());
    // zero, with gradient one
    let delta = phase - fixed;
    (c.clone() - delta.clone() * s.clone(), s + delta * c)
}

/// Epsilon of every layer norm (burn's default).
const LN_EPS: f64 = 1e-5;

/// Relative-position embeddings `[N, K, d]` normalised over their features without the affine
/// part: what every layer's `ln_r` starts from. An edge set's embeddings are shared by all
/// blocks, so this runs once per edge set instead of once per layer, and each
/// [`AttentionLayer::forward`] folds its own γ and β into its edge projections.
pub fn normalise_edges(r: Tensor<3>) -> Tensor<3> {
    let d = r.dims()[2];
    let ones = Tensor::ones([d], &r.device());
    burn::tensor::module::layer_norm(r, ones, None, LN_EPS)
}

/// `x` `[N, K, d]` through weight `[d, out]` and bias as one `[N·K, d]` product: Burn keeps a
/// 3-d input whose K is a multiple of 32 as N small products.
fn project_rows(x: Tensor<3>, weight: Tensor<2>, bias: Tensor<1>) -> Tensor<3> {
    let [n, k, d] = x.dims();
    let out = weight.dims()[1];
    burn::tensor::module::linear(x.reshape([n * k, d]), weight, Some(bias)).reshape([n, k, out])
}

/// Slots per node from which a rollout step's attention takes each head's query back through
/// the edge projection instead of projecting every edge ([`AttentionLayer::forward_projected`]).
/// Below it the two small per-node products cost as much as the projections they replace
/// (measured: the same rollout time with 16 map slots, about 5 % less with 24 agent slots).
pub const REASSOCIATE_SLOTS: usize = 24;

/// One edge set's key and value projections of the same layer in every block, with each
/// layer's `ln_r` folded in once per model (inference) instead of at every step.
#[derive(Debug, Clone)]
pub struct EdgeProjection {
    /// Per block: key weight and bias, value weight and bias.
    blocks: Vec<[(Tensor<2>, Tensor<1>); 2]>,
    /// Per block, the same weights per head as block-diagonal matrices: the key weight's
    /// transpose `[H·h, H·d]` (head j's query `[h]` → its `[d]` row through `W_k,jᵀ`) and the
    /// value weight `[H·d, H·h]` (head j's weighted edge sum `[d]` → `[h]`).
    per_head: Vec<[Tensor<2>; 2]>,
}

/// Head j's columns `j·h..(j+1)·h` of `w` `[d, H·h]` laid along the diagonal of a block
/// matrix: transposed, `[H·h, H·d]`; else as they are, `[H·d, H·h]`.
fn per_head_diagonal(w: &Tensor<2>, heads: usize, transposed: bool) -> Tensor<2> {
    let [d, width] = w.dims();
    let hd = width / heads;
    let device = w.device();
    let rows = (0..heads)
        .map(|j| {
            let head = w.clone().slice([0..d, j * hd..(j + 1) * hd]);
            let (head, r, c) = if transposed {
                (head.transpose(), hd, d)
            } else {
                (head, d, hd)
            };
            Tensor::cat(
                vec![
                    Tensor::zeros([r, j * c], &device),
                    head,
                    Tensor::zeros([r, (heads - 1 - j) * c], &device),
                ],
                1,
            )
        })
        .collect();
    Tensor::cat(rows, 0)
}

impl EdgeProjection {
    /// The projections of `layers`, one per block in block order.
    pub fn new<'a>(layers: impl IntoIterator<Item = &'a AttentionLayer>) -> Self {
        let (mut blocks, mut per_head) = (Vec::new(), Vec::new());
        for l in layers {
            let (key, val) = (
                l.folded_edge_projection(&l.to_k_r),
                l.folded_edge_projection(&l.to_v_r),
            );
            per_head.push([
                per_head_diagonal(&key.0, l.num_heads, true),
                per_head_diagonal(&val.0, l.num_heads, false),
            ]);
            blocks.push([key, val]);
        }
        EdgeProjection { blocks, per_head }
    }

    /// Block `block`'s key and value parts `[N, K, H·h]` of normalised edges `[N, K, d]`
    /// ([`normalise_edges`]).
    pub fn project(&self, block: usize, r_norm: &Tensor<3>) -> (Tensor<3>, Tensor<3>) {
        let [(wk, bk), (wv, bv)] = &self.blocks[block];
        (
            project_rows(r_norm.clone(), wk.clone(), bk.clone()),
            project_rows(r_norm.clone(), wv.clone(), bv.clone()),
        )
    }
}

/// SMART's AttentionLayer over dense neighbour slots: every destination node has `K` source
/// slots with a 0/1 mask, gated update, post-norm residuals and a 4d feed-forward block.
#[derive(Module, Debug)]
pub struct AttentionLayer {
    ln_src: LayerNorm,
    ln_dst: Option<LayerNorm>,
    ln_r: LayerNorm,
    to_q: Linear,
    to_k: Linear,
    to_v: Linear,
    to_k_r: Linear,
    to_v_r: Linear,
    to_s: Linear,
    to_g: Linear,
    to_out: Linear,
    attn_drop: Dropout,
    ln_post: LayerNorm,
    ff_pre: LayerNorm,
    ff1: Linear,
    ff_drop: Dropout,
    ff2: Linear,
    ff_post: LayerNorm,
    num_heads: usize,
    head_dim: usize,
}

impl AttentionLayer {
    pub fn new(
        d: usize,
        num_heads: usize,
        head_dim: usize,
        dropout: f64,
        bipartite: bool,
        device: &Device,
    ) -> Self {
        let w = num_heads * head_dim;
        AttentionLayer {
            ln_src: layer_norm(d, device),
            ln_dst: bipartite.then(|| layer_norm(d, device)),
            ln_r: layer_norm(d, device),
            to_q: linear(d, w, true, device),
            to_k: linear(d, w, false, device),
            to_v: linear(d, w, true, device),
            to_k_r: linear(d, w, false, device),
            to_v_r: linear(d, w, true, device),
            to_s: linear(d, w, true, device),
            to_g: linear(w + d, w, true, device),
            to_out: linear(w, d, true, device),
            attn_drop: DropoutConfig::new(dropout).init(),
            ln_post: layer_norm(d, device),
            ff_pre: layer_norm(d, device),
            ff1: linear(d, 4 * d, true, device),
            ff_drop: DropoutConfig::new(dropout).init(),
            ff2: linear(4 * d, d, true, device),
            ff_post: layer_norm(d, device),
            num_heads,
            head_dim,
        }
    }

    /// Keys/values of source nodes `[N_src, d]` (done once per node, then gathered per edge).
    pub fn project_src(&self, x_src: Tensor<2>) -> SourceKv {
        let x = self.ln_src.forward(x_src);
        SourceKv {
            k: self.to_k.forward(x.clone()),
            v: self.to_v.forward(x),
        }
    }

    /// `lin` after `ln_r`'s affine part, as one projection of the normalised edges: weight
    /// diag(γ) W and bias β W + b (zero when there is neither).
    fn folded_edge_projection(&self, lin: &Linear) -> (Tensor<2>, Tensor<1>) {
        let w = lin.weight.val();
        let [d, out] = w.dims();
        let folded = w.clone() * self.ln_r.gamma.val().reshape([d, 1]);
        let beta = self
            .ln_r
            .beta
            .as_ref()
            .map(|b| b.val().reshape([1, d]).matmul(w.clone()).reshape([out]));
        let bias = match (beta, &lin.bias) {
            (Some(b), Some(c)) => b + c.val(),
            (b, c) => b
                .or_else(|| c.as_ref().map(|c| c.val()))
                .unwrap_or_else(|| Tensor::zeros([out], &w.device())),
        };
        (folded, bias)
    }

    /// `lin` applied to `ln_r`'s output ([`Self::folded_edge_projection`]), as one 2-d
    /// product over every (node, slot) row.
    fn project_edges(&self, lin: &Linear, r_norm: Tensor<3>) -> Tensor<3> {
        let (weight, bias) = self.folded_edge_projection(lin);
        project_rows(r_norm, weight, bias)
    }

    /// Updates destination nodes `x_dst` `[N, d]` from gathered source keys/values
    /// `[N, K, H·h]`, relative-position embeddings `r_norm` `[N, K, d]` already normalised
    /// ([`normalise_edges`]; this layer's `ln_r` affine part is applied here) and `mask`
    /// `[N, K]` (1 = edge).
    pub fn forward(
        &self,
        x_dst: Tensor<2>,
        k_src: Tensor<3>,
        v_src: Tensor<3>,
        r_norm: Tensor<3>,
        mask: Tensor<2>,
    ) -> Tensor<2> {
        let key = k_src + self.project_edges(&self.to_k_r, r_norm.clone());
        let val = v_src + self.project_edges(&self.to_v_r, r_norm);
        self.forward_with_edges(x_dst, key, val, mask)
    }

    /// [`Self::forward`] with this layer's edge projection folded beforehand
    /// ([`EdgeProjection`], at `block`). From [`REASSOCIATE_SLOTS`] slots on, the edges are
    /// not projected: each head's score of an edge `q·(W_k r + b_k)` is taken as
    /// `(W_kᵀ q)·r + q·b_k`, and its value part of the update `Σ a (W_v r + b_v)` as
    /// `W_v (Σ a r) + (Σ a) b_v` (the same sums in another order: a `d`-row per head and node
    /// instead of an `H·h`-row per edge).
    pub fn forward_projected(
        &self,
        x_dst: Tensor<2>,
        k_src: Tensor<3>,
        v_src: Tensor<3>,
        r_norm: &Tensor<3>,
        edges: (&EdgeProjection, usize),
        mask: Tensor<2>,
    ) -> Tensor<2> {
        let [n, k, d] = r_norm.dims();
        if k < REASSOCIATE_SLOTS {
            let (key_r, val_r) = edges.0.project(edges.1, r_norm);
            return self.forward_with_edges(x_dst, k_src + key_r, v_src + val_r, mask);
        }
        let (h, hd) = (self.num_heads, self.head_dim);
        let w = h * hd;
        let [(_, bk), (_, bv)] = &edges.0.blocks[edges.1];
        let [wk_t, wv] = &edges.0.per_head[edges.1];
        let xd = self.dst_norm(x_dst.clone());
        let q = self.to_q.forward(xd.clone());
        let scale = 1.0 / (hd as f64).sqrt();
        // score = q·k_src + (W_kᵀ q)·r + q·b_k, per head
        let from_src = (q.clone().reshape([n, 1, h, hd]) * k_src.reshape([n, k, h, hd]))
            .sum_dim(3)
            .reshape([n, k, h]);
        let q_back = q.clone().matmul(wk_t.clone()).reshape([n, h, d]);
        let from_edge = q_back
            .matmul(r_norm.clone().swap_dims(1, 2))
            .swap_dims(1, 2);
        let from_bias = (q * bk.clone().reshape([1, w]))
            .reshape([n, h, hd])
            .sum_dim(2)
            .reshape([n, 1, h]);
        let scores = (from_src + from_edge + from_bias) * scale;
        let att = self.attend(scores, mask);
        // update = Σ a v_src + W_v (Σ a r) + (Σ a) b_v, per head
        let from_src = (att.clone().reshape([n, k, h, 1]) * v_src.reshape([n, k, h, hd]))
            .sum_dim(1)
            .reshape([n, w]);
        let weighted = att.clone().swap_dims(1, 2).matmul(r_norm.clone());
        let from_edge = weighted.reshape([n, h * d]).matmul(wv.clone());
        let from_bias =
            (att.sum_dim(1).reshape([n, h, 1]) * bv.clone().reshape([1, h, hd])).reshape([n, w]);
        self.update(x_dst, xd, from_src + from_edge + from_bias)
    }

    /// The destination nodes normalised as the layer reads them.
    fn dst_norm(&self, x_dst: Tensor<2>) -> Tensor<2> {
        match &self.ln_dst {
            Some(ln) => ln.forward(x_dst),
            None => self.ln_src.forward(x_dst),
        }
    }

    /// Attention weights `[N, K, H]` from scaled scores: softmax over the unmasked slots.
    fn attend(&self, scores: Tensor<3>, mask: Tensor<2>) -> Tensor<3> {
        let [n, k, _] = scores.dims();
        let m = mask.reshape([n, k, 1]);
        let scores = scores + (m.clone() - 1.0) * 1e9;
        let att = softmax(scores, 1) * m;
        dropout(&self.attn_drop, att)
    }

    /// The gated update of `x_dst` from the aggregated values `agg` `[N, H·h]` (`xd`: the
    /// normalised destinations), then the feed-forward block.
    fn update(&self, x_dst: Tensor<2>, xd: Tensor<2>, agg: Tensor<2>) -> Tensor<2> {
        let g = sigmoid(
            self.to_g
                .forward(Tensor::cat(vec![agg.clone(), xd.clone()], 1)),
        );
        let upd = agg.clone() + g * (self.to_s.forward(xd) - agg);
        let x = x_dst + self.ln_post.forward(self.to_out.forward(upd));
        let ff = self.ff2.forward(dropout(
            &self.ff_drop,
            relu(self.ff1.forward(self.ff_pre.forward(x.clone()))),
        ));
        x.clone() + self.ff_post.forward(ff)
    }

    /// [`Self::forward`] from each edge's key and value `[N, K, H·h]` (source and relative
    /// position together).
    fn forward_with_edges(
        &self,
        x_dst: Tensor<2>,
        key: Tensor<3>,
        val: Tensor<3>,
        mask: Tensor<2>,
    ) -> Tensor<2> {
        let [n, k, w] = key.dims();
        let (h, hd) = (self.num_heads, self.head_dim);
        let xd = self.dst_norm(x_dst.clone());
        let key = key.reshape([n, k, h, hd]);
        let val = val.reshape([n, k, h, hd]);
        let q = self.to_q.forward(xd.clone()).reshape([n, 1, h, hd]);
        let scale = 1.0 / (hd as f64).sqrt();
        let scores = (q * key).sum_dim(3).reshape([n, k, h]) * scale;
        let att = self.attend(scores, mask);
        let agg = (att.reshape([n, k, h, 1]) * val).sum_dim(1).reshape([n, w]);
        self.update(x_dst, xd, agg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use rand::RngCore;

    /// A tabulated embedding (frequencies drawn 50× wider than the initial ones, as a trained
    /// model's can be) gives the computed one at its points, stays within 1e-3 of it between
    /// them, and reads inputs beyond a range as the range's end.
    #[test]
    fn a_tabulated_embedding_is_the_computed_one_at_its_points_and_close_between() {
        let device = default_device().expect("backend");
        let mut e = FourierEmbedding::new(2, 16, 8, &device);
        e.freqs = Param::from_tensor(e.freqs.val() * 50.0);
        let ranges = [(0.0, 64.0), (-4.0, 0.0)];
        let t = e.tabulate(&ranges, 0.01);
        let col = |v: Vec<f32>| {
            Tensor::<2>::from_data(TensorData::new(v.clone(), [v.len() / 2, 2]), &device)
        };
        let diff = |x: Tensor<2>, y: Tensor<2>| -> f32 {
            (t.forward(x, None) - e.forward(y, None))
                .abs()
                .max()
                .into_scalar()
        };
        // on the points: 0.25 m and 1/64 s apart
        let on: Vec<f32> = (0..20)
            .flat_map(|k| [k as f32 * 0.25 * 3.0, -(k as f32) / 64.0])
            .collect();
        assert!(diff(col(on.clone()), col(on)) < 1e-5);
        // between them
        let between: Vec<f32> = (0..50)
            .flat_map(|k| [0.1 + k as f32 * 1.27, -0.003 - k as f32 * 0.079])
            .collect();
        let d = diff(col(between.clone()), col(between));
        assert!(d < 1e-3, "{d}");
        assert!(d > 0.0, "interpolated, not computed");
        // beyond the ranges: the ends
        assert!(diff(col(vec![80.0, 1.0]), col(vec![64.0, 0.0])) < 1e-5);
        assert!(diff(col(vec![-3.0, -9.0]), col(vec![0.0, -4.0])) < 1e-5);
    }

    /// The dropout mask drawn in one fill is the one drawn word by word, so training with
    /// it is the same as before, and it keeps about `1 − p` of the values.
    #[test]
    fn dropout_masks_drawn_in_one_fill_are_those_drawn_word_by_word() {
        let (threshold, scale) = ((0.9 * 4_294_967_296.0) as u32, 1.0 / 0.9);
        let mut filled = ChaCha8Rng::seed_from_u64(11);
        let mut stepped = ChaCha8Rng::seed_from_u64(11);
        // odd lengths and a stream already part-way into a block
        for n in [1usize, 7, 64, 1000, 4097] {
            let got = dropout_mask(&mut filled, n, threshold, scale);
            let want: Vec<f32> = (0..n)
                .map(|_| {
                    if stepped.next_u32() < threshold {
                        scale
                    } else {
                        0.0
                    }
                })
                .collect();
            assert_eq!(got, want, "{n} words");
        }
        let kept = dropout_mask(&mut filled, 100_000, threshold, scale);
        let share = kept.iter().filter(|&&m| m > 0.0).count() as f64 / 1e5;
        assert!((share - 0.9).abs() < 0.01, "{share}");
    }

    /// Folding `ln_r`'s γ and β into the edge projections, with the normalisation done once
    /// per edge set, gives what the layer computed with its own `ln_r` before: the keys and
    /// values `k + W_k ln_r(r)`, `v + W_v ln_r(r) + b_v` of SMART's attention, for a layer whose
    /// γ, β and biases are far from their initial ones.
    #[test]
    fn folded_edge_norms_give_the_layer_norms_output() {
        for k in [9, REASSOCIATE_SLOTS + 4] {
            folded_edges_give_the_layers_output(k);
        }
    }

    /// [`folded_edge_norms_give_the_layer_norms_output`] with `k` slots: the layer's
    /// `forward`, and its `forward_projected` with the projection folded once (from
    /// [`REASSOCIATE_SLOTS`] on re-associated), against the layer with its own `ln_r`; the
    /// first node has no edge at all.
    fn folded_edges_give_the_layers_output(k: usize) {
        let device = default_device().expect("backend");
        let (d, h, hd, n) = (64, 4, 16, 37);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut rand = |dims: &[usize], scale: f32| -> Vec<f32> {
            (0..dims.iter().product::<usize>())
                .map(|_| (rng.next_u32() as f32 / u32::MAX as f32 - 0.5) * 2.0 * scale)
                .collect()
        };
        let t1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [d]), &device);
        let mut layer = AttentionLayer::new(d, h, hd, 0.0, true, &device);
        layer.ln_r.gamma = Param::from_tensor(t1(rand(&[d], 2.0)));
        layer.ln_r.beta = Some(Param::from_tensor(t1(rand(&[d], 1.0))));
        if let Some(b) = layer.to_v_r.bias.as_mut() {
            *b = Param::from_tensor(t1(rand(&[d], 1.0)));
        }
        let t = |v: Vec<f32>, dims: [usize; 3]| {
            Tensor::<3>::from_data(TensorData::new(v, dims), &device)
        };
        let r = t(rand(&[n, k, d], 3.0), [n, k, d]) + 0.7;
        let ks = t(rand(&[n, k, h * hd], 1.0), [n, k, h * hd]);
        let vs = t(rand(&[n, k, h * hd], 1.0), [n, k, h * hd]);
        let x = Tensor::<2>::from_data(TensorData::new(rand(&[n, d], 1.0), [n, d]), &device);
        let mask_v: Vec<f32> = (0..n * k)
            .map(|i| f32::from(i >= k && i % 4 != 1))
            .collect();
        let mask = Tensor::<2>::from_data(TensorData::new(mask_v, [n, k]), &device);
        let folded = layer.forward(
            x.clone(),
            ks.clone(),
            vs.clone(),
            normalise_edges(r.clone()),
            mask.clone(),
        );
        let projection = EdgeProjection::new([&layer]);
        let projected = layer.forward_projected(
            x.clone(),
            ks.clone(),
            vs.clone(),
            &normalise_edges(r.clone()),
            (&projection, 0),
            mask.clone(),
        );
        // the layer as it was: its own ln_r, then the projections
        let ln = layer.ln_r.forward(r);
        let reference = layer.forward_with_edges(
            x,
            ks + layer.to_k_r.forward(ln.clone()),
            vs + layer.to_v_r.forward(ln),
            mask,
        );
        let scale: f32 = reference.clone().abs().max().into_scalar();
        for (name, got) in [("forward", folded), ("forward_projected", projected)] {
            let diff: f32 = (got - reference.clone()).abs().max().into_scalar();
            assert!(
                diff < 1e-4 * scale.max(1.0),
                "{name}, {k} slots: {diff} (outputs up to {scale})"
            );
        }
    }

    /// `cos_sin` gives cos and sin bit for bit, and under autodiff the gradient of a sum of
    /// them is the analytic one (−a sin + b cos), as with burn's own cos and sin.
    #[test]
    fn cos_and_sin_evaluated_once_keep_values_and_gradients() {
        let device = default_device().expect("backend").autodiff();
        let xs: Vec<f32> = (0..300).map(|i| i as f32 * 0.173 - 25.0).collect();
        let x =
            Tensor::<2>::from_data(TensorData::new(xs.clone(), [30, 10]), &device).require_grad();
        let (c, s) = cos_sin(x.clone());
        let bits =
            |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().iter::<f32>().collect() };
        assert_eq!(bits(c.clone().detach()), bits(x.clone().detach().cos()));
        assert_eq!(bits(s.clone().detach()), bits(x.clone().detach().sin()));
        let grads = (c * 0.7 + s * -1.3).sum().backward();
        let g = bits(x.grad(&grads).expect("gradient"));
        for (gi, xi) in g.iter().zip(&xs) {
            let want = -0.7 * xi.sin() - 1.3 * xi.cos();
            assert!((gi - want).abs() < 1e-5, "x {xi}: {gi} vs {want}");
        }
        // without autodiff: the plain functions
        let plain =
            Tensor::<2>::from_data(TensorData::new(xs, [30, 10]), &default_device().unwrap());
        let (c, _) = cos_sin(plain.clone());
        assert_eq!(bits(c), bits(plain.cos()));
    }

    fn zero_share_and_kept_values(y: Tensor<2>) -> (f64, Vec<f32>) {
        let v: Vec<f32> = y.into_data().convert::<f32>().iter::<f32>().collect();
        let zeros = v.iter().filter(|x| **x == 0.0).count();
        let mut kept: Vec<f32> = v.into_iter().filter(|x| *x != 0.0).collect();
        kept.dedup();
        (zeros as f64 / 20_000.0, kept)
    }

    /// The seeded masks of threaded shards drop what burn's `Dropout` drops: the same share
    /// of units, the survivors scaled by 1/(1 − p) so the mean is kept, the gradient passing
    /// through the mask alone; one seed gives one stream, whose successive masks differ.
    #[test]
    fn seeded_dropout_matches_burns_dropout() {
        let device = default_device().expect("backend").autodiff();
        let d = DropoutConfig::new(0.25).init();
        let ones = || Tensor::<2>::ones([200, 100], &device);
        let (burn_share, burn_kept) = zero_share_and_kept_values(d.forward(ones()));
        let (a, b) = with_dropout_seed(11, || (dropout(&d, ones()), dropout(&d, ones())));
        let again = with_dropout_seed(11, || dropout(&d, ones()));
        let (share, kept) = zero_share_and_kept_values(a.clone());
        for s in [burn_share, share] {
            assert!(
                (s - 0.25).abs() < 0.015,
                "dropped share {s} (burn {burn_share})"
            );
        }
        assert_eq!(kept, [1.0 / 0.75f32]);
        assert_eq!(kept, burn_kept);
        let bits =
            |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().iter::<f32>().collect() };
        assert_eq!(bits(a.clone()), bits(again), "one seed, one mask");
        assert_ne!(bits(a.clone()), bits(b), "successive masks differ");

        let x = ones().require_grad();
        let y = with_dropout_seed(11, || dropout(&d, x.clone()));
        let grads = y.clone().sum().backward();
        let g = x.grad(&grads).expect("gradient");
        assert_eq!(bits(g), bits(y.detach()), "d(sum y)/dx is the scaled mask");
        // outside training or with p = 0 it is the identity, as burn's
        let plain = ones().detach();
        assert_eq!(
            bits(dropout(&DropoutConfig::new(0.0).init(), ones())),
            bits(plain)
        );
    }
}
