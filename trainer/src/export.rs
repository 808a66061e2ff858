//! `stopgo export`: a trained model for the browser (burnpack record, vocabulary, config).

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use stopgo_model::backend::default_device;
use stopgo_model::bundle::{Bundle, CONFIG_FILE, MODEL_FILE, VOCAB_FILE};
use stopgo_model::train::{OPTIM_FILE, STATE_FILE};

/// Export a checkpoint (or a `model/` bundle) for the web explorer: writes `model.bpk`
/// (burnpack, f32 or with `--half` f16), `vocab.json`, `config.json` and their
/// `checksums.json` into `--out` (which may be the input folder, e.g. to add checksums to a
/// model saved before they existed; never a checkpoint folder). The training records of the
/// run the checkpoint belongs to (its `metrics.csv`, `val.csv`, `loss.png` and `RUN.md`, when
/// present beside it) are copied along, so a shipped model keeps its curves and command.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Checkpoint directory (OUT/checkpoint or OUT/model of `stopgo train`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "web/assets")]
    pub out: PathBuf,
    /// Store parameters in half precision (half the size; logits change by ~1e-3).
    #[arg(long)]
    pub half: bool,
}

pub fn run(args: Args) -> Result<()> {
    export(&args.checkpoint, &args.out, args.half)
}

/// Writes the bundle of `checkpoint` into `out` (f16 parameters when `half`).
pub fn export(checkpoint: &Path, out: &Path, half: bool) -> Result<()> {
    // a model bundle's files and checksums written into a checkpoint would leave its optimizer
    // state unlisted (and its weights from another run): never export into one
    for f in [OPTIM_FILE, STATE_FILE] {
        if out.join(f).exists() {
            bail!(
                "{} holds a training checkpoint ({f}): exporting into it would break it; \
                 choose another --out",
                out.display()
            );
        }
    }
    let device = default_device().context("this build has no CPU backend")?;
    let bundle = Bundle::load(checkpoint, &device)
        .with_context(|| format!("loading {}", checkpoint.display()))?;
    bundle
        .save(out, half)
        .with_context(|| format!("writing {}", out.display()))?;
    let copied = copy_run_records(checkpoint, out)?;
    let size = |f: &str| std::fs::metadata(out.join(f)).map_or(0, |m| m.len());
    eprintln!(
        "exported {} ({} tokens, {}) to {}: {MODEL_FILE} {} B, {VOCAB_FILE} {} B, {CONFIG_FILE} {} B",
        bundle.meta.model.name,
        bundle.vocab.len(),
        if half { "f16" } else { "f32" },
        out.display(),
        size(MODEL_FILE),
        size(VOCAB_FILE),
        size(CONFIG_FILE)
    );
    if !copied.is_empty() {
        eprintln!("with the run's {}", copied.join(", "));
    }
    Ok(())
}

/// Files of a training run kept beside a shipped model.
const RUN_RECORDS: [&str; 4] = ["metrics.csv", "val.csv", "loss.png", "RUN.md"];

/// Copies the records of the run folder holding `checkpoint` into `out` (unless `out` is that
/// folder); returns the names copied.
fn copy_run_records(checkpoint: &std::path::Path, out: &std::path::Path) -> Result<Vec<String>> {
    let Some(run) = checkpoint.parent() else {
        return Ok(Vec::new());
    };
    let same = |a: &std::path::Path, b: &std::path::Path| matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y);
    if same(run, out) {
        return Ok(Vec::new());
    }
    let mut copied = Vec::new();
    for f in RUN_RECORDS {
        let src = run.join(f);
        if src.is_file() {
            std::fs::copy(&src, out.join(f))
                .with_context(|| format!("copying {} into {}", src.display(), out.display()))?;
            copied.push(f.to_string());
        }
    }
    Ok(copied)
}
