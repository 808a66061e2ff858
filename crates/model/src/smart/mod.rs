//! The SMART decoder (docs/smart.md §4): map encoder, agent token/motion embedding, per block
//! temporal → map→agent → agent↔agent attention, next-token head.
//!
//! **Graph layout (why dense):** instead of SMART's radius edge lists with scatter-softmax, every
//! destination node gets a fixed number of source *slots* with a 0/1 mask: the temporal graph is
//! banded (the `time_span` previous token steps of the same agent), map→agent and agent↔agent
//! keep the nearest-K sources inside the radius (neighbour lists are built on the CPU in
//! [`crate::neighbour_slots`]). That turns every attention into plain batched element-wise products and a
//! softmax over the slot axis, which Burn's CPU backends run far faster than gathers + scatter
//! sums over ragged edge lists, costs the same FLOPs per real edge, and makes the temporal
//! key/value cache of rollouts a simple stack of the last `time_span` steps. Radii and caps are in
//! [`SmartConfig`]; nodes beyond the cap are the farthest ones, which SMART would keep.

pub mod layers;

use crate::config::{AGENT_TYPES, MAP_SHAPE_POINTS, SmartConfig};
use burn::module::Module;
use burn::nn::Embedding;
use burn::tensor::{Device, Int, Tensor};
use layers::{
    AttentionLayer, EdgeProjection, FourierEmbedding, FourierTable, MlpEmbedding, MlpLayer,
    SourceKv, embedding, normalise_edges,
};

/// Inputs per token feature (last-frame box contour, 4 corners × 2).
pub const TOKEN_FEATURES: usize = 8;
/// Initial spread of the per-token rows: about the contour MLP's output scale, so a token's
/// identity is distinguishable from the first step.
const TOKEN_ID_STD: f64 = 0.5;

/// Dense neighbour slots of `n` destination nodes: source indices (`n·k`, into the source node
/// tensor; anything where masked), `mask` `[n, k]` and relative features `rel` `[n, k, c]`.
#[derive(Debug, Clone)]
pub struct Slots {
    pub idx: Tensor<1, Int>,
    pub mask: Tensor<2>,
    pub rel: Tensor<3>,
}

impl Slots {
    pub fn k(&self) -> usize {
        self.mask.dims()[1]
    }
}

/// Map tokens of the batch, flattened over scenes.
#[derive(Debug, Clone)]
pub struct MapInput {
    /// `[M, 2·MAP_SHAPE_POINTS]` shape points in the token's own frame.
    pub shape: Tensor<2>,
    /// `[M]` token kind.
    pub kind: Tensor<1, Int>,
    /// Map↔map neighbours (features: distance, bearing, relative heading).
    pub nbr: Slots,
}

/// Agent nodes (one per agent and token step in training; one per agent in a rollout step).
#[derive(Debug, Clone)]
pub struct AgentInput {
    /// `[N]` index into the stacked token tables: `table · V + token`.
    pub token: Tensor<1, Int>,
    /// `[N]` agent type row (0 vehicle, 1 pedestrian, 2 cyclist).
    pub agent_type: Tensor<1, Int>,
    /// `[N, 3]` length, width, height.
    pub size: Tensor<2>,
    /// `[N, 2]` motion feature: |Δp| and its bearing relative to the heading.
    pub motion: Tensor<2>,
    /// Temporal slots (offset o = 1..=time_span; features add Δt). In a rollout step `idx` is
    /// unused: sources come from the key/value cache.
    pub temporal: Slots,
    /// Map→agent slots (indices into the map tokens).
    pub map: Slots,
    /// Agent↔agent slots (indices into these same nodes).
    pub agent: Slots,
}

/// One agent block: temporal, map→agent and agent↔agent attention.
#[derive(Module, Debug)]
pub struct AgentBlock {
    temporal: AttentionLayer,
    map: AttentionLayer,
    agent: AttentionLayer,
}

