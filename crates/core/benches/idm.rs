//! IDM throughput in vehicle-steps per second on a 3-lane, 4 km straight freeway with 1,500
//! vehicles at 0.1 s (SUMO does about 0.4 M/s on the same road).
//!
//! * `policy_rollout_1thread`: what `stopgo rollout --policy idm` and the demo run, one
//!   rollout of 80 steps of [`IdmPolicy`] through the rollout engine on one thread.
//! * `policy_32_rollouts_all_threads`: 32 rollouts through [`rollout::run`], on every core.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{DVec3, Vec2, Vec3};
use std::time::Duration;
use stopgo_core::policy::{IdmParams, IdmPolicy};
use stopgo_core::rollout::{self, RolloutConfig};
use stopgo_core::scenario::{
    Lane, LaneType, MapFeature, MapFeatureKind, ObjectState, ObjectType, Presence, Scenario, Track,
};

const LANES: usize = 3;
const LENGTH: f64 = 4000.0;
const VEHICLES: usize = 1500;
const LANE_WIDTH: f64 = 3.7;
const VEHICLE_LENGTH: f64 = 4.5;
const STEPS: usize = 80;
const ROLLOUTS: usize = 32;

fn params() -> IdmParams {
    IdmParams {
        t: 1.2,
        s0: 2.0,
        a: 1.0,
        b: 1.5,
        ..IdmParams::default()
    }
}

/// Lane centre lines with a vertex every 100 m, as a map builder would emit.
fn lanes() -> Vec<Lane> {
    (0..LANES)
        .map(|k| {
            let y = k as f64 * LANE_WIDTH;
            let pts = (0..=40)
                .map(|i| DVec3::new(i as f64 * 100.0, y, 0.0))
                .collect();
            Lane::new(LaneType::Freeway, pts)
        })
        .collect()
}

/// Vehicle `v`: lane, front-to-back position along it (m), speed (m/s). Slightly uneven
/// spacing and speeds so the traffic is not trivially uniform.
fn vehicle(v: usize) -> (usize, f64, f64) {
    let per_lane = VEHICLES / LANES;
    let headway = LENGTH / per_lane as f64;
    let (k, i) = (v % LANES, v / LANES);
    let x = i as f64 * headway + (v % 7) as f64 * 0.3 + k as f64;
    (k, x, 8.0 + (v % 5) as f64)
}

/// The freeway as a scenario: lanes as map features, every vehicle driving at constant speed
/// through the 1 s history (current step 10).
fn freeway_scenario() -> Scenario {
    let steps = 11;
    let tracks = (0..VEHICLES)
        .map(|v| {
            let (k, x, speed) = vehicle(v);
            let states = (0..steps)
                .map(|t| ObjectState {
                    center: DVec3::new(
                        x - speed * 0.1 * (steps - 1 - t) as f64,
                        k as f64 * LANE_WIDTH + 0.2,
                        0.8,
                    ),
                    size: Vec3::new(VEHICLE_LENGTH as f32, 1.9, 1.6),
                    heading: 0.0,
                    velocity: Vec2::new(speed as f32, 0.0),
                    valid: true,
                    present: Presence::ALL,
                })
                .collect();
            Track::new(v as i32, ObjectType::Vehicle, states)
        })
        .collect();
    let timestamps = (0..steps).map(|t| t as f64 * 0.1).collect();
    Scenario {
        map_features: lanes()
            .into_iter()
            .enumerate()
            .map(|(i, lane)| MapFeature {
                id: i as i64,
                kind: MapFeatureKind::Lane(lane),
            })
            .collect(),
        sdc_track_index: Some(0),
        ..Scenario::new("freeway-3x4km", timestamps, steps - 1, tracks)
    }
}

fn idm(c: &mut Criterion) {
    let scenario = freeway_scenario();
    let policy = IdmPolicy::new(params()).expect("valid parameters");
    let agents = scenario.sim_agent_indices();
    assert_eq!(agents.len(), VEHICLES);
    let mut g = c.benchmark_group("idm");
    g.sample_size(10).measurement_time(Duration::from_secs(10));

    g.throughput(Throughput::Elements((VEHICLES * STEPS) as u64));
    g.bench_function("policy_rollout_1thread", |b| {
        b.iter(|| rollout::rollout_once(&policy, &scenario, &agents, 7, STEPS).unwrap())
    });
    g.throughput(Throughput::Elements((VEHICLES * STEPS * ROLLOUTS) as u64));
    let cfg = RolloutConfig {
        rollouts: ROLLOUTS,
        steps: STEPS,
        seed: 7,
    };
    g.bench_function("policy_32_rollouts_all_threads", |b| {
        b.iter(|| rollout::run(&policy, &scenario, &cfg).unwrap())
    });

    g.finish();
}

criterion_group!(benches, idm);
criterion_main!(benches);
