//! A parameterised one-directional freeway as Waymo map features.
//!
//! Road coordinates: `s` metres along the road in the direction of travel from the road's
//! start, `d` metres lateral, positive to the left; the left road edge (with the solid yellow
//! line) is `d = 0` and lane `i` (0 = leftmost) has its centre at `d = -(i + 0.5) · lane_width`.
//! The road's reference line is a circular arc (or a straight line) of constant curvature.
//! An on-ramp adds a merge (auxiliary) lane with index `lanes` to the right of the mainline; an
//! off-ramp adds a diverge lane with the same index along its own stretch.

use crate::geometry::wrap_angle_incl_pi_shifted;
use crate::scenario::{
    BoundarySegment, Lane, LaneNeighbor, LaneType, MapFeature, MapFeatureKind, RoadEdge,
    RoadEdgeType, RoadLine, RoadLineType,
};
use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// An auxiliary lane on the right of the mainline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RampSpec {
    /// Metres along the road where the auxiliary lane starts (on-ramp: merge lane begins at the
    /// gore nose; off-ramp: diverge taper begins).
    pub position: f64,
    /// Metres of full-width parallel auxiliary lane.
    pub length: f64,
    /// Metres of taper (on-ramp: after the parallel part; off-ramp: before it).
    pub taper: f64,
}

/// Parameters of a [`Freeway`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FreewaySpec {
    /// Mainline lanes.
    pub lanes: usize,
    /// Metres (12 ft = 3.66 m on I-24).
    pub lane_width: f64,
    /// Metres of mainline.
    pub length: f64,
    /// 1/m, positive turns left, 0 = straight.
    pub curvature: f64,
    /// Direction of travel at `s = 0`, radians counter-clockwise from +x.
    pub heading: f64,
    /// Scenario xy of `s = 0` on the left road edge.
    pub origin: DVec2,
    pub on_ramp: Option<RampSpec>,
    pub off_ramp: Option<RampSpec>,
    pub speed_limit_mph: f64,
    /// Id of the first map feature; the others follow consecutively.
    pub first_id: i64,
    /// Metres between polyline points (the scenario pipeline densifies further).
    pub spacing: f64,
    /// Metres of ramp road outside the auxiliary lane (approach of an on-ramp, departure of an
    /// off-ramp), curving in from / out to 2.5 lane widths beside the road.
    pub ramp_approach: f64,
}

impl Default for FreewaySpec {
    fn default() -> Self {
        FreewaySpec {
            lanes: 4,
            lane_width: 3.66,
            length: 6500.0,
            curvature: 0.0,
            heading: PI,
            origin: DVec2::ZERO,
            on_ramp: None,
            off_ramp: None,
            speed_limit_mph: 70.0,
            first_id: 1,
            spacing: 10.0,
            ramp_approach: 150.0,
        }
    }
}

/// A freeway: its spec and the map features built from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Freeway {
    pub spec: FreewaySpec,
    pub features: Vec<MapFeature>,
}

/// Lateral offset of the ramp road at its far end, in lane widths beyond the auxiliary lane.
const RAMP_OFFSET_LANES: f64 = 2.5;

