//! The explorer's state (loaded scenarios, the selected one, camera, playback, what-if and
//! lanes), its wasm-bindgen methods and what lies under a pointer; [`crate::canvas`] draws what
//! these methods hand it.

use crate::canvas;
use crate::files::decode_file;
use crate::lanes::{self, Assignment, Lanes};
use crate::panic_hook;
use crate::render::OVERVIEW_PX;
use crate::scene::DrawnScene;
use crate::summary::ScenarioSummary;
use crate::timespace;
use crate::view::View;
use glam::DVec2;
use stopgo_core::Scenario;
use wasm_bindgen::prelude::*;

/// How the simulation is shown against the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mode {
    /// Simulated boxes over dashed outlines of the logged ones.
    Ghosts,
    /// Simulated only.
    Sim,
    /// Logged above, simulated below, one camera.
    Split,
}

/// Rollouts of a loaded submission file, by scenario id.
pub(crate) struct SubmissionRollouts {
    scenario_id: String,
    bytes: Vec<u8>,
}

/// The explorer's state: loaded scenarios, the selected one, the view and playback time.
#[wasm_bindgen]
pub struct Explorer {
    pub(crate) scenarios: Vec<Scenario>,
    pub(crate) summaries: Vec<ScenarioSummary>,
    pub(crate) selected: usize,
    pub(crate) log: Option<DrawnScene>,
    pub(crate) simulated: Option<DrawnScene>,
    pub(crate) lanes: Option<Lanes>,
    pub(crate) log_assign: Assignment,
    pub(crate) sim_assign: Assignment,
    pub(crate) ts_lane: usize,
    pub(crate) view: Option<View>,
    pub(crate) step: f64,
    pub(crate) follow: Option<i32>,
    pub(crate) vehicle: Option<i32>,
    pub(crate) brake: Option<i32>,
    pub(crate) mode: Mode,
    pub(crate) dpr: f64,
    pub(crate) canvas: String,
    pub(crate) submission: Vec<SubmissionRollouts>,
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
            let log = DrawnScene::from_log(s);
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
        let sim = self.simulated.as_ref().map_or(0, DrawnScene::num_steps);
        self.log.as_ref().map_or(0, DrawnScene::num_steps).max(sim)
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

    /// World `[x, y]` at the centre of the view (empty before the first draw).
    pub fn view_center(&self) -> Vec<f64> {
        self.view
            .map(|v| vec![v.center.x, v.center.y])
            .unwrap_or_default()
    }

    /// Height over width of the logged scene's bounding box (0 with nothing loaded).
    pub fn aspect(&self) -> f64 {
        let Some((lo, hi)) = self.log.as_ref().and_then(DrawnScene::bounds) else {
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
            self.view = Some(canvas::vehicles_view(scene, self.step, v.width, v.height));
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
        let sim = DrawnScene::from_rollout(s, &r, k)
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
            Err(_) => {
                NoiseConfig::from_json(config_json).map_err(|e| JsError::new(&e.to_string()))?
            }
        };
        let s = self
            .scenarios
            .get(self.selected)
            .ok_or_else(|| JsError::new("no scenario selected"))?;
        let observed =
            apply_to_scenario(s, &cfg, seed).map_err(|e| JsError::new(&e.to_string()))?;
        let log = DrawnScene::from_log(&observed);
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

    /// Reads a submission (`.binproto` SimAgentsChallengeSubmission, or a TFRecord of
    /// ScenarioRollouts) and keeps the rollouts of loaded scenarios. Returns JSON
    /// `{method, matched: [{scenario_id, index, rollouts}], unmatched}`.
    pub fn load_submission(&mut self, name: &str, bytes: &[u8]) -> Result<String, JsError> {
        let (method, all) =
            crate::files::decode_submission(name, bytes).map_err(|e| JsError::new(&e))?;
        let mut matched = vec![];
        let mut keep = vec![];
        let total = all.len();
        for r in all {
            if let Some(i) = self.scenarios.iter().position(|s| s.id == r.scenario_id) {
                use prost::Message;
                // refused here, not when scored: nothing of a bad file is shown
                crate::page_rollouts::check_rollouts(&self.scenarios[i], &r)
                    .map_err(|e| JsError::new(&format!("{name}: {e}")))?;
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

#[wasm_bindgen]
impl Explorer {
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

    /// Draws the current frame.
    pub fn draw(&mut self) -> Result<(), JsValue> {
        let (ctx, w, h) = canvas::context(&self.canvas, self.dpr)?;
        let Some(scene) = self.shown() else {
            ctx.clear_rect(0.0, 0.0, w, h);
            return Ok(());
        };
        let hm = (h - OVERVIEW_PX).max(40.0);
        let mut view = match self.view {
            Some(v) => v.resized(w, hm),
            None => canvas::vehicles_view(scene, self.step, w, hm),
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
        let ghosts = (self.mode == Mode::Ghosts && self.simulated.is_some())
            .then_some(self.log.as_ref())
            .flatten();
        canvas::draw_panes(&ctx, &self.panes(&view), self.step, highlight, ghosts)?;
        canvas::draw_overview(&ctx, w, hm, scene, self.step, &view)?;
        self.view = Some(view);
        Ok(())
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
            "gap": scene.gap_to_leader(tr.id, t),
            "lane": lane,
        })
        .to_string()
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
        let title = format!("logged · {label}");
        canvas::draw_timespace(
            log_id,
            self.dpr,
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
        match &self.simulated {
            Some(sim) => {
                let title = format!("simulated · {label}");
                canvas::draw_timespace(
                    sim_id,
                    self.dpr,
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
            None => canvas::draw_no_simulation(sim_id, self.dpr),
        }
    }

    /// Speed and acceleration of the selected vehicle over time, logged vs simulated, into
    /// the canvas `canvas_id`.
    pub fn draw_vehicle_chart(&self, canvas_id: &str) -> Result<(), JsValue> {
        let chart = match (&self.log, self.vehicle) {
            (Some(log), Some(id)) => Some(canvas::VehicleChart {
                log,
                simulated: self.simulated.as_ref(),
                id,
                t_max: (self.num_steps().max(2) - 1) as f64 * log.dt,
                now: self.step * log.dt,
            }),
            _ => None,
        };
        canvas::draw_vehicle_chart(canvas_id, self.dpr, chart.as_ref())
    }
}

impl Explorer {
    /// The scene being played: the simulation when one is shown, else the log.
    pub(crate) fn shown(&self) -> Option<&DrawnScene> {
        self.simulated.as_ref().or(self.log.as_ref())
    }

    /// Main-view panes: (scene, view, y offset) for each pane at the current mode.
    pub(crate) fn panes(&self, view: &View) -> Vec<(&DrawnScene, View, f64)> {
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

    /// The object under CSS pixel `(sx, sy)` of the main canvas: (scene, track index).
    pub(crate) fn hit(&self, sx: f64, sy: f64) -> Option<(&DrawnScene, usize)> {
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

    pub(crate) fn lane_at(&self, scene: &DrawnScene, i: usize, t: usize) -> Option<String> {
        let assign = if std::ptr::eq(scene, self.log.as_ref()?) {
            &self.log_assign
        } else {
            &self.sim_assign
        };
        let (c, _) = assign.get(i)?.get(t).copied().flatten()?;
        Some(self.lanes.as_ref()?.chains[c].label.clone())
    }
}
