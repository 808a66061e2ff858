//! The bundled SMART model in the page: loaded once from the exported files (config, vocabulary,
//! f16 or f32 parameters), then handed to rollouts as a policy.

use std::cell::RefCell;
use stopgo_core::policy::registry::Argument;
use stopgo_core::policy::{Policy, PolicyEntry};
use stopgo_model::backend::{self, Backend};
use stopgo_model::bundle::Bundle;
use stopgo_model::burn::tensor::Device;
use stopgo_model::policy::{Sampling, SmartPolicy};

struct Loaded {
    bundle: Bundle,
    device: Device,
    backend: Backend,
    /// The model as a policy, its token and embedding tables built once at load.
    policy: SmartPolicy,
}

thread_local! {
    static MODEL: RefCell<Option<Loaded>> = const { RefCell::new(None) };
}

/// Where the page fetches the model from (names files in errors).
pub const ASSET_DIR: &str = "assets/smart";

/// Checks the three files against the export's `checksums.json` text; empty (an export from
/// before checksums) passes unchecked, and the result says whether the files were checked.
pub fn check_files(
    checksums_json: &str,
    config_json: &str,
    vocab_json: &str,
    model: &[u8],
) -> Result<bool, String> {
    use stopgo_core::io::manifest::{MANIFEST_FILE, Manifest};
    use stopgo_model::bundle::{CONFIG_FILE, MODEL_FILE, VOCAB_FILE};
    if checksums_json.trim().is_empty() {
        return Ok(false);
    }
    let m: Manifest = serde_json::from_str(checksums_json)
        .map_err(|e| format!("SMART model: {ASSET_DIR}/{MANIFEST_FILE}: {e}"))?;
    let dir = std::path::Path::new(ASSET_DIR);
    for (name, bytes) in [
        (CONFIG_FILE, config_json.as_bytes()),
        (VOCAB_FILE, vocab_json.as_bytes()),
        (MODEL_FILE, model),
    ] {
        m.check(dir, name, bytes)
            .map_err(|e| format!("SMART model: {e}"))?;
    }
    Ok(true)
}

/// Loads the exported model on `backend` (`flex`, `ndarray` or empty for this build's
/// default), its files checked against `checksums_json` (the export's `checksums.json`;
/// empty: unchecked, said in the summary as `"checked": false`); replaces any model loaded
/// before only when the new one loads.
pub fn load(
    config_json: &str,
    vocab_json: &str,
    model: &[u8],
    backend_name: &str,
    checksums_json: &str,
) -> Result<String, String> {
    let checked = check_files(checksums_json, config_json, vocab_json, model)?;
    let backend = if backend_name.is_empty() {
        Backend::default_available().ok_or("this build has no CPU backend")?
    } else {
        Backend::parse(backend_name).ok_or_else(|| format!("unknown backend {backend_name:?}"))?
    };
    let device = backend::device(backend)
        .ok_or_else(|| format!("this build has no {} backend", backend.name()))?;
    let bundle = Bundle::from_bytes(config_json, vocab_json, model, &device)
        .map_err(|e| format!("SMART model: {e}"))?;
    let info = serde_json::json!({
        "name": bundle.meta.model.name,
        "loss": bundle.meta.loss,
        "params": stopgo_model::burn::module::Module::num_params(&bundle.model),
        "tokens": bundle.vocab.len(),
        "precision": bundle.meta.precision,
        "backend": backend.name(),
        "checked": checked,
        "sampling": bundle.meta.sampling.unwrap_or_default(),
    })
    .to_string();
    MODEL.with(|m| {
        let policy = SmartPolicy::new(
            bundle.clone(),
            bundle.meta.sampling.unwrap_or_default(),
            device.clone(),
        );
        *m.borrow_mut() = Some(Loaded {
            bundle,
            device,
            backend,
            policy,
        })
    });
    Ok(info)
}

/// Whether a model is loaded.
pub fn loaded() -> bool {
    MODEL.with(|m| m.borrow().is_some())
}

/// The registry entry `smart[:top_k=K,top_p=P,temperature=T]`: the model loaded in this page,
/// sampling as it stores it (else top-5 at temperature 1); the settings given replace the
/// model's one by one, as after `@` in `stopgo rollout --policy smart:DIR@...`.
pub fn registry_entry() -> PolicyEntry {
    PolicyEntry::new(
        "smart",
        &[],
        Argument::Optional {
            placeholder: "top_k=K,top_p=P,temperature=T",
        },
        "SMART next-token rollouts from the model loaded in the page (sampling: the model's \
         stored setting, else top-5 at temperature 1; each setting given replaces the model's)",
        |settings| {
            let base = MODEL
                .with(|m| m.borrow().as_ref().map(|l| l.bundle.meta.sampling))
                .flatten()
                .unwrap_or_default();
            let sampling = match settings {
                Some(text) => Sampling::parse_over(text, base)?,
                None => base,
            };
            Ok(policy(sampling)?)
        },
    )
}

