//! Braked leaders with a car-following teacher, for closed-loop training
//! (`stopgo train --closed-loop --brake-teacher SHARE`).
//!
//! The log cannot say what a follower should do when its leader brakes where the logged one
//! did not: CAT-K's target (the logged next pose) drives the follower on through the stopped
//! car. In a share of the closed-loop scenes one vehicle, chosen by a seeded rule like the
//! what-if benchmark's ([`plan`]), therefore brakes at a drawn deceleration from a drawn token
//! step until it stops, and holds. Every vehicle behind it in its lane (the chain of in-lane
//! followers at the current boundary) is steered from the onset on by IDM instead of the log:
//! its target at each step is the pose IDM reaches in one token from the *rollout's* state
//! (its speed, the gap to the vehicle ahead in the chain and that one's speed), as DAgger asks
//! of an expert ([`teacher_pose`]). The leader's own targets are masked; its poses are forced.

use crate::batch::{FIRST_TARGET, SceneSample};
use crate::safety::{LEADER_RANGE_M, leader_at};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use stopgo_core::geometry::PlanePose;
use stopgo_core::policy::idm::IdmParams;
use stopgo_core::tokenizer::STEPS_PER_TOKEN;

/// Simulation step, s.
const DT: f32 = stopgo_core::scenario::STEP_SECONDS as f32;
/// Seconds per motion token.
const TOKEN_S: f32 = STEPS_PER_TOKEN as f32 * DT;
/// Nearest and farthest first follower (bumper to bumper, m) of a braked leader.
pub const FOLLOWER_GAP_M: (f32, f32) = (8.0, LEADER_RANGE_M);

/// Settings of the braked leaders and their teacher.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrakeTeacher {
    /// Share of the closed-loop scenes in which a leader brakes.
    pub share: f32,
    /// Uniform range of the brake, m/s².
    pub decel: (f32, f32),
    /// Uniform range (inclusive) of the token steps after the current boundary at which the
    /// brake starts.
    pub onset_tokens: (usize, usize),
    /// Only a vehicle at least this fast (m/s) at the current boundary is braked.
    pub min_speed: f32,
    /// The teacher's car-following parameters (e.g. `stopgo calibrate`'s).
    pub idm: IdmParams,
    /// The safety term leaves the targets the teacher sets to the teacher (it does not judge
    /// those nodes), so the teacher's progressive brake is not overruled by the term's
    /// early hard one.
    #[serde(default)]
    pub teacher_only: bool,
    /// Loss weight of the teacher's targets against the log's (1: the same). The taught
    /// followers are a few percent of a batch's targets.
    #[serde(default = "unit_weight")]
    pub weight: f32,
    /// The taught followers roll on with the token nearest the teacher's pose among the
    /// model's this many most likely (`None`: the closed loop's top-K). 1 rolls them on with
    /// the model's own most likely token, as DAgger does: the rollout visits the states the
    /// model's own answer leads to (a late brake, a short gap) and the teacher says what to
    /// do there.
    #[serde(default)]
    pub top_k: Option<usize>,
}

fn unit_weight() -> f32 {
    1.0
}

impl BrakeTeacher {
    /// The what-if benchmark's brake range and onset around its 6 m/s² from 1 s on.
    pub fn with_share(share: f32, idm: IdmParams) -> Self {
        BrakeTeacher {
            share,
            decel: (4.0, 8.0),
            onset_tokens: (1, 4),
            min_speed: 10.0,
            idm,
            teacher_only: false,
            weight: 1.0,
            top_k: None,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(self.share.is_finite() && self.share > 0.0 && self.share <= 1.0) {
            return Err(format!(
                "brake-teacher share must be in (0, 1], got {}",
                self.share
            ));
        }
        let (lo, hi) = self.decel;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 15.0) {
            return Err(format!(
                "brake-teacher deceleration must be a range 0 < LO ≤ HI ≤ 15 m/s², got {lo},{hi}"
            ));
        }
        let (a, b) = self.onset_tokens;
        if a > b || b > 12 {
            return Err(format!(
                "brake-teacher onset must be a range of token steps LO ≤ HI ≤ 12, got {a},{b}"
            ));
        }
        if !(self.weight.is_finite() && self.weight > 0.0 && self.weight <= 100.0) {
            return Err(format!(
                "brake-teacher weight must be in (0, 100], got {}",
                self.weight
            ));
        }
        if self.top_k == Some(0) {
            return Err("brake-teacher top-k must be at least 1".to_string());
        }
        if !(self.min_speed.is_finite() && self.min_speed >= 0.0) {
            return Err(format!(
                "brake-teacher minimum speed must be a non-negative number of m/s, got {}",
                self.min_speed
            ));
        }
        self.idm.validate().map_err(|e| e.to_string())
    }
}

