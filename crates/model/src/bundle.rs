//! A trained model on disk: `config.json` (architecture + how it was trained), `vocab.json` (the
//! motion vocabulary it predicts) and `model.bpk` (burnpack parameters in f32, or our f16 pack).

use crate::config::SmartConfig;
use crate::sampling::Sampling;
use crate::smart::Smart;
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use serde::{Deserialize, Serialize};
use std::path::Path;
use stopgo_core::io::manifest::{Manifest, read_checked};
use stopgo_core::tokenizer::{MapTokenConfig, MotionVocab};

/// Errors reading or writing a model bundle.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: String, reason: String },
    #[error(transparent)]
    Core(#[from] stopgo_core::Error),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BundleError + '_ {
    move |source| BundleError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// What `config.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleMeta {
    pub model: SmartConfig,
    pub map_tokens: MapTokenConfig,
    /// Loss the model was trained with (`ce`, `ls`, `focal`, `sce`).
    pub loss: String,
    /// Optimizer steps taken.
    pub steps: u64,
    /// `f32` or `f16` (the stored parameter precision).
    pub precision: String,
    /// How rollouts sample by default (`stopgo export --sampling`); absent: top-5 at
    /// temperature 1 ([`Sampling::default`]), and the field is not written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling: Option<Sampling>,
}

/// Model + vocabulary + metadata.
#[derive(Debug, Clone)]
pub struct Bundle {
    pub meta: BundleMeta,
    pub vocab: MotionVocab,
    pub model: Smart,
}

pub const CONFIG_FILE: &str = "config.json";
pub const VOCAB_FILE: &str = "vocab.json";
pub const MODEL_FILE: &str = "model.bpk";
/// The files of a bundle, as listed in its checksums.
pub const FILES: [&str; 3] = [CONFIG_FILE, VOCAB_FILE, MODEL_FILE];

/// `config.json`, with the architecture checked (one-line messages).
pub fn parse_meta(bytes: &[u8], path: &Path) -> Result<BundleMeta, BundleError> {
    let fmt = |reason: String| BundleError::Format {
        path: path.display().to_string(),
        reason,
    };
    let meta: BundleMeta = serde_json::from_slice(bytes).map_err(|e| fmt(e.to_string()))?;
    meta.model.validate().map_err(fmt)?;
    Ok(meta)
}

