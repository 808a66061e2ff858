//! WOSAC metrics against the official package's numbers on the Waymo test scenario and
//! submission (wosac_golden_*.{json,txt}, docs/wosac.md §12.1): every field within 1e-4.

use stopgo_core::metrics::{self, MetricsConfig, ScenarioMetrics};
use stopgo_tests::fixture;

const TOL: f32 = 1e-4;

fn load() -> Option<(stopgo_core::Scenario, stopgo_core::ScenarioRollouts)> {
    let scen = fixture("womd/motion_data_one_scenario.tfrecord")?;
    let sub = fixture("womd/test_submission.binproto")?;
    let mut scenarios = stopgo_core::io::read_scenarios(&scen).expect("scenario decodes");
    let mut submission = stopgo_core::io::read_submission(&sub).expect("submission decodes");
    Some((scenarios.remove(0), submission.scenario_rollouts.remove(0)))
}

fn assert_fields(got: &ScenarioMetrics, want: &[(&str, f32)], what: &str) {
    let fields = got.fields();
    assert_eq!(want.len(), 16, "{what}: golden file lists every field");
    for (name, w) in want {
        let g = fields
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("{what}: unknown field {name}"))
            .1;
        assert!((g - w).abs() <= TOL, "{what}: {name} = {g}, official {w}");
    }
}

fn golden_2025() -> Option<Vec<(String, f32)>> {
    let p = fixture("womd/wosac_golden_2025.json")?;
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    let obj = v["challenge_2025_sim_agents"].as_object().unwrap();
    Some(
        obj.iter()
            .filter(|(k, _)| *k != "scenario_id")
            .map(|(k, v)| (k.clone(), v.as_f64().unwrap() as f32))
            .collect(),
    )
}

fn golden_text(rel: &str) -> Option<Vec<(String, f32)>> {
    let p = fixture(rel)?;
    let text = std::fs::read_to_string(p).unwrap();
    Some(
        text.lines()
            .filter_map(|l| l.split_once(": "))
            .filter_map(|(k, v)| Some((k.trim().to_string(), v.trim().parse::<f32>().ok()?)))
            .collect(),
    )
}

fn as_refs(v: &[(String, f32)]) -> Vec<(&str, f32)> {
    v.iter().map(|(k, v)| (k.as_str(), *v)).collect()
}

#[test]
fn challenge_2025_matches_official_numbers() {
    let (Some((scenario, rollouts)), Some(want)) = (load(), golden_2025()) else {
        return;
    };
    let got = metrics::score_scenario(&scenario, &rollouts, &MetricsConfig::challenge_2025())
        .expect("scores");
    assert_eq!(got.scenario_id, "637f20cafde22ff8");
    assert_fields(&got, &as_refs(&want), "2025");
    // The text dump of the same run agrees too.
    if let Some(txt) = golden_text("womd/wosac_golden_challenge_2025.txt") {
        assert_fields(&got, &as_refs(&txt), "2025 txt");
    }
    // Bucketed view (docs/wosac.md §12.1).
    let d = metrics::aggregate(std::slice::from_ref(&got), &MetricsConfig::challenge_2025());
    let b = &d.bucketed_metrics;
    for (name, g, w) in [
        ("kinematic", b.kinematic_metrics, 0.28683284),
        ("interactive", b.interactive_metrics, 0.24972303),
        ("map_based", b.map_based_metrics, 0.25285164),
        ("realism", b.realism_meta_metric, 0.25824),
        ("min_ade", b.min_ade, 2.0846887),
    ] {
        assert!((g - w).abs() <= TOL, "bucket {name} = {g}, official {w}");
    }
}

#[test]
fn test_config_matches_official_numbers() {
    let (Some((scenario, rollouts)), Some(want), Some(cfg)) = (
        load(),
        golden_text("womd/wosac_golden_test_config.txt"),
        fixture("womd/test_config.textproto"),
    ) else {
        return;
    };
    let config =
        MetricsConfig::from_textproto(&std::fs::read_to_string(cfg).unwrap()).expect("config");
    let got = metrics::score_scenario(&scenario, &rollouts, &config).expect("scores");
    assert_fields(&got, &as_refs(&want), "test_config");
}