/// One scene's braked leader and the followers its teacher drives.
#[derive(Debug, Clone, PartialEq)]
pub struct BrakePlan {
    pub leader: usize,
    /// In-lane followers at the current boundary, nearest first, each behind the one before.
    pub chain: Vec<usize>,
    /// Boundary at which the brake starts.
    pub onset: usize,
    /// m/s².
    pub decel: f32,
    /// The leader's pose every 0.1 s from boundary [`FIRST_TARGET`] on: index `5 (k −
    /// FIRST_TARGET) + i` is boundary k plus i steps. Before the onset it is the logged pose.
    leader_path: Vec<PlanePose>,
    /// The teacher's car-following parameters.
    pub idm: IdmParams,
    /// [`BrakeTeacher::top_k`].
    pub top_k: Option<usize>,
}

impl BrakePlan {
    /// The leader's pose at boundary `k` ≥ [`FIRST_TARGET`].
    pub fn leader_pose(&self, k: usize) -> Option<PlanePose> {
        self.leader_at_step(STEPS_PER_TOKEN * k.checked_sub(FIRST_TARGET)?)
    }

    fn leader_at_step(&self, i: usize) -> Option<PlanePose> {
        self.leader_path.get(i).copied()
    }

    /// Whether `agent` follows the teacher at token step `t` (starting at boundary t).
    pub fn teaches(&self, agent: usize, t: usize) -> Option<usize> {
        if t < self.onset {
            return None;
        }
        self.chain.iter().position(|&c| c == agent)
    }
}

/// Speed over the token into boundary `k` (m/s), when both poses are valid.
fn speed_into(scene: &SceneSample, a: usize, k: usize) -> Option<f32> {
    let ag = &scene.agents[a];
    let ok = |j: usize| ag.pose_valid.get(j).copied().unwrap_or(false);
    (k >= 1 && ok(k) && ok(k - 1)).then(|| ag.poses[k].distance(ag.poses[k - 1]) / TOKEN_S)
}

/// Bumper-to-bumper gap from `me` (length `lm`) to `other` (length `lo`) along `me`'s heading.
fn gap_along(me: PlanePose, lm: f32, other: PlanePose, lo: f32) -> f32 {
    let (s, c) = me.heading.sin_cos();
    c * (other.x - me.x) + s * (other.y - me.y) - 0.5 * (lm + lo)
}

/// The followers chain behind `leader` at the current boundary: each the nearest agent whose
/// in-lane leader (`ahead_of`, per agent) is the one before.
fn chain_behind(scene: &SceneSample, leader: usize, ahead_of: &[Option<usize>]) -> Vec<usize> {
    let k = FIRST_TARGET;
    let mut chain: Vec<usize> = Vec::new();
    let mut ahead = leader;
    loop {
        let next = (0..scene.agents.len())
            .filter(|&f| f != leader && !chain.contains(&f) && ahead_of[f] == Some(ahead))
            .min_by(|&x, &y| {
                let d = |f: usize| scene.agents[f].poses[k].distance(scene.agents[ahead].poses[k]);
                d(x).total_cmp(&d(y)).then(x.cmp(&y))
            });
        match next {
            Some(f) => {
                chain.push(f);
                ahead = f;
            }
            None => return chain,
        }
    }
}

