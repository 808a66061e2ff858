//! Next-token losses (docs/smart.md §5.1, §13), each masked: entries with mask 0 (invalid input or
//! target step, agents without a loss) contribute nothing; the reduction is the sum over masked
//! entries divided by their count.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};
use serde::{Deserialize, Serialize};

/// Which loss to train with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Loss {
    /// Plain cross-entropy.
    Ce,
    /// Cross-entropy with label smoothing ε (target (1−ε)·one-hot + ε/V).
    LabelSmoothing { epsilon: f32 },
    /// Focal loss −(1 − p_y)^γ · log p_y.
    Focal { gamma: f32 },
    /// Symmetric CE α·CE + β·RCE with RCE = −Σ_k p_k log q_k, q the one-hot target clamped to
    /// [η, 1] (so log 0 becomes log η), i.e. RCE = −log(η)·(1 − p_y).
    Symmetric { alpha: f32, beta: f32, eta: f32 },
}

/// What the command line, the tables and the defaults know of one loss. Adding a loss is a
/// [`Loss`] variant, its row in [`LOSSES`] and its arm in [`Loss::per_entry`], all in this file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossInfo {
    /// Command-line name (`--loss`, `--losses`, model folders, `config.json`).
    pub name: &'static str,
    /// Table label, as in "SMART (label)".
    pub label: &'static str,
    /// Label where space is short (plot ticks).
    pub short: &'static str,
    /// What it is, for `--help`.
    pub about: &'static str,
    /// The loss with the project's default parameters.
    pub default: Loss,
}

/// Every loss, in the order tables and default lists show them.
pub const LOSSES: [LossInfo; 4] = [
    LossInfo {
        name: "ce",
        label: "CE",
        short: "CE",
        about: "plain cross-entropy",
        default: Loss::Ce,
    },
    LossInfo {
        name: "ls",
        label: "CE + label smoothing",
        short: "LS",
        about: "cross-entropy with label smoothing ε 0.1",
        default: Loss::LabelSmoothing { epsilon: 0.1 },
    },
    LossInfo {
        name: "focal",
        label: "focal",
        short: "focal",
        about: "focal loss, γ 2",
        default: Loss::Focal { gamma: 2.0 },
    },
    LossInfo {
        name: "sce",
        label: "SCE",
        short: "SCE",
        about: "symmetric cross-entropy (α 1, β 0.13, η 0.0004)",
        default: Loss::Symmetric {
            alpha: 1.0,
            beta: 0.13,
            eta: 0.0004,
        },
    },
];

/// The loss a run trains with unless told otherwise.
pub const DEFAULT_LOSS: &str = "ls";

impl Default for Loss {
    /// [`DEFAULT_LOSS`] with its parameters.
    fn default() -> Self {
        Loss::parse(DEFAULT_LOSS).expect("the default loss has a row in LOSSES")
    }
}

impl Loss {
    /// A loss by its command-line name, with the project's defaults ([`LOSSES`]).
    pub fn parse(name: &str) -> Option<Self> {
        LOSSES.iter().find(|e| e.name == name).map(|e| e.default)
    }

    /// The row of this loss's kind in [`LOSSES`].
    pub fn info(&self) -> &'static LossInfo {
        let kind = std::mem::discriminant(self);
        LOSSES
            .iter()
            .find(|e| std::mem::discriminant(&e.default) == kind)
            .expect("every loss has a row in LOSSES")
    }

    pub fn name(&self) -> &'static str {
        self.info().name
    }

    /// Table label ("CE + label smoothing").
    pub fn label(&self) -> &'static str {
        self.info().label
    }

    /// Short label ("LS").
    pub fn short_label(&self) -> &'static str {
        self.info().short
    }

    /// Every loss with its default parameters.
    pub fn all() -> Vec<Loss> {
        LOSSES.iter().map(|e| e.default).collect()
    }

    /// The command-line names joined by `sep` ("ce,ls,focal,sce").
    pub fn names(sep: &str) -> String {
        LOSSES.iter().map(|e| e.name).collect::<Vec<_>>().join(sep)
    }

    /// Per-entry loss `[N]` of `logits` `[N, V]` against `targets` `[N]`.
    pub fn per_entry(&self, logits: Tensor<2>, targets: Tensor<1, Int>) -> Tensor<1> {
        let [n, v] = logits.dims();
        let lp = log_softmax(logits, 1);
        let nll = -lp.clone().gather(1, targets.reshape([n, 1])).reshape([n]);
        match *self {
            Loss::Ce => nll,
            Loss::LabelSmoothing { epsilon } => {
                let smooth = -lp.sum_dim(1).reshape([n]) / v as f64;
                nll * (1.0 - epsilon as f64) + smooth * epsilon as f64
            }
            Loss::Focal { gamma } => {
                let p = (-nll.clone()).exp();
                (-p + 1.0).powf_scalar(gamma as f64) * nll
            }
            Loss::Symmetric { alpha, beta, eta } => {
                let p = (-nll.clone()).exp();
                let rce = (-p + 1.0) * (-(eta as f64).ln());
                nll * alpha as f64 + rce * beta as f64
            }
        }
    }

    /// Masked mean loss (a scalar tensor `[1]`); `mask` `[N]` holds 0/1.
    pub fn masked_mean(
        &self,
        logits: Tensor<2>,
        targets: Tensor<1, Int>,
        mask: Tensor<1>,
    ) -> Tensor<1> {
        let count = mask.clone().sum().clamp_min(1.0);
        (self.per_entry(logits, targets) * mask).sum() / count
    }
}

