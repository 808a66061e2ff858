//! IDM throughput: vehicle-steps per second on a 3-lane, 4 km straight freeway with 1,500
//! vehicles at 0.1 s, single thread (SUMO does about 0.4 M/s on the same road). Lanes are
//! straight polylines; vehicles are placed by lane projection and stepped by `LaneSim`.
//! Vehicles leaving the 4 km end re-enter at the start, so the count stays 1,500.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{DVec2, DVec3};
use stopgo_core::map::LaneIndex;
use stopgo_core::policy::IdmParams;
use stopgo_core::policy::idm::{LaneSim, SimLane};
use stopgo_core::scenario::{Lane, LaneType};

const LANES: usize = 3;
const LENGTH: f64 = 4000.0;
const VEHICLES: usize = 1500;
const LANE_WIDTH: f64 = 3.7;

fn freeway() -> LaneSim {
    let lanes: Vec<Lane> = (0..LANES)
        .map(|k| {
            let y = k as f64 * LANE_WIDTH;
            // A vertex every 100 m, as a map builder would emit.
            let pts = (0..=40)
                .map(|i| DVec3::new(i as f64 * 100.0, y, 0.0))
                .collect();
            Lane::new(LaneType::Freeway, pts)
        })
        .collect();
    let index = LaneIndex::from_lanes(lanes.iter().enumerate().map(|(i, l)| (i as i64, l)));
    let mut sim_lanes: Vec<SimLane> = index
        .lanes()
        .iter()
        .map(|g| SimLane::new(g.length(), true))
        .collect();
    let per_lane = VEHICLES / LANES;
    let headway = LENGTH / per_lane as f64;
    for v in 0..VEHICLES {
        let (k, i) = (v % LANES, v / LANES);
        // Slightly uneven spacing and speeds so the traffic is not trivially uniform.
        let x = i as f64 * headway + (v % 7) as f64 * 0.3 + k as f64;
        let p = index
            .project(DVec2::new(x, k as f64 * LANE_WIDTH + 0.2), 2.0)
            .expect("vehicle on a lane");
        sim_lanes[p.lane].push(v as u32, p.s, 8.0 + (v % 5) as f64, 4.5, 30.0);
    }
    let params = IdmParams {
        t: 1.2,
        s0: 2.0,
        a: 1.0,
        b: 1.5,
        ..IdmParams::default()
    };
    LaneSim::new(params, sim_lanes, 0.1).expect("valid freeway")
}

fn idm(c: &mut Criterion) {
    let mut sim = freeway();
    assert_eq!(sim.vehicles(), VEHICLES);
    // Let the initial state settle into traffic before measuring.
    for _ in 0..600 {
        sim.step();
    }
    let mut g = c.benchmark_group("idm");
    g.throughput(Throughput::Elements(VEHICLES as u64));
    g.bench_function("freeway_3x4km_1500veh_step", |b| b.iter(|| sim.step()));
    g.finish();
    let mut ballistic = freeway();
    ballistic.params.position_update = stopgo_core::policy::PositionUpdate::Ballistic;
    ballistic.params.stepping = 0.025;
    let mut g = c.benchmark_group("idm");
    g.throughput(Throughput::Elements(VEHICLES as u64));
    g.bench_function("freeway_3x4km_1500veh_step_ballistic_n4", |b| {
        b.iter(|| ballistic.step())
    });
    g.finish();
}

criterion_group!(benches, idm);
criterion_main!(benches);
