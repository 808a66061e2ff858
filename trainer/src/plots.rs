//! PNG plotting helpers shared by the subcommands (plotters, bitmap backend).
//!
//! Text uses DejaVu Sans read at run time from the system fonts; without it the plots are
//! drawn without any text.

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Font files tried in order.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Registers the font once; whether text can be drawn.
pub fn text_available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        let path = std::env::var("STOPGO_FONT")
            .ok()
            .into_iter()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()))
            .find(|p| Path::new(p).is_file());
        let Some(bytes) = path.and_then(|p| std::fs::read(p).ok()) else {
            tracing::warn!("no DejaVuSans.ttf found (set STOPGO_FONT): plots have no text");
            return false;
        };
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
    })
}

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("plotting failed: {e}")
}

/// Traffic speed colours relative to `vmax`: red (stopped) → yellow → green (at `vmax` and
/// above).
pub fn relative_speed_color(v: f64, vmax: f64) -> RGBColor {
    let t = (v / vmax.max(1e-9)).clamp(0.0, 1.0);
    let stops = [
        (0.0, (165.0, 0.0, 38.0)),
        (0.25, (244.0, 109.0, 67.0)),
        (0.5, (254.0, 224.0, 139.0)),
        (0.75, (166.0, 217.0, 106.0)),
        (1.0, (0.0, 104.0, 55.0)),
    ];
    let i = stops
        .iter()
        .rposition(|s| s.0 <= t)
        .unwrap_or(0)
        .min(stops.len() - 2);
    let (a, b) = (stops[i], stops[i + 1]);
    let u = (t - a.0) / (b.0 - a.0);
    let mix = |x: f64, y: f64| (x + u * (y - x)).round() as u8;
    RGBColor(mix(a.1.0, b.1.0), mix(a.1.1, b.1.1), mix(a.1.2, b.1.2))
}

/// Texts of a chart.
pub struct Labels<'a> {
    pub title: &'a str,
    pub x: &'a str,
    pub y: &'a str,
}

/// A bar chart of `(lo, hi, height)` bars, written as PNG.
pub fn bar_chart(
    path: &Path,
    size: (u32, u32),
    labels: &Labels,
    bars: &[(f64, f64, f64)],
) -> Result<()> {
    let text = text_available();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let x0 = bars.iter().map(|b| b.0).fold(f64::INFINITY, f64::min);
    let x1 = bars.iter().map(|b| b.1).fold(f64::NEG_INFINITY, f64::max);
    let (x0, x1) = if x0.is_finite() && x1 > x0 {
        (x0, x1)
    } else {
        (0.0, 1.0)
    };
    let ymax = bars.iter().map(|b| b.2).fold(0.0, f64::max).max(1e-9) * 1.05;
    let mut chart = cartesian(&root, text, labels, x0..x1, 0.0..ymax)?;
    chart
        .draw_series(bars.iter().map(|&(lo, hi, h)| {
            Rectangle::new([(lo, 0.0), (hi, h)], RGBColor(49, 130, 189).filled())
        }))
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Axes over `x` × `y` with the title, labels and light grid (no text without a font).
fn cartesian<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    text: bool,
    labels: &Labels,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
>
where
    DB::ErrorType: 'static,
{
    let mut b = ChartBuilder::on(area);
    b.margin(12);
    if text {
        b.caption(labels.title, ("sans-serif", 22))
            .x_label_area_size(42)
            .y_label_area_size(64);
    }
    let mut chart = b.build_cartesian_2d(x, y).map_err(err)?;
    mesh(&mut chart, text, labels)?;
    Ok(chart)
}

fn mesh<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    text: bool,
    labels: &Labels,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let mut m = chart.configure_mesh();
    m.light_line_style(RGBColor(235, 235, 235));
    if text {
        m.x_desc(labels.x)
            .y_desc(labels.y)
            .label_style(("sans-serif", 14));
    } else {
        m.x_labels(0).y_labels(0);
    }
    m.draw().map_err(err)
}

/// Options of [`speed_scatter`].
#[derive(Debug, Clone, Copy)]
pub struct Scatter {
    /// Speed (m/s) drawn in the top colour.
    pub vmax: f64,
    /// Point radius, pixels.
    pub point_size: u32,
    /// Axis ranges; the data's extent when `None`.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

impl Default for Scatter {
    fn default() -> Self {
        Scatter {
            vmax: 35.0,
            point_size: 1,
            x_range: None,
            y_range: None,
        }
    }
}

/// Points `(x, y, speed)` coloured by speed, with a colour bar; for trajectory plots and
/// time-space diagrams.
pub fn speed_scatter(
    path: &Path,
    size: (u32, u32),
    labels: &Labels,
    points: &[(f64, f64, f64)],
    opt: &Scatter,
) -> Result<()> {
    let Scatter {
        vmax,
        point_size,
        x_range,
        y_range,
    } = *opt;
    let text = text_available();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (plot, bar) = root.split_horizontally(size.0.saturating_sub(90));
    let extent = |f: fn(&(f64, f64, f64)) -> f64| {
        let lo = points.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = points.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        }
    };
    let (x0, x1) = x_range.unwrap_or_else(|| extent(|p| p.0));
    let (y0, y1) = y_range.unwrap_or_else(|| extent(|p| p.1));
    let mut chart = cartesian(&plot, text, labels, x0..x1, y0..y1)?;
    chart
        .draw_series(points.iter().map(|&(x, y, v)| {
            Circle::new((x, y), point_size, relative_speed_color(v, vmax).filled())
        }))
        .map_err(err)?;
    color_bar(&bar, vmax, text)?;
    root.present().map_err(err)?;
    Ok(())
}

