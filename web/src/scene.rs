//! What the explorer draws: per-track poses over time, from a logged scenario or a rollout.

use glam::{DVec2, DVec3};
use stopgo_core::geometry::Pose;
use stopgo_core::scenario::{MapFeatureKind, RoadLineType};
use stopgo_core::{ObjectType, Scenario};

/// One object's drawable history.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnTrack {
    pub id: i32,
    pub object_type: ObjectType,
    /// Length, width (m).
    pub size: [f64; 2],
    /// Per step: box centre and heading, `None` where unobserved.
    pub poses: Vec<Option<Pose>>,
}

impl DrawnTrack {
    /// Speed at `step` (m/s) from the neighbouring valid poses, if any.
    pub fn speed(&self, step: usize, dt: f64) -> Option<f64> {
        let here = self.poses.get(step).copied().flatten()?;
        let prev = step.checked_sub(1).and_then(|s| self.poses[s]);
        let next = self.poses.get(step + 1).copied().flatten();
        match (prev, next) {
            (Some(p), Some(n)) => Some((n.xy() - p.xy()).length() / (2.0 * dt)),
            (Some(p), None) => Some((here.xy() - p.xy()).length() / dt),
            (None, Some(n)) => Some((n.xy() - here.xy()).length() / dt),
            (None, None) => None,
        }
    }

    /// Longitudinal acceleration at `step` (m/s²).
    pub fn acceleration(&self, step: usize, dt: f64) -> Option<f64> {
        let a = self.speed(step.checked_sub(1)?, dt)?;
        let b = self.speed(step + 1, dt)?;
        Some((b - a) / (2.0 * dt))
    }
}

/// How a map polyline is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineStyle {
    RoadEdge,
    SolidLine,
    BrokenLine,
    LaneCenter,
    Area,
}

/// A logged or simulated scene ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnScene {
    pub id: String,
    pub dt: f64,
    pub current_index: usize,
    pub tracks: Vec<DrawnTrack>,
    pub map: Vec<(LineStyle, Vec<DVec2>)>,
}

impl DrawnScene {
    /// The logged scene of a scenario.
    pub fn from_log(s: &Scenario) -> Self {
        let tracks = s
            .tracks
            .iter()
            .map(|t| {
                let first = t
                    .states
                    .get(s.current_index)
                    .filter(|st| st.valid)
                    .or_else(|| t.states.iter().find(|st| st.valid));
                DrawnTrack {
                    id: t.id,
                    object_type: t.object_type,
                    size: first.map_or([4.5, 1.8], |st| {
                        [f64::from(st.size.x), f64::from(st.size.y)]
                    }),
                    poses: t
                        .states
                        .iter()
                        .map(|st| {
                            st.valid.then(|| Pose {
                                position: st.center,
                                heading: f64::from(st.heading),
                            })
                        })
                        .collect(),
                }
            })
            .collect();
        DrawnScene {
            id: s.id.clone(),
            dt: 0.1,
            current_index: s.current_index,
            tracks,
            map: map_lines(s),
        }
    }

    /// The scene of rollout `k`: logged history up to the current step, then the simulated
    /// future of every sim agent (objects not simulated disappear after the current step);
    /// a horizon longer than the log extends the scene.
    pub fn from_rollout(s: &Scenario, r: &stopgo_core::ScenarioRollouts, k: usize) -> Option<Self> {
        let scene = r.joint_scenes.get(k)?;
        let mut out = DrawnScene::from_log(s);
        out.id = format!("{} (rollout {k})", s.id);
        let horizon = scene
            .trajectories
            .iter()
            .filter_map(|t| t.num_steps())
            .max()
            .unwrap_or(0);
        let steps = (s.current_index + 1 + horizon).max(s.num_steps());
        for tr in &mut out.tracks {
            tr.poses.resize(steps, None);
            let sim = scene.trajectories.iter().find(|t| t.object_id == tr.id);
            for (step, pose) in tr.poses.iter_mut().enumerate().skip(s.current_index + 1) {
                let f = step - s.current_index - 1;
                *pose = sim
                    .filter(|t| f < t.x.len() && f < t.y.len() && f < t.heading.len())
                    .map(|t| Pose {
                        position: DVec3::new(
                            f64::from(t.x[f]),
                            f64::from(t.y[f]),
                            t.z.get(f).copied().map_or(0.0, f64::from),
                        ),
                        heading: f64::from(t.heading[f]),
                    });
            }
        }
        Some(out)
    }

    /// Number of steps.
    pub fn num_steps(&self) -> usize {
        self.tracks.iter().map(|t| t.poses.len()).max().unwrap_or(0)
    }

