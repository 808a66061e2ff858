//! `stopgo export`: a trained model for the browser (burnpack record, vocabulary, config).

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use stopgo_core::io::manifest::MANIFEST_FILE;
use stopgo_model::backend::default_device;
use stopgo_model::bundle::{Bundle, CONFIG_FILE, FILES, MODEL_FILE, VOCAB_FILE};
use stopgo_model::policy::Sampling;
use stopgo_model::train::{OPTIM_FILE, STATE_FILE};

/// Export a checkpoint (or a `model/` bundle) for the web explorer: writes `model.bpk`
/// (burnpack, f32 or with `--half` f16), `vocab.json`, `config.json` and their
/// `checksums.json` into `--out` (which may be the input folder, e.g. to add checksums to a
/// model saved before they existed; never a checkpoint folder). The training records of the
/// run the checkpoint belongs to (its `metrics.csv`, `val.csv`, `loss.png` and `RUN.md`, when
/// present beside it) are copied along, so a shipped model keeps its curves and command.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Checkpoint directory (OUT/checkpoint, OUT/model or a snapshot OUT/snapshots/step-N of
    /// `stopgo train`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Output directory (the page loads its SMART from web/assets/smart). It is replaced as a
    /// whole: a crash leaves the old model or the new one; other files in it are kept.
    #[arg(long, default_value = "web/assets/smart")]
    pub out: PathBuf,
    /// Store parameters in half precision (half the size; logits change by ~1e-3).
    #[arg(long)]
    pub half: bool,
    /// The model's default sampling, stored in its config.json: `top_k=K,top_p=P,temperature=T`
    /// (any subset; a setting not given keeps the checkpoint's value, else top-5, top-p 1,
    /// temperature 1). `--policy smart:DIR` and the page sample this way unless told otherwise.
    #[arg(long, value_name = "top_k=K,top_p=P,temperature=T")]
    pub sampling: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    export(
        &args.checkpoint,
        &args.out,
        args.half,
        args.sampling.as_deref(),
    )
}

