//! Tokenized scenarios → model tensors. A [`SceneSample`] is one scenario on the CPU (map
//! tokens, per-agent token sequences and boundary poses, origin-shifted); [`build_batch`] flattens
//! several into one teacher-forced forward with targets and loss mask.

use crate::config::{AGENT_TYPES, MAP_SHAPE_POINTS, SmartConfig};
use crate::neighbour_slots::{EdgeFeatures, PoseGrid, SlotBuilder, relative};
use crate::smart::{AgentInput, MapInput, TOKEN_FEATURES};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;
use stopgo_core::geometry::PlanePose;
use stopgo_core::tokenizer::{
    AgentTokens, MapTokenConfig, MapTokens, MotionVocab, STEPS_PER_TOKEN, tokenize_agents,
    tokenize_map,
};
use stopgo_core::{ObjectType, Scenario};

/// Map tokens of one scene.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapSample {
    pub pose: Vec<PlanePose>,
    pub kind: Vec<usize>,
    /// `MAP_SHAPE_POINTS` points (x, y) per token, in the token's frame.
    pub shape: Vec<[f32; 2 * MAP_SHAPE_POINTS]>,
}

impl MapSample {
    /// The tokens whose encoding can reach an agent node at `poses`: those in the nodes'
    /// map→agent slots and, for each of the `map_layers` map layers, the map→map neighbours
    /// of the tokens kept so far, in their original order. The logits of the nodes are the
    /// same as with the whole map (every kept token that feeds them keeps its complete
    /// neighbour list), at the cost of the part of the road the agents use.
    pub fn reached(&self, poses: impl Iterator<Item = PlanePose>, cfg: &SmartConfig) -> MapSample {
        let grid = PoseGrid::new(&self.pose, MAP_GRID_CELL_M);
        let mut keep = vec![false; self.pose.len()];
        let nearest = |p: PlanePose, k: usize, radius: f32| {
            let mut near: Vec<(f32, usize)> = grid
                .near(p, radius)
                .into_iter()
                .filter_map(|j| {
                    let r = relative(p, self.pose[j]);
                    (r[0] < radius).then_some((r[0], j))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(k);
            near.into_iter().map(|(_, j)| j)
        };
        let mut frontier = Vec::new();
        for p in poses {
            for j in nearest(p, cfg.pl2a_neighbours, cfg.pl2a_radius) {
                if !keep[j] {
                    keep[j] = true;
                    frontier.push(j);
                }
            }
        }
        for _ in 0..cfg.map_layers {
            let mut next = Vec::new();
            for &i in &frontier {
                // a token's own row excludes itself, so ask for one more and drop it
                for j in nearest(self.pose[i], cfg.pl2pl_neighbours + 1, cfg.pl2pl_radius) {
                    if j != i && !keep[j] {
                        keep[j] = true;
                        next.push(j);
                    }
                }
            }
            frontier = next;
        }
        let kept: Vec<usize> = (0..self.pose.len()).filter(|&i| keep[i]).collect();
        MapSample {
            pose: kept.iter().map(|&i| self.pose[i]).collect(),
            kind: kept.iter().map(|&i| self.kind[i]).collect(),
            shape: kept.iter().map(|&i| self.shape[i]).collect(),
        }
    }
}

/// Cell size of the map tokens' spatial grid (metres).
pub const MAP_GRID_CELL_M: f32 = 10.0;

/// One agent's token sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSample {
    /// Row of the type embedding / token table (0 vehicle, 1 pedestrian, 2 cyclist).
    pub type_row: usize,
    pub size: [f32; 3],
    /// `[k]` token moving boundary k → k+1.
    pub tokens: Vec<u32>,
    pub token_valid: Vec<bool>,
    /// `[k]`, k ≤ K: pose at boundary k.
    pub poses: Vec<PlanePose>,
    pub pose_valid: Vec<bool>,
    /// `[k]` training target of token step k when it is not `tokens[k]` (closed-loop samples,
    /// [`crate::closed_loop`]); `None` in an entry masks that target.
    pub targets: Option<Vec<Option<u32>>>,
    /// `[t]` of a closed-loop sample: speed of node t's target − speed of its input token, m/s
    /// (the target's end pose placed from the rollout's pose); empty for logged samples.
    pub target_speed_delta: Vec<Option<f32>>,
    /// `[k]` of a closed-loop sample with a braked leader ([`crate::brake_teacher`]): token
    /// step k's target is the teacher's. Its loss weighs
    /// [`crate::brake_teacher::BrakeTeacher::weight`], and with
    /// [`crate::brake_teacher::BrakeTeacher::teacher_only`] the safety term does not judge it.
    /// Empty otherwise.
    pub taught: Vec<bool>,
}

impl AgentSample {
    /// |speed of token t+1 − speed of token t| in m/s, from the logged motions, or for a
    /// closed-loop sample from its input and its target ([`Self::target_speed_delta`]): what
    /// repeating the last motion gets wrong at node t.
    pub fn speed_change(&self, t: usize) -> Option<f32> {
        self.speed_delta(t).map(f32::abs)
    }

