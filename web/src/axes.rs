//! Axis ticks and grid lines shared by the vehicle chart ([`crate::chart`]) and the time-space
//! diagram ([`crate::timespace`]).

use wasm_bindgen::JsValue;
use web_sys::CanvasRenderingContext2d as Ctx;

/// Colour of the faint grid lines.
pub const GRID_LINE: &str = "rgba(255,255,255,0.08)";

/// A round tick step giving about `n` ticks over `span`.
pub fn tick_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(1e-9);
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * mag)
}

/// Tick values `first, first + step, …` up to `last` (with 1e-9 slack), each the previous plus
/// `step`.
pub fn ticks(first: f64, last: f64, step: f64) -> impl Iterator<Item = f64> {
    std::iter::successors(Some(first), move |v| Some(v + step))
        .take_while(move |&v| v <= last + 1e-9)
}

/// The value axis of a plot `width` wide from `left`: at each multiple of `step` in `(lo, hi)`
/// a grid line across, and the value right-aligned left of the plot in `label_color`.
pub fn value_grid(
    ctx: &Ctx,
    (left, width): (f64, f64),
    (lo, hi): (f64, f64),
    step: f64,
    y_of: impl Fn(f64) -> f64,
    label_color: &str,
) -> Result<(), JsValue> {
    for v in ticks((lo / step).ceil() * step, hi, step) {
        let y = y_of(v);
        ctx.set_stroke_style_str(GRID_LINE);
        ctx.begin_path();
        ctx.move_to(left, y);
        ctx.line_to(left + width, y);
        ctx.stroke();
        ctx.set_fill_style_str(label_color);
        ctx.set_text_align("right");
        ctx.fill_text(&format!("{v:.0}"), left - 4.0, y + 4.0)?;
        ctx.set_text_align("left");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round() {
        assert_eq!(tick_step(9.0, 8.0), 2.0);
        assert_eq!(tick_step(30.0, 8.0), 5.0);
        assert_eq!(tick_step(800.0, 5.0), 200.0);
        assert_eq!(tick_step(0.5, 5.0), 0.1);
    }

    /// `ticks` gives the values the accumulating `while` loops it replaced gave.
    #[test]
    fn ticks_are_the_summed_steps() {
        for (first, last, step) in [(0.0, 7.9, 0.1), (-3.0, 2.0, 0.2), (100.0, 900.0, 200.0)] {
            let mut summed = Vec::new();
            let mut v = first;
            while v <= last + 1e-9 {
                summed.push(v);
                v += step;
            }
            assert_eq!(ticks(first, last, step).collect::<Vec<_>>(), summed);
        }
    }
}
