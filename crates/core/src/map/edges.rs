//! Signed distance to road edges (WOSAC convention: the road lies left of each edge polyline,
//! distances are negative on the road), with a uniform grid for fast nearest-segment queries.

use crate::geometry::project_on_segment;
use crate::scenario::{MapFeature, MapFeatureKind};
use glam::{DVec2, DVec3};
use rustc_hash::FxHashMap;

#[derive(Debug, Clone, Copy)]
struct Segment {
    a: DVec2,
    b: DVec2,
    /// Direction of the previous segment of the same polyline, if any.
    prev: Option<DVec2>,
    /// Direction of the next segment of the same polyline, if any.
    next: Option<DVec2>,
    /// Arc length of the polyline at `a`.
    arc: f64,
}

/// Where a point lies relative to the nearest polyline of an [`EdgeIndex`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length along that polyline of the nearest point, metres.
    pub s: f64,
    /// Signed offset, positive on the polyline's left (the opposite sign of the distance).
    pub d: f64,
    /// Unit direction of the nearest segment.
    pub direction: DVec2,
}

/// Road-edge segments bucketed on a square grid.
#[derive(Debug, Clone)]
pub struct EdgeIndex {
    segments: Vec<Segment>,
    /// Segments per cell (Fx-hashed: the default SipHash took as long as the distances).
    grid: FxHashMap<(i64, i64), Vec<u32>>,
    cell: f64,
}

/// Left normal of a direction.
fn left(u: DVec2) -> DVec2 {
    DVec2::new(-u.y, u.x)
}

impl EdgeIndex {
    /// Index of the road edges among `features`.
    pub fn from_features(features: &[MapFeature]) -> Self {
        Self::from_polylines(features.iter().filter_map(|f| match &f.kind {
            MapFeatureKind::RoadEdge(e) => Some(e.polyline.as_slice()),
            _ => None,
        }))
    }