fn smoothstep(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Samples `[a, b]` at about `spacing`, both ends included.
fn samples(a: f64, b: f64, spacing: f64) -> Vec<f64> {
    let n = (((b - a) / spacing.max(1e-3)).ceil() as usize).max(1);
    (0..=n).map(|k| a + (b - a) * k as f64 / n as f64).collect()
}

/// The stretches of auxiliary lane (index `lanes`) as `(start, full_start, full_end, end)` in s:
/// the lane is full width on `[full_start, full_end]` and tapers to zero towards the outer ends.
#[derive(Debug, Clone, Copy)]
struct AuxStretch {
    start: f64,
    full_start: f64,
    full_end: f64,
    end: f64,
    on_ramp: bool,
}

impl Freeway {
    /// Builds the map features of `spec`. Lengths and widths are clamped to sane minimums so
    /// building never fails.
    pub fn build(mut spec: FreewaySpec) -> Freeway {
        spec.lanes = spec.lanes.max(1);
        spec.lane_width = if spec.lane_width > 0.1 {
            spec.lane_width
        } else {
            3.66
        };
        spec.length = spec.length.max(1.0);
        spec.spacing = if spec.spacing > 0.05 {
            spec.spacing
        } else {
            10.0
        };
        spec.ramp_approach = spec.ramp_approach.max(1.0);
        let mut fw = Freeway {
            spec,
            features: Vec::new(),
        };
        fw.features = Builder::new(&fw).build();
        fw
    }

    /// Road coordinates → scenario xy and the road heading there.
    pub fn to_xy(&self, s: f64, d: f64) -> (DVec2, f64) {
        let h0 = self.spec.heading;
        let k = self.spec.curvature;
        let theta = h0 + k * s;
        let normal = DVec2::new(-theta.sin(), theta.cos());
        let base = if k.abs() < 1e-12 {
            self.spec.origin + s * DVec2::new(h0.cos(), h0.sin())
        } else {
            self.spec.origin + DVec2::new(theta.sin() - h0.sin(), -(theta.cos() - h0.cos())) / k
        };
        (base + d * normal, wrap_angle_incl_pi_shifted(theta))
    }

    /// Scenario xy → road coordinates `(s, d)` (the inverse of [`Freeway::to_xy`] for points
    /// closer to the road than its radius of curvature).
    pub fn to_road(&self, p: DVec2) -> (f64, f64) {
        let h0 = self.spec.heading;
        let k = self.spec.curvature;
        if k.abs() < 1e-12 {
            let t = DVec2::new(h0.cos(), h0.sin());
            let r = p - self.spec.origin;
            return (r.dot(t), t.perp_dot(r));
        }
        let centre = self.spec.origin + DVec2::new(-h0.sin(), h0.cos()) / k;
        let r = p - centre;
        let dist = r.length();
        if dist < 1e-12 {
            return (0.0, 1.0 / k);
        }
        let sgn = k.signum();
        let n = -sgn * r / dist;
        let theta = (-n.x).atan2(n.y);
        // Unwrap around the middle of the road so the whole length maps continuously.
        let mid = k * self.spec.length / 2.0;
        let dtheta = wrap_angle_incl_pi_shifted(theta - h0 - mid) + mid;
        (dtheta / k, 1.0 / k - sgn * dist)
    }

    /// Lateral offset of lane `lane`'s centre (lane `lanes` is the auxiliary ramp lane).
    pub fn lane_center_d(&self, lane: usize) -> f64 {
        -(lane as f64 + 0.5) * self.spec.lane_width
    }

    /// Whether `lane` exists at `s`: mainline lanes on `[0, length]`, the auxiliary lane only
    /// along a ramp (its taper included).
    pub fn lane_exists(&self, lane: usize, s: f64) -> bool {
        if lane < self.spec.lanes {
            return (0.0..=self.spec.length).contains(&s);
        }
        lane == self.spec.lanes
            && self
                .aux_stretches()
                .iter()
                .any(|a| (a.start..=a.end).contains(&s))
    }

    /// Usable width of `lane` at `s`: the lane width, less along a taper, 0 where it does not exist.
    pub fn lane_width_at(&self, lane: usize, s: f64) -> f64 {
        if !self.lane_exists(lane, s) {
            return 0.0;
        }
        if lane < self.spec.lanes {
            return self.spec.lane_width;
        }
        self.aux_fraction(s) * self.spec.lane_width
    }

    /// Number of lanes (mainline plus an auxiliary lane where one exists) at `s`.
    pub fn lanes_at(&self, s: f64) -> usize {
        self.spec.lanes + usize::from(self.lane_exists(self.spec.lanes, s))
    }

    fn aux_stretches(&self) -> Vec<AuxStretch> {
        let mut v = Vec::new();
        if let Some(r) = self.spec.on_ramp {
            let (len, taper) = (r.length.max(0.0), r.taper.max(0.0));
            v.push(AuxStretch {
                start: r.position,
                full_start: r.position,
                full_end: r.position + len,
                end: r.position + len + taper,
                on_ramp: true,
            });
        }
        if let Some(r) = self.spec.off_ramp {
            let (len, taper) = (r.length.max(0.0), r.taper.max(0.0));
            v.push(AuxStretch {
                start: r.position,
                full_start: r.position + taper,
                full_end: r.position + taper + len,
                end: r.position + taper + len,
                on_ramp: false,
            });
        }
        v
    }

    /// Fraction (0..1) of the auxiliary lane's width present at `s`.
    fn aux_fraction(&self, s: f64) -> f64 {
        self.aux_stretches()
            .iter()
            .map(|a| {
                if s < a.start || s > a.end {
                    0.0
                } else if s < a.full_start {
                    smoothstep((s - a.start) / (a.full_start - a.start).max(1e-9))
                } else if s > a.full_end {
                    smoothstep((a.end - s) / (a.end - a.full_end).max(1e-9))
                } else {
                    1.0
                }
            })
            .fold(0.0, f64::max)
    }

    /// Lateral offset of the right edge of the paved road at `s` (mainline or auxiliary lane).
    pub fn right_edge_d(&self, s: f64) -> f64 {
        -(self.spec.lanes as f64 + self.aux_fraction(s)) * self.spec.lane_width
    }
}

/// Assembles features with consecutive ids.
struct Builder<'a> {
    fw: &'a Freeway,
    features: Vec<MapFeature>,
    next_id: i64,
}

