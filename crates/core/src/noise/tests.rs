use super::*;
use crate::scenario::{Lane, LaneType, MapFeature, MapFeatureKind, ObjectType};
use glam::{DVec3, Vec2, Vec3};

/// Eight vehicles on two straight lanes along +x for 60 s, some starting late.
pub(crate) fn clean_set() -> TrajectorySet {
    let lanes = [0.0, 3.66];
    let map_features = lanes
        .iter()
        .enumerate()
        .map(|(i, &y)| MapFeature {
            id: i as i64 + 1,
            kind: MapFeatureKind::Lane(Lane::new(
                LaneType::Freeway,
                (0..=40)
                    .map(|k| DVec3::new(k as f64 * 50.0, y, 0.0))
                    .collect(),
            )),
        })
        .collect();
    let tracks = (0..8)
        .map(|i| {
            let v = 20.0 + i as f64;
            let first = i * 20;
            let states = (0..600 - first)
                .map(|k| ObjectState {
                    center: DVec3::new(30.0 * i as f64 + v * k as f64 * 0.1, lanes[i % 2], 0.8),
                    size: Vec3::new(4.5 + i as f32, 1.9, 1.6),
                    heading: 0.01 * i as f32,
                    velocity: Vec2::new(v as f32, 0.0),
                    valid: k % 97 != 50,
                    present: Default::default(),
                })
                .collect();
            RawTrack {
                id: 10 + i as i32,
                object_type: if i == 3 {
                    ObjectType::Other
                } else {
                    ObjectType::Vehicle
                },
                first_step: first,
                states,
            }
        })
        .collect();
    TrajectorySet {
        name: "unit".into(),
        start_time: 100.0,
        map_features,
        tracks,
    }
}

/// One 91-step scenario holding every track of the set (steps 100..191).
pub(crate) fn scenario_of(set: &TrajectorySet) -> Scenario {
    let steps = 100usize..191;
    let timestamps = steps.clone().map(|k| k as f64 * 0.1).collect();
    let tracks = set
        .tracks
        .iter()
        .map(|t| {
            let states = steps
                .clone()
                .map(|k| {
                    k.checked_sub(t.first_step)
                        .and_then(|i| t.states.get(i))
                        .copied()
                        .unwrap_or_else(ObjectState::invalid)
                })
                .collect();
            Track::new(t.id, t.object_type, states)
        })
        .collect();
    Scenario {
        dynamic_map_states: vec![vec![]; 91],
        map_features: set.map_features.clone(),
        sdc_track_index: Some(0),
        ..Scenario::new("unit-0", timestamps, 10, tracks)
    }
}

/// Pairs of (original, corrupted) states for tracks that keep their id and extent.
pub(crate) fn state_pairs<'a>(
    a: &'a TrajectorySet,
    b: &'a TrajectorySet,
) -> impl Iterator<Item = (&'a ObjectState, &'a ObjectState)> {
    assert_eq!(a.tracks.len(), b.tracks.len());
    a.tracks.iter().zip(&b.tracks).flat_map(|(x, y)| {
        assert_eq!(
            (x.id, x.first_step, x.states.len()),
            (y.id, y.first_step, y.states.len())
        );
        assert_eq!(x.object_type, y.object_type);
        x.states.iter().zip(&y.states)
    })
}

fn heavy(c: Component) -> NoiseConfig {
    NoiseConfig::only(c, NoiseConfig::heavy().intensity(c))
}

#[test]
fn clean_is_the_identity() {
    let set = clean_set();
    assert!(NoiseConfig::clean().is_clean());
    assert_eq!(apply_to_set(&set, &NoiseConfig::clean(), 7).unwrap(), set);
    let scn = scenario_of(&set);
    let out = apply_to_scenario(&scn, &NoiseConfig::clean(), 7).unwrap();
    assert_eq!(out, scn);
    assert_eq!(out.encode(), scn.encode());
}

