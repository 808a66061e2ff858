//! IDM as a scenario policy: vehicles snap to the lane they occupy and follow it (and its
//! straightest successors) with SUMO's longitudinal rule, keeping their lateral offset; the
//! leader is the nearest lane-following agent ahead on the same lane chain. Agents that are not
//! vehicles, or are off every lane, keep their last velocity.

use super::IdmParams;
use crate::error::Error;
use crate::map::LaneIndex;
use crate::policy::constant_speed::last_velocity;
use crate::policy::{Controller, Policy, Pose, SimTrace};
use crate::scenario::{ObjectType, STEP_SECONDS, Scenario};
use glam::{DVec2, DVec3};
use std::sync::{Arc, Mutex};

/// The IDM baseline policy.
#[derive(Debug)]
pub struct IdmPolicy {
    pub params: IdmParams,
    /// A vehicle farther than this from every lane centre keeps its velocity instead, m.
    pub snap_radius: f64,
    /// Largest angle between vehicle and lane heading for snapping, radians.
    pub max_heading_diff: f64,
    /// One-entry cache: the lane index and initial states of the last scenario prepared.
    cache: Mutex<Option<(CacheKey, Arc<Prepared>)>>,
}

type CacheKey = (String, usize, Vec<usize>);

#[derive(Debug, Clone, Copy)]
enum Start {
    Lane {
        lane: usize,
        s: f64,
        lateral: f64,
        dz: f64,
        v: f64,
        v0: f64,
    },
    Constant {
        center: DVec3,
        velocity: DVec2,
        heading: f64,
    },
}

#[derive(Debug)]
struct Prepared {
    index: LaneIndex,
    start: Vec<Start>,
    length: Vec<f64>,
}

impl IdmPolicy {
    /// An IDM policy with validated parameters and default snapping (2 m, 45°).
    pub fn new(params: IdmParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(IdmPolicy {
            params,
            snap_radius: 2.0,
            max_heading_diff: std::f64::consts::FRAC_PI_4,
            cache: Mutex::new(None),
        })
    }

    fn prepare(&self, scenario: &Scenario, agents: &[usize]) -> Result<Arc<Prepared>, Error> {
        let key: CacheKey = (
            scenario.id.clone(),
            scenario.map_features.as_ptr() as usize,
            agents.to_vec(),
        );
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((k, p)) = cache.as_ref()
            && *k == key
        {
            return Ok(p.clone());
        }
        let index = LaneIndex::from_scenario(scenario);
        let now = scenario.current_index;
        let mut start = Vec::with_capacity(agents.len());
        let mut length = Vec::with_capacity(agents.len());
        for &a in agents {
            let (track, st) = crate::policy::agent_at_current(scenario, a)?;
            let heading = f64::from(st.heading);
            let velocity = last_velocity(track, now, &scenario.timestamps);
            let snapped = (track.object_type == ObjectType::Vehicle)
                .then(|| {
                    index.project_filtered(
                        st.center.truncate(),
                        Some((heading, self.max_heading_diff)),
                        self.snap_radius,
                        |_| true,
                    )
                })
                .flatten();
            start.push(match snapped {
                Some(p) => {
                    let dir = DVec2::from_angle(p.heading);
                    let lane_z = index.pose_at(p.lane, p.s, p.lateral).0.z;
                    Start::Lane {
                        lane: p.lane,
                        s: p.s,
                        lateral: p.lateral,
                        dz: st.center.z - lane_z,
                        v: velocity.dot(dir).max(0.0),
                        v0: self.params.desired_speed(index.lanes()[p.lane].speed_limit),
                    }
                }
                None => Start::Constant {
                    center: st.center,
                    velocity,
                    heading,
                },
            });
            length.push(f64::from(st.length()).max(0.0));
        }
        let prepared = Arc::new(Prepared {
            index,
            start,
            length,
        });
        *cache = Some((key, prepared.clone()));
        Ok(prepared)
    }
}

impl Policy for IdmPolicy {
    /// `idm`, or `idm@action_step=S` when drivers decide less often than every step.
    fn name(&self) -> String {
        match self.params.steps_per_action() {
            1 => "idm".into(),
            _ => format!("idm@action_step={}", self.params.action_step),
        }
    }

