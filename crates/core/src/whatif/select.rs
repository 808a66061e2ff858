//! Leader selection: which vehicle brakes (or replays its log) and which vehicles form the
//! platoon behind it. The rule works on the logged states at the scenario's current step, in
//! the frame of the scenario's travel axis ([`crate::geometry::logged_travel_axis`]):
//!
//! * **direction** `d`: the travel axis, signed so that the leader moves along it (its logged
//!   velocity, else its heading);
//! * **in lane behind** object `A`: a simulated vehicle (valid at the current step) heading
//!   within 60° of `d` whose centre lies behind `A`'s along `d` and less than
//!   [`SelectionRule::lane_half_width`] (1.8 m) from `A`'s across it;
//! * **gap**: bumper to bumper along `d`, i.e. centre distance along `d` minus the two
//!   half-lengths (logged box lengths at the current step);
//! * **candidate leader**: a simulated vehicle at ≥ [`SelectionRule::min_leader_speed`]
//!   (10 m/s, logged speed) whose *nearest* vehicle in lane behind is 8–45 m behind (gap);
//!   that vehicle is follower 1. Follower `i + 1` is the nearest vehicle in lane behind follower
//!   `i`, kept while its gap to follower `i` is at most 45 m, up to 3 followers;
//! * in `--leader log` mode the leader must also be valid in the log over the whole horizon and
//!   its logged speed must drop by ≥ 4 m/s within it;
//! * **choice**: candidates with ≥ 2 followers are preferred (if any); among them, ordered by
//!   object id, one is drawn with the seeded stream
//!   `rng::stream(seed, COMPONENT, hash_str(scenario id))`, so the choice depends only on the
//!   seed and the scenario.

use super::measure::{DT, Kinematics};
use super::{LeaderMode, WhatifConfig, WhatifError};
use crate::geometry::logged_travel_axis;
use crate::policy::constant_speed::last_velocity;
use crate::scenario::{ObjectType, Scenario};
use glam::DVec2;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Stream component of the leader draw ([`crate::rng::stream`]).
const COMPONENT: u64 = 0x5748_4946; // "WHIF"

/// Thresholds of the leader-selection rule (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SelectionRule {
    /// Least logged speed of a leader, m/s.
    pub min_leader_speed: f64,
    /// Largest lateral offset (across the travel axis) of a vehicle in the same lane, m.
    pub lane_half_width: f64,
    /// Bumper gap of follower 1 behind the leader, m (inclusive range).
    pub first_gap_min: f64,
    pub first_gap_max: f64,
    /// Largest bumper gap between consecutive followers, m.
    pub chain_gap_max: f64,
    /// Most followers kept.
    pub max_followers: usize,
    /// Followers a preferred leader has at least.
    pub preferred_followers: usize,
    /// `--leader log`: least drop of the leader's logged speed within the horizon, m/s.
    pub min_log_drop: f64,
}

impl Default for SelectionRule {
    fn default() -> Self {
        SelectionRule {
            min_leader_speed: 10.0,
            lane_half_width: 1.8,
            first_gap_min: 8.0,
            first_gap_max: 45.0,
            chain_gap_max: 45.0,
            max_followers: 3,
            preferred_followers: 2,
            min_log_drop: 4.0,
        }
    }
}

impl SelectionRule {
    /// The rule in one sentence, for error messages and reports.
    pub fn describe(&self, mode: LeaderMode) -> String {
        let mut s = format!(
            "a leader is a simulated vehicle at >= {} m/s whose nearest follower in lane \
             (centre < {} m across the travel axis, behind along it) is {}-{} m behind \
             (bumper gap); followers chain while gaps are <= {} m, up to {}; leaders with >= {} \
             followers are preferred",
            self.min_leader_speed,
            self.lane_half_width,
            self.first_gap_min,
            self.first_gap_max,
            self.chain_gap_max,
            self.max_followers,
            self.preferred_followers,
        );
        if mode == LeaderMode::Log {
            s.push_str(&format!(
                "; with --leader log the leader is valid in the log over the horizon and its \
                 logged speed drops by >= {} m/s within it",
                self.min_log_drop
            ));
        }
        s
    }
}

/// The selected leader and its followers in one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Platoon {
    pub scenario_id: String,
    pub leader_id: i32,
    /// Object ids of followers 1, 2, 3 (nearest first).
    pub follower_ids: Vec<i32>,
    /// Track indices (into `Scenario::tracks`) of the leader and the followers.
    pub leader_track: usize,
    pub follower_tracks: Vec<usize>,
    /// Bumper gaps at the current step, m: leader → follower 1, follower 1 → follower 2, ...
    pub gaps_m: Vec<f64>,
    /// Logged speed of the leader at the current step, m/s.
    pub leader_speed: f64,
    /// Unit direction of travel (the signed travel axis).
    pub direction: [f64; 2],
    /// How many candidates the leader was drawn from (1 when forced).
    pub candidates: usize,
    /// Simulated steps of this scene (the configured horizon; in log mode capped to the log).
    pub horizon_steps: usize,
    /// Steps after the current one at which the event starts: the brake's first braked step
    /// in brake mode; in log mode the first step at which the leader's logged speed (5-step
    /// trailing mean) is 1 m/s below its speed at the current step.
    pub event_step: usize,
}

