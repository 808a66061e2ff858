//! Canvas drawing of a scene: road edges solid, lane lines dashed (in metres, so the pattern
//! scales with zoom), lane centres faint, vehicles as true-scale boxes with a heading chevron,
//! coloured by speed, with a 1 s trail; logged poses as ghost outlines; scale bar; overview.

use crate::scene::{DrawnScene, LineStyle, page_speed_color};
use crate::view::View;
use glam::DVec2;
use stopgo_core::geometry::Pose;
use wasm_bindgen::JsValue;
use web_sys::CanvasRenderingContext2d as Ctx;

fn dash(ctx: &Ctx, pattern: &[f64]) -> Result<(), JsValue> {
    let arr = js_sys::Array::new();
    for p in pattern {
        arr.push(&JsValue::from_f64(*p));
    }
    ctx.set_line_dash(&arr)
}

fn polyline(ctx: &Ctx, view: &View, pts: &[DVec2], close: bool) {
    ctx.begin_path();
    for (i, p) in pts.iter().enumerate() {
        let s = view.to_screen(*p);
        if i == 0 {
            ctx.move_to(s.x, s.y);
        } else {
            ctx.line_to(s.x, s.y);
        }
    }
    if close {
        ctx.close_path();
    }
    ctx.stroke();
}

/// What to draw besides the scene itself.
#[derive(Debug, Clone, Copy, Default)]
pub struct Overlay<'a> {
    /// Followed / selected object (outlined).
    pub highlight: Option<i32>,
    /// Logged scene drawn as ghost outlines under the simulated one.
    pub ghosts: Option<&'a DrawnScene>,
}

/// Draws the map of `scene`.
pub fn draw_map(ctx: &Ctx, view: &View, scene: &DrawnScene) -> Result<(), JsValue> {
    // 3 m dashes, 9 m gaps (US freeway marking); solid but faint when that is under 3 px.
    let (d, g) = (3.0 * view.scale, 9.0 * view.scale);
    for (style, pts) in &scene.map {
        let (color, width, pattern): (&str, f64, Vec<f64>) = match style {
            LineStyle::RoadEdge => ("#d8d8d8", 2.0, vec![]),
            LineStyle::SolidLine => ("#d6c870", 1.4, vec![]),
            LineStyle::BrokenLine if d >= 3.0 => ("#c8c8c8", 1.2, vec![d, g]),
            LineStyle::BrokenLine => ("rgba(200,200,200,0.55)", 1.0, vec![]),
            LineStyle::LaneCenter => ("rgba(120,150,200,0.22)", 1.0, vec![]),
            LineStyle::Area => ("rgba(200,200,120,0.35)", 1.0, vec![]),
        };
        ctx.set_stroke_style_str(color);
        ctx.set_line_width(width);
        dash(ctx, &pattern)?;
        polyline(ctx, view, pts, *style == LineStyle::Area);
    }
    dash(ctx, &[])
}

/// Box length and width on screen: true scale, at least 2 × 1.5 px so far views show dots.
fn box_px(size: [f64; 2], scale: f64) -> (f64, f64) {
    ((size[0] * scale).max(2.0), (size[1] * scale).max(1.5))
}

