//! WOSAC realism metrics at parity with the official implementation (docs/wosac.md).
//!
//! Where things are:
//! * [`config`] — `SimAgentMetricsConfig` as [`MetricsConfig`]: built-in 2025 / 2024 / freeway
//!   configs, text-format loading.
//! * [`scene`] — [`scene::SceneTensors`], the float32 trajectory tensors of the log and of
//!   each rollout.
//! * [`features`] — `kinematic.rs` (speeds, accelerations), `interaction.rs` (distance to
//!   nearest object, collision, time to collision), `road_edge.rs` (distance to road edge,
//!   offroad), `traffic_light.rs` (red-light violation).
//! * [`estimators`] — histogram / Bernoulli / KDE likelihoods.
//! * [`ade`] — ADE and minADE.
//! * [`bootstrap`] — percentile-bootstrap intervals of scenario means.
//! * [`evaluation`] — [`Evaluation`], the one scoring path: features once per scenario, every
//!   config, aggregates and intervals.
//! * [`fixture`] — a small hand-built scenario with rollouts and its recorded scores
//!   ([`DEMO_EXPECTED`]), for tests in Rust and in wasm.
//! * submission rules are in [`crate::submission::validate`], angle wrapping in
//!   [`crate::geometry`].
//! * this file — per-scenario scores ([`score_scenario`]) and dataset aggregation ([`aggregate`]).

pub mod ade;
pub mod bootstrap;
pub mod config;
pub mod estimators;
pub mod evaluation;
pub mod features;
#[cfg(any(test, feature = "testing"))]
pub mod fixture;
pub mod scene;

pub use config::{Bucket, Estimator, Feature, FeatureConfig, MetricsConfig};
pub use evaluation::Evaluation;

use crate::error::Result;
use crate::proto as pb;
use crate::scenario::Scenario;
use crate::submission::ScenarioRollouts;
use crate::submission::validate::{ValidationMode, validate_rollouts_with};
use estimators::{Layout, log_likelihoods, masked_mean_exp};
use features::{MapContext, SceneFeatures};
use scene::SceneTensors;
use serde::{Deserialize, Serialize};

/// Scores of one scenario (`SimAgentMetrics`, official field names).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ScenarioMetrics {
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub scenario_id: String,
    pub metametric: f32,
    pub average_displacement_error: f32,
    pub min_average_displacement_error: f32,
    pub linear_speed_likelihood: f32,
    pub linear_acceleration_likelihood: f32,
    pub angular_speed_likelihood: f32,
    pub angular_acceleration_likelihood: f32,
    pub distance_to_nearest_object_likelihood: f32,
    pub collision_indication_likelihood: f32,
    pub time_to_collision_likelihood: f32,
    pub distance_to_road_edge_likelihood: f32,
    pub offroad_indication_likelihood: f32,
    pub traffic_light_violation_likelihood: f32,
    pub simulated_collision_rate: f32,
    pub simulated_offroad_rate: f32,
    pub simulated_traffic_light_violation_rate: f32,
}

impl ScenarioMetrics {
    /// The likelihood score of one feature.
    pub fn likelihood(&self, f: Feature) -> f32 {
        match f {
            Feature::LinearSpeed => self.linear_speed_likelihood,
            Feature::LinearAcceleration => self.linear_acceleration_likelihood,
            Feature::AngularSpeed => self.angular_speed_likelihood,
            Feature::AngularAcceleration => self.angular_acceleration_likelihood,
            Feature::DistanceToNearestObject => self.distance_to_nearest_object_likelihood,
            Feature::CollisionIndication => self.collision_indication_likelihood,
            Feature::TimeToCollision => self.time_to_collision_likelihood,
            Feature::DistanceToRoadEdge => self.distance_to_road_edge_likelihood,
            Feature::OffroadIndication => self.offroad_indication_likelihood,
            Feature::TrafficLightViolation => self.traffic_light_violation_likelihood,
        }
    }

