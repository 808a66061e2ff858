//! Lossless conversion between the prost `Scenario` and the typed [`Scenario`].

use super::map_features::*;
use super::*;
use crate::error::Error;
use crate::proto as pb;
use glam::DVec3;

fn point_from(p: &pb::MapPoint) -> DVec3 {
    DVec3::new(p.x.unwrap_or(0.0), p.y.unwrap_or(0.0), p.z.unwrap_or(0.0))
}

fn point_to(p: DVec3) -> pb::MapPoint {
    pb::MapPoint {
        x: Some(p.x),
        y: Some(p.y),
        z: Some(p.z),
    }
}

fn points_from(v: &[pb::MapPoint]) -> Vec<DVec3> {
    v.iter().map(point_from).collect()
}

fn points_to(v: &[DVec3]) -> Vec<pb::MapPoint> {
    v.iter().copied().map(point_to).collect()
}

fn enum_opt<T>(
    v: Option<i32>,
    parse: fn(i32) -> Option<T>,
    what: &str,
) -> Result<Option<T>, Error> {
    v.map(|x| parse(x).ok_or_else(|| Error::invalid(what, format!("unknown enum value {x}"))))
        .transpose()
}

fn state_from(s: &pb::ObjectState) -> ObjectState {
    let mut bits = 0u16;
    let mut mark = |present: bool, bit: u16| {
        if present {
            bits |= bit
        }
    };
    mark(s.center_x.is_some(), Presence::CENTER_X);
    mark(s.center_y.is_some(), Presence::CENTER_Y);
    mark(s.center_z.is_some(), Presence::CENTER_Z);
    mark(s.length.is_some(), Presence::LENGTH);
    mark(s.width.is_some(), Presence::WIDTH);
    mark(s.height.is_some(), Presence::HEIGHT);
    mark(s.heading.is_some(), Presence::HEADING);
    mark(s.velocity_x.is_some(), Presence::VELOCITY_X);
    mark(s.velocity_y.is_some(), Presence::VELOCITY_Y);
    mark(s.valid.is_some(), Presence::VALID);
    ObjectState {
        center: DVec3::new(s.center_x(), s.center_y(), s.center_z()),
        size: Vec3::new(s.length(), s.width(), s.height()),
        heading: s.heading(),
        velocity: Vec2::new(s.velocity_x(), s.velocity_y()),
        valid: s.valid(),
        present: Presence(bits),
    }
}

fn state_to(s: &ObjectState) -> pb::ObjectState {
    let p = s.present;
    let f64_if = |bit, v: f64| p.has(bit).then_some(v);
    let f32_if = |bit, v: f32| p.has(bit).then_some(v);
    pb::ObjectState {
        center_x: f64_if(Presence::CENTER_X, s.center.x),
        center_y: f64_if(Presence::CENTER_Y, s.center.y),
        center_z: f64_if(Presence::CENTER_Z, s.center.z),
        length: f32_if(Presence::LENGTH, s.size.x),
        width: f32_if(Presence::WIDTH, s.size.y),
        height: f32_if(Presence::HEIGHT, s.size.z),
        heading: f32_if(Presence::HEADING, s.heading),
        velocity_x: f32_if(Presence::VELOCITY_X, s.velocity.x),
        velocity_y: f32_if(Presence::VELOCITY_Y, s.velocity.y),
        valid: p.has(Presence::VALID).then_some(s.valid),
    }
}

fn boundary_from(b: &pb::BoundarySegment) -> BoundarySegment {
    BoundarySegment {
        lane_start_index: b.lane_start_index,
        lane_end_index: b.lane_end_index,
        boundary_feature_id: b.boundary_feature_id,
        boundary_type: b.boundary_type,
    }
}

fn boundary_to(b: &BoundarySegment) -> pb::BoundarySegment {
    pb::BoundarySegment {
        lane_start_index: b.lane_start_index,
        lane_end_index: b.lane_end_index,
        boundary_feature_id: b.boundary_feature_id,
        boundary_type: b.boundary_type,
    }
}

fn neighbor_from(n: &pb::LaneNeighbor) -> LaneNeighbor {
    LaneNeighbor {
        feature_id: n.feature_id,
        self_start_index: n.self_start_index,
        self_end_index: n.self_end_index,
        neighbor_start_index: n.neighbor_start_index,
        neighbor_end_index: n.neighbor_end_index,
        boundaries: n.boundaries.iter().map(boundary_from).collect(),
    }
}

fn neighbor_to(n: &LaneNeighbor) -> pb::LaneNeighbor {
    pb::LaneNeighbor {
        feature_id: n.feature_id,
        self_start_index: n.self_start_index,
        self_end_index: n.self_end_index,
        neighbor_start_index: n.neighbor_start_index,
        neighbor_end_index: n.neighbor_end_index,
        boundaries: n.boundaries.iter().map(boundary_to).collect(),
    }
}

impl TryFrom<&pb::MapFeature> for MapFeature {
    type Error = Error;

