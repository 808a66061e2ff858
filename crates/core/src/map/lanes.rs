//! Lane-centre projection: nearest lane to a point, arc length along it, lateral offset, lane
//! heading, and travel along successor lanes (`exit_lanes`). A uniform grid over segment samples
//! is built once per map, so a query touches only nearby segments.

use crate::geometry::{project_on_segment, wrap_angle_incl_pi};
use crate::scenario::{Lane, LaneType, MapFeatureKind, Scenario};
use glam::{DVec2, DVec3};
use rustc_hash::FxHashMap;

const MPH_TO_MPS: f64 = 0.44704;

/// One lane centre line, prepared for projection.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneGeometry {
    /// Map feature id.
    pub id: i64,
    pub lane_type: Option<LaneType>,
    /// Speed limit, m/s (converted from the map's mph).
    pub speed_limit: Option<f64>,
    /// Polyline points (consecutive duplicates removed), metres.
    pub points: Vec<DVec2>,
    pub z: Vec<f64>,
    /// Arc length at each point, m (`cum[0] = 0`).
    pub cum: Vec<f64>,
    /// Indices (into [`LaneIndex::lanes`]) of successor lanes.
    pub exits: Vec<usize>,
}

impl LaneGeometry {
    /// Arc length of the whole lane, m.
    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap_or(&0.0)
    }

    fn segments(&self) -> usize {
        self.points.len() - 1
    }

    fn segment_heading(&self, i: usize) -> f64 {
        let d = self.points[i + 1] - self.points[i];
        d.y.atan2(d.x)
    }

    /// Segment containing arc length `s` (first or last segment outside the lane).
    fn segment_at(&self, s: f64) -> usize {
        let i = self.cum.partition_point(|&c| c <= s);
        i.saturating_sub(1).min(self.segments() - 1)
    }

    /// Centre point, z and heading at arc length `s`; beyond the ends the end segments are
    /// extended straight. Heading blends linearly between segment midpoints, so it is continuous.
    pub fn sample(&self, s: f64) -> (DVec2, f64, f64) {
        let i = self.segment_at(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = self.cum[i + 1] - self.cum[i];
        let f = (s - self.cum[i]) / len;
        let p = a + (b - a) * f;
        let z = self.z[i] + (self.z[i + 1] - self.z[i]) * f.clamp(0.0, 1.0);
        let h = self.segment_heading(i);
        let heading = if f < 0.5 && i > 0 {
            let prev = self.cum[i] - self.cum[i - 1];
            let w = (0.5 - f) * len / (0.5 * (len + prev));
            blend(h, self.segment_heading(i - 1), w)
        } else if f > 0.5 && i + 1 < self.segments() {
            let next = self.cum[i + 2] - self.cum[i + 1];
            let w = (f - 0.5) * len / (0.5 * (len + next));
            blend(h, self.segment_heading(i + 1), w)
        } else {
            h
        };
        (p, z, heading)
    }

    /// Projection of `p` onto segment `i`: (arc length, lateral offset (left +), distance).
    fn project_segment(&self, i: usize, p: DVec2) -> (f64, f64, f64) {
        let (a, b) = (self.points[i], self.points[i + 1]);
        let d = b - a;
        let (t, foot) = project_on_segment(p, a, d);
        let tc = t.clamp(0.0, 1.0);
        let distance = (p - foot).length();
        let len = d.length_squared().sqrt();
        let lateral = d.perp_dot(p - a) / len;
        // Before the first / after the last point, arc length runs on along the extension.
        let t_s = if (i == 0 && t < 0.0) || (i + 1 == self.segments() && t > 1.0) {
            t
        } else {
            tc
        };
        (self.cum[i] + t_s * len, lateral, distance)
    }
}

/// Rotates `from` towards `to` by fraction `w` along the shorter arc.
fn blend(from: f64, to: f64, w: f64) -> f64 {
    from + w * wrap_angle_incl_pi(to - from)
}