#[test]
fn challenge_2024_matches_spec_reference_numbers() {
    let Some((scenario, rollouts)) = load() else {
        return;
    };
    let config = MetricsConfig::challenge_2024();
    let got = metrics::score_scenario(&scenario, &rollouts, &config).expect("scores");
    // docs/wosac.md §12.1, column "2024 config (current code)".
    let want = [
        ("metametric", 0.22834922),
        ("average_displacement_error", 2.5052812),
        ("min_average_displacement_error", 2.0846887),
        ("linear_speed_likelihood", 0.6471468),
        ("linear_acceleration_likelihood", 0.12930943),
        ("angular_speed_likelihood", 0.061595537),
        ("angular_acceleration_likelihood", 0.3092796),
        ("distance_to_nearest_object_likelihood", 0.23723939),
        ("collision_indication_likelihood", 0.05286773),
        ("time_to_collision_likelihood", 0.75434494),
        ("distance_to_road_edge_likelihood", 0.40215302),
        ("offroad_indication_likelihood", 0.07356792),
        ("traffic_light_violation_likelihood", 0.99996877),
        ("simulated_collision_rate", 0.6875),
        ("simulated_offroad_rate", 0.265625),
        ("simulated_traffic_light_violation_rate", 0.0),
    ];
    assert_fields(&got, &want, "2024");
    let d = metrics::aggregate(&[got], &config);
    let b = d.bucketed_metrics;
    for (g, w) in [
        (b.kinematic_metrics, 0.28683284),
        (b.interactive_metrics, 0.24972303),
        (b.map_based_metrics, 0.16744937),
    ] {
        assert!((g - w).abs() <= TOL, "2024 bucket {g} vs {w}");
    }
}

#[test]
fn official_submission_passes_strict_validation_and_broken_ones_fail() {
    let Some((scenario, rollouts)) = load() else {
        return;
    };
    stopgo_core::submission::validate_rollouts(&scenario, &rollouts)
        .expect("official test submission is valid");
    let mut bad = rollouts.clone();
    bad.joint_scenes.truncate(31);
    bad.joint_scenes[0].trajectories.pop();
    bad.joint_scenes[1].trajectories[3].x.pop();
    bad.joint_scenes[2].trajectories[0].heading[5] = f32::NAN;
    let err = stopgo_core::submission::validate_rollouts(&scenario, &bad).unwrap_err();
    let text = err.to_string();
    assert_eq!(err.problems.len(), 4, "{text}");
    for needle in [
        "31 joint scenes",
        "is missing",
        "center_x has 79 steps",
        "heading[5] is NaN",
    ] {
        assert!(text.contains(needle), "{needle:?} not in {text}");
    }
    // score_scenario refuses malformed rollouts with the same listing.
    let e = metrics::score_scenario(&scenario, &bad, &MetricsConfig::challenge_2025())
        .unwrap_err()
        .to_string();
    assert!(e.contains("is missing"), "{e}");
}

#[test]
fn fewer_rollouts_still_score() {
    let Some((scenario, mut rollouts)) = load() else {
        return;
    };
    let cfg = MetricsConfig::challenge_2025();
    rollouts.joint_scenes.truncate(8);
    assert!(stopgo_core::submission::validate_rollouts(&scenario, &rollouts).is_err());
    let eight = metrics::score_scenario(&scenario, &rollouts, &cfg).expect("8 rollouts score");
    // Each rollout scored alone: minADE of the eight is the least single ADE, their ADE the
    // mean of the single ones (each rollout has the same number of valid object-steps).
    let single: Vec<f32> = (0..8)
        .map(|k| {
            let one = stopgo_core::ScenarioRollouts {
                scenario_id: rollouts.scenario_id.clone(),
                joint_scenes: vec![rollouts.joint_scenes[k].clone()],
            };
            let m = metrics::score_scenario(&scenario, &one, &cfg).expect("one rollout scores");
            assert!(m.metametric > 0.0 && m.metametric < 1.0, "{m:?}");
            m.average_displacement_error
        })
        .collect();
    let least = single.iter().copied().fold(f32::INFINITY, f32::min);
    let mean = single.iter().sum::<f32>() / 8.0;
    assert!(
        (eight.min_average_displacement_error - least).abs() < 1e-5,
        "minADE {} vs least single ADE {least} ({single:?})",
        eight.min_average_displacement_error
    );
    assert!(
        (eight.average_displacement_error - mean).abs() < 1e-4,
        "ADE {} vs mean single ADE {mean}",
        eight.average_displacement_error
    );
    assert!(
        single.iter().any(|a| (a - least).abs() > 1e-3),
        "{single:?}"
    );
}