fn color_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, vmax: f64, text: bool) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = (40i32, h as i32 - 50);
    let steps = 100;
    for i in 0..steps {
        let v = vmax * (steps - 1 - i) as f64 / (steps - 1) as f64;
        let y0 = top + (bottom - top) * i / steps;
        let y1 = top + (bottom - top) * (i + 1) / steps;
        area.draw(&Rectangle::new(
            [(10, y0), (30, y1 + 1)],
            relative_speed_color(v, vmax).filled(),
        ))
        .map_err(err)?;
    }
    if text {
        let style = ("sans-serif", 13).into_font();
        for k in 0..=4 {
            let v = vmax * f64::from(k) / 4.0;
            let y = bottom - (bottom - top) * k / 4;
            area.draw(&Text::new(format!("{v:.0}"), (36, y - 6), style.clone()))
                .map_err(err)?;
        }
        area.draw(&Text::new("m/s", (10, top - 24), style))
            .map_err(err)?;
    }
    Ok(())
}

/// Line series `(name, points)` on shared axes with a legend, written as PNG (histograms of
/// several datasets, learning curves).
pub fn line_chart(
    path: &Path,
    size: (u32, u32),
    labels: &Labels,
    series: &[(String, Vec<(f64, f64)>)],
    log_y: bool,
) -> Result<()> {
    let text = text_available();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let pts = || series.iter().flat_map(|s| s.1.iter());
    let fold = |f: fn(f64, f64) -> f64, init: f64, pick: fn(&(f64, f64)) -> f64| {
        pts().map(pick).filter(|v| v.is_finite()).fold(init, f)
    };
    let (x0, x1) = (
        fold(f64::min, f64::INFINITY, |p| p.0),
        fold(f64::max, f64::NEG_INFINITY, |p| p.0),
    );
    let (x0, x1) = if x0.is_finite() && x1 > x0 {
        (x0, x1)
    } else {
        (0.0, 1.0)
    };
    let tr = |y: f64| if log_y { y.max(1e-6).log10() } else { y };
    let ys = || pts().map(|p| tr(p.1)).filter(|v| v.is_finite());
    let y0 = ys().fold(f64::INFINITY, f64::min);
    let y1 = ys().fold(f64::NEG_INFINITY, f64::max);
    let (y0, y1) = if y0.is_finite() && y1 > y0 {
        (if log_y { y0 } else { y0.min(0.0) }, y1 + 0.05 * (y1 - y0))
    } else {
        (0.0, 1.0)
    };
    let mut chart = cartesian(&root, text, labels, x0..x1, y0..y1)?;
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    for (i, (name, p)) in series.iter().enumerate() {
        let c = palette[i % palette.len()];
        let s = chart
            .draw_series(LineSeries::new(
                p.iter()
                    .map(|&(x, y)| (x, tr(y)))
                    .filter(|q| q.1.is_finite()),
                c.stroke_width(2),
            ))
            .map_err(err)?;
        if text {
            s.label(name.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
            });
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_colours_run_red_to_green() {
        assert_eq!(relative_speed_color(0.0, 30.0), RGBColor(165, 0, 38));
        assert_eq!(relative_speed_color(30.0, 30.0), RGBColor(0, 104, 55));
        assert_eq!(relative_speed_color(99.0, 30.0), RGBColor(0, 104, 55));
        let mid = relative_speed_color(15.0, 30.0);
        assert_eq!(mid, RGBColor(254, 224, 139));
    }

    #[test]
    fn plots_are_written_as_png() {
        let dir = std::env::temp_dir().join(format!("stopgo-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let labels = Labels {
            title: "t",
            x: "x",
            y: "y",
        };
        let bars = bar_chart(
            &dir.join("b.png"),
            (400, 300),
            &labels,
            &[(0.0, 1.0, 3.0), (1.0, 2.0, 5.0)],
        );
        assert!(bars.is_ok(), "{bars:?}");
        let pts: Vec<(f64, f64, f64)> = (0..100)
            .map(|i| (i as f64, (i as f64).sin(), i as f64 * 0.3))
            .collect();
        speed_scatter(
            &dir.join("s.png"),
            (500, 300),
            &labels,
            &pts,
            &Scatter::default(),
        )
        .unwrap();
        for f in ["b.png", "s.png"] {
            let bytes = std::fs::read(dir.join(f)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
