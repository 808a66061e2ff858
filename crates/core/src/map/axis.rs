//! Along-road coordinates of a stretch of road: arc length and signed offset along its longest
//! lane centre, or along the mean direction of travel when the map has no lanes.

use super::{EdgeIndex, Projection};
use crate::scenario::{MapFeature, MapFeatureKind};
use glam::{DVec2, DVec3};

/// The reference line of [`RoadAxis::project`].
pub enum RoadAxis {
    Lane(EdgeIndex),
    Direction(DVec2),
}

fn polyline_length(p: &[DVec3]) -> f64 {
    p.windows(2)
        .map(|w| (w[1] - w[0]).truncate().length())
        .sum()
}

impl RoadAxis {
    /// The longest lane centre of `features`; else the direction of the summed `velocities`.
    pub fn new(features: &[MapFeature], velocities: impl Iterator<Item = DVec2>) -> RoadAxis {
        let longest = features
            .iter()
            .filter_map(|f| match &f.kind {
                MapFeatureKind::Lane(l) if l.polyline.len() >= 2 => Some(&l.polyline),
                _ => None,
            })
            .max_by(|a, b| polyline_length(a).total_cmp(&polyline_length(b)));
        if let Some(p) = longest {
            return RoadAxis::Lane(EdgeIndex::from_polylines([p.as_slice()]));
        }
        let v: DVec2 = velocities.sum();
        RoadAxis::Direction(v.try_normalize().unwrap_or(DVec2::X))
    }

    /// Arc length and offset of `p` (`None` when the lane index finds no segment near it).
    pub fn project(&self, p: DVec2) -> Option<Projection> {
        match self {
            RoadAxis::Lane(idx) => idx.project(p),
            RoadAxis::Direction(u) => Some(Projection {
                s: p.dot(*u),
                d: u.perp_dot(p),
                direction: *u,
            }),
        }
    }
}
