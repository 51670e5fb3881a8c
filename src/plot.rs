//! Figures with `plotters`, as SVG or PNG: the case study's time histories (one or several
//! runs overlaid, any choice of outputs) and log-log diagrams (work-precision, cost against δ).
//! No external program is involved.
//!
//! Both formats are drawn at a higher internal resolution than they are shown at (SVG 4×,
//! through its `viewBox`; PNG 2×, averaged down), so lines are placed to a fraction of a
//! pixel and ramps are not staircases. PNG text uses the DejaVu Sans font built into the
//! library, so a PNG looks the same on every machine.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::combinators::BindKeyPoints;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::model::Outputs;
use crate::report::Short;
use crate::sim::{SimOptions, Simulation};

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Internal resolution of an SVG figure: coordinates to a quarter pixel.
const SVG_SCALE: u32 = 4;
/// Internal resolution of a PNG figure, averaged down to the shown size.
const PNG_SCALE: u32 = 2;

/// DejaVu Sans (its licence is `assets/fonts/DejaVuSans-LICENSE.txt`): the text of every
/// figure is measured with it, and PNG text drawn in it.
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is built in and known to parse; a failure would only leave text out.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A figure's file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Scalable vector graphics (text as text).
    Svg,
    /// A PNG image.
    Png,
}

impl Format {
    /// The format a path's extension names (`.svg` or `.png`, any case); anything else is
    /// an error naming the path.
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            _ => Err(Error::invalid(
                "plot file",
                path.display(),
                "must end in .svg or .png",
            )),
        }
    }
}

/// One panel of a time-history figure: an output, by the name of its CSV column.
#[derive(Clone, Copy)]
pub struct Panel {
    /// The output's name (its CSV column).
    pub name: &'static str,
    /// The panel's caption.
    pub caption: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// Where the value is in a sample's outputs.
    pub value: fn(&Outputs) -> f64,
}

impl std::fmt::Debug for Panel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

macro_rules! panel {
    ($name:ident, $caption:expr, $unit:expr) => {
        Panel {
            name: stringify!($name),
            caption: $caption,
            unit: $unit,
            value: |o| o.$name,
        }
    };
}

/// Every output a panel can show, by name.
pub const PANELS: [Panel; 17] = [
    panel!(stick_angle, "stick angle", "deg"),
    panel!(gear_ratio, "CVT ratio m", "-"),
    panel!(speed, "speed", "m/s"),
    panel!(distance, "distance", "m"),
    panel!(battery_charge, "battery charge q_batt", "C"),
    panel!(battery_voltage, "battery voltage", "V"),
    panel!(motor_current, "motor current i", "A"),
    panel!(wheel_torque, "torque on the wheels e7", "N*m"),
    panel!(brake_torque, "brake torque", "N*m"),
    panel!(battery_current, "battery current (+ charging)", "A"),
    panel!(battery_power, "battery power (+ discharging)", "W"),
    panel!(state_of_charge, "state of charge", "-"),
    panel!(motor_speed, "motor speed", "rad/s"),
    panel!(motor_torque, "motor torque", "N*m"),
    panel!(road_load_force, "road load force", "N"),
    panel!(net_charge_drawn, "net charge drawn", "C"),
    panel!(energy_battery, "battery energy delivered", "J"),
];

/// The case study's figures: stick angle, CVT ratio, speed, distance, battery charge and
/// voltage, currents, torques (the first nine of [`PANELS`]).
pub fn default_panels() -> Vec<Panel> {
    PANELS[..9].to_vec()
}