    /// Every numeric field with its official name, in proto order.
    pub fn fields(&self) -> [(&'static str, f32); 16] {
        [
            ("metametric", self.metametric),
            (
                "average_displacement_error",
                self.average_displacement_error,
            ),
            (
                "min_average_displacement_error",
                self.min_average_displacement_error,
            ),
            ("linear_speed_likelihood", self.linear_speed_likelihood),
            (
                "linear_acceleration_likelihood",
                self.linear_acceleration_likelihood,
            ),
            ("angular_speed_likelihood", self.angular_speed_likelihood),
            (
                "angular_acceleration_likelihood",
                self.angular_acceleration_likelihood,
            ),
            (
                "distance_to_nearest_object_likelihood",
                self.distance_to_nearest_object_likelihood,
            ),
            (
                "collision_indication_likelihood",
                self.collision_indication_likelihood,
            ),
            (
                "time_to_collision_likelihood",
                self.time_to_collision_likelihood,
            ),
            (
                "distance_to_road_edge_likelihood",
                self.distance_to_road_edge_likelihood,
            ),
            (
                "offroad_indication_likelihood",
                self.offroad_indication_likelihood,
            ),
            (
                "traffic_light_violation_likelihood",
                self.traffic_light_violation_likelihood,
            ),
            ("simulated_collision_rate", self.simulated_collision_rate),
            ("simulated_offroad_rate", self.simulated_offroad_rate),
            (
                "simulated_traffic_light_violation_rate",
                self.simulated_traffic_light_violation_rate,
            ),
        ]
    }

    fn fields_mut(&mut self) -> [&mut f32; 16] {
        [
            &mut self.metametric,
            &mut self.average_displacement_error,
            &mut self.min_average_displacement_error,
            &mut self.linear_speed_likelihood,
            &mut self.linear_acceleration_likelihood,
            &mut self.angular_speed_likelihood,
            &mut self.angular_acceleration_likelihood,
            &mut self.distance_to_nearest_object_likelihood,
            &mut self.collision_indication_likelihood,
            &mut self.time_to_collision_likelihood,
            &mut self.distance_to_road_edge_likelihood,
            &mut self.offroad_indication_likelihood,
            &mut self.traffic_light_violation_likelihood,
            &mut self.simulated_collision_rate,
            &mut self.simulated_offroad_rate,
            &mut self.simulated_traffic_light_violation_rate,
        ]
    }

    /// As the `SimAgentMetrics` proto message.
    pub fn to_proto(&self) -> pb::SimAgentMetrics {
        pb::SimAgentMetrics {
            scenario_id: (!self.scenario_id.is_empty()).then(|| self.scenario_id.clone()),
            metametric: Some(self.metametric),
            average_displacement_error: Some(self.average_displacement_error),
            min_average_displacement_error: Some(self.min_average_displacement_error),
            linear_speed_likelihood: Some(self.linear_speed_likelihood),
            linear_acceleration_likelihood: Some(self.linear_acceleration_likelihood),
            angular_speed_likelihood: Some(self.angular_speed_likelihood),
            angular_acceleration_likelihood: Some(self.angular_acceleration_likelihood),
            distance_to_nearest_object_likelihood: Some(self.distance_to_nearest_object_likelihood),
            collision_indication_likelihood: Some(self.collision_indication_likelihood),
            time_to_collision_likelihood: Some(self.time_to_collision_likelihood),
            distance_to_road_edge_likelihood: Some(self.distance_to_road_edge_likelihood),
            offroad_indication_likelihood: Some(self.offroad_indication_likelihood),
            traffic_light_violation_likelihood: Some(self.traffic_light_violation_likelihood),
            simulated_collision_rate: Some(self.simulated_collision_rate),
            simulated_offroad_rate: Some(self.simulated_offroad_rate),
            simulated_traffic_light_violation_rate: Some(
                self.simulated_traffic_light_violation_rate,
            ),
        }
    }
}

/// Bucketed dataset scores (`SimAgentsBucketedMetrics`): the paper's columns.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BucketedMetrics {
    pub realism_meta_metric: f32,
    pub kinematic_metrics: f32,
    pub interactive_metrics: f32,
    pub map_based_metrics: f32,
    pub min_ade: f32,
    pub simulated_collision_rate: f32,
    pub simulated_offroad_rate: f32,
    pub simulated_traffic_light_violation_rate: f32,
}