/// Draws the map and every object at (fractional) step `step`.
pub fn draw_scene(
    ctx: &Ctx,
    view: &View,
    scene: &DrawnScene,
    step: f64,
    overlay: Overlay,
) -> Result<(), JsValue> {
    ctx.set_fill_style_str("#1d2127");
    ctx.fill_rect(0.0, 0.0, view.width, view.height);
    draw_map(ctx, view, scene)?;
    let t = step.max(0.0).floor() as usize;
    if let Some(log) = overlay.ghosts {
        ctx.set_stroke_style_str("rgba(235,235,235,0.75)");
        ctx.set_line_width(1.0);
        dash(ctx, &[3.0, 2.0])?;
        for track in &log.tracks {
            let Some(Some(pose)) = track.poses.get(t).copied() else {
                continue;
            };
            let (c, heading) = (view.to_screen(pose.xy()), pose.heading);
            let (l, w) = box_px(track.size, view.scale);
            ctx.save();
            ctx.translate(c.x, c.y)?;
            ctx.rotate(-heading)?;
            ctx.stroke_rect(-l / 2.0, -w / 2.0, l, w);
            ctx.restore();
        }
        dash(ctx, &[])?;
    }
    let trail = (1.0 / scene.dt).round() as usize;
    for track in &scene.tracks {
        let Some(Some(pose)) = track.poses.get(t).copied() else {
            continue;
        };
        let (pos, heading) = (pose.xy(), pose.heading);
        let from = t.saturating_sub(trail);
        let trail_pts: Vec<DVec2> = (from..=t)
            .filter_map(|k| track.poses.get(k).copied().flatten().map(Pose::xy))
            .collect();
        ctx.set_stroke_style_str("rgba(255,255,255,0.3)");
        ctx.set_line_width(1.5);
        if trail_pts.len() >= 2 {
            polyline(ctx, view, &trail_pts, false);
        }
        let speed = track.speed(t, scene.dt).unwrap_or(0.0);
        let c = view.to_screen(pos);
        ctx.save();
        ctx.translate(c.x, c.y)?;
        ctx.rotate(-heading)?;
        let (l, w) = box_px(track.size, view.scale);
        ctx.set_fill_style_str(&page_speed_color(speed));
        ctx.fill_rect(-l / 2.0, -w / 2.0, l, w);
        if l >= 8.0 {
            // heading: a chevron at the front
            ctx.set_stroke_style_str("rgba(0,0,0,0.65)");
            ctx.set_line_width((w / 8.0).clamp(1.0, 3.0));
            ctx.begin_path();
            ctx.move_to(l / 2.0 - w * 0.6, -w * 0.35);
            ctx.line_to(l / 2.0 - w * 0.15, 0.0);
            ctx.line_to(l / 2.0 - w * 0.6, w * 0.35);
            ctx.stroke();
            ctx.set_line_width(1.0);
            ctx.stroke_rect(-l / 2.0, -w / 2.0, l, w);
        }
        if overlay.highlight == Some(track.id) {
            ctx.set_stroke_style_str("#ffffff");
            ctx.set_line_width(2.0);
            ctx.stroke_rect(-l / 2.0 - 3.0, -w / 2.0 - 3.0, l + 6.0, w + 6.0);
        }
        ctx.restore();
    }
    scale_bar(ctx, view)
}

/// A "10 m"-style bar in the bottom-left corner.
fn scale_bar(ctx: &Ctx, view: &View) -> Result<(), JsValue> {
    let target = 120.0 / view.scale;
    let m = [
        1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0,
    ]
    .into_iter()
    .rfind(|&m| m <= target)
    .unwrap_or(1.0);
    let (x, y, px) = (12.0, view.height - 12.0, m * view.scale);
    ctx.set_stroke_style_str("#e8e8e8");
    ctx.set_line_width(2.0);
    ctx.begin_path();
    ctx.move_to(x, y - 5.0);
    ctx.line_to(x, y);
    ctx.line_to(x + px, y);
    ctx.line_to(x + px, y - 5.0);
    ctx.stroke();
    ctx.set_fill_style_str("#e8e8e8");
    ctx.set_font("12px sans-serif");
    ctx.fill_text(&format!("{m:.0} m"), x + 4.0, y - 6.0)
}

/// Height of the overview strip, px.
pub const OVERVIEW_PX: f64 = 44.0;

/// The whole road as a strip at the bottom of the canvas (`ov` fits it), vehicles as dots,
/// and the main view's window as a rectangle.
pub fn draw_overview(
    ctx: &Ctx,
    ov: &View,
    top: f64,
    scene: &DrawnScene,
    step: f64,
    main: &View,
) -> Result<(), JsValue> {
    ctx.save();
    ctx.translate(0.0, top)?;
    ctx.set_fill_style_str("#0c0e12");
    ctx.fill_rect(0.0, 0.0, ov.width, ov.height);
    for (style, pts) in &scene.map {
        if *style == LineStyle::RoadEdge {
            ctx.set_stroke_style_str("#8a8a8a");
            ctx.set_line_width(1.0);
            polyline(ctx, ov, pts, false);
        }
    }
    let t = step.max(0.0).floor() as usize;
    for track in &scene.tracks {
        if let Some(Some(p)) = track.poses.get(t).copied() {
            let s = ov.to_screen(p.xy());
            ctx.set_fill_style_str(&page_speed_color(track.speed(t, scene.dt).unwrap_or(0.0)));
            ctx.fill_rect(s.x - 1.5, s.y - 1.5, 3.0, 3.0);
        }
    }
    let (lo, hi) = main.visible();
    let (a, b) = (ov.to_screen(lo), ov.to_screen(hi));
    ctx.set_stroke_style_str("#ffffff");
    ctx.set_line_width(1.5);
    let (x0, x1) = (a.x.min(b.x).max(1.0), a.x.max(b.x).min(ov.width - 1.0));
    let (y0, y1) = (a.y.min(b.y).max(1.0), a.y.max(b.y).min(ov.height - 1.0));
    ctx.stroke_rect(x0, y0, (x1 - x0).max(2.0), (y1 - y0).max(2.0));
    ctx.set_fill_style_str("#bbbbbb");
    ctx.set_font("11px sans-serif");
    ctx.fill_text("overview (click to jump)", 6.0, 12.0)?;
    ctx.restore();
    Ok(())
}
