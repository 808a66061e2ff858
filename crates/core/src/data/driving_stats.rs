//! Driving-behaviour and track-noise statistics of a set of scenarios, for comparing the
//! built-in traffic (truth and its ψ observation) with real I-24 trajectories.
//!
//! Kinematics come from finite differences of positions at 10 Hz over consecutive valid states
//! (what the metrics and the models see), not from the stored velocities. Lanes and leaders are
//! found in road coordinates: arc length `s` and offset `d` along the scenario's longest lane
//! centre (the mean direction of travel when the map has none).

use crate::geometry::wrap_angle_f64;
use crate::map::RoadAxis;
use crate::scenario::{STEP_SECONDS, Scenario};
use glam::DVec2;
use serde::{Deserialize, Serialize};

/// Settings of [`DrivingStats::add`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrivingStatsConfig {
    /// Lane width for lane membership and lane changes, metres.
    pub lane_width_m: f64,
    /// Time headways are taken for followers at least this fast, m/s.
    pub headway_min_speed_mps: f64,
    /// Below this speed a vehicle counts as standing, m/s.
    pub standstill_mps: f64,
    /// Consecutive vehicles of a lane further apart than this start a new platoon, metres.
    pub platoon_gap_m: f64,
}

impl Default for DrivingStatsConfig {
    fn default() -> Self {
        DrivingStatsConfig {
            lane_width_m: 3.66,
            headway_min_speed_mps: 5.0,
            standstill_mps: 0.5,
            platoon_gap_m: 60.0,
        }
    }
}

/// One quantity's samples (absolute values where the quantity is signed).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Samples(pub Vec<f32>);

impl Samples {
    fn push(&mut self, v: f64) {
        if v.is_finite() {
            self.0.push(v as f32);
        }
    }

    /// Quantile `q` in 0..=1 (nearest rank); NaN without samples.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.0.is_empty() {
            return f64::NAN;
        }
        let mut v = self.0.clone();
        v.sort_by(f32::total_cmp);
        let k = ((q.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize).clamp(1, v.len());
        f64::from(v[k - 1])
    }

    pub fn mean(&self) -> f64 {
        if self.0.is_empty() {
            return f64::NAN;
        }
        self.0.iter().map(|&x| f64::from(x)).sum::<f64>() / self.0.len() as f64
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The quantities, in table order: (key, description, unit).
pub const QUANTITIES: [(&str, &str, &str); 12] = [
    ("speed", "speed", "m/s"),
    ("lon_acc", "|longitudinal acceleration|", "m/s²"),
    ("lat_acc", "|lateral acceleration|", "m/s²"),
    ("jerk", "|longitudinal jerk|", "m/s³"),
    ("yaw_rate", "|yaw rate|", "rad/s"),
    ("time_headway", "time headway (net gap / speed)", "s"),
    (
        "standstill_gap",
        "space headway at standstill (net gap)",
        "m",
    ),
    ("platoon_speed_sd", "speed s.d. within a platoon", "m/s"),
    (
        "pos_noise_lon",
        "|position residual from a smooth fit|, along",
        "m",
    ),
    (
        "pos_noise_lat",
        "|position residual from a smooth fit|, across",
        "m",
    ),
    (
        "heading_noise",
        "|heading residual from a smooth fit|",
        "rad",
    ),
    (
        "heading_vs_motion",
        "|heading − direction of motion| (v > 5 m/s)",
        "rad",
    ),
];

/// Accumulated statistics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DrivingStats {
    pub scenarios: usize,
    pub vehicles: usize,
    /// One entry per [`QUANTITIES`] key, same order.
    pub samples: Vec<Samples>,
    /// Lane changes counted (offset moved by more than 0.7 lane widths from the lane held).
    pub lane_changes: usize,
    /// Distance driven over consecutive valid states, km.
    pub vehicle_km: f64,
    /// States below 3 m/s and all valid states with a speed.
    pub slow_states: usize,
    pub speed_states: usize,
}

/// Savitzky–Golay quadratic smoothing weights over 11 points (centre value).
const SG11: [f64; 11] = [
    -36.0, 9.0, 44.0, 69.0, 84.0, 89.0, 84.0, 69.0, 44.0, 9.0, -36.0,
];
const SG11_NORM: f64 = 429.0;

/// A vehicle at one step in its own direction's road coordinates: forward position, lateral
/// offset, speed, length, direction sign.
type Road = (f64, f64, f64, f64, f64);

