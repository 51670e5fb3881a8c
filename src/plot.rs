//! SVG figures with `plotters`: the case study's time histories (one or several runs overlaid)
//! and work-precision diagrams. No external program is involved; SVG text needs no fonts.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::model::Outputs;
use crate::sim::Simulation;

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

type Panel = (&'static str, &'static str, fn(&Outputs) -> f64);

/// The case study's figures: stick angle, CVT ratio, speed, distance, battery charge and
/// voltage, currents, torques.
const PANELS: [Panel; 9] = [
    ("stick angle", "deg", |o| o.stick_angle),
    ("CVT ratio m", "-", |o| o.gear_ratio),
    ("speed", "m/s", |o| o.speed),
    ("distance", "m", |o| o.distance),
    ("battery charge q_batt", "C", |o| o.battery_charge),
    ("battery voltage", "V", |o| o.battery_voltage),
    ("motor current i", "A", |o| o.motor_current),
    ("torque on the wheels e7", "N*m", |o| o.wheel_torque),
    ("brake torque", "N*m", |o| o.brake_torque),
];

fn plot_error<E: std::error::Error + Send + Sync>(
    path: &Path,
    err: DrawingAreaErrorKind<E>,
) -> Error {
    Error::Io {
        path: path.into(),
        source: std::io::Error::other(err.to_string()),
    }
}

/// Range with a margin, never empty, never infinite.
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    // Halved so the span and the margin cannot overflow.
    let (lo, hi) = (lo.max(-f64::MAX / 4.0), hi.min(f64::MAX / 4.0));
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - pad, hi + pad)
}

/// Time histories of one or more runs, a panel per output, runs overlaid with a legend,
/// written to `path` (drawn in memory first: a failure leaves the file as it was).
pub fn time_histories(path: &Path, title: &str, runs: &[(&str, &Simulation)]) -> Result<()> {
    let svg = time_histories_svg(title, runs).map_err(|e| rendering_error(path, e))?;
    write_file(path, &svg)
}

/// [`time_histories`] as SVG text.
pub fn time_histories_svg(title: &str, runs: &[(&str, &Simulation)]) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1500, 1150)).into_drawing_area();
        draw_histories(&root, title, runs).map_err(in_memory)?;
        root.present().map_err(in_memory)?;
    }
    Ok(svg)
}

fn in_memory<E: std::error::Error + Send + Sync>(err: DrawingAreaErrorKind<E>) -> Error {
    plot_error(Path::new("<svg>"), err)
}

fn rendering_error(path: &Path, e: Error) -> Error {
    match e {
        Error::Io { source, .. } => Error::Io {
            path: path.into(),
            source,
        },
        other => other,
    }
}

fn write_file(path: &Path, svg: &str) -> Result<()> {
    std::fs::write(path, svg).map_err(|source| Error::Io {
        path: path.into(),
        source,
    })
}

fn draw_histories<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    runs: &[(&str, &Simulation)],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 22))?;
    let t_max = runs
        .iter()
        .filter_map(|(_, s)| s.last())
        .map(|s| s.out.t)
        .fold(0.0, f64::max);
    let t0 = runs
        .iter()
        .filter_map(|(_, s)| s.samples.first())
        .map(|s| s.out.t)
        .fold(t_max, f64::min);
    for (panel, (area, (name, unit, get))) in
        root.split_evenly((3, 3)).iter().zip(PANELS).enumerate()
    {
        let values = runs
            .iter()
            .flat_map(|(_, s)| s.samples.iter().map(|x| get(&x.out)));
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (lo, hi) = padded(lo, hi);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name} [{unit}]"), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(62)
            .build_cartesian_2d(t0..t_max.max(t0 + 1e-9 * t0.abs().max(1.0)), lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (k, (label, sim)) in runs.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let series = chart.draw_series(LineSeries::new(
                sim.samples.iter().map(|s| (s.out.t, get(&s.out))),
                ShapeStyle::from(&color).stroke_width(2),
            ))?;
            if runs.len() > 1 && panel == 0 {
                series
                    .label(*label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            }
        }
        // One legend, in the stick-angle panel's empty lower left (θ ≥ 0 until the brakes).
        if runs.len() > 1 && panel == 0 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK.mix(0.3))
                .label_font(("sans-serif", 13))
                .draw()?;
        }
    }
    Ok(())
}

