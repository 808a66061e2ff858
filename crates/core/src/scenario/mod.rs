//! Typed scenario model over glam: metres, radians, seconds, per-step validity.
//!
//! [`Scenario`] mirrors Waymo's `Scenario` message one to one; `convert` maps it losslessly to
//! and from the prost types in [`crate::proto`].

mod convert;
pub mod map_features;
pub mod track_set;

pub use map_features::{
    BoundarySegment, Lane, LaneNeighbor, LaneType, MapFeature, MapFeatureKind, RoadEdge,
    RoadEdgeType, RoadLine, RoadLineType, SignalState, StopSign, TrafficSignal,
};
pub use track_set::{RawTrack, TrajectorySet};

use glam::{DVec3, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// Step length of WOMD / I24-MSD scenarios, seconds.
pub const STEP_SECONDS: f64 = 0.1;

/// Kind of road user (Waymo `Track.ObjectType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ObjectType {
    Unset = 0,
    Vehicle = 1,
    Pedestrian = 2,
    Cyclist = 3,
    Other = 4,
}

impl ObjectType {
    /// All types in wire order.
    pub const ALL: [ObjectType; 5] = [
        ObjectType::Unset,
        ObjectType::Vehicle,
        ObjectType::Pedestrian,
        ObjectType::Cyclist,
        ObjectType::Other,
    ];

    /// Wire value of the enum.
    pub fn to_i32(self) -> i32 {
        self as i32
    }

    /// Parses the wire value; `None` for values the schema does not define.
    pub fn from_i32(v: i32) -> Option<Self> {
        Self::ALL.get(usize::try_from(v).ok()?).copied()
    }

    /// Lower-case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            ObjectType::Unset => "unset",
            ObjectType::Vehicle => "vehicle",
            ObjectType::Pedestrian => "pedestrian",
            ObjectType::Cyclist => "cyclist",
            ObjectType::Other => "other",
        }
    }
}

/// Which optional `ObjectState` fields were present on the wire. Kept so that writing what was
/// read reproduces the same message (invalid states often carry only `center_z` and `valid`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Presence(pub u16);

impl Presence {
    pub const CENTER_X: u16 = 1 << 0;
    pub const CENTER_Y: u16 = 1 << 1;
    pub const CENTER_Z: u16 = 1 << 2;
    pub const LENGTH: u16 = 1 << 3;
    pub const WIDTH: u16 = 1 << 4;
    pub const HEIGHT: u16 = 1 << 5;
    pub const HEADING: u16 = 1 << 6;
    pub const VELOCITY_X: u16 = 1 << 7;
    pub const VELOCITY_Y: u16 = 1 << 8;
    pub const VALID: u16 = 1 << 9;
    /// Every field present: what states built in code get.
    pub const ALL: Presence = Presence((1 << 10) - 1);

    /// Whether the field bit is set.
    pub fn has(self, bit: u16) -> bool {
        self.0 & bit != 0
    }
}

impl Default for Presence {
    fn default() -> Self {
        Presence::ALL
    }
}

/// State of one object at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ObjectState {
    /// Box centre, metres.
    pub center: DVec3,
    /// Box length, width, height, metres.
    pub size: Vec3,
    /// Yaw of the box's forward direction, radians, counter-clockwise from +x.
    pub heading: f32,
    /// Velocity, m/s.
    pub velocity: Vec2,
    /// Whether the object was observed at this step.
    pub valid: bool,
    /// Wire presence of the optional fields (see [`Presence`]).
    pub present: Presence,
}

impl ObjectState {
    /// An invalid placeholder state (what WOMD stores where an object is unobserved).
    pub fn invalid() -> Self {
        ObjectState {
            present: Presence(Presence::VALID),
            ..Default::default()
        }
    }

    /// Box length, metres.
    pub fn length(&self) -> f32 {
        self.size.x
    }

    /// Box width, metres.
    pub fn width(&self) -> f32 {
        self.size.y
    }

    /// Speed over ground, m/s.
    pub fn speed(&self) -> f32 {
        self.velocity.length()
    }
}

/// One object's states over all steps of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Unique, non-negative object id.
    pub id: i32,
    pub object_type: ObjectType,
    /// One state per scenario timestamp.
    pub states: Vec<ObjectState>,
}

impl Track {
    /// A track of `states`: the one place tests and fixtures name every field.
    pub fn new(id: i32, object_type: ObjectType, states: Vec<ObjectState>) -> Self {
        Track {
            id,
            object_type,
            states,
        }
    }

    /// Number of valid states.
    pub fn valid_steps(&self) -> usize {
        self.states.iter().filter(|s| s.valid).count()
    }

    /// State at `step` if it exists and is valid.
    pub fn valid_state(&self, step: usize) -> Option<&ObjectState> {
        self.states.get(step).filter(|s| s.valid)
    }
}

