//! Map polylines → 5 m map tokens (docs/smart.md §3.1): pieces are broken at point gaps, cut by arc
//! length into segments of `segment_length` plus one shorter tail segment, and each segment is
//! stored as its start pose and its points in that pose's frame.

use crate::scenario::{LaneType, MapFeatureKind, RoadLineType, Scenario};
use serde::{Deserialize, Serialize};

/// A point gap splits a polyline only if it is this many times its median point spacing.
const GAP_RATIO: f32 = 4.0;

/// Settings of [`tokenize_map`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MapTokenConfig {
    /// Segment length along the polyline, metres (SMART: 5).
    pub segment_length: f32,
    /// Points per segment, evenly spaced by arc length, start and end included (SMART: 3).
    pub points_per_segment: usize,
    /// Consecutive points farther apart than this (and than 4× the polyline's median spacing)
    /// split the polyline, metres (SMART: 3).
    pub max_point_gap: f32,
    /// A leftover piece shorter than this after the full segments is dropped, metres.
    pub min_tail_length: f32,
    /// Look-ahead for a segment's heading (direction from its start to the point this far on).
    pub heading_lookahead: f32,
}

impl Default for MapTokenConfig {
    fn default() -> Self {
        MapTokenConfig {
            segment_length: 5.0,
            points_per_segment: 3,
            max_point_gap: 3.0,
            min_tail_length: 1.0,
            heading_lookahead: 0.5,
        }
    }
}

/// What a map token is a piece of.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum MapTokenKind {
    LaneFreeway = 0,
    LaneSurface = 1,
    LaneOther = 2,
    RoadLineBroken = 3,
    RoadLineSolid = 4,
    RoadLineOther = 5,
    RoadEdge = 6,
    Crosswalk = 7,
    Other = 8,
}

impl MapTokenKind {
    /// Number of kinds (embedding table rows).
    pub const COUNT: usize = 9;

    pub const ALL: [MapTokenKind; Self::COUNT] = [
        MapTokenKind::LaneFreeway,
        MapTokenKind::LaneSurface,
        MapTokenKind::LaneOther,
        MapTokenKind::RoadLineBroken,
        MapTokenKind::RoadLineSolid,
        MapTokenKind::RoadLineOther,
        MapTokenKind::RoadEdge,
        MapTokenKind::Crosswalk,
        MapTokenKind::Other,
    ];

    /// Parses the `u8` stored in [`MapTokens::kind`].
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::ALL.get(v as usize).copied()
    }

    /// The kind of a map feature; `None` for features without a polyline (stop signs, unset).
    pub fn of(kind: &MapFeatureKind) -> Option<Self> {
        Some(match kind {
            MapFeatureKind::Lane(l) => match l.lane_type {
                Some(LaneType::Freeway) => MapTokenKind::LaneFreeway,
                Some(LaneType::SurfaceStreet) | Some(LaneType::Undefined) | None => {
                    MapTokenKind::LaneSurface
                }
                Some(LaneType::BikeLane) => MapTokenKind::LaneOther,
            },
            MapFeatureKind::RoadLine(l) => match l.line_type {
                Some(t) if t.is_broken() => MapTokenKind::RoadLineBroken,
                Some(RoadLineType::SolidSingleWhite) | Some(RoadLineType::SolidSingleYellow) => {
                    MapTokenKind::RoadLineSolid
                }
                _ => MapTokenKind::RoadLineOther,
            },
            MapFeatureKind::RoadEdge(_) => MapTokenKind::RoadEdge,
            MapFeatureKind::Crosswalk(_) => MapTokenKind::Crosswalk,
            MapFeatureKind::SpeedBump(_) | MapFeatureKind::Driveway(_) => MapTokenKind::Other,
            MapFeatureKind::StopSign(_) | MapFeatureKind::Unset => return None,
        })
    }
}

