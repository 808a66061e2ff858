//! Typed WOSAC metric configuration (`SimAgentMetricsConfig`, docs/wosac.md §1.4, §6): built-in
//! challenge configs, text-format loading and proto conversion.

use crate::error::{Error, Result};
use crate::proto as pb;
use pb::sim_agent_metrics_config as pbc;
use serde::{Deserialize, Serialize};

/// Proto default of both `additive_smoothing_pseudocount` fields.
pub const DEFAULT_PSEUDOCOUNT: f32 = 0.001;

/// How one feature's simulated samples become a probability for the logged value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Estimator {
    /// Histogram over `[min_val, max_val]` with `num_bins` equal bins and additive smoothing.
    Histogram {
        min_val: f32,
        max_val: f32,
        num_bins: u32,
        pseudocount: f32,
    },
    /// Gaussian kernel density with the given bandwidth (no challenge config uses it).
    KernelDensity { bandwidth: f32 },
    /// Boolean feature: a 2-bin histogram over [-0.5, 1.5].
    Bernoulli { pseudocount: f32 },
}

/// Settings of one feature (`FeatureConfig`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FeatureConfig {
    pub estimator: Estimator,
    /// Pool all steps into one distribution (true in every challenge config).
    pub independent_timesteps: bool,
    /// Weight in the meta-metric.
    pub metametric_weight: f32,
    /// Pool all evaluated objects into one distribution (scenario-generation track).
    pub aggregate_objects: bool,
}

impl FeatureConfig {
    fn hist(min_val: f32, max_val: f32, num_bins: u32, weight: f32) -> Self {
        FeatureConfig {
            estimator: Estimator::Histogram {
                min_val,
                max_val,
                num_bins,
                pseudocount: 0.1,
            },
            independent_timesteps: true,
            metametric_weight: weight,
            aggregate_objects: false,
        }
    }

    fn bernoulli(weight: f32) -> Self {
        FeatureConfig {
            estimator: Estimator::Bernoulli {
                pseudocount: DEFAULT_PSEUDOCOUNT,
            },
            independent_timesteps: false,
            metametric_weight: weight,
            aggregate_objects: false,
        }
    }
}

/// The ten WOSAC features, in proto field order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Feature {
    LinearSpeed,
    LinearAcceleration,
    AngularSpeed,
    AngularAcceleration,
    DistanceToNearestObject,
    CollisionIndication,
    TimeToCollision,
    DistanceToRoadEdge,
    OffroadIndication,
    TrafficLightViolation,
}

/// Meta-metric bucket of a feature (docs/wosac.md §5.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Bucket {
    Kinematic,
    Interactive,
    MapBased,
}

impl Feature {
    pub const ALL: [Feature; 10] = [
        Feature::LinearSpeed,
        Feature::LinearAcceleration,
        Feature::AngularSpeed,
        Feature::AngularAcceleration,
        Feature::DistanceToNearestObject,
        Feature::CollisionIndication,
        Feature::TimeToCollision,
        Feature::DistanceToRoadEdge,
        Feature::OffroadIndication,
        Feature::TrafficLightViolation,
    ];

    /// Proto field name of the feature config (`linear_speed`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Feature::LinearSpeed => "linear_speed",
            Feature::LinearAcceleration => "linear_acceleration",
            Feature::AngularSpeed => "angular_speed",
            Feature::AngularAcceleration => "angular_acceleration",
            Feature::DistanceToNearestObject => "distance_to_nearest_object",
            Feature::CollisionIndication => "collision_indication",
            Feature::TimeToCollision => "time_to_collision",
            Feature::DistanceToRoadEdge => "distance_to_road_edge",
            Feature::OffroadIndication => "offroad_indication",
            Feature::TrafficLightViolation => "traffic_light_violation",
        }
    }

    pub fn bucket(self) -> Bucket {
        match self {
            Feature::LinearSpeed
            | Feature::LinearAcceleration
            | Feature::AngularSpeed
            | Feature::AngularAcceleration => Bucket::Kinematic,
            Feature::DistanceToNearestObject
            | Feature::CollisionIndication
            | Feature::TimeToCollision => Bucket::Interactive,
            Feature::DistanceToRoadEdge
            | Feature::OffroadIndication
            | Feature::TrafficLightViolation => Bucket::MapBased,
        }
    }

    /// Whether the feature is one boolean per object and rollout (not a time series).
    pub fn is_scenario_level(self) -> bool {
        matches!(
            self,
            Feature::CollisionIndication
                | Feature::OffroadIndication
                | Feature::TrafficLightViolation
        )
    }
}