impl DrivingStats {
    pub fn new() -> Self {
        DrivingStats {
            samples: vec![Samples::default(); QUANTITIES.len()],
            ..Default::default()
        }
    }

    fn q(&mut self, key: &str) -> &mut Samples {
        let i = QUANTITIES
            .iter()
            .position(|(k, _, _)| *k == key)
            .expect("known quantity");
        if self.samples.len() < QUANTITIES.len() {
            self.samples.resize(QUANTITIES.len(), Samples::default());
        }
        &mut self.samples[i]
    }

    /// Samples of the quantity `key` (see [`QUANTITIES`]).
    pub fn get(&self, key: &str) -> Option<&Samples> {
        let i = QUANTITIES.iter().position(|(k, _, _)| *k == key)?;
        self.samples.get(i)
    }

    /// Lane changes per vehicle-km.
    pub fn lane_changes_per_vehicle_km(&self) -> f64 {
        if self.vehicle_km > 0.0 {
            self.lane_changes as f64 / self.vehicle_km
        } else {
            f64::NAN
        }
    }

    /// Mean speed of all samples, m/s.
    pub fn mean_speed(&self) -> f64 {
        self.get("speed").map_or(f64::NAN, Samples::mean)
    }

    /// Share of speed samples below 3 m/s.
    pub fn share_below_3mps(&self) -> f64 {
        if self.speed_states == 0 {
            f64::NAN
        } else {
            self.slow_states as f64 / self.speed_states as f64
        }
    }

    /// Adds one scenario.
    pub fn add(&mut self, sc: &Scenario, cfg: &DrivingStatsConfig) {
        if self.samples.len() < QUANTITIES.len() {
            self.samples.resize(QUANTITIES.len(), Samples::default());
        }
        self.scenarios += 1;
        let dt = STEP_SECONDS;
        let n = sc.num_steps();
        let axis = RoadAxis::new(
            &sc.map_features,
            sc.tracks
                .iter()
                .flat_map(|t| t.states.iter().filter(|x| x.valid))
                .map(|x| x.velocity.as_dvec2()),
        );
        let w = cfg.lane_width_m.max(0.5);
        // Per track and step: (s, d, speed, length) in road coordinates.
        let mut road: Vec<Vec<Option<Road>>> = Vec::with_capacity(sc.tracks.len());
        for t in &sc.tracks {
            let st = &t.states;
            let valid = |i: usize| st.get(i).is_some_and(|x| x.valid);
            let pos = |i: usize| st[i].center.truncate();
            if st.iter().any(|x| x.valid) {
                self.vehicles += 1;
            }
            let mut per_step = vec![None; n];
            for i in 0..st.len().min(n) {
                if !valid(i) {
                    continue;
                }
                // Central speed where possible, else one-sided.
                let speed = match (i > 0 && valid(i - 1), valid(i + 1)) {
                    (true, true) => (pos(i + 1) - pos(i - 1)).length() / (2.0 * dt),
                    (false, true) => (pos(i + 1) - pos(i)).length() / dt,
                    (true, false) => (pos(i) - pos(i - 1)).length() / dt,
                    _ => f64::NAN,
                };
                if let Some(p) = axis.project(pos(i)) {
                    per_step[i] = Some((p.s, p.d, speed, f64::from(st[i].size.x)));
                }
            }
            // Speeds, accelerations, jerk, yaw rate over consecutive valid states.
            for i in 0..st.len() {
                if !(valid(i) && valid(i + 1)) {
                    continue;
                }
                let step = pos(i + 1) - pos(i);
                let v = step.length() / dt;
                self.q("speed").push(v);
                self.speed_states += 1;
                self.slow_states += usize::from(v < 3.0);
                self.vehicle_km += step.length() / 1000.0;
                let yaw =
                    wrap_angle_f64(f64::from(st[i + 1].heading) - f64::from(st[i].heading)) / dt;
                self.q("yaw_rate").push(yaw.abs());
                if i > 0 && valid(i - 1) {
                    let (p0, p1, p2) = (pos(i - 1), pos(i), pos(i + 1));
                    let u = (p2 - p0)
                        .try_normalize()
                        .filter(|_| v > 1.0)
                        .unwrap_or_else(|| DVec2::from_angle(f64::from(st[i].heading)));
                    let a = (p2 - 2.0 * p1 + p0) / (dt * dt);
                    self.q("lon_acc").push(a.dot(u).abs());
                    self.q("lat_acc").push(u.perp_dot(a).abs());
                    if valid(i + 2) {
                        let j = (pos(i + 2) - 3.0 * p2 + 3.0 * p1 - p0) / (dt * dt * dt);
                        self.q("jerk").push(j.dot(u).abs());
                    }
                    if v > 5.0 {
                        let motion = (p2 - p0).to_angle();
                        self.q("heading_vs_motion")
                            .push(wrap_angle_f64(f64::from(st[i].heading) - motion).abs());
                    }
                }
            }
            // Residuals from a smooth (Savitzky–Golay, 1.1 s) fit.
            for i in 5..st.len().saturating_sub(5) {
                if !(i - 5..=i + 5).all(valid) {
                    continue;
                }
                let mut smooth = DVec2::ZERO;
                let h0 = f64::from(st[i].heading);
                let mut dh = 0.0;
                for (k, c) in SG11.iter().enumerate() {
                    let j = i + k - 5;
                    smooth += pos(j) * *c;
                    dh += wrap_angle_f64(f64::from(st[j].heading) - h0) * c;
                }
                let r = pos(i) - smooth / SG11_NORM;
                let u = DVec2::from_angle(h0);
                self.q("pos_noise_lon").push(r.dot(u).abs());
                self.q("pos_noise_lat").push(u.perp_dot(r).abs());
                self.q("heading_noise").push((dh / SG11_NORM).abs());
            }
            // Lane changes: the held lane moves when the offset leaves it by 0.7 widths.
            let mut held: Option<f64> = None;
            for x in per_step.iter().flatten() {
                let d = x.1;
                match held {
                    None => held = Some(d),
                    Some(h) if (d - h).abs() > 0.7 * w => {
                        self.lane_changes += 1;
                        held = Some(h + w * (d - h).signum());
                    }
                    _ => {}
                }
            }
            // Each vehicle's own direction along s (both carriageways may be in one scene).
            let moved: f64 = per_step
                .windows(2)
                .filter_map(|w| Some(w[1]?.0 - w[0]?.0))
                .sum();
            let sign = if moved < 0.0 { -1.0 } else { 1.0 };
            road.push(
                per_step
                    .into_iter()
                    .map(|x| x.map(|(s, d, v, len)| (sign * s, sign * d, v, len, sign)))
                    .collect(),
            );
        }
        self.add_interactions(&road, cfg, n);
    }