    /// Speed of token t+1 − speed of token t in m/s (negative: braking); a closed-loop sample
    /// reads its stored target deltas.
    fn speed_delta(&self, t: usize) -> Option<f32> {
        if self.targets.is_some() {
            return self.target_speed_delta.get(t).copied().flatten();
        }
        self.logged_speed_delta(t)
    }

    /// Speed of token t+1 − speed of token t in m/s from the poses (logged motions).
    pub fn logged_speed_delta(&self, t: usize) -> Option<f32> {
        let valid = |k: usize| self.pose_valid.get(k).copied().unwrap_or(false);
        if !(valid(t) && valid(t + 1) && valid(t + 2)) {
            return None;
        }
        let step = |p: PlanePose, q: PlanePose| (q.x - p.x).hypot(q.y - p.y);
        let v_in = step(self.poses[t], self.poses[t + 1]);
        let v_out = step(self.poses[t + 1], self.poses[t + 2]);
        Some((v_out - v_in) / (STEPS_PER_TOKEN as f32 * 0.1))
    }

    /// Hardest logged deceleration between consecutive token steps after the history, m/s²
    /// (0 when it never slows).
    pub fn peak_decel(&self) -> f32 {
        let token_s = STEPS_PER_TOKEN as f32 * 0.1;
        (FIRST_TARGET.saturating_sub(1)..self.tokens.len().saturating_sub(1))
            .filter_map(|t| self.speed_delta(t))
            .fold(0.0f32, |m, d| m.max(-d / token_s))
    }
}

/// Whether some agent of `scene` brakes at `min_decel` m/s² or harder in its logged future
/// (what `--braking-scenes` repeats).
pub fn is_braking_scene(scene: &SceneSample, min_decel: f32) -> bool {
    scene.agents.iter().any(|a| a.peak_decel() >= min_decel)
}

/// The scene indices of one training epoch: every braking scene ([`is_braking_scene`]) of
/// `scenes` `repeat` times in a row, every other scene once; and how many scenes brake.
/// Repeating by index keeps one copy of each scene in memory.
pub fn braking_epoch(scenes: &[SceneSample], repeat: usize, min_decel: f32) -> (Vec<usize>, usize) {
    let mut order = Vec::with_capacity(scenes.len());
    let mut braking = 0;
    for (i, s) in scenes.iter().enumerate() {
        let n = if is_braking_scene(s, min_decel) {
            braking += 1;
            repeat.max(1)
        } else {
            1
        };
        order.extend(std::iter::repeat_n(i, n));
    }
    (order, braking)
}

/// Share of the trained logged targets of `scenes` whose speed change reaches `min_change`
/// m/s (the keyframes of [`Batch::keyframe_mask`]).
pub fn keyframe_share(scenes: &[SceneSample], min_change: f32) -> f64 {
    let (mut hits, mut all) = (0usize, 0usize);
    for a in scenes.iter().flat_map(|s| &s.agents) {
        for t in FIRST_TARGET.saturating_sub(1)..a.tokens.len().saturating_sub(1) {
            if let Some(c) = a.speed_change(t) {
                all += 1;
                hits += usize::from(c >= min_change);
            }
        }
    }
    hits as f64 / all.max(1) as f64
}

/// One tokenized scenario, positions relative to `origin`.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSample {
    pub origin: [f64; 2],
    pub map: MapSample,
    pub agents: Vec<AgentSample>,
}

/// Token steps whose target is trained: targets are tokens `FIRST_TARGET..K` (the 8 s future;
/// the two history tokens are inputs only, as in CAT-K).
pub const FIRST_TARGET: usize = 2;

/// Row of the type embedding for an object type (unset / other count as vehicles).
pub fn type_row(t: ObjectType) -> usize {
    match t {
        ObjectType::Pedestrian => 1,
        ObjectType::Cyclist => 2,
        _ => 0,
    }
}

