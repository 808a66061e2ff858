//! Whole-track filters: too short, entirely off the road (grazing ones stay), steep lateral
//! jumps; and the along-road coordinates they and the grouping use.

use super::PipelineConfig;
use crate::geometry::box_corners;
use crate::map::{EdgeIndex, Projection, RoadAxis};
use crate::scenario::{RawTrack, TrajectorySet};
use glam::DVec2;
use std::collections::VecDeque;

/// Along-road coordinates of a trajectory set (see [`RoadAxis`]); the origin when the lane
/// index finds nothing near a point.
pub(super) fn set_axis(set: &TrajectorySet) -> RoadAxis {
    RoadAxis::new(
        &set.map_features,
        set.tracks
            .iter()
            .flat_map(|t| t.states.iter().filter(|s| s.valid))
            .map(|s| s.velocity.as_dvec2()),
    )
}

pub(super) fn project_or_origin(axis: &RoadAxis, p: DVec2) -> Projection {
    axis.project(p).unwrap_or(Projection {
        s: 0.0,
        d: 0.0,
        direction: DVec2::X,
    })
}

pub(super) fn entirely_off_road(t: &RawTrack, edges: &EdgeIndex) -> bool {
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
pub(super) fn lateral_jump(t: &RawTrack, axis: &RoadAxis, cfg: &PipelineConfig) -> bool {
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
