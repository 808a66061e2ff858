//! Red-light violation (docs/wosac.md §4.9): a vehicle crossing the stop line of its current
//! surface-street lane while that lane's signal is STOP or ARROW_STOP.
//!
//! The reference's nearest-segment rule is reproduced on purpose: the "distance" is
//! `‖(P − S) + clamp(t, 0, 1)·(E − S)‖` (a plus sign), and lanes shorter than the longest one
//! keep one extra segment from their last point to the padding point (0, 0).

use super::grid::Grid;
use crate::geometry::segment_ratio_f32;
use crate::metrics::scene::SceneTensors;
use crate::scenario::{LaneType, MapFeatureKind, Scenario, SignalState};

/// Surface-street lanes as padded segments, with a grid over segment start points.
#[derive(Debug, Clone)]
struct Lanes {
    /// Per lane: its points followed by (0, 0) when shorter than the longest lane.
    points: Vec<Vec<[f32; 2]>>,
    /// Segments per lane in the padded layout (`M − 1`).
    stride: usize,
    ids: Vec<i64>,
    /// Flat segment index `lane · stride + k` of every valid segment, and the grid over them.
    segments: Vec<u32>,
    grid: Grid,
}

fn plus_distance(p: [f32; 2], s: [f32; 2], e: [f32; 2]) -> f32 {
    let d = [e[0] - s[0], e[1] - s[1]];
    let ps = [p[0] - s[0], p[1] - s[1]];
    let c = segment_ratio_f32(ps, d).clamp(0.0, 1.0);
    let v = [ps[0] + c * d[0], ps[1] + c * d[1]];
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

impl Lanes {
    fn new(scenario: &Scenario) -> Option<Lanes> {
        let mut pts = vec![];
        let mut ids = vec![];
        for f in &scenario.map_features {
            if let MapFeatureKind::Lane(l) = &f.kind
                && l.lane_type == Some(LaneType::SurfaceStreet)
                && l.polyline.len() >= 2
            {
                pts.push(
                    l.polyline
                        .iter()
                        .map(|p| [p.x as f32, p.y as f32])
                        .collect::<Vec<_>>(),
                );
                ids.push(f.id);
            }
        }
        let longest = pts.iter().map(Vec::len).max()?;
        let stride = longest - 1;
        let mut segments = vec![];
        let mut boxes = vec![];
        for (li, p) in pts.iter_mut().enumerate() {
            let n = p.len();
            if n < longest {
                p.push([0.0, 0.0]);
            }
            // Valid segments start at a real point: n of them if padded, n − 1 otherwise.
            for (k, q) in p.iter().enumerate().take(n.min(stride)) {
                segments.push((li * stride + k) as u32);
                boxes.push([q[0], q[1], q[0], q[1]]);
            }
        }
        let grid = Grid::new(&boxes, 4.0);
        Some(Lanes {
            points: pts,
            stride,
            ids,
            segments,
            grid,
        })
    }

    fn segment(&self, flat: u32) -> ([f32; 2], [f32; 2]) {
        let (l, k) = (flat as usize / self.stride, flat as usize % self.stride);
        (self.points[l][k], self.points[l][k + 1])
    }

    /// Lane index of the nearest valid segment (the start point lower-bounds the distance).
    fn current_lane(&self, p: [f32; 2]) -> usize {
        let mut best = (f32::INFINITY, u32::MAX);
        self.grid.search(p[0], p[1], |item| {
            let flat = self.segments[item as usize];
            let (s, e) = self.segment(flat);
            let d = plus_distance(p, s, e);
            if d < best.0 || (d == best.0 && flat < best.1) {
                best = (d, flat);
            }
            best.0
        });
        best.1 as usize / self.stride
    }

    /// Nearest valid segment of one lane to `p`: the stop line's "fence".
    fn fence(&self, lane: usize, p: [f32; 2]) -> ([f32; 2], [f32; 2]) {
        let pts = &self.points[lane];
        let n_valid = pts.len().min(self.stride + 1) - 1;
        let mut best = (f32::INFINITY, 0);
        for k in 0..n_valid {
            let d = plus_distance(p, pts[k], pts[k + 1]);
            if d < best.0 {
                best = (d, k);
            }
        }
        (pts[best.1], pts[best.1 + 1])
    }
}

fn ratio(p: [f32; 2], s: [f32; 2], d: [f32; 2]) -> f32 {
    segment_ratio_f32([p[0] - s[0], p[1] - s[1]], d)
}

/// One signalised lane over all steps.
#[derive(Debug, Clone)]
struct Signal {
    lane: usize,
    /// Per step: whether the state is red (STOP or ARROW_STOP).
    red: Vec<bool>,
    /// Per step: fence start, fence direction and the stop point's ratio along it.
    fence: Vec<([f32; 2], [f32; 2], f32)>,
}

/// Everything about the scenario's lanes and signals that does not depend on a rollout.
#[derive(Debug, Clone)]
pub struct TrafficLights {
    lanes: Option<Lanes>,
    signals: Vec<Signal>,
}

impl TrafficLights {
    pub fn new(scenario: &Scenario) -> TrafficLights {
        let none = TrafficLights {
            lanes: None,
            signals: vec![],
        };
        let Some(lanes) = Lanes::new(scenario) else {
            return none;
        };
        let n_steps = scenario.num_steps();
        let states = &scenario.dynamic_map_states;
        let mut lane_ids: Vec<i64> = vec![];
        for step in states {
            for s in step {
                if !lane_ids.contains(&s.lane) {
                    lane_ids.push(s.lane);
                }
            }
        }
        let mut signals = vec![];
        for id in lane_ids {
            // Signals whose lane is not a surface-street lane never count.
            let Some(lane) = lanes.ids.iter().position(|l| *l == id) else {
                continue;
            };
            let mut red = vec![false; n_steps];
            let mut fence = Vec::with_capacity(n_steps);
            for (t, r) in red.iter_mut().enumerate() {
                let sig = states
                    .get(t)
                    .and_then(|st| st.iter().find(|s| s.lane == id));
                *r = sig
                    .is_some_and(|s| matches!(s.state, SignalState::Stop | SignalState::ArrowStop));
                // An absent signal has stop point (0, 0), as in the reference's dense tensors.
                let stop = sig
                    .and_then(|s| s.stop_point)
                    .map_or([0.0, 0.0], |p| [p.x as f32, p.y as f32]);
                let (s, e) = lanes.fence(lane, stop);
                let d = [e[0] - s[0], e[1] - s[1]];
                fence.push((s, d, ratio(stop, s, d)));
            }
            signals.push(Signal { lane, red, fence });
        }
        TrafficLights {
            lanes: Some(lanes),
            signals,
        }
    }

    /// Violation per evaluated object and future step `[e · n_future + f]`.
    pub fn violations(&self, s: &SceneTensors) -> Vec<bool> {
        let nf = s.n_future();
        let start = s.future_start();
        let mut out = vec![false; s.n_eval * nf];
        let Some(lanes) = &self.lanes else {
            return out;
        };
        if self.signals.is_empty() {
            return out;
        }
        for e in 0..s.n_eval {
            for f in 0..nf {
                let t = start + f;
                let i = s.at(e, t);
                if !s.valid[i] || !self.signals.iter().any(|g| g.red.get(t) == Some(&true)) {
                    continue;
                }
                let p = [s.x[i], s.y[i]];
                let prev = [s.x[i - 1], s.y[i - 1]];
                let lane = lanes.current_lane(p);
                out[e * nf + f] = self.signals.iter().any(|g| {
                    if g.lane != lane || !g.red.get(t).copied().unwrap_or(false) {
                        return false;
                    }
                    let (s0, d0, stop0) = g.fence[t - 1];
                    let (s1, d1, stop1) = g.fence[t];
                    ratio(prev, s0, d0) < stop0 && ratio(p, s1, d1) > stop1
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Lane, MapFeature, ObjectState, ObjectType, Track, TrafficSignal};
    use glam::{DVec3, Vec3};

    /// A straight eastbound lane with a stop line at x = 50 and one vehicle driving through.
    fn scenario(state: SignalState, speed: f64) -> Scenario {
        let n_steps = 20;
        let lane = MapFeature {
            id: 7,
            kind: MapFeatureKind::Lane(Lane::new(
                LaneType::SurfaceStreet,
                (0..=10)
                    .map(|i| DVec3::new(i as f64 * 10.0, 0.0, 0.0))
                    .collect(),
            )),
        };
        let other = MapFeature {
            id: 8,
            kind: MapFeatureKind::Lane(Lane::new(
                LaneType::SurfaceStreet,
                vec![DVec3::new(0.0, 30.0, 0.0), DVec3::new(100.0, 30.0, 0.0)],
            )),
        };
        let states = (0..n_steps)
            .map(|t| ObjectState {
                center: DVec3::new(40.5 + speed * 0.1 * t as f64, 0.5, 0.0),
                size: Vec3::new(4.5, 2.0, 1.5),
                valid: true,
                ..Default::default()
            })
            .collect();
        let timestamps = (0..n_steps).map(|t| t as f64 * 0.1).collect();
        let tracks = vec![Track::new(1, ObjectType::Vehicle, states)];
        Scenario {
            dynamic_map_states: (0..n_steps)
                .map(|_| {
                    vec![TrafficSignal {
                        lane: 7,
                        state,
                        stop_point: Some(DVec3::new(50.0, 0.0, 0.0)),
                    }]
                })
                .collect(),
            map_features: vec![lane, other],
            sdc_track_index: Some(0),
            ..Scenario::new("tl", timestamps, 2, tracks)
        }
    }

    #[test]
    fn running_a_red_light_is_a_violation_at_the_crossing_step() {
        let sc = scenario(SignalState::Stop, 10.0);
        let scene = SceneTensors::logged(&sc).unwrap();
        let v = TrafficLights::new(&sc).violations(&scene);
        // x = 40.5 + t: crosses x = 50 between global steps 9 and 10 → future index 7.
        let hits: Vec<usize> = v
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(|(i, _)| i)
            .collect();
        assert_eq!(hits, [7]);
    }

    #[test]
    fn green_flashing_or_stopped_is_not_a_violation() {
        for (state, speed) in [
            (SignalState::Go, 10.0),
            (SignalState::FlashingStop, 10.0),
            (SignalState::ArrowGo, 10.0),
            (SignalState::Stop, 0.0),
        ] {
            let sc = scenario(state, speed);
            let scene = SceneTensors::logged(&sc).unwrap();
            assert!(
                !TrafficLights::new(&sc)
                    .violations(&scene)
                    .iter()
                    .any(|b| *b),
                "{state:?}"
            );
        }
        let sc = scenario(SignalState::ArrowStop, 10.0);
        let scene = SceneTensors::logged(&sc).unwrap();
        assert!(
            TrafficLights::new(&sc)
                .violations(&scene)
                .iter()
                .any(|b| *b)
        );
    }

    #[test]
    fn plus_formula_matches_true_distance_only_behind_the_start() {
        let (s, e) = ([0.0, 0.0], [10.0, 0.0]);
        assert_eq!(plus_distance([-3.0, 4.0], s, e), 5.0);
        // Halfway along, 1 m to the side: the reference's value is ‖(5,1) + (5,0)‖.
        assert!((plus_distance([5.0, 1.0], s, e) - 101f32.sqrt()).abs() < 1e-5);
    }
}