/// A complete `SimAgentMetricsConfig`: one [`FeatureConfig`] per [`Feature`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsConfig {
    /// Short name shown in reports ("challenge_2025", "freeway", a file name).
    pub name: String,
    pub linear_speed: FeatureConfig,
    pub linear_acceleration: FeatureConfig,
    pub angular_speed: FeatureConfig,
    pub angular_acceleration: FeatureConfig,
    pub distance_to_nearest_object: FeatureConfig,
    pub collision_indication: FeatureConfig,
    pub time_to_collision: FeatureConfig,
    pub distance_to_road_edge: FeatureConfig,
    pub offroad_indication: FeatureConfig,
    pub traffic_light_violation: FeatureConfig,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self::challenge_2025()
    }
}

impl MetricsConfig {
    /// `challenge_2025_sim_agents_config.textproto`, the config of the current challenge.
    #[allow(clippy::approx_constant)] // 3.14 is the official bound, not π
    pub fn challenge_2025() -> Self {
        MetricsConfig {
            name: "challenge_2025".into(),
            linear_speed: FeatureConfig::hist(0.0, 25.0, 10, 0.05),
            linear_acceleration: FeatureConfig::hist(-12.0, 12.0, 11, 0.05),
            angular_speed: FeatureConfig::hist(-0.628, 0.628, 11, 0.05),
            angular_acceleration: FeatureConfig::hist(-3.14, 3.14, 11, 0.05),
            distance_to_nearest_object: FeatureConfig::hist(-5.0, 40.0, 10, 0.1),
            collision_indication: FeatureConfig::bernoulli(0.25),
            time_to_collision: FeatureConfig::hist(0.0, 5.0, 10, 0.1),
            distance_to_road_edge: FeatureConfig::hist(-20.0, 40.0, 10, 0.05),
            offroad_indication: FeatureConfig::bernoulli(0.25),
            traffic_light_violation: FeatureConfig::bernoulli(0.05),
        }
    }

    /// `challenge_2024_config.textproto` as shipped in 2025 (traffic-light weight 0).
    pub fn challenge_2024() -> Self {
        MetricsConfig {
            name: "challenge_2024".into(),
            distance_to_road_edge: FeatureConfig::hist(-20.0, 40.0, 10, 0.1),
            traffic_light_violation: FeatureConfig::bernoulli(0.0),
            ..Self::challenge_2025()
        }
    }

    /// Freeway variant: the 2025 config with the linear-speed histogram widened to 0–40 m/s
    /// (16 bins of 2.5 m/s, the same bin width), so I-24 traffic at 30–36 m/s is not clipped
    /// into the last bin. Not comparable with published WOSAC numbers: report it beside the
    /// standard config, never instead of it.
    pub fn freeway() -> Self {
        MetricsConfig {
            name: "freeway".into(),
            linear_speed: FeatureConfig::hist(0.0, 40.0, 16, 0.05),
            ..Self::challenge_2025()
        }
    }