/// The ramp road beside an auxiliary stretch: where it runs along the road (`approach` metres
/// before an on-ramp's merge lane, after an off-ramp's diverge lane) and its centre offset
/// d(s), curving from `off` beyond the auxiliary lane's centre `d_aux` onto it.
fn ramp_road(
    a: &AuxStretch,
    approach: f64,
    d_aux: f64,
    off: f64,
) -> (f64, f64, impl Fn(f64) -> f64 + Copy) {
    let on_ramp = a.on_ramp;
    let (r0, r1) = if on_ramp {
        (a.start - approach, a.start)
    } else {
        (a.end, a.end + approach)
    };
    let centre = move |s: f64| {
        let t = if on_ramp {
            (s - r0) / (r1 - r0)
        } else {
            (r1 - s) / (r1 - r0)
        };
        d_aux - off * (1.0 - t.clamp(0.0, 1.0))
    };
    (r0, r1, centre)
}

/// A curve in road coordinates sampled along s.
struct Curve {
    s: Vec<f64>,
    d: Vec<f64>,
}

impl Curve {
    fn new(a: f64, b: f64, spacing: f64, d: impl Fn(f64) -> f64) -> Curve {
        let s = samples(a, b, spacing);
        let d = s.iter().map(|&s| d(s)).collect();
        Curve { s, d }
    }

    fn reversed(mut self) -> Curve {
        self.s.reverse();
        self.d.reverse();
        self
    }

    /// Appends `other`, dropping its first point when it repeats this curve's last.
    fn then(mut self, other: Curve) -> Curve {
        let skip = usize::from(
            matches!((self.s.last(), other.s.first()), (Some(a), Some(b)) if (a - b).abs() < 1e-9)
                && matches!((self.d.last(), other.d.first()), (Some(a), Some(b)) if (a - b).abs() < 1e-9),
        );
        self.s.extend(other.s.into_iter().skip(skip));
        self.d.extend(other.d.into_iter().skip(skip));
        self
    }
}

impl<'a> Builder<'a> {
    fn new(fw: &'a Freeway) -> Self {
        Builder {
            fw,
            features: Vec::new(),
            next_id: fw.spec.first_id,
        }
    }

    fn polyline(&self, c: &Curve) -> Vec<DVec3> {
        c.s.iter()
            .zip(&c.d)
            .map(|(&s, &d)| self.fw.to_xy(s, d).0.extend(0.0))
            .collect()
    }

    fn push(&mut self, kind: MapFeatureKind) -> i64 {
        let id = self.next_id;
        self.next_id += 1;
        self.features.push(MapFeature { id, kind });
        id
    }

    fn line(&mut self, c: &Curve, t: RoadLineType) -> i64 {
        let polyline = self.polyline(c);
        self.push(MapFeatureKind::RoadLine(RoadLine {
            line_type: Some(t),
            polyline,
        }))
    }

