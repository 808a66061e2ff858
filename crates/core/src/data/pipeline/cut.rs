//! Windows and groups: a trajectory set cut into scenarios. Vehicles valid at a window's
//! current step are grouped along the road into connected stretches of at most `max_agents`;
//! overlapping pairs drop the later-listed vehicle; the map is cropped around the vehicles.

use super::filters::{entirely_off_road, lateral_jump, project_or_origin, set_axis};
use super::{FilterSummary, PipelineConfig};
use crate::geometry::boxes_overlap;
use crate::map::EdgeIndex;
use crate::map::crop::local_map;
use crate::scenario::{
    Difficulty, RequiredPrediction, STEP_SECONDS, Scenario, SensorExtras, Track, TrajectorySet,
};
use glam::DVec2;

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
