//! The built-in I-24-like dataset: a microscopic simulation of a westbound freeway with an
//! on-ramp merge bottleneck and heterogeneous drivers (see [`driver`]), run under a
//! time-varying [`demand`] so that congested periods with stop-and-go waves alternate with
//! free flow. The run is handed out in time chunks of clean [`TrajectorySet`]s (memory stays
//! bounded however long the run), plus a [`SpeedField`] of the whole run.

pub mod dataset;
pub mod demand;
pub mod driver;
pub mod microsim;

use super::waves::SpeedField;
use crate::error::{Error, Result};
use crate::map::freeway::{Freeway, FreewaySpec, RampSpec};
use crate::scenario::{ObjectState, ObjectType, Presence, STEP_SECONDS};
use crate::scenario::{RawTrack, TrajectorySet};
use demand::Demand;
use driver::DriverMix;
use glam::{DVec2, DVec3, Vec2, Vec3};
use microsim::{Layout, TrackRecord, TrafficSimulation};
use serde::{Deserialize, Serialize};

/// Everything that defines a synthetic run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    pub seed: u64,
    /// Recorded time, seconds (after the warm-up).
    pub duration_s: f64,
    /// Unrecorded time to fill the road first, seconds.
    pub warmup_s: f64,
    /// Length of one handed-out chunk, seconds.
    pub chunk_s: f64,
    pub road: FreewaySpec,
    pub drivers: DriverMix,
    pub demand: Demand,
    /// Speed-field cell size, metres and seconds.
    pub field_ds: f64,
    pub field_dt: f64,
    /// Unprovoked hard brakes to a stop (none by default).
    #[serde(default)]
    pub incidents: Incidents,
}

/// Hard brakes to a stop that the generator injects, so that a model sees leaders stop and
/// followers react (the default drivers never brake harder than about 2 m/s²): at
/// `per_km_hour` × road length a random main-lane vehicle at `min_speed` or more brakes at a
/// deceleration drawn from `decel`, stands for a time drawn from `hold_s`, then drives on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Incidents {
    pub per_km_hour: f64,
    /// Uniform range, m/s².
    pub decel: (f64, f64),
    /// Uniform range, s.
    pub hold_s: (f64, f64),
    /// Only vehicles at least this fast (m/s) start one.
    pub min_speed: f64,
}

impl Default for Incidents {
    fn default() -> Self {
        Incidents {
            per_km_hour: 0.0,
            decel: (3.0, 8.0),
            hold_s: (1.0, 6.0),
            min_speed: 8.0,
        }
    }
}

impl Incidents {
    /// The default ranges at `per_km_hour`.
    pub fn at_rate(per_km_hour: f64) -> Self {
        Incidents {
            per_km_hour,
            ..Incidents::default()
        }
    }

    pub fn validate(&self) -> Result<()> {
        let ok = self.per_km_hour.is_finite()
            && self.per_km_hour >= 0.0
            && self.decel.0.is_finite()
            && self.decel.0 > 0.0
            && self.decel.1 >= self.decel.0
            && self.decel.1 <= 9.0
            && self.hold_s.0.is_finite()
            && self.hold_s.0 >= 0.0
            && self.hold_s.1 >= self.hold_s.0
            && self.hold_s.1 <= 600.0
            && self.min_speed.is_finite()
            && self.min_speed >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(Error::invalid(
                "synthetic incidents",
                format!(
                    "rate must be ≥ 0 per km·h, decelerations in (0, 9] m/s² (low ≤ high), \
                     hold times in [0, 600] s (low ≤ high), min speed ≥ 0; got {self:?}"
                ),
            ))
        }
    }
}

impl SynthConfig {
    /// The I-24-like default: 4 westbound lanes over 6.5 km, an on-ramp merge at 4.6 km.
    pub fn i24(seed: u64, hours: f64) -> Self {
        SynthConfig {
            seed,
            duration_s: hours * 3600.0,
            warmup_s: 300.0,
            chunk_s: 180.0,
            road: FreewaySpec {
                lanes: 4,
                length: 6500.0,
                on_ramp: Some(RampSpec {
                    position: 4600.0,
                    length: 250.0,
                    taper: 80.0,
                }),
                // The road is straight: sparse map points (the pipeline densifies ×11) keep
                // scenarios small.
                spacing: 30.0,
                ..FreewaySpec::default()
            },
            drivers: DriverMix::default(),
            demand: Demand::default(),
            field_ds: 25.0,
            field_dt: 1.0,
            incidents: Incidents::default(),
        }
    }