/// Chooses the braked leader of `scene` (or none): among the vehicles at ≥ `min_speed` whose
/// first in-lane follower is 8–60 m behind, one with two or more followers if there is any,
/// drawn uniformly; then the brake's onset and deceleration.
pub fn plan(scene: &SceneSample, teacher: &BrakeTeacher, rng: &mut impl Rng) -> Option<BrakePlan> {
    let k = FIRST_TARGET;
    let horizon = scene.num_tokens();
    if horizon <= k + 1 {
        return None;
    }
    let rolled: Vec<bool> = scene
        .agents
        .iter()
        .map(|a| a.pose_valid.get(k).copied().unwrap_or(false))
        .collect();
    // each rolled agent's in-lane leader at the current boundary, once
    let ahead_of: Vec<Option<usize>> = (0..scene.agents.len())
        .map(|f| {
            (rolled[f] && speed_into(scene, f, k).is_some())
                .then(|| leader_at(scene, f, k))
                .flatten()
        })
        .collect();
    let mut candidates: Vec<(usize, Vec<usize>)> = Vec::new();
    for (j, a) in scene.agents.iter().enumerate() {
        let fast = speed_into(scene, j, k).is_some_and(|v| v >= teacher.min_speed);
        if a.type_row != 0 || !rolled[j] || !fast {
            continue;
        }
        let chain = chain_behind(scene, j, &ahead_of);
        let Some(&first) = chain.first() else {
            continue;
        };
        let f = &scene.agents[first];
        let gap = gap_along(f.poses[k], f.size[0], a.poses[k], a.size[0]);
        if (FOLLOWER_GAP_M.0..=FOLLOWER_GAP_M.1).contains(&gap) {
            candidates.push((j, chain));
        }
    }
    if candidates.iter().any(|(_, c)| c.len() >= 2) {
        candidates.retain(|(_, c)| c.len() >= 2);
    }
    if candidates.is_empty() {
        return None;
    }
    let (leader, chain) = candidates.swap_remove(rng.random_range(0..candidates.len()));
    let (lo, hi) = teacher.onset_tokens;
    let onset = (k + rng.random_range(lo..=hi)).min(horizon - 1);
    let (dlo, dhi) = teacher.decel;
    let decel = if dhi > dlo {
        rng.random_range(dlo..=dhi)
    } else {
        dlo
    };
    let leader_path = braked_path(scene, leader, onset, decel);
    Some(BrakePlan {
        leader,
        chain,
        onset,
        decel,
        leader_path,
        idm: teacher.idm,
        top_k: teacher.top_k,
    })
}

/// How many of `scenes` have a leader to brake ([`plan`]).
pub fn scenes_with_leader(scenes: &[SceneSample], teacher: &BrakeTeacher) -> usize {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    scenes
        .iter()
        .filter(|s| plan(s, teacher, &mut rng).is_some())
        .count()
}

/// The leader's poses every 0.1 s from boundary [`FIRST_TARGET`] to the last one: along its
/// logged path (straight on along the last heading where the log ends), at the logged
/// distance until `onset`, then braking at `decel` to a stop and holding.
fn braked_path(scene: &SceneSample, leader: usize, onset: usize, decel: f32) -> Vec<PlanePose> {
    let a = &scene.agents[leader];
    let k0 = FIRST_TARGET;
    let last = scene.num_tokens();
    // the logged path: contiguous valid boundaries from k0, with their arc lengths
    let mut path = vec![a.poses[k0]];
    let mut arc = vec![0.0f32];
    for k in k0 + 1..=last {
        if !a.pose_valid.get(k).copied().unwrap_or(false) {
            break;
        }
        let d = a.poses[k].distance(path[path.len() - 1]);
        arc.push(arc[arc.len() - 1] + d);
        path.push(a.poses[k]);
    }
    let at = |s: f32| -> PlanePose {
        let i = arc.partition_point(|&x| x <= s);
        if i >= arc.len() {
            // beyond the log: straight on from its last pose
            let p = path[path.len() - 1];
            let (sn, c) = p.heading.sin_cos();
            let d = s - arc[arc.len() - 1];
            return PlanePose::new(p.x + c * d, p.y + sn * d, p.heading);
        }
        let (p, q) = (path[i - 1], path[i]);
        let f = ((s - arc[i - 1]) / (arc[i] - arc[i - 1]).max(1e-6)).clamp(0.0, 1.0);
        let heading = p.heading + stopgo_core::geometry::wrap_angle(q.heading - p.heading) * f;
        PlanePose::new(p.x + (q.x - p.x) * f, p.y + (q.y - p.y) * f, heading)
    };
    let logged_arc = |k: usize| -> Option<f32> { arc.get(k - k0).copied() };
    let start_s = logged_arc(onset).unwrap_or_else(|| {
        // the log ends before the onset: keep the last logged speed to it
        let v = speed_into(scene, leader, k0).unwrap_or(0.0);
        v * TOKEN_S * (onset - k0) as f32
    });
    let v0 = (onset > k0)
        .then(|| {
            let (a0, a1) = (logged_arc(onset - 1)?, logged_arc(onset)?);
            Some((a1 - a0) / TOKEN_S)
        })
        .flatten()
        .or_else(|| speed_into(scene, leader, k0))
        .unwrap_or(0.0);
    let stop_s = v0 / decel.max(1e-3);
    (0..=(last - k0) * STEPS_PER_TOKEN)
        .map(|i| {
            let time = i as f32 * DT;
            let brake_from = (onset - k0) as f32 * TOKEN_S;
            if time < brake_from - 1e-4 {
                let k = k0 + i / STEPS_PER_TOKEN;
                let frac = (i % STEPS_PER_TOKEN) as f32 / STEPS_PER_TOKEN as f32;
                let s0 = logged_arc(k).unwrap_or(start_s);
                let s1 = logged_arc(k + 1).unwrap_or(s0);
                return at(s0 + (s1 - s0) * frac);
            }
            let tau = (time - brake_from).clamp(0.0, stop_s);
            at(start_s + v0 * tau - 0.5 * decel * tau * tau)
        })
        .collect()
}