    /// A built-in config by name: `2025`, `2024`, `freeway` (also `challenge_2025`, ...).
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "2025" | "challenge_2025" | "challenge_2025_sim_agents" => Some(Self::challenge_2025()),
            "2024" | "challenge_2024" => Some(Self::challenge_2024()),
            "freeway" => Some(Self::freeway()),
            _ => None,
        }
    }

    /// The feature's settings.
    pub fn feature(&self, f: Feature) -> &FeatureConfig {
        match f {
            Feature::LinearSpeed => &self.linear_speed,
            Feature::LinearAcceleration => &self.linear_acceleration,
            Feature::AngularSpeed => &self.angular_speed,
            Feature::AngularAcceleration => &self.angular_acceleration,
            Feature::DistanceToNearestObject => &self.distance_to_nearest_object,
            Feature::CollisionIndication => &self.collision_indication,
            Feature::TimeToCollision => &self.time_to_collision,
            Feature::DistanceToRoadEdge => &self.distance_to_road_edge,
            Feature::OffroadIndication => &self.offroad_indication,
            Feature::TrafficLightViolation => &self.traffic_light_violation,
        }
    }

    fn feature_mut(&mut self, f: Feature) -> &mut FeatureConfig {
        match f {
            Feature::LinearSpeed => &mut self.linear_speed,
            Feature::LinearAcceleration => &mut self.linear_acceleration,
            Feature::AngularSpeed => &mut self.angular_speed,
            Feature::AngularAcceleration => &mut self.angular_acceleration,
            Feature::DistanceToNearestObject => &mut self.distance_to_nearest_object,
            Feature::CollisionIndication => &mut self.collision_indication,
            Feature::TimeToCollision => &mut self.time_to_collision,
            Feature::DistanceToRoadEdge => &mut self.distance_to_road_edge,
            Feature::OffroadIndication => &mut self.offroad_indication,
            Feature::TrafficLightViolation => &mut self.traffic_light_violation,
        }
    }

    /// Sum of the meta-metric weights of a bucket's features.
    pub fn bucket_weight(&self, b: Bucket) -> f32 {
        Feature::ALL
            .iter()
            .filter(|f| f.bucket() == b)
            .map(|f| self.feature(*f).metametric_weight)
            .sum()
    }

    /// Checks every estimator's parameters (what the reference would reject or divide by zero on).
    pub fn validate(&self) -> Result<()> {
        for f in Feature::ALL {
            let c = self.feature(f);
            let bad = |reason: String| {
                Err(Error::invalid(
                    format!("metrics config {}", f.name()),
                    reason,
                ))
            };
            match c.estimator {
                Estimator::Histogram {
                    min_val,
                    max_val,
                    num_bins,
                    pseudocount,
                } => {
                    if !(min_val.is_finite() && max_val.is_finite() && min_val < max_val) {
                        return bad(format!(
                            "histogram needs finite min_val < max_val, got {min_val}..{max_val}"
                        ));
                    }
                    if num_bins == 0 {
                        return bad("histogram num_bins must be at least 1".into());
                    }
                    if !(pseudocount.is_finite() && pseudocount >= 0.0) {
                        return bad(format!("pseudocount must be >= 0, got {pseudocount}"));
                    }
                }
                Estimator::KernelDensity { bandwidth } => {
                    if !(bandwidth.is_finite() && bandwidth > 0.0) {
                        return bad(format!(
                            "kernel_density bandwidth must be > 0, got {bandwidth}"
                        ));
                    }
                }
                Estimator::Bernoulli { pseudocount } => {
                    if !(pseudocount.is_finite() && pseudocount >= 0.0) {
                        return bad(format!("pseudocount must be >= 0, got {pseudocount}"));
                    }
                }
            }
            if !c.metametric_weight.is_finite() {
                return bad(format!(
                    "metametric_weight must be finite, got {}",
                    c.metametric_weight
                ));
            }
        }
        Ok(())
    }

    /// Converts a decoded proto config; every feature must have an estimator.
    pub fn from_proto(p: &pb::SimAgentMetricsConfig, name: &str) -> Result<Self> {
        let mut cfg = Self::challenge_2025();
        cfg.name = name.to_string();
        for f in Feature::ALL {
            let fc = proto_feature(p, f).ok_or_else(|| {
                Error::invalid(
                    format!("metrics config {name}"),
                    format!("feature `{}` is missing", f.name()),
                )
            })?;
            let estimator = match fc.estimator {
                Some(pbc::feature_config::Estimator::Histogram(h)) => Estimator::Histogram {
                    min_val: h.min_val(),
                    max_val: h.max_val(),
                    num_bins: u32::try_from(h.num_bins()).map_err(|_| {
                        Error::invalid(
                            format!("metrics config {name}"),
                            format!("{}: negative num_bins {}", f.name(), h.num_bins()),
                        )
                    })?,
                    pseudocount: h.additive_smoothing_pseudocount(),
                },
                Some(pbc::feature_config::Estimator::KernelDensity(k)) => {
                    Estimator::KernelDensity {
                        bandwidth: k.bandwidth(),
                    }
                }
                Some(pbc::feature_config::Estimator::Bernoulli(b)) => Estimator::Bernoulli {
                    pseudocount: b.additive_smoothing_pseudocount(),
                },
                None => {
                    return Err(Error::invalid(
                        format!("metrics config {name}"),
                        format!("feature `{}` has no estimator", f.name()),
                    ));
                }
            };
            *cfg.feature_mut(f) = FeatureConfig {
                estimator,
                independent_timesteps: fc.independent_timesteps(),
                metametric_weight: fc.metametric_weight(),
                aggregate_objects: fc.aggregate_objects(),
            };
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// The proto message (fields the reference leaves unset are written explicitly).
    pub fn to_proto(&self) -> pb::SimAgentMetricsConfig {
        let conv = |c: &FeatureConfig| pbc::FeatureConfig {
            estimator: Some(match c.estimator {
                Estimator::Histogram {
                    min_val,
                    max_val,
                    num_bins,
                    pseudocount,
                } => pbc::feature_config::Estimator::Histogram(pbc::HistogramEstimate {
                    min_val: Some(min_val),
                    max_val: Some(max_val),
                    num_bins: Some(num_bins as i32),
                    additive_smoothing_pseudocount: Some(pseudocount),
                }),
                Estimator::KernelDensity { bandwidth } => {
                    pbc::feature_config::Estimator::KernelDensity(pbc::KernelDensityEstimate {
                        bandwidth: Some(bandwidth),
                    })
                }
                Estimator::Bernoulli { pseudocount } => {
                    pbc::feature_config::Estimator::Bernoulli(pbc::BernoulliEstimate {
                        additive_smoothing_pseudocount: Some(pseudocount),
                    })
                }
            }),
            independent_timesteps: Some(c.independent_timesteps),
            metametric_weight: Some(c.metametric_weight),
            aggregate_objects: Some(c.aggregate_objects),
        };
        pb::SimAgentMetricsConfig {
            linear_speed: Some(conv(&self.linear_speed)),
            linear_acceleration: Some(conv(&self.linear_acceleration)),
            angular_speed: Some(conv(&self.angular_speed)),
            angular_acceleration: Some(conv(&self.angular_acceleration)),
            distance_to_nearest_object: Some(conv(&self.distance_to_nearest_object)),
            collision_indication: Some(conv(&self.collision_indication)),
            time_to_collision: Some(conv(&self.time_to_collision)),
            distance_to_road_edge: Some(conv(&self.distance_to_road_edge)),
            offroad_indication: Some(conv(&self.offroad_indication)),
            traffic_light_violation: Some(conv(&self.traffic_light_violation)),
        }
    }

    /// Parses an official config in protobuf text format (comments are ignored, so the
    /// `car.open_dataset` header of the official files does no harm).
    pub fn from_textproto(text: &str) -> Result<Self> {
        Self::from_textproto_named(text, "textproto")
    }

    /// Like [`Self::from_textproto`], naming the config (e.g. after its file).
    pub fn from_textproto_named(text: &str, name: &str) -> Result<Self> {
        use prost_reflect::{DescriptorPool, DynamicMessage};
        let what = || format!("metrics config {name}");
        let pool = DescriptorPool::decode(pb::DESCRIPTOR_SET)
            .map_err(|e| Error::invalid(what(), format!("descriptor set: {e}")))?;
        let desc = pool
            .get_message_by_name("waymo.open_dataset.SimAgentMetricsConfig")
            .ok_or_else(|| Error::invalid(what(), "SimAgentMetricsConfig not in descriptors"))?;
        let dynamic = DynamicMessage::parse_text_format(desc, text)
            .map_err(|e| Error::invalid(what(), format!("text format: {e}")))?;
        let p: pb::SimAgentMetricsConfig = dynamic
            .transcode_to()
            .map_err(|e| Error::invalid(what(), format!("transcode: {e}")))?;
        Self::from_proto(&p, name)
    }

    /// Reads a config textproto file.
    pub fn from_textproto_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("config");
        Self::from_textproto_named(&text, name).map_err(|e| match e {
            Error::Invalid { reason, .. } => Error::invalid(path.display().to_string(), reason),
            other => other,
        })
    }
}