    fn edge(&mut self, c: &Curve) -> i64 {
        let polyline = self.polyline(c);
        self.push(MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: Some(RoadEdgeType::Boundary),
            polyline,
        }))
    }

    fn lane(&self, c: &Curve) -> Lane {
        let mut l = Lane::new(LaneType::Freeway, self.polyline(c));
        l.speed_limit_mph = Some(self.fw.spec.speed_limit_mph);
        l.interpolating = Some(false);
        l
    }

    fn build(mut self) -> Vec<MapFeature> {
        let spec = self.fw.spec.clone();
        let (w, n, len, sp) = (spec.lane_width, spec.lanes, spec.length, spec.spacing);
        let main_last = samples(0.0, len, sp).len() as i32 - 1;
        let main_idx = |s: f64| -> i32 { ((s / len) * main_last as f64).round() as i32 };
        let aux = self.fw.aux_stretches();
        let d_aux = self.fw.lane_center_d(n);
        let off = RAMP_OFFSET_LANES * w;
        let fw = self.fw;

        // Painted lines: yellow left edge line, broken lines between lanes.
        let yellow = self.line(
            &Curve::new(0.0, len, sp, |_| 0.0),
            RoadLineType::SolidSingleYellow,
        );
        let mut between = Vec::new();
        for i in 1..n {
            let d = -(i as f64) * w;
            between.push(self.line(
                &Curve::new(0.0, len, sp, move |_| d),
                RoadLineType::BrokenSingleWhite,
            ));
        }
        // Right line of the mainline: solid, broken where an auxiliary lane runs beside it.
        let mut cuts: Vec<(f64, f64)> = aux
            .iter()
            .map(|a| (a.start.clamp(0.0, len), a.end.clamp(0.0, len)))
            .filter(|(a, b)| b > a)
            .collect();
        cuts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let d_right = -(n as f64) * w;
        let mut right_pieces: Vec<(f64, f64, i64, RoadLineType)> = Vec::new();
        let mut cursor = 0.0;
        for (a, b) in cuts {
            let a = a.max(cursor);
            if a > cursor + 1e-6 {
                let id = self.line(
                    &Curve::new(cursor, a, sp, move |_| d_right),
                    RoadLineType::SolidSingleWhite,
                );
                right_pieces.push((cursor, a, id, RoadLineType::SolidSingleWhite));
            }
            if b > a + 1e-6 {
                let id = self.line(
                    &Curve::new(a, b, sp, move |_| d_right),
                    RoadLineType::BrokenSingleWhite,
                );
                right_pieces.push((a, b, id, RoadLineType::BrokenSingleWhite));
            }
            cursor = cursor.max(b);
        }
        if len > cursor + 1e-6 {
            let id = self.line(
                &Curve::new(cursor, len, sp, move |_| d_right),
                RoadLineType::SolidSingleWhite,
            );
            right_pieces.push((cursor, len, id, RoadLineType::SolidSingleWhite));
        }

        // Ramp roads: centre d of the approach (on-ramp) / departure (off-ramp).
        let approach = spec.ramp_approach;
        for a in &aux {
            // Outer (right) solid line along the auxiliary lane.
            let outer = Curve::new(a.start, a.end, sp, |s| fw.right_edge_d(s));
            self.line(&outer, RoadLineType::SolidSingleWhite);
            // The ramp road: both sides solid white around the gore.
            let (r0, r1, centre) = ramp_road(a, approach, d_aux, off);
            self.line(
                &Curve::new(r0, r1, sp, move |s| centre(s) + w / 2.0),
                RoadLineType::SolidSingleWhite,
            );
            self.line(
                &Curve::new(r0, r1, sp, move |s| centre(s) - w / 2.0),
                RoadLineType::SolidSingleWhite,
            );
        }

        // Road edges, each with the road on its left.
        self.edge(&Curve::new(0.0, len, sp, |_| 0.0).reversed());
        let mut right_edge: Option<Curve> = None;
        let mut s_cursor = 0.0;
        let mut sorted = aux.clone();
        sorted.sort_by(|a, b| a.start.total_cmp(&b.start));
        for a in &sorted {
            let (r0, r1, centre) = ramp_road(a, approach, d_aux, off);
            let start = a.start.max(s_cursor);
            let main = Curve::new(s_cursor, start.max(s_cursor + 1e-3), sp, |_| d_right);
            let current = match right_edge.take() {
                Some(c) => c.then(main),
                None => main,
            };
            if a.on_ramp {
                // Mainline to the gore nose, back along the ramp's inner edge.
                let inner = Curve::new(r0, r1, sp, move |s| centre(s) + w / 2.0).reversed();
                self.edge(&current.then(inner));
                // The ramp's outer edge continues as the auxiliary lane's right edge.
                let outer = Curve::new(r0, r1, sp, move |s| centre(s) - w / 2.0);
                right_edge =
                    Some(outer.then(Curve::new(a.start, a.end, sp, |s| fw.right_edge_d(s))));
            } else {
                let to_nose = current.then(Curve::new(a.start, a.end, sp, |s| fw.right_edge_d(s)));
                let outer = Curve::new(r0, r1, sp, move |s| centre(s) - w / 2.0);
                self.edge(&to_nose.then(outer));
                let inner = Curve::new(r0, r1, sp, move |s| centre(s) + w / 2.0).reversed();
                right_edge = Some(inner);
            }
            s_cursor = a.end;
        }
        let tail = Curve::new(
            s_cursor.min(len),
            len.max(s_cursor.min(len) + 1e-3),
            sp,
            |_| d_right,
        );
        let last = match right_edge.take() {
            Some(c) => c.then(tail),
            None => tail,
        };
        self.edge(&last);

        // Lanes: ids are reserved first so neighbours can refer to each other.
        let first_lane = self.next_id;
        let mut aux_ids = Vec::new();
        let lane_id = |i: usize| first_lane + i as i64;
        let mut next = first_lane + n as i64;
        for _ in &aux {
            aux_ids.push((next, next + 1)); // (auxiliary lane, ramp road)
            next += 2;
        }
        let full = |id: Option<i64>| LaneNeighbor {
            feature_id: id,
            self_start_index: Some(0),
            self_end_index: Some(main_last),
            neighbor_start_index: Some(0),
            neighbor_end_index: Some(main_last),
            boundaries: vec![],
        };
        let mut lanes = Vec::new();
        for i in 0..n {
            let d = fw.lane_center_d(i);
            let mut l = self.lane(&Curve::new(0.0, len, sp, move |_| d));
            let left_line = if i == 0 { yellow } else { between[i - 1] };
            let left_type = if i == 0 {
                RoadLineType::SolidSingleYellow
            } else {
                RoadLineType::BrokenSingleWhite
            };
            l.left_boundaries.push(BoundarySegment {
                lane_start_index: Some(0),
                lane_end_index: Some(main_last),
                boundary_feature_id: Some(left_line),
                boundary_type: Some(left_type as i32),
            });
            if i > 0 {
                l.left_neighbors.push(full(Some(lane_id(i - 1))));
            }
            if i + 1 < n {
                l.right_neighbors.push(full(Some(lane_id(i + 1))));
                l.right_boundaries.push(BoundarySegment {
                    lane_start_index: Some(0),
                    lane_end_index: Some(main_last),
                    boundary_feature_id: Some(between[i]),
                    boundary_type: Some(RoadLineType::BrokenSingleWhite as i32),
                });
            } else {
                for &(a, b, id, t) in &right_pieces {
                    l.right_boundaries.push(BoundarySegment {
                        lane_start_index: Some(main_idx(a)),
                        lane_end_index: Some(main_idx(b)),
                        boundary_feature_id: Some(id),
                        boundary_type: Some(t as i32),
                    });
                }
                for (a, &(aux_id, _)) in aux.iter().zip(&aux_ids) {
                    let a_last = samples(a.start, a.end, sp).len() as i32 - 1;
                    l.right_neighbors.push(LaneNeighbor {
                        feature_id: Some(aux_id),
                        self_start_index: Some(main_idx(a.start.clamp(0.0, len))),
                        self_end_index: Some(main_idx(a.end.clamp(0.0, len))),
                        neighbor_start_index: Some(0),
                        neighbor_end_index: Some(a_last),
                        boundaries: vec![],
                    });
                }
            }
            lanes.push(l);
        }
        let mut aux_lanes = Vec::new();
        for (a, &(aux_id, ramp_id)) in aux.iter().zip(&aux_ids) {
            let rightmost = fw.lane_center_d(n - 1);
            let aux_centre = move |s: f64| {
                let f = fw.aux_fraction(s);
                rightmost + (d_aux - rightmost) * f
            };
            let mut l = self.lane(&Curve::new(a.start, a.end, sp, aux_centre));
            let a_last = samples(a.start, a.end, sp).len() as i32 - 1;
            l.left_neighbors.push(LaneNeighbor {
                feature_id: Some(lane_id(n - 1)),
                self_start_index: Some(0),
                self_end_index: Some(a_last),
                neighbor_start_index: Some(main_idx(a.start.clamp(0.0, len))),
                neighbor_end_index: Some(main_idx(a.end.clamp(0.0, len))),
                boundaries: vec![],
            });
            let (r0, r1, centre) = ramp_road(a, approach, d_aux, off);
            let mut ramp = self.lane(&Curve::new(r0, r1, sp, centre));
            if a.on_ramp {
                ramp.exit_lanes.push(aux_id);
                l.entry_lanes.push(ramp_id);
                l.exit_lanes.push(lane_id(n - 1));
            } else {
                l.entry_lanes.push(lane_id(n - 1));
                l.exit_lanes.push(ramp_id);
                ramp.entry_lanes.push(aux_id);
            }
            aux_lanes.push(l);
            aux_lanes.push(ramp);
        }
        debug_assert_eq!(self.next_id, first_lane);
        for l in lanes.into_iter().chain(aux_lanes) {
            self.push(MapFeatureKind::Lane(l));
        }
        self.features
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges(f: &Freeway) -> crate::map::EdgeIndex {
        crate::map::EdgeIndex::from_features(&f.features)
    }

    fn edge_count(f: &Freeway) -> usize {
        f.features
            .iter()
            .filter(|m| matches!(m.kind, MapFeatureKind::RoadEdge(_)))
            .count()
    }

    fn signed_distance(edges: &crate::map::EdgeIndex, p: DVec2) -> f64 {
        edges.signed_distance(p).unwrap()
    }

    #[test]
    fn default_has_four_lanes_and_lines() {
        let f = Freeway::build(FreewaySpec::default());
        let lanes: Vec<&Lane> = f
            .features
            .iter()
            .filter_map(|m| match &m.kind {
                MapFeatureKind::Lane(l) => Some(l),
                _ => None,
            })
            .collect();
        assert_eq!(lanes.len(), 4);
        assert!(lanes.iter().all(|l| l.lane_type == Some(LaneType::Freeway)));
        // Westbound: heading π, so lanes run towards -x and lie at +y (right of travel).
        for (i, l) in lanes.iter().enumerate() {
            let p0 = l.polyline[0];
            let p1 = *l.polyline.last().unwrap();
            assert!((p0.y - (i as f64 + 0.5) * 3.66).abs() < 1e-9);
            assert!((p1.x + 6500.0).abs() < 1e-6);
        }
        // Neighbouring centres are one lane width apart.
        for w in lanes.windows(2) {
            assert!(
                (w[1].polyline[3].truncate() - w[0].polyline[3].truncate()).length() - 3.66 < 1e-9
            );
        }
        let lines: Vec<RoadLineType> = f
            .features
            .iter()
            .filter_map(|m| match &m.kind {
                MapFeatureKind::RoadLine(l) => l.line_type,
                _ => None,
            })
            .collect();
        assert_eq!(
            lines,
            vec![
                RoadLineType::SolidSingleYellow,
                RoadLineType::BrokenSingleWhite,
                RoadLineType::BrokenSingleWhite,
                RoadLineType::BrokenSingleWhite,
                RoadLineType::SolidSingleWhite
            ]
        );
        assert_eq!(edge_count(&f), 2);
        let ids: Vec<i64> = f.features.iter().map(|m| m.id).collect();
        assert_eq!(ids, (1..=ids.len() as i64).collect::<Vec<_>>());
        assert_eq!(lanes[1].left_neighbors[0].feature_id, Some(lanes_id(&f, 0)));
    }

    fn lanes_id(f: &Freeway, i: usize) -> i64 {
        f.features
            .iter()
            .filter(|m| matches!(m.kind, MapFeatureKind::Lane(_)))
            .nth(i)
            .unwrap()
            .id
    }

    fn ramp_spec() -> FreewaySpec {
        FreewaySpec {
            lanes: 5,
            length: 2000.0,
            curvature: 1.0 / 1500.0,
            heading: 0.3,
            origin: DVec2::new(100.0, -50.0),
            on_ramp: Some(RampSpec {
                position: 500.0,
                length: 300.0,
                taper: 80.0,
            }),
            off_ramp: Some(RampSpec {
                position: 1300.0,
                length: 200.0,
                taper: 60.0,
            }),
            ..Default::default()
        }
    }

    #[test]
    fn road_points_lie_left_of_edges_and_off_road_points_right() {
        for spec in [FreewaySpec::default(), ramp_spec()] {
            let f = Freeway::build(spec);
            let e = edges(&f);
            for s in (5..(f.spec.length as i32 - 5)).step_by(37) {
                let s = s as f64;
                for lane in 0..=f.spec.lanes {
                    if !f.lane_exists(lane, s) || f.lane_width_at(lane, s) < 1.0 {
                        continue;
                    }
                    let (p, _) = f.to_xy(s, f.lane_center_d(lane).max(f.right_edge_d(s) + 0.4));
                    let sd = signed_distance(&e, p);
                    assert!(
                        sd < 0.0,
                        "s {s} lane {lane}: on-road point has signed distance {sd}"
                    );
                }
                let (left_off, _) = f.to_xy(s, 2.0);
                assert!(
                    signed_distance(&e, left_off) > 0.0,
                    "left of the road at s {s}"
                );
                let (right_off, _) = f.to_xy(s, f.right_edge_d(s) - 1.0);
                if !(400.0..=560.0).contains(&s) && !(1500.0..=1620.0).contains(&s) {
                    // Away from the ramp roads, just beyond the right edge is off the road.
                    assert!(
                        signed_distance(&e, right_off) > 0.0,
                        "right of the road at s {s}"
                    );
                }
            }
        }
    }

    #[test]
    fn ramp_lane_exists_only_along_the_ramp() {
        let f = Freeway::build(ramp_spec());
        assert!(!f.lane_exists(5, 499.0));
        assert!(f.lane_exists(5, 500.0));
        assert!(f.lane_exists(5, 850.0));
        assert!(!f.lane_exists(5, 881.0));
        assert!(!f.lane_exists(5, 1299.0));
        assert!(f.lane_exists(5, 1400.0));
        assert!(!f.lane_exists(5, 1561.0));
        assert!(!f.lane_exists(6, 600.0));
        assert!(f.lane_exists(4, 1999.0));
        assert_eq!(f.lanes_at(600.0), 6);
        assert_eq!(f.lanes_at(1000.0), 5);
        assert!((f.lane_width_at(5, 600.0) - 3.66).abs() < 1e-12);
        let mid_taper = f.lane_width_at(5, 840.0);
        assert!(
            mid_taper > 0.5 && mid_taper < 3.5,
            "taper width {mid_taper}"
        );
        let lanes: Vec<&Lane> = f
            .features
            .iter()
            .filter_map(|m| match &m.kind {
                MapFeatureKind::Lane(l) => Some(l),
                _ => None,
            })
            .collect();
        // 5 mainline + (merge lane, on-ramp road) + (diverge lane, off-ramp road).
        assert_eq!(lanes.len(), 9);
        let merge = lanes[5];
        assert_eq!(merge.exit_lanes, vec![lanes_id(&f, 4)]);
        assert_eq!(merge.entry_lanes, vec![lanes_id(&f, 6)]);
        assert_eq!(lanes[6].exit_lanes, vec![lanes_id(&f, 5)]);
        // Every merge-lane point lies within the ramp's s range, right of the mainline.
        for p in &merge.polyline {
            let (s, d) = f.to_road(p.truncate());
            assert!((500.0 - 1e-6..=880.0 + 1e-6).contains(&s));
            assert!(d <= f.lane_center_d(4) + 1e-6);
        }
    }

    #[test]
    fn road_coordinates_round_trip() {
        for spec in [
            FreewaySpec::default(),
            ramp_spec(),
            FreewaySpec {
                curvature: -1.0 / 800.0,
                length: 3000.0,
                ..Default::default()
            },
        ] {
            let f = Freeway::build(spec);
            for s in [0.0, 1.0, 333.3, f.spec.length / 2.0, f.spec.length] {
                for d in [3.0, 0.0, -1.83, -9.0, -20.0] {
                    let (p, h) = f.to_xy(s, d);
                    let (s2, d2) = f.to_road(p);
                    assert!(
                        (s - s2).abs() < 1e-6 && (d - d2).abs() < 1e-6,
                        "({s}, {d}) -> ({s2}, {d2})"
                    );
                    let expect = f.spec.heading + f.spec.curvature * s;
                    assert!(wrap_angle_incl_pi_shifted(h - expect).abs() < 1e-12);
                }
            }
        }
        // Curvature bends the road: after 1000 m at 1/1500 the heading turned 0.667 rad.
        let f = Freeway::build(ramp_spec());
        let (_, h) = f.to_xy(1000.0, 0.0);
        assert!((h - (0.3 + 1000.0 / 1500.0)).abs() < 1e-12);
        let (p0, _) = f.to_xy(0.0, 0.0);
        assert!((p0 - DVec2::new(100.0, -50.0)).length() < 1e-12);
    }
}
