//! The browser side of stopgo: a thin wasm-bindgen surface over `stopgo-core`.
//! All computation happens in the page; JavaScript (`web/app.js`) only wires DOM events.
//!
//! [`explorer`] holds the page's state and [`canvas`] draws it; [`files`] decodes what the
//! page is given and [`summary`] lists it; [`page_rollouts`] runs rollouts (in Web Workers
//! through [`SimRun`]) and [`smart`] holds the bundled model; [`scene`] is what gets drawn.

pub mod axes;
pub mod canvas;
pub mod chart;
pub mod explorer;
pub mod files;
pub mod lanes;
pub mod page_rollouts;
pub mod panic_hook;
pub mod render;
pub mod scene;
pub mod smart;
pub mod summary;
pub mod timespace;
pub mod view;

pub use explorer::Explorer;
pub use files::{decode_file, decode_submission};
pub use summary::{ScenarioSummary, summarize};

use stopgo_core::Scenario;
use wasm_bindgen::prelude::*;

/// JavaScript entry: scenario summaries as a JSON string, or an error message.
#[wasm_bindgen(js_name = summarizeScenarios)]
pub fn summarize_scenarios(name: &str, bytes: &[u8]) -> Result<String, JsError> {
    let rows = summarize(name, bytes).map_err(|e| JsError::new(&e))?;
    serde_json::to_string(&rows).map_err(|e| JsError::new(&e.to_string()))
}

/// One batch of in-page rollouts (run from a Web Worker; see `web/worker.js`).
#[wasm_bindgen]
pub struct SimRun(page_rollouts::RolloutJob);

#[wasm_bindgen]
impl SimRun {
    /// `scenario` is one encoded Scenario (from `Explorer::scenario_bytes`); `method` a name
    /// of [`page_rollouts::policy_registry`] (`log`, `cv`, `idm`, `smart`); `argument` its
    /// argument: IDM parameters as JSON for `idm`, sampling settings
    /// `top_k=K,top_p=P,temperature=T` for `smart` (empty: defaults; the page sends none
    /// otherwise); `brake_json` an optional what-if
    /// `{"object_id":..,"from_step":..,"decel":..,"hold_steps":..}`; `horizon_steps` the
    /// simulated future (0: the log's).
    #[wasm_bindgen(constructor)]
    pub fn new(
        scenario: &[u8],
        method: &str,
        rollouts: usize,
        seed: u64,
        argument: &str,
        brake_json: &str,
        horizon_steps: usize,
    ) -> Result<SimRun, JsError> {
        panic_hook::install();
        let scenario = Scenario::decode(scenario).map_err(|e| JsError::new(&e.to_string()))?;
        let brake = if brake_json.trim().is_empty() {
            None
        } else {
            Some(
                serde_json::from_str(brake_json)
                    .map_err(|e| JsError::new(&format!("what-if: {e}")))?,
            )
        };
        let policy =
            page_rollouts::make_policy(method, argument, brake).map_err(|e| JsError::new(&e))?;
        let horizon = (horizon_steps > 0).then_some(horizon_steps);
        page_rollouts::RolloutJob::new(scenario, policy, rollouts, seed, horizon)
            .map(SimRun)
            .map_err(|e| JsError::new(&e))
    }

    /// Runs one more rollout; false when all are done.
    pub fn advance(&mut self) -> Result<bool, JsError> {
        self.0.advance().map_err(|e| JsError::new(&e))
    }

    /// Rollout `k` alone (seeded by `k`, so a pool of workers can share a batch), encoded as a
    /// `ScenarioRollouts` with one joint scene; concatenated encodings merge (protobuf appends
    /// repeated fields).
    pub fn run_one(&self, k: usize) -> Result<Vec<u8>, JsError> {
        use prost::Message;
        let r = self.0.run_one(k).map_err(|e| JsError::new(&e))?;
        Ok(stopgo_core::proto::ScenarioRollouts::from(&r).encode_to_vec())
    }

    /// Rollouts `k..k + n` as one batch (one `ScenarioRollouts` with n joint scenes, each
    /// the rollout `run_one` gives for its index).
    pub fn run_batch(&self, k: usize, n: usize) -> Result<Vec<u8>, JsError> {
        use prost::Message;
        let r = self.0.run_batch(k, n).map_err(|e| JsError::new(&e))?;
        Ok(stopgo_core::proto::ScenarioRollouts::from(&r).encode_to_vec())
    }

    /// Rollouts per batch the method runs best with (SMART: 32; the others 1).
    pub fn preferred_batch(&self) -> usize {
        self.0.preferred_batch()
    }

    pub fn method(&self) -> String {
        self.0.method()
    }

    pub fn progress(&self) -> f64 {
        self.0.progress()
    }

    /// Encoded `ScenarioRollouts` of the finished rollouts.
    pub fn rollouts(&self) -> Vec<u8> {
        use prost::Message;
        stopgo_core::proto::ScenarioRollouts::from(&self.0.rollouts()).encode_to_vec()
    }

