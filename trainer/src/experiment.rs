//! One experiment run, shared by `stopgo demo` and `stopgo sweep`: where it writes, which data
//! and noise, the seed, and the sizes derived from the budget ([`Plan`]). Losses travel as the
//! model crate's typed [`Loss`]. Its data folder (prepared, with the record of how) and the
//! training of its models live in the submodules.

mod data;
mod training;

pub(crate) use data::{data_is_current, prepare_data, record_data_key, split_files};
pub(crate) use training::{train, train_in_processes};

use crate::train::DEFAULT_BATCH_SIZE;
use anyhow::{Result, bail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use stopgo_model::loss::{LOSSES, Loss};

/// The settings of one run into one output folder.
#[derive(Debug, Clone)]
pub(crate) struct Experiment {
    pub out: PathBuf,
    /// User data (directories or files); empty for the built-in synthetic set.
    pub data: Vec<PathBuf>,
    /// Noise preset of the built-in train/val splits.
    pub noise: String,
    pub seed: u64,
    /// Rollouts per scenario.
    pub rollouts: usize,
    pub quiet: bool,
    pub plan: Plan,
}

impl Experiment {
    /// Where the run's data shards go.
    pub fn data_dir(&self) -> PathBuf {
        self.out.join("data")
    }

    /// Where the model of `loss` at SMART size `config` is trained.
    pub fn model_dir(&self, loss: Loss, config: &str) -> PathBuf {
        self.out
            .join("models")
            .join(format!("{}-{config}", loss.name()))
    }
}

/// The clap value parser of `--loss`/`--losses`: the names of [`LOSSES`], each explained in
/// `--help`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LossParser;

impl clap::builder::TypedValueParser for LossParser {
    type Value = Loss;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<Loss, clap::Error> {
        let name = value.to_string_lossy();
        parse_loss(&name).map_err(|e| {
            let arg = arg.map_or_else(|| "--loss".to_string(), |a| a.to_string());
            clap::Error::raw(
                clap::error::ErrorKind::InvalidValue,
                format!("invalid value '{name}' for '{arg}': {e}\n"),
            )
            .with_cmd(cmd)
        })
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(LOSSES.iter().map(|e| {
            clap::builder::PossibleValue::new(e.name).help(e.about)
        })))
    }
}

/// A `--loss`/`--losses` word as a [`Loss`].
pub(crate) fn parse_loss(name: &str) -> Result<Loss, String> {
    Loss::parse(name).ok_or_else(|| format!("unknown loss {name:?} ({})", Loss::names(", ")))
}

/// Every loss name, comma separated: the default of `--losses`.
pub(crate) fn all_losses() -> &'static str {
    static ALL: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| Loss::names(","));
    ALL.as_str()
}

/// Table label of a SMART model trained with `loss`.
pub(crate) fn smart_label(loss: Loss) -> String {
    format!("SMART ({})", loss.label())
}

/// Whether `dir` holds a finished model of this loss, config and step budget.
pub(crate) fn trained_already(dir: &Path, loss: Loss, plan: &Plan) -> bool {
    let path = dir.join("model").join(stopgo_model::bundle::CONFIG_FILE);
    let Ok(bytes) = std::fs::read(&path) else {
        return false;
    };
    let Ok(meta) = stopgo_model::bundle::parse_meta(&bytes, &path) else {
        return false;
    };
    Loss::parse(&meta.loss) == Some(loss)
        && meta.model.name == plan.config
        && plan.train_steps == Some(meta.steps)
}

/// Sizes derived from the budget.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Plan {
    pub(crate) synth_hours: f64,
    pub(crate) train_steps: Option<u64>,
    pub(crate) train_scenarios: Option<usize>,
    pub(crate) epochs: usize,
    pub(crate) eval_scenarios: Option<usize>,
    pub(crate) config: String,
}

impl Plan {
    pub(crate) fn new(budget: f64, full: bool, config: Option<&str>) -> Result<Self> {
        if !(budget.is_finite() && budget > 0.0) {
            bail!("--budget must be a positive number, got {budget}");
        }
        let b = budget;
        Ok(if full {
            Plan {
                synth_hours: 10.0 * b,
                train_steps: None,
                train_scenarios: None,
                epochs: 32,
                eval_scenarios: None,
                config: config.unwrap_or("paper").to_string(),
            }
        } else {
            Plan {
                // at least half an hour: three cycles of ten 60 s blocks, so three test blocks
                synth_hours: b.clamp(0.5, 100.0),
                // 2,400 scenes per loss in batches of 2: flex trains nano at ≈ 1.9 scenes/s per
                // process, two losses at once (`--train-jobs 2`): ≈ 42 min for four losses
                train_steps: Some(((2400.0 * b / DEFAULT_BATCH_SIZE as f64).round() as u64).max(4)),
                train_scenarios: Some(((3000.0 * b).round() as usize).max(8)),
                epochs: 32,
                // a seeded sample over the whole test split (48 at budget 1)
                eval_scenarios: Some(((48.0 * b).round() as usize).max(2)),
                config: config.unwrap_or("nano").to_string(),
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_scales_the_plan() {
        let p1 = Plan::new(1.0, false, None).unwrap();
        let p2 = Plan::new(0.1, false, None).unwrap();
        assert!(p2.train_steps < p1.train_steps && p2.synth_hours < p1.synth_hours);
        assert_eq!(p1.eval_scenarios, Some(48));
        assert_eq!(p1.train_steps, Some(1200));
        assert!(Plan::new(f64::NAN, false, None).is_err());
        assert_eq!(Plan::new(1.0, true, None).unwrap().config, "paper");
        assert_eq!(Plan::new(1.0, true, Some("nano")).unwrap().config, "nano");
    }

    #[test]
    fn losses_parse_to_their_labels() {
        let labels: Vec<String> = all_losses()
            .split(',')
            .map(|n| smart_label(parse_loss(n).unwrap()))
            .collect();
        assert_eq!(labels[1], "SMART (CE + label smoothing)");
        assert_eq!(labels.len(), 4);
        let e = parse_loss("mse").unwrap_err();
        assert!(e.contains("ce, ls, focal, sce"), "{e}");
        // --loss and --losses take the table's names, and --help explains each
        let crate::Command::Train(a) =
            crate::parse_words(&["train", "--data", "d", "--out", "o", "--loss", "focal"])
        else {
            unreachable!()
        };
        assert_eq!(a.loss, Loss::parse("focal"));
        let Err(e) =
            crate::try_parse_words(&["train", "--data", "d", "--out", "o", "--loss", "mse"])
        else {
            panic!("--loss mse parsed")
        };
        let e = e.to_string();
        assert!(
            e.contains("'mse'") && e.contains("ce, ls, focal, sce"),
            "{e}"
        );
        // (the help is wrapped to the terminal: compare word by word)
        let words = |t: &str| t.split_whitespace().collect::<Vec<_>>().join(" ");
        let help = words(&crate::help_of(&["train"]));
        for l in LOSSES {
            assert!(
                help.contains(&format!("- {}: {}", l.name, words(l.about))),
                "{help}"
            );
        }
    }
}
