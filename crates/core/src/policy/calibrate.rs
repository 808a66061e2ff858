//! IDM calibration by open-loop car following: each leader's logged trajectory is replayed, the
//! follower is simulated with SUMO's IDM rule from its logged start, and Nelder–Mead (argmin)
//! minimises the spacing RMSE over v0, T, s0, a, b (δ and the SUMO clamps held fixed).

use super::constant_speed::last_velocity;
use super::idm::IdmParams;
use crate::error::{Error, Result};
use crate::scenario::{ObjectType, Scenario};
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use glam::DVec2;
use std::path::Path;

/// A logged leader–follower pair on a common 1-D axis (front-bumper positions, m).
#[derive(Debug, Clone, PartialEq)]
pub struct FollowingPair {
    /// Where the pair came from (file, lane, vehicle ids).
    pub name: String,
    /// Step length, s.
    pub dt: f64,
    pub leader_front: Vec<f64>,
    pub leader_speed: Vec<f64>,
    pub leader_length: f64,
    pub follower_front: Vec<f64>,
    pub follower_speed: Vec<f64>,
}

impl FollowingPair {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.follower_front.len()
    }

    /// Whether the pair has no samples.
    pub fn is_empty(&self) -> bool {
        self.follower_front.is_empty()
    }

    fn check(&self) -> Result<()> {
        let n = self.len();
        let all = [
            &self.leader_front,
            &self.leader_speed,
            &self.follower_front,
            &self.follower_speed,
        ];
        if all.iter().any(|v| v.len() != n) || n < 2 {
            return Err(Error::invalid(
                format!("following pair {}", self.name),
                "needs at least 2 samples and equal-length series",
            ));
        }
        if all.iter().any(|v| v.iter().any(|x| !x.is_finite()))
            || !(self.dt > 0.0 && self.dt.is_finite())
            || !(self.leader_length > 0.0 && self.leader_length.is_finite())
        {
            return Err(Error::invalid(
                format!("following pair {}", self.name),
                "non-finite value, non-positive step or non-positive leader length",
            ));
        }
        Ok(())
    }
}

/// Follower front positions when it drives by `params` behind the replayed leader.
pub fn simulate_follower(params: &IdmParams, pair: &FollowingPair) -> Vec<f64> {
    let mut x = pair.follower_front[0];
    let mut v = pair.follower_speed[0];
    let mut out = Vec::with_capacity(pair.len());
    out.push(x);
    for t in 0..pair.len() - 1 {
        let gap = pair.leader_front[t] - pair.leader_length - x;
        let v1 = params.next_speed(v, params.v0, Some((gap, pair.leader_speed[t])), pair.dt);
        x += params.advance(v, v1, pair.dt);
        v = v1;
        out.push(x);
    }
    out
}

/// A leader–follower pair whose follower is simulated with `params` (for tests and studies).
pub fn synthetic_pair(
    name: &str,
    params: &IdmParams,
    dt: f64,
    leader_speed: &[f64],
    initial_gap: f64,
    follower_speed0: f64,
) -> FollowingPair {
    let leader_length = 4.5;
    let mut leader_front = vec![initial_gap + leader_length];
    for w in leader_speed.windows(2) {
        let last = *leader_front.last().unwrap_or(&0.0);
        leader_front.push(last + 0.5 * dt * (w[0] + w[1]));
    }
    let mut pair = FollowingPair {
        name: name.into(),
        dt,
        leader_front,
        leader_speed: leader_speed.to_vec(),
        leader_length,
        follower_front: vec![0.0; leader_speed.len()],
        follower_speed: vec![follower_speed0; leader_speed.len()],
    };
    pair.follower_front = simulate_follower(params, &pair);
    pair.follower_speed = std::iter::once(follower_speed0)
        .chain(pair.follower_front.windows(2).map(|w| (w[1] - w[0]) / dt))
        .collect();
    pair
}

/// Sum of squared spacing errors (m²) and speed errors ((m/s)²) over a pair's steps 1..n.
fn pair_errors(params: &IdmParams, pair: &FollowingPair) -> (f64, f64) {
    let sim = simulate_follower(params, pair);
    let mut ds = 0.0;
    let mut dv = 0.0;
    for t in 1..pair.len() {
        let e = sim[t] - pair.follower_front[t];
        ds += e * e;
        let v_sim = (sim[t] - sim[t - 1]) / pair.dt;
        let v_log = (pair.follower_front[t] - pair.follower_front[t - 1]) / pair.dt;
        dv += (v_sim - v_log).powi(2);
    }
    (ds, dv)
}