    /// Headways and platoon speed spread from road coordinates.
    fn add_interactions(
        &mut self,
        road: &[Vec<Option<Road>>],
        cfg: &DrivingStatsConfig,
        steps: usize,
    ) {
        let w = cfg.lane_width_m.max(0.5);
        for k in 0..steps {
            // (lane of this direction, forward position, speed, length)
            let mut here: Vec<(i64, f64, f64, f64)> = road
                .iter()
                .filter_map(|t| t[k])
                .filter(|x| x.2.is_finite())
                .map(|(s, d, v, len, sign)| {
                    (
                        2 * (d / w).round() as i64 + i64::from(sign < 0.0),
                        s,
                        v,
                        len,
                    )
                })
                .collect();
            here.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
            let mut platoon: Vec<f64> = Vec::new();
            for (idx, f) in here.iter().enumerate() {
                let leader = here.get(idx + 1).filter(|l| l.0 == f.0);
                match leader {
                    Some(l) => {
                        let gap = l.1 - f.1 - 0.5 * (l.3 + f.3);
                        if f.2 >= cfg.headway_min_speed_mps {
                            self.q("time_headway").push(gap / f.2);
                        }
                        if f.2 < cfg.standstill_mps && l.2 < cfg.standstill_mps {
                            self.q("standstill_gap").push(gap);
                        }
                        platoon.push(f.2);
                        if gap > cfg.platoon_gap_m {
                            self.close_platoon(&mut platoon);
                        }
                    }
                    None => {
                        platoon.push(f.2);
                        self.close_platoon(&mut platoon);
                    }
                }
            }
        }
    }

    fn close_platoon(&mut self, speeds: &mut Vec<f64>) {
        if speeds.len() >= 3 {
            let m = speeds.iter().sum::<f64>() / speeds.len() as f64;
            let var = speeds.iter().map(|v| (v - m).powi(2)).sum::<f64>() / speeds.len() as f64;
            self.q("platoon_speed_sd").push(var.sqrt());
        }
        speeds.clear();
    }

