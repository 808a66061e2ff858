//! The microscopic simulation in road coordinates (s along the road, d across, left positive).
//! Lanes are kept sorted by position, so leaders are neighbours in a lane list and adjacent-lane
//! gaps are binary searches: a step costs O(n) plus O(n log n) for the lane-change checks.

use super::demand::Demand;
use super::driver::{Driver, DriverMix, MAX_BRAKE};
use super::{Incidents, SynthConfig};
use crate::rng::{normal, stream};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Simulation step, seconds (the output grid).
pub const DT: f64 = 0.1;
/// Longest perception delay the history ring holds, steps.
const HISTORY: usize = 16;
/// Lane-change decisions happen once per this many steps per driver (staggered).
const DECISION_EVERY: u64 = 10;
/// Deceleration a lane change may impose on the new follower, m/s².
const SAFE_DECEL: f64 = 4.0;

/// Road layout in road coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub lanes: usize,
    pub lane_width: f64,
    pub length: f64,
    pub ramp: Option<Ramp>,
}

/// The on-ramp: its road joins at the gore, and the auxiliary lane (index `lanes`) ends at `end`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    /// Where ramp vehicles appear (start of the ramp road), metres.
    pub entry: f64,
    /// Gore nose: merging is allowed after it.
    pub gore: f64,
    /// Where the auxiliary lane ends for drivers (a standing obstacle), metres.
    pub end: f64,
    /// Length of the ramp road before the gore, metres.
    pub approach: f64,
}

impl Layout {
    /// Lateral position of a lane centre (lane 0 leftmost, d decreasing to the right).
    pub fn lane_d(&self, lane: usize) -> f64 {
        -(lane as f64 + 0.5) * self.lane_width
    }

    /// Lateral position of a vehicle driving in `lane` at `s` (ramp vehicles curve in).
    pub fn lane_d_at(&self, lane: usize, s: f64) -> f64 {
        let base = self.lane_d(lane);
        match self.ramp {
            Some(r) if lane == self.lanes && s < r.gore => {
                let t = ((s - r.entry) / r.approach).clamp(0.0, 1.0);
                base - 2.5 * self.lane_width * (1.0 - t * t * (3.0 - 2.0 * t))
            }
            _ => base,
        }
    }

    fn is_aux(&self, lane: usize) -> bool {
        lane == self.lanes
    }

    fn lane_count(&self) -> usize {
        self.lanes + usize::from(self.ramp.is_some())
    }
}

/// One recorded step of a vehicle: front-bumper position, lateral position and speeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub s: f64,
    pub d: f64,
    /// Speed along the road, m/s.
    pub v: f32,
    /// Lateral speed (left positive), m/s.
    pub vd: f32,
    pub lane: u8,
}

/// A vehicle's samples over consecutive steps.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackRecord {
    pub id: i32,
    pub driver: Driver,
    /// Global step of `samples[0]`.
    pub first_step: u64,
    pub samples: Vec<Sample>,
}

struct Vehicle {
    id: i32,
    drv: Driver,
    s: f64,
    v: f64,
    lane: usize,
    d: f64,
    lc_from: f64,
    lc_to: f64,
    lc_elapsed: f64,
    noise: f64,
    /// Action point: the acceleration held, when it was planned and what was perceived then.
    held_acc: f64,
    planned_step: u64,
    planned_dv: f64,
    born: u64,
    hist_s: [f64; HISTORY],
    hist_v: [f64; HISTORY],
    phase: u64,
    rng: ChaCha8Rng,
    rec_first: u64,
    rec: Vec<Sample>,
    counted: bool,
    /// A hard brake to a stop in progress (see [`Incidents`]).
    incident: Option<Incident>,
}

/// A vehicle's unprovoked hard brake: decelerate at `decel` to a stop, stand `hold_steps`,
/// then drive on.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Incident {
    decel: f64,
    hold_steps: u64,
    stopped_at: Option<u64>,
}

impl Vehicle {
    fn back(&self) -> f64 {
        self.s - self.drv.length
    }

    fn changing(&self) -> bool {
        self.lc_elapsed < self.drv.change_duration_s
    }