#[test]
fn presets_parse_and_grow() {
    for c in Component::ALL {
        let (a, b) = (
            NoiseConfig::i24_like().intensity(c),
            NoiseConfig::heavy().intensity(c),
        );
        assert!(a > 0.0 && b > a, "{}: {a} vs {b}", c.name());
        assert!(c.max_intensity() > b);
    }
    assert_eq!(
        NoiseConfig::preset("i24-like").unwrap(),
        NoiseConfig::default()
    );
    assert!(NoiseConfig::preset("loud").is_err());
    let json = r#"{"dropped_frames": {"rate": 0.2}}"#;
    let c: NoiseConfig = serde_json::from_str(json).unwrap();
    assert_eq!(c.dropped_frames.rate, 0.2);
    assert_eq!(c.ghosts, NoiseConfig::i24_like().ghosts);
    assert!(serde_json::from_str::<NoiseConfig>(r#"{"dropped": 1}"#).is_err());
    let mut bad = NoiseConfig::i24_like();
    bad.position_jitter.correlation_s = 0.0;
    assert!(apply_to_set(&clean_set(), &bad, 1).is_err());
}

#[test]
fn position_components_move_only_centres() {
    let set = clean_set();
    for c in [Component::PositionJitter, Component::CalibrationDrift] {
        let out = apply_to_set(&set, &heavy(c), 3).unwrap();
        assert_eq!(out.map_features, set.map_features);
        let (mut moved, mut sq, mut n) = (0, 0.0, 0);
        for (a, b) in state_pairs(&set, &out) {
            assert_eq!(
                (a.size, a.heading, a.velocity, a.valid),
                (b.size, b.heading, b.velocity, b.valid)
            );
            assert_eq!(a.center.z, b.center.z);
            if a.valid {
                let d = (a.center - b.center).length();
                moved += usize::from(d > 0.0);
                sq += d * d;
                n += 1;
            } else {
                assert_eq!(a.center, b.center, "invalid states stay untouched");
            }
        }
        let rms = (sq / n as f64).sqrt();
        // (A point exactly at a pole's foot has no drift direction.)
        assert!(
            moved * 100 >= n * 99,
            "{}: {moved} of {n} centres move",
            c.name()
        );
        // Heavy jitter: σ 1.0 m along, 0.4 m across → rms ≈ 1.08 m; drift 0.004 rad × (h²+d²)/h
        // over ≤ 50 m from a 15 m pole → a few decimetres to a metre.
        let (lo, hi) = if c == Component::PositionJitter {
            (0.6, 1.6)
        } else {
            (0.02, 2.0)
        };
        assert!((lo..hi).contains(&rms), "{}: rms {rms}", c.name());
    }
}

#[test]
fn jitter_is_temporally_correlated() {
    let set = clean_set();
    let out = apply_to_set(&set, &heavy(Component::PositionJitter), 5).unwrap();
    let t = (&set.tracks[0], &out.tracks[0]);
    let e: Vec<f64> =
        t.0.states
            .iter()
            .zip(&t.1.states)
            .map(|(a, b)| b.center.x - a.center.x)
            .collect();
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    let var: f64 = e.iter().map(|x| (x - mean).powi(2)).sum();
    let lag1: f64 = e.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
    // OU with τ = 1.5 s at 0.1 s steps: lag-1 autocorrelation exp(-1/15) ≈ 0.94.
    assert!(lag1 / var > 0.85, "lag-1 autocorrelation {}", lag1 / var);
}

#[test]
fn heading_noise_changes_only_headings() {
    let set = clean_set();
    let out = apply_to_set(&set, &heavy(Component::HeadingNoise), 3).unwrap();
    let mut changed = 0;
    for (a, b) in state_pairs(&set, &out) {
        assert_eq!(
            (a.center, a.size, a.velocity, a.valid),
            (b.center, b.size, b.velocity, b.valid)
        );
        changed += usize::from(a.heading != b.heading);
        assert!((a.heading - b.heading).abs() < 0.5);
    }
    assert!(changed > 4000);
    assert_eq!(out.map_features, set.map_features);
}

#[test]
fn size_noise_changes_only_sizes() {
    let set = clean_set();
    let out = apply_to_set(&set, &heavy(Component::SizeNoise), 3).unwrap();
    let mut changed = 0;
    for (a, b) in state_pairs(&set, &out) {
        assert_eq!(
            (a.center, a.heading, a.velocity, a.valid),
            (b.center, b.heading, b.velocity, b.valid)
        );
        changed += usize::from(a.size != b.size);
        assert!(b.size.min_element() > 0.0);
    }
    assert!(changed > 4000);
}

#[test]
fn dropped_frames_and_occlusion_only_flip_validity() {
    let set = clean_set();
    for (c, lo, hi) in [
        (Component::DroppedFrames, 0.03, 0.07),
        (Component::Occlusion, 0.005, 0.2),
    ] {
        let out = apply_to_set(&set, &heavy(c), 11).unwrap();
        let (mut flipped, mut valid) = (0usize, 0usize);
        for (a, b) in state_pairs(&set, &out) {
            let mut a2 = *a;
            a2.valid = b.valid;
            assert_eq!(&a2, b, "{}: only validity may change", c.name());
            assert!(
                !b.valid || a.valid,
                "{}: never makes a state valid",
                c.name()
            );
            valid += usize::from(a.valid);
            flipped += usize::from(a.valid && !b.valid);
        }
        let frac = flipped as f64 / valid as f64;
        assert!(
            (lo..hi).contains(&frac),
            "{}: dropped fraction {frac}",
            c.name()
        );
        assert_eq!(out.map_features, set.map_features);
    }
}

#[test]
fn fragmentation_splits_tracks_without_changing_states() {
    let set = clean_set();
    let out = apply_to_set(&set, &heavy(Component::Fragmentation), 2).unwrap();
    assert!(
        out.tracks.len() > set.tracks.len(),
        "{} pieces",
        out.tracks.len()
    );
    let mut ids: Vec<i32> = out.tracks.iter().map(|t| t.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), out.tracks.len(), "ids stay unique");
    let mut covered = 0;
    for piece in &out.tracks {
        // Every piece's states are the states of exactly one original track at the same steps.
        let owners: Vec<&RawTrack> = set
            .tracks
            .iter()
            .filter(|o| {
                o.object_type == piece.object_type
                    && piece.first_step >= o.first_step
                    && piece.end_step() <= o.end_step()
                    && o.states[piece.first_step - o.first_step..][..piece.states.len()]
                        == piece.states[..]
            })
            .collect();
        assert_eq!(owners.len(), 1, "piece {} has one source", piece.id);
        covered += piece.states.len();
    }
    let total: usize = set.tracks.iter().map(|t| t.states.len()).sum();
    assert!(covered <= total && covered > total * 9 / 10);
    // The first piece keeps its id, so scenario indices stay meaningful.
    for t in &set.tracks {
        assert!(
            out.tracks
                .iter()
                .any(|p| p.id == t.id && p.first_step == t.first_step)
        );
    }
}

#[test]
fn ghosts_add_tracks_and_leave_real_ones() {
    let set = clean_set();
    let out = apply_to_set(&set, &heavy(Component::Ghosts), 4).unwrap();
    assert_eq!(out.tracks[..set.tracks.len()], set.tracks[..]);
    let ghosts = &out.tracks[set.tracks.len()..];
    assert!(!ghosts.is_empty());
    let max_id = set.tracks.iter().map(|t| t.id).max().unwrap();
    for g in ghosts {
        assert!(g.id > max_id);
        assert!(g.states.len() >= 3);
    }
    assert_eq!(out.map_features, set.map_features);
}

#[test]
fn map_misalignment_moves_only_the_map() {
    let set = clean_set();
    let out = apply_to_set(&set, &heavy(Component::MapMisalignment), 4).unwrap();
    assert_eq!(out.tracks, set.tracks);
    assert_ne!(out.map_features, set.map_features);
    // Rigid motion: distances between map points are preserved.
    let pts = |s: &TrajectorySet| -> Vec<DVec3> {
        s.map_features
            .iter()
            .flat_map(|f| f.kind.points().to_vec())
            .collect()
    };
    let (a, b) = (pts(&set), pts(&out));
    for i in [0, 5, 40, 81] {
        let (da, db) = (a[i].distance(a[0]), b[i].distance(b[0]));
        assert!((da - db).abs() < 1e-6);
    }
    let shift = a
        .iter()
        .zip(&b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max);
    assert!(shift > 0.01 && shift < 10.0, "{shift}");
}

#[test]
fn same_seed_same_bytes_and_seeds_differ() {
    let set = clean_set();
    let cfg = NoiseConfig::heavy();
    let encode = |seed| {
        let noisy = apply_to_set(&set, &cfg, seed).unwrap();
        scenario_of(&noisy).encode()
    };
    assert_eq!(encode(1), encode(1));
    assert_ne!(encode(1), encode(2));
    let scn = scenario_of(&set);
    let a = apply_to_scenario(&scn, &cfg, 9).unwrap().encode();
    assert_eq!(a, apply_to_scenario(&scn, &cfg, 9).unwrap().encode());
    assert_ne!(a, apply_to_scenario(&scn, &cfg, 10).unwrap().encode());
}

#[test]
fn result_does_not_depend_on_track_order() {
    let set = clean_set();
    let mut rev = set.clone();
    rev.tracks.reverse();
    let cfg = NoiseConfig::heavy();
    let sorted = |s: &TrajectorySet| {
        let mut t = apply_to_set(s, &cfg, 8).unwrap().tracks;
        t.sort_by_key(|t| t.id);
        t
    };
    assert_eq!(sorted(&set), sorted(&rev));
}

#[test]
fn scenario_keeps_indices_and_grid() {
    let set = clean_set();
    let scn = scenario_of(&set);
    let out = apply_to_scenario(&scn, &NoiseConfig::heavy(), 3).unwrap();
    assert!(out.tracks.len() >= scn.tracks.len());
    for (a, b) in scn.tracks.iter().zip(&out.tracks) {
        assert_eq!(a.id, b.id);
    }
    assert!(out.tracks.iter().all(|t| t.states.len() == 91));
    assert_eq!(out.timestamps, scn.timestamps);
    assert_eq!(out.sdc_track_index, scn.sdc_track_index);
}

#[test]
fn slider_json_sets_only_named_components() {
    let cfg = NoiseConfig::from_json(r#"{"intensities": {"heading_noise": 0.05}}"#).unwrap();
    assert_eq!(cfg.intensity(Component::HeadingNoise), 0.05);
    let clean = NoiseConfig::clean();
    for c in Component::ALL
        .iter()
        .filter(|c| **c != Component::HeadingNoise)
    {
        assert_eq!(cfg.intensity(*c), clean.intensity(*c), "{}", c.name());
    }
    assert!(NoiseConfig::from_json(r#"{"intensities": {"nope": 1}}"#).is_err());
    assert!(NoiseConfig::from_json(r#"{"intensities": {"ghosts": -1}}"#).is_err());
    let whole = serde_json::to_string(&NoiseConfig::heavy()).unwrap();
    assert_eq!(
        NoiseConfig::from_json(&whole).unwrap(),
        NoiseConfig::heavy()
    );
}
