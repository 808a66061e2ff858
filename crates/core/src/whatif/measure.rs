//! What one rollout shows about the platoon: speeds and accelerations along the direction of
//! travel, the first follower's collision, stop, response and gaps, the followers' speed drops
//! and the upstream wave.
//!
//! **Waves** are measured where they are in space (Eulerian, as traffic waves are quoted): a
//! follower enters the wave at the first step after the event at which its speed is below
//! 30 % of its speed before the event (the stop criterion), at its position along the
//! direction of travel at that step; the wave speed is the least-squares slope of those
//! (position, time) points over the followers that entered ([`wave_speed_kmh`]), negative
//! when the wave travels upstream. For IDM (no reaction delay) behind a 6 m/s² stop this is
//! about −20 km/h, the jam front of traffic-flow theory. (The front of the first reactions,
//! 1 m/s speed drops, is no measure of it: a policy without reaction delay passes it back
//! almost at once, and its fitted speed is dominated by noise in the onset times.)
//!
//! Kinematics (steps `k = 0..=H`, `k = 0` the current step, 10 Hz): `s_k` is the position along
//! the direction of travel; the raw speed is `r_k = (s_k − s_{k−1}) / 0.1 s` (`r_0` the logged
//! speed at the current step, and steps before it count as `r_0`); the **speed** `v_k` is the
//! trailing mean of `r` over 5 steps (0.5 s, one SMART motion token, so tokenised motion reads
//! as the token's mean speed rather than jumps at token boundaries) and the **acceleration**
//! `a_k = (v_k − v_{k−1}) / 0.1 s = (r_k − r_{k−5}) / 0.5 s`. Trailing means are causal: a
//! change shows at the step it happens, never before.

use crate::geometry::boxes_overlap;
use crate::policy::Pose;
use crate::scenario::{ObjectState, Scenario};
use glam::{DVec2, Vec3};

/// Step, seconds.
pub const DT: f64 = 0.1;
/// Steps of the trailing speed mean.
pub const SMOOTH_STEPS: usize = 5;
/// Follower 1 responds when its acceleration first falls below this (m/s²), or, when it was
/// already decelerating the step before the event, this much below that deceleration.
pub const RESPONSE_ACCEL: f64 = -1.0;
/// Share of the initial speed below which a follower counts as stopped (follower 1's stop
/// share) and as inside the wave (the wave speed).
pub const STOP_FRACTION: f64 = 0.3;
/// Decelerations above this (m/s²) are not physical for a car.
pub const IMPLAUSIBLE_DECEL: f64 = 9.0;
/// Time gaps count only while the follower moves faster than this, m/s.
pub const TIME_GAP_MIN_SPEED: f64 = 1.0;

/// Speeds and accelerations of one object along the direction of travel (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// Position along the direction of travel, m.
    pub s: Vec<f64>,
    /// Trailing 5-step mean speed, m/s.
    pub v: Vec<f64>,
    /// Acceleration, m/s² (`a[0] = 0`).
    pub a: Vec<f64>,
}

impl Kinematics {
    /// From positions `s[0..=H]` and the speed `v_now` at step 0.
    pub fn new(s: &[f64], v_now: f64) -> Self {
        let n = s.len();
        let r: Vec<f64> = (0..n)
            .map(|k| {
                if k == 0 {
                    v_now
                } else {
                    (s[k] - s[k - 1]) / DT
                }
            })
            .collect();
        let w = SMOOTH_STEPS as isize;
        let v: Vec<f64> = (0..n as isize)
            .map(|k| (k - w + 1..=k).map(|j| r[j.max(0) as usize]).sum::<f64>() / w as f64)
            .collect();
        let a = (0..n)
            .map(|k| if k == 0 { 0.0 } else { (v[k] - v[k - 1]) / DT })
            .collect();
        Kinematics {
            s: s.to_vec(),
            v,
            a,
        }
    }

    /// First step `k ≥ from` at which the speed is at least `drop` below `v_ref`.
    pub fn onset(&self, from: usize, v_ref: f64, drop: f64) -> Option<usize> {
        (from..self.v.len()).find(|&k| self.v[k] <= v_ref - drop)
    }

    /// Least speed from step `from` on.
    pub fn min_speed_from(&self, from: usize) -> f64 {
        self.v[from.min(self.v.len())..]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }
}

