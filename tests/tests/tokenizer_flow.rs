//! Tokenizer over the real WOMD fixture: build a vocabulary, save and reload it, tokenize the
//! vehicles closed-loop and the map, and detokenize the future back to poses.

use stopgo_core::io;
use stopgo_core::tokenizer::{
    MapTokenConfig, MapTokenKind, MotionVocab, PlanePose, STEPS_PER_TOKEN, VocabConfig, detokenize,
    reconstruction_error, tokenize_agents, tokenize_map, vehicle_agents,
};
use stopgo_tests::fixture;

#[test]
fn womd_fixture_tokenizes_and_detokenizes() {
    let Some(path) = fixture("womd/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let scenarios = io::read_scenarios(&path).unwrap();
    let sc = &scenarios[0];
    let vocab = MotionVocab::build(&scenarios, &VocabConfig::default()).unwrap();
    assert!(vocab.len() > 400 && vocab.len() <= 512, "{}", vocab.len());

    let dir = std::env::temp_dir().join(format!("stopgo-tokflow-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("vocab.json");
    vocab.save(&file).unwrap();
    let loaded = MotionVocab::load(&file).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(loaded, vocab);

    let agents = vehicle_agents(sc);
    let valid_vehicles = sc
        .tracks
        .iter()
        .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle && t.states[10].valid)
        .count();
    assert_eq!(agents.len(), valid_vehicles);
    let a = tokenize_agents(sc, &vocab, &agents);
    let b = tokenize_agents(sc, &loaded, &agents);
    assert_eq!(a, b, "a reloaded vocabulary tokenizes identically");
    assert_eq!(a.len(), agents.len());
    assert_eq!(a.num_tokens(), 18);
    assert!(a.poses.iter().all(|p| p.len() == 19));
    // Every agent is valid at the current step = boundary 2.
    assert!(a.pose_valid.iter().all(|v| v[2]));

    // Detokenizing the 16 future tokens from the current boundary follows the observations.
    let mut checked = 0;
    for i in 0..a.len() {
        if !a.valid[i][2..].iter().all(|v| *v) {
            continue;
        }
        let poses = detokenize(&vocab, a.poses[i][2], &a.tokens[i][2..]);
        assert_eq!(poses.len(), 16 * STEPS_PER_TOKEN);
        let track = &sc.tracks[a.track_indices[i]];
        for (j, p) in poses.iter().enumerate() {
            if let Some(s) = track.valid_state(11 + j) {
                let truth = PlanePose::new(s.center.x as f32, s.center.y as f32, s.heading);
                assert!(
                    p.distance(truth) < 1.0,
                    "agent {i} step {}: {p:?} vs {truth:?}",
                    11 + j
                );
            }
        }
        checked += 1;
    }
    assert!(checked > 20, "{checked} fully valid agents");

    let r = reconstruction_error(&scenarios, &vocab);
    eprintln!("WOMD fixture: {r}");
    assert!(r.mean_error_m < 0.05 && r.p95_error_m < 0.15, "{r}");

    let m = tokenize_map(sc, &MapTokenConfig::default());
    assert!(m.len() > 1000, "{}", m.len());
    assert!(m.kind.iter().all(|k| MapTokenKind::from_u8(*k).is_some()));
    assert!(m.feature_index.iter().all(|f| *f < sc.map_features.len()));
    // Every tokenized segment starts on its feature's polyline (polygons closed).
    for (i, &f) in m.feature_index.iter().enumerate().step_by(7) {
        let pts: Vec<[f64; 2]> = sc.map_features[f]
            .kind
            .points()
            .iter()
            .map(|p| [p.x, p.y])
            .collect();
        let q = [m.position[i][0] as f64, m.position[i][1] as f64];
        let n = pts.len();
        let near = (0..n).any(|j| distance_to_segment(q, pts[j], pts[(j + 1) % n]) < 0.05);
        assert!(near, "segment {i} of feature {f} is off its polyline");
    }
}

fn distance_to_segment(q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = (dx * dx + dy * dy).max(1e-12);
    let t = (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
    (q[0] - a[0] - t * dx).hypot(q[1] - a[1] - t * dy)
}