/// The SMART decoder.
#[derive(Module, Debug)]
pub struct Smart {
    map_token: MlpEmbedding,
    map_kind: Embedding,
    map_rel: FourierEmbedding,
    map_layers: Vec<AttentionLayer>,
    token_emb: Vec<MlpEmbedding>,
    /// Per-token learned rows `[tables·V, d]` (`SmartConfig::token_ids`).
    token_id: Option<Embedding>,
    type_emb: Embedding,
    shape_emb: MlpLayer,
    motion_emb: FourierEmbedding,
    fusion: MlpEmbedding,
    temporal_rel: FourierEmbedding,
    pl2a_rel: FourierEmbedding,
    a2a_rel: FourierEmbedding,
    blocks: Vec<AgentBlock>,
    head: MlpLayer,
}

/// Per-rollout state of [`Smart::step`]: map features, map keys/values per block and the
/// temporal keys/values of the last `time_span` token steps per block; with
/// [`StepCache::with_tables`], the tabulated edge and motion embeddings it steps with.
#[derive(Debug, Clone)]
pub struct StepCache {
    map_kv: Vec<SourceKv>,
    temporal: Vec<Vec<SourceKv>>,
    span: usize,
    tables: Option<StepTables>,
}

/// Largest phase step (radians) of a tabulated embedding's fastest Fourier feature from one
/// table point to the next ([`Smart::step_tables`]).
pub const TABLE_PHASE_STEP: f32 = 0.01;

/// The Fourier embeddings a rollout step computes for every node and edge, tabulated for
/// inference ([`FourierEmbedding::tabulate`]): relative poses of the temporal, map→agent and
/// agent↔agent slots, and the motion feature; and each edge set's projections
/// ([`Smart::edge_projections`]), folded once per model.
#[derive(Debug, Clone)]
pub struct StepTables {
    pub temporal: FourierTable,
    pub pl2a: FourierTable,
    pub a2a: FourierTable,
    pub motion: FourierTable,
    pub edges: [EdgeProjection; 3],
}

impl StepCache {
    /// Repeats every cached temporal row `times` times, block after block: the cache of `A`
    /// nodes becomes that of `times · A` nodes, node `r·A + a` a copy of node `a` (identical
    /// rollouts of one scene, stepped on from here).
    pub fn repeat_rows(&mut self, times: usize) {
        if times <= 1 {
            return;
        }
        for kv in self.temporal.iter_mut().flatten() {
            kv.k = kv.k.clone().repeat_dim(0, times);
            kv.v = kv.v.clone().repeat_dim(0, times);
        }
    }
}

impl StepCache {
    /// This cache stepping with tabulated embeddings ([`Smart::step_tables`], built once per
    /// model): a rollout step then reads each edge's embedding instead of computing it.
    pub fn with_tables(mut self, tables: StepTables) -> Self {
        self.tables = Some(tables);
        self
    }

    /// Token steps already run.
    pub fn steps(&self) -> usize {
        self.temporal.first().map_or(0, Vec::len)
    }
}

/// Forces burn's lazily initialised parameters, so they are drawn now, not at first use.
struct Materialize;

