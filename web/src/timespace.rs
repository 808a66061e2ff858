//! Time-space diagram of one lane: metres along the lane (vertical) against time
//! (horizontal), each vehicle a line coloured by speed — the picture stop-and-go waves and
//! what-if brakes are read from.

use crate::axes::{GRID_LINE, tick_step, ticks, value_grid};
use crate::lanes::Assignment;
use crate::scene::{DrawnScene, page_speed_color};
use wasm_bindgen::JsValue;
use web_sys::CanvasRenderingContext2d as Ctx;

/// One diagram to draw.
pub struct Diagram<'a> {
    pub scene: &'a DrawnScene,
    pub assign: &'a Assignment,
    pub chain: usize,
    /// Position range (m) shared by side-by-side diagrams.
    pub s_range: (f64, f64),
    /// Time axis end, s.
    pub t_max: f64,
    pub title: &'a str,
    /// Current time marker, s.
    pub now: f64,
    /// Objects drawn with a white outline (braking / selected vehicle).
    pub highlight: &'a [i32],
}

/// Range of positions (m) in `chain` over several scenes.
pub fn s_range(assigns: &[&Assignment], chain: usize) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for a in assigns {
        for (_, s) in a.iter().flatten().flatten().filter(|p| p.0 == chain) {
            lo = lo.min(*s);
            hi = hi.max(*s);
        }
    }
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

const LEFT: f64 = 54.0;
const TOP: f64 = 22.0;
const BOTTOM: f64 = 34.0;
const RIGHT: f64 = 10.0;
/// Tick labels.
const LABEL: &str = "#b8b8b8";

/// Draws `d` into a `width × height` (CSS px) canvas.
pub fn draw(ctx: &Ctx, width: f64, height: f64, d: &Diagram) -> Result<(), JsValue> {
    ctx.set_fill_style_str("#111418");
    ctx.fill_rect(0.0, 0.0, width, height);
    let (pw, ph) = (
        (width - LEFT - RIGHT).max(10.0),
        (height - TOP - BOTTOM).max(10.0),
    );
    let (s0, s1) = d.s_range;
    let span = (s1 - s0).max(1.0);
    let t_max = d.t_max.max(0.1);
    let x_of = |t: f64| LEFT + t / t_max * pw;
    let y_of = |s: f64| TOP + (1.0 - (s - s0) / span) * ph;
    // grid and ticks
    ctx.set_font("11px sans-serif");
    ctx.set_line_width(1.0);
    for t in ticks(0.0, t_max, tick_step(t_max, 8.0)) {
        let x = x_of(t);
        ctx.set_stroke_style_str(GRID_LINE);
        ctx.begin_path();
        ctx.move_to(x, TOP);
        ctx.line_to(x, TOP + ph);
        ctx.stroke();
        ctx.set_fill_style_str(LABEL);
        ctx.fill_text(&format!("{t:.0}"), x - 4.0, TOP + ph + 13.0)?;
    }
    value_grid(ctx, (LEFT, pw), (s0, s1), tick_step(span, 5.0), y_of, LABEL)?;
    // trajectories, highlighted ones last
    let order = d
        .scene
        .tracks
        .iter()
        .enumerate()
        .filter(|(_, tr)| !d.highlight.contains(&tr.id))
        .chain(
            d.scene
                .tracks
                .iter()
                .enumerate()
                .filter(|(_, tr)| d.highlight.contains(&tr.id)),
        );
    for (i, tr) in order {
        let Some(pts) = d.assign.get(i) else { continue };
        let hl = d.highlight.contains(&tr.id);
        for k in 0..pts.len().saturating_sub(1) {
            let (Some((ca, sa)), Some((cb, sb))) = (pts[k], pts[k + 1]) else {
                continue;
            };
            if ca != d.chain || cb != d.chain {
                continue;
            }
            let v = tr.speed(k, d.scene.dt).unwrap_or(0.0);
            let (xa, ya) = (x_of(k as f64 * d.scene.dt), y_of(sa));
            let (xb, yb) = (x_of((k + 1) as f64 * d.scene.dt), y_of(sb));
            if hl {
                ctx.set_stroke_style_str("#ffffff");
                ctx.set_line_width(4.5);
                ctx.begin_path();
                ctx.move_to(xa, ya);
                ctx.line_to(xb, yb);
                ctx.stroke();
            }
            ctx.set_stroke_style_str(&page_speed_color(v));
            ctx.set_line_width(2.0);
            ctx.begin_path();
            ctx.move_to(xa, ya);
            ctx.line_to(xb, yb);
            ctx.stroke();
        }
    }
    // history / future boundary and the current time
    let x = x_of(d.scene.current_index as f64 * d.scene.dt);
    ctx.set_stroke_style_str("rgba(255,255,255,0.25)");
    dashed_vertical(ctx, x, TOP, TOP + ph)?;
    let x = x_of(d.now.clamp(0.0, t_max));
    ctx.set_stroke_style_str("rgba(255,255,255,0.9)");
    ctx.set_line_width(1.5);
    ctx.begin_path();
    ctx.move_to(x, TOP);
    ctx.line_to(x, TOP + ph);
    ctx.stroke();
    // frame and labels
    ctx.set_stroke_style_str("#777777");
    ctx.set_line_width(1.0);
    ctx.stroke_rect(LEFT, TOP, pw, ph);
    ctx.set_fill_style_str("#e0e0e0");
    ctx.set_font("12px sans-serif");
    ctx.fill_text(d.title, LEFT, 15.0)?;
    ctx.fill_text("time (s)", LEFT + pw / 2.0 - 20.0, height - 5.0)?;
    ctx.save();
    ctx.translate(11.0, TOP + ph / 2.0 + 62.0)?;
    ctx.rotate(-std::f64::consts::FRAC_PI_2)?;
    ctx.fill_text("position along lane (m)", 0.0, 0.0)?;
    ctx.restore();
    Ok(())
}

fn dashed_vertical(ctx: &Ctx, x: f64, y0: f64, y1: f64) -> Result<(), JsValue> {
    let arr = js_sys::Array::of2(&JsValue::from_f64(4.0), &JsValue::from_f64(4.0));
    ctx.set_line_dash(&arr)?;
    ctx.begin_path();
    ctx.move_to(x, y0);
    ctx.line_to(x, y1);
    ctx.stroke();
    ctx.set_line_dash(&js_sys::Array::new())
}