/// Writes the bundle of `checkpoint` into `out` (f16 parameters when `half`), storing the
/// sampling `settings` over the checkpoint's (see [`Args::sampling`]).
pub fn export(checkpoint: &Path, out: &Path, half: bool, settings: Option<&str>) -> Result<()> {
    // a bad setting is named before anything is loaded or written
    if let Some(text) = settings {
        Sampling::parse(text).context("--sampling")?;
    }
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
    let mut bundle = Bundle::load(checkpoint, &device)
        .with_context(|| format!("loading {}", checkpoint.display()))?;
    if let Some(text) = settings {
        let stored = bundle.meta.sampling.unwrap_or_default();
        bundle.meta.sampling = Some(Sampling::parse_over(text, stored).context("--sampling")?);
    }
    // the export is written aside and swapped in whole (the folder's other files are kept):
    // a crash leaves the old model or the new one, never a mix
    let _lock = crate::output_lock::lock_output(out, "export")?;
    let records_are_output = run_folder(checkpoint).is_none_or(|run| !same_folder(run, out));
    let is_export = |n: &str| {
        FILES.contains(&n) || n == MANIFEST_FILE || (records_are_output && RUN_RECORDS.contains(&n))
    };
    let mut copied = Vec::new();
    stopgo_core::io::replace_dir_keeping(out, is_export, |tmp| -> Result<()> {
        bundle
            .save(tmp, half)
            .with_context(|| format!("writing {}", out.display()))?;
        copied = copy_run_records(checkpoint, out, tmp)?;
        Ok(())
    })?;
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

/// The run folder holding `checkpoint` (a snapshot RUN/snapshots/step-N belongs to RUN).
fn run_folder(checkpoint: &Path) -> Option<&Path> {
    let run = checkpoint.parent()?;
    if run
        .file_name()
        .is_some_and(|n| n == crate::train::SNAPSHOTS_DIR)
    {
        return run.parent();
    }
    Some(run)
}

/// Whether two paths name the same existing folder.
fn same_folder(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

/// Copies the records of the run folder holding `checkpoint` into `into` (unless `out`, where
/// they are going, is that folder); returns the names copied.
fn copy_run_records(checkpoint: &Path, out: &Path, into: &Path) -> Result<Vec<String>> {
    let Some(run) = run_folder(checkpoint) else {
        return Ok(Vec::new());
    };
    if same_folder(run, out) {
        return Ok(Vec::new());
    }
    let mut copied = Vec::new();
    for f in RUN_RECORDS {
        let src = run.join(f);
        if src.is_file() {
            std::fs::copy(&src, into.join(f))
                .with_context(|| format!("copying {} into {}", src.display(), out.display()))?;
            copied.push(f.to_string());
        }
    }
    Ok(copied)
}

#[cfg(test)]
mod tests {
    use super::*;
    use stopgo_core::rollout::rollout_once;
    use stopgo_model::policy::SmartPolicy;
    use stopgo_model::testdata::freeway;

    /// An untrained nano bundle saved in `dir` (as `stopgo train` leaves RUN/model).
    fn save_untrained(dir: &Path, scene: &stopgo_core::Scenario) {
        let device = default_device().expect("backend");
        stopgo_model::testdata::untrained_bundle(std::slice::from_ref(scene), 32, &device)
            .save(dir, false)
            .expect("save");
    }

    #[test]
    fn export_stores_the_sampling_that_smart_dir_then_uses() {
        let root =
            std::env::temp_dir().join(format!("stopgo-export-sampling-{}", std::process::id()));
        let (ck, greedy, warmer) = (root.join("model"), root.join("greedy"), root.join("warmer"));
        let sc = freeway(3, 2, 3);
        save_untrained(&ck, &sc);
        let sampling = |dir: &Path| {
            SmartPolicy::from_spec(&dir.display().to_string(), default_device().unwrap())
                .expect("policy")
                .sampling
        };
        assert_eq!(sampling(&ck), Sampling::default());

        export(&ck, &greedy, false, Some("top_k=1,temperature=0.5")).expect("export");
        let text = std::fs::read_to_string(greedy.join(CONFIG_FILE)).expect("config");
        let v: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["sampling"]["top_k"], 1, "{text}");
        // the manifest lists the new config.json: a checked load passes
        assert!(greedy.join("checksums.json").exists());
        Bundle::load(&greedy, &default_device().unwrap()).expect("checked load");
        let want = Sampling {
            top_k: 1,
            temperature: 0.5,
            ..Sampling::default()
        };
        assert_eq!(sampling(&greedy), want);
        // an export of it keeps its sampling; --sampling replaces only what it names
        export(&greedy, &warmer, false, Some("temperature=0.9")).expect("export");
        assert_eq!(
            sampling(&warmer),
            Sampling {
                temperature: 0.9,
                ..want
            }
        );

        // through the registry: top-1 rolls every seed out alike, `@top_k=5` does not
        let agents = sc.sim_agent_indices();
        let two_seeds = |spec: String| {
            let p = crate::rollout::policy_from_spec(&spec).expect("policy");
            let run = |seed| rollout_once(p.as_ref(), &sc, &agents, seed, 40).expect("rollout");
            (run(1), run(2))
        };
        let (a, b) = two_seeds(format!("smart:{}", greedy.display()));
        assert_eq!(a, b, "top-1 sampling is deterministic");
        let (a, b) = two_seeds(format!("smart:{}@top_k=5", greedy.display()));
        assert_ne!(a, b, "top-5 sampling depends on the seed");

        // a bad setting is refused before anything is written
        let bad = root.join("bad");
        let e = format!(
            "{:#}",
            export(&ck, &bad, false, Some("top_k=0")).unwrap_err()
        );
        assert!(
            e.contains("--sampling") && e.contains("top-k must be at least 1"),
            "{e}"
        );
        assert!(!bad.exists());
        let _ = std::fs::remove_dir_all(&root);
    }
}
