//! Aggregation of measured scenes into a method's row, the whole report, and its markdown.

use super::measure::DT;
use super::{LeaderMode, Platoon, SceneRun, Selection, WhatifConfig};
use crate::metrics::bootstrap::{Interval, bootstrap_mean, bootstrap_median, median};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Interval level of every column.
const LEVEL: f64 = 0.95;
/// Seed offset of the wave-median interval's resamples (after the mean columns' 1, 2, …).
const WAVE_MEDIAN_STREAM: u64 = 1 << 20;

/// Which rollouts a speed curve averages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CurveKind {
    /// With the override (brake or logged leader).
    Brake,
    /// The same policy without it.
    NoBrake,
    /// The log itself (log mode).
    Log,
}

/// Mean speed of one platoon member against time since the event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedCurve {
    /// `leader`, `follower 1`, ...
    pub label: String,
    /// 0 for the leader, `i` for follower `i`.
    pub member: usize,
    pub kind: CurveKind,
    /// `[seconds since the event, m/s]`: per scene the mean over its rollouts, then the mean
    /// over the scenes that have this member at that time.
    pub points: Vec<[f64; 2]>,
}

/// Per-scenario values (each the mean over that scenario's rollouts) for paired comparisons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSummary {
    pub scenario_id: String,
    pub leader_id: i32,
    pub follower_ids: Vec<i32>,
    pub collision_rate: f64,
    pub collision_rate_no_brake: f64,
    pub stop_share: f64,
    pub stop_share_no_brake: f64,
    pub response_delay_s: Option<f64>,
    pub responses: usize,
    pub min_gap_m: f64,
    pub min_time_gap_s: Option<f64>,
    pub peak_decel: f64,
    pub implausible_decel_share: f64,
    pub speed_drop: Vec<f64>,
    pub speed_drop_no_brake: Vec<f64>,
    pub logged_speed_drop: Vec<Option<f64>>,
    pub wave_speed_kmh: Option<f64>,
    /// Median of the rollouts' wave speeds: near-simultaneous entries fit to wild speeds.
    #[serde(default)]
    pub wave_speed_median_kmh: Option<f64>,
    pub wave_rollouts: usize,
    pub realism_non_platoon: Option<f64>,
    pub realism_non_platoon_no_brake: Option<f64>,
    /// Mean over the rollouts of their jam gap ([`super::RolloutMeasure::jam_gap`]), m.
    #[serde(default)]
    pub jam_gap_m: Option<f64>,
}