/// Scores over a set of scenarios: field means and the bucketed view.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DatasetMetrics {
    pub config: String,
    pub num_scenarios: usize,
    /// Arithmetic mean of every per-scenario field.
    pub metrics: ScenarioMetrics,
    pub bucketed_metrics: BucketedMetrics,
}

/// Features of the log and every rollout of one scenario, ready for scoring.
#[derive(Debug, Clone)]
pub struct ScenarioFeatures {
    pub log: SceneFeatures,
    pub sim: Vec<SceneFeatures>,
    /// Per rollout: ADE of each evaluated object.
    pub ade: Vec<Vec<f32>>,
    /// Log validity of the evaluated objects on the future steps, `[e · n_future + f]`.
    pub valid: Vec<bool>,
    pub is_vehicle: Vec<bool>,
    pub n_eval: usize,
    pub n_future: usize,
}

/// Validates the rollouts (leniently: any number ≥ 1) and computes every feature.
pub fn scenario_features(
    scenario: &Scenario,
    rollouts: &ScenarioRollouts,
    parallel: bool,
) -> Result<ScenarioFeatures> {
    validate_rollouts_with(scenario, rollouts, ValidationMode::Lenient)?;
    let log = SceneTensors::logged(scenario)?;
    let map = MapContext::new(scenario)?;
    let one = |j: &crate::submission::JointScene| -> Result<(SceneFeatures, Vec<f32>)> {
        let sim = SceneTensors::simulated(&log, j)?;
        Ok((
            SceneFeatures::compute(&sim, &map),
            ade::average_displacement_errors(&sim, &log),
        ))
    };
    let per_rollout: Vec<(SceneFeatures, Vec<f32>)> = if parallel {
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            rollouts
                .joint_scenes
                .par_iter()
                .map(one)
                .collect::<Result<_>>()?
        }
        #[cfg(not(feature = "parallel"))]
        {
            rollouts
                .joint_scenes
                .iter()
                .map(one)
                .collect::<Result<_>>()?
        }
    } else {
        rollouts
            .joint_scenes
            .iter()
            .map(one)
            .collect::<Result<_>>()?
    };
    let (sim, ade): (Vec<_>, Vec<_>) = per_rollout.into_iter().unzip();
    let (start, nf) = (log.future_start(), log.n_future());
    let valid = (0..log.n_eval)
        .flat_map(|e| log.valid_of(e)[start..start + nf].to_vec())
        .collect();
    Ok(ScenarioFeatures {
        log: SceneFeatures::compute(&log, &map),
        sim,
        ade,
        valid,
        is_vehicle: features::interaction::is_vehicle(&log),
        n_eval: log.n_eval,
        n_future: nf,
    })
}

/// Scores one scenario's rollouts (any number ≥ 1; the challenge uses 32). Uses rayon over
/// rollouts when the `parallel` feature is on.
pub fn score_scenario(
    scenario: &Scenario,
    rollouts: &ScenarioRollouts,
    config: &MetricsConfig,
) -> Result<ScenarioMetrics> {
    config.validate()?;
    let f = scenario_features(scenario, rollouts, cfg!(feature = "parallel"))?;
    Ok(score_features(&scenario.id, &f, config))
}

/// [`score_scenario`] on the calling thread only.
pub fn score_scenario_single_threaded(
    scenario: &Scenario,
    rollouts: &ScenarioRollouts,
    config: &MetricsConfig,
) -> Result<ScenarioMetrics> {
    config.validate()?;
    let f = scenario_features(scenario, rollouts, false)?;
    Ok(score_features(&scenario.id, &f, config))
}