/// The sampling a model's `config.json` text stores (top-5 at temperature 1 where it stores
/// none, or for an empty text: the page could not fetch the file).
pub fn stored_sampling(config_json: &str) -> Result<Sampling, String> {
    if config_json.trim().is_empty() {
        return Ok(Sampling::default());
    }
    let path = std::path::Path::new(ASSET_DIR).join(stopgo_model::bundle::CONFIG_FILE);
    let meta = stopgo_model::bundle::parse_meta(config_json.as_bytes(), &path)
        .map_err(|e| format!("SMART model: {e}"))?;
    Ok(meta.sampling.unwrap_or_default())
}

/// Checks the page's sampling `settings` (`top_k=K,top_p=P,temperature=T`) over the model's
/// stored sampling (from its `config_json`) and returns those that differ from it, the
/// argument of the `smart` entry (empty: the model's own).
pub fn sampling_changes(settings: &str, config_json: &str) -> Result<String, String> {
    let base = stored_sampling(config_json)?;
    let chosen = Sampling::parse_over(settings, base).map_err(|e| e.to_string())?;
    Ok(chosen.changes_from(&base))
}

/// A rollout policy driven by the loaded model.
pub fn policy(sampling: Sampling) -> Result<Box<dyn Policy>, String> {
    MODEL.with(|m| {
        let m = m.borrow();
        let l = m
            .as_ref()
            .ok_or("no SMART model loaded (the page loads assets/smart/ on first use)")?;
        Ok(Box::new(l.policy.with_sampling(sampling)) as Box<dyn Policy>)
    })
}

/// Teacher-forced logits of the loaded model on `scenario` (see [`Bundle::scenario_logits`]).
pub fn logits(scenario: &stopgo_core::Scenario) -> Result<Vec<f32>, String> {
    MODEL.with(|m| {
        let m = m.borrow();
        let l = m.as_ref().ok_or("no SMART model loaded")?;
        Ok(l.bundle.scenario_logits(scenario, &l.device))
    })
}

/// Name of the backend the loaded model runs on.
pub fn backend_name() -> Option<&'static str> {
    MODEL.with(|m| m.borrow().as_ref().map(|l| l.backend.name()))
}

/// Logits sampled for the native-vs-wasm parity check (`web/tests/data/smart_logits.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogitsFixture {
    /// CRC32C of the `model.bpk` the numbers belong to.
    pub model_crc32c: u32,
    pub scenario_id: String,
    /// Length of the full logits vector.
    pub count: usize,
    /// Every `stride`-th value is kept.
    pub stride: usize,
    pub values: Vec<f32>,
    pub sum: f64,
}

impl LogitsFixture {
    pub const STRIDE: usize = 61;

    pub fn of(model_bytes: &[u8], scenario_id: &str, logits: &[f32]) -> Self {
        LogitsFixture {
            model_crc32c: crc32c::crc32c(model_bytes),
            scenario_id: scenario_id.into(),
            count: logits.len(),
            stride: Self::STRIDE,
            values: logits.iter().step_by(Self::STRIDE).copied().collect(),
            sum: logits.iter().map(|&v| v as f64).sum(),
        }
    }