/// Resamples a polyline to `MAP_SHAPE_POINTS` points evenly spaced by arc length.
pub fn resample_shape(points: &[[f32; 2]]) -> [f32; 2 * MAP_SHAPE_POINTS] {
    let mut out = [0.0; 2 * MAP_SHAPE_POINTS];
    if points.is_empty() {
        return out;
    }
    let mut cum = vec![0.0f32];
    for w in points.windows(2) {
        let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        cum.push(cum.last().copied().unwrap_or(0.0) + d);
    }
    let total = cum.last().copied().unwrap_or(0.0);
    let mut seg = 0;
    for i in 0..MAP_SHAPE_POINTS {
        let s = total * i as f32 / (MAP_SHAPE_POINTS - 1) as f32;
        while seg + 2 < points.len() && cum[seg + 1] < s {
            seg += 1;
        }
        let p = if points.len() == 1 || total <= 0.0 {
            points[0]
        } else {
            let (a, b) = (points[seg], points[seg + 1]);
            let len = cum[seg + 1] - cum[seg];
            let u = if len > 0.0 {
                ((s - cum[seg]) / len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]
        };
        out[2 * i] = p[0];
        out[2 * i + 1] = p[1];
    }
    out
}

impl SceneSample {
    /// From the tokenizer's output. The origin is the mean current (boundary 2) position of the
    /// agents, so coordinates stay small in f32.
    pub fn from_tokens(agents: &AgentTokens, map: &MapTokens) -> Self {
        let cur = FIRST_TARGET;
        let (mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0usize);
        for (p, v) in agents.poses.iter().zip(&agents.pose_valid) {
            if let (Some(p), Some(true)) = (p.get(cur), v.get(cur)) {
                sx += f64::from(p.x);
                sy += f64::from(p.y);
                n += 1;
            }
        }
        let origin = if n > 0 {
            [sx / n as f64, sy / n as f64]
        } else {
            map.position
                .first()
                .map_or([0.0, 0.0], |p| [f64::from(p[0]), f64::from(p[1])])
        };
        let (ox, oy) = (origin[0] as f32, origin[1] as f32);
        let shift = |x: f32, y: f32, h: f32| PlanePose {
            x: x - ox,
            y: y - oy,
            heading: h,
        };
        let map = MapSample {
            pose: map
                .position
                .iter()
                .zip(&map.heading)
                .map(|(p, h)| shift(p[0], p[1], *h))
                .collect(),
            kind: map.kind.iter().map(|k| usize::from(*k)).collect(),
            shape: map.shape.iter().map(|s| resample_shape(s)).collect(),
        };
        let agents = (0..agents.len())
            .map(|a| AgentSample {
                type_row: type_row(agents.object_type[a]),
                size: agents.size[a],
                tokens: agents.tokens[a].clone(),
                token_valid: agents.valid[a].clone(),
                poses: agents.poses[a]
                    .iter()
                    .map(|p| shift(p.x, p.y, p.heading))
                    .collect(),
                pose_valid: agents.pose_valid[a].clone(),
                targets: None,
                target_speed_delta: Vec::new(),
                taught: Vec::new(),
            })
            .collect();
        SceneSample {
            origin,
            map,
            agents,
        }
    }

    /// Tokenizes the agents valid at the current step (what a rollout simulates) and the map.
    pub fn from_scenario(
        scenario: &Scenario,
        vocab: &MotionVocab,
        map_cfg: &MapTokenConfig,
    ) -> Self {
        let agents = scenario.sim_agent_indices();
        Self::from_tokens(
            &tokenize_agents(scenario, vocab, &agents),
            &tokenize_map(scenario, map_cfg),
        )
    }

    /// Number of token steps K.
    pub fn num_tokens(&self) -> usize {
        self.agents.first().map_or(0, |a| a.tokens.len())
    }
}

/// Per-token features `[V, 8]`: the last-frame box contour of every token (docs/smart.md §4.3).
pub fn token_features(vocab: &MotionVocab, device: &Device) -> Tensor<2> {
    let mut f = Vec::with_capacity(vocab.len() * TOKEN_FEATURES);
    for c in vocab.end_contours() {
        for p in c {
            f.extend_from_slice(p);
        }
    }
    Tensor::from_data(TensorData::new(f, [vocab.len(), TOKEN_FEATURES]), device)
}

/// One agent node on the CPU.
#[derive(Debug, Clone, Copy)]
pub struct NodeCpu {
    pub scene: usize,
    pub pose: PlanePose,
    pub valid: bool,
    /// Row of the stacked token table (`table · V + token`).
    pub token_row: i64,
    pub type_row: i64,
    pub size: [f32; 3],
    pub motion: [f32; 2],
}

/// Motion feature between consecutive boundary poses: |Δp| and bearing relative to `to`.
pub fn motion_feature(from: PlanePose, to: PlanePose) -> [f32; 2] {
    let r = relative(
        PlanePose {
            heading: to.heading,
            ..from
        },
        to,
    );
    if r[0] < 1e-6 {
        [0.0, 0.0]
    } else {
        [r[0], r[1]]
    }
}

/// Velocity (m/s) over a node's last token step, in the world frame, from its motion feature
/// (|Δp| over the step and its bearing from the node's heading).
pub fn node_velocity(nd: &NodeCpu) -> [f32; 2] {
    let speed = nd.motion[0] / TOKEN_SECONDS;
    let dir = nd.pose.heading + nd.motion[1];
    [speed * dir.cos(), speed * dir.sin()]
}

/// Velocity of source `s` relative to destination `d`, in `d`'s frame (x along `d`'s
/// heading): a leader that brakes in front of `d` gives a negative x.
pub fn relative_velocity(d: &NodeCpu, s: &NodeCpu) -> [f32; 2] {
    let (vd, vs) = (node_velocity(d), node_velocity(s));
    let (dx, dy) = (vs[0] - vd[0], vs[1] - vd[1]);
    let (c, si) = (d.pose.heading.cos(), d.pose.heading.sin());
    [c * dx + si * dy, c * dy - si * dx]
}

/// Seconds per motion token.
const TOKEN_SECONDS: f32 = (STEPS_PER_TOKEN as f64 * stopgo_core::scenario::STEP_SECONDS) as f32;

/// Map tokens of several scenes on the device, with their scene ranges.
pub struct MapCpu<'a> {
    pub scenes: Vec<&'a MapSample>,
    pub offsets: Vec<usize>,
    /// Spatial grid of each scene's tokens (radius queries without scanning the scene).
    pub grids: Vec<PoseGrid>,
}