impl Platoon {
    /// Track indices of the leader and the followers, leader first.
    pub fn members(&self) -> Vec<usize> {
        std::iter::once(self.leader_track)
            .chain(self.follower_tracks.iter().copied())
            .collect()
    }

    pub fn direction(&self) -> DVec2 {
        DVec2::from(self.direction)
    }
}

/// A simulated vehicle at the current step.
#[derive(Debug, Clone, Copy)]
struct Object {
    track: usize,
    id: i32,
    xy: DVec2,
    heading: DVec2,
    velocity: DVec2,
    length: f64,
}

fn objects(scenario: &Scenario) -> Vec<Object> {
    let now = scenario.current_index;
    scenario
        .sim_agent_indices()
        .into_iter()
        .filter_map(|i| {
            let t = &scenario.tracks[i];
            let s = t.valid_state(now)?;
            (t.object_type == ObjectType::Vehicle).then(|| {
                let h = f64::from(s.heading);
                Object {
                    track: i,
                    id: t.id,
                    xy: s.center.truncate(),
                    heading: DVec2::new(h.cos(), h.sin()),
                    velocity: last_velocity(t, now, &scenario.timestamps),
                    length: f64::from(s.length()),
                }
            })
        })
        .collect()
}

/// Direction of travel of `o` on the travel axis.
fn direction_of(o: &Object, axis: DVec2) -> DVec2 {
    let along = if o.velocity.length() > 0.5 {
        o.velocity
    } else {
        o.heading
    };
    if along.dot(axis) < 0.0 { -axis } else { axis }
}

/// The nearest vehicle in lane behind `a` (index into `objs`) and its bumper gap.
fn nearest_behind(
    objs: &[Object],
    a: usize,
    dir: DVec2,
    rule: &SelectionRule,
) -> Option<(usize, f64)> {
    let lead = &objs[a];
    let across = dir.perp();
    objs.iter()
        .enumerate()
        .filter(|(j, o)| {
            *j != a
                && o.heading.dot(dir) > 0.5
                && (o.xy - lead.xy).dot(across).abs() < rule.lane_half_width
                && (lead.xy - o.xy).dot(dir) > 0.0
        })
        .map(|(j, o)| (j, (lead.xy - o.xy).dot(dir)))
        .min_by(|x, y| x.1.total_cmp(&y.1).then(objs[x.0].id.cmp(&objs[y.0].id)))
        .map(|(j, d)| (j, d - (lead.length + objs[j].length) / 2.0))
}

/// The platoon behind `objs[a]` if `a` may lead (follower 1 in the gap range), else why not.
fn platoon_behind(
    scenario: &Scenario,
    objs: &[Object],
    a: usize,
    axis: DVec2,
    rule: &SelectionRule,
) -> Result<Platoon, String> {
    let dir = direction_of(&objs[a], axis);
    let Some((f1, gap)) = nearest_behind(objs, a, dir, rule) else {
        return Err("no vehicle in its lane behind it".into());
    };
    if !(rule.first_gap_min..=rule.first_gap_max).contains(&gap) {
        return Err(format!(
            "its nearest follower {} is {gap:.1} m behind, outside {}-{} m",
            objs[f1].id, rule.first_gap_min, rule.first_gap_max
        ));
    }
    let (mut chain, mut gaps) = (vec![f1], vec![gap]);
    while chain.len() < rule.max_followers {
        let last = *chain.last().expect("non-empty");
        match nearest_behind(objs, last, dir, rule) {
            Some((next, g)) if g <= rule.chain_gap_max && !chain.contains(&next) && next != a => {
                chain.push(next);
                gaps.push(g);
            }
            _ => break,
        }
    }
    Ok(Platoon {
        scenario_id: scenario.id.clone(),
        leader_id: objs[a].id,
        follower_ids: chain.iter().map(|&j| objs[j].id).collect(),
        leader_track: objs[a].track,
        follower_tracks: chain.iter().map(|&j| objs[j].track).collect(),
        gaps_m: gaps,
        leader_speed: objs[a].velocity.length(),
        direction: dir.into(),
        candidates: 1,
        horizon_steps: 0,
        event_step: 0,
    })
}