/// Where a point lies relative to a lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneProjection {
    /// Index into [`LaneIndex::lanes`].
    pub lane: usize,
    /// Arc length of the foot point, m (negative before the lane start, > length after its end).
    pub s: f64,
    /// Signed offset from the centre line, m (left of the driving direction positive).
    pub lateral: f64,
    /// Lane heading at `s`, radians.
    pub heading: f64,
    /// Euclidean distance to the centre line, m.
    pub distance: f64,
}

/// All lanes of a map with a spatial grid for nearest-lane queries.
#[derive(Debug, Clone)]
pub struct LaneIndex {
    lanes: Vec<LaneGeometry>,
    by_id: FxHashMap<i64, usize>,
    cell: f64,
    /// Cell → (lane, segment) pairs whose samples fall in the cell.
    grid: FxHashMap<(i64, i64), Vec<(u32, u32)>>,
}

impl LaneIndex {
    /// Index of every lane (with at least two distinct points) of a scenario's map.
    pub fn from_scenario(scenario: &Scenario) -> Self {
        Self::from_lanes(scenario.map_features.iter().filter_map(|f| match &f.kind {
            MapFeatureKind::Lane(l) => Some((f.id, l)),
            _ => None,
        }))
    }

    /// Index of the given `(feature id, lane)` pairs.
    pub fn from_lanes<'a>(lanes: impl IntoIterator<Item = (i64, &'a Lane)>) -> Self {
        let mut geoms = Vec::new();
        let mut exit_ids = Vec::new();
        for (id, lane) in lanes {
            let mut points: Vec<DVec2> = Vec::with_capacity(lane.polyline.len());
            let mut z = Vec::with_capacity(lane.polyline.len());
            for p in &lane.polyline {
                if !(p.x.is_finite() && p.y.is_finite()) {
                    continue;
                }
                if points
                    .last()
                    .is_some_and(|q| q.distance_squared(p.truncate()) < 1e-12)
                {
                    continue;
                }
                points.push(p.truncate());
                z.push(if p.z.is_finite() { p.z } else { 0.0 });
            }
            if points.len() < 2 {
                continue;
            }
            let mut cum = vec![0.0];
            for w in points.windows(2) {
                cum.push(cum.last().unwrap_or(&0.0) + w[0].distance(w[1]));
            }
            geoms.push(LaneGeometry {
                id,
                lane_type: lane.lane_type,
                speed_limit: lane
                    .speed_limit_mph
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .map(|v| v * MPH_TO_MPS),
                points,
                z,
                cum,
                exits: vec![],
            });
            exit_ids.push(lane.exit_lanes.clone());
        }
        let by_id: FxHashMap<i64, usize> =
            geoms.iter().enumerate().map(|(i, g)| (g.id, i)).collect();
        for (g, exits) in geoms.iter_mut().zip(exit_ids) {
            g.exits = exits.iter().filter_map(|e| by_id.get(e).copied()).collect();
        }
        let cell = 8.0;
        let mut grid: FxHashMap<(i64, i64), Vec<(u32, u32)>> = FxHashMap::default();
        for (li, g) in geoms.iter().enumerate() {
            for si in 0..g.segments() {
                let (a, b) = (g.points[si], g.points[si + 1]);
                let samples = ((a.distance(b) / (0.5 * cell)).ceil() as usize).max(1);
                let mut last = None;
                for k in 0..=samples {
                    let p = a + (b - a) * (k as f64 / samples as f64);
                    let key = cell_of(p, cell);
                    if last != Some(key) {
                        let v = grid.entry(key).or_default();
                        if v.last() != Some(&(li as u32, si as u32)) {
                            v.push((li as u32, si as u32));
                        }
                        last = Some(key);
                    }
                }
            }
        }
        LaneIndex {
            lanes: geoms,
            by_id,
            cell,
            grid,
        }
    }

    /// The indexed lanes.
    pub fn lanes(&self) -> &[LaneGeometry] {
        &self.lanes
    }

    /// Index of the lane with this map feature id.
    pub fn lane_by_id(&self, id: i64) -> Option<usize> {
        self.by_id.get(&id).copied()
    }

    /// Nearest lane centre within `radius` metres of `p`.
    pub fn project(&self, p: DVec2, radius: f64) -> Option<LaneProjection> {
        self.project_filtered(p, None, radius, |_| true)
    }

    /// Nearest lane within `radius` whose direction at the foot point is within
    /// `max_heading_diff` radians of `heading` (when given) and that `accept` admits.
    pub fn project_filtered(
        &self,
        p: DVec2,
        heading: Option<(f64, f64)>,
        radius: f64,
        accept: impl Fn(&LaneGeometry) -> bool,
    ) -> Option<LaneProjection> {
        let reach = radius + 0.5 * self.cell;
        let (lo, hi) = (
            cell_of(p - DVec2::splat(reach), self.cell),
            cell_of(p + DVec2::splat(reach), self.cell),
        );
        let mut best: Option<(f64, usize, usize)> = None;
        for cx in lo.0..=hi.0 {
            for cy in lo.1..=hi.1 {
                let Some(list) = self.grid.get(&(cx, cy)) else {
                    continue;
                };
                for &(li, si) in list {
                    let (li, si) = (li as usize, si as usize);
                    let g = &self.lanes[li];
                    let (_, _, d) = g.project_segment(si, p);
                    if d > radius || best.is_some_and(|b| d >= b.0) || !accept(g) {
                        continue;
                    }
                    if let Some((h, max)) = heading
                        && wrap_angle_incl_pi(g.segment_heading(si) - h).abs() > max
                    {
                        continue;
                    }
                    best = Some((d, li, si));
                }
            }
        }
        let (distance, lane, si) = best?;
        let (s, lateral, _) = self.lanes[lane].project_segment(si, p);
        Some(LaneProjection {
            lane,
            s,
            lateral,
            heading: self.lanes[lane].sample(s).2,
            distance,
        })
    }

    /// The successor of `lane` that turns least from its end heading (straight on first).
    pub fn straightest_exit(&self, lane: usize) -> Option<usize> {
        let g = &self.lanes[lane];
        let end = g.segment_heading(g.segments() - 1);
        g.exits.iter().copied().min_by(|&a, &b| {
            let ha = wrap_angle_incl_pi(self.lanes[a].segment_heading(0) - end).abs();
            let hb = wrap_angle_incl_pi(self.lanes[b].segment_heading(0) - end).abs();
            ha.total_cmp(&hb)
        })
    }

    /// Moves arc position `(lane, s)` onto successor lanes while it lies past its lane's end.
    pub fn normalize(&self, mut lane: usize, mut s: f64) -> (usize, f64) {
        // A bounded walk: map cycles of zero-length lanes cannot loop forever.
        for _ in 0..64 {
            let len = self.lanes[lane].length();
            if s <= len {
                break;
            }
            match self.straightest_exit(lane) {
                Some(next) => {
                    s -= len;
                    lane = next;
                }
                None => break,
            }
        }
        (lane, s)
    }

    /// World pose at `(lane, s)` with a lateral offset: (position with lane z, lane heading).
    pub fn pose_at(&self, lane: usize, s: f64, lateral: f64) -> (DVec3, f64) {
        let (p, z, heading) = self.lanes[lane].sample(s);
        let normal = DVec2::new(-heading.sin(), heading.cos());
        let q = p + normal * lateral;
        (DVec3::new(q.x, q.y, z), heading)
    }
}