    fn try_from(f: &pb::MapFeature) -> Result<Self, Error> {
        use pb::map_feature::FeatureData as D;
        let id = f.id();
        let what = format!("map feature {id}");
        let kind = match &f.feature_data {
            None => MapFeatureKind::Unset,
            Some(D::Lane(l)) => MapFeatureKind::Lane(Lane {
                speed_limit_mph: l.speed_limit_mph,
                lane_type: enum_opt(l.r#type, LaneType::from_i32, &what)?,
                interpolating: l.interpolating,
                polyline: points_from(&l.polyline),
                entry_lanes: l.entry_lanes.clone(),
                exit_lanes: l.exit_lanes.clone(),
                left_boundaries: l.left_boundaries.iter().map(boundary_from).collect(),
                right_boundaries: l.right_boundaries.iter().map(boundary_from).collect(),
                left_neighbors: l.left_neighbors.iter().map(neighbor_from).collect(),
                right_neighbors: l.right_neighbors.iter().map(neighbor_from).collect(),
            }),
            Some(D::RoadLine(l)) => MapFeatureKind::RoadLine(RoadLine {
                line_type: enum_opt(l.r#type, RoadLineType::from_i32, &what)?,
                polyline: points_from(&l.polyline),
            }),
            Some(D::RoadEdge(e)) => MapFeatureKind::RoadEdge(RoadEdge {
                edge_type: enum_opt(e.r#type, RoadEdgeType::from_i32, &what)?,
                polyline: points_from(&e.polyline),
            }),
            Some(D::StopSign(s)) => MapFeatureKind::StopSign(StopSign {
                lanes: s.lane.clone(),
                position: s.position.as_ref().map(point_from),
            }),
            Some(D::Crosswalk(c)) => MapFeatureKind::Crosswalk(points_from(&c.polygon)),
            Some(D::SpeedBump(c)) => MapFeatureKind::SpeedBump(points_from(&c.polygon)),
            Some(D::Driveway(c)) => MapFeatureKind::Driveway(points_from(&c.polygon)),
        };
        Ok(MapFeature { id, kind })
    }
}

impl From<&MapFeature> for pb::MapFeature {
    fn from(f: &MapFeature) -> Self {
        use pb::map_feature::FeatureData as D;
        let feature_data = match &f.kind {
            MapFeatureKind::Unset => None,
            MapFeatureKind::Lane(l) => Some(D::Lane(pb::LaneCenter {
                speed_limit_mph: l.speed_limit_mph,
                r#type: l.lane_type.map(|t| t as i32),
                interpolating: l.interpolating,
                polyline: points_to(&l.polyline),
                entry_lanes: l.entry_lanes.clone(),
                exit_lanes: l.exit_lanes.clone(),
                left_boundaries: l.left_boundaries.iter().map(boundary_to).collect(),
                right_boundaries: l.right_boundaries.iter().map(boundary_to).collect(),
                left_neighbors: l.left_neighbors.iter().map(neighbor_to).collect(),
                right_neighbors: l.right_neighbors.iter().map(neighbor_to).collect(),
            })),
            MapFeatureKind::RoadLine(l) => Some(D::RoadLine(pb::RoadLine {
                r#type: l.line_type.map(|t| t as i32),
                polyline: points_to(&l.polyline),
            })),
            MapFeatureKind::RoadEdge(e) => Some(D::RoadEdge(pb::RoadEdge {
                r#type: e.edge_type.map(|t| t as i32),
                polyline: points_to(&e.polyline),
            })),
            MapFeatureKind::StopSign(s) => Some(D::StopSign(pb::StopSign {
                lane: s.lanes.clone(),
                position: s.position.map(point_to),
            })),
            MapFeatureKind::Crosswalk(p) => Some(D::Crosswalk(pb::Crosswalk {
                polygon: points_to(p),
            })),
            MapFeatureKind::SpeedBump(p) => Some(D::SpeedBump(pb::SpeedBump {
                polygon: points_to(p),
            })),
            MapFeatureKind::Driveway(p) => Some(D::Driveway(pb::Driveway {
                polygon: points_to(p),
            })),
        };
        pb::MapFeature {
            id: Some(f.id),
            feature_data,
        }
    }
}

fn signal_from(s: &pb::TrafficSignalLaneState) -> Result<TrafficSignal, Error> {
    let state = s.state.unwrap_or(0);
    Ok(TrafficSignal {
        lane: s.lane(),
        state: SignalState::from_i32(state).ok_or_else(|| {
            Error::invalid(
                format!("signal of lane {}", s.lane()),
                format!("unknown state {state}"),
            )
        })?,
        stop_point: s.stop_point.as_ref().map(point_from),
    })
}

fn signal_to(s: &TrafficSignal) -> pb::TrafficSignalLaneState {
    pb::TrafficSignalLaneState {
        lane: Some(s.lane),
        state: Some(s.state as i32),
        stop_point: s.stop_point.map(point_to),
    }
}

impl TryFrom<pb::Scenario> for Scenario {
    type Error = Error;

    fn try_from(p: pb::Scenario) -> Result<Self, Error> {
        let id = p.scenario_id().to_string();
        let what = |w: &str| format!("scenario {id}: {w}");
        let n_tracks = p.tracks.len();
        let index = |v: i32, field: &str| -> Result<usize, Error> {
            usize::try_from(v)
                .ok()
                .filter(|&i| i < n_tracks)
                .ok_or_else(|| {
                    Error::invalid(
                        what(field),
                        format!("track index {v} outside 0..{n_tracks}"),
                    )
                })
        };
        let current = p.current_time_index();
        let current_index = usize::try_from(current)
            .ok()
            .filter(|&c| c < p.timestamps_seconds.len().max(1))
            .ok_or_else(|| {
                Error::invalid(
                    what("current_time_index"),
                    format!(
                        "{current} is outside the {} timestamps",
                        p.timestamps_seconds.len()
                    ),
                )
            })?;
        let mut tracks = Vec::with_capacity(n_tracks);
        for t in &p.tracks {
            let ty = t.object_type.unwrap_or(0);
            let object_type = ObjectType::from_i32(ty).ok_or_else(|| {
                Error::invalid(
                    what(&format!("track {}", t.id())),
                    format!("unknown object type {ty}"),
                )
            })?;
            if t.states.len() != p.timestamps_seconds.len() {
                return Err(Error::invalid(
                    what(&format!("track {}", t.id())),
                    format!(
                        "has {} states for {} timestamps (one state per timestamp, as the \
                         official reader requires)",
                        t.states.len(),
                        p.timestamps_seconds.len()
                    ),
                ));
            }
            tracks.push(Track {
                id: t.id(),
                object_type,
                states: t.states.iter().map(state_from).collect(),
            });
        }
        let map_features = p
            .map_features
            .iter()
            .map(MapFeature::try_from)
            .collect::<Result<Vec<_>, _>>()?;
        let dynamic_map_states = p
            .dynamic_map_states
            .iter()
            .map(|d| d.lane_states.iter().map(signal_from).collect())
            .collect::<Result<Vec<_>, _>>()?;
        let tracks_to_predict = p
            .tracks_to_predict
            .iter()
            .map(|r| {
                let d = r.difficulty.unwrap_or(0);
                Ok(RequiredPrediction {
                    track_index: index(r.track_index(), "tracks_to_predict")?,
                    difficulty: match d {
                        0 => Difficulty::None,
                        1 => Difficulty::Level1,
                        2 => Difficulty::Level2,
                        _ => {
                            return Err(Error::invalid(
                                what("tracks_to_predict"),
                                format!("unknown difficulty {d}"),
                            ));
                        }
                    },
                })
            })
            .collect::<Result<Vec<_>, Error>>()?;
        Ok(Scenario {
            sdc_track_index: p
                .sdc_track_index
                .map(|i| index(i, "sdc_track_index"))
                .transpose()?,
            id,
            timestamps: p.timestamps_seconds,
            current_index,
            tracks,
            dynamic_map_states,
            map_features,
            objects_of_interest: p.objects_of_interest,
            tracks_to_predict,
            sensors: SensorExtras {
                laser_frames: p.compressed_frame_laser_data,
                camera_frames: p.frame_camera_tokens,
            },
        })
    }
}

impl From<&Scenario> for pb::Scenario {
    fn from(s: &Scenario) -> Self {
        pb::Scenario {
            scenario_id: Some(s.id.clone()),
            timestamps_seconds: s.timestamps.clone(),
            current_time_index: Some(s.current_index as i32),
            tracks: s
                .tracks
                .iter()
                .map(|t| pb::Track {
                    id: Some(t.id),
                    object_type: Some(t.object_type.to_i32()),
                    states: t.states.iter().map(state_to).collect(),
                })
                .collect(),
            dynamic_map_states: s
                .dynamic_map_states
                .iter()
                .map(|d| pb::DynamicMapState {
                    lane_states: d.iter().map(signal_to).collect(),
                })
                .collect(),
            map_features: s.map_features.iter().map(pb::MapFeature::from).collect(),
            sdc_track_index: s.sdc_track_index.map(|i| i as i32),
            objects_of_interest: s.objects_of_interest.clone(),
            tracks_to_predict: s
                .tracks_to_predict
                .iter()
                .map(|r| pb::RequiredPrediction {
                    track_index: Some(r.track_index as i32),
                    difficulty: Some(r.difficulty as i32),
                })
                .collect(),
            compressed_frame_laser_data: s.sensors.laser_frames.clone(),
            frame_camera_tokens: s.sensors.camera_frames.clone(),
        }
    }
}

impl From<Scenario> for pb::Scenario {
    fn from(s: Scenario) -> Self {
        pb::Scenario::from(&s)
    }
}