/// The panels named (CSV column names, e.g. `speed,battery_current`), in that order. An
/// unknown or repeated name is an error listing the valid ones.
pub fn panels(names: &[impl AsRef<str>]) -> Result<Vec<Panel>> {
    let mut chosen: Vec<Panel> = Vec::new();
    for name in names {
        let name = name.as_ref().trim();
        let valid = || {
            let all: Vec<&str> = PANELS.iter().map(|p| p.name).collect();
            format!("valid: {}", all.join(", "))
        };
        let panel = PANELS
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| Error::invalid("plot variable", format!("'{name}'"), valid()))?;
        if chosen.iter().any(|p| p.name == name) {
            return Err(Error::invalid("plot variable", name, "is named twice"));
        }
        chosen.push(*panel);
    }
    if chosen.is_empty() {
        return Err(Error::invalid(
            "plot variables",
            "(none)",
            "name at least one",
        ));
    }
    Ok(chosen)
}

/// How a run was made, for a title: the solver and tolerance, and each option that differs
/// from the defaults (atol, output step, Jacobian).
pub fn solver_description(options: &SimOptions) -> String {
    let defaults = SimOptions::default();
    let mut s = format!("{} at rtol {:e}", options.solver, options.rtol);
    if let Some(atol) = options.atol {
        s.push_str(&format!(", atol {atol:e}"));
    }
    if options.output_step != defaults.output_step {
        s.push_str(&format!(", output step {} s", Short(options.output_step)));
    }
    if options.cvode.jacobian != defaults.cvode.jacobian {
        s.push_str(", difference-quotient Jacobian");
    }
    s
}

fn plot_error<E: std::error::Error + Send + Sync>(err: DrawingAreaErrorKind<E>) -> Error {
    Error::Io {
        path: "<figure>".into(),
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

/// A figure that can be drawn on any backend, every length multiplied by the internal scale.
trait Figure {
    /// `bitmap`: plotters' raster lines have no joins worth the name (a sharp turn of a wide
    /// line spikes far past its point), so lines are drawn segment by segment, joints rounded.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        k: u32,
        bitmap: bool,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

/// A polyline of width `width` through `points` on `chart`.
fn polyline<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    points: Vec<(X::ValueType, Y::ValueType)>,
    color: RGBColor,
    width: u32,
    bitmap: bool,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: Ranged,
    Y: Ranged,
    X::ValueType: Clone + 'static,
    Y::ValueType: Clone + 'static,
{
    if !bitmap {
        chart.draw_series(std::iter::once(PathElement::new(
            points,
            color.stroke_width(width),
        )))?;
        return Ok(());
    }
    chart.draw_series(
        points
            .windows(2)
            .map(|w| PathElement::new(w.to_vec(), color.stroke_width(width))),
    )?;
    let r = (width / 2).max(1);
    chart.draw_series(
        points
            .iter()
            .map(|p| Circle::new(p.clone(), r, color.filled())),
    )?;
    Ok(())
}

/// Tick labels of a linear axis spanning `span`: as many decimals as its ticks need, no
/// trailing zeros.
fn linear_label(span: f64) -> impl Fn(&f64) -> String {
    let step = (span / 8.0).abs().max(f64::MIN_POSITIVE);
    let decimals = (-step.log10().floor()).clamp(0.0, 12.0) as usize;
    move |v: &f64| {
        let text = format!("{v:.decimals$}");
        let text = if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        };
        if text == "-0" { "0".into() } else { text }
    }
}

/// Draw `figure` at `size` (shown pixels) in `format`.
fn render(format: Format, size: (u32, u32), figure: &impl Figure) -> Result<Vec<u8>> {
    register_font();
    match format {
        Format::Svg => {
            let k = SVG_SCALE;
            let mut svg = String::new();
            {
                let root =
                    SVGBackend::with_string(&mut svg, (size.0 * k, size.1 * k)).into_drawing_area();
                figure.draw(&root, k, false).map_err(plot_error)?;
                root.present().map_err(plot_error)?;
            }
            // Shown at the nominal size; the viewBox keeps the finer coordinates.
            let inner = format!("width=\"{}\" height=\"{}\"", size.0 * k, size.1 * k);
            let shown = format!("width=\"{}\" height=\"{}\"", size.0, size.1);
            Ok(svg.replacen(&inner, &shown, 1).into_bytes())
        }
        Format::Png => {
            let k = PNG_SCALE;
            let (w, h) = (size.0 * k, size.1 * k);
            let mut pixels = vec![255u8; (w * h * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
                figure.draw(&root, k, true).map_err(plot_error)?;
                root.present().map_err(plot_error)?;
            }
            encode_png(&downsample(&pixels, w, h, k), size.0, size.1)
        }
    }
}

/// Average `k`×`k` blocks of an RGB image `w`×`h`.
fn downsample(pixels: &[u8], w: u32, h: u32, k: u32) -> Vec<u8> {
    let (w, h, k) = (w as usize, h as usize, k as usize);
    let (ow, oh) = (w / k, h / k);
    let mut out = vec![0u8; ow * oh * 3];
    for y in 0..oh {
        for x in 0..ow {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..k {
                    for dx in 0..k {
                        sum += u32::from(pixels[((y * k + dy) * w + x * k + dx) * 3 + c]);
                    }
                }
                out[(y * ow + x) * 3 + c] = ((sum + (k * k / 2) as u32) / (k * k) as u32) as u8;
            }
        }
    }
    out
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let io = |e: png::EncodingError| Error::Io {
        path: "<png>".into(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(io)?;
        writer.write_image_data(rgb).map_err(io)?;
        writer.finish().map_err(io)?;
    }
    Ok(bytes)
}

/// Write `bytes` to `path` through a temporary file beside it, renamed over it when complete:
/// a failure leaves an existing file as it was.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |source| Error::Io {
        path: path.into(),
        source,
    };
    let name = path
        .file_name()
        .ok_or_else(|| io(std::io::Error::other("not a file name")))?;
    let mut temp_name = std::ffi::OsString::from(".");
    temp_name.push(name);
    temp_name.push(format!(".{}.evsim-tmp", std::process::id()));
    let temp = path.with_file_name(temp_name);
    let result = std::fs::write(&temp, bytes).and_then(|()| std::fs::rename(&temp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result.map_err(io)
}

/// Draw the title (one line per `\n`) and return the area below it.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    size: u32,
    k: u32,
) -> std::result::Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let mut y = (6 * k) as i32;
    for (n, line) in title.lines().enumerate() {
        let px = if n == 0 { size * k } else { (size - 5) * k };
        let style = TextStyle::from(("sans-serif", px).into_font())
            .color(&BLACK)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ));
        root.draw_text(line, &style, ((w / 2) as i32, y))?;
        y += (px as f64 * 1.35) as i32;
    }
    Ok(root.split_vertically(y + (4 * k) as i32).1)
}