impl burn::module::ModuleVisitor for Materialize {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// Gives every parameter an id derived from its path in the model (FNV-1a of e.g.
/// `blocks.0.agent.q.weight`), instead of burn's per-process random ids. Saved files store the
/// ids, so with random ones the same seeded run gave different bytes (issue 28); the optimizer
/// state is keyed by them too. Unique while paths are.
#[derive(Default)]
struct PathIds {
    path: Vec<String>,
}

impl PathIds {
    fn id(&self, leaf: &str) -> burn::module::ParamId {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for part in self.path.iter().map(String::as_str).chain([leaf]) {
            for b in part.bytes().chain([b'.']) {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
        burn::module::ParamId::from(h)
    }
}

impl burn::module::ModuleMapper for PathIds {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(
        &mut self,
        param: burn::module::Param<Tensor<D>>,
    ) -> burn::module::Param<Tensor<D>> {
        let (_, value, mapper) = param.consume();
        burn::module::Param::from_mapped_value(self.id(""), value, mapper)
    }
}

impl Smart {
    /// A freshly initialised model (parameters drawn from the backend RNG as it stands).
    pub fn new(cfg: &SmartConfig, device: &Device) -> Self {
        let _rng = crate::backend::backend_rng_lock();
        Self::build(cfg, device).materialized()
    }

    /// A model initialised from `seed`: the same parameters for the same seed and backend,
    /// whatever else the process does with the backend RNG.
    pub fn seeded(cfg: &SmartConfig, device: &Device, seed: u64) -> Self {
        let _rng = crate::backend::backend_rng_lock();
        device.seed(seed);
        Self::build(cfg, device).materialized()
    }

    /// Parameters that closed-loop fine-tuning trains (CAT-K): the temporal, map→agent and
    /// agent↔agent attention of every agent block, and the head; with agent↔agent velocity
    /// features also their edge embedding (new inputs would otherwise stay silent).
    pub fn closed_loop_params(&self) -> Vec<burn::module::ParamId> {
        struct Ids(Vec<burn::module::ParamId>);
        impl burn::module::ModuleVisitor for Ids {
            fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
                self.0.push(param.id);
            }
        }
        let mut ids = Ids(Vec::new());
        self.blocks.visit(&mut ids);
        self.head.visit(&mut ids);
        if self.a2a_rel.inputs() > 3 {
            self.a2a_rel.visit(&mut ids);
        }
        ids.0
    }

    /// This model given the agent↔agent velocity features (`SmartConfig::a2a_velocity`),
    /// with the new inputs' embedding silent: its logits are unchanged until training moves
    /// it. A model that has them already is returned as it is.
    pub fn with_a2a_velocity(mut self, device: &Device, seed: u64) -> Self {
        let extra = crate::neighbour_slots::EDGE_CHANNELS.saturating_sub(self.a2a_rel.inputs());
        if extra == 0 {
            return self;
        }
        let _rng = crate::backend::backend_rng_lock();
        device.seed(seed);
        self.a2a_rel = self.a2a_rel.with_silent_inputs(extra, device);
        self.materialized()
    }

    fn materialized(self) -> Self {
        self.visit(&mut Materialize);
        self.map(&mut PathIds::default())
    }

    fn build(cfg: &SmartConfig, device: &Device) -> Self {
        let d = cfg.d_model;
        let f = cfg.fourier_bands;
        let att = |bip: bool| {
            AttentionLayer::new(d, cfg.num_heads, cfg.head_dim, cfg.dropout, bip, device)
        };
        Smart {
            map_token: MlpEmbedding::new(2 * MAP_SHAPE_POINTS, d, device),
            map_kind: embedding(cfg.map_kinds, d, device),
            map_rel: FourierEmbedding::new(3, d, f, device),
            map_layers: (0..cfg.map_layers).map(|_| att(false)).collect(),
            token_emb: (0..cfg.token_tables)
                .map(|_| MlpEmbedding::new(TOKEN_FEATURES, d, device))
                .collect(),
            token_id: cfg.token_ids.then(|| {
                layers::embedding_std(cfg.token_tables * cfg.vocab_size, d, TOKEN_ID_STD, device)
            }),
            type_emb: embedding(AGENT_TYPES, d, device),
            shape_emb: MlpLayer::new(3, d, d, device),
            motion_emb: FourierEmbedding::new(2, d, f, device),
            fusion: MlpEmbedding::new(2 * d, d, device),
            temporal_rel: FourierEmbedding::new(4, d, f, device),
            pl2a_rel: FourierEmbedding::new(3, d, f, device),
            a2a_rel: FourierEmbedding::new(cfg.a2a_channels(), d, f, device),
            blocks: (0..cfg.agent_layers)
                .map(|_| AgentBlock {
                    temporal: att(false),
                    map: att(true),
                    agent: att(false),
                })
                .collect(),
            head: MlpLayer::new(d, d, cfg.vocab_size, device),
        }
    }

    /// Map token features `[M, d]` after the map encoder (once per scenario).
    pub fn encode_map(&self, map: &MapInput) -> Tensor<2> {
        let cat = embed_rows(&self.map_kind, map.kind.clone());
        let mut x = self.map_token.forward(map.shape.clone()) + cat;
        let m = x.dims()[0];
        let k = map.nbr.k();
        let r = normalise_edges(self.map_rel.forward3(map.nbr.rel.clone()));
        for layer in &self.map_layers {
            let (ks, vs) = layer.project_src(x.clone()).gather(&map.nbr.idx, m, k);
            x = layer.forward(x, ks, vs, r.clone(), map.nbr.mask.clone());
        }
        x
    }

    /// Stacked token embedding tables `[tables·V, d]` from per-token features `[V, 8]`, plus
    /// the per-token rows when the model has them.
    pub fn token_table(&self, token_features: Tensor<2>) -> Tensor<2> {
        let table = Tensor::cat(
            self.token_emb
                .iter()
                .map(|e| e.forward(token_features.clone()))
                .collect(),
            0,
        );
        match &self.token_id {
            Some(ids) => table + ids.weight.val(),
            None => table,
        }
    }

    fn embed_agents(
        &self,
        table: &Tensor<2>,
        a: &AgentInput,
        motion_table: Option<&FourierTable>,
    ) -> Tensor<2> {
        let tok = table.clone().select(0, a.token.clone());
        let cat = embed_rows(&self.type_emb, a.agent_type.clone())
            + self.shape_emb.forward(a.size.clone());
        let motion = match motion_table {
            Some(t) => t.forward(a.motion.clone(), Some(cat)),
            None => self.motion_emb.forward(a.motion.clone(), Some(cat)),
        };
        self.fusion.forward(Tensor::cat(vec![tok, motion], 1))
    }

    /// Teacher-forced logits `[N, V]` for every agent node.
    pub fn forward(
        &self,
        map_feat: Tensor<2>,
        token_table: &Tensor<2>,
        a: &AgentInput,
    ) -> Tensor<2> {
        let mut x = self.embed_agents(token_table, a, None);
        let n = x.dims()[0];
        let (kt, km, ka) = (a.temporal.k(), a.map.k(), a.agent.k());
        let rt = normalise_edges(self.temporal_rel.forward3(a.temporal.rel.clone()));
        let rm = normalise_edges(self.pl2a_rel.forward3(a.map.rel.clone()));
        let ra = normalise_edges(self.a2a_rel.forward3(a.agent.rel.clone()));
        for b in &self.blocks {
            let (ks, vs) = b
                .temporal
                .project_src(x.clone())
                .gather(&a.temporal.idx, n, kt);
            x = b
                .temporal
                .forward(x, ks, vs, rt.clone(), a.temporal.mask.clone());
            let (ks, vs) = b
                .map
                .project_src(map_feat.clone())
                .gather(&a.map.idx, n, km);
            x = b.map.forward(x, ks, vs, rm.clone(), a.map.mask.clone());
            let (ks, vs) = b.agent.project_src(x.clone()).gather(&a.agent.idx, n, ka);
            x = b.agent.forward(x, ks, vs, ra.clone(), a.agent.mask.clone());
        }
        self.head.forward(x)
    }

    /// Starts a rollout: caches the map keys/values of every block.
    pub fn begin_steps(&self, map_feat: Tensor<2>, span: usize) -> StepCache {
        StepCache {
            map_kv: self
                .blocks
                .iter()
                .map(|b| b.map.project_src(map_feat.clone()))
                .collect(),
            temporal: vec![Vec::new(); self.blocks.len()],
            span,
            tables: None,
        }
    }

    /// The step's Fourier embeddings tabulated over the ranges their inputs take, each input
    /// at points no further apart than [`TABLE_PHASE_STEP`] of its fastest feature. Distances run to the slot radii (the temporal one to 128 m:
    /// four tokens at the vocabulary's 38 m/s are 76 m); angles over ±π; Δt over −2^⌈log₂
    /// span⌉..0; the motion feature's step to 64 m; relative velocities over ±128 m/s.
    /// Inputs beyond these are clamped. For inference only: the tables carry no gradient.
    pub fn step_tables(&self, cfg: &SmartConfig) -> StepTables {
        use std::f32::consts::PI;
        let turn = (-PI, PI);
        let dt = -(cfg.time_span.max(1).next_power_of_two() as f32);
        let mut a2a = vec![(0.0, cfg.a2a_radius), turn, turn];
        if cfg.a2a_channels() > 3 {
            a2a.extend([(-128.0, 128.0), (-128.0, 128.0)]);
        }
        let tab =
            |e: &FourierEmbedding, ranges: &[(f32, f32)]| e.tabulate(ranges, TABLE_PHASE_STEP);
        StepTables {
            temporal: tab(&self.temporal_rel, &[(0.0, 128.0), turn, turn, (dt, 0.0)]),
            pl2a: tab(&self.pl2a_rel, &[(0.0, cfg.pl2a_radius), turn, turn]),
            a2a: tab(&self.a2a_rel, &a2a),
            motion: tab(&self.motion_emb, &[(0.0, 64.0), turn]),
            edges: self.edge_projections(),
        }
    }

    /// The temporal, map→agent and agent↔agent edge projections of every block, folded
    /// ([`EdgeProjection`]).
    pub fn edge_projections(&self) -> [EdgeProjection; 3] {
        [
            EdgeProjection::new(self.blocks.iter().map(|b| &b.temporal)),
            EdgeProjection::new(self.blocks.iter().map(|b| &b.map)),
            EdgeProjection::new(self.blocks.iter().map(|b| &b.agent)),
        ]
    }

    /// Runs only the newest token step (one node per agent, `a.temporal.idx` ignored: slot o
    /// reads the cached keys/values of step `t − o`) and returns its logits `[N, V]`.
    pub fn step(
        &self,
        cache: &mut StepCache,
        token_table: &Tensor<2>,
        a: &AgentInput,
    ) -> Tensor<2> {
        let tables = cache.tables.as_ref();
        let mut x = self.embed_agents(token_table, a, tables.map(|t| &t.motion));
        let n = x.dims()[0];
        let (km, ka) = (a.map.k(), a.agent.k());
        let kt = a.temporal.k();
        let (rt, rm, ra) = match tables {
            Some(t) => (
                t.temporal.forward3(a.temporal.rel.clone()),
                t.pl2a.forward3(a.map.rel.clone()),
                t.a2a.forward3(a.agent.rel.clone()),
            ),
            None => (
                self.temporal_rel.forward3(a.temporal.rel.clone()),
                self.pl2a_rel.forward3(a.map.rel.clone()),
                self.a2a_rel.forward3(a.agent.rel.clone()),
            ),
        };
        let fresh;
        let proj = match tables {
            Some(t) => &t.edges,
            None => {
                fresh = self.edge_projections();
                &fresh
            }
        };
        let (rt, rm, ra) = (
            normalise_edges(rt),
            normalise_edges(rm),
            normalise_edges(ra),
        );
        let device = x.device();
        for (l, b) in self.blocks.iter().enumerate() {
            let kv_new = b.temporal.project_src(x.clone());
            let hist = &mut cache.temporal[l];
            let w = kv_new.k.dims()[1];
            let (mut ks, mut vs) = (Vec::with_capacity(kt), Vec::with_capacity(kt));
            for o in 1..=kt {
                match hist.len().checked_sub(o).map(|i| &hist[i]) {
                    Some(kv) => {
                        ks.push(kv.k.clone());
                        vs.push(kv.v.clone());
                    }
                    None => {
                        ks.push(Tensor::zeros([n, w], &device));
                        vs.push(Tensor::zeros([n, w], &device));
                    }
                }
            }
            hist.push(kv_new);
            if hist.len() > cache.span {
                hist.remove(0);
            }
            x = b.temporal.forward_projected(
                x,
                Tensor::stack(ks, 1),
                Tensor::stack(vs, 1),
                &rt,
                (&proj[0], l),
                a.temporal.mask.clone(),
            );
            let (ks, vs) = cache.map_kv[l].gather(&a.map.idx, n, km);
            x = b
                .map
                .forward_projected(x, ks, vs, &rm, (&proj[1], l), a.map.mask.clone());
            let (ks, vs) = b.agent.project_src(x.clone()).gather(&a.agent.idx, n, ka);
            x = b
                .agent
                .forward_projected(x, ks, vs, &ra, (&proj[2], l), a.agent.mask.clone());
        }
        self.head.forward(x)
    }
}

fn embed_rows(e: &Embedding, idx: Tensor<1, Int>) -> Tensor<2> {
    e.weight.val().select(0, idx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::batch::{build_batch, token_features};
    use burn::tensor::Tolerance;
    use rand_chacha::ChaCha8Rng;

    fn count(cfg: &SmartConfig) -> usize {
        Smart::new(cfg, &default_device().expect("backend")).num_params()
    }

    #[test]
    fn parameter_ids_come_from_paths_unique_and_the_same_in_every_model() {
        struct Ids(Vec<burn::module::ParamId>);
        impl burn::module::ModuleVisitor for Ids {
            fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
                self.0.push(p.id);
            }
        }
        let ids = |m: &Smart| {
            let mut v = Ids(Vec::new());
            m.visit(&mut v);
            v.0
        };
        let dev = default_device().expect("backend");
        let cfg = SmartConfig::nano();
        let (a, b) = (
            ids(&Smart::new(&cfg, &dev)),
            ids(&Smart::seeded(&cfg, &dev, 3)),
        );
        assert_eq!(a, b, "two models of one config get the same ids");
        let unique: std::collections::HashSet<_> = a.iter().collect();
        assert_eq!(unique.len(), a.len(), "every parameter its own id");
        assert!(a.len() > 100, "{} parameters", a.len());
    }

    #[test]
    fn smart_tiny_matches_the_analytic_7001024() {
        // docs/smart.md §4.8: SMART-tiny (d 128, V 2048, 3 token tables, 19 map category rows).
        assert_eq!(count(&SmartConfig::smart_tiny_7m()), 7_001_024);
    }

    #[test]
    fn paper_config_has_about_8m_parameters() {
        let n = count(&SmartConfig::paper());
        println!("paper config: {n} parameters");
        assert!((7_500_000..=8_500_000).contains(&n), "{n}");
        // 6,802,880 (V 512, docs/smart.md §4.8) + one agent block 843,904 + one map layer 281,216,
        // with 9 map-kind rows instead of 19 (−1,280).
        assert_eq!(n, 7_926_720);
    }

    #[test]
    fn nano_is_about_1m_and_tiny_is_between() {
        let nano = count(&SmartConfig::nano());
        let tiny = count(&SmartConfig::tiny());
        println!("nano {nano}, tiny {tiny}");
        assert!((900_000..=1_200_000).contains(&nano), "{nano}");
        assert!(tiny < count(&SmartConfig::paper()));
        // per-token rows (on in nano): one d-wide row per token and table
        let plain = SmartConfig {
            token_ids: false,
            ..SmartConfig::nano()
        };
        assert_eq!(nano - count(&plain), 3 * 512 * 64);
    }

    /// Two tokens of one contour share their embedding unless the model has per-token rows.
    #[test]
    fn per_token_rows_tell_apart_tokens_of_one_contour() {
        let device = default_device().expect("backend");
        let mut cfg = SmartConfig::tiny();
        cfg.vocab_size = 4;
        let same = Tensor::<2>::ones([4, TOKEN_FEATURES], &device);
        let rows = |ids: bool| {
            let c = SmartConfig {
                token_ids: ids,
                ..cfg.clone()
            };
            let t = Smart::seeded(&c, &device, 3).token_table(same.clone());
            let gap = (t.clone().narrow(0, 0, 1) - t.narrow(0, 1, 1)).abs().max();
            gap.into_scalar::<f32>()
        };
        assert_eq!(rows(false), 0.0);
        assert!(rows(true) > 0.1, "{}", rows(true));
    }

    /// A masked slot adds nothing: the batch's map→agent and agent↔agent slots (trimmed to
    /// the slots some node uses) padded with masked slots give the same logits.
    #[test]
    fn masked_slots_add_nothing_so_trimmed_slots_give_the_same_logits() {
        let device = default_device().expect("backend");
        let (vocab, samples) = crate::testdata::tokenized(1, 64);
        let mut cfg = SmartConfig::tiny();
        cfg.vocab_size = vocab.len();
        let model = Smart::new(&cfg, &device);
        let table = model.token_table(token_features(&vocab, &device));
        let b = build_batch::<ChaCha8Rng>(&[&samples[0]], &cfg, None, &device);
        let pad = |sl: &Slots, extra: usize| {
            let [n, k, c] = sl.rel.dims();
            Slots {
                idx: Tensor::cat(
                    vec![
                        sl.idx.clone().reshape([n, k]),
                        Tensor::<2, Int>::zeros([n, extra], &device),
                    ],
                    1,
                )
                .reshape([n * (k + extra)]),
                mask: Tensor::cat(vec![sl.mask.clone(), Tensor::zeros([n, extra], &device)], 1),
                rel: Tensor::cat(
                    vec![sl.rel.clone(), Tensor::ones([n, extra, c], &device) * 7.0],
                    1,
                ),
            }
        };
        let mut padded = b.agents.clone();
        padded.map = pad(&b.agents.map, 3);
        padded.agent = pad(&b.agents.agent, 5);
        let map = model.encode_map(&b.map);
        let want = model.forward(map.clone(), &table, &b.agents);
        let got = model.forward(map, &table, &padded);
        got.into_data()
            .assert_approx_eq::<f32>(&want.into_data(), Tolerance::absolute(1e-5));
    }

    #[test]
    fn cached_steps_reproduce_the_full_forward() {
        let device = default_device().expect("backend");
        let (vocab, samples) = crate::testdata::tokenized(1, 64);
        let mut cfg = SmartConfig::tiny();
        cfg.vocab_size = vocab.len();
        cfg.token_ids = true;
        let model = Smart::new(&cfg, &device);
        let table = model.token_table(token_features(&vocab, &device));
        let b = build_batch::<ChaCha8Rng>(&[&samples[0]], &cfg, None, &device);
        let full = model.forward(model.encode_map(&b.map), &table, &b.agents);
        let s = &samples[0];
        let agents = s.agents.len();
        let steps = s.num_tokens() - 1;
        let mut cache = model.begin_steps(model.encode_map(&b.map), cfg.time_span);
        // Re-slice the batch per step: node (a, t) is row a·steps + t.
        for t in 0..steps {
            let rows: Vec<i64> = (0..agents).map(|a| (a * steps + t) as i64).collect();
            let sel = Tensor::<1, Int>::from_data(
                burn::tensor::TensorData::new(rows.clone(), [agents]),
                &device,
            );
            let slot_rows = |sl: &Slots, remap: Option<usize>| {
                let k = sl.k();
                let mut idx = Vec::new();
                let all: Vec<i64> = sl
                    .idx
                    .clone()
                    .into_data()
                    .convert::<i64>()
                    .try_to_vec()
                    .expect("ints");
                for &r in &rows {
                    for j in 0..k {
                        let v = all[r as usize * k + j];
                        idx.push(match remap {
                            // agent↔agent sources are node a'·steps + t → a'
                            Some(st) => v / st as i64,
                            None => v,
                        });
                    }
                }
                Slots {
                    idx: Tensor::from_data(
                        burn::tensor::TensorData::new(idx, [agents * k]),
                        &device,
                    ),
                    mask: sl.mask.clone().select(0, sel.clone()),
                    rel: sl.rel.clone().select(0, sel.clone()),
                }
            };
            let a = &b.agents;
            let input = AgentInput {
                token: a.token.clone().select(0, sel.clone()),
                agent_type: a.agent_type.clone().select(0, sel.clone()),
                size: a.size.clone().select(0, sel.clone()),
                motion: a.motion.clone().select(0, sel.clone()),
                temporal: slot_rows(&a.temporal, None),
                map: slot_rows(&a.map, None),
                agent: slot_rows(&a.agent, Some(steps)),
            };
            let got = model.step(&mut cache, &table, &input);
            let want = full.clone().select(0, sel);
            got.into_data()
                .assert_approx_eq::<f32>(&want.into_data(), Tolerance::absolute(1e-4));
        }
    }
}
