//! The what-if braking benchmark: in each of a seeded sample of scenarios one vehicle with a
//! platoon behind it (the rule in [`select`]) brakes hard while a policy drives everyone else,
//! and the report says how the platoon copes (collisions, stops, response delay, gaps, peak
//! decelerations, speed drops, the upstream wave) and how realistic the traffic outside the
//! platoon stays, with 95 % bootstrap intervals over scenarios.
//!
//! * **Brake mode** ([`LeaderMode::Brake`], the default): the leader brakes at
//!   [`WhatifConfig::decel`] from 1 s after the current step until it stops
//!   ([`crate::policy::whatif::Braking`]).
//! * **Log mode** ([`LeaderMode::Log`]): the leader drives exactly its logged future
//!   ([`crate::policy::whatif::LogLeader`]), in scenes where its logged speed drops by ≥ 4 m/s;
//!   the event starts when its logged speed is 1 m/s below its current speed, and the logged
//!   followers' speed drops are reported beside the policy's.
//!
//! Every policy also runs the same scenes and seeds without the override: the "no brake"
//! columns. Rollout `i` of every scene and policy uses [`crate::rollout::rollout_seed`]`(seed,
//! i)`. Per scenario a value is the mean over its rollouts; intervals are percentile
//! bootstraps ([`crate::metrics::bootstrap::bootstrap_mean`]) of those scenario values.
//! Definitions of the per-rollout measurements are in [`measure`].
//!
//! **Use**: [`select_scenes`] (scenarios → the sampled [`Selection`]), then
//! [`evaluate_policy`] per policy (→ its [`MethodReport`]) and [`WhatifReport::new`], or
//! [`run`] for several policies at once; the report serialises with serde (JSON) and renders
//! with [`WhatifReport::to_markdown`].
//!
//! **Realism outside the platoon**: the WOSAC 2025 realism meta-metric of a copy of the
//! scenario whose evaluated objects are the simulated agents that are neither the leader nor a
//! follower (no SDC; `tracks_to_predict` = those agents), cut to the rollout horizon; only
//! when the horizon lies within the log (no log to compare with beyond it) and such agents
//! exist. A scene the metrics cannot score (e.g. a map without road edges) has no value; the
//! report counts such scenes and names the first reason.

pub mod measure;
mod report;
pub mod select;
#[cfg(test)]
mod tests;

pub use measure::{Kinematics, RolloutMeasure, SceneFrame};
pub use report::{CurveKind, MethodReport, ScenarioSummary, SpeedCurve, WhatifReport};
pub use select::{Platoon, SelectionRule, platoon_of, select_leader};

use crate::error::Error;
use crate::metrics::{MetricsConfig, score_scenario};
use crate::policy::whatif::{Braking, HardBrake, LogLeader};
use crate::policy::{Policy, Pose};
use crate::rollout::{MAX_ROLLOUTS, Rollouts, rollout_batch, rollout_seed};
use crate::scenario::{Difficulty, RequiredPrediction, Scenario};
use serde::{Deserialize, Serialize};

/// Shortest horizon, steps (2 s): the event plus at least a second after it.
pub const MIN_HORIZON_STEPS: usize = 20;
/// Longest horizon, steps (60 s).
pub const MAX_HORIZON_STEPS: usize = 600;
/// Largest deceleration accepted, m/s².
pub const MAX_DECEL: f64 = 20.0;

/// What the leader does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LeaderMode {
    /// Brakes hard 1 s after the current step until it stops.
    Brake,
    /// Drives exactly its logged future.
    Log,
}

/// The benchmark's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WhatifConfig {
    /// Scenarios sampled (among those with a leader).
    pub scenarios: usize,
    /// Rollouts per scenario and policy (each with and without the brake).
    pub rollouts: usize,
    /// Simulated steps (10 Hz); in log mode capped to the log's future.
    pub horizon_steps: usize,
    /// Brake deceleration, m/s².
    pub decel: f64,
    pub leader: LeaderMode,
    pub seed: u64,
    /// Brake mode: steps after the current one at which the leader starts braking.
    pub brake_delay_steps: usize,
    /// Use only this scenario.
    pub scenario_id: Option<String>,
    /// Force this leader (needs `scenario_id`).
    pub leader_id: Option<i32>,
    pub rule: SelectionRule,
    /// Bootstrap resamples.
    pub resamples: usize,
    /// Score WOSAC realism outside the platoon.
    pub realism: bool,
}