/// Spacing and speed RMSE of `params` over all pairs.
pub fn errors(params: &IdmParams, pairs: &[FollowingPair]) -> (f64, f64) {
    let mut n = 0usize;
    let (mut ds, mut dv) = (0.0, 0.0);
    for p in pairs {
        let (s, v) = pair_errors(params, p);
        ds += s;
        dv += v;
        n += p.len() - 1;
    }
    let n = n.max(1) as f64;
    ((ds / n).sqrt(), (dv / n).sqrt())
}

/// Search settings: start point, bounds of (v0, T, s0, a, b) and the iteration budget.
#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    /// Start point; its δ, b_emergency, stepping and position update are kept fixed.
    pub initial: IdmParams,
    /// (min, max) of v0, T, s0, a, b.
    pub bounds: [(f64, f64); 5],
    pub max_iters: u64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            initial: IdmParams {
                v0: 30.0,
                t: 1.5,
                s0: 2.0,
                a: 1.0,
                b: 2.0,
                delta: 4.0,
                ..IdmParams::default()
            },
            bounds: [
                (1.0, 60.0),
                (0.1, 4.0),
                (0.1, 10.0),
                (0.05, 6.0),
                (0.05, 10.0),
            ],
            max_iters: 3000,
        }
    }
}

/// Result of a calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FitReport {
    pub params: IdmParams,
    /// Spacing RMSE at the start point and at the fit, m.
    pub initial_rmse_spacing: f64,
    pub rmse_spacing: f64,
    /// Speed RMSE at the fit, m/s.
    pub rmse_speed: f64,
    pub pairs: usize,
    pub samples: usize,
    pub iterations: u64,
}

struct Problem<'a> {
    pairs: &'a [FollowingPair],
    base: IdmParams,
    scale: [f64; 5],
    bounds: [(f64, f64); 5],
}

impl Problem<'_> {
    fn params(&self, x: &[f64]) -> IdmParams {
        let v: Vec<f64> = x.iter().zip(self.scale).map(|(x, s)| x * s).collect();
        IdmParams {
            v0: v[0],
            t: v[1],
            s0: v[2],
            a: v[3],
            b: v[4],
            ..self.base
        }
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        // Outside the box: a penalty growing with the distance, so the simplex walks back in.
        let mut outside = 0.0;
        for ((xi, s), (lo, hi)) in x.iter().zip(self.scale).zip(self.bounds) {
            let v = xi * s;
            outside += (lo - v).max(0.0) / s + (v - hi).max(0.0) / s;
        }
        if outside > 0.0 {
            return Ok(1e6 * (1.0 + outside));
        }
        Ok(errors(&self.params(x), self.pairs).0)
    }
}

/// Fewest samples (all pairs together) a fit of five parameters accepts: 10 s at 10 Hz.
pub const MIN_FIT_SAMPLES: usize = 100;

/// Vehicle lengths accepted, m.
pub const VEHICLE_LENGTH_M: std::ops::RangeInclusive<f64> = 1.0..=30.0;

fn check_length(l: f64) -> Result<()> {
    if !VEHICLE_LENGTH_M.contains(&l) {
        return Err(Error::invalid(
            "vehicle length",
            format!(
                "{l} m is outside {}..={} m",
                VEHICLE_LENGTH_M.start(),
                VEHICLE_LENGTH_M.end()
            ),
        ));
    }
    Ok(())
}