impl<'a> MapCpu<'a> {
    pub fn new(scenes: Vec<&'a MapSample>) -> Self {
        let mut offsets = vec![0];
        for s in &scenes {
            offsets.push(offsets.last().copied().unwrap_or(0) + s.pose.len());
        }
        let grids = scenes
            .iter()
            .map(|s| PoseGrid::new(&s.pose, MAP_GRID_CELL_M))
            .collect();
        MapCpu {
            scenes,
            offsets,
            grids,
        }
    }

    /// Total tokens; an empty map gets one dummy far-away token so shapes stay non-empty.
    pub fn tensors(&self, cfg: &SmartConfig, device: &Device) -> MapInput {
        let mut shape = Vec::new();
        let mut kind = Vec::new();
        let mut nbr = SlotBuilder::new(cfg.pl2pl_neighbours, 3);
        for (si, s) in self.scenes.iter().enumerate() {
            let off = self.offsets[si];
            for i in 0..s.pose.len() {
                shape.extend_from_slice(&s.shape[i]);
                kind.push(s.kind[i].min(cfg.map_kinds - 1) as i64);
                let dst = s.pose[i];
                nbr.push_nearest(
                    dst,
                    self.grids[si]
                        .near(dst, cfg.pl2pl_radius)
                        .into_iter()
                        .filter(|&j| j != i)
                        .map(|j| (off + j, s.pose[j])),
                    cfg.pl2pl_radius,
                );
            }
        }
        if kind.is_empty() {
            shape.extend(std::iter::repeat_n(0.0, 2 * MAP_SHAPE_POINTS));
            kind.push(0);
            nbr.push_row(&[]);
        }
        let m = kind.len();
        MapInput {
            shape: Tensor::from_data(TensorData::new(shape, [m, 2 * MAP_SHAPE_POINTS]), device),
            kind: Tensor::<1, Int>::from_data(TensorData::new(kind, [m]), device),
            nbr: nbr.to_tensors(device),
        }
    }
}