/// Time histories of runs, a panel per output, runs overlaid with a legend, written to
/// `path` as SVG or PNG by its extension (drawn in memory first, then written atomically).
pub fn time_histories(path: &Path, title: &str, runs: &[(&str, &Simulation)]) -> Result<()> {
    let bytes = render_time_histories(Format::from_path(path)?, title, runs, &default_panels())?;
    write_atomically(path, &bytes)
}

/// [`time_histories`] of the default panels as SVG text.
pub fn time_histories_svg(title: &str, runs: &[(&str, &Simulation)]) -> Result<String> {
    let bytes = render_time_histories(Format::Svg, title, runs, &default_panels())?;
    String::from_utf8(bytes).map_err(|e| Error::Io {
        path: "<svg>".into(),
        source: std::io::Error::other(e),
    })
}

/// Time histories of `panels` in `format`: three panels a row (fewer if there are fewer).
pub fn render_time_histories(
    format: Format,
    title: &str,
    runs: &[(&str, &Simulation)],
    panels: &[Panel],
) -> Result<Vec<u8>> {
    let n = panels.len().max(1) as u32;
    let cols = n.min(3);
    let rows = n.div_ceil(cols);
    let title_lines = title.lines().count().max(1) as u32;
    let size = (cols * 500, rows * 355 + 20 + 28 * title_lines);
    let figure = Histories {
        title,
        runs,
        panels,
        grid: (rows, cols),
    };
    render(format, size, &figure)
}

