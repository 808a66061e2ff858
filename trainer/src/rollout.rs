//! `stopgo rollout --policy cv|idm[:PARAMS.json]|smart:DIR|log|log-via-vocab:VOCAB|ngram:FILE
//! --data DIR|FILE --out submission.binproto`

use crate::progress;
use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use stopgo_core::io;
use stopgo_core::policy::{Policy, PolicyRegistry};
use stopgo_core::rollout::{self, RolloutConfig, SubmissionWriter};
use stopgo_core::submission::SubmissionMeta;

/// Simulate every agent valid at the current step of each scenario (WOSAC rules: 32 rollouts
/// × 80 steps at 0.1 s) and write a submission.
///
/// Output by file name: `*.binproto` is a SimAgentsChallengeSubmission (split into
/// `NAME.binproto-00000-of-0000N` shards past 1.5 GB); `*.tfrecord` holds one ScenarioRollouts
/// per record.
#[derive(clap::Args)]
pub struct Args {
    /// Policy: `cv` (constant speed), `idm` (SUMO default IDM parameters),
    /// `idm:PARAMS.json` (parameters written by `stopgo calibrate idm`) or `smart:MODEL_DIR`
    /// (a model of `stopgo train`, e.g. RUN/model, or an export; it samples as the model
    /// stores it, `stopgo export --sampling`, else top-5 at temperature 1;
    /// `smart:DIR@top_k=8,top_p=0.95,temperature=0.9` replaces the settings given, and those
    /// not given keep the model's values). Reference
    /// rows: `log` (log replay, the metric's ceiling), `log-via-vocab:VOCAB.json` (the logged
    /// future tokenized and decoded back: the tokenizer's ceiling) and `ngram:FILE` (a token
    /// trigram of `stopgo vocab ngram`).
    #[arg(long, default_value = "idm")]
    policy: String,
    /// Scenario TFRecord files (plain or .gz) or directories of them.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Output file: `.binproto` or `.tfrecord`.
    #[arg(long)]
    out: PathBuf,
    /// Rollouts per scenario (WOSAC requires 32).
    #[arg(long, default_value_t = rollout::DEFAULT_ROLLOUTS)]
    rollouts: usize,
    /// Simulated steps per rollout (WOSAC requires 80).
    #[arg(long, default_value_t = rollout::DEFAULT_STEPS)]
    steps: usize,
    /// Base seed; rollout i uses a seed derived from (seed, i).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Stop after this many scenarios.
    #[arg(long)]
    max_scenarios: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Core's policies and SMART, by name.
pub fn policy_registry() -> PolicyRegistry {
    let mut r = PolicyRegistry::builtin();
    r.register(stopgo_model::policy::registry_entry());
    r
}

/// Maps a policy spec (`NAME` or `NAME:ARGUMENT`) to a policy through [`policy_registry`].
pub fn policy_from_spec(spec: &str) -> Result<Box<dyn Policy>> {
    Ok(policy_registry().build(spec)?)
}

pub fn run(args: Args) -> Result<()> {
    for (name, v, max) in [
        ("--rollouts", args.rollouts, rollout::MAX_ROLLOUTS),
        ("--steps", args.steps, rollout::MAX_STEPS),
    ] {
        if v == 0 || v > max {
            bail!("{name} {v} is outside 1..={max}");
        }
    }
    if args.rollouts != rollout::DEFAULT_ROLLOUTS || args.steps != rollout::DEFAULT_STEPS {
        eprintln!(
            "note: WOSAC requires {} rollouts × {} steps; this output will not validate",
            rollout::DEFAULT_ROLLOUTS,
            rollout::DEFAULT_STEPS
        );
    }
    let policy = policy_from_spec(&args.policy)?;
    let files = io::scenario_files(&args.data)?;
    let cfg = RolloutConfig {
        rollouts: args.rollouts,
        steps: args.steps,
        seed: args.seed,
    };
    let meta = SubmissionMeta::for_method(&policy.name(), 0);
    let mut writer = SubmissionWriter::create(&args.out, &meta)?;
    let total: u64 = files
        .iter()
        .map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0))
        .sum();
    let bar = progress::bytes(total, "rollouts");
    if args.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let (mut done_bytes, mut agents, mut scenarios) = (0u64, 0usize, 0usize);
    'files: for f in &files {
        let (reader, counter) = io::open_scenarios(f)?;
        for sc in reader {
            if args.max_scenarios.is_some_and(|m| scenarios >= m) {
                break 'files;
            }
            let sc = sc?;
            let r = rollout::run(policy.as_ref(), &sc, &cfg)
                .with_context(|| format!("rolling out scenario {}", sc.id))?;
            agents += r.agents.len();
            writer.push(&r.to_scenario_rollouts())?;
            scenarios += 1;
            bar.set_position(done_bytes + counter.get());
            bar.set_message(format!("{scenarios} scen."));
        }
        done_bytes += std::fs::metadata(f).map(|m| m.len()).unwrap_or(0);
        bar.set_position(done_bytes);
    }
    bar.finish_and_clear();
    let written = writer.finish()?;
    println!(
        "{}: {scenarios} scenarios, {agents} sim agents, {} rollouts × {} steps each",
        policy.name(),
        cfg.rollouts,
        cfg.steps
    );
    for w in written {
        println!("wrote {}", w.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policy_specs_parse_or_explain() {
        assert_eq!(policy_from_spec("cv").unwrap().name(), "constant_speed");
        assert_eq!(policy_from_spec("idm").unwrap().name(), "idm");
        let e = policy_from_spec("smart").err().unwrap().to_string();
        assert!(e.contains("needs a model directory"), "{e}");
        let e = policy_from_spec("sumo").err().unwrap().to_string();
        assert!(
            e.contains("unknown policy") && e.contains("smart:MODEL_DIR"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            policy_from_spec("idm:/no/such/params.json").err().unwrap()
        );
        assert!(e.contains("/no/such/params.json"), "{e}");
        assert!(policy_from_spec("cv:x").is_err());
        assert_eq!(policy_from_spec("log").unwrap().name(), "log_replay");
        assert!(policy_from_spec("log:x").is_err());
        for spec in ["ngram", "log-via-vocab"] {
            let e = policy_from_spec(spec).err().unwrap().to_string();
            assert!(e.contains(&format!("{spec}:")), "{e}");
        }
        let e = format!(
            "{:#}",
            policy_from_spec("ngram:/no/such.json").err().unwrap()
        );
        assert!(e.contains("/no/such.json"), "{e}");
    }
}
