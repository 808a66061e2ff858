//! The browser side of stopgo: a thin wasm-bindgen surface over `stopgo-core`.
//! All computation happens in the page; JavaScript (`web/app.js`) only wires DOM events.

pub mod chart;
pub mod lanes;
pub mod panic_hook;
pub mod render;
pub mod scene;
pub mod sim;
pub mod smart;
pub mod timespace;
pub mod view;

use glam::DVec2;
use lanes::{Assignment, Lanes};
use render::{OVERVIEW_PX, Overlay};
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
    /// Share of valid vehicle states below 3 m/s (queued traffic).
    pub slow_share: f64,
}

impl ScenarioSummary {
    pub fn of(s: &Scenario) -> Self {
        let vehicles: Vec<_> = s
            .tracks
            .iter()
            .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
            .collect();
        let scene = Scene::from_log(s);
        let (mut sum, mut n, mut slow) = (0.0, 0usize, 0usize);
        for t in scene
            .tracks
            .iter()
            .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
        {
            for k in 0..t.poses.len() {
                if let Some(v) = t.speed(k, scene.dt) {
                    sum += v;
                    n += 1;
                    slow += usize::from(v < 3.0);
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
            slow_share: if n > 0 { slow as f64 / n as f64 } else { 0.0 },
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

/// A canvas's 2d context scaled for the device pixel ratio, with its size in CSS pixels.
fn context(
    canvas_id: &str,
    dpr: f64,
) -> Result<(web_sys::CanvasRenderingContext2d, f64, f64), JsValue> {
    let doc = web_sys::window()
        .and_then(|w| w.document())
        .ok_or_else(|| JsValue::from_str("no document"))?;
    let canvas: web_sys::HtmlCanvasElement = doc
        .get_element_by_id(canvas_id)
        .ok_or_else(|| JsValue::from_str(&format!("no element #{canvas_id}")))?
        .dyn_into()?;
    let ctx: web_sys::CanvasRenderingContext2d = canvas
        .get_context("2d")?
        .ok_or_else(|| JsValue::from_str("no 2d context"))?
        .dyn_into()?;
    ctx.set_transform(dpr, 0.0, 0.0, dpr, 0.0, 0.0)?;
    Ok((
        ctx,
        f64::from(canvas.width()) / dpr,
        f64::from(canvas.height()) / dpr,
    ))
}

/// How the simulation is shown against the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Simulated boxes over dashed outlines of the logged ones.
    Ghosts,
    /// Simulated only.
    Sim,
    /// Logged above, simulated below, one camera.
    Split,
}

/// Smallest default zoom, px/m (a 4.5 m car is 13 px).
const READABLE_SCALE: f64 = 3.0;

/// Rollouts of a loaded submission file, by scenario id.
struct SubmissionRollouts {
    scenario_id: String,
    bytes: Vec<u8>,
}

/// The explorer's state: loaded scenarios, the selected one, the view and playback time.
#[wasm_bindgen]
pub struct Explorer {
    scenarios: Vec<Scenario>,
    summaries: Vec<ScenarioSummary>,
    selected: usize,
    log: Option<Scene>,
    simulated: Option<Scene>,
    lanes: Option<Lanes>,
    log_assign: Assignment,
    sim_assign: Assignment,
    ts_lane: usize,
    view: Option<View>,
    step: f64,
    follow: Option<i32>,
    vehicle: Option<i32>,
    brake: Option<i32>,
    mode: Mode,
    dpr: f64,
    canvas: String,
    submission: Vec<SubmissionRollouts>,
}

#[wasm_bindgen]
impl Explorer {
    /// An empty explorer drawing into the canvas with id `canvas_id`.
    #[wasm_bindgen(constructor)]
    pub fn new(canvas_id: &str) -> Explorer {
        panic_hook::install();
        Explorer {
            scenarios: vec![],
            summaries: vec![],
            selected: 0,
            log: None,
            simulated: None,
            lanes: None,
            log_assign: vec![],
            sim_assign: vec![],
            ts_lane: 0,
            view: None,
            step: 0.0,
            follow: None,
            vehicle: None,
            brake: None,
            mode: Mode::Ghosts,
            dpr: 1.0,
            canvas: canvas_id.to_string(),
            submission: vec![],
        }
    }

    /// Test hook (tests/e2e/explorer.test.mjs): panics with `msg` half-way through changing
    /// the explorer, as a bug would, so the test can check that the page shows the Rust
    /// message and restarts its wasm instance with the scene it had. Not used by the page.
    pub fn test_hook_panic(&mut self, msg: &str) {
        self.step = f64::NAN;
        panic!("{msg}");
    }

    /// Device pixel ratio of the canvases (their pixel size is CSS size × `dpr`).
    pub fn set_dpr(&mut self, dpr: f64) {
        self.dpr = if dpr.is_finite() && dpr > 0.0 {
            dpr
        } else {
            1.0
        };
    }

    /// Adds the scenarios of a file; on error nothing already loaded changes.
    /// Returns the JSON list of all loaded scenario summaries.
    pub fn load(&mut self, name: &str, bytes: &[u8]) -> Result<String, JsError> {
        let new = decode_file(name, bytes).map_err(|e| JsError::new(&e))?;
        let first_new = self.scenarios.len();
        self.summaries.extend(new.iter().map(ScenarioSummary::of));
        self.scenarios.extend(new);
        if self.log.is_none() {
            self.select(first_new);
        }
        self.list()
    }

    /// JSON list of loaded scenario summaries.
    pub fn list(&self) -> Result<String, JsError> {
        serde_json::to_string(&self.summaries).map_err(|e| JsError::new(&e.to_string()))
    }

    pub fn count(&self) -> usize {
        self.scenarios.len()
    }

    /// Shows scenario `i` (index into the list).
    pub fn select(&mut self, i: usize) {
        if let Some(s) = self.scenarios.get(i) {
            self.selected = i;
            let log = Scene::from_log(s);
            let lanes = Lanes::new(s, stopgo_core::geometry::logged_travel_axis(s));
            self.log_assign = lanes.assign(&log);
            self.step = s.current_index as f64;
            let counts = lanes::counts(&self.log_assign, lanes.chains.len(), s.current_index);
            self.ts_lane = (0..counts.len()).max_by_key(|&c| counts[c]).unwrap_or(0);
            self.lanes = Some(lanes);
            self.log = Some(log);
            self.simulated = None;
            self.sim_assign = vec![];
            self.view = None;
            self.follow = None;
            self.vehicle = None;
            self.brake = None;
        }
    }

    pub fn selected(&self) -> usize {
        self.selected
    }

    pub fn num_steps(&self) -> usize {
        let sim = self.simulated.as_ref().map_or(0, Scene::num_steps);
        self.log.as_ref().map_or(0, Scene::num_steps).max(sim)
    }

    pub fn step(&self) -> f64 {
        self.step
    }

    pub fn set_step(&mut self, step: f64) {
        let max = self.num_steps().saturating_sub(1) as f64;
        self.step = step.clamp(0.0, max);
    }

    /// Drags the view by `(dx, dy)` CSS pixels (stops following).
    pub fn pan(&mut self, dx: f64, dy: f64) {
        self.follow = None;
        if let Some(v) = &mut self.view {
            v.pan(dx, dy);
        }
    }

    /// Zooms by `factor` about CSS pixel `(sx, sy)`.
    pub fn zoom(&mut self, factor: f64, sx: f64, sy: f64) {
        if let Some(v) = &mut self.view {
            v.zoom(factor, sx, sy);
        }
    }

    /// Zooms by `factor` about the view's centre (the zoom buttons).
    pub fn zoom_center(&mut self, factor: f64) {
        if let Some(v) = &mut self.view {
            let (x, y) = (v.width / 2.0, v.height / 2.0);
            v.zoom(factor, x, y);
        }
    }

    /// Canvas CSS position `[x, y]` of object `id` in the first pane (empty if not shown).
    pub fn screen_of(&self, id: i32) -> Vec<f64> {
        let Some(view) = self.view else { return vec![] };
        let t = self.step.floor() as usize;
        let Some((scene, pane, _)) = self.panes(&view).into_iter().next() else {
            return vec![];
        };
        scene
            .tracks
            .iter()
            .find(|tr| tr.id == id)
            .and_then(|tr| tr.poses.get(t).copied().flatten())
            .map(|p| {
                let s = pane.to_screen(p.xy());
                vec![s.x, s.y]
            })
            .unwrap_or_default()
    }

    /// World `[x, y]` at the centre of the view (empty before the first draw).
    pub fn view_center(&self) -> Vec<f64> {
        self.view
            .map(|v| vec![v.center.x, v.center.y])
            .unwrap_or_default()
    }

    /// Height over width of the logged scene's bounding box (0 with nothing loaded).
    pub fn aspect(&self) -> f64 {
        let Some((lo, hi)) = self.log.as_ref().and_then(Scene::bounds) else {
            return 0.0;
        };
        let d = (hi - lo).max(DVec2::splat(1.0));
        d.y / d.x
    }

    /// Pixels per metre of the view (0 before the first draw).
    pub fn scale(&self) -> f64 {
        self.view.map_or(0.0, |v| v.scale)
    }

    /// Camera on the whole road.
    pub fn fit_road(&mut self) {
        self.follow = None;
        if let (Some(scene), Some(v)) = (self.shown(), self.view) {
            let (lo, hi) = scene.bounds().unwrap_or((DVec2::ZERO, DVec2::ONE));
            self.view = Some(View::fit(lo, hi, v.width, v.height));
        }
    }

    /// Camera on the busiest stretch of traffic, zoomed so vehicles are readable.
    pub fn fit_vehicles(&mut self) {
        self.follow = None;
        if let (Some(scene), Some(v)) = (self.shown(), self.view) {
            self.view = Some(vehicles_view(scene, self.step, v.width, v.height));
        }
    }

    /// Keeps the view centred on object `id` (negative: stop following).
    pub fn follow(&mut self, id: i32) {
        self.follow = (id >= 0).then_some(id);
        if id >= 0 {
            self.vehicle = Some(id);
        }
    }

    /// The followed object's id, or -1.
    pub fn following(&self) -> i32 {
        self.follow.unwrap_or(-1)
    }

    /// `ghosts` (simulated over logged outlines), `sim` or `split` (logged above simulated).
    pub fn set_mode(&mut self, mode: &str) -> Result<(), JsError> {
        self.mode = match mode {
            "ghosts" => Mode::Ghosts,
            "sim" => Mode::Sim,
            "split" => Mode::Split,
            other => {
                return Err(JsError::new(&format!(
                    "unknown view mode {other:?} (ghosts, sim, split)"
                )));
            }
        };
        Ok(())
    }

    /// The scene being played: the simulation when one is shown, else the log.
    fn shown(&self) -> Option<&Scene> {
        self.simulated.as_ref().or(self.log.as_ref())
    }

    /// Main-view panes: (scene, view, y offset) for each pane at the current mode.
    fn panes(&self, view: &View) -> Vec<(&Scene, View, f64)> {
        match (&self.log, &self.simulated, self.mode) {
            (Some(log), Some(sim), Mode::Split) => {
                let h = view.height / 2.0;
                let v = View { height: h, ..*view };
                vec![(log, v, 0.0), (sim, v, h)]
            }
            _ => self
                .shown()
                .map(|s| vec![(s, *view, 0.0)])
                .unwrap_or_default(),
        }
    }

    /// Draws the current frame.
    pub fn draw(&mut self) -> Result<(), JsValue> {
        let (ctx, w, h) = context(&self.canvas, self.dpr)?;
        let Some(scene) = self.shown() else {
            ctx.clear_rect(0.0, 0.0, w, h);
            return Ok(());
        };
        let hm = (h - OVERVIEW_PX).max(40.0);
        let mut view = match self.view {
            Some(v) => v.resized(w, hm),
            None => vehicles_view(scene, self.step, w, hm),
        };
        let t = self.step.floor() as usize;
        if let Some(Some(p)) = self.follow.and_then(|id| {
            scene
                .tracks
                .iter()
                .find(|tr| tr.id == id)
                .and_then(|tr| tr.poses.get(t).copied())
        }) {
            view.center = p.xy();
        }
        let highlight = self.follow.or(self.vehicle);
        let split = self.panes(&view).len() > 1;
        for (i, (sc, v, y)) in self.panes(&view).into_iter().enumerate() {
            ctx.save();
            ctx.translate(0.0, y)?;
            ctx.begin_path();
            ctx.rect(0.0, 0.0, v.width, v.height);
            ctx.clip();
            let ghosts = (self.mode == Mode::Ghosts && self.simulated.is_some())
                .then_some(self.log.as_ref())
                .flatten();
            render::draw_scene(&ctx, &v, sc, self.step, Overlay { highlight, ghosts })?;
            if split {
                ctx.set_fill_style_str("#ffffff");
                ctx.set_font("bold 13px sans-serif");
                ctx.fill_text(if i == 0 { "logged" } else { "simulated" }, 10.0, 18.0)?;
                ctx.set_stroke_style_str("#888888");
                ctx.stroke_rect(0.0, 0.0, v.width, v.height);
            }
            ctx.restore();
        }
        let (lo, hi) = scene.bounds().unwrap_or((DVec2::ZERO, DVec2::ONE));
        let ov = View::fit(lo, hi, w, OVERVIEW_PX);
        render::draw_overview(&ctx, &ov, hm, scene, self.step, &view)?;
        self.view = Some(view);
        Ok(())
    }

    /// The object under CSS pixel `(sx, sy)` of the main canvas: (scene, track index).
    fn hit(&self, sx: f64, sy: f64) -> Option<(&Scene, usize)> {
        let view = self.view?;
        let t = self.step.floor() as usize;
        self.panes(&view).into_iter().find_map(|(scene, v, y)| {
            if sy < y || sy > y + v.height {
                return None;
            }
            let p = v.to_world(DVec2::new(sx, sy - y));
            // at least 4 px of slack around small boxes
            let slack = (4.0 / v.scale).max(0.5);
            scene
                .tracks
                .iter()
                .position(|tr| {
                    tr.poses.get(t).copied().flatten().is_some_and(|q| {
                        let (d, h) = (p - q.xy(), q.heading);
                        let along = d.dot(DVec2::from_angle(h));
                        let across = d.perp_dot(DVec2::from_angle(h));
                        along.abs() <= tr.size[0] / 2.0 + slack
                            && across.abs() <= tr.size[1] / 2.0 + slack
                    })
                })
                .map(|i| (scene, i))
        })
    }

    /// JSON `{id, type, length, speed, acceleration, gap, lane}` of the object under CSS pixel
    /// `(sx, sy)`, or an empty string.
    pub fn hover(&self, sx: f64, sy: f64) -> String {
        let Some((scene, i)) = self.hit(sx, sy) else {
            return String::new();
        };
        let tr = &scene.tracks[i];
        let t = self.step.floor() as usize;
        let lane = self.lane_at(scene, i, t);
        serde_json::json!({
            "id": tr.id,
            "type": tr.object_type.name(),
            "length": tr.size[0],
            "speed": tr.speed(t, scene.dt),
            "acceleration": tr.acceleration(t, scene.dt),
            "gap": gap_to_leader(scene, tr.id, t),
            "lane": lane,
        })
        .to_string()
    }

    fn lane_at(&self, scene: &Scene, i: usize, t: usize) -> Option<String> {
        let assign = if std::ptr::eq(scene, self.log.as_ref()?) {
            &self.log_assign
        } else {
            &self.sim_assign
        };
        let (c, _) = assign.get(i)?.get(t).copied().flatten()?;
        Some(self.lanes.as_ref()?.chains[c].label.clone())
    }

    /// A click on the main canvas: on the overview strip it moves the camera there (returns
    /// -2), on a vehicle it follows and selects it (returns its id), elsewhere -1.
    pub fn click(&mut self, sx: f64, sy: f64) -> i32 {
        let Some(view) = self.view else { return -1 };
        if sy > view.height {
            if let Some(scene) = self.shown() {
                let (lo, hi) = scene.bounds().unwrap_or((DVec2::ZERO, DVec2::ONE));
                let ov = View::fit(lo, hi, view.width, OVERVIEW_PX);
                let p = ov.to_world(DVec2::new(sx, sy - view.height));
                self.follow = None;
                self.view = Some(View { center: p, ..view });
            }
            return -2;
        }
        match self.hit(sx, sy).map(|(scene, i)| scene.tracks[i].id) {
            Some(id) => {
                self.follow(id);
                id
            }
            None => -1,
        }
    }

    /// The vehicle whose speed chart is shown (-1: none).
    pub fn set_vehicle(&mut self, id: i32) {
        self.vehicle = (id >= 0).then_some(id);
    }

    pub fn vehicle(&self) -> i32 {
        self.vehicle.unwrap_or(-1)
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
        let sim = Scene::from_rollout(s, &r, k)
            .ok_or_else(|| JsError::new(&format!("no rollout {k}")))?;
        self.sim_assign = match &self.lanes {
            Some(l) => l.assign(&sim),
            None => vec![],
        };
        self.simulated = Some(sim);
        Ok(())
    }

    /// Goes back to showing the log.
    pub fn clear_simulation(&mut self) {
        self.simulated = None;
        self.sim_assign = vec![];
        self.set_step(self.step);
    }

    /// Marks object `id` as the what-if's braking vehicle (-1: none) and shows its lane.
    pub fn set_brake(&mut self, id: i32) {
        self.brake = (id >= 0).then_some(id);
        if let Some(c) = self.lane_of(id) {
            self.ts_lane = c;
        }
    }

    /// Lane chain of object `id` at the current step of the log, if it is in a lane.
    fn lane_of(&self, id: i32) -> Option<usize> {
        let log = self.log.as_ref()?;
        let i = log.tracks.iter().position(|t| t.id == id)?;
        let t = self.step.floor() as usize;
        self.log_assign
            .get(i)?
            .get(t.min(log.num_steps().saturating_sub(1)))
            .copied()
            .flatten()
            .map(|(c, _)| c)
    }

    /// A vehicle worth braking for a what-if (simulated, so valid at the scenario's current
    /// step): the one with the most followers within 150 m behind it in its lane at the
    /// playback step (-1 if none has any).
    pub fn suggest_brake(&self) -> i32 {
        let Some(log) = &self.log else { return -1 };
        let t = self.step.floor() as usize;
        let at: Vec<Option<(usize, f64)>> = self
            .log_assign
            .iter()
            .map(|a| a.get(t).copied().flatten())
            .collect();
        let followers = |i: usize| {
            let Some((c, s)) = at[i] else { return 0 };
            at.iter()
                .flatten()
                .filter(|(c2, s2)| *c2 == c && *s2 < s && s - *s2 < 150.0)
                .count()
        };
        let now = log.current_index;
        (0..log.tracks.len())
            .filter(|&i| log.tracks[i].object_type == stopgo_core::ObjectType::Vehicle)
            .filter(|&i| log.tracks[i].poses.get(now).is_some_and(Option::is_some))
            .max_by_key(|&i| followers(i))
            .filter(|&i| followers(i) > 0)
            .map_or(-1, |i| log.tracks[i].id)
    }

    /// How the followers of object `id` in its lane reacted in the shown simulation to a brake
    /// from step `from_step`: JSON `[{id, behind, v0, vmin, t_drop}]`, nearest first.
    pub fn wave(&self, id: i32, from_step: usize) -> Result<String, JsError> {
        let sim = self
            .simulated
            .as_ref()
            .ok_or_else(|| JsError::new("run a simulation first"))?;
        let w = lanes::wave(sim, &self.sim_assign, id, from_step);
        serde_json::to_string(&w).map_err(|e| JsError::new(&e.to_string()))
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
        let log = Scene::from_log(&observed);
        if let Some(l) = &self.lanes {
            self.log_assign = l.assign(&log);
        }
        self.log = Some(log);
        self.simulated = None;
        self.sim_assign = vec![];
        Ok(())
    }

    /// JSON `[{index, label, vehicles}]` of the lanes (vehicles at the current step).
    pub fn lanes(&self) -> String {
        let Some(l) = &self.lanes else {
            return "[]".into();
        };
        let t = self.step.floor() as usize;
        let n = lanes::counts(&self.log_assign, l.chains.len(), t);
        let rows: Vec<_> = l
            .chains
            .iter()
            .enumerate()
            .map(|(i, c)| serde_json::json!({"index": i, "label": c.label, "vehicles": n[i]}))
            .collect();
        serde_json::Value::Array(rows).to_string()
    }

    /// The lane the time-space diagrams show.
    pub fn set_ts_lane(&mut self, i: usize) {
        if self.lanes.as_ref().is_some_and(|l| i < l.chains.len()) {
            self.ts_lane = i;
        }
    }

    pub fn ts_lane(&self) -> usize {
        self.ts_lane
    }

    /// Draws the time-space diagrams of the chosen lane for the log and (if any) the
    /// simulation side by side into the canvases `log_id` and `sim_id`.
    pub fn draw_timespace(&self, log_id: &str, sim_id: &str) -> Result<(), JsValue> {
        let (Some(log), Some(lanes)) = (&self.log, &self.lanes) else {
            return Ok(());
        };
        let chain = self.ts_lane.min(lanes.chains.len().saturating_sub(1));
        let label = lanes
            .chains
            .get(chain)
            .map_or("no lanes", |c| c.label.as_str());
        let assigns: Vec<&Assignment> = std::iter::once(&self.log_assign)
            .chain(self.simulated.as_ref().map(|_| &self.sim_assign))
            .collect();
        let s_range = timespace::s_range(&assigns, chain);
        let t_max = (self.num_steps().max(2) - 1) as f64 * log.dt;
        let highlight: Vec<i32> = self.brake.into_iter().chain(self.vehicle).collect();
        let now = self.step * log.dt;
        let (ctx, w, h) = context(log_id, self.dpr)?;
        let title = format!("logged · {label}");
        timespace::draw(
            &ctx,
            w,
            h,
            &timespace::Diagram {
                scene: log,
                assign: &self.log_assign,
                chain,
                s_range,
                t_max,
                title: &title,
                now,
                highlight: &highlight,
            },
        )?;
        let (ctx, w, h) = context(sim_id, self.dpr)?;
        match &self.simulated {
            Some(sim) => {
                let title = format!("simulated · {label}");
                timespace::draw(
                    &ctx,
                    w,
                    h,
                    &timespace::Diagram {
                        scene: sim,
                        assign: &self.sim_assign,
                        chain,
                        s_range,
                        t_max,
                        title: &title,
                        now,
                        highlight: &highlight,
                    },
                )
            }
            None => {
                ctx.set_fill_style_str("#111418");
                ctx.fill_rect(0.0, 0.0, w, h);
                ctx.set_fill_style_str("#909090");
                ctx.set_font("12px sans-serif");
                ctx.fill_text("run a simulation to compare", 40.0, h / 2.0)
            }
        }
    }

    /// Speed and acceleration of the selected vehicle over time, logged vs simulated, into
    /// the canvas `canvas_id`.
    pub fn draw_vehicle_chart(&self, canvas_id: &str) -> Result<(), JsValue> {
        let (ctx, w, h) = context(canvas_id, self.dpr)?;
        ctx.set_fill_style_str("#111418");
        ctx.fill_rect(0.0, 0.0, w, h);
        ctx.set_font("12px sans-serif");
        let (Some(log), Some(id)) = (&self.log, self.vehicle) else {
            ctx.set_fill_style_str("#909090");
            return ctx.fill_text(
                "click a vehicle to chart its speed and acceleration",
                20.0,
                h / 2.0,
            );
        };
        let series = |scene: &Scene| -> Option<(chart::Series, chart::Series)> {
            let tr = scene.tracks.iter().find(|t| t.id == id)?;
            let v = (0..tr.poses.len())
                .filter_map(|k| Some((k as f64 * scene.dt, tr.speed(k, scene.dt)?)))
                .collect();
            let a = (0..tr.poses.len())
                .filter_map(|k| Some((k as f64 * scene.dt, tr.acceleration(k, scene.dt)?)))
                .collect();
            Some((v, a))
        };
        let logged = series(log);
        let simulated = self.simulated.as_ref().and_then(series);
        let t_max = (self.num_steps().max(2) - 1) as f64 * log.dt;
        let now = self.step * log.dt;
        let half = h / 2.0;
        chart::draw(
            &ctx,
            (0.0, w, half),
            t_max,
            now,
            &format!("vehicle {id}: speed (m/s)"),
            logged.as_ref().map(|s| &s.0[..]),
            simulated.as_ref().map(|s| &s.0[..]),
            (0.0, 5.0),
        )?;
        chart::draw(
            &ctx,
            (half, w, half),
            t_max,
            now,
            "acceleration (m/s²)",
            logged.as_ref().map(|s| &s.1[..]),
            simulated.as_ref().map(|s| &s.1[..]),
            (-2.0, 2.0),
        )
    }

    /// Reads a submission (`.binproto` SimAgentsChallengeSubmission, or a TFRecord of
    /// ScenarioRollouts) and keeps the rollouts of loaded scenarios. Returns JSON
    /// `{method, matched: [{scenario_id, index, rollouts}], unmatched}`.
    pub fn load_submission(&mut self, name: &str, bytes: &[u8]) -> Result<String, JsError> {
        let (method, all) = decode_submission(name, bytes).map_err(|e| JsError::new(&e))?;
        let mut matched = vec![];
        let mut keep = vec![];
        let total = all.len();
        for r in all {
            if let Some(i) = self.scenarios.iter().position(|s| s.id == r.scenario_id) {
                use prost::Message;
                matched.push(serde_json::json!({
                    "scenario_id": r.scenario_id,
                    "index": i,
                    "rollouts": r.joint_scenes.len(),
                }));
                keep.push(SubmissionRollouts {
                    scenario_id: r.scenario_id.clone(),
                    bytes: stopgo_core::proto::ScenarioRollouts::from(&r).encode_to_vec(),
                });
            }
        }
        if keep.is_empty() {
            return Err(JsError::new(&format!(
                "{name}: none of its {total} scenario(s) is loaded: open the scenario file first"
            )));
        }
        self.submission = keep;
        Ok(serde_json::json!({
            "method": method,
            "matched": matched,
            "unmatched": total - matched.len(),
        })
        .to_string())
    }

    /// Encoded `ScenarioRollouts` of the loaded submission for `scenario_id` (empty if none).
    pub fn submission_rollouts(&self, scenario_id: &str) -> Vec<u8> {
        self.submission
            .iter()
            .find(|s| s.scenario_id == scenario_id)
            .map(|s| s.bytes.clone())
            .unwrap_or_default()
    }

    /// Id of the selected scenario.
    pub fn scenario_id(&self) -> String {
        self.scenarios
            .get(self.selected)
            .map(|s| s.id.clone())
            .unwrap_or_default()
    }
}

/// The default camera: centred on the window with the most vehicles at `step`, at least
/// [`READABLE_SCALE`] px/m.
fn vehicles_view(scene: &Scene, step: f64, w: f64, h: f64) -> View {
    let t = step.max(0.0).floor() as usize;
    let pts: Vec<DVec2> = scene
        .tracks
        .iter()
        .filter_map(|tr| tr.poses.get(t).copied().flatten().map(|p| p.xy()))
        .collect();
    let Some((lo, hi)) = pts.iter().fold(None, |acc: Option<(DVec2, DVec2)>, &p| {
        Some(acc.map_or((p, p), |(lo, hi)| (lo.min(p), hi.max(p))))
    }) else {
        let (lo, hi) = scene.bounds().unwrap_or((DVec2::ZERO, DVec2::ONE));
        return View::fit(lo, hi, w, h);
    };
    let pad = DVec2::splat(8.0);
    let mut v = View::fit_at_least(lo - pad, hi + pad, w, h, READABLE_SCALE);
    let half = DVec2::new(w, h) / (2.0 * v.scale);
    let near = |c: DVec2| {
        pts.iter()
            .filter(|p| ((**p - c).abs() - half * 0.9).max_element() <= 0.0)
            .copied()
            .collect::<Vec<_>>()
    };
    if let Some(best) = pts.iter().map(|&c| near(c)).max_by_key(Vec::len) {
        v.center = best.iter().copied().sum::<DVec2>() / best.len() as f64;
    }
    v
}

/// Rollouts of a submission file: its method name and per-scenario rollouts.
pub fn decode_submission(
    name: &str,
    bytes: &[u8],
) -> Result<(String, Vec<stopgo_core::ScenarioRollouts>), String> {
    use prost::Message;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{name}: {} MB is larger than the {} MB the page accepts",
            bytes.len() >> 20,
            MAX_FILE_BYTES >> 20
        ));
    }
    let stem = name.split('.').next().unwrap_or(name).to_string();
    let out = if name.contains(".binproto") {
        if bytes.starts_with(&[0x1f, 0x8b]) {
            return Err(format!("{name}: gzip-compressed; gunzip it first"));
        }
        let sub = stopgo_core::Submission::decode(bytes).map_err(|e| format!("{name}: {e}"))?;
        let method = sub.meta.unique_method_name.clone().unwrap_or(stem);
        (method, sub.scenario_rollouts)
    } else {
        let mut all = vec![];
        let mut reader = stopgo_core::io::records_from_bytes(name, bytes);
        while let Some(rec) = reader.next_record() {
            let rec = rec.map_err(|e| e.to_string())?;
            let r =
                stopgo_core::proto::ScenarioRollouts::decode(&rec.payload[..]).map_err(|e| {
                    format!(
                        "{name}: record #{} is not a ScenarioRollouts: {e}",
                        rec.index
                    )
                })?;
            all.push(stopgo_core::ScenarioRollouts::from(r));
        }
        (stem, all)
    };
    if out.1.is_empty() {
        return Err(format!("{name}: the submission holds no scenario rollouts"));
    }
    if let Some(r) = out
        .1
        .iter()
        .find(|r| r.scenario_id.is_empty() || r.joint_scenes.is_empty())
    {
        return Err(format!(
            "{name}: a ScenarioRollouts without {} (is this a submission?)",
            if r.scenario_id.is_empty() {
                "scenario_id"
            } else {
                "joint scenes"
            }
        ));
    }
    Ok(out)
}

/// One batch of in-page rollouts (run from a Web Worker; see `web/worker.js`).
#[wasm_bindgen]
pub struct SimRun(sim::Simulation);

#[wasm_bindgen]
impl SimRun {
    /// `scenario` is one encoded Scenario (from `Explorer::scenario_bytes`); `method` is
    /// `log`, `cv` or `idm`; `idm_json` IDM parameters (empty: defaults); `brake_json` an
    /// optional what-if `{"object_id":..,"from_step":..,"decel":..,"hold_steps":..}`;
    /// `horizon_steps` the simulated future (0: the log's).
    #[wasm_bindgen(constructor)]
    pub fn new(
        scenario: &[u8],
        method: &str,
        rollouts: usize,
        seed: u64,
        idm_json: &str,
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
        let policy = sim::make_policy(method, idm_json, brake).map_err(|e| JsError::new(&e))?;
        let horizon = (horizon_steps > 0).then_some(horizon_steps);
        sim::Simulation::new(scenario, policy, rollouts, seed, horizon)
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
    sim::score_json(&s, &r, method).map_err(|e| JsError::new(&e))
}

/// The page's speed colour for `speed` m/s (`rgb(...)`), for the legend.
#[wasm_bindgen(js_name = speedColor)]
pub fn speed_color(speed: f64) -> String {
    scene::speed_color(speed)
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
    let me_pose = me.poses.get(t).copied().flatten()?;
    let (c, h) = (me_pose.xy(), me_pose.heading);
    let fwd = DVec2::from_angle(h);
    scene
        .tracks
        .iter()
        .filter(|o| o.id != id)
        .filter_map(|o| {
            let d = o.poses.get(t).copied().flatten()?.xy() - c;
            let along = d.dot(fwd);
            (along > 0.0 && d.perp_dot(fwd).abs() < 1.8)
                .then(|| along - me.size[0] / 2.0 - o.size[0] / 2.0)
        })
        .min_by(f64::total_cmp)
}
