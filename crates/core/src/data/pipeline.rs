//! The I24-MSD scenario pipeline (data.md §2): long 10 Hz trajectory sets → filtered
//! Waymo-format scenarios of 91 steps with up to 32 interacting vehicles, split by time into
//! train / val / test and written as TFRecord shards.
//!
//! Track filters (whole tracks): too short, entirely off the road (grazing ones stay), steep
//! lateral jumps. Per scenario: vehicles valid at the current step are grouped along the road
//! into connected stretches of at most `max_agents`; overlapping pairs drop the later-listed
//! vehicle; the map is cropped around the vehicles and densified.

use crate::error::{Error, Result};
use crate::geometry::{box_corners, boxes_overlap};
use crate::map::{EdgeIndex, Projection, RoadAxis};
use crate::scenario::{
    BoundarySegment, Difficulty, LaneNeighbor, MapFeature, MapFeatureKind, RawTrack,
    RequiredPrediction, STEP_SECONDS, Scenario, SensorExtras, Track, TrajectorySet,
};
use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, VecDeque};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Options of [`build_scenarios`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipelineConfig {
    /// Steps per scenario (91 = 9.1 s at 10 Hz).
    pub steps: usize,
    /// The "now" step (10: 1 s of history).
    pub current_index: usize,
    /// Vehicles per scenario at most.
    pub max_agents: usize,
    /// Groups with fewer vehicles are not written.
    pub min_agents: usize,
    /// Steps between consecutive window starts.
    pub window_stride: usize,
    /// Tracks with fewer valid steps are removed as too short.
    pub min_valid_steps: usize,
    /// A lateral move of this many lane widths ...
    pub lateral_jump_lanes: f64,
    /// ... within this many metres along the road removes the track.
    pub lateral_jump_distance: f64,
    /// Lane width (m) for the lateral-jump rule.
    pub lane_width: f64,
    /// Points inserted between consecutive map polyline points.
    pub densify: usize,
    /// Tracks to predict per scenario at most (fully valid from the current step on).
    pub max_predict: usize,
    /// Metres along the road between neighbouring vehicles that split a group.
    pub group_gap: f64,
    /// Metres of map kept around the scenario's vehicles.
    pub map_margin: f64,
    /// Only place windows inside these grid steps (all steps when `None`).
    pub step_range: Option<Range<usize>>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            steps: 91,
            current_index: 10,
            max_agents: 32,
            min_agents: 1,
            window_stride: 91,
            min_valid_steps: 10,
            lateral_jump_lanes: 2.0,
            lateral_jump_distance: 15.0,
            lane_width: 3.66,
            densify: 10,
            max_predict: 8,
            group_gap: 120.0,
            map_margin: 40.0,
            step_range: None,
        }
    }
}

/// What the pipeline removed and produced.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FilterSummary {
    /// Tracks in the input.
    pub tracks_in: usize,
    /// Removed: fewer than `min_valid_steps` valid steps.
    pub too_short: usize,
    /// Removed: box entirely outside the road at every valid step.
    pub off_road: usize,
    /// Removed: crossed `lateral_jump_lanes` lanes within `lateral_jump_distance` metres.
    pub lateral_jump: usize,
    /// Tracks left after the track filters.
    pub tracks_kept: usize,
    /// Windows placed.
    pub windows: usize,
    /// Windows without any vehicle valid at the current step.
    pub empty_windows: usize,
    /// Vehicle-scenario pairs dropped because the box overlapped an earlier-listed one.
    pub overlapping: usize,
    /// Groups with fewer than `min_agents` vehicles, not written.
    pub small_groups: usize,
    pub scenarios: usize,
    /// Vehicles summed over the scenarios.
    pub vehicles_kept: usize,
    /// Tracks to predict summed over the scenarios.
    pub tracks_to_predict: usize,
    /// Valid states summed over the scenarios' tracks.
    pub valid_states: usize,
}