    /// Bumper gap (m) from object `id` to the nearest object ahead within half a lane sideways.
    pub fn gap_to_leader(&self, id: i32, t: usize) -> Option<f64> {
        let me = self.tracks.iter().find(|tr| tr.id == id)?;
        let me_pose = me.poses.get(t).copied().flatten()?;
        let (c, h) = (me_pose.xy(), me_pose.heading);
        let fwd = DVec2::from_angle(h);
        self.tracks
            .iter()
            .filter(|o| o.id != id)
            .filter_map(|o| {
                let d = o.poses.get(t).copied().flatten()?.xy() - c;
                let along = d.dot(fwd);
                (along > 0.0 && d.perp_dot(fwd).abs() < 1.8)
                    .then(|| along - me.size[0] / 2.0 - o.size[0] / 2.0)
            })
            .min_by(f64::total_cmp)
    }

    /// Bounding box of the map and all valid poses.
    pub fn bounds(&self) -> Option<(DVec2, DVec2)> {
        let pts = self.map.iter().flat_map(|(_, l)| l.iter().copied()).chain(
            self.tracks
                .iter()
                .flat_map(|t| t.poses.iter().flatten().map(|p| p.xy())),
        );
        pts.fold(None, |acc, p| match acc {
            None => Some((p, p)),
            Some((lo, hi)) => Some((lo.min(p), hi.max(p))),
        })
    }
}

fn map_lines(s: &Scenario) -> Vec<(LineStyle, Vec<DVec2>)> {
    s.map_features
        .iter()
        .filter_map(|f| {
            let style = match &f.kind {
                MapFeatureKind::RoadEdge(_) => LineStyle::RoadEdge,
                MapFeatureKind::RoadLine(l) => match l.line_type {
                    Some(t) if t.is_broken() => LineStyle::BrokenLine,
                    Some(RoadLineType::Unknown) | None => LineStyle::BrokenLine,
                    Some(_) => LineStyle::SolidLine,
                },
                MapFeatureKind::Lane(_) => LineStyle::LaneCenter,
                MapFeatureKind::Crosswalk(_)
                | MapFeatureKind::SpeedBump(_)
                | MapFeatureKind::Driveway(_) => LineStyle::Area,
                MapFeatureKind::StopSign(_) | MapFeatureKind::Unset => return None,
            };
            let pts: Vec<DVec2> = f.kind.points().iter().map(|p| p.truncate()).collect();
            (pts.len() >= 2).then_some((style, pts))
        })
        .collect()
}

/// Top of the speed colour scale, m/s (126 km/h); faster is drawn in its colour.
pub const SPEED_MAX: f64 = 35.0;

/// Speed colour stops (m/s, rgb): red when stopped, orange and yellow in congestion, green
/// around 25 m/s, blue in fast free flow, so free-flow speeds differ too.
const STOPS: [(f64, [f64; 3]); 8] = [
    (0.0, [200.0, 30.0, 45.0]),
    (5.0, [240.0, 85.0, 40.0]),
    (10.0, [250.0, 165.0, 40.0]),
    (15.0, [240.0, 225.0, 60.0]),
    (20.0, [150.0, 215.0, 70.0]),
    (25.0, [50.0, 185.0, 95.0]),
    (30.0, [40.0, 165.0, 200.0]),
    (SPEED_MAX, [80.0, 105.0, 240.0]),
];

/// The colour of `speed` (m/s) on the page's one speed scale, fixed stops from 0 to
/// [`SPEED_MAX`] (the trainer's PNG plots colour relative to a maximum instead).
pub fn page_speed_color(speed: f64) -> String {
    let v = speed.clamp(0.0, SPEED_MAX);
    let i = STOPS
        .iter()
        .rposition(|s| s.0 <= v)
        .unwrap_or(0)
        .min(STOPS.len() - 2);
    let ((v0, a), (v1, b)) = (STOPS[i], STOPS[i + 1]);
    let f = ((v - v0) / (v1 - v0)).clamp(0.0, 1.0);
    let c = |k: usize| a[k] + (b[k] - a[k]) * f;
    format!("rgb({:.0},{:.0},{:.0})", c(0), c(1), c(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_colours_run_red_to_green() {
        assert_eq!(page_speed_color(0.0), "rgb(200,30,45)");
        assert_eq!(page_speed_color(27.5), "rgb(45,175,148)");
        assert_eq!(page_speed_color(99.0), "rgb(80,105,240)");
        assert_eq!(page_speed_color(-1.0), page_speed_color(0.0));
    }

    #[test]
    fn speed_from_neighbouring_poses() {
        let t = DrawnTrack {
            id: 1,
            object_type: ObjectType::Vehicle,
            size: [4.0, 2.0],
            poses: (0..5)
                .map(|i| {
                    Some(Pose {
                        position: DVec3::new(2.0 * f64::from(i), 0.0, 0.0),
                        heading: 0.0,
                    })
                })
                .collect(),
        };
        assert!((t.speed(2, 0.1).unwrap() - 20.0).abs() < 1e-9);
        assert!(t.acceleration(2, 0.1).unwrap().abs() < 1e-9);
    }
}