/// Difficulty level of a required prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Difficulty {
    None = 0,
    Level1 = 1,
    Level2 = 2,
}

/// A track the benchmark asks to predict (`RequiredPrediction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RequiredPrediction {
    /// Index into [`Scenario::tracks`] (not an object id).
    pub track_index: usize,
    pub difficulty: Difficulty,
}

/// Sensor payloads some WOMD versions carry; kept as encoded bytes so they survive a round trip.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SensorExtras {
    /// Encoded `CompressedFrameLaserData` messages (field 12).
    pub laser_frames: Vec<Vec<u8>>,
    /// Encoded `FrameCameraTokens` messages (field 13).
    pub camera_frames: Vec<Vec<u8>>,
}

/// A traffic scene: tracks over a shared time grid, the map and the signal states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub id: String,
    /// Seconds, one per step.
    pub timestamps: Vec<f64>,
    /// Index of the "now" step (10 in WOMD and I24-MSD).
    pub current_index: usize,
    pub tracks: Vec<Track>,
    /// Per step: the signal state of every controlled lane.
    pub dynamic_map_states: Vec<Vec<TrafficSignal>>,
    pub map_features: Vec<MapFeature>,
    /// Index into `tracks` of the autonomous vehicle (or the scenario's reference vehicle).
    pub sdc_track_index: Option<usize>,
    /// Object ids (not indices).
    pub objects_of_interest: Vec<i32>,
    pub tracks_to_predict: Vec<RequiredPrediction>,
    pub sensors: SensorExtras,
}

impl Scenario {
    /// `tracks` on `timestamps` and nothing else: no signals, no map, no SDC, nothing to predict,
    /// no sensors. Tests and fixtures add the rest by struct update,
    /// `Scenario { map_features, ..Scenario::new(id, timestamps, 10, tracks) }`, so a new field
    /// touches this function only.
    pub fn new(
        id: impl Into<String>,
        timestamps: Vec<f64>,
        current_index: usize,
        tracks: Vec<Track>,
    ) -> Self {
        Scenario {
            id: id.into(),
            timestamps,
            current_index,
            tracks,
            dynamic_map_states: Vec::new(),
            map_features: Vec::new(),
            sdc_track_index: None,
            objects_of_interest: Vec::new(),
            tracks_to_predict: Vec::new(),
            sensors: SensorExtras::default(),
        }
    }

    /// Number of time steps.
    pub fn num_steps(&self) -> usize {
        self.timestamps.len()
    }

    /// Seconds between the first and last timestamp.
    pub fn duration(&self) -> f64 {
        match (self.timestamps.first(), self.timestamps.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Count of tracks per object type.
    pub fn tracks_by_type(&self) -> std::collections::BTreeMap<ObjectType, usize> {
        let mut m = std::collections::BTreeMap::new();
        for t in &self.tracks {
            *m.entry(t.object_type).or_insert(0) += 1;
        }
        m
    }

    /// Count of map features per kind name.
    pub fn map_features_by_kind(&self) -> std::collections::BTreeMap<&'static str, usize> {
        let mut m = std::collections::BTreeMap::new();
        for f in &self.map_features {
            *m.entry(f.kind.name()).or_insert(0) += 1;
        }
        m
    }

    /// Indices of tracks valid at the current step: the agents WOSAC requires to simulate.
    pub fn sim_agent_indices(&self) -> Vec<usize> {
        self.tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.valid_state(self.current_index).is_some())
            .map(|(i, _)| i)
            .collect()
    }

    /// Ids of the objects WOSAC evaluates: the SDC plus tracks_to_predict, sorted ascending.
    pub fn evaluated_object_ids(&self) -> Vec<i32> {
        let mut ids: Vec<i32> = self
            .sdc_track_index
            .into_iter()
            .chain(self.tracks_to_predict.iter().map(|r| r.track_index))
            .filter_map(|i| self.tracks.get(i).map(|t| t.id))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// Track with the given object id.
    pub fn track_by_id(&self, id: i32) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    /// Decodes a serialized Waymo `Scenario` message.
    pub fn decode(bytes: &[u8]) -> Result<Self, crate::error::RecordFault> {
        use prost::Message;
        let p = crate::proto::Scenario::decode(bytes).map_err(|e| {
            crate::error::RecordFault::Decode {
                message: "waymo.open_dataset.Scenario",
                reason: e.to_string(),
            }
        })?;
        Scenario::try_from(p).map_err(|e| crate::error::RecordFault::Invalid {
            message: "waymo.open_dataset.Scenario",
            reason: e.to_string(),
        })
    }

    /// Serializes to a Waymo `Scenario` message.
    pub fn encode(&self) -> Vec<u8> {
        use prost::Message;
        crate::proto::Scenario::from(self).encode_to_vec()
    }
}
