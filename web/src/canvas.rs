//! The explorer on its canvases: the main view with its overview strip, time-space diagrams
//! and the vehicle chart, and what lies under a pointer.

use crate::explorer::{Explorer, Mode};
use crate::render::{self, OVERVIEW_PX, Overlay};
use crate::scene::DrawnScene;
use crate::view::View;
use crate::{chart, lanes::Assignment, timespace};
use glam::DVec2;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

/// Smallest default zoom, px/m (a 4.5 m car is 13 px).
const READABLE_SCALE: f64 = 3.0;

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

/// The default camera: centred on the window with the most vehicles at `step`, at least
/// [`READABLE_SCALE`] px/m.
pub(crate) fn vehicles_view(scene: &DrawnScene, step: f64, w: f64, h: f64) -> View {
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
        let series = |scene: &DrawnScene| -> Option<(chart::Series, chart::Series)> {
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
