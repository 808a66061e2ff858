//! Time-space diagram: mean speed over (time, position along the road), as PNG.

use crate::plots::{relative_speed_color, text_available};
use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;
use stopgo_core::data::waves::SpeedField;

/// Colour scale top, m/s (free flow and above is dark green).
const VMAX: f64 = 33.0;

/// Draws `field` (time on x in minutes, position on y in km, downstream up) into `path`.
/// `title` goes above the plot; `marks` are labelled positions (e.g. the on-ramp), metres.
pub fn write_png(
    path: &Path,
    field: &SpeedField,
    title: &str,
    marks: &[(f64, &str)],
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow!("plotting {}: {e}", path.display());
    let (w, h) = (1400u32, 700u32);
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (plot_area, legend) = root.split_horizontally(w - 80);
    let minutes = field.n_t as f64 * field.dt / 60.0;
    let s1 = field.s0 + field.n_s as f64 * field.ds;
    let text = text_available();
    let mut builder = ChartBuilder::on(&plot_area);
    builder
        .margin(15)
        .x_label_area_size(if text { 45 } else { 5 });
    builder.y_label_area_size(if text { 60 } else { 5 });
    if text {
        builder.caption(title, ("sans-serif", 22));
    }
    let mut chart = builder
        .build_cartesian_2d(0.0..minutes, field.s0 / 1000.0..s1 / 1000.0)
        .map_err(|e| err(&e))?;
    if text {
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("time (min)")
            .y_desc("position along the road (km, direction of travel up)")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| err(&e))?;
    }
    // Aggregate cells into at most ~1 rectangle per pixel column / row.
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let bt = field.n_t.div_ceil(pw.max(1) as usize).max(1);
    let bs = field.n_s.div_ceil(ph.max(1) as usize).max(1);
    let mut rects = Vec::new();
    for jb in (0..field.n_t).step_by(bt) {
        for ib in (0..field.n_s).step_by(bs) {
            let (mut sum, mut n) = (0.0, 0usize);
            for j in jb..(jb + bt).min(field.n_t) {
                for i in ib..(ib + bs).min(field.n_s) {
                    if let Some(v) = field.mean(i, j) {
                        sum += v;
                        n += 1;
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let t0 = jb as f64 * field.dt / 60.0;
            let t1 = (jb + bt) as f64 * field.dt / 60.0;
            let y0 = (field.s0 + ib as f64 * field.ds) / 1000.0;
            let y1 = (field.s0 + (ib + bs) as f64 * field.ds) / 1000.0;
            let c = relative_speed_color(sum / n as f64, VMAX);
            rects.push(Rectangle::new([(t0, y0), (t1, y1)], c.filled()));
        }
    }
    chart.draw_series(rects).map_err(|e| err(&e))?;
    for &(s, label) in marks {
        let y = s / 1000.0;
        chart
            .draw_series(LineSeries::new(
                [(0.0, y), (minutes, y)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| err(&e))?;
        if text {
            chart
                .draw_series([Text::new(
                    label.to_string(),
                    (minutes * 0.005, y),
                    ("sans-serif", 14),
                )])
                .map_err(|e| err(&e))?;
        }
    }
    // Colour bar: 0 (bottom) .. VMAX m/s (top).
    let steps = 50i32;
    let (top, bottom) = (60i32, h as i32 - 80);
    let cell = (bottom - top) / steps;
    for k in 0..steps {
        let v = VMAX * f64::from(k) / f64::from(steps - 1);
        let y = bottom - (k + 1) * cell;
        legend
            .draw(&Rectangle::new(
                [(20, y), (40, y + cell)],
                relative_speed_color(v, VMAX).filled(),
            ))
            .map_err(|e| err(&e))?;
    }
    if text {
        let style = ("sans-serif", 14).into_font();
        for (label, y) in [
            ("0", bottom - 8),
            (&format!("{VMAX:.0}") as &str, top - 20),
            ("m/s", top - 40),
        ] {
            legend
                .draw(&Text::new(label.to_string(), (44, y), style.clone()))
                .map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
