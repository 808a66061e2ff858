//! Map features (Waymo `MapFeature`) and traffic-signal states as typed values.
//! Polylines are metres in the scenario frame; polygons are closed implicitly (last → first).

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Lane type (`LaneCenter.LaneType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LaneType {
    Undefined = 0,
    Freeway = 1,
    SurfaceStreet = 2,
    BikeLane = 3,
}

/// Painted line type (`RoadLine.RoadLineType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RoadLineType {
    Unknown = 0,
    BrokenSingleWhite = 1,
    SolidSingleWhite = 2,
    SolidDoubleWhite = 3,
    BrokenSingleYellow = 4,
    BrokenDoubleYellow = 5,
    SolidSingleYellow = 6,
    SolidDoubleYellow = 7,
    PassingDoubleYellow = 8,
}

impl RoadLineType {
    /// Whether the line is drawn broken (dashed).
    pub fn is_broken(self) -> bool {
        matches!(
            self,
            RoadLineType::BrokenSingleWhite
                | RoadLineType::BrokenSingleYellow
                | RoadLineType::BrokenDoubleYellow
        )
    }
}

/// Road edge type (`RoadEdge.RoadEdgeType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RoadEdgeType {
    Unknown = 0,
    Boundary = 1,
    Median = 2,
}

/// Traffic signal state of one lane (`TrafficSignalLaneState.State`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SignalState {
    Unknown = 0,
    ArrowStop = 1,
    ArrowCaution = 2,
    ArrowGo = 3,
    Stop = 4,
    Caution = 5,
    Go = 6,
    FlashingStop = 7,
    FlashingCaution = 8,
}

macro_rules! enum_from_i32 {
    ($t:ty, [$($v:ident),* $(,)?]) => {
        impl $t {
            /// Parses the wire value; `None` for values the schema does not define.
            pub fn from_i32(v: i32) -> Option<Self> {
                [$(<$t>::$v),*].into_iter().find(|e| *e as i32 == v)
            }
        }
    };
}
enum_from_i32!(LaneType, [Undefined, Freeway, SurfaceStreet, BikeLane]);
enum_from_i32!(
    RoadLineType,
    [
        Unknown,
        BrokenSingleWhite,
        SolidSingleWhite,
        SolidDoubleWhite,
        BrokenSingleYellow,
        BrokenDoubleYellow,
        SolidSingleYellow,
        SolidDoubleYellow,
        PassingDoubleYellow
    ]
);
enum_from_i32!(RoadEdgeType, [Unknown, Boundary, Median]);
enum_from_i32!(
    SignalState,
    [
        Unknown,
        ArrowStop,
        ArrowCaution,
        ArrowGo,
        Stop,
        Caution,
        Go,
        FlashingStop,
        FlashingCaution
    ]
);

/// A lane boundary stretch (`BoundarySegment`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BoundarySegment {
    pub lane_start_index: Option<i32>,
    pub lane_end_index: Option<i32>,
    pub boundary_feature_id: Option<i64>,
    pub boundary_type: Option<i32>,
}

/// A neighbouring lane stretch (`LaneNeighbor`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaneNeighbor {
    pub feature_id: Option<i64>,
    pub self_start_index: Option<i32>,
    pub self_end_index: Option<i32>,
    pub neighbor_start_index: Option<i32>,
    pub neighbor_end_index: Option<i32>,
    pub boundaries: Vec<BoundarySegment>,
}

/// A lane centre line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lane {
    pub speed_limit_mph: Option<f64>,
    pub lane_type: Option<LaneType>,
    pub interpolating: Option<bool>,
    pub polyline: Vec<DVec3>,
    pub entry_lanes: Vec<i64>,
    pub exit_lanes: Vec<i64>,
    pub left_boundaries: Vec<BoundarySegment>,
    pub right_boundaries: Vec<BoundarySegment>,
    pub left_neighbors: Vec<LaneNeighbor>,
    pub right_neighbors: Vec<LaneNeighbor>,
}

impl Lane {
    /// A lane with only type and polyline set.
    pub fn new(lane_type: LaneType, polyline: Vec<DVec3>) -> Self {
        Lane {
            speed_limit_mph: None,
            lane_type: Some(lane_type),
            interpolating: None,
            polyline,
            entry_lanes: vec![],
            exit_lanes: vec![],
            left_boundaries: vec![],
            right_boundaries: vec![],
            left_neighbors: vec![],
            right_neighbors: vec![],
        }
    }
}

/// A painted road line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadLine {
    pub line_type: Option<RoadLineType>,
    pub polyline: Vec<DVec3>,
}

/// A road edge; the road lies on the polyline's left.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadEdge {
    pub edge_type: Option<RoadEdgeType>,
    pub polyline: Vec<DVec3>,
}

/// A stop sign controlling some lanes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopSign {
    pub lanes: Vec<i64>,
    pub position: Option<DVec3>,
}

/// The geometry and attributes of one map feature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MapFeatureKind {
    Lane(Lane),
    RoadLine(RoadLine),
    RoadEdge(RoadEdge),
    StopSign(StopSign),
    Crosswalk(Vec<DVec3>),
    SpeedBump(Vec<DVec3>),
    Driveway(Vec<DVec3>),
    /// A feature with no `feature_data` set.
    Unset,
}

impl MapFeatureKind {
    /// Name used in reports (`lane`, `road_line`, ...), matching the proto field names.
    pub fn name(&self) -> &'static str {
        match self {
            MapFeatureKind::Lane(_) => "lane",
            MapFeatureKind::RoadLine(_) => "road_line",
            MapFeatureKind::RoadEdge(_) => "road_edge",
            MapFeatureKind::StopSign(_) => "stop_sign",
            MapFeatureKind::Crosswalk(_) => "crosswalk",
            MapFeatureKind::SpeedBump(_) => "speed_bump",
            MapFeatureKind::Driveway(_) => "driveway",
            MapFeatureKind::Unset => "unset",
        }
    }

    /// The feature's points: polyline, polygon or the stop sign position.
    pub fn points(&self) -> &[DVec3] {
        match self {
            MapFeatureKind::Lane(l) => &l.polyline,
            MapFeatureKind::RoadLine(l) => &l.polyline,
            MapFeatureKind::RoadEdge(e) => &e.polyline,
            MapFeatureKind::Crosswalk(p)
            | MapFeatureKind::SpeedBump(p)
            | MapFeatureKind::Driveway(p) => p,
            MapFeatureKind::StopSign(s) => s.position.as_slice(),
            MapFeatureKind::Unset => &[],
        }
    }
}

/// One map feature with its unique id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFeature {
    pub id: i64,
    pub kind: MapFeatureKind,
}

/// The signal state of one lane at one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrafficSignal {
    /// Id of the controlled lane feature.
    pub lane: i64,
    pub state: SignalState,
    pub stop_point: Option<DVec3>,
}
