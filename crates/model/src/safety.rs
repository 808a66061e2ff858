//! A safety term for training (`stopgo train --safety-weight`): the loss also
//! pays, for every trained node that has a leader, the expected shortfall of the one-step safe
//! gap under the predicted token distribution.
//!
//! For node t of an agent (pose at boundary t+1, predicting token t+1) the leader is the
//! nearest vehicle ahead in its lane at boundary t+1. Its logged pose at boundary t+2 and the
//! end speed of its logged token t+1 are what the follower must stay safe from. Each vocabulary
//! token v, started from the follower's pose, ends at a gap `g_v` (bumper to bumper, along the
//! follower's heading) and speed `u_v`. The token is safe when, after a reaction time `ρ` at
//! `u_v` (the model commits to a token for 0.5 s and sees its leader's last token), both could
//! still stop with the same deceleration `b` and keep `s0` between them:
//!
//! ```text
//! margin_v = g_v − u_v ρ + (u_leader² − u_v²) / (2 b) − s0,   shortfall_v = clamp(−margin_v, 0, 10 m)
//! ```
//!
//! Without the reaction time the rule lets a follower keep its speed until the last moment
//! and then brake at exactly `b`; a model that brakes softer than that collides.
//!
//! The term is `weight · Σ_v p_v · shortfall_v` per trained target, so its gradient moves
//! probability from the tokens that would leave no room to stop to those that would. A logged
//! follower that stopped in time is safe by this rule, so the term rarely argues with the
//! data; what it adds is the consequence the log cannot show: the tokens the follower did
//! *not* take.
//!
//! With [`Safety::close_up_m`] a slow follower behind a stopped leader also pays for the room
//! a token leaves beyond that limit (`margin_v − close_up`), so stopping short costs as well.
//!
//! With [`Safety::progressive_m`] a follower behind a braking leader also pays for braking
//! harder than the leader while it has room, so it brakes progressively, as a car-following
//! model does, rather than at once and then coasting.
//!
//! With closed-loop training ([`crate::closed_loop`]) the same rule runs on the rolled-out
//! scene: the follower's rollout pose against its rolled leader's next pose and token, so the
//! term also acts in the states a late-braking model drives itself into.

use crate::batch::{FIRST_TARGET, SceneSample};
use serde::{Deserialize, Serialize};
use stopgo_core::geometry::{PlanePose, wrap_angle};
use stopgo_core::tokenizer::{MotionVocab, STEPS_PER_TOKEN};

/// Settings of the safety term.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Safety {
    /// Loss per metre of expected shortfall per trained target.
    pub weight: f32,
    /// Deceleration both vehicles are assumed able to stop with, m/s².
    pub decel: f32,
    /// Gap to keep at a stop, m.
    pub standstill_m: f32,
    /// Reaction time at the token's end speed before braking, s.
    #[serde(default)]
    pub reaction_s: f32,
    /// Reaction time while the leader brakes (its token sheds speed at ≥ `braking_decel`),
    /// s; 0: `reaction_s` always. A longer one here asks for the answer to a braking leader
    /// without asking for longer gaps in steady following, where the log's followers keep
    /// about a second.
    #[serde(default)]
    pub braking_reaction_s: f32,
    /// Leader deceleration over its token (m/s²) from which `braking_reaction_s` applies.
    #[serde(default)]
    pub braking_decel: f32,
    /// The hardest brake a car makes (m/s², from the end speed of the agent's last token to
    /// the candidate's); 0: no limit. A token that sheds more is judged by what the car can
    /// reach instead: this brake's end speed, half the missing speed × the token further on.
    /// It falls short by that outcome's shortfall plus twice the distance it pretends to
    /// save, so it is never safer than the hardest brake a car makes, and the harder, the
    /// worse.
    #[serde(default)]
    pub max_decel: f32,
    /// Room (m) a slow follower may leave behind a stopped leader; 0: no limit. Behind a
    /// leader whose token ends below [`STOPPED_SPEED`], a follower whose last token ended below
    /// `close_up_speed` pays for every token that leaves more room than this (it could still
    /// drive that much further and stop with the standstill gap) as for a shortfall: the term
    /// then pays for stopping short as well as for stopping late, which otherwise leaves loose
    /// jams (the what-if's jam gap) that send their wave upstream too fast.
    #[serde(default)]
    pub close_up_m: f32,
    /// Followers slower than this (m/s, end of their last token) close up behind a stopped
    /// leader when `close_up_m` is set.
    #[serde(default = "default_close_up_speed")]
    pub close_up_speed: f32,
    /// Room (m) beyond which a follower behind a braking leader (its token sheds speed at ≥
    /// `braking_decel`) may not brake harder than the leader; 0: no limit. A token that sheds
    /// more speed than the leader's while it still leaves more than this room pays the speed
    /// it sheds in excess × one token (m), at most the room beyond the limit. It asks for the
    /// progressive brake of a car-following model instead of an early hard brake and a long
    /// coast that stops far back (a loose jam whose wave runs upstream too fast).
    #[serde(default)]
    pub progressive_m: f32,
}

