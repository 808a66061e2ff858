//! A small line chart (one quantity over time, logged vs simulated) for the selected vehicle.

use crate::axes::{tick_step, ticks, value_grid};
use wasm_bindgen::JsValue;
use web_sys::CanvasRenderingContext2d as Ctx;

/// `(t seconds, value)` samples.
pub type Series = Vec<(f64, f64)>;

pub const LOGGED: &str = "#c8c8c8";
pub const SIMULATED: &str = "#4fc3f7";
/// Tick labels.
const LABEL: &str = "#b0b0b0";

#[allow(clippy::too_many_arguments)]
/// Draws `logged` and `simulated` `(t, value)` series into the band `(top, width, height)`;
/// the value axis covers the data and at least `min_range`.
pub fn draw(
    ctx: &Ctx,
    (top, width, height): (f64, f64, f64),
    t_max: f64,
    now: f64,
    title: &str,
    logged: Option<&[(f64, f64)]>,
    simulated: Option<&[(f64, f64)]>,
    min_range: (f64, f64),
) -> Result<(), JsValue> {
    let (left, right, pad_top, pad_bottom) = (44.0, 10.0, 18.0, 18.0);
    let (pw, ph) = (
        (width - left - right).max(10.0),
        (height - pad_top - pad_bottom).max(10.0),
    );
    let all = logged.into_iter().chain(simulated).flatten();
    let (lo, hi) = all.fold(min_range, |(lo, hi), &(_, v)| (lo.min(v), hi.max(v)));
    let span = (hi - lo).max(1e-6);
    let t_max = t_max.max(0.1);
    let x_of = |t: f64| left + t / t_max * pw;
    let y_of = |v: f64| top + pad_top + (1.0 - (v - lo) / span) * ph;
    ctx.set_font("11px sans-serif");
    value_grid(ctx, (left, pw), (lo, hi), tick_step(span, 3.0), y_of, LABEL)?;
    for t in ticks(0.0, t_max, tick_step(t_max, 8.0)) {
        ctx.set_fill_style_str(LABEL);
        ctx.fill_text(
            &format!("{t:.0} s"),
            x_of(t) - 6.0,
            top + pad_top + ph + 13.0,
        )?;
    }
    for (series, color) in [(logged, LOGGED), (simulated, SIMULATED)] {
        let Some(pts) = series else { continue };
        ctx.set_stroke_style_str(color);
        ctx.set_line_width(1.8);
        ctx.begin_path();
        for (i, &(t, v)) in pts.iter().enumerate() {
            if i == 0 {
                ctx.move_to(x_of(t), y_of(v));
            } else {
                ctx.line_to(x_of(t), y_of(v));
            }
        }
        ctx.stroke();
    }
    ctx.set_stroke_style_str("rgba(255,255,255,0.85)");
    ctx.set_line_width(1.0);
    ctx.begin_path();
    ctx.move_to(x_of(now.clamp(0.0, t_max)), top + pad_top);
    ctx.line_to(x_of(now.clamp(0.0, t_max)), top + pad_top + ph);
    ctx.stroke();
    ctx.set_stroke_style_str("#666666");
    ctx.stroke_rect(left, top + pad_top, pw, ph);
    ctx.set_fill_style_str("#e0e0e0");
    ctx.set_font("12px sans-serif");
    ctx.fill_text(title, left, top + 13.0)?;
    ctx.set_fill_style_str(LOGGED);
    ctx.fill_text("— logged", left + pw - 150.0, top + 13.0)?;
    ctx.set_fill_style_str(SIMULATED);
    ctx.fill_text("— simulated", left + pw - 80.0, top + 13.0)
}
