//! The map around a box: polylines cropped to it (plus one point beyond each end), densified,
//! with point indices and feature references remapped.

use crate::scenario::{BoundarySegment, LaneNeighbor, MapFeature, MapFeatureKind};
use glam::{DVec2, DVec3};
use std::collections::HashMap;
use std::ops::Range;

/// Crops a polyline to the points inside `lo..hi` (plus one point beyond each end), keeping
/// the longest run; returns the first kept index and the points.
pub fn crop(poly: &[DVec3], lo: DVec2, hi: DVec2) -> Option<(usize, Vec<DVec3>)> {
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
pub fn local_map(features: &[MapFeature], lo: DVec2, hi: DVec2, k: usize) -> Vec<MapFeature> {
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