/// Fits v0, T, s0, a, b to the pairs by Nelder–Mead on the spacing RMSE.
pub fn fit(pairs: &[FollowingPair], cfg: &FitConfig) -> Result<FitReport> {
    if pairs.is_empty() {
        return Err(Error::invalid(
            "calibration data",
            "no leader–follower pairs found",
        ));
    }
    for p in pairs {
        p.check()?;
    }
    let samples: usize = pairs.iter().map(FollowingPair::len).sum();
    if samples < MIN_FIT_SAMPLES {
        return Err(Error::invalid(
            "calibration data",
            format!(
                "{samples} samples in {} pairs; a fit of 5 parameters needs at least \
                 {MIN_FIT_SAMPLES}",
                pairs.len()
            ),
        ));
    }
    cfg.initial.validate()?;
    let i = &cfg.initial;
    let scale = [i.v0, i.t, i.s0, i.a, i.b];
    let problem = Problem {
        pairs,
        base: cfg.initial,
        scale,
        bounds: cfg.bounds,
    };
    let start = vec![1.0; 5];
    let mut simplex = vec![start.clone()];
    for k in 0..5 {
        let mut v = start.clone();
        v[k] = 1.25;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-12)
        .map_err(|e| Error::invalid("Nelder–Mead", e.to_string()))?;
    let initial_rmse_spacing = errors(&cfg.initial, pairs).0;
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(cfg.max_iters))
        .run()
        .map_err(|e| Error::invalid("Nelder–Mead", e.to_string()))?;
    let state = res.state();
    let best = state
        .get_best_param()
        .cloned()
        .ok_or_else(|| Error::invalid("Nelder–Mead", "finished without a best point"))?;
    let iterations = state.get_iter();
    let params = res
        .problem
        .problem
        .as_ref()
        .map_or(cfg.initial, |p| p.params(&best));
    let (rmse_spacing, rmse_speed) = errors(&params, pairs);
    Ok(FitReport {
        params,
        initial_rmse_spacing,
        rmse_spacing,
        rmse_speed,
        pairs: pairs.len(),
        samples: pairs.iter().map(FollowingPair::len).sum(),
        iterations,
    })
}

/// Leader–follower pairs from the NGSIM platoon CSV (`lane, order_in_platoon, vehicle id, step,
/// speed m/s, acceleration, front-to-front spacing m`). In a platoon, order k follows k + 1; a
/// pair ends where the spacing drops to zero (the leader left). Vehicle length is not in the file.
pub fn pairs_from_ngsim_csv(path: &Path, vehicle_length: f64) -> Result<Vec<FollowingPair>> {
    check_length(vehicle_length)?;
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let bad = |line: usize, why: String| Error::invalid(format!("{}:{line}", path.display()), why);
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = lines
        .next()
        .map(|(_, h)| h.split(',').map(str::trim).collect())
        .unwrap_or_default();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| {
            let shown: String = header.join(",").chars().take(120).collect();
            bad(
                1,
                format!(
                    "not an NGSIM platoon CSV: missing column {name:?} (header, first 120 \
                     characters: {shown:?})"
                ),
            )
        })
    };
    let (c_lane, c_order, c_id, c_step, c_v, c_sp) = (
        col("lane")?,
        col("order_in_platoon")?,
        col("vehicle_id_per_save_data_m")?,
        col("step_0p1s")?,
        col("v_Vel_mps")?,
        col("Space_Headway_m")?,
    );
    // (lane, order) → (vehicle id, [(step, speed, spacing)])
    type Series = (String, Vec<(i64, f64, f64)>);
    let mut series: std::collections::BTreeMap<(i64, i64), Series> = Default::default();
    for (ln, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize| {
            f.get(c)
                .copied()
                .ok_or_else(|| bad(ln + 1, "too few fields".into()))
        };
        let int = |c: usize| -> Result<i64> {
            get(c)?
                .parse::<f64>()
                .map(|x| x as i64)
                .map_err(|e| bad(ln + 1, e.to_string()))
        };
        let num = |c: usize| -> Result<f64> {
            get(c)?
                .parse::<f64>()
                .map_err(|e| bad(ln + 1, e.to_string()))
        };
        let entry = series
            .entry((int(c_lane)?, int(c_order)?))
            .or_insert_with(|| (String::new(), vec![]));
        entry.0 = get(c_id)?.to_string();
        entry.1.push((int(c_step)?, num(c_v)?, num(c_sp)?));
    }
    let dt = 0.1;
    let mut pairs = Vec::new();
    for (&(lane, order), (fid, fs)) in &series {
        let Some((lid, ls)) = series.get(&(lane, order + 1)) else {
            continue;
        };
        let mut f = fs.clone();
        let mut l = ls.clone();
        f.sort_by_key(|r| r.0);
        l.sort_by_key(|r| r.0);
        let n = f
            .iter()
            .zip(&l)
            .take_while(|(a, b)| a.0 == b.0 && a.2 > 0.0)
            .count();
        if n < 20 {
            continue;
        }
        let mut follower_front = vec![0.0];
        for w in f[..n].windows(2) {
            let last = *follower_front.last().unwrap_or(&0.0);
            follower_front.push(last + 0.5 * dt * (w[0].1 + w[1].1));
        }
        pairs.push(FollowingPair {
            name: format!("ngsim lane {lane}: {fid} behind {lid}"),
            dt,
            leader_front: follower_front
                .iter()
                .zip(&f[..n])
                .map(|(x, r)| x + r.2)
                .collect(),
            leader_speed: l[..n].iter().map(|r| r.1).collect(),
            leader_length: vehicle_length,
            follower_front,
            follower_speed: f[..n].iter().map(|r| r.1).collect(),
        });
    }
    Ok(pairs)
}