/// What is fixed about a scene before any rollout: the platoon's slots among the sim agents,
/// their logged start, boxes and the direction of travel.
#[derive(Debug, Clone)]
pub struct SceneFrame {
    pub dir: DVec2,
    /// Slots (indices into the sim agents) of the leader and the followers, leader first.
    pub slots: Vec<usize>,
    /// Logged pose and speed along `dir` at the current step, per member.
    pub start: Vec<Pose>,
    pub v_now: Vec<f64>,
    /// Logged box size at the current step, per member.
    pub size: Vec<Vec3>,
    /// Event step (steps after the current one) and horizon.
    pub event: usize,
    pub horizon: usize,
}

impl SceneFrame {
    /// The frame of `platoon` among `agents` (track indices of the sim agents).
    pub fn new(
        scenario: &Scenario,
        agents: &[usize],
        platoon: &super::Platoon,
    ) -> Result<Self, crate::Error> {
        let dir = platoon.direction();
        let now = scenario.current_index;
        let mut f = SceneFrame {
            dir,
            slots: Vec::new(),
            start: Vec::new(),
            v_now: Vec::new(),
            size: Vec::new(),
            event: platoon.event_step,
            horizon: platoon.horizon_steps,
        };
        for m in platoon.members() {
            let (track, state) = crate::policy::agent_at_current(scenario, m)?;
            let slot = agents.iter().position(|&a| a == m).ok_or_else(|| {
                crate::Error::invalid(
                    format!("what-if on scenario {}", scenario.id),
                    format!("platoon object {} is not simulated", track.id),
                )
            })?;
            f.slots.push(slot);
            f.start.push(Pose {
                position: state.center,
                heading: f64::from(state.heading),
            });
            let v = crate::policy::constant_speed::last_velocity(track, now, &scenario.timestamps);
            f.v_now.push(v.dot(dir));
            f.size.push(state.size);
        }
        Ok(f)
    }

    /// Kinematics of member `m` from its future poses (`H` of them).
    pub fn kinematics(&self, m: usize, future: &[Pose]) -> Kinematics {
        let s: Vec<f64> = std::iter::once(self.start[m])
            .chain(future.iter().copied())
            .map(|p| p.xy().dot(self.dir))
            .collect();
        Kinematics::new(&s, self.v_now[m])
    }

    fn state(&self, m: usize, p: Pose) -> ObjectState {
        ObjectState {
            center: p.position,
            size: self.size[m],
            heading: p.heading as f32,
            valid: true,
            ..Default::default()
        }
    }

    /// Bumper gap between members `front` and `back` along the direction of travel, m.
    fn gap(&self, front: &Kinematics, back: &Kinematics, k: usize, i: usize, j: usize) -> f64 {
        front.s[k] - back.s[k] - f64::from(self.size[i].x + self.size[j].x) / 2.0
    }