/// A leader whose token ends slower than this (m/s) counts as stopped for `close_up_m`.
pub const STOPPED_SPEED: f32 = 0.5;
/// The default `close_up_speed`, m/s.
pub const CLOSE_UP_SPEED: f32 = 5.0;

fn default_close_up_speed() -> f32 {
    CLOSE_UP_SPEED
}

impl Safety {
    pub const DEFAULT_DECEL: f32 = 6.0;
    pub const DEFAULT_STANDSTILL_M: f32 = 1.0;
    pub const DEFAULT_REACTION_S: f32 = 0.5;

    /// The term at `weight` with the default rule: 6 m/s², 1 m at a stop, 0.5 s reaction, no
    /// braking reaction time, no brake limit.
    pub fn with_weight(weight: f32) -> Self {
        Safety {
            weight,
            decel: Self::DEFAULT_DECEL,
            standstill_m: Self::DEFAULT_STANDSTILL_M,
            reaction_s: Self::DEFAULT_REACTION_S,
            braking_reaction_s: 0.0,
            braking_decel: 0.0,
            max_decel: 0.0,
            close_up_m: 0.0,
            close_up_speed: CLOSE_UP_SPEED,
            progressive_m: 0.0,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(self.weight.is_finite() && self.weight > 0.0) {
            return Err(format!(
                "safety weight must be a positive number, got {}",
                self.weight
            ));
        }
        if !(self.decel.is_finite() && self.decel > 0.0) {
            return Err(format!(
                "safety deceleration must be a positive number of m/s², got {}",
                self.decel
            ));
        }
        if !(self.reaction_s.is_finite() && (0.0..=5.0).contains(&self.reaction_s)) {
            return Err(format!(
                "safety reaction time must be in 0..=5 s, got {}",
                self.reaction_s
            ));
        }
        if !(self.braking_reaction_s.is_finite() && (0.0..=5.0).contains(&self.braking_reaction_s))
        {
            return Err(format!(
                "safety reaction time behind a braking leader must be in 0..=5 s, got {}",
                self.braking_reaction_s
            ));
        }
        if self.braking_reaction_s > 0.0
            && !(self.braking_decel.is_finite() && self.braking_decel > 0.0)
        {
            return Err(format!(
                "the leader deceleration from which the braking reaction time applies must be a \
                 positive number of m/s², got {}",
                self.braking_decel
            ));
        }
        if !(self.max_decel.is_finite() && self.max_decel >= 0.0) {
            return Err(format!(
                "the safety term's largest deceleration must be a number of m/s² ≥ 0 (0: no \
                 limit), got {}",
                self.max_decel
            ));
        }
        if !(self.close_up_m.is_finite() && self.close_up_m >= 0.0) {
            return Err(format!(
                "the room a follower may leave behind a stopped leader must be a number of \
                 metres ≥ 0 (0: no limit), got {}",
                self.close_up_m
            ));
        }
        if !(self.close_up_speed.is_finite() && self.close_up_speed > 0.0) {
            return Err(format!(
                "the speed below which a follower closes up behind a stopped leader must be a \
                 positive number of m/s, got {}",
                self.close_up_speed
            ));
        }
        if !(self.progressive_m.is_finite() && self.progressive_m >= 0.0) {
            return Err(format!(
                "the room beyond which a follower may not brake harder than its braking leader \
                 must be a number of metres ≥ 0 (0: no limit), got {}",
                self.progressive_m
            ));
        }
        if self.progressive_m > 0.0 && !(self.braking_decel.is_finite() && self.braking_decel > 0.0)
        {
            return Err(format!(
                "the leader deceleration from which a follower may not brake harder than its \
                 leader must be a positive number of m/s², got {}",
                self.braking_decel
            ));
        }
        if !(self.standstill_m.is_finite() && self.standstill_m >= 0.0) {
            return Err(format!(
                "safety standstill gap must be a number of metres ≥ 0, got {}",
                self.standstill_m
            ));
        }
        Ok(())
    }
}

/// Largest shortfall counted per token (m): a leader lost to an ID switch or a mislabelled
/// lane should not outweigh everything else.
pub const MAX_SHORTFALL_M: f32 = 10.0;
/// Lateral offset (m) within which a vehicle ahead counts as in the follower's lane.
pub const LANE_HALF_WIDTH_M: f32 = 1.8;
/// Farthest leader considered (m, centre to centre).
pub const LEADER_RANGE_M: f32 = 60.0;
/// Largest heading difference (rad) between a follower and its leader.
const MAX_HEADING_GAP: f32 = 0.5;

/// The shortfalls of a batch: `[nodes × V]` in [`crate::batch::build_batch`]'s node order
/// (zero rows for nodes without a leader or without a trained target), and counts.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Shortfalls {
    pub metres: Vec<f32>,
    /// Trained nodes that have a leader.
    pub with_leader: usize,
    /// Of those, nodes whose logged target token itself is charged: it falls short (or, with
    /// [`Safety::close_up_m`], stops short; with [`Safety::progressive_m`], brakes harder than
    /// its braking leader).
    pub logged_unsafe: usize,
    /// Of those, nodes where some token falls short (where the term acts).
    pub constrained: usize,
}

