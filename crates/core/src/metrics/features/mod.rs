//! Per-step metric features of one scene, one file per family:
//! [`kinematic`] (speeds, accelerations), [`interaction`] (distance to nearest object,
//! collision, time to collision), [`road_edge`] (distance to road edge, offroad) and
//! [`traffic_light`] (red-light violation). [`grid`] is the spatial index behind the map searches.

pub mod grid;
pub mod interaction;
pub mod kinematic;
pub mod road_edge;
pub mod traffic_light;

use super::scene::SceneTensors;
use road_edge::RoadEdges;
use traffic_light::TrafficLights;

/// Scenario data the features need besides the trajectories, built once per scenario.
#[derive(Debug, Clone)]
pub struct MapContext {
    pub road_edges: RoadEdges,
    pub traffic_lights: TrafficLights,
}

impl MapContext {
    pub fn new(scenario: &crate::Scenario) -> crate::Result<Self> {
        Ok(MapContext {
            road_edges: RoadEdges::new(scenario)?,
            traffic_lights: TrafficLights::new(scenario),
        })
    }
}

/// Every feature of the evaluated objects over the future steps, `[e · n_future + f]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneFeatures {
    pub linear_speed: Vec<f32>,
    pub linear_acceleration: Vec<f32>,
    pub angular_speed: Vec<f32>,
    pub angular_acceleration: Vec<f32>,
    pub distance_to_nearest_object: Vec<f32>,
    pub collision_per_step: Vec<bool>,
    pub time_to_collision: Vec<f32>,
    pub distance_to_road_edge: Vec<f32>,
    pub offroad_per_step: Vec<bool>,
    pub traffic_light_violation_per_step: Vec<bool>,
}

impl SceneFeatures {
    /// Computes all features of a scene (logged or simulated).
    pub fn compute(s: &SceneTensors, map: &MapContext) -> SceneFeatures {
        let (start, nf) = (s.future_start(), s.n_future());
        let mut k = [vec![], vec![], vec![], vec![]];
        for e in 0..s.n_eval {
            let kin = kinematic::kinematics(s.x_of(e), s.y_of(e), s.z_of(e), s.heading_of(e));
            for (dst, src) in k.iter_mut().zip([
                &kin.linear_speed,
                &kin.linear_acceleration,
                &kin.angular_speed,
                &kin.angular_acceleration,
            ]) {
                dst.extend_from_slice(&src[start..start + nf]);
            }
        }
        let [
            linear_speed,
            linear_acceleration,
            angular_speed,
            angular_acceleration,
        ] = k;
        let distance_to_nearest_object = interaction::distance_to_nearest_object(s);
        let distance_to_road_edge = road_edge::distance_to_road_edge(s, &map.road_edges);
        SceneFeatures {
            linear_speed,
            linear_acceleration,
            angular_speed,
            angular_acceleration,
            collision_per_step: interaction::collision_per_step(&distance_to_nearest_object),
            distance_to_nearest_object,
            time_to_collision: interaction::time_to_collision(s),
            offroad_per_step: road_edge::offroad_per_step(&distance_to_road_edge),
            distance_to_road_edge,
            traffic_light_violation_per_step: map.traffic_lights.violations(s),
        }
    }
}