/// Labels for a log axis: 1, 2 and 5 times a power of ten, the rest left blank so the ticks
/// stay readable however many decades the axis spans.
fn nice_log_label(v: &f64) -> String {
    let exponent = v.abs().log10().floor();
    let mantissa = (v / 10f64.powf(exponent)).round();
    if [1.0, 2.0, 5.0].contains(&mantissa) && ((v / 10f64.powf(exponent)) - mantissa).abs() < 0.05 {
        format!("{v:.0e}")
    } else {
        String::new()
    }
}

/// One line of a log-log diagram: a label and its `(x, y)` points.
pub type Series = (String, Vec<(f64, f64)>);

/// A log-log diagram with one line (and markers) per series, written to `path` (drawn in
/// memory first).
pub fn log_log(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> Result<()> {
    let svg = log_log_svg(title, x_desc, y_desc, series).map_err(|e| rendering_error(path, e))?;
    write_file(path, &svg)
}

/// [`log_log`] as SVG text.
pub fn log_log_svg(title: &str, x_desc: &str, y_desc: &str, series: &[Series]) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 650)).into_drawing_area();
        draw_log_log(&root, title, x_desc, y_desc, series).map_err(in_memory)?;
        root.present().map_err(in_memory)?;
    }
    Ok(svg)
}

fn draw_log_log<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let positive = series
        .iter()
        .flat_map(|(_, p)| p.iter())
        .filter(|(x, y)| *x > 0.0 && *y > 0.0);
    let (mut xl, mut xh, mut yl, mut yh) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for &(x, y) in positive {
        xl = xl.min(x);
        xh = xh.max(x);
        yl = yl.min(y);
        yh = yh.max(y);
    }
    if !(xl.is_finite() && yl.is_finite()) {
        (xl, xh, yl, yh) = (1e-6, 1.0, 1e-12, 1.0);
    }
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (xl / 1.5..xh * 1.5).log_scale(),
            (yl / 3.0..yh * 3.0).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(30)
        .y_labels(12)
        .x_label_formatter(&nice_log_label)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    for (k, (label, points)) in series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .collect();
        chart
            .draw_series(LineSeries::new(
                pts.iter().copied(),
                ShapeStyle::from(&color).stroke_width(2),
            ))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .draw()?;
    Ok(())
}

/// One panel of [`panels_svg`]: caption, unit, and its labelled series of (t, value) points.
pub type SeriesPanel<'a> = (&'a str, &'a str, Vec<(&'a str, Vec<(f64, f64)>)>);

/// Panels of time series in one column (a drive cycle's trace and achieved speed, stick,
/// current, SOC), series overlaid with a legend, as SVG text.
pub fn panels_svg(title: &str, panels: &[SeriesPanel<'_>]) -> Result<String> {
    let mut svg = String::new();
    {
        let height = 60 + 260 * panels.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (1400, height)).into_drawing_area();
        draw_panels(&root, title, panels).map_err(in_memory)?;
        root.present().map_err(in_memory)?;
    }
    Ok(svg)
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[SeriesPanel<'_>],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 22))?;
    let points = || {
        panels
            .iter()
            .flat_map(|p| p.2.iter().flat_map(|s| s.1.iter()))
    };
    let t0 = points().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let t1 = points().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let (t0, t1) = if t0 < t1 { (t0, t1) } else { (0.0, 1.0) };
    for (area, (name, unit, series)) in root.split_evenly((panels.len(), 1)).iter().zip(panels) {
        let (lo, hi) = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let (lo, hi) = padded(lo, hi);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name} [{unit}]"), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(62)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (k, (label, pts)) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(1)))?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        if series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
    }
    Ok(())
}
