//! The browser side of stopgo: a thin wasm-bindgen surface over `stopgo-core`.
//! All computation happens in the page; JavaScript (`web/app.js`) only wires DOM events.

pub mod panic_hook;
pub mod render;
pub mod scene;
pub mod sim;
pub mod smart;
pub mod timespace;
pub mod view;

use glam::DVec2;
use scene::Scene;
use stopgo_core::Scenario;
use view::View;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

/// Summary of one scenario, as shown in the explorer's list.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScenarioSummary {
    pub id: String,
    pub steps: usize,
    pub current_index: usize,
    pub tracks: usize,
    pub vehicles: usize,
    pub map_features: usize,
    pub duration_s: f64,
    /// Mean speed over valid vehicle states, m/s.
    pub mean_speed: f64,
}

impl ScenarioSummary {
    pub fn of(s: &Scenario) -> Self {
        let vehicles: Vec<_> = s
            .tracks
            .iter()
            .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
            .collect();
        let scene = Scene::from_log(s);
        let (mut sum, mut n) = (0.0, 0usize);
        for t in scene
            .tracks
            .iter()
            .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
        {
            for k in 0..t.poses.len() {
                if let Some(v) = t.speed(k, scene.dt) {
                    sum += v;
                    n += 1;
                }
            }
        }
        ScenarioSummary {
            id: s.id.clone(),
            steps: s.num_steps(),
            current_index: s.current_index,
            tracks: s.tracks.len(),
            vehicles: vehicles.len(),
            map_features: s.map_features.len(),
            duration_s: s.duration(),
            mean_speed: if n > 0 { sum / n as f64 } else { 0.0 },
        }
    }
}

/// Largest scenario file the page accepts, bytes.
pub const MAX_FILE_BYTES: usize = 512 << 20;
/// Most bytes a (gzip) file may inflate to, and the largest record accepted.
pub const MAX_DECOMPRESSED_BYTES: u64 = 1 << 30;
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

/// Decodes a TFRecord file's bytes (plain or gzip) into scenarios; any bad record fails the
/// whole file with a message naming the file, record and offset.
pub fn decode_file(name: &str, bytes: &[u8]) -> Result<Vec<Scenario>, String> {
    if bytes.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{name}: {} MB is larger than the {} MB the page accepts",
            bytes.len() >> 20,
            MAX_FILE_BYTES >> 20
        ));
    }
    let scenarios = stopgo_core::io::scenarios_from_bytes_capped(
        name,
        bytes,
        MAX_DECOMPRESSED_BYTES,
        MAX_RECORD_BYTES,
    )
    .collect::<Result<Vec<_>, _>>()
    .map_err(|e| e.to_string())?;
    if scenarios.is_empty() {
        return Err(format!(
            "{name}: no scenarios in this file (is it a TFRecord of Waymo Scenario protos?)"
        ));
    }
    Ok(scenarios)
}

/// Decodes a TFRecord file's bytes (plain or gzip) into scenario summaries.
pub fn summarize(name: &str, bytes: &[u8]) -> Result<Vec<ScenarioSummary>, String> {
    Ok(decode_file(name, bytes)?
        .iter()
        .map(ScenarioSummary::of)
        .collect())
}

/// JavaScript entry: scenario summaries as a JSON string, or an error message.
#[wasm_bindgen(js_name = summarizeScenarios)]
pub fn summarize_scenarios(name: &str, bytes: &[u8]) -> Result<String, JsError> {
    let rows = summarize(name, bytes).map_err(|e| JsError::new(&e))?;
    serde_json::to_string(&rows).map_err(|e| JsError::new(&e.to_string()))
}

fn context(canvas_id: &str) -> Result<(web_sys::CanvasRenderingContext2d, f64, f64), JsValue> {
    let doc = web_sys::window()
        .and_then(|w| w.document())
        .ok_or_else(|| JsValue::from_str("no document"))?;
    let canvas: web_sys::HtmlCanvasElement = doc
        .get_element_by_id(canvas_id)
        .ok_or_else(|| JsValue::from_str(&format!("no element #{canvas_id}")))?
        .dyn_into()?;
    let ctx = canvas
        .get_context("2d")?
        .ok_or_else(|| JsValue::from_str("no 2d context"))?
        .dyn_into()?;
    Ok((ctx, f64::from(canvas.width()), f64::from(canvas.height())))
}

