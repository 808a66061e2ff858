//! `stopgo export`: a trained model for the browser (burnpack record, vocabulary, config).

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use stopgo_model::backend::default_device;
use stopgo_model::bundle::{Bundle, CONFIG_FILE, MODEL_FILE, VOCAB_FILE};
use stopgo_model::train::{OPTIM_FILE, STATE_FILE};

/// Export a checkpoint (or a `model/` bundle) for the web explorer: writes `model.bpk`
/// (burnpack, f32 or with `--half` f16), `vocab.json`, `config.json` and their
/// `checksums.json` into `--out` (which may be the input folder, e.g. to add checksums to a
/// model saved before they existed; never a checkpoint folder).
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
    Ok(())
}