/// The map tokens of one scenario, one entry per segment in every field.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct MapTokens {
    /// Segment start, scenario frame, metres.
    pub position: Vec<[f32; 2]>,
    /// Segment heading at its start, radians.
    pub heading: Vec<f32>,
    /// [`MapTokenKind`] as `u8`.
    pub kind: Vec<u8>,
    /// Segment points in the segment's frame (start at the origin, heading along +x).
    pub shape: Vec<Vec<[f32; 2]>>,
    /// Index into `Scenario::map_features` the segment came from.
    pub feature_index: Vec<usize>,
}

impl MapTokens {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

/// Cuts every lane, road line, road edge and polygon edge (crosswalks, speed bumps, driveways)
/// of the scenario into map tokens. Polylines of fewer than 2 distinct points give none.
pub fn tokenize_map(scenario: &Scenario, cfg: &MapTokenConfig) -> MapTokens {
    let mut out = MapTokens::default();
    for (fi, feature) in scenario.map_features.iter().enumerate() {
        let Some(kind) = MapTokenKind::of(&feature.kind) else {
            continue;
        };
        let pts: Vec<[f32; 2]> = feature
            .kind
            .points()
            .iter()
            .filter(|p| p.x.is_finite() && p.y.is_finite())
            .map(|p| [p.x as f32, p.y as f32])
            .collect();
        let polygon = matches!(
            feature.kind,
            MapFeatureKind::Crosswalk(_)
                | MapFeatureKind::SpeedBump(_)
                | MapFeatureKind::Driveway(_)
        );
        if polygon && pts.len() >= 3 {
            for i in 0..pts.len() {
                let edge = [pts[i], pts[(i + 1) % pts.len()]];
                push_polyline(&mut out, &edge, kind, fi, cfg);
            }
        } else {
            push_polyline(&mut out, &pts, kind, fi, cfg);
        }
    }
    out
}

fn push_polyline(
    out: &mut MapTokens,
    pts: &[[f32; 2]],
    kind: MapTokenKind,
    feature: usize,
    cfg: &MapTokenConfig,
) {
    // A jump splits the polyline only where it is both longer than `max_point_gap` and much
    // longer than the polyline's usual spacing: sparse freeway polylines (two points 500 m
    // apart) stay whole, dense WOMD polylines split at their holes.
    let mut spacing: Vec<f32> = pts
        .windows(2)
        .map(|w| dist(w[0], w[1]))
        .filter(|d| *d >= 1e-4)
        .collect();
    spacing.sort_by(f32::total_cmp);
    let usual = spacing.get(spacing.len() / 2).copied().unwrap_or(0.0);
    let split_at = cfg.max_point_gap.max(GAP_RATIO * usual);
    let mut piece: Vec<[f32; 2]> = Vec::new();
    for &p in pts {
        if let Some(&last) = piece.last() {
            let d = dist(last, p);
            if d < 1e-4 {
                continue;
            }
            if d > split_at {
                push_piece(out, &piece, kind, feature, cfg);
                piece.clear();
            }
        }
        piece.push(p);
    }
    push_piece(out, &piece, kind, feature, cfg);
}

fn push_piece(
    out: &mut MapTokens,
    piece: &[[f32; 2]],
    kind: MapTokenKind,
    feature: usize,
    cfg: &MapTokenConfig,
) {
    if piece.len() < 2 || cfg.segment_length.is_nan() || cfg.segment_length <= 0.0 {
        return;
    }
    let mut arc = Vec::with_capacity(piece.len());
    let mut s = 0.0f32;
    arc.push(0.0);
    for w in piece.windows(2) {
        s += dist(w[0], w[1]);
        arc.push(s);
    }
    let total = s;
    let seg = cfg.segment_length;
    let full = ((total + 1e-4) / seg).floor() as usize;
    let mut spans: Vec<(f32, f32)> = (0..full)
        .map(|i| (i as f32 * seg, ((i + 1) as f32 * seg).min(total)))
        .collect();
    let tail_start = full as f32 * seg;
    if total - tail_start >= cfg.min_tail_length.max(1e-3) {
        spans.push((tail_start, total));
    }
    let points = cfg.points_per_segment.max(2);
    for (a, b) in spans {
        let start = point_at(piece, &arc, a);
        let ahead = point_at(piece, &arc, (a + cfg.heading_lookahead.max(1e-3)).min(b));
        let heading = (ahead[1] - start[1]).atan2(ahead[0] - start[0]);
        let (sn, cs) = heading.sin_cos();
        let shape = (0..points)
            .map(|i| {
                let p = point_at(piece, &arc, a + (b - a) * i as f32 / (points - 1) as f32);
                let (dx, dy) = (p[0] - start[0], p[1] - start[1]);
                [cs * dx + sn * dy, -sn * dx + cs * dy]
            })
            .collect();
        out.position.push(start);
        out.heading.push(heading);
        out.kind.push(kind as u8);
        out.shape.push(shape);
        out.feature_index.push(feature);
    }
}

/// The point at arc length `s` along the piece (linear between vertices).
fn point_at(piece: &[[f32; 2]], arc: &[f32], s: f32) -> [f32; 2] {
    let i = arc.partition_point(|&a| a <= s).clamp(1, piece.len() - 1);
    let (a0, a1) = (arc[i - 1], arc[i]);
    let f = if a1 > a0 {
        ((s - a0) / (a1 - a0)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (p, q) = (piece[i - 1], piece[i]);
    [p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1])]
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Lane, MapFeature, RoadEdge, RoadLine, StopSign};
    use glam::DVec3;