struct Histories<'a> {
    title: &'a str,
    runs: &'a [(&'a str, &'a Simulation)],
    panels: &'a [Panel],
    grid: (u32, u32),
}

impl Figure for Histories<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        k: u32,
        bitmap: bool,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let runs = self.runs;
        let root = titled(root, self.title, 22, k)?;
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
        let t1 = t_max.max(t0 + 1e-9 * t0.abs().max(1.0));
        let areas = root.split_evenly((self.grid.0 as usize, self.grid.1 as usize));
        for (index, (area, panel)) in areas.iter().zip(self.panels).enumerate() {
            let values = runs
                .iter()
                .flat_map(|(_, s)| s.samples.iter().map(|x| (panel.value)(&x.out)));
            let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
            let (lo, hi) = padded(lo, hi);
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} [{}]", panel.caption, panel.unit),
                    ("sans-serif", 16 * k),
                )
                .margin(8 * k)
                // Tick labels and the axis description one above the other.
                .x_label_area_size(46 * k)
                .y_label_area_size(64 * k)
                .build_cartesian_2d(t0..t1, lo..hi)?;
            let x_label = linear_label(t1 - t0);
            let y_label = linear_label(hi - lo);
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .x_label_formatter(&x_label)
                .y_label_formatter(&y_label)
                .x_labels(8)
                .y_labels(7)
                .label_style(("sans-serif", 12 * k))
                .axis_desc_style(("sans-serif", 13 * k))
                .set_all_tick_mark_size(5 * k)
                .axis_style(BLACK.stroke_width(k))
                .bold_line_style(BLACK.mix(0.12).stroke_width(k))
                .light_line_style(WHITE.mix(0.0))
                .draw()?;
            for (n, (label, sim)) in runs.iter().enumerate() {
                let color = PALETTE[n % PALETTE.len()];
                let points = sim
                    .samples
                    .iter()
                    .map(|s| (s.out.t, (panel.value)(&s.out)))
                    .collect();
                polyline(&mut chart, points, color, 2 * k, bitmap)?;
                if runs.len() > 1 && index == 0 {
                    // The legend's entry, drawn where nothing shows (the first point).
                    let first = sim
                        .samples
                        .first()
                        .map(|s| (s.out.t, (panel.value)(&s.out)));
                    let l = 18 * k as i32;
                    chart
                        .draw_series(first.map(|p| Circle::new(p, 0, color.filled())))?
                        .label(*label)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + l, y)], color.stroke_width(2 * k))
                        });
                }
            }
            // One legend, in the first panel's lower left (θ ≥ 0 until the brakes).
            if runs.len() > 1 && index == 0 {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerLeft)
                    .margin(6 * k)
                    .legend_area_size(26 * k)
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK.mix(0.3).stroke_width(k))
                    .label_font(("sans-serif", 13 * k))
                    .draw()?;
            }
        }
        Ok(())
    }
}

/// Ticks for a log axis over `[lo, hi]` (0 < lo < hi): powers of ten where the axis spans
/// several decades, 1-2-5 within fewer, every digit within one, and evenly spaced values
/// where the span is less than a factor of about 3 — at least two ticks at any span.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let sets: [&[f64]; 3] = [
        &[1.0],
        &[1.0, 2.0, 5.0],
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    ];
    for set in sets {
        let ticks: Vec<f64> = (a..=b)
            .flat_map(|e| set.iter().map(move |m| m * 10f64.powi(e)))
            .filter(|v| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12))
            .collect();
        if ticks.len() >= 4 {
            // Every other decade where there are too many to read.
            let stride = ticks.len().div_ceil(14);
            return ticks.into_iter().step_by(stride).collect();
        }
    }
    // Evenly spaced, on a round step.
    let raw = (hi - lo) / 4.0;
    let magnitude = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * magnitude);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|n| n as f64 * step).collect()
}