/// The explorer's state: loaded scenarios, the selected one, the view and playback time.
#[wasm_bindgen]
pub struct Explorer {
    scenarios: Vec<Scenario>,
    selected: usize,
    log: Option<Scene>,
    simulated: Option<Scene>,
    view: Option<View>,
    step: f64,
    follow: Option<i32>,
    canvas: String,
}

#[wasm_bindgen]
impl Explorer {
    /// An empty explorer drawing into the canvas with id `canvas_id`.
    #[wasm_bindgen(constructor)]
    pub fn new(canvas_id: &str) -> Explorer {
        panic_hook::install();
        Explorer {
            scenarios: vec![],
            selected: 0,
            log: None,
            simulated: None,
            view: None,
            step: 0.0,
            follow: None,
            canvas: canvas_id.to_string(),
        }
    }

    /// Adds the scenarios of a file; on error nothing already loaded changes.
    /// Returns the JSON list of all loaded scenario summaries.
    pub fn load(&mut self, name: &str, bytes: &[u8]) -> Result<String, JsError> {
        let new = decode_file(name, bytes).map_err(|e| JsError::new(&e))?;
        let first_new = self.scenarios.len();
        self.scenarios.extend(new);
        if self.log.is_none() {
            self.select(first_new);
        }
        self.list()
    }

    /// JSON list of loaded scenario summaries.
    pub fn list(&self) -> Result<String, JsError> {
        let rows: Vec<ScenarioSummary> = self.scenarios.iter().map(ScenarioSummary::of).collect();
        serde_json::to_string(&rows).map_err(|e| JsError::new(&e.to_string()))
    }

    pub fn count(&self) -> usize {
        self.scenarios.len()
    }

    /// Shows scenario `i` (index into the list).
    pub fn select(&mut self, i: usize) {
        if let Some(s) = self.scenarios.get(i) {
            self.selected = i;
            self.log = Some(Scene::from_log(s));
            self.simulated = None;
            self.view = None;
            self.step = s.current_index as f64;
            self.follow = None;
        }
    }

    pub fn selected(&self) -> usize {
        self.selected
    }

    pub fn num_steps(&self) -> usize {
        self.log.as_ref().map_or(0, Scene::num_steps)
    }

    pub fn step(&self) -> f64 {
        self.step
    }

    pub fn set_step(&mut self, step: f64) {
        let max = self.num_steps().saturating_sub(1) as f64;
        self.step = step.clamp(0.0, max);
    }

    pub fn pan(&mut self, dx: f64, dy: f64) {
        self.follow = None;
        if let Some(v) = &mut self.view {
            v.pan(dx, dy);
        }
    }

    pub fn zoom(&mut self, factor: f64, sx: f64, sy: f64) {
        if let Some(v) = &mut self.view {
            v.zoom(factor, sx, sy);
        }
    }

    /// Keeps the view centred on object `id` (negative: stop following).
    pub fn follow(&mut self, id: i32) {
        self.follow = (id >= 0).then_some(id);
    }

    /// The scene being played: the simulation when one is shown, else the log.
    fn shown(&self) -> Option<&Scene> {
        self.simulated.as_ref().or(self.log.as_ref())
    }

    /// Draws the current frame.
    pub fn draw(&mut self) -> Result<(), JsValue> {
        let (ctx, w, h) = context(&self.canvas)?;
        let Some(scene) = self.shown() else {
            ctx.clear_rect(0.0, 0.0, w, h);
            return Ok(());
        };
        let mut view = match self.view {
            Some(v) if v.width == w && v.height == h => v,
            _ => {
                let (lo, hi) = scene.bounds().unwrap_or((DVec2::ZERO, DVec2::ONE));
                View::fit(lo, hi, w, h)
            }
        };
        let t = self.step.floor() as usize;
        if let Some(Some((p, _))) = self.follow.and_then(|id| {
            scene
                .tracks
                .iter()
                .find(|tr| tr.id == id)
                .and_then(|tr| tr.poses.get(t).copied())
        }) {
            view.center = p;
        }
        render::draw_scene(&ctx, &view, scene, self.step, self.follow)?;
        self.view = Some(view);
        Ok(())
    }

