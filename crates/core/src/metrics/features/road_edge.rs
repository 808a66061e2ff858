//! Map features (docs/wosac.md §4.8): signed distance from each evaluated box to the road edge
//! (positive = off-road) and the off-road indication.

use super::grid::Grid;
use crate::error::{Error, Result};
use crate::geometry::segment_ratio_f32;
use crate::metrics::scene::SceneTensors;
use crate::scenario::{MapFeatureKind, Scenario};

/// A distance below this is on the road.
pub const OFFROAD_DISTANCE_THRESHOLD: f32 = 0.0;
/// Value for invalid (object, step) entries.
pub const INVALID_ROAD_EDGE_DISTANCE: f32 = -1e10;
/// Vertical stretch used only to choose the nearest segment.
const Z_STRETCH: f32 = 3.0;
/// Polylines whose ends are closer than this (squared, 3D) are cyclic.
const CYCLIC_THRESHOLD_SQ: f32 = 1.0;

/// All road-edge segments of a scenario with the neighbour links that decide the sign at
/// segment ends, and a grid for the nearest-segment search.
#[derive(Debug, Clone)]
pub struct RoadEdges {
    start: Vec<[f32; 3]>,
    end: Vec<[f32; 3]>,
    prev: Vec<Option<u32>>,
    next: Vec<Option<u32>>,
    grid: Grid,
}

fn sign(v: f32) -> f32 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

fn cross2(a: [f32; 2], b: [f32; 2]) -> f32 {
    a[0] * b[1] - a[1] * b[0]
}

impl RoadEdges {
    /// Collects every road-edge polyline with at least two points, in map order.
    pub fn new(scenario: &Scenario) -> Result<Self> {
        let polylines: Vec<Vec<[f32; 3]>> = scenario
            .map_features
            .iter()
            .filter_map(|f| match &f.kind {
                MapFeatureKind::RoadEdge(e) if e.polyline.len() >= 2 => Some(
                    e.polyline
                        .iter()
                        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                        .collect(),
                ),
                _ => None,
            })
            .collect();
        Self::from_polylines(&polylines).ok_or_else(|| {
            Error::invalid(
                format!("scenario {}", scenario.id),
                "has no road edges (distance to road edge is undefined)",
            )
        })
    }

    /// Builds the index from polylines (road on their left); `None` if there are none.
    pub fn from_polylines(polylines: &[Vec<[f32; 3]>]) -> Option<Self> {
        let longest = polylines.iter().map(Vec::len).max()?;
        let (mut start, mut end, mut prev, mut next) = (vec![], vec![], vec![], vec![]);
        for pl in polylines {
            let n = pl.len();
            let first = start.len() as u32;
            let last = first + (n - 2) as u32;
            let d: [f32; 3] = std::array::from_fn(|k| pl[0][k] - pl[n - 1][k]);
            // The reference pads polylines to the longest one; its cyclic wrap-around lookup
            // only reaches a real segment for polylines of that maximum length.
            let cyclic =
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < CYCLIC_THRESHOLD_SQ && n == longest;
            for k in 0..n - 1 {
                let idx = first + k as u32;
                start.push(pl[k]);
                end.push(pl[k + 1]);
                prev.push(if k > 0 {
                    Some(idx - 1)
                } else if cyclic {
                    Some(last)
                } else {
                    None
                });
                next.push(if idx < last {
                    Some(idx + 1)
                } else if cyclic {
                    Some(first)
                } else {
                    None
                });
            }
        }
        let boxes: Vec<[f32; 4]> = start
            .iter()
            .zip(&end)
            .map(|(s, e)| {
                [
                    s[0].min(e[0]),
                    s[1].min(e[1]),
                    s[0].max(e[0]),
                    s[1].max(e[1]),
                ]
            })
            .collect();
        let grid = Grid::new(&boxes, 4.0);
        Some(RoadEdges {
            start,
            end,
            prev,
            next,
            grid,
        })
    }

    fn dir(&self, k: usize) -> [f32; 2] {
        [
            self.end[k][0] - self.start[k][0],
            self.end[k][1] - self.start[k][1],
        ]
    }

    fn side(&self, k: usize, p: [f32; 3]) -> f32 {
        let ps = [p[0] - self.start[k][0], p[1] - self.start[k][1]];
        sign(cross2(ps, self.dir(k)))
    }

    /// Projection ratio, z-stretched distance and planar distance from `p` to segment `k`.
    fn project(&self, k: usize, p: [f32; 3]) -> (f32, f32, f32) {
        let (s, e) = (self.start[k], self.end[k]);
        let d = self.dir(k);
        let t = segment_ratio_f32([p[0] - s[0], p[1] - s[1]], d);
        let c = t.clamp(0.0, 1.0);
        let q: [f32; 3] = std::array::from_fn(|i| s[i] + c * (e[i] - s[i]));
        let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], (p[2] - q[2]) * Z_STRETCH);
        (
            t,
            (dx * dx + dy * dy + dz * dz).sqrt(),
            (dx * dx + dy * dy).sqrt(),
        )
    }

    /// Signed planar distance from a point to the road edge: positive on the right of the
    /// nearest segment (off the road), negative on its left.
    pub fn signed_distance(&self, p: [f32; 3]) -> f32 {
        let mut best = (f32::INFINITY, u32::MAX);
        self.grid.search(p[0], p[1], |k| {
            let (_, d3, _) = self.project(k as usize, p);
            if d3 < best.0 || (d3 == best.0 && k < best.1) {
                best = (d3, k);
            }
            best.0
        });
        let k = best.1 as usize;
        let (t, _, d2) = self.project(k, p);
        let n = self.side(k, p);
        let joined = |a: usize, b: usize, other: usize| {
            let convex = cross2(self.dir(a), self.dir(b)) > 0.0;
            let m = self.side(other, p);
            if convex { n.max(m) } else { n.min(m) }
        };
        let s = match (t < 0.0, t > 1.0, self.prev[k], self.next[k]) {
            (true, _, Some(pk), _) => joined(pk as usize, k, pk as usize),
            (_, true, _, Some(nk)) => joined(k, nk as usize, nk as usize),
            _ => n,
        };
        s * d2
    }
}