    /// Index of arbitrary polylines (each with the road on its left).
    pub fn from_polylines<'a>(polylines: impl IntoIterator<Item = &'a [DVec3]>) -> Self {
        let mut segments = Vec::new();
        for poly in polylines {
            let pts: Vec<DVec2> = poly.iter().map(|p| p.truncate()).collect();
            let pts: Vec<DVec2> = pts
                .iter()
                .enumerate()
                .filter(|(i, p)| *i == 0 || (**p - pts[i - 1]).length_squared() > 1e-18)
                .map(|(_, p)| *p)
                .collect();
            let dirs: Vec<DVec2> = pts.windows(2).map(|w| (w[1] - w[0]).normalize()).collect();
            let mut arc = 0.0;
            for (i, w) in pts.windows(2).enumerate() {
                segments.push(Segment {
                    a: w[0],
                    b: w[1],
                    prev: i.checked_sub(1).map(|j| dirs[j]),
                    next: dirs.get(i + 1).copied(),
                    arc,
                });
                arc += (w[1] - w[0]).length();
            }
        }
        let cell = 25.0;
        let mut grid: FxHashMap<(i64, i64), Vec<u32>> = FxHashMap::default();
        for (i, s) in segments.iter().enumerate() {
            let lo = s.a.min(s.b);
            let hi = s.a.max(s.b);
            for cx in (lo.x / cell).floor() as i64..=(hi.x / cell).floor() as i64 {
                for cy in (lo.y / cell).floor() as i64..=(hi.y / cell).floor() as i64 {
                    grid.entry((cx, cy)).or_default().push(i as u32);
                }
            }
        }
        EdgeIndex {
            segments,
            grid,
            cell,
        }
    }

    /// Whether there are no edges.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// Distance from `p` to segment `s` (the first value of [`Self::signed_t`], without the
    /// side test the nearest-segment search does not need).
    fn distance(s: &Segment, p: DVec2) -> f64 {
        let (_, q) = project_on_segment(p, s.a, s.b - s.a);
        (p - q).length()
    }

    fn signed(&self, s: &Segment, p: DVec2) -> (f64, f64) {
        let (dist, signed, _) = self.signed_t(s, p);
        (dist, signed)
    }

    fn signed_t(&self, s: &Segment, p: DVec2) -> (f64, f64, f64) {
        let ab = s.b - s.a;
        let (t, q) = project_on_segment(p, s.a, ab);
        let t = t.clamp(0.0, 1.0);
        let dist = (p - q).length();
        let u = ab / ab.length();
        // At a vertex shared with a neighbouring segment, use the pseudo-normal (sum of both
        // left normals) so the sign is right on both sides of a corner.
        let normal = match (t, s.prev, s.next) {
            (t, Some(pu), _) if t <= 0.0 => left(pu) + left(u),
            (t, _, Some(nu)) if t >= 1.0 => left(u) + left(nu),
            _ => left(u),
        };
        let normal = if normal.length_squared() < 1e-12 {
            left(u)
        } else {
            normal
        };
        let side = (p - q).dot(normal);
        let side = if side.abs() < 1e-12 {
            ab.perp_dot(p - s.a)
        } else {
            side
        };
        (dist, if side > 0.0 { -dist } else { dist }, t)
    }

    /// Signed distance from `p` to the nearest edge: negative on the road (left of the
    /// edge), positive off it; `None` without edges.
    pub fn signed_distance(&self, p: DVec2) -> Option<f64> {
        self.nearest(p)
            .map(|(i, _)| self.signed(&self.segments[i], p).1)
    }

    /// Arc length, signed offset and direction of the nearest polyline point.
    pub fn project(&self, p: DVec2) -> Option<Projection> {
        let (i, _) = self.nearest(p)?;
        let seg = &self.segments[i];
        let (_, signed, t) = self.signed_t(seg, p);
        let len = (seg.b - seg.a).length();
        Some(Projection {
            s: seg.arc + t * len,
            d: -signed,
            direction: (seg.b - seg.a) / len,
        })
    }

    /// Index and distance of the nearest segment.
    fn nearest(&self, p: DVec2) -> Option<(usize, f64)> {
        if self.segments.is_empty() {
            return None;
        }
        let (cx, cy) = (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
        );
        let mut best: Option<(usize, f64)> = None;
        let max_ring = 40;
        for r in 0..=max_ring {
            for x in cx - r..=cx + r {
                for y in cy - r..=cy + r {
                    if (x - cx).abs() != r && (y - cy).abs() != r {
                        continue;
                    }
                    for &i in self.grid.get(&(x, y)).map_or(&[][..], |v| v.as_slice()) {
                        let dist = Self::distance(&self.segments[i as usize], p);
                        if best.is_none_or(|b| dist < b.1 - 1e-12) {
                            best = Some((i as usize, dist));
                        }
                    }
                }
            }
            if let Some(b) = best
                && b.1 <= r as f64 * self.cell
            {
                return Some(b);
            }
        }
        // Far from every edge: exhaustive search.
        self.segments
            .iter()
            .enumerate()
            .map(|(i, s)| (i, Self::distance(s, p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sign_follows_the_left_of_the_edge_including_corners() {
        // A square road traced counter-clockwise: the inside is on the left.
        let sq = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::new(10.0, 10.0, 0.0),
            DVec3::new(0.0, 10.0, 0.0),
            DVec3::new(0.0, 0.0, 0.0),
        ];
        let idx = EdgeIndex::from_polylines([&sq[..]]);
        assert!((idx.signed_distance(DVec2::new(5.0, 2.0)).unwrap() + 2.0).abs() < 1e-12);
        assert!((idx.signed_distance(DVec2::new(5.0, -3.0)).unwrap() - 3.0).abs() < 1e-12);
        // Outside a convex corner, diagonally: positive.
        let d = idx.signed_distance(DVec2::new(12.0, 12.0)).unwrap();
        assert!((d - 8f64.sqrt()).abs() < 1e-12);
        // Inside near a corner: negative.
        assert!(idx.signed_distance(DVec2::new(9.0, 9.5)).unwrap() < 0.0);
        // Far away (beyond the ring search) still works.
        assert!((idx.signed_distance(DVec2::new(5.0, -2005.0)).unwrap() - 2005.0).abs() < 1e-9);
        assert!(
            EdgeIndex::from_polylines(std::iter::empty())
                .signed_distance(DVec2::ZERO)
                .is_none()
        );
    }
}