    /// JSON `{id, speed, acceleration, gap}` of the object under canvas pixel `(sx, sy)`, or
    /// an empty string.
    pub fn hover(&self, sx: f64, sy: f64) -> String {
        let (Some(scene), Some(view)) = (self.shown(), self.view) else {
            return String::new();
        };
        let p = view.to_world(DVec2::new(sx, sy));
        let t = self.step.floor() as usize;
        let hit = scene.tracks.iter().find(|tr| {
            tr.poses.get(t).copied().flatten().is_some_and(|(c, h)| {
                let d = p - c;
                let along = d.dot(DVec2::from_angle(h));
                let across = d.perp_dot(DVec2::from_angle(h));
                along.abs() <= tr.size[0] / 2.0 + 0.5 && across.abs() <= tr.size[1] / 2.0 + 0.5
            })
        });
        let Some(tr) = hit else { return String::new() };
        let gap = gap_to_leader(scene, tr.id, t);
        serde_json::json!({
            "id": tr.id,
            "type": tr.object_type.name(),
            "speed": tr.speed(t, scene.dt),
            "acceleration": tr.acceleration(t, scene.dt),
            "gap": gap,
        })
        .to_string()
    }

    /// The selected scenario, encoded (what a worker needs to simulate it).
    pub fn scenario_bytes(&self) -> Vec<u8> {
        self.scenarios
            .get(self.selected)
            .map(Scenario::encode)
            .unwrap_or_default()
    }

    /// Shows rollout `k` of an encoded `ScenarioRollouts` against the log.
    pub fn show_rollout(&mut self, rollouts: &[u8], k: usize) -> Result<(), JsError> {
        use prost::Message;
        let s = self
            .scenarios
            .get(self.selected)
            .ok_or_else(|| JsError::new("no scenario selected"))?;
        let r = stopgo_core::proto::ScenarioRollouts::decode(rollouts)
            .map_err(|e| JsError::new(&format!("rollouts: {e}")))?;
        let r = stopgo_core::ScenarioRollouts::from(r);
        if r.scenario_id != s.id {
            return Err(JsError::new(&format!(
                "rollouts are for scenario {}, not the selected {}",
                r.scenario_id, s.id
            )));
        }
        self.simulated = Some(
            Scene::from_rollout(s, &r, k)
                .ok_or_else(|| JsError::new(&format!("no rollout {k}")))?,
        );
        Ok(())
    }

    /// Goes back to showing the log.
    pub fn clear_simulation(&mut self) {
        self.simulated = None;
    }

    /// Shows the selected scenario as ψ would observe it (`config_json` a NoiseConfig, or a
    /// preset name `clean` / `i24-like` / `heavy`); `clean` shows the truth again.
    pub fn observe(&mut self, config_json: &str, seed: u64) -> Result<(), JsError> {
        use stopgo_core::noise::{NoiseConfig, apply_to_scenario};
        let cfg = match NoiseConfig::preset(config_json.trim()) {
            Ok(c) => c,
            Err(_) => noise_from_json(config_json).map_err(|e| JsError::new(&e))?,
        };
        let s = self
            .scenarios
            .get(self.selected)
            .ok_or_else(|| JsError::new("no scenario selected"))?;
        let observed =
            apply_to_scenario(s, &cfg, seed).map_err(|e| JsError::new(&e.to_string()))?;
        self.log = Some(Scene::from_log(&observed));
        self.simulated = None;
        Ok(())
    }

    /// Draws the time-space diagrams of the log and (if any) the simulation side by side
    /// into the canvases `log_id` and `sim_id`.
    pub fn draw_timespace(&self, log_id: &str, sim_id: &str) -> Result<(), JsValue> {
        let Some(log) = &self.log else { return Ok(()) };
        let axis = log.travel_axis();
        let scenes: Vec<&Scene> = std::iter::once(log)
            .chain(self.simulated.as_ref())
            .collect();
        let range = timespace::s_range(&scenes, axis);
        let now = self.step * log.dt;
        let (ctx, w, h) = context(log_id)?;
        timespace::draw(&ctx, w, h, log, axis, range, "logged", now)?;
        let (ctx, w, h) = context(sim_id)?;
        match &self.simulated {
            Some(sim) => timespace::draw(&ctx, w, h, sim, axis, range, "simulated", now),
            None => {
                ctx.set_fill_style_str("#111418");
                ctx.fill_rect(0.0, 0.0, w, h);
                ctx.set_fill_style_str("#909090");
                ctx.fill_text("run a simulation to compare", 40.0, h / 2.0)
            }
        }
    }
}