    /// Speed after one step of an incident, and whether the incident is over (the vehicle
    /// stood its hold time and drives on from the next step).
    fn incident_speed(&mut self, step: u64) -> Option<f64> {
        let inc = self.incident.as_mut()?;
        match inc.stopped_at {
            Some(at) if step >= at + inc.hold_steps => {
                self.incident = None;
                self.held_acc = f64::NAN;
                None
            }
            Some(_) => Some(0.0),
            None => {
                let v = (self.v - inc.decel * DT).max(0.0);
                if v == 0.0 {
                    inc.stopped_at = Some(step);
                }
                Some(v)
            }
        }
    }

    /// Position and speed `k` steps ago (clamped to the vehicle's life).
    fn past(&self, step: u64, k: usize) -> (f64, f64) {
        let k = (k as u64).min(step - self.born) as usize;
        let i = ((step as usize) + HISTORY - k) % HISTORY;
        (self.hist_s[i], self.hist_v[i])
    }
}

/// The running simulation.
pub struct TrafficSimulation {
    pub layout: Layout,
    mix: DriverMix,
    demand: Demand,
    seed: u64,
    step: u64,
    next_id: i32,
    slots: Vec<Option<Vehicle>>,
    free: Vec<usize>,
    /// Per lane: slot indices sorted by ascending s.
    lanes: Vec<Vec<usize>>,
    /// Per entry point (main lanes, then the ramp): vehicles waiting to enter.
    pending: Vec<f64>,
    arrivals: ChaCha8Rng,
    finished: Vec<TrackRecord>,
    recording: bool,
    /// Vehicles that left the road so far.
    pub exited: u64,
    recorded: usize,
    incidents: Incidents,
    incident_rng: ChaCha8Rng,
    /// Hard brakes started so far.
    pub incidents_started: u64,
}

/// (gap, leader speed) ahead of position `s` in a lane, from slot `ahead` if any.
type Ahead = Option<(f64, f64)>;

impl TrafficSimulation {
    pub fn new(cfg: &SynthConfig) -> Self {
        let layout = cfg.layout();
        TrafficSimulation {
            layout,
            mix: cfg.drivers,
            demand: cfg.demand.clone(),
            seed: cfg.seed,
            step: 0,
            next_id: 1,
            slots: Vec::new(),
            free: Vec::new(),
            lanes: vec![Vec::new(); layout.lane_count()],
            pending: vec![0.0; layout.lanes + 1],
            arrivals: stream(cfg.seed, 0xa11, 0),
            finished: Vec::new(),
            recording: false,
            exited: 0,
            recorded: 0,
            incidents: cfg.incidents,
            incident_rng: stream(cfg.seed, 0x1c1d, 0),
            incidents_started: 0,
        }
    }