impl Default for WhatifConfig {
    fn default() -> Self {
        WhatifConfig {
            scenarios: 24,
            rollouts: 16,
            horizon_steps: 80,
            decel: 6.0,
            leader: LeaderMode::Brake,
            seed: 7,
            brake_delay_steps: 10,
            scenario_id: None,
            leader_id: None,
            rule: SelectionRule::default(),
            resamples: crate::metrics::bootstrap::DEFAULT_RESAMPLES,
            realism: true,
        }
    }
}

impl WhatifConfig {
    /// Every setting within its range, or a [`WhatifError::Config`] naming it.
    pub fn validate(&self) -> Result<(), WhatifError> {
        let bad = |field: &'static str, value: String, expected: String| {
            Err(WhatifError::Config {
                field,
                value,
                expected,
            })
        };
        if !(self.decel.is_finite() && self.decel > 0.0 && self.decel <= MAX_DECEL) {
            return bad(
                "decel",
                self.decel.to_string(),
                format!("a deceleration in (0, {MAX_DECEL}] m/s²"),
            );
        }
        if !(1..=MAX_ROLLOUTS).contains(&self.rollouts) {
            return bad(
                "rollouts",
                self.rollouts.to_string(),
                format!("1..={MAX_ROLLOUTS}"),
            );
        }
        if !(MIN_HORIZON_STEPS..=MAX_HORIZON_STEPS).contains(&self.horizon_steps) {
            return bad(
                "horizon",
                format!("{} steps", self.horizon_steps),
                format!(
                    "{}-{} s ({MIN_HORIZON_STEPS}..={MAX_HORIZON_STEPS} steps)",
                    MIN_HORIZON_STEPS / 10,
                    MAX_HORIZON_STEPS / 10
                ),
            );
        }
        if self.brake_delay_steps == 0 || self.brake_delay_steps + 10 > self.horizon_steps {
            return bad(
                "brake delay",
                format!("{} steps", self.brake_delay_steps),
                format!(
                    "1..={} steps (at least 1 s of horizon after the brake)",
                    self.horizon_steps - 10
                ),
            );
        }
        if self.scenarios == 0 {
            return bad("scenarios", "0".into(), "at least 1".into());
        }
        if self.resamples == 0 {
            return bad("resamples", "0".into(), "at least 1".into());
        }
        if self.leader_id.is_some() && self.scenario_id.is_none() {
            return bad(
                "leader id",
                self.leader_id.map_or_else(String::new, |l| l.to_string()),
                "a scenario id beside it (--scenario-id)".into(),
            );
        }
        Ok(())
    }
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum WhatifError {
    #[error("invalid what-if {field} {value}: expected {expected}")]
    Config {
        field: &'static str,
        value: String,
        expected: String,
    },
    #[error("scenario {scenario} has no suitable leader ({rule})")]
    NoLeader { scenario: String, rule: String },
    #[error("no scenario of the {scanned} read has a suitable leader ({rule})")]
    EmptySelection { scanned: usize, rule: String },
    #[error("scenario {scenario}: object {id} cannot lead the what-if: {reason}")]
    BadLeader {
        scenario: String,
        id: i32,
        reason: String,
    },
    #[error("scenario {id:?} is not among the {scanned} scenarios read")]
    ScenarioNotFound { id: String, scanned: usize },
    #[error(transparent)]
    Core(#[from] Error),
}

/// A scenario and its platoon.
#[derive(Debug, Clone)]
pub struct WhatifScene {
    pub scenario: Scenario,
    pub platoon: Platoon,
}

/// The sampled scenes and how many scenarios were read and had a leader.
#[derive(Debug, Clone)]
pub struct Selection {
    pub scenes: Vec<WhatifScene>,
    pub scanned: usize,
    pub eligible: usize,
}

/// Stream key of the scenario sample.
const SAMPLE_KEY: u64 = 0x5341_4d50; // "SAMP"

/// The scenes to run: with `cfg.scenario_id` that scenario (its leader forced by
/// `cfg.leader_id` or drawn by the rule), else a seeded uniform sample of `cfg.scenarios`
/// among the scenarios with a leader (reservoir sampling keyed by
/// `rng::nth_seed(seed ^ SAMPLE_KEY, i)`, kept in reading order). Reads `scenarios` once.
pub fn select_scenes(
    scenarios: impl IntoIterator<Item = Result<Scenario, Error>>,
    cfg: &WhatifConfig,
) -> Result<Selection, WhatifError> {
    cfg.validate()?;
    let mut scanned = 0usize;
    if let Some(id) = &cfg.scenario_id {
        for s in scenarios {
            let s = s?;
            scanned += 1;
            if &s.id == id {
                let platoon = match cfg.leader_id {
                    Some(l) => platoon_of(&s, l, cfg)?,
                    None => select_leader(&s, cfg)?,
                };
                return Ok(Selection {
                    scenes: vec![WhatifScene {
                        scenario: s,
                        platoon,
                    }],
                    scanned,
                    eligible: 1,
                });
            }
        }
        return Err(WhatifError::ScenarioNotFound {
            id: id.clone(),
            scanned,
        });
    }
    let n = cfg.scenarios;
    let mut kept: Vec<(usize, WhatifScene)> = Vec::with_capacity(n);
    let mut eligible = 0usize;
    for s in scenarios {
        let s = s?;
        scanned += 1;
        let Ok(platoon) = select_leader(&s, cfg) else {
            continue;
        };
        let i = eligible;
        eligible += 1;
        let scene = WhatifScene {
            scenario: s,
            platoon,
        };
        if kept.len() < n {
            kept.push((i, scene));
        } else {
            let j =
                (crate::rng::nth_seed(cfg.seed ^ SAMPLE_KEY, i as u64) % (i as u64 + 1)) as usize;
            if j < n {
                kept[j] = (i, scene);
            }
        }
    }
    if kept.is_empty() {
        return Err(WhatifError::EmptySelection {
            scanned,
            rule: cfg.rule.describe(cfg.leader),
        });
    }
    kept.sort_by_key(|(i, _)| *i);
    Ok(Selection {
        scenes: kept.into_iter().map(|(_, s)| s).collect(),
        scanned,
        eligible,
    })
}

/// Runs `policy` on every scene, with and without the override, and aggregates
/// ([`MethodReport`]).
pub fn evaluate_policy(
    policy: &dyn Policy,
    scenes: &[WhatifScene],
    cfg: &WhatifConfig,
) -> Result<MethodReport, WhatifError> {
    evaluate_policy_with_progress(policy, scenes, cfg, &|| {})
}

/// [`evaluate_policy`], calling `done` after each scene (from any thread). Scenes run in
/// parallel (rayon, with the `parallel` feature), each scene's rollouts in batches of the
/// policy's preferred size; every scene's result depends on its own seeds only.
pub fn evaluate_policy_with_progress(
    policy: &dyn Policy,
    scenes: &[WhatifScene],
    cfg: &WhatifConfig,
    done: &(dyn Fn() + Sync),
) -> Result<MethodReport, WhatifError> {
    cfg.validate()?;
    if scenes.is_empty() {
        return Err(WhatifError::EmptySelection {
            scanned: 0,
            rule: cfg.rule.describe(cfg.leader),
        });
    }
    let one = |scene: &WhatifScene| {
        let r = run_scene(policy, scene, cfg);
        done();
        r
    };
    #[cfg(feature = "parallel")]
    let outcomes: Vec<SceneRun> = {
        use rayon::prelude::*;
        scenes.par_iter().map(one).collect::<Result<_, _>>()?
    };
    #[cfg(not(feature = "parallel"))]
    let outcomes: Vec<SceneRun> = scenes.iter().map(one).collect::<Result<_, _>>()?;
    Ok(report::method_report(policy.name(), cfg, &outcomes))
}

/// Every policy on the selection: the whole report.
pub fn run(
    policies: &[&dyn Policy],
    selection: &Selection,
    cfg: &WhatifConfig,
) -> Result<WhatifReport, WhatifError> {
    let methods = policies
        .iter()
        .map(|p| evaluate_policy(*p, &selection.scenes, cfg))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(WhatifReport::new(cfg, selection, methods))
}

/// One scene's rollouts, measured.
#[derive(Debug, Clone)]
pub(crate) struct SceneRun {
    pub platoon: Platoon,
    pub with: Vec<RolloutMeasure>,
    pub without: Vec<RolloutMeasure>,
    /// Per follower: the log's own speed drop (log mode, where the log covers the horizon).
    pub logged_drops: Vec<Option<f64>>,
    /// Logged speeds of the members at steps `0..=H` (log mode; `None` where the log has gaps).
    pub logged_speeds: Vec<Option<Vec<f64>>>,
    pub realism: Option<f64>,
    pub realism_no_brake: Option<f64>,
    /// Why WOSAC could not score the scene, when it could not.
    pub realism_error: Option<String>,
}

/// Rollouts of `policy` on `scenario`, `seeds` in batches of the policy's preferred size.
fn rollouts(
    policy: &dyn Policy,
    scenario: &Scenario,
    agents: &[usize],
    seeds: &[u64],
    steps: usize,
) -> Result<Vec<Vec<Vec<Pose>>>, Error> {
    let batch = policy.preferred_batch().max(1);
    let mut out = Vec::with_capacity(seeds.len());
    for chunk in seeds.chunks(batch) {
        out.extend(rollout_batch(policy, scenario, agents, chunk, steps)?);
    }
    Ok(out)
}

fn run_scene(
    policy: &dyn Policy,
    scene: &WhatifScene,
    cfg: &WhatifConfig,
) -> Result<SceneRun, WhatifError> {
    let (sc, p) = (&scene.scenario, &scene.platoon);
    let agents = sc.sim_agent_indices();
    let frame = SceneFrame::new(sc, &agents, p)?;
    let h = p.horizon_steps;
    let seeds: Vec<u64> = (0..cfg.rollouts)
        .map(|i| rollout_seed(cfg.seed, i))
        .collect();
    let with = match cfg.leader {
        LeaderMode::Brake => {
            let braking = Braking {
                inner: policy,
                brake: HardBrake {
                    object_id: p.leader_id,
                    from_step: sc.current_index + cfg.brake_delay_steps,
                    decel: cfg.decel,
                    hold_steps: 0,
                },
            };
            rollouts(&braking, sc, &agents, &seeds, h)?
        }
        LeaderMode::Log => {
            let log = LogLeader {
                inner: policy,
                object_id: p.leader_id,
            };
            rollouts(&log, sc, &agents, &seeds, h)?
        }
    };
    let without = rollouts(policy, sc, &agents, &seeds, h)?;
    let (mut realism, mut realism_no_brake, mut realism_error) = (None, None, None);
    if cfg.realism
        && let Some(cut) = realism_scenario(sc, p, h)
    {
        let config = MetricsConfig::challenge_2025();
        let score = |poses: &[Vec<Vec<Pose>>]| -> Result<f64, Error> {
            let r = Rollouts {
                scenario_id: sc.id.clone(),
                object_ids: agents.iter().map(|&a| sc.tracks[a].id).collect(),
                agents: agents.clone(),
                poses: poses.to_vec(),
            };
            Ok(f64::from(
                score_scenario(&cut, &r.to_scenario_rollouts(), &config)?.metametric,
            ))
        };
        // a scene WOSAC cannot score (a map without road edges) has no realism value; the
        // report counts and names it instead of failing the benchmark
        match score(&with).and_then(|a| Ok((a, score(&without)?))) {
            Ok((a, b)) => (realism, realism_no_brake) = (Some(a), Some(b)),
            Err(e) => realism_error = Some(e.to_string()),
        }
    }
    let (mut logged_drops, mut logged_speeds) = (Vec::new(), Vec::new());
    if cfg.leader == LeaderMode::Log {
        for (m, track) in p.members().into_iter().enumerate() {
            let t = &sc.tracks[track];
            let future: Option<Vec<Pose>> = (1..=h)
                .map(|k| {
                    t.valid_state(sc.current_index + k).map(|s| Pose {
                        position: s.center,
                        heading: f64::from(s.heading),
                    })
                })
                .collect();
            let kin = future.map(|f| frame.kinematics(m, &f));
            if m > 0 {
                logged_drops.push(
                    kin.as_ref()
                        .map(|k| k.v[frame.event - 1] - k.min_speed_from(frame.event)),
                );
            }
            logged_speeds.push(kin.map(|k| k.v));
        }
    }
    Ok(SceneRun {
        platoon: p.clone(),
        with: with.iter().map(|r| frame.measure(r)).collect(),
        without: without.iter().map(|r| frame.measure(r)).collect(),
        logged_drops,
        logged_speeds,
        realism,
        realism_no_brake,
        realism_error,
    })
}

/// The copy of `scenario` that WOSAC scores for realism outside the platoon (module docs), or
/// `None` when the horizon passes the log or no agent is outside the platoon.
pub fn realism_scenario(
    scenario: &Scenario,
    platoon: &Platoon,
    horizon: usize,
) -> Option<Scenario> {
    let n = scenario.current_index + 1 + horizon;
    if n > scenario.num_steps() {
        return None;
    }
    let members = platoon.members();
    let others: Vec<usize> = scenario
        .sim_agent_indices()
        .into_iter()
        .filter(|i| !members.contains(i))
        .collect();
    if others.is_empty() {
        return None;
    }
    let mut s = scenario.clone();
    s.timestamps.truncate(n);
    for t in &mut s.tracks {
        t.states.truncate(n);
    }
    s.dynamic_map_states.truncate(n);
    s.sdc_track_index = None;
    s.objects_of_interest.clear();
    s.tracks_to_predict = others
        .into_iter()
        .map(|track_index| RequiredPrediction {
            track_index,
            difficulty: Difficulty::None,
        })
        .collect();
    Some(s)
}
