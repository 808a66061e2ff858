//! Drawing onto the page's canvases, from what the explorer hands over: the main view's panes
//! with the overview strip, the time-space diagrams and the vehicle chart.

use crate::render::{self, OVERVIEW_PX, Overlay};
use crate::scene::DrawnScene;
use crate::view::View;
use crate::{chart, timespace};
use glam::DVec2;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

/// Smallest default zoom, px/m (a 4.5 m car is 13 px).
const READABLE_SCALE: f64 = 3.0;

/// A canvas's 2d context scaled for the device pixel ratio, with its size in CSS pixels.
pub(crate) fn context(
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

/// Draws the main view's panes, each `(scene, view, y offset)` at `step`, clipped to its
/// rectangle; with more than one pane each is labelled and framed.
pub(crate) fn draw_panes(
    ctx: &web_sys::CanvasRenderingContext2d,
    panes: &[(&DrawnScene, View, f64)],
    step: f64,
    highlight: Option<i32>,
    ghosts: Option<&DrawnScene>,
) -> Result<(), JsValue> {
    let split = panes.len() > 1;
    for (i, &(sc, v, y)) in panes.iter().enumerate() {
        ctx.save();
        ctx.translate(0.0, y)?;
        ctx.begin_path();
        ctx.rect(0.0, 0.0, v.width, v.height);
        ctx.clip();
        render::draw_scene(ctx, &v, sc, step, Overlay { highlight, ghosts })?;
        if split {
            ctx.set_fill_style_str("#ffffff");
            ctx.set_font("bold 13px sans-serif");
            ctx.fill_text(if i == 0 { "logged" } else { "simulated" }, 10.0, 18.0)?;
            ctx.set_stroke_style_str("#888888");
            ctx.stroke_rect(0.0, 0.0, v.width, v.height);
        }
        ctx.restore();
    }
    Ok(())
}

/// Draws the overview strip of the whole road below the main view (at `y`, `w` wide), with
/// the main camera's `view` marked.
pub(crate) fn draw_overview(
    ctx: &web_sys::CanvasRenderingContext2d,
    w: f64,
    y: f64,
    scene: &DrawnScene,
    step: f64,
    view: &View,
) -> Result<(), JsValue> {
    let (lo, hi) = scene.bounds().unwrap_or((DVec2::ZERO, DVec2::ONE));
    let ov = View::fit(lo, hi, w, OVERVIEW_PX);
    render::draw_overview(ctx, &ov, y, scene, step, view)
}

/// Draws `diagram` into the canvas `canvas_id`.
pub(crate) fn draw_timespace(
    canvas_id: &str,
    dpr: f64,
    diagram: &timespace::Diagram,
) -> Result<(), JsValue> {
    let (ctx, w, h) = context(canvas_id, dpr)?;
    timespace::draw(&ctx, w, h, diagram)
}

/// The simulated diagram's canvas before there is a simulation.
pub(crate) fn draw_no_simulation(canvas_id: &str, dpr: f64) -> Result<(), JsValue> {
    let (ctx, w, h) = context(canvas_id, dpr)?;
    ctx.set_fill_style_str("#111418");
    ctx.fill_rect(0.0, 0.0, w, h);
    ctx.set_fill_style_str("#909090");
    ctx.set_font("12px sans-serif");
    ctx.fill_text("run a simulation to compare", 40.0, h / 2.0)
}

/// The selected vehicle in the log and (if any) the simulation, over `t_max` s, at time `now`.
pub(crate) struct VehicleChart<'a> {
    pub log: &'a DrawnScene,
    pub simulated: Option<&'a DrawnScene>,
    pub id: i32,
    pub t_max: f64,
    pub now: f64,
}

/// Speed and acceleration of the `selected` vehicle over time, logged vs simulated, into the
/// canvas `canvas_id`; a hint when no vehicle is selected.
pub(crate) fn draw_vehicle_chart(
    canvas_id: &str,
    dpr: f64,
    selected: Option<&VehicleChart>,
) -> Result<(), JsValue> {
    let (ctx, w, h) = context(canvas_id, dpr)?;
    ctx.set_fill_style_str("#111418");
    ctx.fill_rect(0.0, 0.0, w, h);
    ctx.set_font("12px sans-serif");
    let Some(&VehicleChart {
        log,
        simulated,
        id,
        t_max,
        now,
    }) = selected
    else {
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
    let simulated = simulated.and_then(series);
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