impl FilterSummary {
    /// Adds another summary's counts.
    pub fn merge(&mut self, o: &FilterSummary) {
        self.tracks_in += o.tracks_in;
        self.too_short += o.too_short;
        self.off_road += o.off_road;
        self.lateral_jump += o.lateral_jump;
        self.tracks_kept += o.tracks_kept;
        self.windows += o.windows;
        self.empty_windows += o.empty_windows;
        self.overlapping += o.overlapping;
        self.small_groups += o.small_groups;
        self.scenarios += o.scenarios;
        self.vehicles_kept += o.vehicles_kept;
        self.tracks_to_predict += o.tracks_to_predict;
        self.valid_states += o.valid_states;
    }

    fn rows(&self) -> [(&'static str, usize); 13] {
        [
            ("tracks in", self.tracks_in),
            ("removed: too short", self.too_short),
            ("removed: off road", self.off_road),
            ("removed: lateral jump", self.lateral_jump),
            ("tracks kept", self.tracks_kept),
            ("windows", self.windows),
            ("empty windows", self.empty_windows),
            ("dropped: overlapping", self.overlapping),
            ("groups below min agents", self.small_groups),
            ("scenarios", self.scenarios),
            ("vehicles kept", self.vehicles_kept),
            ("tracks to predict", self.tracks_to_predict),
            ("valid states", self.valid_states),
        ]
    }
}

impl fmt::Display for FilterSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (name, n) in self.rows() {
            writeln!(f, "  {name:<26}{n:>10}")?;
        }
        if self.scenarios > 0 {
            writeln!(
                f,
                "  {:<26}{:>10.1}",
                "vehicles per scenario",
                self.vehicles_kept as f64 / self.scenarios as f64
            )?;
        }
        Ok(())
    }
}

/// Along-road coordinates of a trajectory set (see [`RoadAxis`]); the origin when the lane
/// index finds nothing near a point.
fn set_axis(set: &TrajectorySet) -> RoadAxis {
    RoadAxis::new(
        &set.map_features,
        set.tracks
            .iter()
            .flat_map(|t| t.states.iter().filter(|s| s.valid))
            .map(|s| s.velocity.as_dvec2()),
    )
}

fn project_or_origin(axis: &RoadAxis, p: DVec2) -> Projection {
    axis.project(p).unwrap_or(Projection {
        s: 0.0,
        d: 0.0,
        direction: DVec2::X,
    })
}

fn entirely_off_road(t: &RawTrack, edges: &EdgeIndex) -> bool {
    let mut any = false;
    for s in t.states.iter().filter(|s| s.valid) {
        any = true;
        if edges
            .signed_distance(s.center.truncate())
            .is_some_and(|d| d <= 0.0)
        {
            return false;
        }
        if box_corners(s)
            .iter()
            .any(|c| edges.signed_distance(*c).is_some_and(|d| d <= 0.0))
        {
            return false;
        }
    }
    any
}

/// Whether the track moves `lanes` lane widths sideways within `distance` metres along the road.
fn lateral_jump(t: &RawTrack, axis: &RoadAxis, cfg: &PipelineConfig) -> bool {
    let threshold = cfg.lateral_jump_lanes * cfg.lane_width;
    // Cumulative along-road travel (monotone) and lateral offset of each valid state.
    let mut along = Vec::new();
    let mut lateral = Vec::new();
    let mut prev: Option<DVec2> = None;
    let mut acc = 0.0;
    for s in t.states.iter().filter(|s| s.valid) {
        let p = s.center.truncate();
        let pr = project_or_origin(axis, p);
        if let Some(q) = prev {
            acc += (p - q).dot(pr.direction).abs();
        }
        prev = Some(p);
        along.push(acc);
        lateral.push(pr.d);
    }
    let (mut maxq, mut minq) = (VecDeque::<usize>::new(), VecDeque::<usize>::new());
    let mut lo = 0;
    for j in 0..along.len() {
        while along[j] - along[lo] > cfg.lateral_jump_distance {
            lo += 1;
        }
        while maxq.back().is_some_and(|&k| lateral[k] <= lateral[j]) {
            maxq.pop_back();
        }
        maxq.push_back(j);
        while minq.back().is_some_and(|&k| lateral[k] >= lateral[j]) {
            minq.pop_back();
        }
        minq.push_back(j);
        while maxq.front().is_some_and(|&k| k < lo) {
            maxq.pop_front();
        }
        while minq.front().is_some_and(|&k| k < lo) {
            minq.pop_front();
        }
        if let (Some(&a), Some(&b)) = (maxq.front(), minq.front())
            && lateral[a] - lateral[b] >= threshold
        {
            return true;
        }
    }
    false
}