    fn scenario_with(features: Vec<MapFeatureKind>) -> Scenario {
        let mut sc = crate::tokenizer::synthetic::freeway_scenario(1, 0, (30.0, 30.0));
        sc.map_features = features
            .into_iter()
            .enumerate()
            .map(|(i, kind)| MapFeature { id: i as i64, kind })
            .collect();
        sc
    }

    #[test]
    fn straight_23_m_polyline_gives_five_segments() {
        let h = 30f64.to_radians();
        let (s, c) = h.sin_cos();
        let pts = vec![
            DVec3::new(1.0, 2.0, 0.0),
            DVec3::new(1.0 + 23.0 * c, 2.0 + 23.0 * s, 0.0),
        ];
        let sc = scenario_with(vec![
            MapFeatureKind::StopSign(StopSign {
                lanes: vec![],
                position: Some(DVec3::ZERO),
            }),
            MapFeatureKind::Lane(Lane::new(LaneType::Freeway, pts.clone())),
            MapFeatureKind::RoadLine(RoadLine {
                line_type: Some(RoadLineType::BrokenSingleWhite),
                polyline: pts.clone(),
            }),
            MapFeatureKind::RoadLine(RoadLine {
                line_type: Some(RoadLineType::SolidSingleYellow),
                polyline: pts.clone(),
            }),
            MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: None,
                polyline: pts,
            }),
        ]);
        let m = tokenize_map(&sc, &MapTokenConfig::default());
        assert_eq!(m.len(), 4 * 5);
        let kinds: Vec<u8> = m.kind.iter().step_by(5).copied().collect();
        let expect = [
            MapTokenKind::LaneFreeway,
            MapTokenKind::RoadLineBroken,
            MapTokenKind::RoadLineSolid,
            MapTokenKind::RoadEdge,
        ];
        assert_eq!(kinds, expect.map(|k| k as u8));
        assert_eq!(m.feature_index[..5], [1; 5]);
        for i in 0..5 {
            assert!((m.heading[i] as f64 - h).abs() < 1e-5);
            let along = 5.0 * i as f64;
            assert!((m.position[i][0] as f64 - (1.0 + along * c)).abs() < 1e-4);
            assert!((m.position[i][1] as f64 - (2.0 + along * s)).abs() < 1e-4);
        }
        let close = |a: &[[f32; 2]], b: &[[f32; 2]]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(p, q)| (p[0] - q[0]).abs() < 1e-4 && (p[1] - q[1]).abs() < 1e-4)
        };
        assert!(
            close(&m.shape[0], &[[0.0, 0.0], [2.5, 0.0], [5.0, 0.0]]),
            "{:?}",
            m.shape[0]
        );
        assert!(
            close(&m.shape[4], &[[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]]),
            "{:?}",
            m.shape[4]
        );
    }

    #[test]
    fn gaps_split_polylines_and_polygons_give_edges() {
        // Dense points every 0.5 m on 0..=5 and 20..=24.5 (a 15 m hole), one duplicate point.
        let mut pts: Vec<DVec3> = (0..=10)
            .map(|i| DVec3::new(0.5 * i as f64, 0.0, 0.0))
            .collect();
        pts.push(DVec3::new(5.0, 0.0, 0.0));
        pts.extend((0..=9).map(|i| DVec3::new(20.0 + 0.5 * i as f64, 0.0, 0.0)));
        let cw = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(4.0, 0.0, 0.0),
            DVec3::new(4.0, 3.0, 0.0),
            DVec3::new(0.0, 3.0, 0.0),
        ];
        let sc = scenario_with(vec![
            MapFeatureKind::Lane(Lane::new(LaneType::SurfaceStreet, pts)),
            MapFeatureKind::Crosswalk(cw),
        ]);
        let cfg = MapTokenConfig::default();
        let m = tokenize_map(&sc, &cfg);
        // Lane: 5 m piece → 1 segment; 4.5 m piece → 1 tail segment. Crosswalk: 4 edges.
        assert_eq!(m.len(), 6);
        assert_eq!(m.kind[..2], [MapTokenKind::LaneSurface as u8; 2]);
        assert_eq!(m.position[1], [20.0, 0.0]);
        assert_eq!(m.kind[2..], [MapTokenKind::Crosswalk as u8; 4]);
        let headings: Vec<f32> = m.heading[2..].to_vec();
        let expect = [
            0.0,
            90f32.to_radians(),
            180f32.to_radians(),
            -90f32.to_radians(),
        ];
        for (h, e) in headings.iter().zip(expect) {
            assert!(
                crate::geometry::wrap_angle(h - e).abs() < 1e-5,
                "{headings:?}"
            );
        }
        assert!(
            MapTokenKind::from_u8(8) == Some(MapTokenKind::Other)
                && MapTokenKind::from_u8(9).is_none()
        );
    }

    #[test]
    fn womd_fixture_map_tokenizes_with_sensible_counts() {
        let Some(scenarios) = crate::tokenizer::womd_fixture() else {
            return;
        };
        let sc = &scenarios[0];
        let m = tokenize_map(sc, &MapTokenConfig::default());
        // Total polyline length (polygons closed) bounds the count.
        let mut total = 0f64;
        let mut polylines = 0usize;
        for f in &sc.map_features {
            if MapTokenKind::of(&f.kind).is_none() {
                continue;
            }
            let pts = f.kind.points();
            let closed = matches!(
                f.kind,
                MapFeatureKind::Crosswalk(_)
                    | MapFeatureKind::SpeedBump(_)
                    | MapFeatureKind::Driveway(_)
            );
            let n = pts.len();
            let edges = if closed { n } else { n.saturating_sub(1) };
            polylines += if closed { n } else { 1 };
            total += (0..edges)
                .map(|i| pts[i].truncate().distance(pts[(i + 1) % n].truncate()))
                .sum::<f64>();
        }
        let lower = (total / 5.0 * 0.8) as usize;
        let upper = (total / 5.0) as usize + polylines;
        eprintln!(
            "map tokens {} (length {total:.0} m, {polylines} polylines)",
            m.len()
        );
        assert!(
            m.len() >= lower && m.len() <= upper,
            "{} not in {lower}..={upper}",
            m.len()
        );
        let by_kind = |k: MapTokenKind| m.kind.iter().filter(|v| **v == k as u8).count();
        assert!(by_kind(MapTokenKind::LaneSurface) > 100);
        assert!(by_kind(MapTokenKind::RoadEdge) > 10);
        for (i, shape) in m.shape.iter().enumerate() {
            assert_eq!(shape.len(), 3);
            assert_eq!(shape[0], [0.0, 0.0]);
            let end = shape[2];
            assert!(end[0].hypot(end[1]) <= 5.0 + 1e-3, "segment {i}: {shape:?}");
            assert!(m.heading[i].is_finite());
        }
    }
}