    /// Measures one rollout: `future[agent][step]` poses of every sim agent.
    pub fn measure(&self, future: &[Vec<Pose>]) -> RolloutMeasure {
        let kin: Vec<Kinematics> = (0..self.slots.len())
            .map(|m| self.kinematics(m, &future[self.slots[m]][..self.horizon]))
            .collect();
        let kb = self.event;
        let end = self.horizon;
        let followers = kin.len() - 1;
        let pose = |m: usize, k: usize| {
            if k == 0 {
                self.start[m]
            } else {
                future[self.slots[m]][k - 1]
            }
        };
        let (lead, f1) = (&kin[0], &kin[1]);
        let v0: Vec<f64> = kin.iter().map(|q| q.v[kb - 1]).collect();
        let collision = (kb..=end)
            .any(|k| boxes_overlap(&self.state(0, pose(0, k)), &self.state(1, pose(1, k))));
        let min_f1 = f1.min_speed_from(kb);
        let stopped = min_f1 < STOP_FRACTION * v0[1];
        // a follower already braking before the event responds when it brakes 1 m/s² harder
        let respond_below = RESPONSE_ACCEL + f1.a[kb - 1].min(0.0);
        let response_delay = (kb..=end)
            .find(|&k| f1.a[k] < respond_below)
            .map(|k| (k - kb) as f64 * DT);
        let gaps: Vec<f64> = (kb..=end).map(|k| self.gap(lead, f1, k, 0, 1)).collect();
        let min_gap = gaps.iter().copied().fold(f64::INFINITY, f64::min);
        let min_time_gap = (kb..=end)
            .zip(&gaps)
            .filter(|(k, _)| f1.v[*k] > TIME_GAP_MIN_SPEED)
            .map(|(k, g)| g.max(0.0) / f1.v[k])
            .reduce(f64::min);
        let peak = |q: &Kinematics| q.a[kb..=end].iter().map(|a| -a).fold(0.0, f64::max);
        let peaks: Vec<f64> = kin[1..].iter().map(peak).collect();
        let implausible =
            peaks.iter().filter(|&&p| p > IMPLAUSIBLE_DECEL).count() as f64 / followers as f64;
        let drops: Vec<f64> = (1..kin.len())
            .map(|m| v0[m] - kin[m].min_speed_from(kb))
            .collect();
        // (position, seconds since the event) at which each follower enters the wave
        let jam: Vec<(f64, f64)> = (1..kin.len())
            .filter_map(|m| {
                let k = kin[m].onset(kb, v0[m], (1.0 - STOP_FRACTION) * v0[m])?;
                Some((kin[m].s[k], (k - kb) as f64 * DT))
            })
            .collect();
        // spacing inside the jam at the horizon: each follower that ended it slow, behind a
        // member that did too (an overlap is a collision, not a spacing)
        let slow_at_end =
            |m: usize| v0[m] > TIME_GAP_MIN_SPEED && kin[m].v[end] < STOP_FRACTION * v0[m];
        let jam_gaps: Vec<f64> = (1..kin.len())
            .filter(|&m| slow_at_end(m) && slow_at_end(m - 1))
            .map(|m| self.gap(&kin[m - 1], &kin[m], end, m - 1, m))
            .filter(|g| *g >= 0.0)
            .collect();
        RolloutMeasure {
            jam_gap: (!jam_gaps.is_empty())
                .then(|| jam_gaps.iter().sum::<f64>() / jam_gaps.len() as f64),
            collision,
            stopped,
            response_delay,
            min_gap,
            min_time_gap,
            peak_decel: peaks[0],
            implausible_decel_share: implausible,
            speed_drops: drops,
            wave_kmh: wave_speed_kmh(&jam),
            wave_followers: jam.len(),
            speeds: kin.into_iter().map(|q| q.v).collect(),
        }
    }
}

/// Wave speed, km/h, from `(position along the direction of travel, time)` at which each
/// follower entered the wave: the least-squares slope of time against position, inverted
/// (metres per second, × 3.6). Negative when the wave travels upstream. `None` with fewer than
/// 2 points or when the times do not vary with position.
pub fn wave_speed_kmh(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, mt) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxt: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - mt)).sum();
    if sxx <= 1e-9 {
        return None;
    }
    let slope = sxt / sxx; // seconds of onset delay per metre
    (slope.abs() > 1e-9).then(|| 3.6 / slope)
}

/// One rollout's measurements (module docs for the definitions; "after the event" means steps
/// `event..=H`).
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutMeasure {
    /// Follower 1's box overlaps the leader's at a step after the event.
    pub collision: bool,
    /// Follower 1's least speed after the event is below 30 % of its speed before it.
    pub stopped: bool,
    /// Seconds from the event to follower 1's first acceleration below −1 m/s² (below its
    /// acceleration before the event − 1 m/s² when that was negative).
    pub response_delay: Option<f64>,
    /// Least bumper gap leader → follower 1 after the event, m (negative: overlap).
    pub min_gap: f64,
    /// Least gap / follower-1 speed after the event while it moves faster than 1 m/s, s.
    pub min_time_gap: Option<f64>,
    /// Follower 1's largest deceleration after the event, m/s².
    pub peak_decel: f64,
    /// Share of the followers whose largest deceleration exceeds 9 m/s².
    pub implausible_decel_share: f64,
    /// Per follower: speed before the event − least speed after it, m/s.
    pub speed_drops: Vec<f64>,
    /// Wave speed ([`wave_speed_kmh`], module docs) over the followers that fell below 30 % of
    /// their speed, km/h.
    pub wave_kmh: Option<f64>,
    /// How many followers entered that wave.
    pub wave_followers: usize,
    /// Mean bumper gap at the horizon between each follower and the member ahead, over the
    /// pairs that both ended it below 30 % of their speed before the event (overlaps left
    /// out), m: the spacing in the jam, which sets how fast its front runs upstream.
    pub jam_gap: Option<f64>,
    /// Per member (leader first): the speed at steps `0..=H`, m/s.
    pub speeds: Vec<Vec<f64>>,
}
