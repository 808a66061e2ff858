//! Constant-speed and IDM rollouts of the real WOMD scenario produce a submission our reader
//! decodes, with exactly the sim agents WOSAC requires × 32 rollouts × 80 steps.

use stopgo_core::io;
use stopgo_core::policy::{ConstantSpeed, IdmParams, IdmPolicy, Policy};
use stopgo_core::rollout::{self, RolloutConfig, SubmissionWriter};
use stopgo_core::submission::SubmissionMeta;
use stopgo_core::{Scenario, Submission};
use stopgo_tests::fixture;

const SCENARIO: &str = "womd/motion_data_one_scenario.tfrecord";

fn scenario() -> Option<Scenario> {
    let path = fixture(SCENARIO)?;
    Some(io::read_scenarios(&path).unwrap().remove(0))
}

fn write_and_read(policy: &dyn Policy, sc: &Scenario, tag: &str) -> Submission {
    let r = rollout::run(policy, sc, &RolloutConfig::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("stopgo-rollout-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("submission.binproto");
    let mut w =
        SubmissionWriter::create(&path, &SubmissionMeta::for_method(&policy.name(), 0)).unwrap();
    w.push(&r.to_scenario_rollouts()).unwrap();
    assert_eq!(w.finish().unwrap(), vec![path.clone()]);
    let sub = io::read_submission(&path).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    sub
}

fn check_wosac_shape(sc: &Scenario, sub: &Submission) {
    let sim_ids: Vec<i32> = sc
        .sim_agent_indices()
        .iter()
        .map(|&i| sc.tracks[i].id)
        .collect();
    assert_eq!(sim_ids.len(), 50);
    assert_eq!(sub.meta.submission_type, Some(1));
    assert_eq!(sub.scenario_rollouts.len(), 1);
    let r = &sub.scenario_rollouts[0];
    assert_eq!(r.scenario_id, sc.id);
    assert_eq!(r.joint_scenes.len(), 32);
    for scene in &r.joint_scenes {
        let ids: Vec<i32> = scene.trajectories.iter().map(|t| t.object_id).collect();
        assert_eq!(ids, sim_ids);
        for t in &scene.trajectories {
            assert_eq!(t.num_steps(), Some(80));
            for v in t.x.iter().chain(&t.y).chain(&t.z).chain(&t.heading) {
                assert!(v.is_finite());
            }
        }
    }
}

/// Largest distance an agent moves per 0.1 s step, m.
fn max_step(sub: &Submission) -> f32 {
    let mut m = 0.0f32;
    for scene in &sub.scenario_rollouts[0].joint_scenes {
        for t in &scene.trajectories {
            for k in 1..80 {
                m = m.max((t.center(k) - t.center(k - 1)).truncate().length());
            }
        }
    }
    m
}

#[test]
fn constant_speed_submission_decodes_with_required_agents() {
    let Some(sc) = scenario() else { return };
    let sub = write_and_read(&ConstantSpeed, &sc, "cv");
    check_wosac_shape(&sc, &sub);
    // Constant speed: every rollout is the same; the fastest agent moves < 4 m per step.
    let scenes = &sub.scenario_rollouts[0].joint_scenes;
    assert_eq!(scenes[0], scenes[31]);
    assert!(max_step(&sub) < 4.0);
}

#[test]
fn idm_submission_decodes_with_required_agents_and_moves_vehicles_along_lanes() {
    let Some(sc) = scenario() else { return };
    let idm = IdmPolicy::new(IdmParams::default()).unwrap();
    let sub = write_and_read(&idm, &sc, "idm");
    check_wosac_shape(&sc, &sub);
    // Speeds stay physical (below the 30 m/s desired speed plus slack).
    assert!(max_step(&sub) < 3.2, "max step {} m", max_step(&sub));
    // IDM differs from constant speed for some vehicles (it follows lanes and leaders).
    let cv = write_and_read(&ConstantSpeed, &sc, "cv2");
    let (a, b) = (
        &sub.scenario_rollouts[0].joint_scenes[0],
        &cv.scenario_rollouts[0].joint_scenes[0],
    );
    let differing = a
        .trajectories
        .iter()
        .zip(&b.trajectories)
        .filter(|(x, y)| (x.center(79) - y.center(79)).length() > 1.0)
        .count();
    assert!(
        differing >= 5,
        "only {differing} agents differ from constant speed"
    );
    // Deterministic given the seed.
    let again = rollout::run(&idm, &sc, &RolloutConfig::default()).unwrap();
    assert_eq!(
        again.to_scenario_rollouts(),
        sub.scenario_rollouts[0],
        "same seed, same rollouts"
    );
}