    fn begin<'a>(
        &'a self,
        scenario: &'a Scenario,
        agents: &[usize],
        _seed: u64,
    ) -> Result<Box<dyn Controller + 'a>, Error> {
        let prepared = self.prepare(scenario, agents)?;
        let mut lane_state = Vec::new();
        for (i, s) in prepared.start.iter().enumerate() {
            if let Start::Lane {
                lane,
                s,
                lateral,
                dz,
                v,
                v0,
            } = *s
            {
                lane_state.push(LaneAgent {
                    agent: i,
                    lane,
                    s,
                    lateral,
                    dz,
                    v,
                    v0,
                });
            }
        }
        Ok(Box::new(IdmController {
            params: self.params,
            prepared,
            current: scenario.current_index,
            order: Vec::new(),
            next_v: Vec::new(),
            accel: vec![0.0; lane_state.len()],
            emitted: vec![None; lane_state.len()],
            lane_state,
        }))
    }
}

#[derive(Debug, Clone, Copy)]
struct LaneAgent {
    agent: usize,
    lane: usize,
    s: f64,
    lateral: f64,
    dz: f64,
    v: f64,
    v0: f64,
}

struct IdmController {
    params: IdmParams,
    prepared: Arc<Prepared>,
    lane_state: Vec<LaneAgent>,
    current: usize,
    /// Scratch: (lane, s, index into lane_state), sorted.
    order: Vec<(usize, f64, usize)>,
    next_v: Vec<f64>,
    /// Per lane agent, the acceleration of its last decision (held between decisions).
    accel: Vec<f64>,
    /// Per lane agent, the position this controller emitted last step.
    emitted: Vec<Option<DVec3>>,
}

impl IdmController {
    /// (gap, leader speed) of lane agent `i`, from the sorted previous-step states.
    fn leader(&self, i: usize) -> Option<(f64, f64)> {
        let me = &self.lane_state[i];
        let idx = &self.prepared.index;
        let len = &self.prepared.length;
        let look = self.params.look_ahead;
        let mut lane = me.lane;
        let mut offset = 0.0; // arc length from the start of `lane` back to me, negated
        for _ in 0..16 {
            // First agent on `lane` strictly ahead of me (by sort order on ties).
            let from = self
                .order
                .partition_point(|o| (o.0, o.1) < (lane, me.s - offset));
            for o in &self.order[from..] {
                if o.0 != lane {
                    break;
                }
                if o.2 == i {
                    continue;
                }
                let other = &self.lane_state[o.2];
                let ahead = other.s + offset - me.s;
                if ahead < 0.0 {
                    continue;
                }
                if ahead > look {
                    return None;
                }
                let gap = ahead - 0.5 * (len[me.agent] + len[other.agent]);
                return Some((gap, other.v));
            }
            offset += idx.lanes()[lane].length();
            if offset - me.s > look {
                return None;
            }
            lane = idx.straightest_exit(lane)?;
        }
        None
    }
}

impl Controller for IdmController {
    fn step(&mut self, trace: &SimTrace) -> Vec<Pose> {
        let dt = STEP_SECONDS;
        self.resync(trace, dt);
        self.order.clear();
        self.order.extend(
            self.lane_state
                .iter()
                .enumerate()
                .map(|(k, a)| (a.lane, a.s, k)),
        );
        self.order
            .sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)).then(x.2.cmp(&y.2)));
        self.next_v.clear();
        // the first step from the current one is a decision, then every action step
        let decides = (trace.last_step().saturating_sub(self.current))
            .is_multiple_of(self.params.steps_per_action());
        for i in 0..self.lane_state.len() {
            let a = &self.lane_state[i];
            let v = if decides {
                let v = self.params.next_speed(a.v, a.v0, self.leader(i), dt);
                self.accel[i] = (v - a.v) / dt;
                v
            } else {
                (a.v + self.accel[i] * dt).max(0.0)
            };
            self.next_v.push(v);
        }
        let idx = &self.prepared.index;
        for (a, &v) in self.lane_state.iter_mut().zip(&self.next_v) {
            let s = a.s + self.params.advance(a.v, v, dt);
            let (lane, s) = idx.normalize(a.lane, s);
            if lane != a.lane {
                a.v0 = self.params.desired_speed(idx.lanes()[lane].speed_limit);
            }
            (a.lane, a.s, a.v) = (lane, s, v);
        }
        let k = (trace.last_step() + 1).saturating_sub(self.current) as f64;
        let mut out: Vec<Pose> = self
            .prepared
            .start
            .iter()
            .map(|s| match *s {
                Start::Constant {
                    center,
                    velocity,
                    heading,
                } => Pose {
                    position: center + (velocity * (k * dt)).extend(0.0),
                    heading,
                },
                Start::Lane { .. } => Pose::default(),
            })
            .collect();
        for (a, e) in self.lane_state.iter().zip(&mut self.emitted) {
            let (mut position, heading) = idx.pose_at(a.lane, a.s, a.lateral);
            position.z += a.dz;
            out[a.agent] = Pose { position, heading };
            *e = Some(position);
        }
        out
    }
}