/// Seconds per motion token.
const TOKEN_S: f32 = STEPS_PER_TOKEN as f32 * stopgo_core::scenario::STEP_SECONDS as f32;

/// Per-token end pose (start frame) and end speed, m/s.
fn token_ends(vocab: &MotionVocab) -> Vec<(PlanePose, f32)> {
    let dt = (stopgo_core::scenario::STEP_SECONDS) as f32;
    vocab
        .tokens
        .iter()
        .map(|t| {
            let (a, b) = (t.poses[STEPS_PER_TOKEN - 2], t.poses[STEPS_PER_TOKEN - 1]);
            (b, (b.x - a.x).hypot(b.y - a.y) / dt)
        })
        .collect()
}

/// The nearest agent ahead of `me` in its lane at boundary `k` of `scene` (valid there and at
/// k+1, with a valid token k), by distance along `me`'s heading.
pub fn leader_at(scene: &SceneSample, me: usize, k: usize) -> Option<usize> {
    let a = &scene.agents[me];
    let p = *a.poses.get(k)?;
    let (c, s) = (p.heading.cos(), p.heading.sin());
    let mut best: Option<(f32, usize)> = None;
    for (j, b) in scene.agents.iter().enumerate() {
        let usable = j != me
            && b.pose_valid.get(k).copied().unwrap_or(false)
            && b.pose_valid.get(k + 1).copied().unwrap_or(false)
            && b.token_valid.get(k).copied().unwrap_or(false);
        if !usable {
            continue;
        }
        let q = b.poses[k];
        let (dx, dy) = (q.x - p.x, q.y - p.y);
        let along = c * dx + s * dy;
        let across = c * dy - s * dx;
        let ahead = along > 0.0
            && along < LEADER_RANGE_M
            && across.abs() < LANE_HALF_WIDTH_M
            && wrap_angle(q.heading - p.heading).abs() < MAX_HEADING_GAP;
        if ahead && best.is_none_or(|(d, _)| along < d) {
            best = Some((along, j));
        }
    }
    best.map(|(_, j)| j)
}

/// The shortfall of every vocabulary token for every node of `scenes`, in batch order; the
/// nodes whose target the brake teacher set ([`crate::batch::AgentSample::taught`]) are left
/// to the teacher.
pub fn shortfalls(scenes: &[&SceneSample], vocab: &MotionVocab, safety: &Safety) -> Shortfalls {
    shortfalls_judging(scenes, vocab, safety, false)
}

