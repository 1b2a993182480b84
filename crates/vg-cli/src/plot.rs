//! Plots of joint angles over time (the Fig. 7 analogue): one panel per joint, one curve per
//! reconstruction stage.

use std::path::Path;

use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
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

/// Draws the joint-angle panels (5 fingers × 4 joints) of `series` into `path` (PNG or SVG,
/// chosen by the extension; the file is written as given, so pass a staging path).
pub fn plot_joints(path: &Path, title: &str, series: &[Series<'_>]) -> Result<()> {
    register_font();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let size = (1800, 1500);
    match ext.as_str() {
        "png" => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root, title, series)?;
            root.present()
                .with_context(|| format!("{}: cannot write the PNG", path.display()))?;
        }
        "svg" => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw(&root, title, series)?;
            root.present()
                .with_context(|| format!("{}: cannot write the SVG", path.display()))?;
        }
        _ => bail!("{}: the plot must end in .png or .svg", path.display()),
    }
    Ok(())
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