/// A tick label on a log axis: three significant digits at most, in e-notation.
fn log_label(v: &f64) -> String {
    let text = format!("{v:.2e}");
    match text.split_once('e') {
        Some((mantissa, exponent)) => {
            let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
            format!("{mantissa}e{exponent}")
        }
        None => text,
    }
}

/// One line of a log-log diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Its legend.
    pub label: String,
    /// The points, `(x, y)`; those not positive on both axes are left out.
    pub points: Vec<(f64, f64)>,
    /// The x of each point that failed (no y): marked with a cross along the bottom.
    pub failed: Vec<f64>,
}

/// A log-log diagram with one line (and markers) per series, written to `path` as SVG or
/// PNG by its extension (drawn in memory first, then written atomically).
pub fn log_log(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> Result<()> {
    let bytes = render_log_log(Format::from_path(path)?, title, x_desc, y_desc, series)?;
    write_atomically(path, &bytes)
}

/// [`log_log`] as SVG text.
pub fn log_log_svg(title: &str, x_desc: &str, y_desc: &str, series: &[Series]) -> Result<String> {
    let bytes = render_log_log(Format::Svg, title, x_desc, y_desc, series)?;
    String::from_utf8(bytes).map_err(|e| Error::Io {
        path: "<svg>".into(),
        source: std::io::Error::other(e),
    })
}

/// [`log_log`] in `format`.
pub fn render_log_log(
    format: Format,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> Result<Vec<u8>> {
    let title_lines = title.lines().count().max(1) as u32;
    let figure = LogLog {
        title,
        x_desc,
        y_desc,
        series,
    };
    render(format, (900, 640 + 26 * title_lines), &figure)
}

struct LogLog<'a> {
    title: &'a str,
    x_desc: &'a str,
    y_desc: &'a str,
    series: &'a [Series],
}

/// The range of the positive values, `None` if there is none.
fn positive_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold(None, |r, v| match r {
            None => Some((v, v)),
            Some((lo, hi)) => Some((v.min(lo), v.max(hi))),
        })
}

/// A log range around `[lo, hi]` widened by `factor` on either side.
fn log_range(range: Option<(f64, f64)>, fallback: (f64, f64), factor: f64) -> (f64, f64) {
    let (lo, hi) = range.unwrap_or(fallback);
    (lo / factor, hi * factor)
}

impl Figure for LogLog<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        k: u32,
        bitmap: bool,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let root = titled(root, self.title, 20, k)?;
        let points = || self.series.iter().flat_map(|s| s.points.iter());
        let xs = points()
            .filter(|(_, y)| *y > 0.0)
            .map(|p| p.0)
            .chain(self.series.iter().flat_map(|s| s.failed.iter().copied()));
        let (xl, xh) = log_range(positive_range(xs), (1e-6, 1.0), 1.5);
        let ys = points().filter(|(x, _)| *x > 0.0).map(|p| p.1);
        let (yl, yh) = log_range(positive_range(ys), (1e-12, 1.0), 3.0);
        let x_axis = (xl..xh).log_scale().with_key_points(log_ticks(xl, xh));
        let y_axis = (yl..yh).log_scale().with_key_points(log_ticks(yl, yh));
        let mut chart = ChartBuilder::on(&root)
            .margin(12 * k)
            .x_label_area_size(46 * k)
            .y_label_area_size(74 * k)
            .build_cartesian_2d(x_axis, y_axis)?;
        chart
            .configure_mesh()
            .x_desc(self.x_desc)
            .y_desc(self.y_desc)
            .x_label_formatter(&log_label)
            .y_label_formatter(&log_label)
            .label_style(("sans-serif", 12 * k))
            .axis_desc_style(("sans-serif", 14 * k))
            .set_all_tick_mark_size(5 * k)
            .axis_style(BLACK.stroke_width(k))
            .bold_line_style(BLACK.mix(0.12).stroke_width(k))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        let l = 18 * k as i32;
        // Crosses along the bottom, a row per series so none hides another.
        let failed_y = |n: usize| yl * (yh / yl).powf(0.03 + 0.035 * n as f64);
        for (n, s) in self.series.iter().enumerate() {
            let color = PALETTE[n % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
                .collect();
            polyline(&mut chart, pts.clone(), color, 2 * k, bitmap)?;
            chart
                .draw_series(pts.first().map(|&p| Circle::new(p, 0, color.filled())))?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + l, y)], color.stroke_width(2 * k))
                });
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4 * k, color.filled())))?;
            let failed: Vec<f64> = s
                .failed
                .iter()
                .copied()
                .filter(|x| *x > 0.0 && x.is_finite())
                .collect();
            if !failed.is_empty() {
                let r = 6 * k as i32;
                chart
                    .draw_series(
                        failed
                            .iter()
                            .map(|&x| Cross::new((x, failed_y(n)), r, color.stroke_width(2 * k))),
                    )?
                    .label(format!("{}: failed ({})", s.label, failed.len()))
                    .legend(move |(x, y)| Cross::new((x + l / 2, y), r, color.stroke_width(2 * k)));
            }
        }
        // Upper left: slow and inaccurate, where no solver is.
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .margin(8 * k)
            .legend_area_size(26 * k)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3).stroke_width(k))
            .label_font(("sans-serif", 13 * k))
            .draw()?;
        Ok(())
    }
}