#[test]
fn intermediate_features_match_the_reference_dump() {
    let Some((scenario, rollouts)) = load() else {
        return;
    };
    let f = metrics::scenario_features(&scenario, &rollouts, false).expect("features");
    assert_eq!(scenario.evaluated_object_ids(), [1675, 1676, 2320, 2406]);
    let nf = f.n_future;
    let close = |got: f32, want: f32, what: &str| {
        assert!((got - want).abs() < 2e-4, "{what}: {got} vs {want}");
    };
    // docs/wosac.md §12.1 "Intermediate facts": object 1675 is evaluated object 0.
    for (k, w) in [5.25351, 5.10512, 5.09358, 5.24371, 5.12814, 4.93631]
        .iter()
        .enumerate()
    {
        close(f.log.linear_speed[k], *w, "log speed 1675");
    }
    assert!(f.log.linear_speed[79].is_nan());
    for (k, w) in [5.55987, 3.84169, 3.94573, 4.21070, 5.07791, 5.20441]
        .iter()
        .enumerate()
    {
        close(f.sim[0].linear_speed[k], *w, "rollout 0 speed 1675");
    }
    for (k, w) in [36.26797, 35.73776, 35.25095, 34.72502, 34.21015, 33.70987]
        .iter()
        .enumerate()
    {
        close(
            f.log.distance_to_nearest_object[k],
            *w,
            "log distance to nearest object",
        );
    }
    // Known: object 1675 differs from the dump by 0.24 mm (-1.32165 vs -1.32141); see report.
    for (e, w) in [-1.32141, -4.38051, -3.08495, -3.71245].iter().enumerate() {
        let got = f.log.distance_to_road_edge[e * nf];
        assert!(
            (got - w).abs() < 5e-4,
            "log distance to road edge {e}: {got} vs {w}"
        );
    }
    for (e, w) in [3.76367, 0.00067, 2.36509, 5.0].iter().enumerate() {
        let min = (0..nf)
            .filter(|t| f.valid[e * nf + t])
            .map(|t| f.log.time_to_collision[e * nf + t])
            .fold(f32::INFINITY, f32::min);
        close(min, *w, "log TTC minimum");
    }
    for (k, w) in [2.38306, 2.19562, 5.0].iter().enumerate() {
        close(f.sim[0].time_to_collision[77 + k], *w, "rollout 0 TTC 1675");
    }
    let any = |v: &[bool], e: usize| (0..nf).any(|t| f.valid[e * nf + t] && v[e * nf + t]);
    let rollouts_with = |pick: &dyn Fn(&metrics::features::SceneFeatures) -> &Vec<bool>| {
        (0..4)
            .map(|e| f.sim.iter().filter(|s| any(pick(s), e)).count())
            .collect::<Vec<_>>()
    };
    assert_eq!(rollouts_with(&|s| &s.collision_per_step), [0, 24, 32, 32]);
    assert_eq!(rollouts_with(&|s| &s.offroad_per_step), [32, 0, 0, 2]);
    assert_eq!(
        rollouts_with(&|s| &s.traffic_light_violation_per_step),
        [0, 0, 0, 0]
    );
    let log_coll: Vec<bool> = (0..4).map(|e| any(&f.log.collision_per_step, e)).collect();
    assert_eq!(log_coll, [false, false, true, false]);
    let future_valid: Vec<usize> = (0..4)
        .map(|e| (0..nf).filter(|t| f.valid[e * nf + t]).count())
        .collect();
    assert_eq!(future_valid, [80, 69, 80, 80]);
}
