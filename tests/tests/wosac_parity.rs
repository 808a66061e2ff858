//! WOSAC metrics against the official package's numbers on the Waymo test scenario and
//! submission (wosac_golden_*.{json,txt}, wosac.md §12.1): every field within 1e-4.

use stopgo_core::Submission;
use stopgo_core::metrics::{self, MetricsConfig, ScenarioMetrics};
use stopgo_tests::fixture;

const TOL: f32 = 1e-4;

fn load() -> Option<(stopgo_core::Scenario, stopgo_core::ScenarioRollouts)> {
    let scen = fixture("womd/motion_data_one_scenario.tfrecord")?;
    let sub = fixture("womd/test_submission.binproto")?;
    let mut scenarios = stopgo_core::io::read_scenarios(&scen).expect("scenario decodes");
    let mut submission = Submission::read_binproto(&sub).expect("submission decodes");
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
    // Bucketed view (wosac.md §12.1).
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
    // wosac.md §12.1, column "2024 config (current code)".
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
    metrics::validate_rollouts(&scenario, &rollouts).expect("official test submission is valid");
    let mut bad = rollouts.clone();
    bad.joint_scenes.truncate(31);
    bad.joint_scenes[0].trajectories.pop();
    bad.joint_scenes[1].trajectories[3].x.pop();
    bad.joint_scenes[2].trajectories[0].heading[5] = f32::NAN;
    let err = metrics::validate_rollouts(&scenario, &bad).unwrap_err();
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
    rollouts.joint_scenes.truncate(1);
    assert!(metrics::validate_rollouts(&scenario, &rollouts).is_err());
    let m = metrics::score_scenario(&scenario, &rollouts, &MetricsConfig::challenge_2025())
        .expect("one rollout scores");
    // Rollout 0 has the official minADE row? Its ADE equals its own minADE.
    assert_eq!(
        m.average_displacement_error,
        m.min_average_displacement_error
    );
    assert!(m.metametric > 0.0 && m.metametric < 1.0, "{m:?}");
}
