//! Freeway-like kinematic trajectories for tokenizer tests and benchmarks (not a traffic model:
//! vehicles do not interact). Straight lanes along +x, 3.7 m apart; each vehicle cruises at a
//! speed in the given range, and some change lane smoothly or brake.

use crate::scenario::{
    Lane, LaneType, MapFeature, MapFeatureKind, ObjectState, ObjectType, Presence, RoadLine,
    RoadLineType, Scenario, Track,
};
use glam::{DVec3, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Lane width of the synthetic freeway, metres.
pub const LANE_WIDTH: f64 = 3.7;

/// One 91-step scenario (10 Hz, current index 10) with `vehicles` vehicles on 4 lanes at speeds
/// drawn uniformly from `speed_range` (m/s); deterministic for `seed`.
pub fn freeway_scenario(seed: u64, vehicles: usize, speed_range: (f32, f32)) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let steps = 91;
    let dt = 0.1f64;
    let lanes = 4usize;
    let mut tracks = Vec::with_capacity(vehicles);
    for id in 0..vehicles {
        let lane = rng.random_range(0..lanes) as f64;
        let (lo, hi) = speed_range;
        let v0 = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        } as f64;
        let mut x = rng.random_range(0.0..400.0f64);
        let y0 = lane * LANE_WIDTH;
        // Manoeuvre: 0 cruise, 1 lane change over 4 s, 2 brake at 2.5 m/s² for 2 s.
        let manoeuvre = rng.random_range(0..3);
        let t_start = rng.random_range(1.0..5.0f64);
        let dir = if lane as usize + 1 >= lanes || (lane > 0.0 && rng.random_bool(0.5)) {
            -1.0
        } else {
            1.0
        };
        let mut v = v0;
        let mut states = Vec::with_capacity(steps);
        for i in 0..steps {
            let t = i as f64 * dt;
            let (y, vy) = if manoeuvre == 1 && t > t_start && t < t_start + 4.0 {
                let u = (t - t_start) / 4.0;
                let s = 0.5 - 0.5 * (std::f64::consts::PI * u).cos();
                let ds = 0.5 * std::f64::consts::PI * (std::f64::consts::PI * u).sin() / 4.0;
                (y0 + dir * LANE_WIDTH * s, dir * LANE_WIDTH * ds)
            } else if manoeuvre == 1 && t >= t_start + 4.0 {
                (y0 + dir * LANE_WIDTH, 0.0)
            } else {
                (y0, 0.0)
            };
            states.push(ObjectState {
                center: DVec3::new(x, y, 0.0),
                size: Vec3::new(4.6, 1.9, 1.6),
                heading: vy.atan2(v) as f32,
                velocity: Vec2::new(v as f32, vy as f32),
                valid: true,
                present: Presence::ALL,
            });
            let a = if manoeuvre == 2 && t > t_start && t < t_start + 2.0 {
                -2.5
            } else {
                0.0
            };
            x += v * dt + 0.5 * a * dt * dt;
            v = (v + a * dt).max(0.0);
        }
        tracks.push(Track::new(id as i32, ObjectType::Vehicle, states));
    }
    let mut map_features = Vec::new();
    let line = |y: f64| vec![DVec3::new(-100.0, y, 0.0), DVec3::new(1800.0, y, 0.0)];
    for l in 0..lanes {
        map_features.push(MapFeature {
            id: l as i64,
            kind: MapFeatureKind::Lane(Lane::new(LaneType::Freeway, line(l as f64 * LANE_WIDTH))),
        });
    }
    for b in 0..=lanes {
        let line_type = if b == 0 || b == lanes {
            RoadLineType::SolidSingleWhite
        } else {
            RoadLineType::BrokenSingleWhite
        };
        map_features.push(MapFeature {
            id: (100 + b) as i64,
            kind: MapFeatureKind::RoadLine(RoadLine {
                line_type: Some(line_type),
                polyline: line((b as f64 - 0.5) * LANE_WIDTH),
            }),
        });
    }
    let timestamps = (0..steps).map(|i| i as f64 * dt).collect();
    Scenario {
        dynamic_map_states: vec![vec![]; steps],
        map_features,
        sdc_track_index: Some(0).filter(|_| vehicles > 0),
        ..Scenario::new(format!("synthetic-freeway-{seed}"), timestamps, 10, tracks)
    }
}