    /// One row per quantity: (key, description, unit, p50, p90, p99, mean, samples), plus the
    /// lane-change rate as the last row (its value in the p50 column).
    pub fn table_rows(&self) -> Vec<StatRow> {
        let mut rows: Vec<StatRow> = QUANTITIES
            .iter()
            .map(|(k, d, u)| {
                let s = self.get(k).cloned().unwrap_or_default();
                StatRow {
                    key: (*k).into(),
                    description: (*d).into(),
                    unit: (*u).into(),
                    p50: s.quantile(0.5),
                    p90: s.quantile(0.9),
                    p99: s.quantile(0.99),
                    mean: s.mean(),
                    samples: s.len(),
                }
            })
            .collect();
        rows.push(StatRow {
            key: "lane_change_rate".into(),
            description: "lane changes per vehicle-km".into(),
            unit: "1/km".into(),
            p50: f64::NAN,
            p90: f64::NAN,
            p99: f64::NAN,
            mean: self.lane_changes_per_vehicle_km(),
            samples: self.lane_changes,
        });
        rows
    }
}

/// One row of the statistics table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatRow {
    pub key: String,
    pub description: String,
    pub unit: String,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub mean: f64,
    pub samples: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{ObjectState, ObjectType, Presence, Track};
    use glam::{DVec3, Vec2, Vec3};

    /// A straight two-lane road along +x with vehicles given by `x(t)`, `y(t)`.
    fn scenario(paths: &[&dyn Fn(f64) -> (f64, f64)]) -> Scenario {
        let n = 91;
        let timestamps = (0..n).map(|i| i as f64 * STEP_SECONDS).collect();
        let mut s = Scenario::new("t", timestamps, 10, Vec::new());
        for (id, p) in paths.iter().enumerate() {
            let states = (0..n)
                .map(|i| {
                    let t = i as f64 * STEP_SECONDS;
                    let (x, y) = p(t);
                    let (x2, y2) = p(t + 0.01);
                    let h = (y2 - y).atan2(x2 - x);
                    ObjectState {
                        center: DVec3::new(x, y, 0.8),
                        size: Vec3::new(4.5, 1.8, 1.5),
                        heading: h as f32,
                        velocity: Vec2::new(((x2 - x) / 0.01) as f32, ((y2 - y) / 0.01) as f32),
                        valid: true,
                        present: Presence::ALL,
                    }
                })
                .collect();
            s.tracks
                .push(Track::new(id as i32, ObjectType::Vehicle, states));
        }
        s
    }

    #[test]
    fn kinematics_headway_and_lane_changes_of_known_motion() {
        // Follower at 20 m/s accelerating at 1 m/s², leader 30 m ahead (net gap 25.5 m) at
        // a steady 20 m/s, a third car two lanes to the right changing one lane to the left over 4 s.
        let follower = |t: f64| (20.0 * t + 0.5 * t * t, 0.0);
        let leader = |t: f64| (30.0 + 20.0 * t, 0.0);
        let changer = |t: f64| {
            let f = ((t - 2.0) / 4.0).clamp(0.0, 1.0);
            let smooth = f * f * (3.0 - 2.0 * f);
            (-200.0 + 25.0 * t, -7.32 + 3.66 * smooth)
        };
        let sc = scenario(&[&follower, &leader, &changer]);
        let mut st = DrivingStats::new();
        st.add(&sc, &DrivingStatsConfig::default());
        assert_eq!(st.vehicles, 3);
        assert_eq!(st.lane_changes, 1);
        // 9 s of driving: 180 + 40.5 m (follower), 180 m (leader), 225 m + 3.66 m sideways.
        assert!((st.vehicle_km - 0.6256).abs() < 0.002, "{}", st.vehicle_km);
        // The follower's acceleration is exactly 1 m/s²; the others' at most ~0.9 (lane change).
        let lon = st.get("lon_acc").unwrap();
        assert!(
            (lon.quantile(0.99) - 1.0).abs() < 0.05,
            "{}",
            lon.quantile(0.99)
        );
        // Quadratic motion has no jerk; the lane change's lateral jerk (0.69 m/s³) shows only
        // through its small heading (≤ 0.06 rad).
        let jerk = st.get("jerk").unwrap();
        assert!(
            jerk.quantile(0.5) < 1e-3 && jerk.quantile(1.0) < 0.1,
            "{}",
            jerk.quantile(1.0)
        );
        // Time headway at t = 0: 25.5 m / 20 m/s = 1.275 s, shrinking as the follower speeds up.
        let th = st.get("time_headway").unwrap();
        assert!(
            th.quantile(1.0) < 1.3 && th.quantile(1.0) > 1.25,
            "{}",
            th.quantile(1.0)
        );
        assert!(th.quantile(0.0) < 0.8);
        // Smooth motion leaves (almost) no residual.
        assert!(st.get("pos_noise_lon").unwrap().quantile(0.99) < 1e-3);
    }

    #[test]
    fn white_position_noise_shows_as_residual_and_acceleration() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise: Vec<(f64, f64)> = (0..100)
            .map(|_| (rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)))
            .collect();
        let noisy = move |t: f64| {
            let k = ((t / STEP_SECONDS).round() as usize).min(99);
            (20.0 * t + noise[k].0, noise[k].1)
        };
        let mut st = DrivingStats::new();
        st.add(&scenario(&[&noisy]), &DrivingStatsConfig::default());
        // Uniform ±0.1 m: |residual| median about 0.05 m (the fit keeps a little of it).
        let r = st.get("pos_noise_lat").unwrap().quantile(0.5);
        assert!(r > 0.03 && r < 0.06, "{r}");
        // Second differences amplify it ×100 / dt²: metres per second squared.
        assert!(st.get("lat_acc").unwrap().quantile(0.5) > 5.0);
    }

    // The noise model measured with these statistics (here, above the noise module's floor).
    mod noise_smoothness {
        use super::*;
        use crate::noise::tests::{clean_set, scenario_of, state_pairs};
        use crate::noise::{Component, NoiseConfig, apply_to_set};

        /// Noise-only kinematics of constant-speed tracks (the truth has zero acceleration).
        fn noise_kinematics(cfg: &NoiseConfig) -> DrivingStats {
            let mut only_jitter = *cfg;
            for c in [
                Component::DroppedFrames,
                Component::Occlusion,
                Component::Fragmentation,
                Component::Ghosts,
            ] {
                only_jitter.set_intensity(c, 0.0);
            }
            let set = clean_set();
            let out = apply_to_set(&set, &only_jitter, 21).unwrap();
            let mut st = DrivingStats::new();
            st.add(&scenario_of(&out), &Default::default());
            st
        }

        #[test]
        fn i24_like_is_as_smooth_as_real_i24_reconstructions() {
            // Real I-24 fixtures (REC_ii_Bhat + REC_i_RT_LINEAR_ST30, imported), p50 / p99 of the
            // whole signal (truth + error): longitudinal acceleration 0.21 / 2.1 m/s², lateral
            // 0.04 / 0.38 m/s², jerk 0.2 / 1.6 m/s³, yaw rate 0.003 / 0.14 rad/s. The error alone
            // must stay well inside those.
            let st = noise_kinematics(&NoiseConfig::i24_like());
            let q = |k: &str, p: f64| st.get(k).unwrap().quantile(p);
            assert!(
                q("lon_acc", 0.5) < 0.15,
                "lon acc p50 {}",
                q("lon_acc", 0.5)
            );
            assert!(
                q("lon_acc", 0.99) < 1.0,
                "lon acc p99 {}",
                q("lon_acc", 0.99)
            );
            assert!(q("lat_acc", 0.5) < 0.1, "lat acc p50 {}", q("lat_acc", 0.5));
            assert!(q("jerk", 0.5) < 2.0, "jerk p50 {}", q("jerk", 0.5));
            assert!(q("yaw_rate", 0.5) < 0.02, "yaw p50 {}", q("yaw_rate", 0.5));
            // Yet the position is off by decimetres (a reconstruction's error, not a perfect track).
            let set = clean_set();
            let noisy =
                apply_to_set(&set, &NoiseConfig::only(Component::PositionJitter, 0.3), 21).unwrap();
            let (mut sq, mut n) = (0.0, 0);
            for (a, b) in state_pairs(&set, &noisy) {
                if a.valid {
                    sq += (a.center - b.center).length_squared();
                    n += 1;
                }
            }
            let rms = (sq / n as f64).sqrt();
            assert!((0.15..0.5).contains(&rms), "rms {rms}");
            // `heavy` is far rougher: camera-level frame jitter.
            let heavy = noise_kinematics(&NoiseConfig::heavy());
            assert!(heavy.get("lon_acc").unwrap().quantile(0.5) > 10.0 * q("lon_acc", 0.5));
        }
    }
}