fn proto_feature(p: &pb::SimAgentMetricsConfig, f: Feature) -> Option<&pbc::FeatureConfig> {
    match f {
        Feature::LinearSpeed => p.linear_speed.as_ref(),
        Feature::LinearAcceleration => p.linear_acceleration.as_ref(),
        Feature::AngularSpeed => p.angular_speed.as_ref(),
        Feature::AngularAcceleration => p.angular_acceleration.as_ref(),
        Feature::DistanceToNearestObject => p.distance_to_nearest_object.as_ref(),
        Feature::CollisionIndication => p.collision_indication.as_ref(),
        Feature::TimeToCollision => p.time_to_collision.as_ref(),
        Feature::DistanceToRoadEdge => p.distance_to_road_edge.as_ref(),
        Feature::OffroadIndication => p.offroad_indication.as_ref(),
        Feature::TrafficLightViolation => p.traffic_light_violation.as_ref(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> Option<String> {
        let p = crate::fixture::fixture(&format!("womd/{name}"))?;
        Some(std::fs::read_to_string(&p).expect("fixture reads"))
    }

    #[test]
    fn builtins_equal_official_textprotos_field_by_field() {
        for (file, builtin) in [
            (
                "challenge_2025_sim_agents_config.textproto",
                MetricsConfig::challenge_2025(),
            ),
            (
                "challenge_2024_config.textproto",
                MetricsConfig::challenge_2024(),
            ),
        ] {
            let Some(text) = fixture(file) else { return };
            let parsed = MetricsConfig::from_textproto(&text).expect(file);
            for f in Feature::ALL {
                let (a, b) = (parsed.feature(f), builtin.feature(f));
                // Bernoulli's independent_timesteps is unset (false) in the files.
                assert_eq!(a.estimator, b.estimator, "{file} {}", f.name());
                assert_eq!(
                    a.metametric_weight,
                    b.metametric_weight,
                    "{file} {}",
                    f.name()
                );
                assert_eq!(
                    a.aggregate_objects,
                    b.aggregate_objects,
                    "{file} {}",
                    f.name()
                );
                assert_eq!(
                    a.independent_timesteps,
                    b.independent_timesteps,
                    "{file} {}",
                    f.name()
                );
            }
        }
    }

    #[test]
    fn bernoulli_default_pseudocount_is_proto_default() {
        let Some(text) = fixture("test_config.textproto") else {
            return;
        };
        let c = MetricsConfig::from_textproto(&text).unwrap();
        assert_eq!(
            c.collision_indication.estimator,
            Estimator::Bernoulli { pseudocount: 0.001 }
        );
        assert_eq!(
            c.linear_acceleration.estimator,
            Estimator::Histogram {
                min_val: 0.0,
                max_val: 5.0,
                num_bins: 10,
                pseudocount: 0.1
            }
        );
        assert_eq!(c.linear_speed.metametric_weight, 1.0);
    }

    #[test]
    fn proto_round_trip_and_weights() {
        for c in [
            MetricsConfig::challenge_2025(),
            MetricsConfig::challenge_2024(),
            MetricsConfig::freeway(),
        ] {
            let back = MetricsConfig::from_proto(&c.to_proto(), &c.name).unwrap();
            assert_eq!(back, c);
        }
        let c = MetricsConfig::challenge_2025();
        assert!((c.bucket_weight(Bucket::Kinematic) - 0.20).abs() < 1e-6);
        assert!((c.bucket_weight(Bucket::Interactive) - 0.45).abs() < 1e-6);
        assert!((c.bucket_weight(Bucket::MapBased) - 0.35).abs() < 1e-6);
        let total: f32 = Feature::ALL
            .iter()
            .map(|f| c.feature(*f).metametric_weight)
            .sum();
        assert!((total - 1.0).abs() < 1e-6);
    }

    #[test]
    fn freeway_covers_36_mps_and_keeps_the_rest() {
        let f = MetricsConfig::freeway();
        let Estimator::Histogram { max_val, .. } = f.linear_speed.estimator else {
            panic!("histogram expected")
        };
        assert!(max_val > 36.0);
        let std = MetricsConfig::challenge_2025();
        for feat in &Feature::ALL[1..] {
            assert_eq!(f.feature(*feat), std.feature(*feat));
        }
    }

    #[test]
    fn bad_configs_are_rejected_with_the_feature_named() {
        let missing_tl = "linear_speed: { histogram: { min_val: 0 max_val: 1 num_bins: 2 } }";
        let e = MetricsConfig::from_textproto(missing_tl)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing"), "{e}");
        let mut p = MetricsConfig::challenge_2025().to_proto();
        p.traffic_light_violation = None;
        let e = MetricsConfig::from_proto(&p, "x").unwrap_err().to_string();
        assert!(e.contains("traffic_light_violation"), "{e}");
        let mut c = MetricsConfig::challenge_2025();
        c.time_to_collision.estimator = Estimator::Histogram {
            min_val: 5.0,
            max_val: 0.0,
            num_bins: 10,
            pseudocount: 0.1,
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("time_to_collision"), "{e}");
        assert!(MetricsConfig::from_textproto("not: a config").is_err());
    }
}