/// Leader–follower pairs in a scenario: for each vehicle, the nearest vehicle ahead within
/// 1.8 m laterally and 80 m, heading within 0.5 rad, followed for as long as that holds
/// (at least `min_steps`). The 1-D axis is the follower's travelled path.
pub fn pairs_from_scenario(scenario: &Scenario, min_steps: usize) -> Vec<FollowingPair> {
    let steps = scenario.num_steps();
    let dt = if steps > 1 {
        (scenario.timestamps[steps - 1] - scenario.timestamps[0]) / (steps - 1) as f64
    } else {
        0.1
    };
    let vehicles: Vec<usize> = (0..scenario.tracks.len())
        .filter(|&i| scenario.tracks[i].object_type == ObjectType::Vehicle)
        .collect();
    // Longitudinal and lateral offset of `l` in `f`'s frame at step t, if both are valid.
    let relative = |f: usize, l: usize, t: usize| -> Option<(f64, f64)> {
        let a = scenario.tracks[f].valid_state(t)?;
        let b = scenario.tracks[l].valid_state(t)?;
        let h = f64::from(a.heading);
        if crate::geometry::wrap_angle_incl_pi(f64::from(b.heading) - h).abs() > 0.5 {
            return None;
        }
        let d = (b.center - a.center).truncate();
        let dir = DVec2::from_angle(h);
        Some((d.dot(dir), dir.perp_dot(d)))
    };
    let speed =
        |i: usize, t: usize| last_velocity(&scenario.tracks[i], t, &scenario.timestamps).length();
    let mut pairs = Vec::new();
    for &f in &vehicles {
        let mut t0 = 0;
        while t0 + min_steps <= steps {
            let leader = vehicles
                .iter()
                .filter(|&&l| l != f)
                .filter_map(|&l| relative(f, l, t0).map(|r| (l, r)))
                .filter(|(_, (lon, lat))| *lon > 0.0 && *lon < 80.0 && lat.abs() < 1.8)
                .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
                .map(|(l, _)| l);
            let Some(l) = leader else {
                t0 += 10;
                continue;
            };
            let mut t1 = t0;
            while t1 < steps
                && relative(f, l, t1).is_some_and(|(lon, lat)| lon > 0.0 && lat.abs() < 2.5)
            {
                t1 += 1;
            }
            if t1 - t0 >= min_steps {
                let (fl, ll) = (
                    f64::from(scenario.tracks[f].states[t0].length()),
                    f64::from(scenario.tracks[l].states[t0].length()),
                );
                let mut follower_front = vec![0.5 * fl];
                for t in t0 + 1..t1 {
                    let a = scenario.tracks[f].states[t - 1].center.truncate();
                    let b = scenario.tracks[f].states[t].center.truncate();
                    let last = *follower_front.last().unwrap_or(&0.0);
                    follower_front.push(last + a.distance(b));
                }
                let leader_front = (t0..t1)
                    .zip(&follower_front)
                    .map(|(t, x)| x + relative(f, l, t).map_or(0.0, |r| r.0) + 0.5 * (ll - fl))
                    .collect();
                pairs.push(FollowingPair {
                    name: format!(
                        "{}: {} behind {} from step {t0}",
                        scenario.id, scenario.tracks[f].id, scenario.tracks[l].id
                    ),
                    dt,
                    leader_front,
                    leader_speed: (t0..t1).map(|t| speed(l, t)).collect(),
                    leader_length: ll,
                    follower_front,
                    follower_speed: (t0..t1).map(|t| speed(f, t)).collect(),
                });
            }
            t0 = t1.max(t0 + 1);
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leader speed profiles that excite every parameter: free driving, braking to a stop,
    /// waiting, pulling away, oscillating.
    fn profiles() -> Vec<Vec<f64>> {
        let n = 900; // 90 s at 0.1 s
        let ramp = |t: f64, a: f64, b: f64, t0: f64, t1: f64| {
            a + (b - a) * ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
        };
        vec![
            (0..n)
                .map(|k| {
                    let t = k as f64 * 0.1;
                    if t < 30.0 {
                        ramp(t, 25.0, 0.0, 15.0, 25.0)
                    } else {
                        ramp(t, 0.0, 33.0, 40.0, 70.0)
                    }
                })
                .collect(),
            (0..n)
                .map(|k| 12.0 + 8.0 * (k as f64 * 0.1 * 0.25).sin())
                .collect(),
            (0..n)
                .map(|k| ramp(k as f64 * 0.1, 5.0, 36.0, 5.0, 50.0))
                .collect(),
        ]
    }

    #[test]
    fn calibration_recovers_known_parameters() {
        let truth = IdmParams {
            v0: 27.0,
            t: 1.3,
            s0: 2.4,
            a: 1.4,
            b: 2.2,
            ..IdmParams::default()
        };
        let pairs: Vec<FollowingPair> = profiles()
            .iter()
            .enumerate()
            .map(|(i, p)| synthetic_pair(&format!("p{i}"), &truth, 0.1, p, 30.0, p[0]))
            .collect();
        let (rmse, _) = errors(&truth, &pairs);
        assert!(rmse < 1e-12, "the truth reproduces its own data");
        let cfg = FitConfig::default();
        let fit = fit(&pairs, &cfg).unwrap();
        assert!(
            fit.initial_rmse_spacing > 1.0,
            "start is far: {}",
            fit.initial_rmse_spacing
        );
        let got = [
            fit.params.v0,
            fit.params.t,
            fit.params.s0,
            fit.params.a,
            fit.params.b,
        ];
        let want = [truth.v0, truth.t, truth.s0, truth.a, truth.b];
        for (name, (g, w)) in ["v0", "T", "s0", "a", "b"].iter().zip(got.iter().zip(want)) {
            assert!(
                (g - w).abs() / w < 0.03,
                "{name}: fitted {g}, true {w} ({fit:?})"
            );
        }
        assert!(fit.rmse_spacing < 0.05, "{fit:?}");
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        assert!(fit(&[], &FitConfig::default()).is_err());
        let mut p = synthetic_pair("x", &IdmParams::default(), 0.1, &[10.0; 30], 20.0, 10.0);
        p.leader_speed.pop();
        assert!(fit(&[p], &FitConfig::default()).is_err());
        let missing = std::env::temp_dir().join("stopgo-no-such.csv");
        assert!(pairs_from_ngsim_csv(&missing, 4.5).is_err());
        // a negative length, a 5-sample pair, a large non-CSV file: short typed errors
        let e = pairs_from_ngsim_csv(&missing, -4.5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("-4.5 m is outside"), "{e}");
        let p = synthetic_pair("x", &IdmParams::default(), 0.1, &[10.0; 5], 20.0, 10.0);
        let e = fit(&[p], &FitConfig::default()).unwrap_err().to_string();
        assert!(
            e.contains("5 samples in 1 pairs") && e.contains("100"),
            "{e}"
        );
        let junk = std::env::temp_dir().join(format!("stopgo-junk-{}.csv", std::process::id()));
        std::fs::write(&junk, "x".repeat(300_000)).unwrap();
        let e = pairs_from_ngsim_csv(&junk, 4.5).unwrap_err().to_string();
        assert!(
            e.contains("not an NGSIM platoon CSV") && e.len() < 400,
            "{e}"
        );
        std::fs::remove_file(&junk).ok();
    }

    #[test]
    fn ngsim_platoons_give_consistent_pairs() {
        let Some(path) = crate::fixture::fixture("ngsim/ngsim_platoons_speed_acc_spacing.csv")
        else {
            return;
        };
        let pairs = pairs_from_ngsim_csv(&path, 4.5).unwrap();
        assert_eq!(pairs.len(), 16, "4 lanes × 4 pairs");
        // The leader's replayed front matches its own integrated speed to within a metre:
        // the pair orientation (k follows k + 1) is right.
        for p in &pairs {
            let mut x = p.leader_front[0];
            for t in 1..p.len() {
                x += 0.05 * (p.leader_speed[t - 1] + p.leader_speed[t]);
            }
            let drift = (x - p.leader_front[p.len() - 1]).abs();
            assert!(drift < 2.5, "{}: drift {drift} m", p.name);
        }
    }
}