    /// WOSAC scores of the finished rollouts as JSON.
    pub fn scores(&self) -> Result<String, JsError> {
        self.0.scores_json().map_err(|e| JsError::new(&e))
    }
}

/// WOSAC scores of encoded `ScenarioRollouts` on an encoded Scenario, as JSON labelled `method`.
#[wasm_bindgen(js_name = scoreRollouts)]
pub fn score_rollouts(scenario: &[u8], rollouts: &[u8], method: &str) -> Result<String, JsError> {
    use prost::Message;
    let s = Scenario::decode(scenario).map_err(|e| JsError::new(&e.to_string()))?;
    let r = stopgo_core::proto::ScenarioRollouts::decode(rollouts)
        .map_err(|e| JsError::new(&format!("rollouts: {e}")))?;
    let r = stopgo_core::ScenarioRollouts::from(r);
    if r.scenario_id != s.id {
        return Err(JsError::new(&format!(
            "rollouts are for scenario {}, not {}",
            r.scenario_id, s.id
        )));
    }
    page_rollouts::score_json(&s, &r, method).map_err(|e| JsError::new(&e))
}

/// The page's speed colour for `speed` m/s (`rgb(...)`), for the legend.
#[wasm_bindgen(js_name = speedColor)]
pub fn page_speed_color(speed: f64) -> String {
    scene::page_speed_color(speed)
}

/// Top of the speed colour scale, m/s.
#[wasm_bindgen(js_name = speedMax)]
pub fn speed_max() -> f64 {
    scene::SPEED_MAX
}

/// Loads the exported SMART model (`config.json`, `vocab.json`, `model.bpk` of
/// `stopgo export`) for rollouts with method `smart`; `backend` is `flex`, `ndarray` or empty
/// (this build's default); `checksums_json` is the export's `checksums.json` (empty: the files
/// load unchecked). Returns a JSON summary (name, params, tokens, precision, backend, checked).
#[wasm_bindgen(js_name = loadSmart)]
pub fn load_smart(
    config_json: &str,
    vocab_json: &str,
    model: &[u8],
    backend: &str,
    checksums_json: &str,
) -> Result<String, JsError> {
    panic_hook::install();
    smart::load(config_json, vocab_json, model, backend, checksums_json)
        .map_err(|e| JsError::new(&e))
}

/// Test hook (tests/e2e/explorer.test.mjs, through a worker): panics with `msg`, so the test
/// can check that a worker's panic reaches the page and the worker is replaced.
#[wasm_bindgen(js_name = testHookPanic)]
pub fn test_hook_panic(msg: &str) {
    panic_hook::install();
    panic!("{msg}");
}

/// The sampling the SMART model's `config.json` text stores (top-5 at temperature 1 where
/// it stores none, or for an empty text), as JSON `{"top_k":..,"temperature":..,"top_p":..}`:
/// what the page's sampling inputs start from.
#[wasm_bindgen(js_name = smartSampling)]
pub fn smart_sampling(config_json: &str) -> Result<String, JsError> {
    let s = smart::stored_sampling(config_json).map_err(|e| JsError::new(&e))?;
    serde_json::to_string(&s).map_err(|e| JsError::new(&e.to_string()))
}

/// Checks sampling `settings` (`top_k=K,top_p=P,temperature=T`) over the model's stored
/// sampling and returns the settings that differ from it (empty: the model's own), or the
/// range message.
#[wasm_bindgen(js_name = smartSamplingChanges)]
pub fn smart_sampling_changes(settings: &str, config_json: &str) -> Result<String, JsError> {
    smart::sampling_changes(settings, config_json).map_err(|e| JsError::new(&e))
}

/// Whether a SMART model is loaded in this wasm instance.
#[wasm_bindgen(js_name = smartLoaded)]
pub fn smart_loaded() -> bool {
    smart::loaded()
}

/// Teacher-forced logits of the loaded SMART model on one encoded Scenario.
#[wasm_bindgen(js_name = smartLogits)]
pub fn smart_logits(scenario: &[u8]) -> Result<Vec<f32>, JsError> {
    let s = Scenario::decode(scenario).map_err(|e| JsError::new(&e.to_string()))?;
    smart::logits(&s).map_err(|e| JsError::new(&e))
}

/// The ψ components with their units and slider ranges, as JSON.
#[wasm_bindgen(js_name = noiseComponents)]
pub fn noise_components() -> String {
    use stopgo_core::noise::{Component, NoiseConfig};
    let preset = NoiseConfig::i24_like();
    let rows: Vec<_> = Component::ALL
        .iter()
        .map(|c| {
            serde_json::json!({
                "name": c.name(),
                "unit": c.unit(),
                "max": c.max_intensity(),
                "i24_like": preset.intensity(*c),
            })
        })
        .collect();
    serde_json::Value::Array(rows).to_string()
}