impl IdmController {
    /// Agents whose last pose in the trace is not the one emitted were moved by a wrapper
    /// (a what-if brake): continue them from the trace, so their followers react.
    fn resync(&mut self, trace: &SimTrace, dt: f64) {
        let t = trace.last_step();
        let idx = &self.prepared.index;
        for (a, e) in self.lane_state.iter_mut().zip(&self.emitted) {
            let (Some(e), Some(poses)) = (e, trace.poses.get(a.agent)) else {
                continue;
            };
            let (Some(now), Some(prev)) =
                (poses.get(t), t.checked_sub(1).and_then(|p| poses.get(p)))
            else {
                continue;
            };
            if now.position == *e {
                continue;
            }
            let near = idx.project_filtered(
                now.position.truncate(),
                Some((now.heading, std::f64::consts::FRAC_PI_4)),
                5.0,
                |_| true,
            );
            if let Some(p) = near {
                (a.lane, a.s, a.lateral) = (p.lane, p.s, p.lateral);
                a.v = (now.position - prev.position).truncate().length() / dt;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::constant_speed::tests::straight_scenario;
    use crate::scenario::{Lane, LaneType, MapFeature, MapFeatureKind};

    fn with_lanes(mut sc: Scenario) -> Scenario {
        for (id, y) in [(1i64, 0.0), (2, 4.0)] {
            let mut lane = Lane::new(
                LaneType::Freeway,
                vec![DVec3::new(-50.0, y, 0.0), DVec3::new(2000.0, y, 0.0)],
            );
            lane.speed_limit_mph = Some(200.0);
            sc.map_features.push(MapFeature {
                id,
                kind: MapFeatureKind::Lane(lane),
            });
        }
        sc
    }

    /// Each agent's poses over the whole scenario (`[agent][step]`): its history, then 80
    /// simulated steps of `policy` (seed 7).
    fn run(sc: &Scenario, policy: &dyn Policy) -> Vec<Vec<Pose>> {
        let agents = sc.sim_agent_indices();
        let future = crate::rollout::rollout_once(policy, sc, &agents, 7, 80).unwrap();
        let history = SimTrace::from_history(sc, &agents).poses;
        history
            .into_iter()
            .zip(future)
            .map(|(mut poses, simulated)| {
                poses.extend(simulated);
                poses
            })
            .collect()
    }

    #[test]
    fn free_vehicle_follows_sumo_rule_and_keeps_its_lane_offset() {
        // One vehicle per lane at 10 m/s, lane 2 holds the second vehicle 0 m lateral.
        let mut sc = with_lanes(straight_scenario(&[(10.0, true), (10.0, true)]));
        for s in &mut sc.tracks[0].states {
            s.center.y = 0.7;
        }
        let p = IdmParams::default();
        let trace = run(&sc, &IdmPolicy::new(p).unwrap());
        let (mut x, mut v) = (sc.tracks[0].states[10].center.x, 10.0);
        assert_eq!(trace[0].len(), 91);
        for (t, got) in trace[0].iter().enumerate().skip(11) {
            let v1 = p.next_speed(v, 30.0, None, 0.1);
            x += p.advance(v, v1, 0.1);
            v = v1;
            assert!(
                (got.position.x - x).abs() < 1e-9,
                "step {t}: {} vs {x}",
                got.position.x
            );
            assert!((got.position.y - 0.7).abs() < 1e-12);
            assert!((got.position.z - 0.5).abs() < 1e-12);
        }
    }

    #[test]
    fn follower_brakes_for_a_stopped_leader_in_its_lane_only() {
        // Agent 0 stopped at x = 60 in lane 1 (it pulls away under IDM); agent 1 at 15 m/s
        // behind it in lane 1; agent 2 at 15 m/s alone in lane 2.
        let mut sc = with_lanes(straight_scenario(&[
            (0.0, true),
            (15.0, true),
            (15.0, true),
        ]));
        for s in &mut sc.tracks[0].states {
            s.center.x = 60.0;
        }
        for s in &mut sc.tracks[1].states {
            s.center.y = 0.0;
        }
        for s in &mut sc.tracks[2].states {
            s.center.y = 4.0;
        }
        let trace = run(&sc, &IdmPolicy::new(IdmParams::default()).unwrap());
        let speed =
            |a: usize, t: usize| (trace[a][t].position.x - trace[a][t - 1].position.x) / 0.1;
        let mut min_follower = f64::MAX;
        assert_eq!(trace[0].len(), 91);
        for (t, (leader, follower)) in trace[0].iter().zip(&trace[1]).enumerate().skip(11) {
            let gap = leader.position.x - follower.position.x - 4.5;
            assert!(gap > 1.0, "step {t}: gap {gap}");
            min_follower = min_follower.min(speed(1, t));
        }
        assert!(min_follower < 12.0, "follower braked to {min_follower}");
        assert!(speed(2, 11) > 15.0, "the free lane accelerates");
        assert!(speed(2, 90) > speed(1, 90) + 3.0);
    }

    /// 8 s of IDM with the what-if brake of object 100 (6 m/s² from step 20).
    fn run_with_leader_braking(sc: &Scenario) -> Vec<Vec<Pose>> {
        run_with_leader_braking_as(sc, IdmParams::default())
    }

    fn run_with_leader_braking_as(sc: &Scenario, params: IdmParams) -> Vec<Vec<Pose>> {
        use crate::policy::whatif::{Braking, HardBrake};
        let brake = HardBrake {
            object_id: 100,
            from_step: 20,
            decel: 6.0,
            hold_steps: 0,
        };
        let policy = Braking {
            inner: IdmPolicy::new(params).unwrap(),
            brake,
        };
        run(sc, &policy)
    }

    /// A leader 50 m ahead of its follower in lane 1, both at 20 m/s.
    fn leader_50_m_ahead() -> Scenario {
        let mut sc = with_lanes(straight_scenario(&[(20.0, true), (20.0, true)]));
        for s in &mut sc.tracks[0].states {
            (s.center.x, s.center.y) = (s.center.x + 50.0, 0.0);
        }
        for s in &mut sc.tracks[1].states {
            s.center.y = 0.0;
        }
        sc
    }

    #[test]
    fn followers_react_to_a_what_if_brake() {
        let sc = leader_50_m_ahead();
        let trace = run_with_leader_braking(&sc);
        let x = |a: usize, t: usize| trace[a][t].position.x;
        assert!((x(0, 90) - x(0, 89)).abs() < 1e-9, "the leader stopped");
        assert!(x(0, 90) - x(1, 90) > 4.5, "no collision");
        let v = |t: usize| (x(1, t) - x(1, t - 1)) / 0.1;
        let slowest = (21..=90).map(v).fold(f64::MAX, f64::min);
        assert!(
            v(20) > 19.0 && slowest < 8.0,
            "follower {} → {slowest} m/s",
            v(20)
        );
    }

    /// The stop-and-go wave as users run it (the IDM policy through rollout steps): a
    /// platoon of five at 20 m/s, 30 m apart in one lane; the leader brakes hard and each
    /// follower slows later than the one ahead of it, the drop travelling upstream.
    #[test]
    fn a_brake_travels_upstream_through_a_platoon() {
        let mut sc = with_lanes(straight_scenario(&[(20.0, true); 5]));
        for (i, track) in sc.tracks.iter_mut().enumerate() {
            for s in &mut track.states {
                (s.center.x, s.center.y) = (s.center.x + 100.0 - 30.0 * i as f64, 0.0);
            }
        }
        let trace = run_with_leader_braking(&sc);
        let v = |a: usize, t: usize| (trace[a][t].position.x - trace[a][t - 1].position.x) / 0.1;
        // first step each vehicle is below 15 m/s (the lane starts at x = -50 m)
        let slowed: Vec<usize> = (0..5)
            .map(|a| (11..=90).find(|&t| v(a, t) < 15.0).unwrap_or(usize::MAX))
            .collect();
        assert!(
            slowed[4] <= 90,
            "the last follower slows within 8 s: {slowed:?}"
        );
        assert!(
            slowed.windows(2).all(|w| w[0] < w[1]),
            "each follower slows after the one ahead: {slowed:?}"
        );
        for a in 1..5 {
            let gap = trace[a - 1][90].position.x - trace[a][90].position.x;
            assert!(gap > 4.5, "follower {a} collided: gap {gap}");
        }
    }

    /// SUMO's action step: with 0.5 s the follower decides at steps 10, 15, 20, … (the current
    /// step is 10) and holds each decision's acceleration for five steps, so it answers the
    /// leader's brake (from step 20) at a decision, up to 0.5 s after deciding every step.
    #[test]
    fn an_action_step_holds_each_decisions_acceleration() {
        let sc = leader_50_m_ahead();
        let every = run_with_leader_braking(&sc);
        let half = run_with_leader_braking_as(
            &sc,
            IdmParams {
                action_step: 0.5,
                ..IdmParams::default()
            },
        );
        let v = |tr: &[Vec<Pose>], t: usize| (tr[1][t].position.x - tr[1][t - 1].position.x) / 0.1;
        // step t's speed is decided at step t − 1; within a block the speed changes by a constant
        for block in (10..85).step_by(5) {
            let dv: Vec<f64> = (block + 1..block + 5)
                .map(|t| v(&half, t + 1) - v(&half, t))
                .collect();
            assert!(
                dv.iter()
                    .all(|d| (d - dv[0]).abs() < 1e-9 || v(&half, block + 5) == 0.0),
                "block from step {block}: speed changes {dv:?}"
            );
        }
        let first_brake = |tr: &[Vec<Pose>]| {
            (21..=90)
                .find(|&t| v(tr, t + 1) - v(tr, t) < -0.05)
                .unwrap()
        };
        let (at_every, at_half) = (first_brake(&every), first_brake(&half));
        // the held follower first brakes at a decision (speeds 11–15 are one block), and
        // not sooner than the one deciding every step
        assert_eq!(
            (at_half + 1 - 11) % 5,
            0,
            "0.5 s: first brake into step {}",
            at_half + 1
        );
        assert!(
            at_half >= at_every && at_half < at_every + 5,
            "first brakes at steps {at_every} (every step) and {at_half} (0.5 s)"
        );
        // both stop behind the leader
        for tr in [&every, &half] {
            assert!(tr[0][90].position.x - tr[1][90].position.x > 4.5);
        }
        let bad = IdmParams {
            action_step: 0.25,
            ..IdmParams::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("action_step") && e.contains("multiple"), "{e}");
        assert!(
            IdmParams {
                action_step: f64::NAN,
                ..IdmParams::default()
            }
            .validate()
            .is_err()
        );
        // the default is not written, so saved parameter files stay as they were
        assert_eq!(IdmPolicy::new(IdmParams::default()).unwrap().name(), "idm");
        let held = IdmParams {
            action_step: 0.5,
            ..IdmParams::default()
        };
        assert_eq!(IdmPolicy::new(held).unwrap().name(), "idm@action_step=0.5");
        let json = serde_json::to_string(&IdmParams::default()).unwrap();
        assert!(!json.contains("action_step"), "{json}");
        let back: IdmParams =
            serde_json::from_str(&json.replace('}', ",\"action_step\":0.5}")).unwrap();
        assert_eq!(back.steps_per_action(), 5);
    }

    #[test]
    fn off_lane_agents_keep_constant_velocity() {
        let mut sc = with_lanes(straight_scenario(&[(3.0, true)]));
        for s in &mut sc.tracks[0].states {
            s.center.y = -10.0;
        }
        let trace = run(&sc, &IdmPolicy::new(IdmParams::default()).unwrap());
        let p = trace[0][90].position;
        assert!((p.x - 27.0).abs() < 1e-9 && p.y == -10.0);
    }
}