/// Scores already-computed features under a config (several configs can share one feature
/// pass, e.g. the standard and the freeway numbers).
pub fn score_features(
    scenario_id: &str,
    f: &ScenarioFeatures,
    config: &MetricsConfig,
) -> ScenarioMetrics {
    let (n_eval, nf, n_r) = (f.n_eval, f.n_future, f.sim.len());
    let mut m = ScenarioMetrics {
        scenario_id: scenario_id.to_string(),
        ..Default::default()
    };
    let per_object = |get: &dyn Fn(usize, usize) -> bool| -> Vec<bool> {
        (0..n_eval * nf).map(|i| get(i / nf, i % nf)).collect()
    };
    let sv: Vec<bool> = (0..n_eval)
        .flat_map(|e| features::kinematic::speed_validity(&f.valid[e * nf..(e + 1) * nf]))
        .collect();
    let av: Vec<bool> = (0..n_eval)
        .flat_map(|e| features::kinematic::acceleration_validity(&f.valid[e * nf..(e + 1) * nf]))
        .collect();
    let ttc_mask = per_object(&|e, t| f.valid[e * nf + t] && f.is_vehicle[e]);

    let series = |feat: Feature, pick: &dyn Fn(&SceneFeatures) -> &Vec<f32>, mask: &[bool]| {
        let c = config.feature(feat);
        let sim: Vec<f32> = f.sim.iter().flat_map(|s| pick(s).iter().copied()).collect();
        let layout = Layout {
            n_rollouts: n_r,
            n_objects: n_eval,
            n_steps: nf,
            independent_timesteps: c.independent_timesteps,
            aggregate_objects: c.aggregate_objects,
        };
        masked_mean_exp(
            &log_likelihoods(&c.estimator, pick(&f.log), &sim, layout),
            mask,
        )
    };
    m.linear_speed_likelihood = series(Feature::LinearSpeed, &|s| &s.linear_speed, &sv);
    m.linear_acceleration_likelihood = series(
        Feature::LinearAcceleration,
        &|s| &s.linear_acceleration,
        &av,
    );
    m.angular_speed_likelihood = series(Feature::AngularSpeed, &|s| &s.angular_speed, &sv);
    m.angular_acceleration_likelihood = series(
        Feature::AngularAcceleration,
        &|s| &s.angular_acceleration,
        &av,
    );
    m.distance_to_nearest_object_likelihood = series(
        Feature::DistanceToNearestObject,
        &|s| &s.distance_to_nearest_object,
        &f.valid,
    );
    m.time_to_collision_likelihood = series(
        Feature::TimeToCollision,
        &|s| &s.time_to_collision,
        &ttc_mask,
    );
    m.distance_to_road_edge_likelihood = series(
        Feature::DistanceToRoadEdge,
        &|s| &s.distance_to_road_edge,
        &f.valid,
    );

    // Scenario-level indications: any masked step per object.
    let indication = |per_step: &[bool], vehicles_only: bool| -> Vec<f32> {
        (0..n_eval)
            .map(|e| {
                let on = (!vehicles_only || f.is_vehicle[e])
                    && (0..nf).any(|t| f.valid[e * nf + t] && per_step[e * nf + t]);
                if on { 1.0 } else { 0.0 }
            })
            .collect()
    };
    let boolean =
        |feat: Feature, pick: &dyn Fn(&SceneFeatures) -> &Vec<bool>, vehicles_only: bool| {
            let c = config.feature(feat);
            let log = indication(pick(&f.log), vehicles_only);
            let sim: Vec<f32> = f
                .sim
                .iter()
                .flat_map(|s| indication(pick(s), vehicles_only))
                .collect();
            let layout = Layout {
                n_rollouts: n_r,
                n_objects: n_eval,
                n_steps: 1,
                independent_timesteps: c.independent_timesteps,
                aggregate_objects: c.aggregate_objects,
            };
            let ll = log_likelihoods(&c.estimator, &log, &sim, layout);
            masked_mean_exp(&ll, &vec![true; n_eval])
        };
    m.collision_indication_likelihood = boolean(
        Feature::CollisionIndication,
        &|s| &s.collision_per_step,
        false,
    );
    m.offroad_indication_likelihood =
        boolean(Feature::OffroadIndication, &|s| &s.offroad_per_step, false);
    m.traffic_light_violation_likelihood = boolean(
        Feature::TrafficLightViolation,
        &|s| &s.traffic_light_violation_per_step,
        true,
    );
    let rate = |pick: &dyn Fn(&SceneFeatures) -> &Vec<bool>| -> f32 {
        let hits: f32 = f.sim.iter().flat_map(|s| indication(pick(s), false)).sum();
        hits / (n_r * n_eval) as f32
    };
    m.simulated_collision_rate = rate(&|s| &s.collision_per_step);
    m.simulated_offroad_rate = rate(&|s| &s.offroad_per_step);
    m.simulated_traffic_light_violation_rate = rate(&|s| &s.traffic_light_violation_per_step);

    (
        m.average_displacement_error,
        m.min_average_displacement_error,
    ) = ade::ade_and_min_ade(&f.ade);
    m.metametric = Feature::ALL
        .iter()
        .map(|feat| config.feature(*feat).metametric_weight * m.likelihood(*feat))
        .sum();
    m
}