/// Crops a polyline to the points inside `lo..hi` (plus one point beyond each end), keeping
/// the longest run; returns the first kept index and the points.
fn crop(poly: &[DVec3], lo: DVec2, hi: DVec2) -> Option<(usize, Vec<DVec3>)> {
    let inside = |p: &DVec3| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y;
    if poly.len() == 1 {
        return inside(&poly[0]).then(|| (0, poly.to_vec()));
    }
    let mut best: Option<Range<usize>> = None;
    let mut start = None;
    for i in 0..=poly.len() {
        let inn = i < poly.len() && inside(&poly[i]);
        match (inn, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                if best.as_ref().is_none_or(|b| i - a > b.len()) {
                    best = Some(a..i);
                }
                start = None;
            }
            _ => {}
        }
    }
    let r = best?;
    let a = r.start.saturating_sub(1);
    let b = (r.end + 1).min(poly.len());
    Some((a, poly[a..b].to_vec()))
}

/// Inserts `k` evenly spaced points between consecutive points.
pub fn densify(poly: &[DVec3], k: usize) -> Vec<DVec3> {
    if poly.len() < 2 || k == 0 {
        return poly.to_vec();
    }
    let mut out = Vec::with_capacity((poly.len() - 1) * (k + 1) + 1);
    for w in poly.windows(2) {
        for j in 0..=k {
            out.push(w[0].lerp(w[1], j as f64 / (k + 1) as f64));
        }
    }
    out.push(poly[poly.len() - 1]);
    out
}

/// The map around `lo..hi`: cropped, densified, with indices and references remapped.
fn local_map(features: &[MapFeature], lo: DVec2, hi: DVec2, k: usize) -> Vec<MapFeature> {
    let mut out = Vec::new();
    let mut remap: HashMap<i64, (usize, usize)> = HashMap::new(); // id → (crop start, new len)
    for f in features {
        let pts = f.kind.points();
        let Some((start, cropped)) = crop(pts, lo, hi) else {
            continue;
        };
        let dense = match &f.kind {
            MapFeatureKind::StopSign(_) => cropped.clone(),
            _ => densify(&cropped, k),
        };
        remap.insert(f.id, (start, dense.len()));
        let kind = match &f.kind {
            MapFeatureKind::Lane(l) => {
                let mut l = l.clone();
                l.polyline = dense;
                MapFeatureKind::Lane(l)
            }
            MapFeatureKind::RoadLine(l) => {
                let mut l = l.clone();
                l.polyline = dense;
                MapFeatureKind::RoadLine(l)
            }
            MapFeatureKind::RoadEdge(e) => {
                let mut e = e.clone();
                e.polyline = dense;
                MapFeatureKind::RoadEdge(e)
            }
            MapFeatureKind::Crosswalk(_) => MapFeatureKind::Crosswalk(dense),
            MapFeatureKind::SpeedBump(_) => MapFeatureKind::SpeedBump(dense),
            MapFeatureKind::Driveway(_) => MapFeatureKind::Driveway(dense),
            other => other.clone(),
        };
        out.push(MapFeature { id: f.id, kind });
    }
    let idx = |i: Option<i32>, id: i64| -> Option<i32> {
        let (start, len) = remap.get(&id)?;
        let i = i?;
        let v = (i64::from(i) - *start as i64) * (k as i64 + 1);
        Some(v.clamp(0, *len as i64 - 1) as i32)
    };
    for f in &mut out {
        let own = f.id;
        if let MapFeatureKind::Lane(l) = &mut f.kind {
            l.entry_lanes.retain(|id| remap.contains_key(id));
            l.exit_lanes.retain(|id| remap.contains_key(id));
            let fix_b = |b: &mut Vec<BoundarySegment>| {
                b.retain(|s| {
                    s.boundary_feature_id
                        .is_some_and(|id| remap.contains_key(&id))
                });
                for s in b.iter_mut() {
                    s.lane_start_index = idx(s.lane_start_index, own);
                    s.lane_end_index = idx(s.lane_end_index, own);
                }
            };
            fix_b(&mut l.left_boundaries);
            fix_b(&mut l.right_boundaries);
            let fix_n = |n: &mut Vec<LaneNeighbor>| {
                n.retain(|x| x.feature_id.is_some_and(|id| remap.contains_key(&id)));
                for x in n.iter_mut() {
                    let other = x.feature_id.unwrap_or_default();
                    x.self_start_index = idx(x.self_start_index, own);
                    x.self_end_index = idx(x.self_end_index, own);
                    x.neighbor_start_index = idx(x.neighbor_start_index, other);
                    x.neighbor_end_index = idx(x.neighbor_end_index, other);
                    x.boundaries.retain(|s| {
                        s.boundary_feature_id
                            .is_some_and(|id| remap.contains_key(&id))
                    });
                    for s in x.boundaries.iter_mut() {
                        s.lane_start_index = idx(s.lane_start_index, own);
                        s.lane_end_index = idx(s.lane_end_index, own);
                    }
                }
            };
            fix_n(&mut l.left_neighbors);
            fix_n(&mut l.right_neighbors);
        }
    }
    out
}