/// A tornado chart of a run's normalised sensitivities `p/Y · dY/dp`: a panel per result,
/// the parameters' bars ranked by size, the largest on top (positive to the right).
pub fn tornado_svg(title: &str, sensitivities: &crate::sim::Sensitivities) -> Result<String> {
    register_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1400, 1250)).into_drawing_area();
        draw_tornado(&root, title, sensitivities).map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

fn draw_tornado<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    s: &crate::sim::Sensitivities,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 22))?;
    for (area, out) in root.split_evenly((3, 2)).iter().zip(&s.outputs) {
        let mut bars: Vec<(&str, f64)> = s
            .sensitivities
            .iter()
            .filter(|x| x.output == out.name)
            .filter_map(|x| Some((x.parameter, x.normalized.filter(|v| v.is_finite())?)))
            .collect();
        bars.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        // A result within the run's absolute tolerance of 0 has no normalised sensitivity.
        let caption = if bars.is_empty() {
            format!(
                "{} = {:.3e}: not resolved, no p/Y dY/dp",
                out.name, out.value
            )
        } else {
            format!("{} = {:.6e}", out.name, out.value)
        };
        let widest = bars.iter().map(|b| b.1.abs()).fold(0.0, f64::max);
        let x_max = if widest > 0.0 { 1.15 * widest } else { 1.0 };
        let n = bars.len().max(1) as f64;
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(34)
            .y_label_area_size(10)
            .build_cartesian_2d(-x_max..x_max, 0.0..n)?;
        chart
            .configure_mesh()
            .x_desc("p/Y · dY/dp")
            .x_label_formatter(&|v| {
                let v = if v.abs() < 1e-12 * x_max { 0.0 } else { *v };
                if v != 0.0 && !(1e-2..1e4).contains(&v.abs()) {
                    format!("{v:.1e}")
                } else {
                    let text = format!("{v:.4}");
                    text.trim_end_matches('0').trim_end_matches('.').to_string()
                }
            })
            .y_labels(0)
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        let positive = PALETTE[0];
        let negative = PALETTE[1];
        chart.draw_series(bars.iter().enumerate().map(|(k, (_, v))| {
            let top = n - k as f64;
            let color = if *v >= 0.0 { positive } else { negative };
            Rectangle::new([(0.0, top - 0.85), (*v, top - 0.15)], color.filled())
        }))?;
        // The parameter's name on the other side of the axis from its bar, its value at
        // the bar's end.
        chart.draw_series(bars.iter().enumerate().map(|(k, (name, v))| {
            let y = n - k as f64 - 0.5;
            let (x, h) = if *v >= 0.0 {
                (-0.02 * x_max, plotters::style::text_anchor::HPos::Right)
            } else {
                (0.02 * x_max, plotters::style::text_anchor::HPos::Left)
            };
            Text::new(
                format!("{name} ({v:+.3e})"),
                (x, y),
                ("sans-serif", 12).into_font().into_text_style(area).pos(
                    plotters::style::text_anchor::Pos::new(
                        h,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                ),
            )
        }))?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.0, n)],
            BLACK.mix(0.6),
        )))?;
    }
    Ok(())
}