/// [`shortfalls`], judging the brake teacher's nodes as well when `judge_taught`.
pub fn shortfalls_judging(
    scenes: &[&SceneSample],
    vocab: &MotionVocab,
    safety: &Safety,
    judge_taught: bool,
) -> Shortfalls {
    let v = vocab.len();
    let ends = token_ends(vocab);
    let mut out = Shortfalls::default();
    let two_b = 2.0 * safety.decel;
    for s in scenes {
        let steps = s.num_tokens().saturating_sub(1);
        for (ai, a) in s.agents.iter().enumerate() {
            for t in 0..steps {
                let start = out.metres.len();
                out.metres.resize(start + v, 0.0);
                let valid = a.token_valid[t] && a.pose_valid[t + 1];
                let target = match &a.targets {
                    Some(tg) => tg[t + 1],
                    None => a.token_valid[t + 1].then_some(a.tokens[t + 1]),
                };
                let Some(target) = target.filter(|_| valid && t + 1 >= FIRST_TARGET) else {
                    continue;
                };
                if !judge_taught && a.taught.get(t + 1).copied().unwrap_or(false) {
                    continue;
                }
                let Some(l) = leader_at(s, ai, t + 1) else {
                    continue;
                };
                let lead = &s.agents[l];
                let Some((_, lead_speed)) = ends.get(lead.tokens[t + 1] as usize).copied() else {
                    continue;
                };
                let lead_pose = lead.poses[t + 2];
                // the speed the leader sheds over its token, from the end speed of the one before
                let lead_shed = lead.token_valid[t]
                    .then(|| ends.get(lead.tokens[t] as usize))
                    .flatten()
                    .map(|&(_, before)| before - lead_speed);
                let lead_braking_hard =
                    lead_shed.is_some_and(|shed| shed / TOKEN_S >= safety.braking_decel);
                let lead_braking = safety.braking_reaction_s > 0.0 && lead_braking_hard;
                let reaction = if lead_braking {
                    safety.braking_reaction_s
                } else {
                    safety.reaction_s
                };
                let me = a.poses[t + 1];
                let (c, si) = (me.heading.cos(), me.heading.sin());
                let lengths = 0.5 * (a.size[0] + lead.size[0]);
                // the least end speed a car reaches from its last token's in one token
                let floor = (safety.max_decel > 0.0 && a.token_valid[t])
                    .then(|| ends.get(a.tokens[t] as usize))
                    .flatten()
                    .map(|&(_, now)| (now - safety.max_decel * TOKEN_S).max(0.0));
                // a slow follower behind a stopped leader: stopping short costs too
                let closing = safety.close_up_m > 0.0
                    && lead_speed < STOPPED_SPEED
                    && a.token_valid[t]
                    && ends
                        .get(a.tokens[t] as usize)
                        .is_some_and(|&(_, now)| now < safety.close_up_speed);
                // behind a braking leader: the follower's end speed before, and the leader's shed
                let progressive = (safety.progressive_m > 0.0 && lead_braking_hard)
                    .then(|| a.token_valid[t].then(|| ends.get(a.tokens[t] as usize)))
                    .flatten()
                    .flatten()
                    .zip(lead_shed)
                    .map(|(&(_, now), shed)| (now, shed));
                let row = &mut out.metres[start..start + v];
                let mut any = false;
                for (tok, &(end, token_speed)) in ends.iter().enumerate() {
                    let p = me.compose(end);
                    let mut gap = c * (lead_pose.x - p.x) + si * (lead_pose.y - p.y) - lengths;
                    let mut speed = token_speed;
                    // a brake harder than the limit: the speed difference builds up over the
                    // token, so the car really ends about half of it times the token further on
                    let mut pretended = 0.0;
                    if let Some(f) = floor.filter(|&f| token_speed < f) {
                        pretended = 0.5 * (f - token_speed) * TOKEN_S;
                        gap -= pretended;
                        speed = f;
                    }
                    let margin = gap - speed * reaction
                        + (lead_speed * lead_speed - speed * speed) / two_b
                        - safety.standstill_m;
                    let mut surplus = if closing {
                        (margin - safety.close_up_m).max(0.0)
                    } else {
                        0.0
                    };
                    if let Some((now, lead_shed)) = progressive {
                        let excess = (now - speed) - lead_shed;
                        let room = margin - safety.progressive_m;
                        if excess > 0.0 && room > 0.0 {
                            surplus = surplus.max(room.min(excess * TOKEN_S));
                        }
                    }
                    let short =
                        ((-margin).max(0.0) + 2.0 * pretended + surplus).min(MAX_SHORTFALL_M);
                    row[tok] = short;
                    any |= short > 0.0;
                }
                out.with_leader += 1;
                out.constrained += usize::from(any);
                out.logged_unsafe +=
                    usize::from(row.get(target as usize).is_some_and(|&m| m > 0.0));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::AgentSample;
    use stopgo_core::tokenizer::{MotionToken, VocabConfig};

    /// Straight tokens from 0 to 38 m/s in 2 m/s steps, each at constant speed.
    fn straight_vocab() -> MotionVocab {
        let tokens = (0..20)
            .map(|i| {
                let u = 2.0 * i as f32;
                let mut t = MotionToken::stationary();
                for (k, p) in t.poses.iter_mut().enumerate() {
                    p.x = u * 0.1 * (k + 1) as f32;
                }
                t
            })
            .collect();
        MotionVocab::from_tokens(tokens, VocabConfig::default()).expect("vocab")
    }

    /// A scene of `agents` on no map.
    fn scene_of(agents: Vec<AgentSample>) -> SceneSample {
        SceneSample {
            origin: [0.0, 0.0],
            map: Default::default(),
            agents,
        }
    }

    /// An agent on the x axis: `xs` are its boundary poses' x, `tokens` its token ids.
    fn agent(xs: &[f32], tokens: &[u32]) -> AgentSample {
        AgentSample {
            type_row: 0,
            size: [4.0, 1.8, 1.5],
            tokens: tokens.to_vec(),
            token_valid: vec![true; tokens.len()],
            poses: xs
                .iter()
                .map(|&x| PlanePose {
                    x,
                    y: 0.0,
                    heading: 0.0,
                })
                .collect(),
            pose_valid: vec![true; xs.len()],
            targets: None,
            target_speed_delta: Vec::new(),
            taught: Vec::new(),
        }
    }

    /// A node whose target the brake teacher set (`taught`) is left to the teacher: the same
    /// follower behind the stopped leader pays nothing there, and still pays at the others.
    #[test]
    fn the_teachers_nodes_are_not_judged() {
        let vocab = straight_vocab();
        let safety = Safety {
            reaction_s: 0.0,
            ..Safety::with_weight(1.0)
        };
        let mut follower = agent(&[0.0, 10.0, 20.0, 30.0, 40.0], &[10, 10, 10, 10]);
        let stopped = agent(&[50.0, 50.0, 50.0, 50.0, 50.0], &[0, 0, 0, 0]);
        let judged = shortfalls(
            &[&scene_of(vec![follower.clone(), stopped.clone()])],
            &vocab,
            &safety,
        );
        // node 1 predicts token 2: its row charges keeping 20 m/s
        let row = |s: &Shortfalls| s.metres[vocab.len()..2 * vocab.len()].to_vec();
        assert!(row(&judged)[10] > 0.0);
        follower.taught = vec![false, false, true, false];
        let taught_scene = scene_of(vec![follower, stopped]);
        let left = shortfalls(&[&taught_scene], &vocab, &safety);
        // without --brake-teacher-only the term judges the teacher's nodes as any other
        let all = shortfalls_judging(&[&taught_scene], &vocab, &safety, true);
        assert_eq!(all.metres, judged.metres);
        assert!(row(&left).iter().all(|&m| m == 0.0), "{:?}", row(&left));
        assert_eq!(left.with_leader + 1, judged.with_leader);
        // node 2 (token 3) is still judged
        let next = |s: &Shortfalls| s.metres[2 * vocab.len()..3 * vocab.len()].to_vec();
        assert_eq!(next(&left), next(&judged));
    }

    /// A follower at 20 m/s (token 10) 20 m behind a leader that has stopped: at boundary 3
    /// the leader stands 20 m ahead (token 0), so only tokens that let the follower still stop
    /// at 6 m/s² in the remaining gap are safe. With a leader still doing 20 m/s every token
    /// up to 20 m/s is safe.
    #[test]
    fn a_stopped_leader_makes_the_fast_tokens_fall_short_and_the_slow_ones_safe() {
        let vocab = straight_vocab();
        let safety = Safety {
            reaction_s: 0.0,
            ..Safety::with_weight(1.0)
        };
        let follower = agent(&[0.0, 10.0, 20.0, 30.0, 40.0], &[10, 10, 10, 10]);
        let stopped = agent(&[50.0, 50.0, 50.0, 50.0, 50.0], &[0, 0, 0, 0]);
        let scene = scene_of(vec![follower.clone(), stopped]);
        assert_eq!(leader_at(&scene, 0, 2), Some(1));
        assert_eq!(
            leader_at(&scene, 1, 2),
            None,
            "the follower is behind, not ahead"
        );
        let out = shortfalls(&[&scene], &vocab, &safety);
        let steps = scene.num_tokens() - 1;
        assert_eq!(out.metres.len(), 2 * steps * vocab.len());
        // node t = 1 (boundary 2, x = 20, leader at 50): gap after token u is 26 − 0.5 u
        // minus nothing for the stopped leader; margin = 26 − u/2 − u²/12 − 1
        let row = &out.metres[vocab.len()..2 * vocab.len()];
        let want = |u: f32| (-(26.0 - 0.5 * u - u * u / 12.0 - 1.0)).clamp(0.0, MAX_SHORTFALL_M);
        for (tok, &m) in row.iter().enumerate() {
            let u = 2.0 * tok as f32;
            assert!(
                (m - want(u)).abs() < 1e-3,
                "token {tok} ({u} m/s): {m} vs {}",
                want(u)
            );
        }
        assert_eq!(row[0], 0.0, "stopping is safe");
        assert!(row[10] > 0.0, "keeping 20 m/s falls short by {}", row[10]);
        assert!(out.logged_unsafe >= 1 && out.constrained >= out.logged_unsafe);
        // half a second of reaction at the token's speed: u/2 metres less room
        let reacting = Safety {
            reaction_s: 0.5,
            ..safety
        };
        let slow = shortfalls(&[&scene], &vocab, &reacting);
        let row = &slow.metres[vocab.len()..2 * vocab.len()];
        for (tok, &m) in row.iter().enumerate() {
            let u = 2.0 * tok as f32;
            let want = (-(26.0 - u - u * u / 12.0 - 1.0)).clamp(0.0, MAX_SHORTFALL_M);
            assert!(
                (m - want).abs() < 1e-3,
                "token {tok} ({u} m/s): {m} vs {want}"
            );
        }
        assert!(
            row[7] > 0.0 && out.metres[vocab.len() + 7] == 0.0,
            "14 m/s: safe only without reaction"
        );

        let cruising = agent(&[50.0, 60.0, 70.0, 80.0, 90.0], &[10, 10, 10, 10]);
        let scene = scene_of(vec![follower, cruising]);
        let out = shortfalls(&[&scene], &vocab, &safety);
        let row = &out.metres[vocab.len()..2 * vocab.len()];
        assert!(row[..=10].iter().all(|&m| m == 0.0), "{row:?}");
        assert!(row[19] > 0.0, "38 m/s into a 20 m/s leader 30 m ahead");
        assert_eq!(out.logged_unsafe, 0);
    }

    /// A follower creeping at 4 m/s (token 2) 20 m behind a stopped leader: with a 3 m limit
    /// on the room it may leave, standing still (19 m of room) costs the 10 m cap, the tokens
    /// that leave at most 3 m cost nothing, and the ones that fall short cost as before.
    /// Behind a moving leader, for a follower faster than the closing-up speed, or with no
    /// limit, stopping short costs nothing.
    #[test]
    fn stopping_short_of_a_stopped_leader_costs_when_closing_up_is_asked() {
        let vocab = straight_vocab();
        let base = Safety {
            reaction_s: 0.0,
            ..Safety::with_weight(1.0)
        };
        let closing = Safety {
            close_up_m: 3.0,
            ..base
        };
        // boundary 2 at x = 20; the leader's centre at 44: a bumper gap of 20 m
        let follower = agent(&[12.0, 16.0, 20.0, 22.0, 24.0], &[2, 2, 2, 2]);
        let stopped = agent(&[44.0, 44.0, 44.0, 44.0, 44.0], &[0, 0, 0, 0]);
        let scene = |f: &AgentSample, l: &AgentSample| scene_of(vec![f.clone(), l.clone()]);
        let v = vocab.len();
        let row_of =
            |sc: &SceneSample, s: &Safety| shortfalls(&[sc], &vocab, s).metres[v..2 * v].to_vec();
        let margin = |u: f32| 20.0 - 0.5 * u - u * u / 12.0 - 1.0;
        let row = row_of(&scene(&follower, &stopped), &closing);
        for (tok, &m) in row.iter().enumerate() {
            let u = 2.0 * tok as f32;
            let want = ((-margin(u)).max(0.0) + (margin(u) - 3.0).max(0.0)).min(MAX_SHORTFALL_M);
            assert!(
                (m - want).abs() < 1e-3,
                "token {tok} ({u} m/s): {m} vs {want}"
            );
        }
        assert!(
            row[0] >= MAX_SHORTFALL_M - 1e-3,
            "standing 15 m short: {}",
            row[0]
        );
        // 10 m/s leaves 5.7 m of room (2.7 too much), 12 m/s 1 m (fine), 14 m/s falls short
        assert!((row[5] - 8.0 / 3.0).abs() < 1e-3, "{row:?}");
        assert_eq!(row[6], 0.0, "{row:?}");
        assert!(row[7] > 0.0, "{row:?}");
        // no limit: stopping short is free, as before
        let plain = row_of(&scene(&follower, &stopped), &base);
        assert_eq!(plain[0], 0.0);
        assert_eq!(plain[5], 0.0);
        // a leader still moving at 4 m/s: no closing up asked
        let moving = agent(&[38.0, 40.0, 42.0, 44.0, 46.0], &[2, 2, 2, 2]);
        assert_eq!(row_of(&scene(&follower, &moving), &closing)[0], 0.0);
        // a follower still at 20 m/s is braking, not closing up
        let fast = agent(&[0.0, 10.0, 20.0, 30.0, 40.0], &[10, 10, 10, 10]);
        let fast_row = row_of(&scene(&fast, &stopped), &closing);
        assert_eq!(fast_row, row_of(&scene(&fast, &stopped), &base));
        // unless the closing-up speed is above its 20 m/s: then it pays as the creeping one
        // (the straight tokens end where they end whatever the speed before)
        let closing_fast = Safety {
            close_up_speed: 25.0,
            ..closing
        };
        assert_eq!(row_of(&scene(&fast, &stopped), &closing_fast), row);
        // and a limit below the creeping follower's 4 m/s leaves it alone too
        let closing_slow = Safety {
            close_up_speed: 3.0,
            ..closing
        };
        assert_eq!(row_of(&scene(&follower, &stopped), &closing_slow), plain);
        let e = Safety {
            close_up_m: -1.0,
            ..closing
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("room"), "{e}");
        let e = Safety {
            close_up_speed: 0.0,
            ..closing
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("closes up"), "{e}");
    }

    /// Behind a leader that sheds 4 m/s over its token (8 m/s²) the braking reaction time
    /// applies; behind one that cruises, the ordinary one.
    #[test]
    fn a_braking_leader_asks_for_the_longer_reaction_time() {
        let vocab = straight_vocab();
        let base = Safety::with_weight(1.0);
        let braking = Safety {
            braking_reaction_s: 1.5,
            braking_decel: 2.0,
            ..base
        };
        let follower = agent(&[0.0, 10.0, 20.0, 30.0, 40.0], &[10, 10, 10, 10]);
        // tokens at 20, 16, 12, 8 m/s
        let leader = agent(&[60.0, 70.0, 78.0, 84.0, 88.0], &[10, 8, 6, 4]);
        let scene = scene_of(vec![follower.clone(), leader]);
        // node t = 1: follower at 20, leader at 84 after its 12 m/s token; 4 m of lengths
        let margin = |u: f32, rho: f32| 60.0 - 0.5 * u - u * rho + (144.0 - u * u) / 12.0 - 1.0;
        let v = vocab.len();
        for (safety, rho) in [(base, 0.5), (braking, 1.5)] {
            let out = shortfalls(&[&scene], &vocab, &safety);
            for (tok, &m) in out.metres[v..2 * v].iter().enumerate() {
                let u = 2.0 * tok as f32;
                let want = (-margin(u, rho)).clamp(0.0, MAX_SHORTFALL_M);
                assert!((m - want).abs() < 1e-3, "ρ {rho}, {u} m/s: {m} vs {want}");
            }
        }
        let short = |s: &Safety| shortfalls(&[&scene], &vocab, s).metres[v + 10];
        assert!(
            short(&base) == 0.0 && short(&braking) > 0.0,
            "keeping 20 m/s: safe only with the short reaction"
        );
        // a cruising leader: the braking reaction time changes nothing
        let cruising = agent(&[50.0, 60.0, 70.0, 80.0, 90.0], &[10, 10, 10, 10]);
        let scene = SceneSample {
            agents: vec![follower, cruising],
            ..scene
        };
        assert_eq!(
            shortfalls(&[&scene], &vocab, &base).metres,
            shortfalls(&[&scene], &vocab, &braking).metres
        );
        let e = Safety {
            braking_decel: 0.0,
            ..braking
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("braking reaction"), "{e}");
    }

    /// Behind a leader that sheds 4 m/s over its token (20 → 16 → 12 m/s, 8 m/s²), a 20 m/s
    /// follower with room to spare pays half a metre per m/s it sheds beyond the leader's 4:
    /// keeping 16 m/s or more is free, stopping at once pays 8 m. Where the room beyond the
    /// limit is smaller, it pays that room; a cruising leader, or one braking softer than
    /// `braking_decel`, asks nothing.
    #[test]
    fn braking_harder_than_a_braking_leader_costs_while_there_is_room() {
        let vocab = straight_vocab();
        let base = Safety {
            braking_decel: 2.0,
            ..Safety::with_weight(1.0)
        };
        let progressive = Safety {
            progressive_m: 3.0,
            ..base
        };
        let follower = agent(&[0.0, 10.0, 20.0, 30.0, 40.0], &[10, 10, 10, 10]);
        let leader = agent(&[60.0, 70.0, 78.0, 84.0, 88.0], &[10, 8, 6, 4]);
        let scene = scene_of(vec![follower.clone(), leader]);
        let v = vocab.len();
        let row =
            |sc: &SceneSample, s: &Safety| shortfalls(&[sc], &vocab, s).metres[v..2 * v].to_vec();
        // node t = 1: follower at 20, leader at 84 after its 12 m/s token; 4 m of lengths
        let margin = |u: f32| 60.0 - 0.5 * u - 0.5 * u + (144.0 - u * u) / 12.0 - 1.0;
        let plain = row(&scene, &base);
        let asked = row(&scene, &progressive);
        for (tok, (&p, &m)) in plain.iter().zip(&asked).enumerate() {
            let u = 2.0 * tok as f32;
            let want = ((-margin(u)).max(0.0) + (0.5 * (16.0 - u)).max(0.0)).min(MAX_SHORTFALL_M);
            assert!((m - want).abs() < 1e-3, "{u} m/s: {m} vs {want}");
            let before = (-margin(u)).clamp(0.0, MAX_SHORTFALL_M);
            assert!(
                (p - before).abs() < 1e-3,
                "{u} m/s without the rule: {p} vs {before}"
            );
        }
        assert!(
            (asked[0] - 8.0).abs() < 1e-3,
            "stopping at once: {}",
            asked[0]
        );
        assert_eq!(asked[8], 0.0, "shedding what the leader sheds is free");
        // little room beyond the limit: 12 m/s leaves 47 m, 1 m beyond a 46 m limit
        let tight = row(
            &scene,
            &Safety {
                progressive_m: 46.0,
                ..base
            },
        );
        assert!((tight[6] - 1.0).abs() < 1e-3, "{}", tight[6]);
        assert_eq!(tight[7], 0.0, "14 m/s leaves less than 46 m");
        // the leader's 8 m/s² is below a 10 m/s² threshold: nothing asked
        let soft = Safety {
            braking_decel: 10.0,
            ..progressive
        };
        assert_eq!(row(&scene, &soft), plain);
        // a cruising leader: nothing asked either
        let cruising = agent(&[50.0, 60.0, 70.0, 80.0, 90.0], &[10, 10, 10, 10]);
        let scene = SceneSample {
            agents: vec![follower, cruising],
            ..scene
        };
        assert_eq!(row(&scene, &progressive), row(&scene, &base));
        let e = Safety {
            braking_decel: 0.0,
            ..progressive
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("harder than its"), "{e}");
        let e = Safety {
            progressive_m: -1.0,
            ..progressive
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("harder than its"), "{e}");
    }

    /// With a 8 m/s² limit a follower at 20 m/s can reach 16 m/s in one token: behind a
    /// stopped leader every slower token falls short by more than the 16 m/s one, the more
    /// the slower; tokens at 16 m/s and above keep their shortfalls.
    #[test]
    fn brakes_harder_than_a_car_makes_are_never_safer() {
        let vocab = straight_vocab();
        let free = Safety {
            reaction_s: 0.0,
            ..Safety::with_weight(1.0)
        };
        let limited = Safety {
            max_decel: 8.0,
            ..free
        };
        let follower = agent(&[0.0, 10.0, 20.0, 30.0, 40.0], &[10, 10, 10, 10]);
        let stopped = agent(&[50.0, 50.0, 50.0, 50.0, 50.0], &[0, 0, 0, 0]);
        let scene = scene_of(vec![follower, stopped]);
        let v = vocab.len();
        let row = |s: &Safety| shortfalls(&[&scene], &vocab, s).metres[v..2 * v].to_vec();
        let (a, b) = (row(&free), row(&limited));
        assert_eq!(a[0], 0.0, "without a limit stopping at once is safe");
        assert_eq!(a[9..], b[9..], "faster than 16 m/s: as before");
        assert!(
            (a[8] - b[8]).abs() < 1e-3,
            "16 m/s itself: {} vs {}",
            a[8],
            b[8]
        );
        // 16 m/s: gap 26 − 8, margin 18 − 256/12 − 1 = −4.33
        assert!((b[8] - 4.333).abs() < 1e-2, "{}", b[8]);
        for u in 0..8 {
            // pretended distance 0.5 (16 − u) 0.5; the outcome ties with 16 m/s, plus it once more
            let want = b[8] + 0.25 * (16.0 - 2.0 * u as f32);
            assert!((b[u] - want).abs() < 1e-2, "token {u}: {} vs {want}", b[u]);
            assert!(b[u] > b[u + 1], "token {u} is worse than token {}", u + 1);
        }
        let e = Safety {
            max_decel: -1.0,
            ..free
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("largest deceleration"), "{e}");
    }

    #[test]
    fn bad_settings_are_named() {
        let ok = Safety {
            reaction_s: 0.0,
            ..Safety::with_weight(0.5)
        };
        assert!(ok.validate().is_ok());
        let e = Safety { weight: 0.0, ..ok }.validate().unwrap_err();
        assert!(e.contains("weight"), "{e}");
        let e = Safety {
            decel: f32::NAN,
            ..ok
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("deceleration"), "{e}");
        let e = Safety {
            standstill_m: -1.0,
            ..ok
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("standstill"), "{e}");
        let e = Safety {
            reaction_s: -0.1,
            ..ok
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("reaction"), "{e}");
    }
}