/// Cuts `set` into scenarios, calling `emit` with each (in time order).
pub fn build_scenarios_with(
    set: &TrajectorySet,
    cfg: &PipelineConfig,
    emit: &mut dyn FnMut(Scenario),
) -> FilterSummary {
    let mut sum = FilterSummary {
        tracks_in: set.tracks.len(),
        ..Default::default()
    };
    let steps = cfg.steps.max(1);
    let ci = cfg.current_index.min(steps - 1);
    let edges = EdgeIndex::from_features(&set.map_features);
    let axis = set_axis(set);

    // Track filters.
    let mut kept: Vec<usize> = Vec::new();
    for (i, t) in set.tracks.iter().enumerate() {
        let valid = t.states.iter().filter(|s| s.valid).count();
        if valid < cfg.min_valid_steps.max(1) {
            sum.too_short += 1;
        } else if !edges.is_empty() && entirely_off_road(t, &edges) {
            sum.off_road += 1;
        } else if lateral_jump(t, &axis, cfg) {
            sum.lateral_jump += 1;
        } else {
            kept.push(i);
        }
    }
    sum.tracks_kept = kept.len();

    // Windows and the tracks valid at each window's current step.
    let end = set.end_step();
    let range = cfg.step_range.clone().unwrap_or(0..end);
    let (r0, r1) = (range.start, range.end.min(end));
    let stride = cfg.window_stride.max(1);
    if r1 < r0 + steps {
        return sum;
    }
    let n_windows = (r1 - r0 - steps) / stride + 1;
    let mut per_window: Vec<Vec<usize>> = vec![Vec::new(); n_windows];
    for &i in &kept {
        let t = &set.tracks[i];
        // Windows j whose current step r0 + j·stride + ci lies in [first, end).
        let first = t.first_step as i64 - (r0 + ci) as i64;
        let last = t.end_step() as i64 - 1 - (r0 + ci) as i64;
        if last < 0 {
            continue;
        }
        let j0 = if first <= 0 {
            0
        } else {
            (first + stride as i64 - 1) / stride as i64
        };
        let j1 = (last / stride as i64).min(n_windows as i64 - 1);
        for j in j0..=j1 {
            let now = r0 + j as usize * stride + ci;
            if t.state_at(now).is_some() {
                per_window[j as usize].push(i);
            }
        }
    }

    for (j, cands) in per_window.into_iter().enumerate() {
        let w0 = r0 + j * stride;
        sum.windows += 1;
        if cands.is_empty() {
            sum.empty_windows += 1;
            continue;
        }
        // Along-road order at the current step.
        let mut by_s: Vec<(f64, usize)> = cands
            .iter()
            .filter_map(|&i| {
                let s = set.tracks[i].state_at(w0 + ci)?;
                Some((project_or_origin(&axis, s.center.truncate()).s, i))
            })
            .collect();
        by_s.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Connected runs, split evenly into groups of at most max_agents.
        let mut groups: Vec<Vec<(f64, usize)>> = Vec::new();
        let mut run: Vec<(f64, usize)> = Vec::new();
        let flush = |run: &mut Vec<(f64, usize)>, groups: &mut Vec<Vec<(f64, usize)>>| {
            if run.is_empty() {
                return;
            }
            let n = run.len();
            let g = n.div_ceil(cfg.max_agents.max(1));
            let mut start = 0;
            for k in 0..g {
                let stop = (k + 1) * n / g;
                groups.push(run[start..stop].to_vec());
                start = stop;
            }
            run.clear();
        };
        for &(s, i) in &by_s {
            if run.last().is_some_and(|&(ps, _)| s - ps > cfg.group_gap) {
                flush(&mut run, &mut groups);
            }
            run.push((s, i));
        }
        flush(&mut run, &mut groups);

        for (k, group) in groups.into_iter().enumerate() {
            if let Some(sc) = build_one(set, cfg, w0, k, group, &mut sum) {
                sum.scenarios += 1;
                sum.vehicles_kept += sc.tracks.len();
                sum.tracks_to_predict += sc.tracks_to_predict.len();
                sum.valid_states += sc.tracks.iter().map(Track::valid_steps).sum::<usize>();
                emit(sc);
            }
        }
    }
    sum
}

