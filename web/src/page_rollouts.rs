//! In-page simulation: one rollout at a time (so a pool of Web Workers can share them out and
//! stream results), then WOSAC scores of the finished rollouts.

use stopgo_core::metrics::Evaluation;
use stopgo_core::policy::whatif::{Braking, HardBrake};
use stopgo_core::policy::{Policy, PolicyRegistry, Pose};
use stopgo_core::rollout::{Rollouts, rollout_batch, rollout_once, rollout_seed};
use stopgo_core::{Scenario, ScenarioRollouts};

/// Core's policies and the page's loaded SMART model, by name.
pub fn policy_registry() -> PolicyRegistry {
    let mut r = PolicyRegistry::builtin();
    r.register(crate::smart::registry_entry());
    r
}

/// The policy `method` with its argument (`idm`: IDM parameters as JSON; empty: none),
/// braking `brake` when given.
pub fn make_policy(
    method: &str,
    argument: &str,
    brake: Option<HardBrake>,
) -> Result<Box<dyn Policy>, String> {
    let argument = (!argument.trim().is_empty()).then_some(argument);
    let base = policy_registry()
        .build_parts(method, argument)
        .map_err(|e| e.to_string())?;
    Ok(match brake {
        Some(b) => Box::new(Braking {
            inner: base,
            brake: b,
        }),
        None => base,
    })
}

/// Longest horizon the page simulates, steps (60 s).
pub const MAX_HORIZON_STEPS: usize = 600;

/// Future steps of the log (what WOSAC scores).
pub fn log_horizon(scenario: &Scenario) -> Result<usize, String> {
    scenario
        .num_steps()
        .checked_sub(scenario.current_index + 1)
        .filter(|&n| n > 0)
        .ok_or_else(|| format!("scenario {} has no future steps to simulate", scenario.id))
}

/// The part of `r` WOSAC scores: every trajectory cut to the log's horizon (longer what-if
/// rollouts keep their first 8 s), after checking that each reaches it.
fn scored_part(scenario: &Scenario, r: &ScenarioRollouts) -> Result<ScenarioRollouts, String> {
    let steps = log_horizon(scenario)?;
    if let Some(n) = r
        .joint_scenes
        .iter()
        .flat_map(|j| &j.trajectories)
        .filter_map(|t| t.num_steps())
        .find(|&n| n < steps)
    {
        return Err(format!(
            "WOSAC scores need {:.1} s of rollout (the log's horizon); this one has {:.1} s",
            steps as f64 * 0.1,
            n as f64 * 0.1
        ));
    }
    let mut r = r.clone();
    for t in r
        .joint_scenes
        .iter_mut()
        .flat_map(|j| j.trajectories.iter_mut())
    {
        for v in [&mut t.x, &mut t.y, &mut t.z, &mut t.heading] {
            v.truncate(steps);
        }
        t.valid.truncate(steps);
    }
    Ok(r)
}

/// Checks rollouts (a loaded submission's) by the rules they are scored by (the log's horizon,
/// the scenario's sim agents once each, finite values; any number of joint scenes), every
/// problem listed.
pub fn check_rollouts(scenario: &Scenario, r: &ScenarioRollouts) -> Result<(), String> {
    use stopgo_core::submission::{ValidationMode, validate_rollouts_with};
    let r = scored_part(scenario, r)?;
    validate_rollouts_with(scenario, &r, ValidationMode::Lenient).map_err(|e| e.to_string())
}

/// WOSAC scores (2025 config and the freeway variant) of `r` on `scenario`, as JSON labelled
/// `method`; rollouts longer than the log are scored on the log's horizon.
pub fn score_json(
    scenario: &Scenario,
    r: &ScenarioRollouts,
    method: &str,
) -> Result<String, String> {
    let r = scored_part(scenario, r)?;
    // one feature pass for both configs, on this worker's thread
    let mut eval = Evaluation::challenge_and_freeway().single_threaded();
    let scored = eval.push(scenario, &r).map_err(|e| e.to_string())?;
    serde_json::to_string(&serde_json::json!({
        "method": method,
        "rollouts": r.joint_scenes.len(),
        "challenge_2025": scored[0],
        "buckets": eval.aggregate(0).bucketed_metrics,
        "freeway": scored[1],
    }))
    .map_err(|e| e.to_string())
}

/// N rollouts of one policy on one scenario, advanced one rollout per call.
pub struct RolloutJob {
    pub scenario: Scenario,
    policy: Box<dyn Policy>,
    agents: Vec<usize>,
    seed: u64,
    steps: usize,
    total: usize,
    done: Vec<Vec<Vec<Pose>>>,
}