/// Dataset scores: the mean of every field over scenarios, and the buckets
/// `Σ w·score / Σ w` of the mean likelihoods (NaN for a bucket whose weights sum to 0, and
/// everything NaN for an empty slice).
pub fn aggregate(scenarios: &[ScenarioMetrics], config: &MetricsConfig) -> DatasetMetrics {
    let mut mean = ScenarioMetrics::default();
    let n = scenarios.len();
    let mut sums = [0.0f64; 16];
    for s in scenarios {
        for (acc, (_, v)) in sums.iter_mut().zip(s.fields()) {
            *acc += v as f64;
        }
    }
    for (dst, sum) in mean.fields_mut().into_iter().zip(sums) {
        *dst = (sum / n as f64) as f32;
    }
    let bucket = |b: Bucket| -> f32 {
        let w = config.bucket_weight(b);
        let s: f32 = Feature::ALL
            .iter()
            .filter(|f| f.bucket() == b)
            .map(|f| config.feature(*f).metametric_weight * mean.likelihood(*f))
            .sum();
        if w == 0.0 { f32::NAN } else { s / w }
    };
    let bucketed_metrics = BucketedMetrics {
        realism_meta_metric: mean.metametric,
        kinematic_metrics: bucket(Bucket::Kinematic),
        interactive_metrics: bucket(Bucket::Interactive),
        map_based_metrics: bucket(Bucket::MapBased),
        min_ade: mean.min_average_displacement_error,
        simulated_collision_rate: mean.simulated_collision_rate,
        simulated_offroad_rate: mean.simulated_offroad_rate,
        simulated_traffic_light_violation_rate: mean.simulated_traffic_light_violation_rate,
    };
    DatasetMetrics {
        config: config.name.clone(),
        num_scenarios: n,
        metrics: mean,
        bucketed_metrics,
    }
}