/// One batch of in-page rollouts (run from a Web Worker; see `web/worker.js`).
#[wasm_bindgen]
pub struct SimRun(sim::Simulation);

#[wasm_bindgen]
impl SimRun {
    /// `scenario` is one encoded Scenario (from `Explorer::scenario_bytes`); `method` is
    /// `log`, `cv` or `idm`; `idm_json` IDM parameters (empty: defaults); `brake_json` an
    /// optional what-if `{"object_id":..,"from_step":..,"decel":..,"hold_steps":..}`.
    #[wasm_bindgen(constructor)]
    pub fn new(
        scenario: &[u8],
        method: &str,
        rollouts: usize,
        seed: u64,
        idm_json: &str,
        brake_json: &str,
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
        let policy = sim::make_policy(method, idm_json, brake).map_err(|e| JsError::new(&e))?;
        sim::Simulation::new(scenario, policy, rollouts, seed)
            .map(SimRun)
            .map_err(|e| JsError::new(&e))
    }

    /// Runs one more rollout; false when all are done.
    pub fn advance(&mut self) -> Result<bool, JsError> {
        self.0.advance().map_err(|e| JsError::new(&e))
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

/// Loads the exported SMART model (`config.json`, `vocab.json`, `model.bpk` of
/// `stopgo export`) for rollouts with method `smart`; `backend` is `flex`, `ndarray` or empty
/// (this build's default). Returns a JSON summary (name, params, tokens, precision, backend).
#[wasm_bindgen(js_name = loadSmart)]
pub fn load_smart(
    config_json: &str,
    vocab_json: &str,
    model: &[u8],
    backend: &str,
) -> Result<String, JsError> {
    panic_hook::install();
    smart::load(config_json, vocab_json, model, backend).map_err(|e| JsError::new(&e))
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

/// A NoiseConfig from JSON: either a full config or `{"intensities": {component: value}}`
/// (one value per slider, components left out are off).
pub fn noise_from_json(json: &str) -> Result<stopgo_core::noise::NoiseConfig, String> {
    use stopgo_core::noise::{Component, NoiseConfig};
    let v: serde_json::Value =
        serde_json::from_str(json).map_err(|e| format!("noise config: {e}"))?;
    let Some(map) = v.get("intensities").and_then(|m| m.as_object()) else {
        return serde_json::from_value(v).map_err(|e| format!("noise config: {e}"));
    };
    let mut cfg = NoiseConfig::clean();
    for (name, value) in map {
        let c = Component::ALL
            .iter()
            .find(|c| c.name() == name)
            .ok_or_else(|| format!("unknown noise component {name:?}"))?;
        let x = value
            .as_f64()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("{name}: intensity must be a number ≥ 0, got {value}"))?;
        cfg.set_intensity(*c, x);
    }
    Ok(cfg)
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

/// Bumper gap (m) from object `id` to the nearest object ahead within half a lane sideways.
pub fn gap_to_leader(scene: &Scene, id: i32, t: usize) -> Option<f64> {
    let me = scene.tracks.iter().find(|tr| tr.id == id)?;
    let (c, h) = me.poses.get(t).copied().flatten()?;
    let fwd = DVec2::from_angle(h);
    scene
        .tracks
        .iter()
        .filter(|o| o.id != id)
        .filter_map(|o| {
            let (oc, _) = o.poses.get(t).copied().flatten()?;
            let d = oc - c;
            let along = d.dot(fwd);
            (along > 0.0 && d.perp_dot(fwd).abs() < 1.8)
                .then(|| along - me.size[0] / 2.0 - o.size[0] / 2.0)
        })
        .min_by(f64::total_cmp)
}
