//! Time-space diagram: position along the road (vertical) against time (horizontal), each
//! sample coloured by speed — the picture stop-and-go waves are read from.

use crate::scene::{Scene, speed_color};
use glam::DVec2;
use wasm_bindgen::JsValue;
use web_sys::CanvasRenderingContext2d as Ctx;

/// Samples `(t seconds, s metres, speed)` of every valid pose projected on `axis`.
pub fn samples(scene: &Scene, axis: DVec2) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    for tr in &scene.tracks {
        for (k, p) in tr.poses.iter().enumerate() {
            if let (Some((pos, _)), Some(v)) = (p, tr.speed(k, scene.dt)) {
                out.push((k as f64 * scene.dt, pos.dot(axis), v));
            }
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
/// Draws the diagram of `scene` into a `width × height` canvas with shared axis ranges.
pub fn draw(
    ctx: &Ctx,
    width: f64,
    height: f64,
    scene: &Scene,
    axis: DVec2,
    s_range: (f64, f64),
    title: &str,
    now: f64,
) -> Result<(), JsValue> {
    ctx.set_fill_style_str("#111418");
    ctx.fill_rect(0.0, 0.0, width, height);
    let t_max = (scene.num_steps().max(2) - 1) as f64 * scene.dt;
    let (s0, s1) = s_range;
    let span = (s1 - s0).max(1.0);
    let (left, bottom) = (36.0, 20.0);
    let pw = width - left - 6.0;
    let ph = height - bottom - 18.0;
    for (t, s, v) in samples(scene, axis) {
        let x = left + t / t_max * pw;
        let y = 18.0 + (1.0 - (s - s0) / span) * ph;
        ctx.set_fill_style_str(&speed_color(v));
        ctx.fill_rect(x - 1.0, y - 1.0, 2.5, 2.5);
    }
    ctx.set_fill_style_str("#e0e0e0");
    ctx.set_font("12px sans-serif");
    ctx.fill_text(title, left, 13.0)?;
    ctx.fill_text(&format!("{t_max:.0} s"), width - 34.0, height - 5.0)?;
    ctx.fill_text("0 s", left, height - 5.0)?;
    ctx.fill_text(&format!("{:.0} m", span), 2.0, 30.0)?;
    let x = left + (now / t_max).clamp(0.0, 1.0) * pw;
    ctx.set_stroke_style_str("rgba(255,255,255,0.6)");
    ctx.begin_path();
    ctx.move_to(x, 18.0);
    ctx.line_to(x, 18.0 + ph);
    ctx.stroke();
    Ok(())
}

/// The range of road positions over several scenes (so side-by-side plots share an axis).
pub fn s_range(scenes: &[&Scene], axis: DVec2) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for sc in scenes {
        for (_, s, _) in samples(sc, axis) {
            lo = lo.min(s);
            hi = hi.max(s);
        }
    }
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}