/// Masked top-1 accuracy: (correct, counted).
pub fn token_accuracy(logits: Tensor<2>, targets: Tensor<1, Int>, mask: Tensor<1>) -> (f64, f64) {
    let n = logits.dims()[0];
    let pred = logits.argmax(1).reshape([n]);
    let hit = pred.equal(targets).float() * mask.clone();
    let correct: f64 = hit.sum().into_scalar_f64();
    let counted: f64 = mask.sum().into_scalar_f64();
    (correct, counted)
}

/// Reading a one-element tensor as f64.
pub trait ScalarExt {
    fn into_scalar_f64(self) -> f64;
}

impl ScalarExt for Tensor<1> {
    fn into_scalar_f64(self) -> f64 {
        self.into_data()
            .convert::<f64>()
            .try_to_vec::<f64>()
            .ok()
            .and_then(|v| v.first().copied())
            .unwrap_or(f64::NAN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    // Row 0: logits [0, ln 3, 0] → p = [0.2, 0.6, 0.2], target 1 (counted).
    // Row 1: anything, masked out.
    fn inputs() -> (Tensor<2>, Tensor<1, Int>, Tensor<1>) {
        let device = crate::backend::default_device().expect("a backend");
        let logits = Tensor::from_data(
            TensorData::new(vec![0.0f32, 3f32.ln(), 0.0, 5.0, -2.0, 1.0], [2, 3]),
            &device,
        );
        let t = Tensor::from_data(TensorData::new(vec![1i64, 1], [2]), &device);
        let m = Tensor::from_data(TensorData::new(vec![1.0f32, 0.0], [2]), &device);
        (logits, t, m)
    }

    fn value(l: Loss) -> f64 {
        let (x, t, m) = inputs();
        l.masked_mean(x, t, m).into_scalar_f64()
    }

    #[test]
    fn every_loss_has_one_row_and_round_trips_its_name() {
        for e in LOSSES {
            let l = Loss::parse(e.name).expect("parses");
            assert_eq!(l, e.default);
            assert_eq!((l.name(), l.label()), (e.name, e.label));
            assert_eq!(l.short_label(), e.short);
            assert!(!e.about.is_empty() && !e.short.is_empty());
        }
        assert_eq!(Loss::default(), Loss::LabelSmoothing { epsilon: 0.1 });
        // a loss with other parameters is still its kind's row
        assert_eq!(Loss::Focal { gamma: 1.0 }.name(), "focal");
        assert_eq!(Loss::names(","), "ce,ls,focal,sce");
        assert_eq!(Loss::all().len(), LOSSES.len());
        assert_eq!(Loss::parse("mse"), None);
        // one row per kind
        for (i, a) in LOSSES.iter().enumerate() {
            for b in &LOSSES[i + 1..] {
                assert_ne!(
                    std::mem::discriminant(&a.default),
                    std::mem::discriminant(&b.default)
                );
                assert_ne!(a.name, b.name);
            }
        }
    }

    #[test]
    fn cross_entropy_is_minus_log_p() {
        // −ln 0.6
        assert!((value(Loss::Ce) - 0.510_825_6).abs() < 1e-5);
    }

    #[test]
    fn label_smoothing_mixes_uniform_target() {
        // 0.9·(−ln 0.6) + 0.1·(−(ln 0.2 + ln 0.6 + ln 0.2)/3) = 0.459743 + 0.124323
        let v = value(Loss::parse("ls").expect("ls"));
        assert!((v - 0.584_066).abs() < 1e-5, "{v}");
    }

    #[test]
    fn focal_downweights_easy_targets() {
        // (1 − 0.6)² · 0.510826
        let v = value(Loss::parse("focal").expect("focal"));
        assert!((v - 0.081_732).abs() < 1e-5, "{v}");
    }

    #[test]
    fn symmetric_ce_adds_clamped_reverse_ce() {
        // 0.510826 + 0.13 · (−ln 0.0004) · (1 − 0.6) = 0.510826 + 0.13·7.824046·0.4
        let v = value(Loss::parse("sce").expect("sce"));
        assert!((v - 0.917_676).abs() < 1e-5, "{v}");
    }

    #[test]
    fn masked_rows_do_not_count_and_all_masked_is_zero() {
        let (x, t, _) = inputs();
        let device = x.device();
        let m0 = Tensor::from_data(TensorData::new(vec![0.0f32, 0.0], [2]), &device);
        assert_eq!(
            Loss::Ce
                .masked_mean(x.clone(), t.clone(), m0)
                .into_scalar_f64(),
            0.0
        );
        // both rows: row 1 is log-softmax of [5, −2, 1] at index 1
        let m1 = Tensor::from_data(TensorData::new(vec![1.0f32, 1.0], [2]), &device);
        let z = (5f64.exp() + (-2f64).exp() + 1f64.exp()).ln();
        let want = (0.510_825_6 + (z + 2.0)) / 2.0;
        let got = Loss::Ce.masked_mean(x, t, m1).into_scalar_f64();
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn accuracy_counts_masked_argmax_hits() {
        let (x, t, m) = inputs();
        assert_eq!(token_accuracy(x, t, m), (1.0, 1.0));
    }
}
