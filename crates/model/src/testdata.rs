//! Small synthetic freeway scenarios for tests and benchmarks: straight lanes along +x with
//! road edges, vehicles at 25–35 m/s keeping a headway, some of them slowing down or
//! accelerating gently; 91 steps at 10 Hz, current index 10.

use glam::{DVec3, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stopgo_core::scenario::{
    Lane, LaneType, MapFeature, MapFeatureKind, ObjectState, ObjectType, RoadEdge, RoadEdgeType,
    Scenario, Track,
};

/// Lane spacing, metres.
pub const LANE_WIDTH: f64 = 3.6;

/// A freeway scene with `lanes` lanes and `vehicles_per_lane` vehicles per lane, seeded.
pub fn freeway(seed: u64, lanes: usize, vehicles_per_lane: usize) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let steps = 91;
    let mut tracks = Vec::new();
    for l in 0..lanes {
        let y = l as f64 * LANE_WIDTH;
        let mut x = rng.random_range(0.0..30.0);
        for _ in 0..vehicles_per_lane {
            let v0: f64 = rng.random_range(25.0..35.0);
            let accel: f64 = rng.random_range(-1.0..0.6);
            let length: f32 = rng.random_range(4.2..5.2);
            let states = (0..steps)
                .map(|t| {
                    let s = t as f64 * 0.1;
                    let v = (v0 + accel * s).max(5.0);
                    let pos = x + v0 * s + 0.5 * accel * s * s;
                    ObjectState {
                        center: DVec3::new(pos, y, 0.8),
                        size: Vec3::new(length, 1.9, 1.6),
                        heading: 0.0,
                        velocity: Vec2::new(v as f32, 0.0),
                        valid: true,
                        present: Default::default(),
                    }
                })
                .collect();
            tracks.push(Track::new(tracks.len() as i32, ObjectType::Vehicle, states));
            x += v0 * rng.random_range(1.2..2.2) + 5.0;
        }
    }
    // The road covers every vehicle's path with 60 m to spare at both ends.
    let xs = tracks
        .iter()
        .flat_map(|t: &Track| t.states.iter().map(|s| s.center.x));
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (start, end) = ((lo - 60.0).floor(), (hi + 60.0).ceil());
    let line = |y: f64| {
        let n = ((end - start) / 10.0).ceil() as usize;
        (0..=n)
            .map(|i| DVec3::new(start + 10.0 * i as f64, y, 0.0))
            .collect::<Vec<_>>()
    };
    let mut map_features = Vec::new();
    for l in 0..lanes {
        map_features.push(MapFeature {
            id: l as i64,
            kind: MapFeatureKind::Lane(Lane::new(LaneType::Freeway, line(l as f64 * LANE_WIDTH))),
        });
    }
    for (i, y) in [-0.5 * LANE_WIDTH, (lanes as f64 - 0.5) * LANE_WIDTH]
        .into_iter()
        .enumerate()
    {
        map_features.push(MapFeature {
            id: 100 + i as i64,
            kind: MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: Some(RoadEdgeType::Boundary),
                polyline: line(y),
            }),
        });
    }
    let timestamps = (0..steps).map(|t| t as f64 * 0.1).collect();
    Scenario {
        dynamic_map_states: vec![Vec::new(); steps],
        map_features,
        sdc_track_index: Some(0),
        ..Scenario::new(format!("synthetic-freeway-{seed}"), timestamps, 10, tracks)
    }
}

/// An untrained nano bundle (seeded init of the backend) with a `vocab_size`-token vocabulary
/// built from `scenes`: what `stopgo train` would save at step 0.
pub fn untrained_bundle(
    scenes: &[Scenario],
    vocab_size: usize,
    device: &burn::tensor::Device,
) -> crate::bundle::Bundle {
    use stopgo_core::tokenizer::{MapTokenConfig, MotionVocab, VocabConfig};
    let vocab = MotionVocab::build(
        scenes,
        &VocabConfig {
            size: vocab_size,
            ..VocabConfig::default()
        },
    )
    .expect("vocabulary of the test scenes");
    let mut cfg = crate::config::SmartConfig::nano();
    cfg.vocab_size = vocab.len();
    crate::bundle::Bundle {
        meta: crate::bundle::BundleMeta {
            model: cfg.clone(),
            map_tokens: MapTokenConfig::default(),
            loss: "ce".into(),
            steps: 0,
            precision: "f32".into(),
            sampling: None,
        },
        vocab,
        model: crate::smart::Smart::new(&cfg, device),
    }
}

/// A small vocabulary built on `n` seeded freeway scenes (3 lanes × 3 vehicles) and those scenes
/// tokenized.
pub fn tokenized(
    n: usize,
    vocab_size: usize,
) -> (
    stopgo_core::tokenizer::MotionVocab,
    Vec<crate::batch::SceneSample>,
) {
    use stopgo_core::tokenizer::{
        MapTokenConfig, MotionVocab, VocabConfig, tokenize_agents, tokenize_map, vehicle_agents,
    };
    let scenarios: Vec<_> = (0..n as u64).map(|s| freeway(s, 3, 3)).collect();
    let vocab = MotionVocab::build(
        &scenarios,
        &VocabConfig {
            size: vocab_size,
            ..VocabConfig::default()
        },
    )
    .expect("vocab");
    let samples = scenarios
        .iter()
        .map(|s| {
            let agents = vehicle_agents(s);
            crate::batch::SceneSample::from_tokens(
                &tokenize_agents(s, &vocab, &agents),
                &tokenize_map(s, &MapTokenConfig::default()),
            )
        })
        .collect();
    (vocab, samples)
}