/// One scenario from a group of (s, track index) valid at the current step.
fn build_one(
    set: &TrajectorySet,
    cfg: &PipelineConfig,
    w0: usize,
    k: usize,
    mut group: Vec<(f64, usize)>,
    sum: &mut FilterSummary,
) -> Option<Scenario> {
    let steps = cfg.steps.max(1);
    let ci = cfg.current_index.min(steps - 1);
    // Overlap filter in listing order: keep a vehicle unless it overlaps a kept one.
    group.sort_by_key(|&(_, i)| i);
    let mut kept: Vec<(f64, Track)> = Vec::new();
    for (s, i) in group {
        let track = set.tracks[i].window(w0..w0 + steps);
        let clash = kept.iter().any(|(_, other)| {
            track
                .states
                .iter()
                .zip(&other.states)
                .any(|(a, b)| a.valid && b.valid && boxes_overlap(a, b))
        });
        if clash {
            sum.overlapping += 1;
        } else {
            kept.push((s, track));
        }
    }
    if kept.len() < cfg.min_agents.max(1) {
        sum.small_groups += 1;
        return None;
    }
    // Reference vehicle: most valid steps, then nearest the group's middle.
    let mid = {
        let mut ss: Vec<f64> = kept.iter().map(|k| k.0).collect();
        ss.sort_by(f64::total_cmp);
        ss[ss.len() / 2]
    };
    let sdc = (0..kept.len()).max_by(|&a, &b| {
        kept[a]
            .1
            .valid_steps()
            .cmp(&kept[b].1.valid_steps())
            .then((kept[b].0 - mid).abs().total_cmp(&(kept[a].0 - mid).abs()))
    })?;
    let mut predict: Vec<usize> = (0..kept.len())
        .filter(|&i| i != sdc && kept[i].1.states[ci..].iter().all(|s| s.valid))
        .collect();
    predict.sort_by(|&a, &b| {
        (kept[a].0 - kept[sdc].0)
            .abs()
            .total_cmp(&(kept[b].0 - kept[sdc].0).abs())
    });
    predict.truncate(cfg.max_predict);
    predict.sort_unstable();

    // Map around every valid state of the scenario.
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for (_, t) in &kept {
        for s in t.states.iter().filter(|s| s.valid) {
            lo = lo.min(s.center.truncate());
            hi = hi.max(s.center.truncate());
        }
    }
    let m = DVec2::splat(cfg.map_margin);
    let map_features = local_map(&set.map_features, lo - m, hi + m, cfg.densify);

    let tracks: Vec<Track> = kept.into_iter().map(|(_, t)| t).collect();
    Some(Scenario {
        id: format!("{}-{}-{}", set.name, w0, k),
        timestamps: (0..steps).map(|s| s as f64 * STEP_SECONDS).collect(),
        current_index: ci,
        objects_of_interest: vec![],
        tracks_to_predict: predict
            .into_iter()
            .map(|track_index| RequiredPrediction {
                track_index,
                difficulty: Difficulty::Level1,
            })
            .collect(),
        sdc_track_index: Some(sdc),
        tracks,
        dynamic_map_states: vec![Vec::new(); steps],
        map_features,
        sensors: SensorExtras::default(),
    })
}