    /// Current global step.
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.step as f64 * DT
    }

    /// Vehicles on the road.
    pub fn vehicle_count(&self) -> usize {
        self.lanes.iter().map(Vec::len).sum()
    }

    /// Vehicles per lane (the auxiliary lane last) and vehicles waiting at each entry.
    pub fn occupancy(&self) -> (Vec<usize>, Vec<f64>) {
        (
            self.lanes.iter().map(Vec::len).collect(),
            self.pending.clone(),
        )
    }

    /// Distinct vehicles recorded so far.
    pub fn recorded_vehicles(&self) -> usize {
        self.recorded
    }

    /// Starts (or stops) recording samples.
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
    }

    fn veh(&self, slot: usize) -> &Vehicle {
        self.slots[slot]
            .as_ref()
            .expect("lane lists hold live slots")
    }

    /// Calls `f(front s, length, lane, v)` for every vehicle.
    pub fn for_each_vehicle(&self, mut f: impl FnMut(f64, f64, usize, f64)) {
        for (lane, list) in self.lanes.iter().enumerate() {
            for &i in list {
                let v = self.veh(i);
                f(v.s, v.drv.length, lane, v.v);
            }
        }
    }

    /// Gap and leader speed for a vehicle at `s` whose leader is `leader` in `lane`
    /// (the aux lane's end counts as a standing obstacle).
    fn ahead_of(&self, s: f64, lane: usize, leader: Option<usize>) -> Ahead {
        let real = leader.map(|j| {
            let l = self.veh(j);
            (l.back() - s, l.v)
        });
        let end = match (self.layout.is_aux(lane), self.layout.ramp) {
            (true, Some(r)) => Some((r.end - s, 0.0)),
            _ => None,
        };
        match (real, end) {
            (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
            (a, b) => a.or(b),
        }
    }

    fn accel_with(drv: &Driver, v: f64, ahead: Ahead) -> f64 {
        match ahead {
            Some((gap, vl)) => drv.accel(v, gap, Some(vl)),
            None => drv.accel(v, f64::INFINITY, None),
        }
    }

    /// Advances one step: car following, lane changes, exits, entries.
    pub fn advance(&mut self) {
        let step = self.step;
        self.start_incident();
        // 1. Accelerations from delayed perception, all computed before anyone moves.
        let mut new_v: Vec<(usize, f64)> = Vec::with_capacity(self.vehicle_count());
        let mut plans: Vec<(usize, bool, f64, f64)> = Vec::with_capacity(self.vehicle_count());
        for lane in 0..self.lanes.len() {
            let list = &self.lanes[lane];
            for (k, &i) in list.iter().enumerate() {
                let me = self.veh(i);
                let leader = list.get(k + 1).copied();
                let now = self.ahead_of(me.s, lane, leader);
                let k_delay = me.drv.delay_steps;
                let perceived = leader.map(|j| {
                    let l = self.veh(j);
                    let (ls, lv) = l.past(step, k_delay);
                    let (ms, _) = me.past(step, k_delay);
                    ((ls - l.drv.length) - ms, lv)
                });
                let perceived = match (perceived, now) {
                    // The aux-lane end does not move: perceive it without delay.
                    (Some(p), Some(n)) if n.1 == 0.0 && n.0 < p.0 && self.layout.is_aux(lane) => {
                        Some(n)
                    }
                    (p, n) => p.or(n),
                };
                if me.incident.is_some() {
                    plans.push((i, false, 0.0, 0.0));
                    new_v.push((i, f64::NAN));
                    continue;
                }
                let wanted = Self::accel_with(&me.drv, me.v, perceived);
                let dv = perceived.map_or(0.0, |(_, vl)| vl - me.v);
                // Action points: re-plan when the relative speed changed past the driver's
                // threshold, after its longest interval, or when it must brake harder.
                let replan = me.held_acc.is_nan()
                    || (dv - me.planned_dv).abs() > me.drv.ap_dv
                    || step - me.planned_step >= u64::from(me.drv.ap_max_steps)
                    || wanted < me.held_acc - 0.5
                    || (me.held_acc > 0.0 && wanted < 0.0);
                let base = if replan { wanted } else { me.held_acc };
                plans.push((i, replan, base, dv));
                let acc = base + me.noise;
                let mut v = me.v + acc * DT;
                if let Some((gap, vl)) = now {
                    v = v.min(me.drv.safe_speed(gap, vl, me.v, 0.5));
                    v = v.min(vl + (gap - 0.2) / DT);
                }
                v = v.max(me.v - 1.5 * MAX_BRAKE * DT).max(0.0);
                new_v.push((i, v));
            }
        }
        for (i, replan, acc, dv) in plans {
            let veh = self.slots[i].as_mut().expect("live slot");
            if replan {
                veh.held_acc = acc;
                veh.planned_step = step;
                veh.planned_dv = dv;
            }
        }
        // 2. Integrate (ballistic), update noise, lateral motion and history.
        let corr = (-DT / self.mix.accel_noise_correlation_s).exp();
        let kick = (1.0 - corr * corr).sqrt();
        for (i, v_new) in new_v {
            let veh = self.slots[i].as_mut().expect("live slot");
            let v_new = if v_new.is_nan() {
                // an incident: its own speed, or the driver's law again once it is over
                veh.incident_speed(step).unwrap_or(veh.v)
            } else {
                v_new
            };
            veh.s += 0.5 * (veh.v + v_new) * DT;
            veh.v = v_new;
            let sd = veh.drv.noise_sd;
            veh.noise = corr * veh.noise + kick * sd * normal(&mut veh.rng);
            let d_old = veh.d;
            if veh.changing() {
                veh.lc_elapsed += DT;
                let x = (veh.lc_elapsed / veh.drv.change_duration_s).min(1.0);
                let w = 0.5 - 0.5 * (std::f64::consts::PI * x).cos();
                veh.d = veh.lc_from + (veh.lc_to - veh.lc_from) * w;
            } else if veh.lane == self.layout.lanes {
                veh.d = self.layout.lane_d_at(veh.lane, veh.s);
            }
            let h = ((step + 1) as usize) % HISTORY;
            veh.hist_s[h] = veh.s;
            veh.hist_v[h] = veh.v;
            if self.recording {
                if veh.rec.is_empty() {
                    veh.rec_first = step + 1;
                    if !veh.counted {
                        veh.counted = true;
                        self.recorded += 1;
                    }
                }
                veh.rec.push(Sample {
                    s: veh.s,
                    d: veh.d,
                    v: veh.v as f32,
                    vd: ((veh.d - d_old) / DT) as f32,
                    lane: veh.lane as u8,
                });
            }
        }
        self.step += 1;
        for list in &mut self.lanes {
            let slots = &self.slots;
            sort_lane(list, |i| slots[i].as_ref().map_or(0.0, |v| v.s));
        }
        self.lane_changes();
        self.exits();
        self.entries();
    }

    /// Starts a hard brake on a random main-lane vehicle at speed, at the configured rate
    /// (no random draw at all when the rate is zero, so such runs are unchanged).
    fn start_incident(&mut self) {
        let inc = self.incidents;
        if inc.per_km_hour <= 0.0 {
            return;
        }
        let p = inc.per_km_hour * self.layout.length / 1000.0 * DT / 3600.0;
        if !self.incident_rng.random_bool(p.min(1.0)) {
            return;
        }
        let lanes = self.layout.lanes;
        let candidates: Vec<usize> = self.lanes[..lanes]
            .iter()
            .flatten()
            .copied()
            .filter(|&i| {
                let v = self.veh(i);
                v.v >= inc.min_speed && !v.changing() && v.incident.is_none()
            })
            .collect();
        if candidates.is_empty() {
            return;
        }
        let pick = candidates[self.incident_rng.random_range(0..candidates.len())];
        let decel = self
            .incident_rng
            .random_range(inc.decel.0..=inc.decel.1.max(inc.decel.0));
        let hold_s = self
            .incident_rng
            .random_range(inc.hold_s.0..=inc.hold_s.1.max(inc.hold_s.0));
        let veh = self.slots[pick].as_mut().expect("live slot");
        veh.incident = Some(Incident {
            decel,
            hold_steps: (hold_s / DT).round() as u64,
            stopped_at: None,
        });
        self.incidents_started += 1;
    }

    /// Finds where `s` would sit in `lane`: (follower, leader).
    fn neighbours(&self, lane: usize, s: f64) -> (Option<usize>, Option<usize>) {
        let list = &self.lanes[lane];
        let idx = list.partition_point(|&j| self.veh(j).s < s);
        (idx.checked_sub(1).map(|k| list[k]), list.get(idx).copied())
    }

    fn lane_open(&self, lane: usize, s: f64) -> bool {
        if lane < self.layout.lanes {
            return true;
        }
        matches!(self.layout.ramp, Some(r) if lane == self.layout.lanes && s > r.gore && s < r.end)
    }

    /// MOBIL incentive and safety for moving slot `i` from its lane to `target`.
    fn mobil(&self, i: usize, target: usize, r: f64) -> Option<f64> {
        let me = self.veh(i);
        let lane = me.lane;
        if !self.lane_open(target, me.s) || (me.drv.truck && target == 0) {
            return None;
        }
        let (nf, nl) = self.neighbours(target, me.s);
        let front = self.ahead_of(me.s, target, nl);
        if front.is_some_and(|(g, _)| g < 1.0 + 0.3 * me.v) {
            return None;
        }
        let mandatory = self.layout.is_aux(lane);
        if mandatory
            && self
                .layout
                .ramp
                .is_some_and(|r| me.s - me.drv.length < r.gore)
        {
            return None;
        }
        let a_new = Self::accel_with(&me.drv, me.v, front);
        // New follower: safety first.
        let dn = match nf {
            Some(f) => {
                let fv = self.veh(f);
                let gap_back = me.back() - fv.s;
                if gap_back < 1.0 + 0.3 * fv.v {
                    return None;
                }
                let after = Self::accel_with(&fv.drv, fv.v, Some((gap_back, me.v)));
                let limit = if mandatory {
                    SAFE_DECEL + 1.0
                } else {
                    SAFE_DECEL
                };
                if after < -limit {
                    return None;
                }
                let before = Self::accel_with(&fv.drv, fv.v, self.ahead_of(fv.s, target, nl));
                after - before
            }
            None => 0.0,
        };
        // Current lane: own acceleration now, and the old follower's gain when we leave.
        let list = &self.lanes[lane];
        let from = list.partition_point(|&j| self.veh(j).s < me.s);
        let k = (from.saturating_sub(2)..list.len()).find(|&m| list[m] == i)?;
        let cur_leader = list.get(k + 1).copied();
        let a_old = Self::accel_with(&me.drv, me.v, self.ahead_of(me.s, lane, cur_leader));
        let d_o = match k.checked_sub(1).map(|m| list[m]) {
            Some(o) => {
                let ov = self.veh(o);
                let before = Self::accel_with(&ov.drv, ov.v, Some((me.back() - ov.s, me.v)));
                let after = Self::accel_with(&ov.drv, ov.v, self.ahead_of(ov.s, lane, cur_leader));
                after - before
            }
            None => 0.0,
        };
        let mut incentive = a_new - a_old + me.drv.politeness * (dn + d_o);
        // Mild keep-right habit; the merge lane must be left before it ends.
        incentive += if target > lane { 0.1 } else { -0.1 };
        if mandatory {
            let to_end = self.layout.ramp.map_or(0.0, |r| r.end - me.s);
            incentive = incentive.max(0.0) + 1.0 + 200.0 / to_end.max(10.0);
        }
        let need = me.drv.threshold + self.mix.change_randomness * r;
        (incentive > need).then_some(incentive - need)
    }

    fn lane_changes(&mut self) {
        let step = self.step;
        let mut candidates: Vec<usize> = Vec::new();
        for list in &self.lanes {
            for &i in list {
                let v = self.veh(i);
                let moving = v.v > 1.0 || v.lane == self.layout.lanes;
                if (step + v.phase).is_multiple_of(DECISION_EVERY)
                    && !v.changing()
                    && moving
                    && v.incident.is_none()
                {
                    candidates.push(i);
                }
            }
        }
        for i in candidates {
            let (lane, draw) = {
                let v = self.slots[i].as_mut().expect("live slot");
                (v.lane, normal(&mut v.rng))
            };
            let mut best: Option<(f64, usize)> = None;
            let mut consider = |t: usize, sim: &Self| {
                if let Some(g) = sim.mobil(i, t, draw)
                    && best.is_none_or(|(b, _)| g > b)
                {
                    best = Some((g, t));
                }
            };
            if lane > 0 {
                consider(lane - 1, self);
            }
            if lane + 1 < self.layout.lanes {
                consider(lane + 1, self);
            }
            if let Some((_, target)) = best {
                self.move_to_lane(i, target);
            }
        }
    }

    fn move_to_lane(&mut self, i: usize, target: usize) {
        let (lane, s) = {
            let v = self.veh(i);
            (v.lane, v.s)
        };
        self.lanes[lane].retain(|&j| j != i);
        let idx = self.lanes[target].partition_point(|&j| self.veh(j).s < s);
        self.lanes[target].insert(idx, i);
        let to = self.layout.lane_d(target);
        let v = self.slots[i].as_mut().expect("live slot");
        v.lane = target;
        v.lc_from = v.d;
        v.lc_to = to;
        v.lc_elapsed = 0.0;
    }

    fn exits(&mut self) {
        let len = self.layout.length;
        for lane in 0..self.lanes.len() {
            while let Some(&i) = self.lanes[lane].last() {
                if self.veh(i).back() <= len {
                    break;
                }
                self.lanes[lane].pop();
                self.retire(i);
                self.exited += 1;
            }
        }
    }

    fn retire(&mut self, i: usize) {
        if let Some(v) = self.slots[i].take() {
            if !v.rec.is_empty() {
                self.finished.push(TrackRecord {
                    id: v.id,
                    driver: v.drv,
                    first_step: v.rec_first,
                    samples: v.rec,
                });
            }
            self.free.push(i);
        }
    }

    fn entries(&mut self) {
        let t = self.time();
        let main = self.demand.main_per_lane_vph(t);
        let ramp = self.demand.ramp_vph(t);
        let n_entry = self.layout.lanes + usize::from(self.layout.ramp.is_some());
        for e in 0..n_entry {
            let rate = if e < self.layout.lanes { main } else { ramp } / 3600.0;
            // Poisson arrivals into a waiting queue per entry.
            if self.arrivals.random::<f64>() < rate * DT {
                self.pending[e] += 1.0;
            }
            if self.pending[e] >= 1.0 && self.try_insert(e) {
                self.pending[e] -= 1.0;
            }
        }
    }

    /// Inserts a new vehicle at entry `e` if there is room; returns whether it did.
    fn try_insert(&mut self, e: usize) -> bool {
        let (lane, s_entry) = if e < self.layout.lanes {
            (e, 0.0)
        } else {
            match self.layout.ramp {
                Some(r) => (self.layout.lanes, r.entry),
                None => return false,
            }
        };
        let id = self.next_id;
        let mut rng = stream(self.seed, 0xd21, id as u64);
        // Trucks may not use the leftmost lane (as on I-24).
        let truck = lane != 0 && rng.random::<f64>() < self.mix.truck_share;
        let drv = self.mix.sample_class(&mut rng, truck, DT, HISTORY - 1);
        let s = s_entry + drv.length;
        let (follower, leader) = self.neighbours(lane, s);
        if follower.is_some_and(|f| self.veh(f).s > s_entry - 2.0) {
            return false;
        }
        let base = drv.v0
            * if lane == self.layout.lanes {
                0.75
            } else {
                0.95
            };
        let mut v = base;
        if let Some((gap, vl)) = self.ahead_of(s, lane, leader) {
            // Enter about as fast as the traffic ahead, with at least 70 % of the desired gap.
            let v_gap = ((gap - drv.s0) / (0.7 * drv.t)).max(0.0);
            if gap < drv.s0 + 1.0 || v_gap < vl.min(base) - 1.0 {
                return false;
            }
            v = base.min(vl + 1.0).min(v_gap);
        }
        let idx = self.lanes[lane].partition_point(|&j| self.veh(j).s < s);
        let veh = Vehicle {
            id,
            drv,
            s,
            v,
            lane,
            d: self.layout.lane_d_at(lane, s),
            lc_from: 0.0,
            lc_to: 0.0,
            lc_elapsed: f64::INFINITY,
            noise: 0.0,
            held_acc: f64::NAN,
            planned_step: self.step,
            planned_dv: 0.0,
            born: self.step,
            hist_s: [s; HISTORY],
            hist_v: [v; HISTORY],
            phase: rng.random_range(0..DECISION_EVERY),
            rng,
            rec_first: 0,
            rec: Vec::new(),
            counted: false,
            incident: None,
        };
        let slot = match self.free.pop() {
            Some(f) => {
                self.slots[f] = Some(veh);
                f
            }
            None => {
                self.slots.push(Some(veh));
                self.slots.len() - 1
            }
        };
        self.lanes[lane].insert(idx, slot);
        self.next_id += 1;
        true
    }

    /// Hands over everything recorded so far (finished vehicles, and the recorded part of
    /// vehicles still on the road, which continue recording from the next step).
    pub fn take_records(&mut self) -> Vec<TrackRecord> {
        let mut out = std::mem::take(&mut self.finished);
        for v in self.slots.iter_mut().flatten() {
            if !v.rec.is_empty() {
                out.push(TrackRecord {
                    id: v.id,
                    driver: v.drv,
                    first_step: v.rec_first,
                    samples: std::mem::take(&mut v.rec),
                });
            }
        }
        out.sort_by_key(|r| r.id);
        out
    }
}

/// Insertion sort: lanes are nearly sorted after one step, so this is O(n).
fn sort_lane(list: &mut [usize], key: impl Fn(usize) -> f64) {
    for k in 1..list.len() {
        let mut j = k;
        while j > 0 && key(list[j - 1]) > key(list[j]) {
            list.swap(j - 1, j);
            j -= 1;
        }
    }
}