    /// Seconds of simulated time, warm-up included.
    pub fn total_s(&self) -> f64 {
        self.warmup_s + self.duration_s
    }

    pub(crate) fn layout(&self) -> Layout {
        let r = &self.road;
        Layout {
            lanes: r.lanes.max(1),
            lane_width: r.lane_width,
            length: r.length,
            ramp: r.on_ramp.map(|m| microsim::Ramp {
                entry: m.position - r.ramp_approach,
                gore: m.position,
                end: m.position + m.length + 0.5 * m.taper,
                approach: r.ramp_approach,
            }),
        }
    }

    pub fn validate(&self) -> Result<()> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.duration_s) && self.warmup_s >= 0.0 && pos(self.chunk_s)) {
            return Err(Error::invalid(
                "synthetic run",
                "duration and chunk length must be positive, warm-up zero or positive",
            ));
        }
        if !(pos(self.road.length) && self.road.lanes >= 1 && self.road.lanes <= 8) {
            return Err(Error::invalid(
                "synthetic road",
                "needs 1–8 lanes and a positive length",
            ));
        }
        if let Some(r) = self.road.on_ramp
            && (r.position - self.road.ramp_approach < 0.0
                || r.position + r.length + r.taper > self.road.length)
        {
            return Err(Error::invalid(
                "synthetic road",
                "the on-ramp (with its approach and taper) must lie on the road",
            ));
        }
        if !(pos(self.field_ds) && pos(self.field_dt)) {
            return Err(Error::invalid("speed field", "cell sizes must be positive"));
        }
        self.incidents.validate()?;
        self.demand.validate()
    }
}

/// One time chunk of clean trajectories.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthChunk {
    pub index: usize,
    pub clean: TrajectorySet,
}

/// What a finished run reports.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOutcome {
    /// Distinct vehicles recorded.
    pub vehicles: usize,
    /// Mean speed over all recorded samples, m/s.
    pub mean_speed: f64,
    /// Share of samples below 3 m/s.
    pub share_below_3: f64,
    /// Main-lane speeds of the whole recorded run.
    pub field: SpeedField,
    /// Hard brakes injected ([`Incidents`]), warm-up included.
    pub incidents: u64,
    pub chunks: usize,
}

/// Converts recorded samples to a trajectory set on the chunk's grid.
fn to_set(
    freeway: &Freeway,
    records: Vec<TrackRecord>,
    name: String,
    first_step: u64,
    cfg: &SynthConfig,
) -> TrajectorySet {
    let tracks = records
        .into_iter()
        .map(|r| {
            let drv = r.driver;
            // Lane keeping is not perfect: a smooth wander about the lane centre, drawn per
            // vehicle from its own stream (it does not feed back into the dynamics).
            let mix = &cfg.drivers;
            let mut rng = crate::rng::stream(cfg.seed, 0x1a7e, u64::from(r.id as u32));
            let len = r.samples.len();
            let wander = if mix.lane_wander_m > 0.0 {
                crate::noise::smooth_error(
                    &mut rng,
                    mix.lane_wander_m,
                    mix.lane_wander_s.max(STEP_SECONDS),
                    0.0,
                    len,
                )
            } else {
                vec![0.0; len]
            };
            let states = r
                .samples
                .iter()
                .enumerate()
                .map(|(i, smp)| {
                    let w = wander[i];
                    let dw = if len > 1 {
                        let (a, b) = (i.saturating_sub(1), (i + 1).min(len - 1));
                        (wander[b] - wander[a]) / ((b - a) as f64 * STEP_SECONDS)
                    } else {
                        0.0
                    };
                    // A standing car does not wander: the wander fades out below 5 m/s.
                    let f = (f64::from(smp.v) / 5.0).clamp(0.0, 1.0);
                    let (p, theta) = freeway.to_xy(smp.s - 0.5 * drv.length, smp.d + f * w);
                    let vd = f64::from(smp.vd) + f * dw;
                    let yaw = vd.atan2(f64::from(smp.v).max(0.5));
                    let (t, n) = (DVec2::from_angle(theta), DVec2::from_angle(theta).perp());
                    let vel = t * f64::from(smp.v) + n * vd;
                    ObjectState {
                        center: DVec3::new(p.x, p.y, 0.5 * drv.height),
                        size: Vec3::new(drv.length as f32, drv.width as f32, drv.height as f32),
                        heading: crate::geometry::wrap_angle_incl_pi_shifted(theta + yaw) as f32,
                        velocity: Vec2::new(vel.x as f32, vel.y as f32),
                        valid: true,
                        present: Presence::ALL,
                    }
                })
                .collect();
            RawTrack {
                id: r.id,
                object_type: ObjectType::Vehicle,
                first_step: (r.first_step - first_step) as usize,
                states,
            }
        })
        .collect();
    TrajectorySet {
        name,
        start_time: first_step as f64 * STEP_SECONDS,
        map_features: freeway.features.clone(),
        tracks,
    }
}