/// Cuts `set` into scenarios (see the module docs).
pub fn build_scenarios(
    set: &TrajectorySet,
    cfg: &PipelineConfig,
) -> (Vec<Scenario>, FilterSummary) {
    let mut out = Vec::new();
    let sum = build_scenarios_with(set, cfg, &mut |s| out.push(s));
    (out, sum)
}

/// Dataset split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// File-name prefix: `train`, `val`, `test`.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How time is divided among the splits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitConfig {
    /// Shares of train, val and test (normalised; realised in tenths).
    pub fractions: [f64; 3],
    /// Seconds of absolute time per block; each block goes to one split as a whole.
    pub block_seconds: f64,
    /// Seeds the order of the splits inside each cycle of ten blocks.
    pub offset: f64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig {
            fractions: [0.8, 0.1, 0.1],
            block_seconds: 60.0,
            offset: 0.0,
        }
    }
}

/// Blocks per interleaving cycle: every ten consecutive blocks hold each split's share.
pub const SPLIT_CYCLE_BLOCKS: usize = 10;

impl SplitConfig {
    /// Blocks of each split per cycle (largest remainder of the shares in tenths).
    pub fn blocks_per_cycle(&self) -> [usize; 3] {
        let total: f64 = self.fractions.iter().map(|f| f.max(0.0)).sum();
        if !(total > 0.0 && total.is_finite()) {
            return [SPLIT_CYCLE_BLOCKS, 0, 0];
        }
        let c = SPLIT_CYCLE_BLOCKS as f64;
        let exact: Vec<f64> = self
            .fractions
            .iter()
            .map(|f| f.max(0.0) / total * c)
            .collect();
        let mut n: [usize; 3] = [0, 1, 2].map(|i| exact[i].floor() as usize);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| {
            (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor()))
        });
        let mut k = 0;
        while n.iter().sum::<usize>() < SPLIT_CYCLE_BLOCKS {
            n[order[k % 3]] += 1;
            k += 1;
        }
        n
    }

    /// The split of absolute time block `block`: blocks come in cycles of ten consecutive
    /// blocks holding each split's share, in a seeded order per cycle, so every split sees
    /// the whole period (free flow and congestion alike) and stays separated in time.
    pub fn split_of_block(&self, block: i64) -> Split {
        let counts = self.blocks_per_cycle();
        let mut slots: Vec<Split> = Vec::with_capacity(SPLIT_CYCLE_BLOCKS);
        for (split, n) in Split::ALL.iter().zip(counts) {
            slots.extend(std::iter::repeat_n(*split, n));
        }
        let cycle = block.div_euclid(SPLIT_CYCLE_BLOCKS as i64);
        let pos = block.rem_euclid(SPLIT_CYCLE_BLOCKS as i64) as usize;
        let mut h = crate::rng::mix64(self.offset.to_bits() ^ crate::rng::mix64(cycle as u64));
        for i in (1..slots.len()).rev() {
            h = crate::rng::mix64(h);
            slots.swap(i, (h % (i as u64 + 1)) as usize);
        }
        slots[pos]
    }
}

