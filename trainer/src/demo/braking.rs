//! The what-if braking stage: `stopgo whatif` on the clean test split, every method labelled
//! as in Table 2.

use anyhow::{Context, Result};
use std::path::Path;
use stopgo_core::metrics::bootstrap::Interval;
use stopgo_core::whatif::{
    self, LeaderMode, MethodReport, WhatifConfig, WhatifError, WhatifReport,
};

/// The benchmark's settings in the demo: the library defaults with `scenarios` and `seed`.
pub(crate) fn whatif_config(scenarios: usize, seed: u64) -> WhatifConfig {
    WhatifConfig {
        scenarios,
        seed,
        ..WhatifConfig::default()
    }
}

/// Runs the what-if braking benchmark on the `test*` shards of `data_dir` for `methods`
/// (label, policy spec), names each row by its label and writes `whatif.md`, `whatif.json`
/// and `whatif.png` into `out`. `None`, with a notice, when no test scenario has a leader.
pub(crate) fn whatif_stage(
    data_dir: &Path,
    methods: &[(String, String)],
    cfg: &WhatifConfig,
    out: &Path,
    quiet: bool,
) -> Result<Option<WhatifReport>> {
    let files = crate::whatif::scenario_files(data_dir)?;
    let selection = match whatif::select_scenes(crate::whatif::read_all(&files), cfg) {
        Ok(s) => s,
        Err(e @ WhatifError::EmptySelection { .. }) => {
            eprintln!("notice: {e}: the what-if braking benchmark is left out");
            return Ok(None);
        }
        Err(e) => return Err(e).context("selecting the what-if scenes"),
    };
    if !quiet {
        eprintln!(
            "   {} scenes ({} of {} test scenarios have a leader), {} methods",
            selection.scenes.len(),
            selection.eligible,
            selection.scanned,
            methods.len()
        );
    }
    let policies = methods
        .iter()
        .map(|(label, spec)| {
            let p = crate::rollout::policy_from_spec(spec)
                .with_context(|| format!("{label}: policy {spec}"))?;
            Ok((spec.clone(), p))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut report = crate::whatif::evaluate(&policies, &selection, cfg, quiet)?;
    for (m, (label, _)) in report.methods.iter_mut().zip(methods) {
        m.method = label.clone();
    }
    crate::whatif::write_outputs(&report, out)?;
    Ok(Some(report))
}

/// `0.04 [0.00, 0.10]`, or the bare mean without an interval.
fn share(mean: f64, iv: Option<Interval>) -> String {
    match iv {
        Some(i) => format!("{mean:.2} [{:.2}, {:.2}]", i.lo, i.hi),
        None => format!("{mean:.2}"),
    }
}

/// One method's first-follower collision rate and stop share, in words.
pub(crate) fn first_follower_line(m: &MethodReport) -> String {
    format!(
        "{}: first-follower collision rate {}, stop share {}",
        m.method,
        share(
            m.first_follower_collision_rate,
            m.first_follower_collision_rate_interval
        ),
        share(
            m.first_follower_stop_share,
            m.first_follower_stop_share_interval
        )
    )
}

/// What the leader does in `report`, for a heading.
pub(crate) fn leader_words(report: &WhatifReport) -> String {
    match report.config.leader {
        LeaderMode::Brake => format!(
            "the leader brakes to a stop at {} m/s²",
            report.config.decel
        ),
        LeaderMode::Log => "the leader drives its logged future".into(),
    }
}