/// Map→agent and agent↔agent slots plus the node tensors; `groups` lists node indices that
/// share a scene and token step (agent↔agent candidates).
pub fn agent_input(
    nodes: &[NodeCpu],
    temporal: &SlotBuilder,
    groups: &[Vec<usize>],
    map: &MapCpu,
    cfg: &SmartConfig,
    device: &Device,
) -> AgentInput {
    let n = nodes.len();
    let mut pl2a = SlotBuilder::new(cfg.pl2a_neighbours, 3);
    for nd in nodes {
        if !nd.valid {
            pl2a.push_row(&[]);
            continue;
        }
        let s = map.scenes[nd.scene];
        let off = map.offsets[nd.scene];
        pl2a.push_nearest(
            nd.pose,
            map.grids[nd.scene]
                .near(nd.pose, cfg.pl2a_radius)
                .into_iter()
                .map(|j| (off + j, s.pose[j])),
            cfg.pl2a_radius,
        );
    }
    let mut a2a_rows: Vec<Option<EdgeRow>> = vec![None; n];
    for g in groups {
        for &i in g {
            if !nodes[i].valid {
                continue;
            }
            let mut near: Vec<(f32, usize, EdgeFeatures)> = g
                .iter()
                .filter(|&&j| j != i && nodes[j].valid)
                .filter_map(|&j| {
                    let r = relative(nodes[i].pose, nodes[j].pose);
                    (r[0] < cfg.a2a_radius).then(|| {
                        let v = if cfg.a2a_velocity {
                            relative_velocity(&nodes[i], &nodes[j])
                        } else {
                            [0.0, 0.0]
                        };
                        (r[0], j, [r[0], r[1], r[2], v[0], v[1]])
                    })
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(cfg.a2a_neighbours);
            a2a_rows[i] = Some(near.into_iter().map(|(_, j, f)| (j, f)).collect());
        }
    }
    let mut a2a = SlotBuilder::new(cfg.a2a_neighbours, cfg.a2a_channels());
    for r in &a2a_rows {
        a2a.push_row(r.as_deref().unwrap_or(&[]));
    }
    let ints = |f: &dyn Fn(&NodeCpu) -> i64| -> Tensor<1, Int> {
        Tensor::from_data(
            TensorData::new(nodes.iter().map(f).collect::<Vec<_>>(), [n]),
            device,
        )
    };
    AgentInput {
        token: ints(&|nd| nd.token_row),
        agent_type: ints(&|nd| nd.type_row),
        size: Tensor::from_data(
            TensorData::new(
                nodes.iter().flat_map(|nd| nd.size).collect::<Vec<_>>(),
                [n, 3],
            ),
            device,
        ),
        motion: Tensor::from_data(
            TensorData::new(
                nodes.iter().flat_map(|nd| nd.motion).collect::<Vec<_>>(),
                [n, 2],
            ),
            device,
        ),
        temporal: temporal.to_tensors(device),
        map: pl2a.to_tensors_trimmed(device),
        agent: a2a.to_tensors_trimmed(device),
    }
}

/// A teacher-forced batch on the device.
#[derive(Debug, Clone)]
pub struct Batch {
    pub map: MapInput,
    pub agents: AgentInput,
    /// `[N]` target token of every node (0 where masked).
    pub targets: Tensor<1, Int>,
    /// `[N]` 1 where the node's target is trained.
    pub mask: Tensor<1>,
    /// Trained targets in the batch.
    pub targets_counted: usize,
    pub scenes: usize,
    /// `[N]` on the host: |speed of the target token − speed of the input token| in m/s per
    /// token step, where both are logged motions (0 elsewhere, and for closed-loop targets).
    /// Large values are the targets that repeating the last motion gets wrong.
    pub speed_change: Vec<f32>,
    /// `[N, V]` shortfall of the one-step safe gap of every token ([`crate::safety`]), when
    /// the run trains with the safety term.
    pub shortfall: Option<Tensor<2>>,
    /// `[N]` on the host: the node's trained target is the brake teacher's
    /// ([`AgentSample::taught`]).
    pub taught: Vec<bool>,
}

impl Batch {
    /// `[N]` loss weights: the mask, times `weight` where the speed change reaches
    /// `min_change` m/s per token step (keyframe weighting against copying the last motion).
    pub fn keyframe_mask(&self, weight: f32, min_change: f32) -> Tensor<1> {
        let w: Vec<f32> = self
            .speed_change
            .iter()
            .map(|&c| if c >= min_change { weight } else { 1.0 })
            .collect();
        let n = w.len();
        self.mask.clone() * Tensor::from_data(TensorData::new(w, [n]), &self.mask.device())
    }

    /// `mask` (`[N]` loss weights) times `weight` at the brake teacher's targets.
    pub fn weigh_taught(&self, mask: Tensor<1>, weight: f32) -> Tensor<1> {
        if weight == 1.0 || !self.taught.contains(&true) {
            return mask;
        }
        let w: Vec<f32> = self
            .taught
            .iter()
            .map(|&t| if t { weight } else { 1.0 })
            .collect();
        let n = w.len();
        mask * Tensor::from_data(TensorData::new(w, [n]), &self.mask.device())
    }
}

/// Row of the stacked token tables for an agent type.
pub fn token_row(cfg: &SmartConfig, type_row: usize, token: u32) -> i64 {
    let table = if cfg.token_tables >= AGENT_TYPES {
        type_row
    } else {
        0
    };
    (table * cfg.vocab_size + token as usize) as i64
}

/// Builds a teacher-forced batch: nodes are token steps `0..K−1` of every agent (node t holds
/// token t and the pose at boundary t+1 and predicts token t+1). With `rng`, history nodes are
/// dropped from the temporal graph with `cfg.hist_drop_prob`.
pub fn build_batch<R: Rng>(
    scenes: &[&SceneSample],
    cfg: &SmartConfig,
    rng: Option<&mut R>,
    device: &Device,
) -> Batch {
    build_batch_with(scenes, cfg, rng, device, true)
}

/// [`build_batch`] encoding only the map tokens that reach some node ([`MapSample::reached`])
/// when `prune_map`, else every map token.
pub fn build_batch_with<R: Rng>(
    scenes: &[&SceneSample],
    cfg: &SmartConfig,
    mut rng: Option<&mut R>,
    device: &Device,
    prune_map: bool,
) -> Batch {
    let mut nodes = Vec::new();
    let mut targets = Vec::new();
    let mut mask = Vec::new();
    let mut speed_change = Vec::new();
    let mut taught = Vec::new();
    let mut groups = Vec::new();
    let mut temporal = SlotBuilder::new(cfg.time_span, 4);
    let mut dropped = Vec::new();
    for (si, s) in scenes.iter().enumerate() {
        let k = s.num_tokens();
        let steps = k.saturating_sub(1);
        let base = nodes.len();
        let mut step_groups = vec![Vec::new(); steps];
        for (ai, a) in s.agents.iter().enumerate() {
            for (t, group) in step_groups.iter_mut().enumerate() {
                let valid = a.token_valid[t] && a.pose_valid[t + 1];
                let pose = a.poses[t + 1];
                let motion = if a.pose_valid[t] && valid {
                    motion_feature(a.poses[t], pose)
                } else {
                    [0.0, 0.0]
                };
                let tok = a.tokens[t].min(cfg.vocab_size as u32 - 1);
                nodes.push(NodeCpu {
                    scene: si,
                    pose,
                    valid,
                    token_row: token_row(cfg, a.type_row, tok),
                    type_row: a.type_row as i64,
                    size: a.size,
                    motion,
                });
                let target = match &a.targets {
                    Some(tg) => tg[t + 1],
                    None => a.token_valid[t + 1].then_some(a.tokens[t + 1]),
                };
                let trained = valid && t + 1 >= FIRST_TARGET && target.is_some();
                let target = target.unwrap_or(0).min(cfg.vocab_size as u32 - 1);
                targets.push(if trained { i64::from(target) } else { 0 });
                mask.push(if trained { 1.0f32 } else { 0.0 });
                let change = trained.then(|| a.speed_change(t)).flatten();
                speed_change.push(change.unwrap_or(0.0));
                taught.push(trained && a.taught.get(t + 1).copied().unwrap_or(false));
                group.push(base + ai * steps + t);
                let drop = match rng.as_deref_mut() {
                    Some(r) if cfg.hist_drop_prob > 0.0 => r.random_bool(cfg.hist_drop_prob),
                    _ => false,
                };
                dropped.push(drop);
            }
        }
        for (ai, _) in s.agents.iter().enumerate() {
            for t in 0..steps {
                let i = base + ai * steps + t;
                let mut row = Vec::new();
                if nodes[i].valid {
                    for o in 1..=cfg.time_span.min(t) {
                        let j = i - o;
                        if nodes[j].valid && !dropped[j] {
                            let r = relative(nodes[i].pose, nodes[j].pose);
                            row.push((o - 1, j, [r[0], r[1], r[2], -(o as f32), 0.0]));
                        }
                    }
                }
                temporal.push_slots(&row);
            }
        }
        groups.extend(step_groups);
    }
    let n = nodes.len();
    let counted = mask.iter().filter(|m| **m > 0.0).count();
    let reached: Vec<MapSample> = if prune_map {
        scenes
            .iter()
            .enumerate()
            .map(|(si, s)| {
                let poses = nodes
                    .iter()
                    .filter(|nd| nd.scene == si && nd.valid)
                    .map(|nd| nd.pose);
                s.map.reached(poses, cfg)
            })
            .collect()
    } else {
        Vec::new()
    };
    let map = if prune_map {
        MapCpu::new(reached.iter().collect())
    } else {
        MapCpu::new(scenes.iter().map(|s| &s.map).collect())
    };
    Batch {
        map: map.tensors(cfg, device),
        agents: agent_input(&nodes, &temporal, &groups, &map, cfg, device),
        targets: Tensor::from_data(TensorData::new(targets, [n]), device),
        mask: Tensor::from_data(TensorData::new(mask, [n]), device),
        targets_counted: counted,
        scenes: scenes.len(),
        speed_change,
        shortfall: None,
        taught,
    }
}
/// Neighbour edges of one node: (source node, relative features).
type EdgeRow = Vec<(usize, EdgeFeatures)>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::loss::ScalarExt;
    use crate::smart::Smart;
    use crate::testdata::freeway;
    use burn::tensor::Tolerance;
    use rand_chacha::ChaCha8Rng;
    use stopgo_core::tokenizer::VocabConfig;

    /// A 12-vehicle freeway scene tokenized with its own 64-token vocabulary.
    fn freeway_sample() -> (MotionVocab, SceneSample) {
        let sc = freeway(3, 3, 4);
        let cfg = VocabConfig {
            size: 64,
            ..VocabConfig::default()
        };
        let vocab = MotionVocab::build(std::slice::from_ref(&sc), &cfg).expect("vocab");
        let sample = SceneSample::from_scenario(&sc, &vocab, &MapTokenConfig::default());
        (vocab, sample)
    }

    /// The agent↔agent velocity channels are the closing speed in the destination's frame: a
    /// leader 20 m ahead doing 15 m/s, seen from a follower doing 25 m/s on a road heading
    /// north-east, is −10 m/s along the follower's heading and 0 across it; a vehicle beside
    /// it drifting left at 1 m/s is +1 across.
    #[test]
    fn agent_edges_carry_the_relative_velocity_in_the_destination_frame() {
        let h = 0.7f32;
        let node = |along: f32, across: f32, v_along: f32, v_across: f32| {
            let (c, s) = (h.cos(), h.sin());
            let d = [v_along * TOKEN_SECONDS, v_across * TOKEN_SECONDS];
            let pose = PlanePose {
                x: c * along - s * across,
                y: s * along + c * across,
                heading: h,
            };
            let from = PlanePose {
                x: pose.x - (c * d[0] - s * d[1]),
                y: pose.y - (s * d[0] + c * d[1]),
                heading: h,
            };
            NodeCpu {
                scene: 0,
                pose,
                valid: true,
                token_row: 0,
                type_row: 0,
                size: [4.5, 1.8, 1.5],
                motion: motion_feature(from, pose),
            }
        };
        let follower = node(0.0, 0.0, 25.0, 0.0);
        let leader = node(20.0, 0.0, 15.0, 0.0);
        let beside = node(2.0, 3.6, 25.0, 1.0);
        let close =
            |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3;
        let v = relative_velocity(&follower, &leader);
        assert!(close(v, [-10.0, 0.0]), "{v:?}");
        let v = relative_velocity(&follower, &beside);
        assert!(close(v, [0.0, 1.0]), "{v:?}");
        let v = relative_velocity(&leader, &follower);
        assert!(close(v, [10.0, 0.0]), "{v:?}");

        let device = default_device().expect("backend");
        let nodes = [follower, leader, beside];
        let groups = vec![vec![0, 1, 2]];
        let map_sample = MapSample::default();
        let map = MapCpu::new(vec![&map_sample]);
        let mut temporal = SlotBuilder::new(1, 4);
        for _ in &nodes {
            temporal.push_row(&[]);
        }
        let mut cfg = SmartConfig::nano();
        cfg.a2a_velocity = true;
        let input = agent_input(&nodes, &temporal, &groups, &map, &cfg, &device);
        let dims = input.agent.rel.dims();
        let rel: Vec<f32> = input
            .agent
            .rel
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap();
        // the follower's first slot is the nearer vehicle beside it, the second its leader;
        // each of the three sees the other two, so two of the slots are used
        let k = 2;
        assert!(cfg.a2a_neighbours > k);
        let slot = |j: usize| &rel[j * 5..j * 5 + 5];
        assert!(
            (slot(1)[0] - 20.0).abs() < 1e-3 && (slot(1)[3] + 10.0).abs() < 1e-3,
            "{:?}",
            slot(1)
        );
        assert!((slot(0)[4] - 1.0).abs() < 1e-3, "{:?}", slot(0));
        assert_eq!(dims, [3, k, 5]);
        cfg.a2a_velocity = false;
        let plain = agent_input(&nodes, &temporal, &groups, &map, &cfg, &device);
        assert_eq!(plain.agent.rel.dims(), [3, k, 3]);
    }

    #[test]
    fn encoding_only_reachable_map_tokens_keeps_the_logits() {
        let device = default_device().expect("backend");
        let (vocab, mut sample) = freeway_sample();
        // two agents on a road laid out for twelve: much of the map is out of their reach
        sample.agents.truncate(2);
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let model = Smart::new(&cfg, &device);
        let table = model.token_table(token_features(&vocab, &device));
        let all = build_batch_with::<ChaCha8Rng>(&[&sample], &cfg, None, &device, false);
        let near = build_batch::<ChaCha8Rng>(&[&sample], &cfg, None, &device);
        let (m_all, m_near) = (all.map.kind.dims()[0], near.map.kind.dims()[0]);
        println!("map tokens: {m_all} → {m_near}");
        assert_eq!(m_all, sample.map.pose.len());
        assert!(m_near * 3 < m_all * 2, "{m_near} of {m_all} kept");
        let full = model.forward(model.encode_map(&all.map), &table, &all.agents);
        let pruned = model.forward(model.encode_map(&near.map), &table, &near.agents);
        pruned
            .into_data()
            .assert_approx_eq::<f32>(&full.into_data(), Tolerance::absolute(1e-4));
        // one map layer fewer in the closure changes them: every hop is needed
        let mut short = cfg.clone();
        short.map_layers -= 1;
        let mut cut = sample.clone();
        cut.map = sample.map.reached(near_poses(&sample).into_iter(), &short);
        assert!(cut.map.pose.len() < m_near);
        let cut = build_batch_with::<ChaCha8Rng>(&[&cut], &cfg, None, &device, false);
        let wrong = model.forward(model.encode_map(&cut.map), &table, &cut.agents);
        let full = model.forward(model.encode_map(&all.map), &table, &all.agents);
        let diff = (wrong - full).abs().max().into_scalar_f64();
        assert!(diff > 1e-4, "{diff}");
    }

    #[test]
    fn keyframes_are_the_targets_whose_speed_changes_and_weigh_more() {
        let device = default_device().expect("backend");
        let (vocab, mut sample) = freeway_sample();
        // agent 0 drives 10 m per token (20 m/s), then brakes to 7 m per token from boundary 3
        let a = &mut sample.agents[0];
        let mut x = 0.0;
        for k in 0..a.poses.len() {
            a.poses[k] = PlanePose {
                x,
                y: 0.0,
                heading: 0.0,
            };
            a.pose_valid[k] = true;
            x += if k < 3 { 10.0 } else { 7.0 };
        }
        a.token_valid.iter_mut().for_each(|v| *v = true);
        let a = &sample.agents[0];
        assert_eq!(a.speed_change(1), Some(0.0));
        assert!(
            (a.speed_change(2).unwrap() - 6.0).abs() < 1e-4,
            "20 → 14 m/s"
        );
        assert_eq!(a.speed_change(3), Some(0.0));
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let b = build_batch::<ChaCha8Rng>(&[&sample], &cfg, None, &device);
        let w: Vec<f32> = b
            .keyframe_mask(10.0, 1.0)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let m: Vec<f32> = b.mask.clone().into_data().try_to_vec::<f32>().unwrap();
        // agent 0's nodes come first: node t predicts token t + 1
        assert_eq!(&w[1..4], &[1.0, 10.0, 1.0]);
        for (wi, mi) in w.iter().zip(&m) {
            assert!(*mi == 0.0 && *wi == 0.0 || *mi == 1.0 && (*wi == 1.0 || *wi == 10.0));
        }
        assert!(keyframe_share(std::slice::from_ref(&sample), 1.0) > 0.0);
        // closed-loop targets are not logged motions: their keyframes come from the stored
        // target deltas only
        let mut cl = sample.clone();
        cl.agents[0].targets = Some(vec![Some(0); cl.agents[0].tokens.len()]);
        assert_eq!(cl.agents[0].speed_change(2), None);
        cl.agents[0].target_speed_delta = vec![None, Some(-3.0), Some(0.5)];
        assert_eq!(cl.agents[0].speed_change(1), Some(3.0));
        assert_eq!(cl.agents[0].speed_change(2), Some(0.5));
        assert_eq!(cl.agents[0].speed_change(3), None);
    }

    #[test]
    fn braking_scenes_are_those_whose_logged_future_slows_hard_and_repeat() {
        let (_, mut sample) = freeway_sample();
        // every agent drives 10 m per token; agent 0 then 8 m per token from boundary 3
        for (i, a) in sample.agents.iter_mut().enumerate() {
            let mut x = 0.0;
            for k in 0..a.poses.len() {
                a.poses[k] = PlanePose {
                    x,
                    y: 4.0 * i as f32,
                    heading: 0.0,
                };
                a.pose_valid[k] = true;
                x += if i == 0 && k >= 3 { 8.0 } else { 10.0 };
            }
            a.targets = None;
        }
        // 20 → 16 m/s over one 0.5 s token: 8 m/s²
        assert!((sample.agents[0].peak_decel() - 8.0).abs() < 1e-3);
        assert_eq!(sample.agents[1].peak_decel(), 0.0);
        assert!(is_braking_scene(&sample, 6.0));
        assert!(!is_braking_scene(&sample, 9.0));
        let mut calm = sample.clone();
        calm.agents.remove(0);
        assert!(!is_braking_scene(&calm, 1.0));
        let scenes = vec![calm.clone(), sample.clone(), calm.clone()];
        assert_eq!(braking_epoch(&scenes, 3, 6.0), (vec![0, 1, 1, 1, 2], 1));
        assert_eq!(braking_epoch(&scenes, 1, 6.0), (vec![0, 1, 2], 1));
    }

    /// Boundary poses of the valid nodes (what build_batch prunes for).
    fn near_poses(s: &SceneSample) -> Vec<PlanePose> {
        let mut out = Vec::new();
        for a in &s.agents {
            for t in 0..a.tokens.len().saturating_sub(1) {
                if a.token_valid[t] && a.pose_valid[t + 1] {
                    out.push(a.poses[t + 1]);
                }
            }
        }
        out
    }
}