/// Step ranges of `set` per split: consecutive time blocks (in absolute time, so sets of the
/// same hours agree) with the same split are merged. Windows placed inside one range never
/// share a time step with a window of another split.
pub fn split_by_time(set: &TrajectorySet, cfg: &SplitConfig) -> Vec<(Split, Range<usize>)> {
    let end = set.end_step();
    let b = cfg.block_seconds.max(STEP_SECONDS);
    let mut out: Vec<(Split, Range<usize>)> = Vec::new();
    let mut step = 0usize;
    while step < end {
        let t = set.start_time + step as f64 * STEP_SECONDS;
        let block = (t / b + 1e-9).floor() as i64;
        let next_t = (block + 1) as f64 * b;
        let next = (((next_t - set.start_time) / STEP_SECONDS) - 1e-6)
            .ceil()
            .max(step as f64 + 1.0) as usize;
        let next = next.min(end);
        let split = cfg.split_of_block(block);
        match out.last_mut() {
            Some((s, r)) if *s == split && r.end == step => r.end = next,
            _ => out.push((split, step..next)),
        }
        step = next;
    }
    out
}

/// Scenarios of each split.
#[derive(Debug, Clone, Default)]
pub struct SplitScenarios {
    pub train: Vec<Scenario>,
    pub val: Vec<Scenario>,
    pub test: Vec<Scenario>,
}

impl SplitScenarios {
    pub fn get(&self, s: Split) -> &[Scenario] {
        match s {
            Split::Train => &self.train,
            Split::Val => &self.val,
            Split::Test => &self.test,
        }
    }

    pub fn get_mut(&mut self, s: Split) -> &mut Vec<Scenario> {
        match s {
            Split::Train => &mut self.train,
            Split::Val => &mut self.val,
            Split::Test => &mut self.test,
        }
    }
}

/// Runs the pipeline separately inside each split's time ranges.
pub fn build_split_scenarios(
    set: &TrajectorySet,
    cfg: &PipelineConfig,
    split: &SplitConfig,
) -> (SplitScenarios, FilterSummary) {
    let mut out = SplitScenarios::default();
    let mut total = FilterSummary::default();
    let mut first = true;
    for (s, range) in split_by_time(set, split) {
        let c = PipelineConfig {
            step_range: Some(range),
            ..cfg.clone()
        };
        let part = build_scenarios_with(set, &c, &mut |sc| out.get_mut(s).push(sc));
        if first {
            total.merge(&part);
            first = false;
        } else {
            // Track filters ran again on the same tracks: count them once.
            let windows_only = FilterSummary {
                windows: part.windows,
                empty_windows: part.empty_windows,
                overlapping: part.overlapping,
                small_groups: part.small_groups,
                scenarios: part.scenarios,
                vehicles_kept: part.vehicles_kept,
                tracks_to_predict: part.tracks_to_predict,
                valid_states: part.valid_states,
                ..Default::default()
            };
            total.merge(&windows_only);
        }
    }
    if first {
        total.tracks_in = set.tracks.len();
    }
    (out, total)
}

/// Writes `scenarios` as `{split}.tfrecord-{i:05}-of-{n:05}` files of at most `per_shard`
/// scenarios in `dir` (created if missing); no files when there are no scenarios.
pub fn write_shards(
    dir: &Path,
    split: Split,
    scenarios: &[Scenario],
    per_shard: usize,
) -> Result<Vec<PathBuf>> {
    if scenarios.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let per = per_shard.max(1);
    let n = scenarios.len().div_ceil(per);
    let mut paths = Vec::with_capacity(n);
    for (i, chunk) in scenarios.chunks(per).enumerate() {
        let path = dir.join(format!("{}.tfrecord-{i:05}-of-{n:05}", split.name()));
        crate::io::write_scenarios(&path, chunk)?;
        paths.push(path);
    }
    Ok(paths)
}

#[cfg(test)]
mod tests;
