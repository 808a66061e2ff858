//! Canvas drawing of a scene: road edges solid, lane lines dashed, lane centres faint, vehicles
//! as oriented boxes coloured by speed with a 1 s trail.

use crate::scene::{LineStyle, Scene, speed_color};
use crate::view::View;
use glam::DVec2;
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

/// Draws the map and every object at (fractional) step `step`.
pub fn draw_scene(
    ctx: &Ctx,
    view: &View,
    scene: &Scene,
    step: f64,
    highlight: Option<i32>,
) -> Result<(), JsValue> {
    ctx.set_fill_style_str("#1d2127");
    ctx.fill_rect(0.0, 0.0, view.width, view.height);
    for (style, pts) in &scene.map {
        let (color, width, pattern): (&str, f64, &[f64]) = match style {
            LineStyle::RoadEdge => ("#d8d8d8", 2.0, &[]),
            LineStyle::SolidLine => ("#c9c9a0", 1.2, &[]),
            LineStyle::BrokenLine => ("#b0b0b0", 1.0, &[8.0, 10.0]),
            LineStyle::LaneCenter => ("rgba(120,150,200,0.25)", 1.0, &[]),
            LineStyle::Area => ("rgba(200,200,120,0.35)", 1.0, &[]),
        };
        ctx.set_stroke_style_str(color);
        ctx.set_line_width(width);
        dash(ctx, pattern)?;
        polyline(ctx, view, pts, *style == LineStyle::Area);
    }
    dash(ctx, &[])?;
    let t = step.max(0.0).floor() as usize;
    let trail = (1.0 / scene.dt).round() as usize;
    for track in &scene.tracks {
        let Some(Some((pos, heading))) = track.poses.get(t).copied() else {
            continue;
        };
        // 1 s trail
        let from = t.saturating_sub(trail);
        let trail_pts: Vec<DVec2> = (from..=t)
            .filter_map(|k| track.poses.get(k).copied().flatten().map(|p| p.0))
            .collect();
        ctx.set_stroke_style_str("rgba(255,255,255,0.35)");
        ctx.set_line_width(1.5);
        if trail_pts.len() >= 2 {
            polyline(ctx, view, &trail_pts, false);
        }
        let speed = track.speed(t, scene.dt).unwrap_or(0.0);
        let c = view.to_screen(pos);
        ctx.save();
        ctx.translate(c.x, c.y)?;
        ctx.rotate(-heading)?;
        let (l, w) = (track.size[0] * view.scale, track.size[1] * view.scale);
        ctx.set_fill_style_str(&speed_color(speed));
        ctx.fill_rect(-l / 2.0, -w / 2.0, l, w);
        if highlight == Some(track.id) {
            ctx.set_stroke_style_str("#ffffff");
            ctx.set_line_width(2.0);
            ctx.stroke_rect(-l / 2.0 - 2.0, -w / 2.0 - 2.0, l + 4.0, w + 4.0);
        }
        ctx.restore();
    }
    Ok(())
}
