//! Map misalignment: one rigid offset and rotation (about the map's centre) of every map point.

use super::{Component, NoiseConfig};
use crate::rng::{normal, stream};
use crate::scenario::{MapFeature, MapFeatureKind};
use glam::{DVec2, DVec3};

fn points_mut(kind: &mut MapFeatureKind) -> Vec<&mut DVec3> {
    match kind {
        MapFeatureKind::Lane(l) => l.polyline.iter_mut().collect(),
        MapFeatureKind::RoadLine(l) => l.polyline.iter_mut().collect(),
        MapFeatureKind::RoadEdge(e) => e.polyline.iter_mut().collect(),
        MapFeatureKind::Crosswalk(p)
        | MapFeatureKind::SpeedBump(p)
        | MapFeatureKind::Driveway(p) => p.iter_mut().collect(),
        MapFeatureKind::StopSign(s) => s.position.iter_mut().collect(),
        MapFeatureKind::Unset => Vec::new(),
    }
}

pub(crate) fn misalign(features: &mut [MapFeature], cfg: &NoiseConfig, seed: u64) {
    let m = cfg.map_misalignment;
    if m.offset_m <= 0.0 && m.rotation_deg <= 0.0 {
        return;
    }
    let mut r = stream(seed, Component::MapMisalignment.stream_id(), 0);
    let offset = DVec2::new(normal(&mut r), normal(&mut r)) * m.offset_m;
    let angle = (normal(&mut r) * m.rotation_deg).to_radians();
    let (mut sum, mut count) = (DVec2::ZERO, 0usize);
    for f in features.iter() {
        for p in f.kind.points() {
            sum += p.truncate();
            count += 1;
        }
    }
    if count == 0 {
        return;
    }
    let centre = sum / count as f64;
    let rot = DVec2::from_angle(angle);
    for f in features.iter_mut() {
        for p in points_mut(&mut f.kind) {
            let q = centre + rot.rotate(p.truncate() - centre) + offset;
            p.x = q.x;
            p.y = q.y;
        }
    }
}