    /// Largest absolute difference to `logits` over the kept values (Err if shapes differ).
    pub fn max_abs_diff(&self, logits: &[f32]) -> Result<f32, String> {
        if logits.len() != self.count {
            return Err(format!(
                "{} logits, fixture has {}",
                logits.len(),
                self.count
            ));
        }
        Ok(logits
            .iter()
            .step_by(self.stride)
            .zip(&self.values)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max))
    }
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn web_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
    }

    /// The shipped export carries its checksums (native loads check them, and so does the
    /// page through `check_files`); a flipped byte is an error naming the file.
    /// The page's sampling inputs are checked by `Sampling::parse` over the model's stored
    /// sampling; the `smart` entry then samples with the settings that differ.
    #[test]
    fn page_sampling_is_checked_in_rust_over_the_models_own() {
        let config = std::fs::read_to_string(web_dir().join("assets/smart/config.json"))
            .expect("web/assets/smart/config.json");
        // the shipped model stores the sampling chosen on the validation split (models/README.md)
        let shipped = Sampling {
            top_k: 5,
            temperature: 1.0,
            top_p: 1.0,
        };
        assert_eq!(stored_sampling(&config), Ok(shipped));
        assert_eq!(stored_sampling(""), Ok(Sampling::default()));
        let mut v: serde_json::Value = serde_json::from_str(&config).expect("json");
        v["sampling"] = serde_json::json!({"top_k": 3, "top_p": 0.9, "temperature": 0.8});
        let tuned = v.to_string();
        let defaults = "top_k=3,top_p=0.9,temperature=0.8";
        assert_eq!(sampling_changes(defaults, &tuned).as_deref(), Ok(""));
        assert_eq!(
            sampling_changes("top_k=1,top_p=0.9,temperature=0.5", &tuned).as_deref(),
            Ok("top_k=1,temperature=0.5")
        );
        assert_eq!(
            sampling_changes("top_k=5,top_p=1,temperature=1", &config).as_deref(),
            Ok("")
        );
        assert_eq!(
            sampling_changes("top_k=5,top_p=1,temperature=0.7", &config).as_deref(),
            Ok("temperature=0.7")
        );
        let e = sampling_changes("top_k=0,top_p=1,temperature=1", &config).unwrap_err();
        assert!(e.contains("top-k must be at least 1"), "{e}");
        let e = sampling_changes("top_k=,top_p=1,temperature=1", &config).unwrap_err();
        assert!(e.contains("top_k"), "{e}");
        v["sampling"]["top_k"] = 0.into();
        let e = stored_sampling(&v.to_string()).unwrap_err();
        assert!(e.contains("assets/smart/config.json"), "{e}");
        // the registry: a bad setting is the entry's message, without a model loaded too
        let e = crate::page_rollouts::make_policy("smart", "top_p=2", None)
            .err()
            .unwrap();
        assert!(e.contains("top-p must be in (0, 1]"), "{e}");
    }

    #[test]
    fn shipped_model_carries_checksums_and_a_flipped_byte_is_named() {
        let dir = web_dir().join("assets/smart");
        let read = |f: &str| std::fs::read(dir.join(f)).expect(f);
        let sums =
            String::from_utf8(read("checksums.json")).expect("web/assets/smart/checksums.json");
        let (config, vocab) = (read("config.json"), read("vocab.json"));
        let (config, vocab) = (
            std::str::from_utf8(&config).unwrap(),
            std::str::from_utf8(&vocab).unwrap(),
        );
        let mut model = read("model.bpk");
        assert_eq!(check_files(&sums, config, vocab, &model), Ok(true));
        assert_eq!(check_files("", config, vocab, &model), Ok(false));
        model[1000] ^= 1;
        let e = check_files(&sums, config, vocab, &model).unwrap_err();
        assert!(
            e.contains("assets/smart/model.bpk") && e.contains("checksum mismatch"),
            "{e}"
        );
        let e = load(config, vocab, &model, "", &sums).unwrap_err();
        assert!(e.contains("model.bpk"), "{e}");
        let e = check_files("{", config, vocab, &model).unwrap_err();
        assert!(e.contains("checksums.json"), "{e}");
    }

    /// Native logits of the bundled model on the first sample scenario equal the committed
    /// fixture that the wasm test compares against, on every CPU backend of this build. The
    /// fixture is a regression check recorded from this code's output (it catches drift between
    /// backends, builds and the wasm target, not a wrong model); `STOPGO_BLESS=1` rewrites it
    /// after a new export and returns without comparing.
    #[test]
    fn bundled_model_logits_match_the_parity_fixture() {
        let dir = web_dir().join("assets/smart");
        let fixture_path = web_dir().join("tests/data/smart_logits.json");
        let model = std::fs::read(dir.join("model.bpk")).expect("web/assets/smart/model.bpk");
        let scenarios = stopgo_core::io::read_scenarios(&web_dir().join("assets/sample.tfrecord"))
            .expect("sample");
        let sc = &scenarios[0];
        let mut first: Option<Vec<f32>> = None;
        assert!(!Backend::available().is_empty(), "no CPU backend compiled");
        for b in Backend::available() {
            if b == Backend::Wgpu {
                continue;
            }
            let device = backend::device(b).expect("device");
            let bundle = Bundle::load(&dir, &device).expect("bundle");
            let logits = bundle.scenario_logits(sc, &device);
            assert!(logits.len() > 1000 && logits.iter().all(|v| v.is_finite()));
            if std::env::var_os("STOPGO_BLESS").is_some() {
                let f = LogitsFixture::of(&model, &sc.id, &logits);
                std::fs::write(&fixture_path, serde_json::to_string(&f).unwrap()).unwrap();
                eprintln!(
                    "blessed {} from {}; not compared",
                    fixture_path.display(),
                    b.name()
                );
                return;
            }
            let f: LogitsFixture =
                serde_json::from_str(&std::fs::read_to_string(&fixture_path).expect("fixture"))
                    .expect("fixture json");
            assert_eq!(
                f.model_crc32c,
                crc32c::crc32c(&model),
                "fixture is for another export: rerun with STOPGO_BLESS=1"
            );
            assert_eq!(f.scenario_id, sc.id);
            let d = f.max_abs_diff(&logits).unwrap();
            assert!(
                d <= 1e-4,
                "{}: logits differ from the fixture by {d}",
                b.name()
            );
            if let Some(prev) = &first {
                let d = prev
                    .iter()
                    .zip(&logits)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f32::max);
                assert!(d <= 1e-4, "{} vs first backend: {d}", b.name());
            }
            first.get_or_insert(logits);
        }
    }
}
