//! A small hand-built scenario with rollouts, deterministic and self-contained: for the
//! browser test (same numbers in wasm as natively), examples and quick checks.
//!
//! A straight two-way road (edges at y = ±6 m), one signalised eastbound surface-street lane
//! at y = −2 m with a red light at x = 45 m, an AV following a slower car, an oncoming car and
//! a pedestrian on the kerb. Rollout `r` scales the AV's speed, so some rollouts run into the
//! car ahead, run the red light or leave the road.

use crate::scenario::{
    Lane, LaneType, MapFeature, MapFeatureKind, ObjectState, ObjectType, RoadEdge, RoadEdgeType,
    Scenario, SignalState, Track, TrafficSignal,
};
use crate::submission::{JointScene, ScenarioRollouts, SimulatedTrajectory};
use glam::{DVec3, Vec3};

const N_STEPS: usize = 91;
const CT: usize = 10;

/// (id, type, x0, y0, heading, speed, size) of the four objects.
type ObjectSpec = (i32, ObjectType, f64, f64, f32, f64, [f32; 3]);

const OBJECTS: [ObjectSpec; 4] = [
    (
        10,
        ObjectType::Vehicle,
        0.0,
        -2.0,
        0.0,
        9.0,
        [4.5, 2.0, 1.6],
    ),
    (
        11,
        ObjectType::Vehicle,
        18.0,
        -2.0,
        0.0,
        7.0,
        [4.5, 2.0, 1.6],
    ),
    (
        12,
        ObjectType::Vehicle,
        90.0,
        2.0,
        std::f32::consts::PI,
        8.0,
        [4.8, 2.1, 1.7],
    ),
    (
        13,
        ObjectType::Pedestrian,
        30.0,
        5.0,
        1.2,
        0.8,
        [0.6, 0.6, 1.8],
    ),
];

fn pose(k: usize, t: usize, speed_scale: f64, lateral: f64) -> (DVec3, f32) {
    let (_, _, x0, y0, h, v, _) = OBJECTS[k];
    let s = t as f64 * 0.1 * v * speed_scale;
    // A gentle weave so headings and accelerations are not constant.
    let weave = 0.15 * (t as f64 * 0.2 + k as f64).sin() + lateral;
    let (c, sn) = ((h as f64).cos(), (h as f64).sin());
    let heading = h + 0.02 * (t as f32 * 0.2 + k as f32).cos();
    (
        DVec3::new(x0 + c * s - sn * weave, y0 + sn * s + c * weave, 0.8),
        heading,
    )
}

/// The logged scenario (id `demo`, 91 steps at 10 Hz, current index 10).
pub fn scenario() -> Scenario {
    let tracks = OBJECTS
        .iter()
        .enumerate()
        .map(|(k, &(id, object_type, .., size))| {
            let states = (0..N_STEPS)
                .map(|t| {
                    let (center, heading) = pose(k, t, 1.0, 0.0);
                    ObjectState {
                        center,
                        size: Vec3::from(size),
                        heading,
                        valid: !(k == 3 && t > 70), // the pedestrian leaves the view
                        ..Default::default()
                    }
                })
                .collect();
            Track::new(id, object_type, states)
        })
        .collect();
    let line = |y: f64, x0: f64, x1: f64| -> Vec<DVec3> {
        (0..=20)
            .map(|i| DVec3::new(x0 + (x1 - x0) * i as f64 / 20.0, y, 0.0))
            .collect()
    };
    let map_features = vec![
        MapFeature {
            id: 1,
            kind: MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: Some(RoadEdgeType::Boundary),
                polyline: line(-6.0, -50.0, 150.0),
            }),
        },
        MapFeature {
            id: 2,
            kind: MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: Some(RoadEdgeType::Boundary),
                polyline: line(6.0, 150.0, -50.0),
            }),
        },
        MapFeature {
            id: 3,
            kind: MapFeatureKind::Lane(Lane::new(
                LaneType::SurfaceStreet,
                line(-2.0, -50.0, 150.0),
            )),
        },
        MapFeature {
            id: 4,
            kind: MapFeatureKind::Lane(Lane::new(LaneType::SurfaceStreet, line(2.0, 150.0, -50.0))),
        },
    ];
    let timestamps = (0..N_STEPS).map(|t| t as f64 * 0.1).collect();
    Scenario {
        dynamic_map_states: (0..N_STEPS)
            .map(|t| {
                vec![TrafficSignal {
                    lane: 3,
                    state: if t < 30 {
                        SignalState::Go
                    } else {
                        SignalState::Stop
                    },
                    stop_point: Some(DVec3::new(45.0, -2.0, 0.0)),
                }]
            })
            .collect(),
        map_features,
        sdc_track_index: Some(0),
        tracks_to_predict: vec![
            crate::scenario::RequiredPrediction {
                track_index: 1,
                difficulty: crate::scenario::Difficulty::Level1,
            },
            crate::scenario::RequiredPrediction {
                track_index: 3,
                difficulty: crate::scenario::Difficulty::Level1,
            },
        ],
        ..Scenario::new("demo", timestamps, CT, tracks)
    }
}

/// `n` joint rollouts: rollout `r` drives every object at `0.8 + 0.5·r/n` of its logged speed,
/// shifted sideways by `0.8·(r mod 3 − 1)` m for the AV.
pub fn rollouts(n: usize) -> ScenarioRollouts {
    let joint_scenes = (0..n)
        .map(|r| {
            let scale = 0.8 + 0.5 * r as f64 / n.max(1) as f64;
            JointScene {
                trajectories: OBJECTS
                    .iter()
                    .enumerate()
                    .map(|(k, o)| {
                        let lateral = if k == 0 {
                            0.8 * ((r % 3) as f64 - 1.0)
                        } else {
                            0.0
                        };
                        let (centers, heading): (Vec<Vec3>, Vec<f32>) = (CT + 1..N_STEPS)
                            .map(|t| {
                                // Continue from the logged current pose.
                                let (now, _) = pose(k, CT, 1.0, 0.0);
                                let (p, h) = pose(k, t - CT, scale, lateral);
                                let (p0, _) = pose(k, 0, scale, 0.0);
                                ((now + (p - p0)).as_vec3(), h)
                            })
                            .unzip();
                        SimulatedTrajectory::from_poses(o.0, &centers, heading)
                    })
                    .collect(),
            }
        })
        .collect();
    ScenarioRollouts {
        scenario_id: "demo".into(),
        joint_scenes,
    }
}