/// Runs the simulation, handing each chunk to `on_chunk` and the progress (0..1) to `progress`.
pub fn run(
    cfg: &SynthConfig,
    mut on_chunk: impl FnMut(SynthChunk) -> Result<()>,
    mut progress: impl FnMut(f64),
) -> Result<SynthOutcome> {
    cfg.validate()?;
    let freeway = Freeway::build(cfg.road.clone());
    let mut sim = TrafficSimulation::new(cfg);
    let dt = microsim::DT;
    let warm = (cfg.warmup_s / dt).round() as u64;
    let total = warm + (cfg.duration_s / dt).round() as u64;
    let chunk = ((cfg.chunk_s / dt).round() as u64).max(1);
    let layout = cfg.layout();
    let mut field = SpeedField::new(
        0.0,
        layout.length,
        cfg.field_ds,
        cfg.duration_s,
        cfg.field_dt,
    );
    let (mut n_samples, mut speed_sum, mut slow) = (0u64, 0.0f64, 0u64);
    let mut chunks = 0usize;
    let mut chunk_start = warm + 1;
    while sim.step_index() < total {
        if sim.step_index() == warm {
            sim.set_recording(true);
        }
        sim.advance();
        let k = sim.step_index();
        if k > warm {
            let t = (k - warm - 1) as f64 * dt;
            sim.for_each_vehicle(|s, len, lane, v| {
                if lane < layout.lanes {
                    field.add(s - 0.5 * len, t, v);
                }
                n_samples += 1;
                speed_sum += v;
                slow += u64::from(v < 3.0);
            });
            if (k - warm).is_multiple_of(chunk) || k == total {
                let name = format!("synth-seed{}-chunk{chunks:04}", cfg.seed);
                let set = to_set(&freeway, sim.take_records(), name, chunk_start, cfg);
                on_chunk(SynthChunk {
                    index: chunks,
                    clean: set,
                })?;
                chunks += 1;
                chunk_start = k + 1;
            }
        }
        if k.is_multiple_of(600) {
            progress(k as f64 / total as f64);
        }
    }
    let vehicles = sim.recorded_vehicles();
    progress(1.0);
    Ok(SynthOutcome {
        incidents: sim.incidents_started,
        vehicles,
        mean_speed: if n_samples > 0 {
            speed_sum / n_samples as f64
        } else {
            0.0
        },
        share_below_3: if n_samples > 0 {
            slow as f64 / n_samples as f64
        } else {
            0.0
        },
        field,
        chunks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::waves::{WaveConfig, wave_speed};

    /// A shortened I-24 road (3.2 km, merge at 2.4 km) under constant rush-hour demand.
    fn short_congested(seed: u64, minutes: f64) -> SynthConfig {
        let mut c = SynthConfig::i24(seed, minutes / 60.0);
        c.road.length = 3200.0;
        c.road.on_ramp = Some(RampSpec {
            position: 2400.0,
            length: 250.0,
            taper: 80.0,
        });
        c.warmup_s = 120.0;
        c.demand = Demand::constant_peak(1750.0, 900.0);
        c
    }

    fn collect(cfg: &SynthConfig) -> (Vec<TrajectorySet>, SynthOutcome) {
        let mut sets = Vec::new();
        let out = run(
            cfg,
            |c| {
                sets.push(c.clean);
                Ok(())
            },
            |_| {},
        )
        .unwrap();
        (sets, out)
    }

    #[test]
    fn stop_and_go_waves_travel_upstream_at_empirical_speed() {
        let cfg = short_congested(3, 25.0);
        let (_, out) = collect(&cfg);
        // Congestion with slow wave troughs upstream of the merge, free flow downstream of it.
        let (slow, free) = (
            out.field.share_below(8.0),
            1.0 - out.field.share_below(25.0),
        );
        assert!(slow > 0.03 && free > 0.1, "slow {slow}, free {free}");
        let w = wave_speed(
            &out.field,
            &WaveConfig {
                to_m: 2300.0,
                ..WaveConfig::default()
            },
        )
        .expect("waves are measurable");
        // docs/data.md §3: stop-and-go waves travel upstream at about 15–20 km/h.
        assert!((-20.5..=-14.5).contains(&w.kmh), "wave speed {w:?}");
        assert!(w.pairs >= 10, "{w:?}");
    }

    #[test]
    fn runs_are_seeded_and_physical() {
        let cfg = short_congested(5, 6.0);
        let (a, out) = collect(&cfg);
        let (b, _) = collect(&cfg);
        assert_eq!(a, b, "same seed, same trajectories");
        let (c, _) = collect(&short_congested(6, 6.0));
        assert_ne!(a, c, "seeds differ");
        assert_eq!(out.chunks, 2);
        assert!(out.vehicles > 300, "{}", out.vehicles);
        let fw = Freeway::build(cfg.road.clone());
        let (mut trucks, mut cars, mut lane_changes) = (0, 0, 0);
        for set in &a {
            for t in &set.tracks {
                assert!(t.states.iter().all(|s| s.valid));
                let len = t.states[0].size.x;
                if len > 8.0 {
                    trucks += 1
                } else {
                    cars += 1
                }
                let mut last_lane = None;
                for w in t.states.windows(2) {
                    let v = w[1].velocity.length();
                    assert!((0.0..40.0).contains(&v), "speed {v}");
                    // 10 Hz, moving forward along the road.
                    let (s0, _) = fw.to_road(w[0].center.truncate());
                    let (s1, d1) = fw.to_road(w[1].center.truncate());
                    assert!(s1 - s0 > -1e-6 && s1 - s0 < 4.0, "step {}", s1 - s0);
                    let lane = (-d1 / fw.spec.lane_width).floor() as i64;
                    if last_lane.is_some_and(|l| l != lane) {
                        lane_changes += 1;
                    }
                    last_lane = Some(lane);
                }
            }
        }
        let share = trucks as f64 / (trucks + cars) as f64;
        assert!((0.06..0.16).contains(&share), "truck share {share}");
        assert!(lane_changes > 50, "{lane_changes} lane changes");
    }

    /// Runs `sim` to the end of `cfg` and returns the smallest bumper-to-bumper gap in a lane.
    fn run_min_gap(sim: &mut TrafficSimulation, cfg: &SynthConfig) -> f64 {
        let mut min_gap = f64::INFINITY;
        for _ in 0..((cfg.total_s() / microsim::DT) as usize) {
            sim.advance();
            let mut by_lane: Vec<Vec<(f64, f64)>> = vec![Vec::new(); cfg.road.lanes + 1];
            sim.for_each_vehicle(|s, len, lane, _| by_lane[lane].push((s, len)));
            for lane in &by_lane {
                for w in lane.windows(2) {
                    min_gap = min_gap.min((w[1].0 - w[1].1) - w[0].0);
                }
            }
        }
        min_gap
    }

    #[test]
    fn no_two_vehicles_overlap_in_a_lane() {
        let cfg = short_congested(8, 8.0);
        let mut sim = TrafficSimulation::new(&cfg);
        let min_gap = run_min_gap(&mut sim, &cfg);
        assert!(min_gap > 0.0, "bumper-to-bumper gap {min_gap}");
    }

    /// Hardest deceleration held over 1 s (m/s², positive) of every track.
    fn peak_decels(sets: &[TrajectorySet]) -> Vec<f64> {
        sets.iter()
            .flat_map(|s| &s.tracks)
            .map(|t| {
                t.states
                    .windows(11)
                    .map(|w| f64::from(w[0].velocity.length() - w[10].velocity.length()))
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    #[test]
    fn incidents_add_hard_brakes_to_a_stop_and_followers_stop_too() {
        let mut cfg = short_congested(4, 5.0);
        cfg.demand = Demand::constant_peak(1100.0, 300.0);
        let (calm, _) = collect(&cfg);
        cfg.incidents = Incidents::at_rate(20.0);
        let mut sim = TrafficSimulation::new(&cfg);
        let min_gap = run_min_gap(&mut sim, &cfg);
        // 20 per km·h on 3.2 km over 7 min (warm-up included): about 7.5 expected
        assert!(
            (2..=16).contains(&sim.incidents_started),
            "{}",
            sim.incidents_started
        );
        assert!(min_gap > 0.0, "bumper-to-bumper gap {min_gap}");
        let (hard, _) = collect(&cfg);
        let over =
            |sets: &[TrajectorySet], a: f64| peak_decels(sets).iter().filter(|&&d| d > a).count();
        let (calm3, hard3) = (over(&calm, 3.0), over(&hard, 3.0));
        println!("braking > 3 m/s² for 1 s: {calm3} tracks calm, {hard3} with incidents");
        // the braking vehicles, and followers too: more tracks than incidents
        assert!(hard3 >= 3 * calm3.max(1), "{hard3} vs {calm3}");
        assert!(
            hard3 > calm3 + sim.incidents_started as usize,
            "{hard3} vs {calm3}"
        );
        let stops = |sets: &[TrajectorySet]| {
            sets.iter()
                .flat_map(|s| &s.tracks)
                .filter(|t| {
                    let v: Vec<f32> = t.states.iter().map(|s| s.velocity.length()).collect();
                    v.first().is_some_and(|&v0| v0 > 8.0) && v.iter().any(|&x| x < 0.5)
                })
                .count()
        };
        assert!(
            stops(&hard) > stops(&calm) + 2,
            "{} vs {}",
            stops(&hard),
            stops(&calm)
        );
        // the default leaves runs unchanged, and bad ranges are refused
        let mut bad = cfg.clone();
        bad.incidents.decel = (5.0, 12.0);
        assert!(bad.validate().is_err());
        bad.incidents = Incidents::at_rate(f64::NAN);
        assert!(bad.validate().is_err());
    }

    #[test]
    fn drivers_are_heterogeneous() {
        let mix = DriverMix::default();
        let mut rng = crate::rng::stream(1, 2, 3);
        let d: Vec<_> = (0..2000).map(|_| mix.sample(&mut rng, 0.1, 15)).collect();
        let sd = |f: &dyn Fn(&driver::Driver) -> f64| {
            let m = d.iter().map(f).sum::<f64>() / d.len() as f64;
            (d.iter().map(|x| (f(x) - m).powi(2)).sum::<f64>() / d.len() as f64).sqrt()
        };
        assert!(sd(&|x| x.v0) > 1.5);
        assert!(sd(&|x| x.t) > 0.15);
        assert!(sd(&|x| x.a) > 0.2);
        let cars: Vec<_> = d.iter().filter(|x| !x.truck).collect();
        assert!(cars.iter().all(|x| (29.0..=36.5).contains(&x.v0)));
        assert!(d.iter().any(|x| x.delay_steps != d[0].delay_steps));
    }

    #[test]
    fn bad_configs_are_rejected() {
        let mut c = SynthConfig::i24(1, 0.1);
        c.duration_s = -1.0;
        assert!(c.validate().is_err());
        let mut c = SynthConfig::i24(1, 0.1);
        c.road.on_ramp = Some(RampSpec {
            position: 6400.0,
            length: 250.0,
            taper: 80.0,
        });
        assert!(c.validate().is_err());
        assert!(run(&c, |_| Ok(()), |_| {}).is_err());
    }
}
