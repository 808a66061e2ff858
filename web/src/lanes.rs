//! Lanes for the per-lane time-space diagram: lane centres joined into chains (a lane and its
//! straight-on successors), each pose located as (chain, metres along the chain).

use crate::scene::DrawnScene;
use glam::DVec2;
use stopgo_core::Scenario;
use stopgo_core::map::lanes::LaneIndex;

/// How far from a lane centre a pose still counts as in that lane, m.
const LANE_RADIUS: f64 = 2.5;

/// One chain of lane segments, driven in one direction.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    pub label: String,
    pub length: f64,
}

/// The lane chains of one map.
pub struct Lanes {
    index: LaneIndex,
    /// Per lane of `index`: (chain, arc length of the lane's start along the chain).
    member: Vec<Option<(usize, f64)>>,
    pub chains: Vec<Chain>,
}

/// Per track, per step: (chain, metres along it) where the pose lies in a lane.
pub type Assignment = Vec<Vec<Option<(usize, f64)>>>;

impl Lanes {
    /// Chains of `scenario`'s lanes, ordered left to right for the main direction `axis`
    /// (opposite-direction chains after).
    pub fn new(scenario: &Scenario, axis: DVec2) -> Self {
        let index = LaneIndex::from_scenario(scenario);
        let geo = index.lanes();
        let mut has_pred = vec![false; geo.len()];
        for g in geo {
            for &e in &g.exits {
                has_pred[e] = true;
            }
        }
        let mut member: Vec<Option<(usize, f64)>> = vec![None; geo.len()];
        // (chain members, length)
        let mut raw: Vec<(Vec<usize>, f64)> = Vec::new();
        let starts = (0..geo.len()).filter(|&i| !has_pred[i]).chain(0..geo.len());
        for start in starts {
            if member[start].is_some() {
                continue;
            }
            let chain = raw.len();
            let (mut lanes, mut offset, mut at) = (vec![], 0.0, Some(start));
            while let Some(l) = at.filter(|&l| member[l].is_none()) {
                member[l] = Some((chain, offset));
                offset += geo[l].length();
                lanes.push(l);
                at = index.straightest_exit(l);
            }
            raw.push((lanes, offset));
        }
        // Order: main direction first, left to right; then the other direction.
        let key = |lanes: &[usize]| {
            let pts: Vec<DVec2> = lanes
                .iter()
                .flat_map(|&l| geo[l].points.iter().copied())
                .collect();
            let (a, b) = (pts[0], pts[pts.len() - 1]);
            let forward = (b - a).dot(axis) >= 0.0;
            let mid = pts[pts.len() / 2];
            let lateral = axis.perp_dot(mid);
            (!forward, if forward { -lateral } else { lateral })
        };
        let mut order: Vec<usize> = (0..raw.len()).collect();
        order.sort_by(|&x, &y| {
            let (kx, ky) = (key(&raw[x].0), key(&raw[y].0));
            kx.0.cmp(&ky.0).then(kx.1.total_cmp(&ky.1))
        });
        let mut rank = vec![0; raw.len()];
        let longest = raw.iter().map(|r| r.1).fold(0.0, f64::max);
        let mut chains = Vec::with_capacity(raw.len());
        let (mut n_fwd, mut n_back) = (0, 0);
        for (r, &c) in order.iter().enumerate() {
            rank[c] = r;
            let forward = !key(&raw[c].0).0;
            let n = if forward {
                n_fwd += 1;
                n_fwd
            } else {
                n_back += 1;
                n_back
            };
            let arrow = if forward { "→" } else { "←" };
            let short = raw[c].1 < 0.8 * longest;
            let label = if short {
                format!("lane {n} {arrow} ({:.0} m)", raw[c].1)
            } else {
                format!("lane {n} {arrow}")
            };
            chains.push(Chain {
                label,
                length: raw[c].1,
            });
        }
        for m in member.iter_mut().flatten() {
            m.0 = rank[m.0];
        }
        Lanes {
            index,
            member,
            chains,
        }
    }

    /// (chain, metres along it) of a point, if it lies in a lane.
    pub fn locate(&self, p: DVec2) -> Option<(usize, f64)> {
        let pr = self.index.project(p, LANE_RADIUS)?;
        if pr.lateral.abs() > LANE_RADIUS {
            return None;
        }
        let (chain, offset) = self.member.get(pr.lane).copied().flatten()?;
        Some((chain, offset + pr.s))
    }

    /// Every pose of `scene` located.
    pub fn assign(&self, scene: &DrawnScene) -> Assignment {
        scene
            .tracks
            .iter()
            .map(|t| {
                t.poses
                    .iter()
                    .map(|p| p.and_then(|p| self.locate(p.xy())))
                    .collect()
            })
            .collect()
    }
}

/// Vehicles per chain at step `t`.
pub fn counts(assign: &Assignment, chains: usize, t: usize) -> Vec<usize> {
    let mut n = vec![0; chains];
    for (c, _) in assign.iter().filter_map(|a| a.get(t).copied().flatten()) {
        n[c] += 1;
    }
    n
}

/// How one follower reacted to a what-if brake.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Reaction {
    pub id: i32,
    /// Metres behind the braking vehicle at the brake step.
    pub behind: f64,
    /// Speed at the brake step and the lowest speed after it, m/s.
    pub v0: f64,
    pub vmin: f64,
    /// First time (s) after the brake at which the speed is 1 m/s below `v0`.
    pub t_drop: Option<f64>,
}

/// The followers of `id` in its lane at `from_step`, nearest first, with their slowdown.
pub fn wave(scene: &DrawnScene, assign: &Assignment, id: i32, from_step: usize) -> Vec<Reaction> {
    let Some(bi) = scene.tracks.iter().position(|t| t.id == id) else {
        return vec![];
    };
    let Some((chain, s_b)) = assign
        .get(bi)
        .and_then(|a| a.get(from_step).copied().flatten())
    else {
        return vec![];
    };
    let mut out: Vec<Reaction> = scene
        .tracks
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != bi)
        .filter_map(|(i, tr)| {
            let (c, s) = assign.get(i)?.get(from_step).copied().flatten()?;
            if c != chain || s >= s_b {
                return None;
            }
            let v0 = tr.speed(from_step, scene.dt)?;
            let speeds: Vec<(usize, f64)> = (from_step..tr.poses.len())
                .filter_map(|k| Some((k, tr.speed(k, scene.dt)?)))
                .collect();
            let vmin = speeds.iter().map(|s| s.1).fold(v0, f64::min);
            let t_drop = speeds
                .iter()
                .find(|s| s.1 < v0 - 1.0)
                .map(|s| s.0 as f64 * scene.dt);
            Some(Reaction {
                id: tr.id,
                behind: s_b - s,
                v0,
                vmin,
                t_drop,
            })
        })
        .collect();
    out.sort_by(|a, b| a.behind.total_cmp(&b.behind));
    out
}