fn cell_of(p: DVec2, cell: f64) -> (i64, i64) {
    ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lane(points: &[(f64, f64)], exits: Vec<i64>) -> Lane {
        let mut l = Lane::new(
            LaneType::SurfaceStreet,
            points.iter().map(|&(x, y)| DVec3::new(x, y, 1.0)).collect(),
        );
        l.exit_lanes = exits;
        l.speed_limit_mph = Some(25.0);
        l
    }

    fn index() -> LaneIndex {
        // 1: east along y = 0 for 100 m; 2: continues east; 3: turns north; 4: west at y = 10.
        let l1 = lane(&[(0.0, 0.0), (50.0, 0.0), (100.0, 0.0)], vec![3, 2]);
        let l2 = lane(&[(100.0, 0.0), (200.0, 0.0)], vec![]);
        let l3 = lane(&[(100.0, 0.0), (110.0, 10.0), (110.0, 60.0)], vec![]);
        let l4 = lane(&[(200.0, 10.0), (0.0, 10.0)], vec![]);
        LaneIndex::from_lanes([(1, &l1), (2, &l2), (3, &l3), (4, &l4)])
    }

    #[test]
    fn projects_onto_nearest_lane_with_arc_length_and_side() {
        let idx = index();
        let p = idx.project(DVec2::new(30.0, 1.5), 5.0).unwrap();
        assert_eq!(idx.lanes()[p.lane].id, 1);
        assert!((p.s - 30.0).abs() < 1e-12 && (p.lateral - 1.5).abs() < 1e-12);
        assert!(p.heading.abs() < 1e-12);
        assert!((idx.lanes()[p.lane].speed_limit.unwrap() - 11.176).abs() < 1e-9);
        // West-bound lane: its left is south, so a point at y = 8.5 is 1.5 m to its left.
        let q = idx.project(DVec2::new(150.0, 8.5), 5.0).unwrap();
        assert_eq!(idx.lanes()[q.lane].id, 4);
        assert!((q.s - 50.0).abs() < 1e-12 && (q.lateral - 1.5).abs() < 1e-12);
        assert!((q.heading.abs() - std::f64::consts::PI).abs() < 1e-12);
        assert!(idx.project(DVec2::new(50.0, 40.0), 5.0).is_none());
    }

    #[test]
    fn heading_filter_picks_the_lane_going_our_way() {
        let idx = index();
        let p = DVec2::new(120.0, 5.5);
        let east = idx
            .project_filtered(p, Some((0.0, 0.8)), 6.0, |_| true)
            .unwrap();
        let west = idx
            .project_filtered(p, Some((std::f64::consts::PI, 0.8)), 6.0, |_| true)
            .unwrap();
        assert_eq!(idx.lanes()[east.lane].id, 2);
        assert_eq!(idx.lanes()[west.lane].id, 4);
    }

    #[test]
    fn pose_round_trips_and_follows_the_straightest_exit() {
        let idx = index();
        let l1 = idx.lane_by_id(1).unwrap();
        let (pos, h) = idx.pose_at(l1, 20.0, -2.0);
        assert!((pos - DVec3::new(20.0, -2.0, 1.0)).length() < 1e-12 && h.abs() < 1e-12);
        let (lane, s) = idx.normalize(l1, 130.0);
        assert_eq!(idx.lanes()[lane].id, 2, "straight on, not the turn");
        assert!((s - 30.0).abs() < 1e-12);
        let (pos, _) = idx.pose_at(lane, s, 0.0);
        assert!((pos - DVec3::new(130.0, 0.0, 1.0)).length() < 1e-12);
        // Past a dead end the lane is extended straight.
        let l2 = idx.lane_by_id(2).unwrap();
        assert_eq!(idx.normalize(l2, 150.0), (l2, 150.0));
        let (pos, _) = idx.pose_at(l2, 150.0, 0.0);
        assert!((pos.x - 250.0).abs() < 1e-9);
        // Heading turns continuously through a bend.
        let l3 = idx.lane_by_id(3).unwrap();
        let d = idx.lanes()[l3].cum[1];
        let hs: Vec<f64> = (0..=20)
            .map(|k| idx.lanes()[l3].sample(d - 5.0 + k as f64 * 0.5).2)
            .collect();
        for w in hs.windows(2) {
            assert!(
                (w[1] - w[0]).abs() < 0.1,
                "heading jumps {} → {}",
                w[0],
                w[1]
            );
        }
    }

    #[test]
    fn long_diagonal_segments_are_found_anywhere_along_them() {
        let l = lane(&[(0.0, 0.0), (3000.0, 3000.0)], vec![]);
        let idx = LaneIndex::from_lanes([(9, &l)]);
        let p = idx.project(DVec2::new(1500.0, 1501.0), 2.0).unwrap();
        assert!((p.s - 1500.5 * 2f64.sqrt()).abs() < 1e-9);
        assert!((p.lateral - 0.5f64.sqrt()).abs() < 1e-9);
    }
}