/// Scores of [`fixture::scenario`] with 1 and 32 [`fixture::rollouts`] under the 2025 config, as
/// computed natively (x86-64); the browser test in `web/tests/metrics.rs` checks the same values.
/// A regression check, not a reference: recorded from this code's own output, so it catches
/// changes (and native/wasm drift), not errors present when it was recorded; correctness
/// against the official metrics is `tests/tests/wosac_parity.rs`.
pub const DEMO_EXPECTED: [(usize, [f32; 16]); 2] = [
    (
        1,
        [
            0.81191856, 3.975436, 3.975436, 0.20555109, 0.94944257, 0.96300864, 0.9383477,
            0.2757736, 0.99900204, 0.38025767, 0.88093585, 0.99900204, 0.99900204, 0.6666667,
            0.33333334, 0.33333334,
        ],
    ),
    (
        32,
        [
            0.80438024, 2.6005988, 0.18899499, 0.635269, 0.9644637, 0.9746203, 0.94963104,
            0.3098954, 0.99996877, 0.38255125, 0.8639676, 0.99996877, 0.31507212, 0.6666667,
            0.33333334, 0.65625,
        ],
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixture_scenario_scores_are_the_recorded_constants() {
        let s = fixture::scenario();
        for (n, want) in DEMO_EXPECTED {
            let r = fixture::rollouts(n);
            let m =
                score_scenario_single_threaded(&s, &r, &MetricsConfig::challenge_2025()).unwrap();
            let got: Vec<f32> = m.fields().iter().map(|(_, v)| *v).collect();
            assert_eq!(got, want, "{n} rollouts");
            assert_eq!(
                score_scenario(&s, &r, &MetricsConfig::challenge_2025()).unwrap(),
                m
            );
        }
    }

    #[test]
    fn aggregate_means_and_buckets() {
        let c = MetricsConfig::challenge_2025();
        let mut a = ScenarioMetrics {
            metametric: 0.5,
            linear_speed_likelihood: 0.2,
            linear_acceleration_likelihood: 0.4,
            angular_speed_likelihood: 0.6,
            angular_acceleration_likelihood: 0.8,
            min_average_displacement_error: 1.0,
            ..Default::default()
        };
        let b = ScenarioMetrics {
            metametric: 0.7,
            min_average_displacement_error: 3.0,
            ..a.clone()
        };
        a.distance_to_nearest_object_likelihood = 1.0;
        let d = aggregate(&[a, b], &c);
        assert_eq!(d.num_scenarios, 2);
        assert!((d.metrics.metametric - 0.6).abs() < 1e-6);
        assert!((d.bucketed_metrics.min_ade - 2.0).abs() < 1e-6);
        assert!((d.bucketed_metrics.kinematic_metrics - 0.5).abs() < 1e-6);
        // interactive = 0.10·0.5 / 0.45 (only distance_to_nearest_object is non-zero).
        assert!((d.bucketed_metrics.interactive_metrics - 0.05 / 0.45).abs() < 1e-6);
        let json = serde_json::to_value(&d).unwrap();
        assert!(json["metrics"]["min_average_displacement_error"].is_number());
        assert!(json["bucketed_metrics"]["realism_meta_metric"].is_number());
        assert!(aggregate(&[], &c).metrics.metametric.is_nan());
    }

    #[test]
    fn malformed_rollouts_are_listed() {
        use crate::error::SubmissionProblem::*;
        use crate::submission::validate::validate_rollouts;
        let s = fixture::scenario();
        let mut r = fixture::rollouts(2);
        r.scenario_id.clear();
        r.joint_scenes[0].trajectories.remove(1);
        r.joint_scenes[0].trajectories[0].object_id = 99;
        r.joint_scenes[1].trajectories[2].z.truncate(10);
        r.joint_scenes[1].trajectories[0].y[3] = f32::INFINITY;
        let dup = r.joint_scenes[1].trajectories[1].clone();
        r.joint_scenes[1].trajectories.push(dup);
        let e = validate_rollouts_with(&s, &r, ValidationMode::Lenient).unwrap_err();
        assert_eq!(e.problems[0], MissingScenarioId);
        assert!(e.problems.contains(&NotASimAgent {
            scene: 0,
            object_id: 99
        }));
        assert!(e.problems.contains(&MissingAgent {
            scene: 0,
            object_id: 10
        }));
        assert!(e.problems.contains(&MissingAgent {
            scene: 0,
            object_id: 11
        }));
        assert!(e.problems.contains(&WrongStepCount {
            scene: 1,
            object_id: 12,
            field: "center_z",
            expected: 80,
            found: 10
        }));
        assert!(e.problems.contains(&NonFinite {
            scene: 1,
            object_id: 10,
            field: "center_y",
            step: 3,
            value: f32::INFINITY
        }));
        assert!(e.problems.contains(&DuplicateAgent {
            scene: 1,
            object_id: 11
        }));
        assert_eq!(e.problems.len(), 7, "{e}");
        // Strict mode adds the rollout count; an empty rollout set fails even leniently.
        let strict = validate_rollouts(&s, &r).unwrap_err();
        assert_eq!(strict.problems.len(), 8);
        let mut none = fixture::rollouts(1);
        none.joint_scenes.clear();
        assert!(validate_rollouts_with(&s, &none, ValidationMode::Lenient).is_err());
        let mut wrong = fixture::rollouts(1);
        wrong.scenario_id = "other".into();
        let msg = score_scenario(&s, &wrong, &MetricsConfig::challenge_2025())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("\"other\""), "{msg}");
    }

    #[test]
    fn scenario_without_road_edges_is_a_clear_error() {
        let mut s = fixture::scenario();
        s.map_features
            .retain(|f| !matches!(f.kind, crate::scenario::MapFeatureKind::RoadEdge(_)));
        let e = score_scenario(&s, &fixture::rollouts(1), &MetricsConfig::challenge_2025())
            .unwrap_err()
            .to_string();
        assert!(e.contains("no road edges"), "{e}");
    }
}