/// The pose IDM (the plan's parameters) drives `follower` to in one token from boundary `k` of the rollout
/// `scene` (poses up to boundary k are the rollout's), behind `plan`'s leader (its forced
/// path) or the chain vehicle ahead (at its speed into k, held over the token). Straight on
/// along the follower's heading; `None` without a speed into k.
pub fn teacher_pose(
    scene: &SceneSample,
    plan: &BrakePlan,
    follower: usize,
    k: usize,
) -> Option<PlanePose> {
    let idm = &plan.idm;
    let pos = plan.chain.iter().position(|&c| c == follower)?;
    let me = scene.agents[follower].poses[k];
    let mut v = speed_into(scene, follower, k)?;
    let ahead = if pos == 0 {
        plan.leader
    } else {
        plan.chain[pos - 1]
    };
    let (lm, la) = (scene.agents[follower].size[0], scene.agents[ahead].size[0]);
    // the vehicle ahead every 0.1 s over the token
    let ahead_at = |i: usize| -> Option<PlanePose> {
        if pos == 0 {
            plan.leader_at_step(STEPS_PER_TOKEN * (k - FIRST_TARGET) + i)
        } else {
            let p = scene.agents[ahead].poses[k];
            let u = speed_into(scene, ahead, k).unwrap_or(0.0);
            let (s, c) = p.heading.sin_cos();
            let d = u * DT * i as f32;
            Some(PlanePose::new(p.x + c * d, p.y + s * d, p.heading))
        }
    };
    let v0 = idm.desired_speed(None);
    let (sn, c) = me.heading.sin_cos();
    let mut travelled = 0.0f32;
    for i in 0..STEPS_PER_TOKEN {
        let here = PlanePose::new(me.x + c * travelled, me.y + sn * travelled, me.heading);
        let leader = match (ahead_at(i), ahead_at(i + 1)) {
            (Some(p), Some(q)) => {
                let gap = gap_along(here, lm, p, la);
                (gap > -0.5 * (lm + la)).then(|| (f64::from(gap), f64::from(p.distance(q) / DT)))
            }
            _ => None,
        };
        let w = idm.next_speed(f64::from(v), v0, leader, f64::from(DT)) as f32;
        travelled += idm.advance(f64::from(v), f64::from(w), f64::from(DT)) as f32;
        v = w;
    }
    Some(PlanePose::new(
        me.x + c * travelled,
        me.y + sn * travelled,
        me.heading,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::AgentSample;
    use rand_chacha::ChaCha8Rng;

    /// An agent on the x axis at constant speed `v` from `x0` over `k` + 1 boundaries.
    fn cruising(x0: f32, v: f32, k: usize) -> AgentSample {
        let tokens = vec![0; k];
        AgentSample {
            type_row: 0,
            size: [4.5, 1.9, 1.5],
            tokens: tokens.clone(),
            token_valid: vec![true; k],
            poses: (0..=k)
                .map(|i| PlanePose::new(x0 + v * TOKEN_S * i as f32, 0.0, 0.0))
                .collect(),
            pose_valid: vec![true; k + 1],
            targets: None,
            target_speed_delta: Vec::new(),
            taught: Vec::new(),
        }
    }

    fn scene_of(agents: Vec<AgentSample>) -> SceneSample {
        SceneSample {
            origin: [0.0, 0.0],
            map: Default::default(),
            agents,
        }
    }

    fn teacher() -> BrakeTeacher {
        BrakeTeacher::with_share(1.0, IdmParams::default())
    }

    /// Three cars in a lane 50 m apart at 25 m/s and one alone in the next lane: the front car
    /// of the lane is braked, its two followers form the chain, the lone car is left alone.
    #[test]
    fn the_braked_leader_has_the_lanes_followers_behind_it_and_brakes_to_a_stop() {
        let k = 18;
        let mut lone = cruising(200.0, 25.0, k);
        lone.poses.iter_mut().for_each(|p| p.y = 3.6);
        let scene = scene_of(vec![
            cruising(0.0, 25.0, k),
            cruising(100.0, 25.0, k),
            cruising(50.0, 25.0, k),
            lone,
        ]);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let p = plan(&scene, &teacher(), &mut rng).expect("a leader");
        assert_eq!(p.leader, 1);
        assert_eq!(p.chain, vec![2, 0]);
        assert!((FIRST_TARGET + 1..=FIRST_TARGET + 4).contains(&p.onset));
        assert!((4.0..=8.0).contains(&p.decel));
        // logged until the onset, then v t − a t²/2 to the stop, then held
        let x = |k: usize| p.leader_pose(k).unwrap().x;
        let x_onset = scene.agents[1].poses[p.onset].x;
        assert!((x(p.onset) - x_onset).abs() < 1e-3);
        for i in 0..=(k - p.onset) {
            let tau = (i as f32 * TOKEN_S).min(25.0 / p.decel);
            let want = x_onset + 25.0 * tau - 0.5 * p.decel * tau * tau;
            assert!(
                (x(p.onset + i) - want).abs() < 1e-2,
                "{i}: {}",
                x(p.onset + i)
            );
        }
        assert!((x(k) - (x_onset + 625.0 / (2.0 * p.decel))).abs() < 1e-2);
        assert_eq!(p.teaches(2, p.onset - 1), None);
        assert_eq!(p.teaches(2, p.onset), Some(0));
        assert_eq!(p.teaches(3, p.onset), None);

        // too slow, or nobody behind in range: no leader
        let slow = scene_of(vec![cruising(0.0, 5.0, k), cruising(30.0, 5.0, k)]);
        assert!(plan(&slow, &teacher(), &mut rng).is_none());
        let far = scene_of(vec![cruising(0.0, 25.0, k), cruising(90.0, 25.0, k)]);
        assert!(plan(&far, &teacher(), &mut rng).is_none());
    }

    /// IDM behind the stopping leader: the first follower, 25 m back at 25 m/s, slows within a
    /// token of the onset and, stepped on its own poses, stops behind the leader without
    /// touching it; with the leader far ahead it keeps going.
    #[test]
    fn the_teacher_stops_the_follower_behind_the_braked_leader() {
        let k = 18;
        let mut scene = scene_of(vec![cruising(0.0, 25.0, k), cruising(29.5, 25.0, k)]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let t = BrakeTeacher {
            decel: (6.0, 6.0),
            onset_tokens: (2, 2),
            ..teacher()
        };
        let p = plan(&scene, &t, &mut rng).expect("a leader");
        assert_eq!((p.leader, p.chain.clone()), (1, vec![0]));
        let mut min_gap = f32::INFINITY;
        for b in p.onset..k {
            let next = teacher_pose(&scene, &p, 0, b).expect("a pose");
            scene.agents[0].poses[b + 1] = next;
            let lead = p.leader_pose(b + 1).unwrap();
            min_gap = min_gap.min(lead.x - next.x - 4.5);
        }
        let speed = |b: usize| speed_into(&scene, 0, b).unwrap();
        assert!(speed(p.onset + 2) < 24.0, "{}", speed(p.onset + 2));
        assert!(speed(k) < 0.5, "stopped: {}", speed(k));
        assert!(min_gap > 0.5, "no contact: {min_gap}");
        // the leader itself is not taught
        assert!(teacher_pose(&scene, &p, 1, p.onset).is_none());
    }
}