/// One method's row: means with 95 % bootstrap intervals over scenarios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodReport {
    pub method: String,
    pub scenarios: usize,
    /// Rollouts in all (scenarios × rollouts per scenario), each also run without the brake.
    pub rollouts: usize,
    pub rollouts_per_scenario: usize,
    /// Share of rollouts in which follower 1's box overlaps the leader's after the event.
    pub first_follower_collision_rate: f64,
    pub first_follower_collision_rate_interval: Option<Interval>,
    pub first_follower_collision_rate_no_brake: f64,
    pub first_follower_collision_rate_no_brake_interval: Option<Interval>,
    /// Share of rollouts in which follower 1's least speed after the event is below 30 % of
    /// its speed before it.
    pub first_follower_stop_share: f64,
    pub first_follower_stop_share_interval: Option<Interval>,
    pub first_follower_stop_share_no_brake: f64,
    pub first_follower_stop_share_no_brake_interval: Option<Interval>,
    /// Seconds from the event to follower 1's first acceleration below −1 m/s² (1 m/s² below
    /// its acceleration before the event when it was already braking), over the rollouts with
    /// such a response.
    pub response_delay_s: Option<Interval>,
    pub responses: usize,
    pub no_response: usize,
    /// Least bumper gap leader → follower 1 after the event, m.
    pub min_gap_m: Option<Interval>,
    /// Least time gap (gap / follower-1 speed while it moves > 1 m/s), s.
    pub min_time_gap_s: Option<Interval>,
    /// Follower 1's largest deceleration after the event, m/s².
    pub peak_decel: Option<Interval>,
    /// Share of followers decelerating harder than 9 m/s² at some step (not physical).
    pub implausible_decel_share: Option<Interval>,
    /// Speed drop (speed before the event − least speed after it) of followers 1, 2, 3, m/s,
    /// over the scenes that have that follower.
    pub speed_drop: Vec<Option<Interval>>,
    pub speed_drop_no_brake: Vec<Option<Interval>>,
    /// Log mode: the logged followers' own speed drops over the same scenes.
    pub logged_speed_drop: Vec<Option<Interval>>,
    /// Wave speed, km/h (negative: upstream; [`super::measure`]): the front of the slow region
    /// (speeds below 30 % of the speed before the event), over the rollouts in which ≥ 2
    /// followers entered it.
    pub wave_speed_kmh: Option<Interval>,
    /// The median over scenes of each scene's median wave speed, with its bootstrap interval
    /// (`mean` holds the median). The robust reading: when followers enter the slow region
    /// almost at once, a rollout's fitted speed runs to hundreds of km/h either way and
    /// swings the mean.
    #[serde(default)]
    pub wave_speed_median_kmh: Option<Interval>,
    pub wave_rollouts: usize,
    /// WOSAC 2025 realism meta-metric of the agents outside the platoon.
    pub realism_non_platoon: Option<Interval>,
    pub realism_non_platoon_no_brake: Option<Interval>,
    /// Bumper gap in the jam at the horizon ([`super::RolloutMeasure::jam_gap`]), m, over the
    /// scenes where one formed. With upstream spacing L and speed v the jam's front runs at
    /// −v·g/(L − g) for a jam spacing g (gap + car length): a jam that stops too loosely sends
    /// its wave upstream too fast.
    #[serde(default)]
    pub jam_gap_m: Option<Interval>,
    /// Scenes WOSAC could not score, and the first one's reason.
    pub realism_unscored: usize,
    pub realism_note: Option<String>,
    pub speed_profile: Vec<SpeedCurve>,
    pub per_scenario: Vec<ScenarioSummary>,
}

/// The benchmark's report: settings, the scenes and one row per method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WhatifReport {
    pub config: WhatifConfig,
    /// The leader-selection rule in words.
    pub rule: String,
    /// Scenarios read, and how many of them had a leader.
    pub scanned: usize,
    pub eligible: usize,
    pub scenes: Vec<Platoon>,
    pub methods: Vec<MethodReport>,
}