/// Distance to road edge per evaluated object and future step `[e · n_future + f]`: the
/// largest signed distance of the four bottom corners; `-1e10` where the object is invalid.
pub fn distance_to_road_edge(s: &SceneTensors, edges: &RoadEdges) -> Vec<f32> {
    let nf = s.n_future();
    let start = s.future_start();
    let mut out = vec![INVALID_ROAD_EDGE_DISTANCE; s.n_eval * nf];
    for e in 0..s.n_eval {
        let (hl, hw) = (s.length[e] / 2.0, s.width[e] / 2.0);
        for f in 0..nf {
            let i = s.at(e, start + f);
            if !s.valid[i] {
                continue;
            }
            let (sn, c) = s.heading[i].sin_cos();
            let z = s.z[i] - s.height[e] / 2.0;
            let mut best = f32::NEG_INFINITY;
            for (lx, ly) in [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)] {
                let corner = [c * lx - sn * ly + s.x[i], sn * lx + c * ly + s.y[i], z];
                best = best.max(edges.signed_distance(corner));
            }
            out[e * nf + f] = best;
        }
    }
    out
}

/// Off-road indication per entry: distance to road edge > 0.
pub fn offroad_per_step(distances: &[f32]) -> Vec<bool> {
    distances
        .iter()
        .map(|d| *d > OFFROAD_DISTANCE_THRESHOLD)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges(polylines: &[&[[f32; 2]]]) -> RoadEdges {
        let pls: Vec<Vec<[f32; 3]>> = polylines
            .iter()
            .map(|p| p.iter().map(|q| [q[0], q[1], 0.0]).collect())
            .collect();
        RoadEdges::from_polylines(&pls).unwrap()
    }

    #[test]
    fn signed_distance_hand_cases() {
        let up = edges(&[&[[0.0, 0.0], [0.0, 2.0]]]);
        assert!((up.signed_distance([-1.0, 1.0, 0.0]) + 1.0).abs() < 1e-6);
        assert!((up.signed_distance([2.0, 1.0, 0.0]) - 2.0).abs() < 1e-6);
        let right = edges(&[&[[0.0, 0.0], [2.0, 0.0]]]);
        assert!((right.signed_distance([0.0, 1.0, 0.0]).abs() - 1.0).abs() < 1e-6);
        assert!((right.signed_distance([3.0, -1.0, 0.0]).abs() - 2f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn corner_sign_uses_the_neighbour_segment() {
        // An L-shaped edge turning left (convex): road inside the turn on the left.
        let l = edges(&[&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]]);
        // Beyond the corner (outside): off-road from both segments.
        assert!(l.signed_distance([11.0, -1.0, 0.0]) > 0.0);
        // Inside the turn: on the road.
        assert!(l.signed_distance([9.0, 1.0, 0.0]) < 0.0);
        // A closed square (cyclic, counter-clockwise): inside is road, outside is not.
        let sq = edges(&[&[
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [0.0, 0.0],
        ]]);
        assert!(sq.signed_distance([-1.0, -1.0, 0.0]) > 0.0);
        assert!((sq.signed_distance([5.0, 4.0, 0.0]) + 4.0).abs() < 1e-6);
    }

    #[test]
    fn z_stretch_only_chooses_the_segment() {
        // Two parallel edges: one 2 m away in plane but 3 m higher, one 3 m away at the same
        // height. The z-stretched distance picks the level one; its planar distance is returned.
        let pls = vec![
            vec![[0.0, 2.0, 3.0], [10.0, 2.0, 3.0]],
            vec![[0.0, -3.0, 0.0], [10.0, -3.0, 0.0]],
        ];
        let e = RoadEdges::from_polylines(&pls).unwrap();
        assert!((e.signed_distance([5.0, 0.0, 0.0]) + 3.0).abs() < 1e-6);
    }

    #[test]
    fn box_across_a_road_edge_is_offroad() {
        use crate::scenario::ObjectType;
        // Edge along +x at y = 0, road above it. A 4×2 box centred at y = 0.5 pokes 0.5 m out.
        let e = edges(&[&[[-50.0, 0.0], [50.0, 0.0]]]);
        let s = SceneTensors {
            n_objects: 1,
            n_steps: 3,
            n_eval: 1,
            current_index: 0,
            ids: vec![1],
            object_type: vec![ObjectType::Vehicle],
            x: vec![0.0; 3],
            y: vec![5.0, 0.5, -3.0],
            z: vec![0.0; 3],
            heading: vec![0.0; 3],
            valid: vec![true, true, true],
            length: vec![4.0],
            width: vec![2.0],
            height: vec![1.5],
        };
        let d = distance_to_road_edge(&s, &e);
        assert!((d[0] - 0.5).abs() < 1e-6, "{d:?}");
        assert!((d[1] - 4.0).abs() < 1e-6);
        assert_eq!(offroad_per_step(&d), [true, true]);
        let mut on = s.clone();
        on.y = vec![5.0, 3.0, 3.0];
        let d = distance_to_road_edge(&on, &e);
        assert!((d[0] + 2.0).abs() < 1e-6);
        assert_eq!(offroad_per_step(&d), [false, false]);
        on.valid[2] = false;
        assert_eq!(
            distance_to_road_edge(&on, &e)[1],
            INVALID_ROAD_EDGE_DISTANCE
        );
    }
}