impl RolloutJob {
    pub fn new(
        scenario: Scenario,
        policy: Box<dyn Policy>,
        rollouts: usize,
        seed: u64,
        horizon: Option<usize>,
    ) -> Result<Self, String> {
        if rollouts == 0 {
            return Err("at least one rollout".into());
        }
        let logged = log_horizon(&scenario)?;
        let steps = horizon.unwrap_or(logged);
        if !(1..=MAX_HORIZON_STEPS).contains(&steps) {
            return Err(format!(
                "horizon {:.1} s: choose 0.1 to {:.0} s",
                steps as f64 * 0.1,
                MAX_HORIZON_STEPS as f64 * 0.1
            ));
        }
        let agents = scenario.sim_agent_indices();
        if agents.is_empty() {
            return Err(format!(
                "scenario {}: no object is valid at the current step",
                scenario.id
            ));
        }
        Ok(RolloutJob {
            scenario,
            policy,
            agents,
            seed,
            steps,
            total: rollouts,
            done: Vec::new(),
        })
    }

    /// Runs the next rollout; `Ok(false)` once all are done.
    pub fn advance(&mut self) -> Result<bool, String> {
        if self.done.len() >= self.total {
            return Ok(false);
        }
        let poses = self.run(self.done.len())?;
        self.done.push(poses);
        Ok(self.done.len() < self.total)
    }

    /// Rollout `k` of the batch (its seed depends on `k` only), not stored.
    pub fn run(&self, k: usize) -> Result<Vec<Vec<Pose>>, String> {
        rollout_once(
            &self.policy,
            &self.scenario,
            &self.agents,
            rollout_seed(self.seed, k),
            self.steps,
        )
        .map_err(|e| e.to_string())
    }

    /// Rollout `k` alone as WOSAC's per-scenario message (one joint scene).
    pub fn run_one(&self, k: usize) -> Result<ScenarioRollouts, String> {
        Ok(self.package(vec![self.run(k)?]))
    }

    /// Rollouts `k..k + n` stepped as one batch (SMART evaluates them in one network pass
    /// per token step), each seeded by its index as in [`RolloutJob::run`].
    pub fn run_batch(&self, k: usize, n: usize) -> Result<ScenarioRollouts, String> {
        let end = (k + n.max(1)).min(self.total.max(k + 1));
        let seeds: Vec<u64> = (k..end).map(|i| rollout_seed(self.seed, i)).collect();
        let poses = rollout_batch(
            &self.policy,
            &self.scenario,
            &self.agents,
            &seeds,
            self.steps,
        )
        .map_err(|e| e.to_string())?;
        Ok(self.package(poses))
    }

    /// Rollouts per batch this method runs best with (1 where batching gains nothing).
    pub fn preferred_batch(&self) -> usize {
        self.policy.preferred_batch()
    }

    fn package(&self, poses: Vec<Vec<Vec<Pose>>>) -> ScenarioRollouts {
        Rollouts {
            scenario_id: self.scenario.id.clone(),
            agents: self.agents.clone(),
            object_ids: self
                .agents
                .iter()
                .map(|&a| self.scenario.tracks[a].id)
                .collect(),
            poses,
        }
        .to_scenario_rollouts()
    }

    pub fn method(&self) -> String {
        self.policy.name()
    }

    pub fn progress(&self) -> f64 {
        self.done.len() as f64 / self.total as f64
    }

    /// The finished rollouts as WOSAC's per-scenario message.
    pub fn rollouts(&self) -> ScenarioRollouts {
        self.package(self.done.clone())
    }