/// `vocab.json` (errors name the file).
pub fn parse_vocab(bytes: &[u8], path: &Path) -> Result<MotionVocab, BundleError> {
    MotionVocab::from_json(&String::from_utf8_lossy(bytes)).map_err(|e| BundleError::Format {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// First line of a long error, at most 300 characters.
pub(crate) fn one_line(reason: &str) -> String {
    let line = reason.lines().next().unwrap_or_default();
    let mut s: String = line.chars().take(300).collect();
    if s.len() < reason.trim_end().len() {
        s.push_str(" …");
    }
    s
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), BundleError> {
    stopgo_core::io::write_atomic(path, bytes).map_err(BundleError::from)
}

impl Bundle {
    /// Saves into `dir` (created if missing; other files there stay), each file atomically,
    /// then their checksums; with `half`, parameters are stored as f16.
    pub fn save(&self, dir: &Path, half: bool) -> Result<(), BundleError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        self.write_files(dir, half)?;
        Manifest::of_files(dir, &FILES)?.write(dir)?;
        Ok(())
    }

    /// Saves `dir` as a whole (temporary folder + rename): a crash leaves the old folder or
    /// the new one, never a mix of both.
    pub fn save_dir(&self, dir: &Path, half: bool) -> Result<(), BundleError> {
        stopgo_core::io::replace_dir(dir, |tmp| self.save(tmp, half))
    }

    /// The three files, without checksums.
    pub(crate) fn write_files(&self, dir: &Path, half: bool) -> Result<(), BundleError> {
        let mut meta = self.meta.clone();
        meta.precision = if half { "f16" } else { "f32" }.into();
        let json = serde_json::to_string_pretty(&meta).map_err(|e| BundleError::Format {
            path: dir.join(CONFIG_FILE).display().to_string(),
            reason: e.to_string(),
        })?;
        write_atomic(&dir.join(CONFIG_FILE), json.as_bytes())?;
        write_atomic(&dir.join(VOCAB_FILE), self.vocab.to_json().as_bytes())?;
        write_atomic(&dir.join(MODEL_FILE), &model_bytes(&self.model, half, dir)?)?;
        Ok(())
    }

    /// Loads a bundle saved by [`Bundle::save`] onto `device` (f16 records are widened to f32),
    /// checking each file against `checksums.json` (a folder saved before checksums existed
    /// loads unchecked, after a warning on stderr).
    pub fn load(dir: &Path, device: &Device) -> Result<Self, BundleError> {
        let sums = stopgo_core::io::manifest::read_or_warn(dir)?;
        let cfg_path = dir.join(CONFIG_FILE);
        let text = read_checked(dir, CONFIG_FILE, sums.as_ref())?;
        let meta = parse_meta(&text, &cfg_path)?;
        let vocab_bytes = read_checked(dir, VOCAB_FILE, sums.as_ref())?;
        let vocab = parse_vocab(&vocab_bytes, &dir.join(VOCAB_FILE))?;
        let bytes = read_checked(dir, MODEL_FILE, sums.as_ref())?;
        Self::assemble(meta, vocab, bytes, dir, device)
    }

    /// A bundle from in-memory files (the browser), f32 burnpack or f16 pack by `meta.precision`.
    pub fn from_bytes(
        config_json: &str,
        vocab_json: &str,
        model: &[u8],
        device: &Device,
    ) -> Result<Self, BundleError> {
        let meta = parse_meta(config_json.as_bytes(), Path::new(CONFIG_FILE))?;
        let vocab = MotionVocab::from_json(vocab_json)?;
        Self::assemble(meta, vocab, model.to_vec(), Path::new(""), device)
    }

    /// Checks the vocabulary against the head and loads the parameters in the stored precision
    /// (`dir` only names files in errors).
    fn assemble(
        meta: BundleMeta,
        vocab: MotionVocab,
        bytes: Vec<u8>,
        dir: &Path,
        device: &Device,
    ) -> Result<Self, BundleError> {
        if vocab.len() != meta.model.vocab_size {
            return Err(BundleError::Format {
                path: dir.join(VOCAB_FILE).display().to_string(),
                reason: format!(
                    "vocabulary has {} tokens but the model predicts {}",
                    vocab.len(),
                    meta.model.vocab_size
                ),
            });
        }
        let model_path = dir.join(MODEL_FILE);
        let model = match meta.precision.as_str() {
            "f16" => load_model_f16(&meta.model, &bytes, device, &model_path)?,
            "f32" => load_model(&meta.model, bytes, device, &model_path)?,
            other => {
                return Err(BundleError::Format {
                    path: dir.join(CONFIG_FILE).display().to_string(),
                    reason: format!("unknown precision {other:?} (expected f32 or f16)"),
                });
            }
        };
        Ok(Bundle { meta, vocab, model })
    }
}

impl Bundle {
    /// Teacher-forced next-token logits of every agent valid at the scenario's current step,
    /// flattened `[nodes × V]` in batch order: the input-for-input check between the native
    /// and wasm builds.
    pub fn scenario_logits(&self, scenario: &stopgo_core::Scenario, device: &Device) -> Vec<f32> {
        let sample =
            crate::batch::SceneSample::from_scenario(scenario, &self.vocab, &self.meta.map_tokens);
        self.sample_logits(&sample, device)
    }

    /// Teacher-forced logits of one tokenized scene, flattened `[nodes × V]`.
    pub fn sample_logits(&self, sample: &crate::batch::SceneSample, device: &Device) -> Vec<f32> {
        use crate::batch::{build_batch, token_features};
        let table = self.model.token_table(token_features(&self.vocab, device));
        let batch =
            build_batch::<rand_chacha::ChaCha8Rng>(&[sample], &self.meta.model, None, device);
        self.model
            .forward(self.model.encode_map(&batch.map), &table, &batch.agents)
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap_or_default()
    }
}

/// A model from an f16 pack ([`crate::f16_file::pack_f16`]).
pub fn load_model_f16(
    cfg: &SmartConfig,
    bytes: &[u8],
    device: &Device,
    at: &Path,
) -> Result<Smart, BundleError> {
    crate::f16_file::unpack_f16(Smart::new(cfg, device), bytes, device).map_err(|reason| {
        BundleError::Format {
            path: at.display().to_string(),
            reason,
        }
    })
}

/// Burnpack bytes of a model (optionally cast to f16 first).
pub fn model_bytes(model: &Smart, half: bool, at: &Path) -> Result<Vec<u8>, BundleError> {
    let m = model.valid();
    if half {
        return Ok(crate::f16_file::pack_f16(&m));
    }
    let bytes = m
        .into_record()
        .into_bytes()
        .map_err(|e| BundleError::Format {
            path: at.display().to_string(),
            reason: e.to_string(),
        })?;
    Ok(bytes.to_vec())
}

/// A model from burnpack bytes (any stored precision, cast to the fresh model's f32).
pub fn load_model(
    cfg: &SmartConfig,
    bytes: Vec<u8>,
    device: &Device,
    at: &Path,
) -> Result<Smart, BundleError> {
    let fmt = |e: burn::store::RecordError| BundleError::Format {
        path: at.display().to_string(),
        reason: format!("cannot load the parameters: {}", one_line(&e.to_string())),
    };
    let rec = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes))
        .map_err(fmt)?
        .cast_to_module_dtype();
    Smart::new(cfg, device).try_load_record(rec).map_err(fmt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::default_device;
    use crate::batch::SceneSample;
    use crate::testdata::freeway;
    use stopgo_core::tokenizer::VocabConfig;

    fn logits(b: &Bundle, s: &SceneSample, device: &Device) -> Vec<f32> {
        let v = b.sample_logits(s, device);
        assert!(!v.is_empty(), "no logits");
        v
    }

    fn fixture() -> (Bundle, SceneSample) {
        let device = default_device().expect("backend");
        let sc = freeway(11, 2, 2);
        let vocab = MotionVocab::build(
            std::slice::from_ref(&sc),
            &VocabConfig {
                size: 32,
                ..VocabConfig::default()
            },
        )
        .expect("vocab");
        let mut cfg = SmartConfig::nano();
        cfg.vocab_size = vocab.len();
        let sample = SceneSample::from_scenario(&sc, &vocab, &MapTokenConfig::default());
        let b = Bundle {
            meta: BundleMeta {
                model: cfg.clone(),
                map_tokens: MapTokenConfig::default(),
                loss: "ls".into(),
                steps: 3,
                precision: "f32".into(),
                sampling: None,
            },
            vocab,
            model: Smart::new(&cfg, &device),
        };
        (b, sample)
    }

    /// Runs in a child process: loads the export named by the env var and compares logits.
    const CHILD_DIR: &str = "STOPGO_TEST_EXPORT_DIR";

    #[test]
    fn export_reloads_with_identical_logits_in_a_fresh_process() {
        let device = default_device().expect("backend");
        if let Some(dir) = std::env::var_os(CHILD_DIR) {
            let dir = std::path::PathBuf::from(dir);
            let b = Bundle::load(&dir, &device).expect("load export");
            let (_, sample) = fixture();
            let want: Vec<f32> = serde_json::from_str(
                &std::fs::read_to_string(dir.join("expected.json")).expect("expected"),
            )
            .expect("json");
            assert_eq!(logits(&b, &sample, &device), want);
            return;
        }
        let (b, sample) = fixture();
        let want = logits(&b, &sample, &device);
        let dir = std::env::temp_dir().join(format!("stopgo-export-{}", std::process::id()));
        b.save(&dir, false).expect("save");
        std::fs::write(
            dir.join("expected.json"),
            serde_json::to_string(&want).expect("json"),
        )
        .expect("write");
        let status = std::process::Command::new(std::env::current_exe().expect("exe"))
            .args([
                "--exact",
                "bundle::tests::export_reloads_with_identical_logits_in_a_fresh_process",
                "--nocapture",
            ])
            .env(CHILD_DIR, &dir)
            .status()
            .expect("spawn child");
        assert!(status.success(), "child process saw different logits");
        // same process too, and the half-precision export stays close
        let again = Bundle::load(&dir, &device).expect("load");
        assert_eq!(logits(&again, &sample, &device), want);
        let half_dir = dir.join("half");
        b.save(&half_dir, true).expect("save f16");
        let f32_size = std::fs::metadata(dir.join(MODEL_FILE)).expect("f32").len();
        let f16_size = std::fs::metadata(half_dir.join(MODEL_FILE))
            .expect("f16")
            .len();
        assert!(
            f16_size * 10 < f32_size * 6,
            "f16 {f16_size} vs f32 {f32_size}"
        );
        let half = Bundle::load(&half_dir, &device).expect("load f16");
        assert_eq!(half.meta.precision, "f16");
        let got = logits(&half, &sample, &device);
        let max_err = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(max_err < 0.05, "f16 logits differ by {max_err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The GPU path: a model exported from the CPU loads on wgpu (any adapter; Mesa's
    /// lavapipe runs it on a machine without a GPU), gives the CPU logits and trains
    /// data-parallel. Only in builds with `--features wgpu` (not CI).
    #[cfg(all(feature = "wgpu", feature = "train"))]
    #[test]
    fn wgpu_matches_the_cpu_and_trains() {
        use crate::backend::{Backend, devices};
        use crate::train::{TrainConfig, Trainer};
        let cpu = default_device().expect("backend");
        let (b, sample) = fixture();
        let want = logits(&b, &sample, &cpu);
        let dir = std::env::temp_dir().join(format!("stopgo-wgpu-{}", std::process::id()));
        b.save(&dir, false).expect("save");
        let gpu = devices(Backend::Wgpu, 1).expect("wgpu device").remove(0);
        let on_gpu = Bundle::load(&dir, &gpu).expect("load on wgpu");
        let got = logits(&on_gpu, &sample, &gpu);
        let worst = got
            .iter()
            .zip(&want)
            .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        println!(
            "wgpu vs cpu logits: max diff {worst:.2e} over {}",
            got.len()
        );
        assert_eq!(got.len(), want.len());
        assert!(worst < 1e-3, "wgpu logits differ by {worst}");
        let mut t = Trainer::new(
            b.meta.model.clone(),
            TrainConfig {
                batch_size: 2,
                ..TrainConfig::default()
            },
            b.vocab.clone(),
            MapTokenConfig::default(),
            &gpu,
        );
        t.set_data_parallel(&[gpu.clone(), gpu.clone()]);
        let scenes = [sample.clone(), sample];
        let first = t.train_step(&scenes).loss;
        let later = (0..5)
            .map(|_| t.train_step(&scenes).loss)
            .last()
            .expect("steps");
        println!("wgpu data-parallel training: loss {first:.3} -> {later:.3}");
        assert!(later < first, "loss {first} -> {later}");
        // more GPUs than the machine has: an error naming the missing one, not a panic
        let err = devices(Backend::Wgpu, 64).expect_err("64 discrete GPUs");
        assert!(err.contains("discrete GPU"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Shipped configs read and write back byte for byte; the same config with its `sampling`
    /// removed (as saved before a stored sampling existed) loads with none (top-5 at
    /// temperature 1) and also writes back the bytes it was read from.
    #[test]
    fn a_config_without_sampling_loads_and_writes_the_same_bytes() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for f in ["web/assets/smart/config.json", "models/ls/config.json"] {
            let path = root.join(f);
            let text = std::fs::read_to_string(&path).expect(f);
            let meta = parse_meta(text.as_bytes(), &path).expect(f);
            let again = serde_json::to_string_pretty(&meta).expect("json");
            assert_eq!(again, text, "{f} written again differs");

            // `sampling` is the last field: the older file is this one cut before it
            let mut older = meta.clone();
            older.sampling = None;
            let old = serde_json::to_string_pretty(&older).expect("json");
            assert!(!old.contains("sampling"), "{f}");
            let cut = text.find(",\n  \"sampling\"").expect("sampling last");
            assert_eq!(old, format!("{}\n}}", &text[..cut]), "{f}");
            let meta = parse_meta(old.as_bytes(), &path).expect(f);
            assert_eq!(meta.sampling, None, "{f}");
            assert_eq!(meta.sampling.unwrap_or_default(), Sampling::default());
            let again = serde_json::to_string_pretty(&meta).expect("json");
            assert_eq!(again, old, "{f} without sampling written again differs");
        }
    }

    /// A stored sampling is written, read back, and checked like `Sampling::parse` checks it:
    /// a bad value is an error naming `config.json`.
    #[test]
    fn a_stored_sampling_round_trips_and_a_bad_one_names_the_file() {
        let device = default_device().expect("backend");
        let dir = std::env::temp_dir().join(format!("stopgo-sampling-{}", std::process::id()));
        let (mut b, _) = fixture();
        let stored = Sampling::parse("top_k=3,top_p=0.9,temperature=0.8").expect("parse");
        b.meta.sampling = Some(stored);
        b.save(&dir, false).expect("save");
        let loaded = Bundle::load(&dir, &device).expect("load");
        assert_eq!(loaded.meta.sampling, Some(stored));
        let cfg = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&cfg).expect("config");
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["sampling"]["top_k"], 3);
        for (field, value, want) in [
            ("top_k", serde_json::json!(0), "top-k must be at least 1"),
            ("top_p", serde_json::json!(1.5), "top-p must be in (0, 1]"),
            (
                "temperature",
                serde_json::json!(0),
                "temperature must be positive",
            ),
            ("beam", serde_json::json!(2), "unknown field `beam`"),
        ] {
            let mut bad = v.clone();
            bad["sampling"][field] = value;
            std::fs::write(&cfg, serde_json::to_string_pretty(&bad).expect("json")).expect("write");
            stopgo_core::io::manifest::Manifest::of_files(&dir, &FILES)
                .expect("sums")
                .write(&dir)
                .expect("write sums");
            let err = Bundle::load(&dir, &device).expect_err(field).to_string();
            assert!(
                err.contains(&cfg.display().to_string()) && err.contains(want),
                "{field}: {err}"
            );
            assert!(matches!(
                parse_meta(bad.to_string().as_bytes(), &cfg),
                Err(BundleError::Format { .. })
            ));
        }
        // fields left out take the default
        v["sampling"] = serde_json::json!({ "top_k": 2 });
        let meta = parse_meta(v.to_string().as_bytes(), &cfg).expect("partial");
        assert_eq!(
            meta.sampling,
            Some(Sampling {
                top_k: 2,
                ..Sampling::default()
            })
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn load_reports_missing_files_and_vocab_mismatch() {
        let device = default_device().expect("backend");
        let dir = std::env::temp_dir().join(format!("stopgo-bad-bundle-{}", std::process::id()));
        // a mistyped folder is named as missing; an empty one names the file it lacks
        let err = Bundle::load(&dir, &device).expect_err("missing");
        assert!(err.to_string().contains("no such folder"), "{err}");
        std::fs::create_dir_all(&dir).expect("mkdir");
        let err = Bundle::load(&dir, &device).expect_err("empty");
        assert!(err.to_string().contains(CONFIG_FILE), "{err}");
        let (mut b, _) = fixture();
        b.meta.model.vocab_size += 1;
        b.save(&dir, false).expect("save");
        let err = Bundle::load(&dir, &device).expect_err("mismatch");
        assert!(err.to_string().contains("vocabulary"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn saved_folders_are_whole_and_checked() {
        let device = default_device().expect("backend");
        let dir = std::env::temp_dir().join(format!("stopgo-sum-bundle-{}", std::process::id()));
        let (b, _) = fixture();
        b.save_dir(&dir, false).expect("save");
        b.save_dir(&dir, false).expect("save over");
        assert!(!stopgo_core::io::sibling(&dir, ".tmp").exists());
        assert!(!stopgo_core::io::sibling(&dir, ".old").exists());
        Bundle::load(&dir, &device).expect("load");
        // one flipped byte in the parameters
        let model = dir.join(MODEL_FILE);
        let good = std::fs::read(&model).expect("read");
        let mut bad = good.clone();
        let at = bad.len() - 9;
        bad[at] ^= 0x10;
        std::fs::write(&model, &bad).expect("write");
        let err = Bundle::load(&dir, &device)
            .expect_err("corrupt")
            .to_string();
        assert!(
            err.contains(MODEL_FILE) && err.contains("checksum mismatch"),
            "{err}"
        );
        std::fs::write(&model, &good).expect("write");
        // a config that cannot build a model: one short line
        let cfg = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&cfg).expect("config");
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
        v["model"]["num_heads"] = 0.into();
        let bad_cfg = serde_json::to_string(&v).expect("json");
        std::fs::write(&cfg, &bad_cfg).expect("write");
        stopgo_core::io::manifest::Manifest::of_files(&dir, &FILES)
            .expect("sums")
            .write(&dir)
            .expect("write sums");
        let err = Bundle::load(&dir, &device)
            .expect_err("num_heads 0")
            .to_string();
        assert!(err.contains("num_heads") && err.len() < 200, "{err}");
        v["model"]["num_heads"] = 4.into();
        v["model"]["d_model"] = 7.into();
        std::fs::write(&cfg, serde_json::to_string(&v).expect("json")).expect("write");
        stopgo_core::io::manifest::Manifest::of_files(&dir, &FILES)
            .expect("sums")
            .write(&dir)
            .expect("write sums");
        let err = Bundle::load(&dir, &device)
            .expect_err("d_model 7")
            .to_string();
        assert!(
            err.len() < 500 && !err.contains('\n'),
            "{} bytes: {err}",
            err.len()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