fn mean(v: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (s, n) = v
        .into_iter()
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

fn share(v: impl IntoIterator<Item = bool>) -> f64 {
    mean(v.into_iter().map(|b| if b { 1.0 } else { 0.0 })).unwrap_or(0.0)
}

fn summary(run: &SceneRun) -> ScenarioSummary {
    let p = &run.platoon;
    let nf = p.follower_ids.len();
    let drops = |ms: &[super::RolloutMeasure]| -> Vec<f64> {
        (0..nf)
            .map(|i| mean(ms.iter().map(|m| m.speed_drops[i])).unwrap_or(0.0))
            .collect()
    };
    let responses: Vec<f64> = run.with.iter().filter_map(|m| m.response_delay).collect();
    let waves: Vec<f64> = run.with.iter().filter_map(|m| m.wave_kmh).collect();
    ScenarioSummary {
        scenario_id: p.scenario_id.clone(),
        leader_id: p.leader_id,
        follower_ids: p.follower_ids.clone(),
        collision_rate: share(run.with.iter().map(|m| m.collision)),
        collision_rate_no_brake: share(run.without.iter().map(|m| m.collision)),
        stop_share: share(run.with.iter().map(|m| m.stopped)),
        stop_share_no_brake: share(run.without.iter().map(|m| m.stopped)),
        response_delay_s: mean(responses.iter().copied()),
        responses: responses.len(),
        min_gap_m: mean(run.with.iter().map(|m| m.min_gap)).unwrap_or(0.0),
        min_time_gap_s: mean(run.with.iter().filter_map(|m| m.min_time_gap)),
        peak_decel: mean(run.with.iter().map(|m| m.peak_decel)).unwrap_or(0.0),
        implausible_decel_share: mean(run.with.iter().map(|m| m.implausible_decel_share))
            .unwrap_or(0.0),
        speed_drop: drops(&run.with),
        speed_drop_no_brake: drops(&run.without),
        logged_speed_drop: run.logged_drops.clone(),
        wave_speed_kmh: mean(waves.iter().copied()),
        wave_speed_median_kmh: median(&waves),
        wave_rollouts: waves.len(),
        realism_non_platoon: run.realism,
        realism_non_platoon_no_brake: run.realism_no_brake,
        jam_gap_m: mean(run.with.iter().filter_map(|m| m.jam_gap)),
    }
}

/// Mean speed per member against time since the event, averaged as [`SpeedCurve`] says.
fn profile(runs: &[SceneRun], mode: LeaderMode) -> Vec<SpeedCurve> {
    let members = runs
        .iter()
        .map(|r| r.platoon.follower_ids.len() + 1)
        .max()
        .unwrap_or(0);
    let label = |m: usize| {
        if m == 0 {
            "leader".to_string()
        } else {
            format!("follower {m}")
        }
    };
    let mut kinds = vec![CurveKind::Brake, CurveKind::NoBrake];
    if mode == LeaderMode::Log {
        kinds.push(CurveKind::Log);
    }
    let mut out = Vec::new();
    for kind in kinds {
        for m in 0..members {
            let mut acc: BTreeMap<i64, (f64, usize)> = BTreeMap::new();
            for r in runs {
                let kb = r.platoon.event_step as i64;
                let series: Option<Vec<f64>> = match kind {
                    CurveKind::Brake | CurveKind::NoBrake => {
                        let ms = if kind == CurveKind::Brake {
                            &r.with
                        } else {
                            &r.without
                        };
                        ms.first().filter(|x| m < x.speeds.len()).map(|x| {
                            (0..x.speeds[m].len())
                                .map(|k| {
                                    ms.iter().map(|y| y.speeds[m][k]).sum::<f64>() / ms.len() as f64
                                })
                                .collect()
                        })
                    }
                    CurveKind::Log => r.logged_speeds.get(m).cloned().flatten(),
                };
                for (k, v) in series.into_iter().flatten().enumerate() {
                    let e = acc.entry(k as i64 - kb).or_insert((0.0, 0));
                    e.0 += v;
                    e.1 += 1;
                }
            }
            if acc.is_empty() {
                continue;
            }
            let suffix = match kind {
                CurveKind::Brake => "",
                CurveKind::NoBrake => " (no brake)",
                CurveKind::Log => " (log)",
            };
            out.push(SpeedCurve {
                label: format!("{}{suffix}", label(m)),
                member: m,
                kind,
                points: acc
                    .into_iter()
                    .map(|(k, (s, n))| [k as f64 * DT, s / n as f64])
                    .collect(),
            });
        }
    }
    out
}

/// Aggregates the measured scenes of one method.
pub(crate) fn method_report(method: String, cfg: &WhatifConfig, runs: &[SceneRun]) -> MethodReport {
    let per: Vec<ScenarioSummary> = runs.iter().map(summary).collect();
    let mut column = 0u64;
    let mut iv = |values: Vec<f64>| {
        column += 1;
        bootstrap_mean(&values, cfg.resamples, LEVEL, cfg.seed.wrapping_add(column))
    };
    let all = |f: &dyn Fn(&ScenarioSummary) -> f64| per.iter().map(f).collect::<Vec<_>>();
    let some =
        |f: &dyn Fn(&ScenarioSummary) -> Option<f64>| per.iter().filter_map(f).collect::<Vec<_>>();
    let collision = iv(all(&|s| s.collision_rate));
    let collision_nb = iv(all(&|s| s.collision_rate_no_brake));
    let stop = iv(all(&|s| s.stop_share));
    let stop_nb = iv(all(&|s| s.stop_share_no_brake));
    let response = iv(some(&|s| s.response_delay_s));
    let min_gap = iv(all(&|s| s.min_gap_m));
    let min_time_gap = iv(some(&|s| s.min_time_gap_s));
    let peak = iv(all(&|s| s.peak_decel));
    let implausible = iv(all(&|s| s.implausible_decel_share));
    let max_f = cfg.rule.max_followers;
    let speed_drop = (0..max_f)
        .map(|i| iv(some(&|s| s.speed_drop.get(i).copied())))
        .collect();
    let speed_drop_nb = (0..max_f)
        .map(|i| iv(some(&|s| s.speed_drop_no_brake.get(i).copied())))
        .collect();
    let logged = if cfg.leader == LeaderMode::Log {
        (0..max_f)
            .map(|i| iv(some(&|s| s.logged_speed_drop.get(i).copied().flatten())))
            .collect()
    } else {
        Vec::new()
    };
    let wave = iv(some(&|s| s.wave_speed_kmh));
    let wave_median = bootstrap_median(
        &some(&|s| s.wave_speed_median_kmh),
        cfg.resamples,
        LEVEL,
        cfg.seed.wrapping_add(WAVE_MEDIAN_STREAM),
    );
    let realism = iv(some(&|s| s.realism_non_platoon));
    let realism_nb = iv(some(&|s| s.realism_non_platoon_no_brake));
    let jam_gap = iv(some(&|s| s.jam_gap_m));
    let responses: usize = per.iter().map(|s| s.responses).sum();
    let total = runs.len() * cfg.rollouts;
    let plain = |i: &Option<Interval>| i.map_or(0.0, |i| i.mean);
    MethodReport {
        method,
        scenarios: runs.len(),
        rollouts: total,
        rollouts_per_scenario: cfg.rollouts,
        first_follower_collision_rate: plain(&collision),
        first_follower_collision_rate_interval: collision,
        first_follower_collision_rate_no_brake: plain(&collision_nb),
        first_follower_collision_rate_no_brake_interval: collision_nb,
        first_follower_stop_share: plain(&stop),
        first_follower_stop_share_interval: stop,
        first_follower_stop_share_no_brake: plain(&stop_nb),
        first_follower_stop_share_no_brake_interval: stop_nb,
        response_delay_s: response,
        responses,
        no_response: total - responses,
        min_gap_m: min_gap,
        min_time_gap_s: min_time_gap,
        peak_decel: peak,
        implausible_decel_share: implausible,
        speed_drop,
        speed_drop_no_brake: speed_drop_nb,
        logged_speed_drop: logged,
        wave_speed_kmh: wave,
        wave_speed_median_kmh: wave_median,
        wave_rollouts: per.iter().map(|s| s.wave_rollouts).sum(),
        realism_non_platoon: realism,
        realism_non_platoon_no_brake: realism_nb,
        jam_gap_m: jam_gap,
        realism_unscored: runs.iter().filter(|r| r.realism_error.is_some()).count(),
        realism_note: runs.iter().find_map(|r| {
            r.realism_error
                .as_ref()
                .map(|e| format!("scenario {}: {e}", r.platoon.scenario_id))
        }),
        speed_profile: profile(runs, cfg.leader),
        per_scenario: per,
    }
}

/// `0.04 [0.00, 0.10]` (`digits` decimals), or `n/a`.
pub fn interval_cell(iv: Option<Interval>, digits: usize) -> String {
    iv.map_or("n/a".into(), |i| {
        format!("{:.d$} [{:.d$}, {:.d$}]", i.mean, i.lo, i.hi, d = digits)
    })
}

impl WhatifReport {
    pub fn new(cfg: &WhatifConfig, selection: &Selection, methods: Vec<MethodReport>) -> Self {
        WhatifReport {
            config: cfg.clone(),
            rule: cfg.rule.describe(cfg.leader),
            scanned: selection.scanned,
            eligible: selection.eligible,
            scenes: selection.scenes.iter().map(|s| s.platoon.clone()).collect(),
            methods,
        }
    }

    /// The method's row by name.
    pub fn method(&self, name: &str) -> Option<&MethodReport> {
        self.methods.iter().find(|m| m.method == name)
    }

    /// Settings line and the two tables (first follower; platoon and realism), markdown.
    pub fn to_markdown(&self) -> String {
        let c = &self.config;
        let mut s = String::new();
        let mode = match c.leader {
            LeaderMode::Brake => format!(
                "leader brakes at {} m/s² from {:.1} s after the current step",
                c.decel,
                c.brake_delay_steps as f64 * DT
            ),
            LeaderMode::Log => "leader drives its logged future".to_string(),
        };
        let used = self.scenes.iter().map(|p| p.horizon_steps).max();
        let horizon = match used {
            Some(h) if h != c.horizon_steps => format!(
                "{:.1} s (capped to the log; {:.1} s asked)",
                h as f64 * DT,
                c.horizon_steps as f64 * DT
            ),
            _ => format!("{:.1} s", c.horizon_steps as f64 * DT),
        };
        let _ = writeln!(
            s,
            "What-if braking: {mode}; {} scenarios (of {} with a leader among {} read), {} \
             rollouts each, horizon {horizon}, seed {}. Means over scenarios with 95 % \
             bootstrap intervals; \"no brake\": the same policy, scenes and seeds without the \
             override.\n",
            self.scenes.len(),
            self.eligible,
            self.scanned,
            c.rollouts,
            c.seed
        );
        let _ = writeln!(
            s,
            "| method | scen. | rollouts | F1 collision | F1 collision (no brake) | F1 stop share \
             | response delay s (n / none) | min gap m | min time gap s | F1 peak decel m/s² \
             | followers > 9 m/s² |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        for m in &self.methods {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} ({} / {}) | {} | {} | {} | {} |",
                m.method,
                m.scenarios,
                m.rollouts,
                interval_cell(m.first_follower_collision_rate_interval, 2),
                interval_cell(m.first_follower_collision_rate_no_brake_interval, 2),
                interval_cell(m.first_follower_stop_share_interval, 2),
                interval_cell(m.response_delay_s, 2),
                m.responses,
                m.no_response,
                interval_cell(m.min_gap_m, 1),
                interval_cell(m.min_time_gap_s, 2),
                interval_cell(m.peak_decel, 1),
                interval_cell(m.implausible_decel_share, 2),
            );
        }
        let log = c.leader == LeaderMode::Log;
        let nf = c.rule.max_followers;
        let mut head = String::from("\n| method |");
        let mut rule = String::from("|---|");
        for i in 1..=nf {
            let _ = write!(head, " F{i} drop m/s | F{i} drop (no brake) |");
            rule.push_str("---|---|");
            if log {
                let _ = write!(head, " F{i} drop (log) |");
                rule.push_str("---|");
            }
        }
        head.push_str(
            " wave km/h, median (rollouts) | wave km/h, mean | jam gap m | realism non-platoon | realism (no brake) |",
        );
        rule.push_str("---|---|---|---|---|");
        let _ = writeln!(s, "{head}\n{rule}");
        for m in &self.methods {
            let mut row = format!("| {} |", m.method);
            for i in 0..nf {
                let _ = write!(
                    row,
                    " {} | {} |",
                    interval_cell(m.speed_drop.get(i).copied().flatten(), 1),
                    interval_cell(m.speed_drop_no_brake.get(i).copied().flatten(), 1)
                );
                if log {
                    let _ = write!(
                        row,
                        " {} |",
                        interval_cell(m.logged_speed_drop.get(i).copied().flatten(), 1)
                    );
                }
            }
            let _ = write!(
                row,
                " {} ({}) | {} | {} | {} | {} |",
                interval_cell(m.wave_speed_median_kmh, 1),
                m.wave_rollouts,
                interval_cell(m.wave_speed_kmh, 1),
                interval_cell(m.jam_gap_m, 1),
                interval_cell(m.realism_non_platoon, 3),
                interval_cell(m.realism_non_platoon_no_brake, 3)
            );
            let _ = writeln!(s, "{row}");
        }
        for m in &self.methods {
            if let Some(note) = &m.realism_note {
                let _ = writeln!(
                    s,
                    "\n{}: realism not scored in {} scenario(s) ({note}).",
                    m.method, m.realism_unscored
                );
            }
        }
        let _ = writeln!(s, "\nLeader rule: {}.", self.rule);
        s
    }
}