    /// WOSAC scores of the finished rollouts, as JSON.
    pub fn scores_json(&self) -> Result<String, String> {
        score_json(&self.scenario, &self.rollouts(), &self.policy.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn platoon() -> Scenario {
        use glam::{DVec3, Vec2, Vec3};
        use stopgo_core::scenario::{Lane, LaneType, MapFeature, MapFeatureKind, RoadEdge};
        use stopgo_core::{ObjectState, ObjectType, Track};
        let track = |id: i32, x0: f64, v: f64| {
            let states = (0..91)
                .map(|t| ObjectState {
                    center: DVec3::new(x0 + v * 0.1 * t as f64, 0.0, 0.0),
                    size: Vec3::new(4.5, 1.8, 1.5),
                    velocity: Vec2::new(v as f32, 0.0),
                    valid: true,
                    ..Default::default()
                })
                .collect();
            Track::new(id, ObjectType::Vehicle, states)
        };
        let line = |y: f64| {
            (0..=40)
                .map(|i| DVec3::new(i as f64 * 25.0 - 100.0, y, 0.0))
                .collect::<Vec<_>>()
        };
        let right = line(-1.83);
        let mut left = line(1.83);
        left.reverse();
        let timestamps = (0..91).map(|t| t as f64 * 0.1).collect();
        let tracks = vec![
            track(1, 0.0, 25.0),
            track(2, 40.0, 25.0),
            track(3, 80.0, 25.0),
        ];
        Scenario {
            map_features: vec![
                MapFeature {
                    id: 1,
                    kind: MapFeatureKind::Lane(Lane::new(LaneType::Freeway, line(0.0))),
                },
                MapFeature {
                    id: 2,
                    kind: MapFeatureKind::RoadEdge(RoadEdge {
                        edge_type: None,
                        polyline: right,
                    }),
                },
                MapFeature {
                    id: 3,
                    kind: MapFeatureKind::RoadEdge(RoadEdge {
                        edge_type: None,
                        polyline: left,
                    }),
                },
            ],
            sdc_track_index: Some(0),
            ..Scenario::new("platoon", timestamps, 10, tracks)
        }
    }

    /// Rollouts with a NaN coordinate (a hostile submission) are refused listing each,
    /// longer ones are checked on the log's horizon, good ones pass.
    #[test]
    fn check_rollouts_lists_non_finite_values_and_passes_good_ones() {
        let s = platoon();
        let mut sim = RolloutJob::new(
            s.clone(),
            make_policy("cv", "", None).unwrap(),
            2,
            1,
            Some(120),
        )
        .unwrap();
        while sim.advance().unwrap() {}
        let mut r = sim.rollouts();
        assert_eq!(check_rollouts(&s, &r), Ok(()));
        r.joint_scenes[1].trajectories[2].x[5] = f32::NAN;
        r.joint_scenes[1].trajectories[2].x[100] = f32::NAN; // past the log's 8 s: not scored
        let e = check_rollouts(&s, &r).unwrap_err();
        assert!(e.contains("break the submission rules (1 problem)"), "{e}");
        assert!(
            e.contains("joint scene 1, object 3: center_x[5] is NaN"),
            "{e}"
        );
    }

    #[test]
    fn log_replay_scores_near_perfect_and_idm_runs() {
        let s = platoon();
        let mut sim =
            RolloutJob::new(s.clone(), make_policy("log", "", None).unwrap(), 4, 1, None).unwrap();
        while sim.advance().unwrap() {}
        assert_eq!(sim.progress(), 1.0);
        let r = sim.rollouts();
        assert_eq!(r.joint_scenes.len(), 4);
        assert_eq!(r.joint_scenes[0].trajectories.len(), 3);
        let v: serde_json::Value = serde_json::from_str(&sim.scores_json().unwrap()).unwrap();
        let ade = v["challenge_2025"]["min_average_displacement_error"]
            .as_f64()
            .unwrap();
        assert!(ade < 1e-4, "log replay ADE {ade}");

        let mut idm =
            RolloutJob::new(s.clone(), make_policy("idm", "", None).unwrap(), 2, 1, None).unwrap();
        while idm.advance().unwrap() {}
        let v: serde_json::Value = serde_json::from_str(&idm.scores_json().unwrap()).unwrap();
        assert!(v["challenge_2025"]["metametric"].as_f64().unwrap() > 0.0);

        // One rollout alone equals the same rollout of a batch; a 30 s horizon is scored on
        // the log's 8 s.
        let one = idm.run_one(1).unwrap();
        assert_eq!(one.joint_scenes[0], idm.rollouts().joint_scenes[1]);
        let long = RolloutJob::new(
            s.clone(),
            make_policy("idm", "", None).unwrap(),
            1,
            1,
            Some(300),
        )
        .unwrap();
        let r = long.run_one(0).unwrap();
        assert_eq!(r.joint_scenes[0].trajectories[0].x.len(), 300);
        let v: serde_json::Value =
            serde_json::from_str(&score_json(&s, &r, "idm").unwrap()).unwrap();
        assert!(v["challenge_2025"]["metametric"].as_f64().unwrap() > 0.0);
        let short = RolloutJob::new(
            s.clone(),
            make_policy("idm", "", None).unwrap(),
            1,
            1,
            Some(20),
        )
        .unwrap()
        .run_one(0)
        .unwrap();
        let e = score_json(&s, &short, "idm").unwrap_err();
        assert!(e.contains("8.0 s") && e.contains("2.0 s"), "{e}");
    }

    #[test]
    fn a_brake_slows_the_followers_one_after_another() {
        use crate::lanes::{Lanes, wave};
        use crate::scene::DrawnScene;
        let s = platoon();
        let lanes = Lanes::new(&s, stopgo_core::geometry::logged_travel_axis(&s));
        assert_eq!(lanes.chains.len(), 1);
        let brake = HardBrake {
            object_id: 3,
            from_step: 20,
            decel: 6.0,
            hold_steps: 0,
        };
        let policy = make_policy("idm", "", Some(brake)).unwrap();
        let sim = RolloutJob::new(s.clone(), policy, 1, 1, Some(150)).unwrap();
        let scene = DrawnScene::from_rollout(&s, &sim.run_one(0).unwrap(), 0).unwrap();
        assert_eq!(scene.num_steps(), 161);
        let w = wave(&scene, &lanes.assign(&scene), 3, 20);
        assert_eq!(w.iter().map(|r| r.id).collect::<Vec<_>>(), [2, 1]);
        assert!(w[0].vmin < w[0].v0 - 5.0, "{w:?}");
        let (t2, t1) = (w[0].t_drop.unwrap(), w[1].t_drop.unwrap());
        assert!(t2 > 2.0 && t1 > t2, "{w:?}");
    }

    #[test]
    fn bad_inputs_are_messages() {
        assert!(make_policy("smart?", "", None).is_err());
        assert!(make_policy("idm", "{not json", None).is_err());
        let s = platoon();
        assert!(
            RolloutJob::new(s.clone(), make_policy("cv", "", None).unwrap(), 0, 1, None).is_err()
        );
        assert!(RolloutJob::new(s, make_policy("cv", "", None).unwrap(), 1, 1, Some(601)).is_err());
    }
}