/// Log mode: the leader's log over the horizon, and the step its logged speed has dropped by
/// 1 m/s, if it is valid throughout and drops by at least `min_drop` (else why not).
fn logged_event(
    scenario: &Scenario,
    track: usize,
    dir: DVec2,
    horizon: usize,
    min_drop: Option<f64>,
) -> Result<usize, String> {
    let now = scenario.current_index;
    let t = &scenario.tracks[track];
    let mut s = Vec::with_capacity(horizon + 1);
    for k in 0..=horizon {
        let st = t
            .valid_state(now + k)
            .ok_or_else(|| format!("it is not valid in the log at step {}", now + k))?;
        s.push(st.center.truncate().dot(dir));
    }
    let v_now = last_velocity(t, now, &scenario.timestamps).dot(dir);
    let kin = Kinematics::new(&s, v_now);
    let drop = kin.v[0] - kin.v[1..].iter().copied().fold(f64::INFINITY, f64::min);
    if let Some(m) = min_drop
        && drop < m
    {
        return Err(format!(
            "its logged speed drops by {drop:.1} m/s within {:.1} s, less than {m} m/s",
            horizon as f64 * DT
        ));
    }
    kin.onset(1, kin.v[0], 1.0)
        .ok_or_else(|| "its logged speed never drops by 1 m/s".into())
}

/// Scene fields that depend on the mode: horizon and event step.
fn finish(
    scenario: &Scenario,
    mut p: Platoon,
    cfg: &WhatifConfig,
    forced: bool,
) -> Result<Platoon, String> {
    match cfg.leader {
        LeaderMode::Brake => {
            p.horizon_steps = cfg.horizon_steps;
            p.event_step = cfg.brake_delay_steps;
        }
        LeaderMode::Log => {
            let future = scenario
                .num_steps()
                .saturating_sub(scenario.current_index + 1);
            p.horizon_steps = cfg.horizon_steps.min(future);
            if p.horizon_steps < super::MIN_HORIZON_STEPS {
                return Err(format!("the log has only {future} future steps"));
            }
            let min_drop = (!forced).then_some(cfg.rule.min_log_drop);
            p.event_step = logged_event(
                scenario,
                p.leader_track,
                p.direction(),
                p.horizon_steps,
                min_drop,
            )?;
        }
    }
    Ok(p)
}

/// The leader of `scenario` by the seeded rule (module docs), or [`WhatifError::NoLeader`].
pub fn select_leader(scenario: &Scenario, cfg: &WhatifConfig) -> Result<Platoon, WhatifError> {
    let rule = &cfg.rule;
    let objs = objects(scenario);
    let axis = logged_travel_axis(scenario);
    let mut candidates: Vec<Platoon> = (0..objs.len())
        .filter(|&a| objs[a].velocity.length() >= rule.min_leader_speed)
        .filter_map(|a| platoon_behind(scenario, &objs, a, axis, rule).ok())
        .filter_map(|p| finish(scenario, p, cfg, false).ok())
        .collect();
    if candidates.is_empty() {
        return Err(WhatifError::NoLeader {
            scenario: scenario.id.clone(),
            rule: rule.describe(cfg.leader),
        });
    }
    if candidates
        .iter()
        .any(|p| p.follower_ids.len() >= rule.preferred_followers)
    {
        candidates.retain(|p| p.follower_ids.len() >= rule.preferred_followers);
    }
    candidates.sort_by_key(|p| p.leader_id);
    let mut rng = crate::rng::stream(cfg.seed, COMPONENT, crate::rng::hash_str(&scenario.id));
    let n = candidates.len();
    let mut p = candidates.swap_remove(rng.random_range(0..n));
    p.candidates = n;
    Ok(p)
}

/// The platoon behind a leader the user names: it must be a simulated vehicle with a follower
/// in lane 8–45 m behind (the speed rule and the preference do not apply; in log mode it must
/// be valid in the log over the horizon).
pub fn platoon_of(
    scenario: &Scenario,
    leader_id: i32,
    cfg: &WhatifConfig,
) -> Result<Platoon, WhatifError> {
    let bad = |reason: String| WhatifError::BadLeader {
        scenario: scenario.id.clone(),
        id: leader_id,
        reason,
    };
    let Some(track) = scenario.tracks.iter().position(|t| t.id == leader_id) else {
        return Err(bad("no object has this id".into()));
    };
    let t = &scenario.tracks[track];
    if t.valid_state(scenario.current_index).is_none() {
        return Err(bad(format!(
            "it is not valid at the current step {} (not simulated)",
            scenario.current_index
        )));
    }
    if t.object_type != ObjectType::Vehicle {
        return Err(bad(format!("it is a {:?}, not a vehicle", t.object_type)));
    }
    let objs = objects(scenario);
    let a = objs
        .iter()
        .position(|o| o.id == leader_id)
        .expect("a valid vehicle is among the objects");
    let p = platoon_behind(scenario, &objs, a, logged_travel_axis(scenario), &cfg.rule)
        .map_err(&bad)?;
    finish(scenario, p, cfg, true).map_err(bad)
}
