//! Map polylines → 5 m map tokens (smart.md §3.1): pieces are broken at point gaps, cut by arc
//! length into segments of `segment_length` plus one shorter tail segment, and each segment is
//! stored as its start pose and its points in that pose's frame.

use crate::scenario::{LaneType, MapFeatureKind, RoadLineType, Scenario};
use serde::{Deserialize, Serialize};

/// Settings of [`tokenize_map`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MapTokenConfig {
    /// Segment length along the polyline, metres (SMART: 5).
    pub segment_length: f32,
    /// Points per segment, evenly spaced by arc length, start and end included (SMART: 3).
    pub points_per_segment: usize,
    /// Consecutive points farther apart than this split the polyline, metres (SMART: 3).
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
    let mut piece: Vec<[f32; 2]> = Vec::new();
    for &p in pts {
        if let Some(&last) = piece.last() {
            let d = dist(last, p);
            if d < 1e-4 {
                continue;
            }
            if d > cfg.max_point_gap {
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
    if piece.len() < 2 || !(cfg.segment_length > 0.0) {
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
