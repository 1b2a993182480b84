//! Plots of joint angles over time (the Fig. 7 analogue): one panel per joint, one curve per
//! reconstruction stage.

use std::path::Path;

use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
/// The colour type of [`Series`] and [`Curve`].
pub use plotters::style::RGBColor;
use vg_filter::{JOINT_NAMES, Motion};

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// A curve to draw: a label, a colour and the motion.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Line colour.
    pub color: RGBColor,
    /// Line width in pixels.
    pub width: u32,
    /// The motion, degrees.
    pub motion: &'a Motion,
}

/// The stage colours of the paper's Fig. 7: raw grey, filtered green, optimised cyan, final blue.
pub const STAGE_COLORS: [RGBColor; 4] = [
    RGBColor(150, 150, 150),
    RGBColor(40, 170, 60),
    RGBColor(0, 190, 210),
    RGBColor(30, 60, 200),
];

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled font cannot fail to parse; a failure would only lose the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draws with `$draw` on a PNG or SVG backend chosen by `$path`'s extension and writes the file.
/// (A macro: the two backends are different types, so one closure cannot take both.)
macro_rules! to_file {
    ($path:expr, $size:expr, |$root:ident| $draw:expr) => {{
        register_font();
        let path: &Path = $path;
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "png" => {
                let $root = BitMapBackend::new(path, $size).into_drawing_area();
                $draw?;
                $root
                    .present()
                    .with_context(|| format!("{}: cannot write the PNG", path.display()))?;
            }
            "svg" => {
                let $root = SVGBackend::new(path, $size).into_drawing_area();
                $draw?;
                $root
                    .present()
                    .with_context(|| format!("{}: cannot write the SVG", path.display()))?;
            }
            _ => bail!("{}: the plot must end in .png or .svg", path.display()),
        }
        Ok(())
    }};
}

/// Draws the joint-angle panels (5 fingers × 4 joints) of `series` into `path` (PNG or SVG,
/// chosen by the extension; the file is written as given, so pass a staging path).
pub fn plot_joints(path: &Path, title: &str, series: &[Series<'_>]) -> Result<()> {
    to_file!(path, (1800, 1500), |root| draw(&root, title, series))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    series: &[Series<'_>],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing failed: {e:?}");
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(70);
    top.draw(&Text::new(
        title.to_string(),
        (20, 12),
        ("sans-serif", 30).into_font(),
    ))
    .map_err(err)?;
    // legend
    let mut x = 20;
    for s in series {
        top.draw(&PathElement::new(
            vec![(x, 52), (x + 40, 52)],
            s.color.stroke_width(4),
        ))
        .map_err(err)?;
        top.draw(&Text::new(
            s.label.to_string(),
            (x + 48, 42),
            ("sans-serif", 20).into_font(),
        ))
        .map_err(err)?;
        x += 60 + 11 * s.label.len() as i32 + 30;
    }
    let panels = body.split_evenly((5, 4));
    for (j, panel) in panels.iter().enumerate() {
        let n = series.iter().map(|s| s.motion.len()).max().unwrap_or(1);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in series {
            for f in &s.motion.frames {
                lo = lo.min(f[j]);
                hi = hi.max(f[j]);
            }
        }
        if !(hi - lo).is_finite() || hi - lo < 1.0 {
            let mid = if lo.is_finite() { 0.5 * (lo + hi) } else { 0.0 };
            lo = mid - 1.0;
            hi = mid + 1.0;
        }
        let pad = 0.05 * (hi - lo);
        let mut chart = ChartBuilder::on(panel)
            .caption(JOINT_NAMES[j], ("sans-serif", 18))
            .margin(6)
            .x_label_area_size(24)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..n as f64, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(5)
            .y_labels(5)
            .label_style(("sans-serif", 13))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}°"))
            .draw()
            .map_err(err)?;
        for s in series {
            chart
                .draw_series(LineSeries::new(
                    s.motion
                        .frames
                        .iter()
                        .enumerate()
                        .map(|(t, f)| (t as f64, f[j])),
                    s.color.stroke_width(s.width),
                ))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// One curve of a [`Panel`].
pub struct Curve {
    /// Legend label.
    pub label: String,
    /// Line colour.
    pub color: RGBColor,
    /// The points, in x order. Non-finite points are left out.
    pub points: Vec<(f64, f64)>,
}

/// One chart: a title, axis labels and its curves.
pub struct Panel {
    /// Caption.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The curves.
    pub curves: Vec<Curve>,
    /// Draw a marker on every point (for sweeps with few points).
    pub markers: bool,
}

/// A palette for curves: distinct, readable on white.
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(30, 60, 200),
    RGBColor(220, 60, 40),
    RGBColor(40, 160, 60),
    RGBColor(150, 60, 190),
    RGBColor(230, 150, 0),
    RGBColor(0, 170, 200),
];

/// Draws `panels` side by side (up to three a row) into `path` (PNG or SVG by extension; the
/// file is written as given, so pass a staging path).
pub fn plot_panels(path: &Path, title: &str, panels: &[Panel]) -> Result<()> {
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (560 * cols as u32, 70 + 420 * rows as u32);
    to_file!(path, size, |root| draw_panels(
        &root,
        title,
        panels,
        (rows, cols)
    ))
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    grid: (usize, usize),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing failed: {e:?}");
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(60);
    top.draw(&Text::new(
        title.to_string(),
        (20, 16),
        ("sans-serif", 28).into_font(),
    ))
    .map_err(err)?;
    let areas = body.split_evenly(grid);
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let pts = || {
            panel
                .curves
                .iter()
                .flat_map(|c| c.points.iter())
                .filter(|(x, y)| x.is_finite() && y.is_finite())
        };
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !(x1 - x0).is_finite() || x1 - x0 <= 0.0 {
            let m = if x0.is_finite() { x0 } else { 0.0 };
            (x0, x1) = (m - 1.0, m + 1.0);
        }
        if !(y1 - y0).is_finite() || y1 - y0 <= 1e-12 {
            let m = if y0.is_finite() { y0 } else { 0.0 };
            (y0, y1) = (m - 1.0, m + 1.0);
        }
        let pad = 0.06 * (y1 - y0);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .label_style(("sans-serif", 14))
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|v| {
                if v.abs() >= 10_000.0 {
                    format!("{:.0}k", v / 1000.0)
                } else if v.abs() >= 10.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                }
            })
            .draw()
            .map_err(err)?;
        for c in &panel.curves {
            let p: Vec<(f64, f64)> = c
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            let color = c.color;
            chart
                .draw_series(LineSeries::new(p.clone(), color.stroke_width(2)))
                .map_err(err)?
                .label(c.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            if panel.markers {
                chart
                    .draw_series(p.iter().map(|&xy| Circle::new(xy, 4, color.filled())))
                    .map_err(err)?;
            }
        }
        if panel.curves.len() > 1 || panel.curves.iter().any(|c| !c.label.is_empty()) {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(err)?;
        }
    }
    Ok(())
}