/// One panel of [`panels_svg`]: caption, unit, and its labelled series of (t, value) points.
pub type SeriesPanel<'a> = (&'a str, &'a str, Vec<(&'a str, Vec<(f64, f64)>)>);

/// Panels of time series in one column (a drive cycle's trace and achieved speed, stick,
/// current, SOC), series overlaid with a legend, as SVG text.
pub fn panels_svg(title: &str, panels: &[SeriesPanel<'_>]) -> Result<String> {
    register_font();
    let mut svg = String::new();
    {
        let height = 60 + 260 * panels.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (1400, height)).into_drawing_area();
        draw_panels(&root, title, panels).map_err(plot_error)?;
        root.present().map_err(plot_error)?;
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
            .x_label_area_size(40)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_label_any_span() {
        for (lo, hi) in [
            (1e-12, 1.0),
            (2e-4, 9e-3),
            (3e-3, 8e-3),
            (1.01, 1.2),
            (5e3, 5.5e3),
        ] {
            let ticks = log_ticks(lo, hi);
            assert!(ticks.len() >= 2, "{lo}..{hi}: {ticks:?}");
            assert!(ticks.len() <= 15, "{lo}..{hi}: {ticks:?}");
            assert!(
                ticks
                    .iter()
                    .all(|t| *t >= lo * (1.0 - 1e-9) && *t <= hi * (1.0 + 1e-9))
            );
            assert!(ticks.windows(2).all(|w| w[0] < w[1]));
        }
    }

    #[test]
    fn log_labels_are_short() {
        assert_eq!(log_label(&1e-5), "1e-5");
        assert_eq!(log_label(&2.5e-3), "2.5e-3");
        assert_eq!(log_label(&0.015), "1.5e-2");
    }

    #[test]
    fn formats_by_extension() {
        assert_eq!(
            Format::from_path(Path::new("a.SVG")).ok(),
            Some(Format::Svg)
        );
        assert_eq!(
            Format::from_path(Path::new("a.png")).ok(),
            Some(Format::Png)
        );
        assert!(Format::from_path(Path::new("a.pdf")).is_err());
        assert!(Format::from_path(Path::new("png")).is_err());
    }

    #[test]
    fn downsampling_averages_blocks() {
        // 2×2 blocks of one black and three white pixels average to 191.
        let mut px = vec![255u8; 4 * 2 * 3];
        px[..3].fill(0);
        let out = downsample(&px, 4, 2, 2);
        assert_eq!(out, vec![191, 191, 191, 255, 255, 255]);
    }

    #[test]
    fn panels_by_name() {
        let p = panels(&["speed", "battery_current"]).expect("valid names");
        assert_eq!(p[0].name, "speed");
        assert_eq!(p[1].name, "battery_current");
        let err = panels(&["sped"]).unwrap_err().to_string();
        assert!(
            err.contains("speed") && err.contains("energy_battery"),
            "{err}"
        );
        assert!(panels(&["speed", "speed"]).is_err());
        // Every panel reads the output of its name.
        let o = Outputs {
            speed: 3.0,
            ..Outputs::default()
        };
        assert_eq!((panels(&["speed"]).expect("speed")[0].value)(&o), 3.0);
    }
}
