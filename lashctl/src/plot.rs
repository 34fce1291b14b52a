//! PNG plots of traces and Bode diagrams, rendered in pure Rust.
//!
//! Drawing is done by `plotters`' bitmap backend into memory, text by `ab_glyph` with
//! DejaVu Sans embedded from the `dejavu` crate, and the PNG is encoded by `png`: no system
//! library and no installed font is needed, so a fresh machine with only the Rust toolchain
//! draws the same pixels. The file is written in one piece once the picture is complete, so a
//! plot that fails leaves no half-written file behind.
//!
//! Both plots take any input without panicking: rows with a non-finite time are left out,
//! a non-finite value breaks its line, a constant signal gets an axis around its value, and
//! input with nothing to put on the horizontal axis is a [`PlotError`].
//!
//! Font: DejaVu Sans 2.37 (the `dejavu` crate ships the upstream TTF files). Its licence is
//! the Bitstream Vera Fonts licence plus public-domain DejaVu changes: free to use, copy,
//! embed and redistribute with the software, provided the copyright notice stays with the
//! font files (it does, inside the crate).

use std::error::Error;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use lashless::analysis::trace::TraceRow;
use lashless::control::design::{BodePoint, Margins};
use lashless::wire::ModeCode;
use plotters::coord::CoordTranslate;
use plotters::coord::Shift;
use plotters::coord::combinators::{BindKeyPoints, IntoLogRange};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Size of a trace plot, pixels: four stacked panels of ≈ 300 px each under a title.
pub const TRACE_SIZE: (u32, u32) = (1600, 1400);

/// Size of a Bode plot, pixels.
pub const BODE_SIZE: (u32, u32) = (1400, 1000);

/// Family under which the embedded font is registered; plotters' default text style asks
/// for this name, so every label uses it.
const FONT: &str = "sans-serif";

/// Largest magnitude put on an axis. Beyond ±1e150 the tick arithmetic of `plotters` stops
/// being exact (and an infinite span would make it loop); larger values are drawn at the
/// limit, where the axis labels still show that they are absurd.
const VALUE_LIMIT: f64 = 1e150;

/// Width of the column on the right of each panel that holds its legend, pixels. Legends
/// stay outside the data so they never hide a curve.
const TRACE_LEGEND_W: u32 = 270;
const BODE_LEGEND_W: u32 = 300;

/// Width of the tick labels and the rotated axis description left of every panel, pixels;
/// the same for all panels so their plotting areas line up in time.
const Y_LABEL_W: u32 = 120;

// Even sizes only: plotters' ab_glyph text rounds each glyph's offset from half the size
// toward zero, which at odd sizes lifts "." and "," one pixel above the digits ("0·1").
const TITLE_PX: u32 = 30;
const TICK_PX: u32 = 16;
const DESC_PX: u32 = 18;
const LEGEND_PX: u32 = 18;

// Colours (the "tab10" palette, readable by most colour-blind viewers).
const C_BLUE: RGBColor = RGBColor(31, 119, 180);
const C_ORANGE: RGBColor = RGBColor(255, 127, 14);
const C_GREEN: RGBColor = RGBColor(44, 160, 44);
const C_RED: RGBColor = RGBColor(214, 39, 40);
const C_PURPLE: RGBColor = RGBColor(148, 103, 189);
const C_GREY: RGBColor = RGBColor(127, 127, 127);
const C_DARK: RGBColor = RGBColor(40, 40, 40);
const C_BAND: RGBColor = RGBColor(255, 200, 120);
const C_GRID_LIGHT: RGBColor = RGBColor(243, 243, 243);
const C_GRID_BOLD: RGBColor = RGBColor(205, 205, 205);

/// What [`plot_trace`] draws besides the rows.
#[derive(Debug, Clone)]
pub struct TracePlot {
    /// Figure title, drawn on top.
    pub title: String,
    /// Half gap a the controllers assume, rad: shaded as the ±a band of the θd panel.
    pub a_nominal_rad: f64,
    /// The plant's true half gap, rad: dashed ±a lines on the θd panel when it differs
    /// from `a_nominal_rad`.
    pub a_true_rad: f64,
}

/// Why a plot could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No row of the trace has a finite time, so there is no time axis.
    #[error("cannot plot {}: the trace has no row with a finite time", .path.display())]
    EmptyTrace {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// No Bode point has a finite, positive frequency, so there is no frequency axis.
    #[error("cannot plot {}: no Bode point has a finite positive frequency", .path.display())]
    EmptyBode {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// No series of a line plot has a point with a finite horizontal value.
    #[error("cannot plot {}: no point of any series has a finite x", .path.display())]
    EmptyLines {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// The text renderer rejected the embedded font.
    #[error("the embedded DejaVu Sans font could not be registered for plotting")]
    Font,
    /// The drawing backend failed.
    #[error("cannot draw {}: {message}", .path.display())]
    Draw {
        /// The file that was to be written.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// The picture could not be encoded as PNG.
    #[error("cannot encode {} as PNG: {source}", .path.display())]
    Encode {
        /// The file that was to be written.
        path: PathBuf,
        /// The encoder's error.
        source: png::EncodingError,
    },
    /// The file could not be written.
    #[error("cannot write {}: {source}", .path.display())]
    Write {
        /// The file that was to be written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Plots a trace as a PNG of [`TRACE_SIZE`]: four panels over a shared time axis (s):
/// (1) θr and θl, rad; (2) θd = θm − θl, rad, with the ±a band; (3) motor torque Tm and
/// shaft torque Ts, N·m; (4) the supervisor mode as a step plot coloured by direction.
///
/// Rows with a non-finite time are left out; a non-finite value breaks its line. More rows
/// than pixel columns are reduced to the first, smallest, largest and last value of each
/// column, which keeps every one-tick spike visible.
pub fn plot_trace(rows: &[TraceRow], meta: &TracePlot, path: &Path) -> Result<(), PlotError> {
    let rows: Vec<&TraceRow> = rows.iter().filter(|r| r.t.is_finite()).collect();
    let Some(t_extent) = extent(rows.iter().map(|r| r.t)) else {
        return Err(PlotError::EmptyTrace { path: path.to_path_buf() });
    };
    render(TRACE_SIZE, path, |root| draw_trace(root, &rows, meta, t_extent))
}

/// Plots Bode data as a PNG of [`BODE_SIZE`]: magnitude (dB) and phase (deg) of plant,
/// controller and loop over log frequency (rad/s), with the 0 dB and −180° references, the
/// phase margin at the gain crossover, the gain margin at the phase crossover and the loop
/// gain at the resonance from `margins`.
///
/// Points with a non-finite or non-positive frequency are left out; a non-finite value
/// breaks its line; a margin that is not finite or lies outside the plotted band is named
/// in the legend but not marked.
pub fn plot_bode(
    points: &[BodePoint],
    margins: &Margins,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let mut points: Vec<BodePoint> =
        points.iter().filter(|p| p.w_rad_s.is_finite() && p.w_rad_s > 0.0).copied().collect();
    if points.is_empty() {
        return Err(PlotError::EmptyBode { path: path.to_path_buf() });
    }
    points.sort_by(|a, b| a.w_rad_s.total_cmp(&b.w_rad_s));
    render(BODE_SIZE, path, |root| draw_bode(root, &points, margins, title))
}

// ---------------------------------------------------------------------------------------
// Rendering frame: font, bitmap, PNG, file.
// ---------------------------------------------------------------------------------------

type Area<'b> = DrawingArea<BitMapBackend<'b>, Shift>;
type DrawResult<T = ()> = Result<T, Box<dyn Error + Send + Sync>>;

/// Registers the embedded DejaVu Sans as [`FONT`], once per process (plotters keeps one
/// global font table).
fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// Draws with `draw` on a white RGB bitmap of `size`, encodes it and writes it to `path`.
fn render(
    size: (u32, u32),
    path: &Path,
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<(), PlotError> {
    ensure_font()?;
    let (w, h) = size;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(&root)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| PlotError::Draw { path: path.to_path_buf(), message: e.to_string() })?;
    }
    let png = encode_png(&rgb, size)
        .map_err(|source| PlotError::Encode { path: path.to_path_buf(), source })?;
    std::fs::write(path, png)
        .map_err(|source| PlotError::Write { path: path.to_path_buf(), source })
}

fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Trace plot.
// ---------------------------------------------------------------------------------------

/// One signal of a trace panel: legend label, line style and the column it draws.
type Signal<'a> = (&'a str, ShapeStyle, fn(&TraceRow) -> f64);

/// A time panel of two signals of the trace, each a line with its legend entry.
fn signal_panel(
    panel: &Area<'_>,
    x: &Range<f64>,
    ts: &[f64],
    rows: &[&TraceRow],
    y_label: &str,
    signals: [Signal<'_>; 2],
) -> DrawResult {
    let (area, legend) = with_legend(panel, TRACE_LEGEND_W);
    let y = axis_range(extent(rows.iter().flat_map(|r| signals.map(|(_, _, f)| f(r)))), 0.05);
    let y_fmt = tick_formatter(y.end - y.start);
    let mut chart = time_chart(&area, x.clone(), y, y_label, false, &y_fmt, 10)?;
    let columns = chart.plotting_area().dim_in_pixel().0;
    for (_, style, f) in signals {
        draw_runs(&mut chart, &decimate(ts, rows.iter().map(|r| f(r)), x, columns), style)?;
    }
    draw_legend(&legend, &signals.map(|(label, style, _)| Entry::new(label, Swatch::Line(style))))
}

fn draw_trace(
    root: &Area<'_>,
    rows: &[&TraceRow],
    meta: &TracePlot,
    t_extent: (f64, f64),
) -> DrawResult {
    let body = titled(root, &meta.title)?;
    let (_, h) = body.dim_in_pixel();
    // The three signal panels share the height equally; the mode panel needs less, but
    // carries the time axis labels.
    let h = h as i32;
    let none: [i32; 0] = [];
    let panels = body.split_by_breakpoints(none, [h * 27 / 100, h * 54 / 100, h * 81 / 100]);
    let [p_angles, p_gap, p_torque, p_mode] = panels.as_slice() else {
        return Err("panel layout failed".into());
    };

    let x = axis_range(Some(t_extent), 0.0);
    let ts: Vec<f64> = rows.iter().map(|r| limit(r.t)).collect();

    // (1) θr and θl.
    signal_panel(
        p_angles,
        &x,
        &ts,
        rows,
        "angle (rad)",
        [
            ("θr  reference", C_DARK.stroke_width(3), |r| r.theta_r),
            ("θl  load (encoder)", C_BLUE.stroke_width(2), |r| r.theta_l),
        ],
    )?;

    // (2) θd = θm − θl with the ±a band.
    {
        let (area, legend) = with_legend(p_gap, TRACE_LEGEND_W);
        let a_nom = half_gap(meta.a_nominal_rad);
        let a_true = half_gap(meta.a_true_rad)
            .filter(|&t| a_nom.is_none_or(|n| (t - n).abs() > 1e-12 * n.max(1.0)));
        let gap = |r: &&TraceRow| r.theta_m - r.theta_l;
        let bounds = [a_nom, a_true].into_iter().flatten().flat_map(|a| [-a, a]);
        let y = axis_range(extent(rows.iter().map(gap).chain(bounds)), 0.05);
        let y_fmt = tick_formatter(y.end - y.start);
        let mut chart = time_chart(&area, x.clone(), y, "θd (rad)", false, &y_fmt, 10)?;
        let columns = chart.plotting_area().dim_in_pixel().0;
        let mut entries = Vec::new();
        let s_gap = C_BLUE.stroke_width(2);
        entries.push(Entry::new("θd = θm − θl", Swatch::Line(s_gap)));
        if let Some(a) = a_nom {
            let band = C_BAND.mix(0.45);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x.start, -a), (x.end, a)],
                band.filled(),
            )))?;
            entries
                .push(Entry::new(format!("±a nominal = {} rad", fmt_value(a)), Swatch::Band(band)));
        }
        if let Some(a) = a_true {
            let s_true = C_RED.stroke_width(2);
            for level in [-a, a] {
                chart.draw_series(DashedLineSeries::new(
                    [(x.start, level), (x.end, level)],
                    12,
                    8,
                    s_true,
                ))?;
            }
            entries.push(Entry::new(
                format!("±a true = {} rad", fmt_value(a)),
                Swatch::Dashed(s_true),
            ));
        }
        draw_runs(&mut chart, &decimate(&ts, rows.iter().map(gap), &x, columns), s_gap)?;
        draw_legend(&legend, &entries)?;
    }

    // (3) Tm and Ts.
    signal_panel(
        p_torque,
        &x,
        &ts,
        rows,
        "torque (N·m)",
        [
            ("Tm  motor torque", C_ORANGE.stroke_width(2), |r| r.torque),
            ("Ts  shaft torque", C_GREEN.stroke_width(2), |r| r.shaft_torque),
        ],
    )?;

    // (4) Mode as a step plot, coloured by direction.
    {
        let (area, legend) = with_legend(p_mode, TRACE_LEGEND_W);
        let top = rows.iter().map(|r| r.mode).max().unwrap_or(0).max(2);
        let y = -0.5..f64::from(top) + 0.5;
        let mut chart = time_chart(&area, x.clone(), y, "mode", true, &mode_label, 4)?;
        let runs = mode_runs(rows, &ts, &x);
        let connectors = runs.windows(2).filter_map(|pair| match pair {
            [a, b] if a.mode != b.mode => Some(PathElement::new(
                [(b.start, f64::from(a.mode)), (b.start, f64::from(b.mode))],
                C_GREY.stroke_width(1),
            )),
            _ => None,
        });
        chart.draw_series(connectors)?;
        chart.draw_series(runs.iter().filter(|r| r.end > r.start).map(|r| {
            PathElement::new(
                [(r.start, f64::from(r.mode)), (r.end, f64::from(r.mode))],
                direction_colour(r.direction).stroke_width(4),
            )
        }))?;
        let mut directions: Vec<i8> = runs.iter().map(|r| r.direction.signum()).collect();
        directions.sort_unstable_by(|a, b| b.cmp(a));
        directions.dedup();
        let entries: Vec<Entry> = directions
            .into_iter()
            .map(|d| {
                let label = match d {
                    1 => "direction +1",
                    -1 => "direction −1",
                    _ => "direction 0",
                };
                Entry::new(label, Swatch::Line(direction_colour(d).stroke_width(4)))
            })
            .collect();
        draw_legend(&legend, &entries)?;
    }
    Ok(())
}

/// Fills the picture white, writes the title centred in a band on top and returns the
/// area below it. (plotters' own `titled` puts the text's anchor 5 px from the edge, and
/// `ab_glyph` draws capitals a quarter of the size above the anchor: the title was cut.)
fn titled<'b>(root: &Area<'b>, title: &str) -> DrawResult<Area<'b>> {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (band, body) = root.split_vertically(TITLE_PX * 2);
    let style = (FONT, TITLE_PX, FontStyle::Bold).into_font().color(&BLACK);
    let style = style.pos(Pos::new(HPos::Center, VPos::Top));
    band.draw(&Text::new(title.to_string(), (w as i32 / 2, TITLE_PX as i32 / 2), style))?;
    Ok(body)
}

/// A positive, finite half gap, else none (nothing to draw).
fn half_gap(a: f64) -> Option<f64> {
    (a.is_finite() && a > 0.0).then(|| limit(a))
}

fn direction_colour(direction: i8) -> RGBColor {
    match direction.signum() {
        1 => C_BLUE,
        -1 => C_RED,
        _ => C_GREY,
    }
}

/// Names the mode codes on the mode panel's axis.
fn mode_label(v: &f64) -> String {
    let r = v.round();
    if (v - r).abs() > 1e-6 {
        return String::new();
    }
    match u8::try_from(r as i64).ok().and_then(ModeCode::from_u8) {
        Some(m) => m.name().into(),
        None => (r as i64).to_string(),
    }
}

/// One stretch of constant mode and direction, [start, end) s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ModeRun {
    start: f64,
    end: f64,
    mode: u8,
    direction: i8,
}

/// Cuts the rows into stretches of constant (mode, direction). A row's mode holds until the
/// next row; the last one for one mean row period (to the axis end for a single row).
fn mode_runs(rows: &[&TraceRow], ts: &[f64], x: &Range<f64>) -> Vec<ModeRun> {
    let mut runs: Vec<ModeRun> = Vec::new();
    for (row, &t) in rows.iter().zip(ts) {
        match runs.last_mut() {
            Some(run) if run.mode == row.mode && run.direction == row.direction => {}
            last => {
                if let Some(run) = last {
                    run.end = t;
                }
                runs.push(ModeRun { start: t, end: t, mode: row.mode, direction: row.direction });
            }
        }
    }
    let end = match (ts.first(), ts.last()) {
        (Some(&first), Some(&last)) if ts.len() > 1 => {
            last + (last - first) / (ts.len() - 1) as f64
        }
        _ => x.end,
    };
    if let Some(run) = runs.last_mut() {
        run.end = end;
    }
    for run in &mut runs {
        run.start = run.start.clamp(x.start, x.end);
        run.end = run.end.clamp(x.start, x.end);
    }
    runs
}

type TimeChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Builds one trace panel and draws its grid and axes. Every panel shows the time tick
/// labels (to read values in the upper panels too); only the bottom one names the axis.
fn time_chart<'a, 'b>(
    area: &'a Area<'b>,
    x: Range<f64>,
    y: Range<f64>,
    y_desc: &str,
    bottom: bool,
    y_fmt: &dyn Fn(&f64) -> String,
    y_labels: usize,
) -> DrawResult<TimeChart<'a, 'b>> {
    let x_fmt = tick_formatter(x.end - x.start);
    let mut chart = ChartBuilder::on(area)
        .margin_top(14)
        .margin_right(12)
        .margin_left(6)
        .x_label_area_size(if bottom { 62 } else { 30 })
        .y_label_area_size(Y_LABEL_W)
        .build_cartesian_2d(x, y)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(14)
        .y_labels(y_labels)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(y_fmt)
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, DESC_PX))
        .light_line_style(C_GRID_LIGHT)
        .bold_line_style(C_GRID_BOLD)
        .y_desc(y_desc);
    if bottom {
        mesh.x_desc("time (s)");
    }
    mesh.draw()?;
    Ok(chart)
}

// ---------------------------------------------------------------------------------------
// Bode plot.
// ---------------------------------------------------------------------------------------

fn draw_bode(root: &Area<'_>, points: &[BodePoint], m: &Margins, title: &str) -> DrawResult {
    let body = titled(root, title)?;
    let (_, h) = body.dim_in_pixel();
    let (p_mag, p_phase) = body.split_vertically(h * 52 / 100);

    let (w_lo, w_hi) = log_extent(points);
    let (bold_w, light_w) = log_ticks(w_lo, w_hi);
    let w_of = |p: &BodePoint| limit(p.w_rad_s);
    let s_plant = C_BLUE.stroke_width(2);
    let s_controller = C_ORANGE.stroke_width(2);
    let s_loop = C_DARK.stroke_width(3);
    let s_ref = C_GREY.stroke_width(2);
    let s_pm = C_GREEN.stroke_width(4);
    let s_gm = C_PURPLE.stroke_width(4);
    let s_res = C_RED.stroke_width(2);

    let crossover = m.crossover_rad_s;
    let phase_crossover = m.phase_crossover_rad_s;
    let in_band = |w: f64| w.is_finite() && w >= w_lo && w <= w_hi;
    let resonance_db = if m.resonance_loop_gain_db.is_finite() {
        Some(limit(m.resonance_loop_gain_db))
    } else {
        interp_log(points, m.resonance_rad_s, |p| p.loop_db)
    };

    // Magnitude.
    {
        let (area, legend) = with_legend(&p_mag, BODE_LEGEND_W);
        let values = points.iter().flat_map(|p| [p.plant_db, p.controller_db, p.loop_db]);
        let y = axis_range(extent(values.chain([0.0])), 0.05);
        let y_fmt = tick_formatter(y.end - y.start);
        let w_fmt = |w: &f64| fmt_frequency(*w);
        let x_axis = (w_lo..w_hi).log_scale().with_key_points(bold_w.clone());
        let x_axis = x_axis.with_light_points(light_w.clone());
        let mut chart = ChartBuilder::on(&area)
            .margin_top(14)
            .margin_right(12)
            .margin_left(6)
            .x_label_area_size(30)
            .y_label_area_size(Y_LABEL_W)
            .build_cartesian_2d(x_axis, y)?;
        chart
            .configure_mesh()
            .y_labels(12)
            .x_label_formatter(&w_fmt)
            .y_label_formatter(&y_fmt)
            .label_style((FONT, TICK_PX))
            .axis_desc_style((FONT, DESC_PX))
            .light_line_style(C_GRID_LIGHT)
            .bold_line_style(C_GRID_BOLD)
            .y_desc("magnitude (dB)")
            .draw()?;
        chart.draw_series(DashedLineSeries::new([(w_lo, 0.0), (w_hi, 0.0)], 12, 8, s_ref))?;
        let runs = |f: fn(&BodePoint) -> f64| finite_runs(points.iter().map(|p| (w_of(p), f(p))));
        draw_runs(&mut chart, &runs(|p| p.plant_db), s_plant)?;
        draw_runs(&mut chart, &runs(|p| p.controller_db), s_controller)?;
        draw_runs(&mut chart, &runs(|p| p.loop_db), s_loop)?;
        if in_band(crossover)
            && let Some(db) = interp_log(points, crossover, |p| p.loop_db)
        {
            chart.draw_series(std::iter::once(Circle::new((crossover, db), 6, s_pm.filled())))?;
        }
        if in_band(phase_crossover)
            && m.gain_margin_db.is_finite()
            && let Some(db) = interp_log(points, phase_crossover, |p| p.loop_db)
        {
            let top = limit(db + m.gain_margin_db);
            chart.draw_series(std::iter::once(PathElement::new(
                [(phase_crossover, db), (phase_crossover, top)],
                s_gm,
            )))?;
            chart.draw_series(std::iter::once(Circle::new(
                (phase_crossover, db),
                5,
                s_gm.filled(),
            )))?;
            let label = format!("GM {} dB", fmt_value_1(m.gain_margin_db));
            // Above the 0 dB line, clear of the loop curve that falls away below it.
            draw_tag(&mut chart, (phase_crossover, top), label, C_PURPLE, (8, -24))?;
        }
        if in_band(m.resonance_rad_s)
            && let Some(db) = resonance_db
        {
            chart.draw_series(std::iter::once(Circle::new((m.resonance_rad_s, db), 7, s_res)))?;
            draw_tag(&mut chart, (m.resonance_rad_s, db), "resonance".into(), C_RED, (10, -9))?;
        }
        draw_legend(
            &legend,
            &[
                Entry::new("plant G, eq. (7)", Swatch::Line(s_plant)),
                Entry::new("controller C", Swatch::Line(s_controller)),
                Entry::new("loop L = C·G", Swatch::Line(s_loop)),
                Entry::new("0 dB", Swatch::Dashed(s_ref)),
            ],
        )?;
    }

    // Phase.
    {
        let (area, legend) = with_legend(&p_phase, BODE_LEGEND_W);
        let values = points.iter().flat_map(|p| [p.plant_deg, p.controller_deg, p.loop_deg]);
        let y = axis_range(extent(values.chain([-180.0])), 0.05);
        let y_fmt = tick_formatter(y.end - y.start);
        let w_fmt = |w: &f64| fmt_frequency(*w);
        let (bold_deg, light_deg) = degree_ticks(&y);
        let x_axis = (w_lo..w_hi).log_scale().with_key_points(bold_w).with_light_points(light_w);
        let y_axis = TickedAxis { inner: y.clone().into(), bold: bold_deg, light: light_deg };
        let mut chart = ChartBuilder::on(&area)
            .margin_top(14)
            .margin_right(12)
            .margin_left(6)
            .x_label_area_size(62)
            .y_label_area_size(Y_LABEL_W)
            .build_cartesian_2d(x_axis, y_axis)?;
        chart
            .configure_mesh()
            .x_label_formatter(&w_fmt)
            .y_label_formatter(&y_fmt)
            .label_style((FONT, TICK_PX))
            .axis_desc_style((FONT, DESC_PX))
            .light_line_style(C_GRID_LIGHT)
            .bold_line_style(C_GRID_BOLD)
            .x_desc("ω (rad/s)")
            .y_desc("phase (deg)")
            .draw()?;
        chart.draw_series(DashedLineSeries::new([(w_lo, -180.0), (w_hi, -180.0)], 12, 8, s_ref))?;
        let runs = |f: fn(&BodePoint) -> f64| finite_runs(points.iter().map(|p| (w_of(p), f(p))));
        draw_runs(&mut chart, &runs(|p| p.plant_deg), s_plant)?;
        draw_runs(&mut chart, &runs(|p| p.controller_deg), s_controller)?;
        draw_runs(&mut chart, &runs(|p| p.loop_deg), s_loop)?;
        if in_band(crossover)
            && m.phase_margin_deg.is_finite()
            && let Some(deg) = interp_log(points, crossover, |p| p.loop_deg)
        {
            let bottom = limit(deg - m.phase_margin_deg);
            chart.draw_series(std::iter::once(PathElement::new(
                [(crossover, bottom), (crossover, deg)],
                s_pm,
            )))?;
            chart.draw_series(std::iter::once(Circle::new((crossover, deg), 5, s_pm.filled())))?;
            // Below the end of the segment, where nothing else is drawn: beside it the
            // label would sit on the loop's phase curve.
            let label = format!("PM {}°", fmt_value_1(m.phase_margin_deg));
            draw_tag(&mut chart, (crossover, bottom), label, C_GREEN, (-20, 14))?;
        }
        if in_band(phase_crossover)
            && let Some(deg) = interp_log(points, phase_crossover, |p| p.loop_deg)
        {
            chart.draw_series(std::iter::once(Circle::new(
                (phase_crossover, deg),
                6,
                s_gm.filled(),
            )))?;
        }
        if in_band(m.resonance_rad_s)
            && let Some(deg) = interp_log(points, m.resonance_rad_s, |p| p.loop_deg)
        {
            chart.draw_series(std::iter::once(Circle::new((m.resonance_rad_s, deg), 7, s_res)))?;
        }
        let pm = if m.crossover_rad_s.is_finite() && m.phase_margin_deg.is_finite() {
            format!(
                "phase margin {}°\nat ωc = {} rad/s",
                fmt_value_1(m.phase_margin_deg),
                fmt_value(m.crossover_rad_s)
            )
        } else {
            "phase margin: no gain crossover".to_string()
        };
        let gm = if m.phase_crossover_rad_s.is_finite() && m.gain_margin_db.is_finite() {
            format!(
                "gain margin {} dB\nat ω180 = {} rad/s",
                fmt_value_1(m.gain_margin_db),
                fmt_value(m.phase_crossover_rad_s)
            )
        } else {
            "gain margin ∞\n(no phase crossover)".to_string()
        };
        let res = match (m.resonance_rad_s.is_finite(), resonance_db) {
            (true, Some(db)) => format!(
                "resonance {} rad/s\nloop gain {} dB",
                fmt_value(m.resonance_rad_s),
                fmt_value_1(db)
            ),
            _ => "resonance: not found".to_string(),
        };
        draw_legend(
            &legend,
            &[
                Entry::new(pm, Swatch::Line(s_pm)),
                Entry::new(gm, Swatch::Line(s_gm)),
                Entry::new(res, Swatch::Ring(s_res)),
                Entry::new("−180°", Swatch::Dashed(s_ref)),
            ],
        )?;
    }
    Ok(())
}

/// The plotted frequency band: the points' extent, widened to a decade around a single
/// frequency.
fn log_extent(points: &[BodePoint]) -> (f64, f64) {
    const W_MIN: f64 = 1e-100;
    const W_MAX: f64 = 1e100;
    let lo = points.first().map_or(1.0, |p| p.w_rad_s).clamp(W_MIN, W_MAX);
    let hi = points.last().map_or(1.0, |p| p.w_rad_s).clamp(W_MIN, W_MAX);
    if hi > lo * 1.001 { (lo, hi) } else { (lo / 10f64.sqrt(), hi * 10f64.sqrt()) }
}

/// Labelled ticks at the decades of [lo, hi] (with 2× and 5× added when fewer than three
/// decades fall inside; at most a dozen), grid lines at every 1…9 × 10ᵏ.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let inside = |w: &f64| *w >= lo * (1.0 - 1e-9) && *w <= hi * (1.0 + 1e-9);
    let decade = |k: i32| 10f64.powi(k);
    let mut bold: Vec<f64> = (k0..=k1).map(decade).filter(inside).collect();
    if bold.len() < 3 {
        bold =
            (k0..=k1).flat_map(|k| [1.0, 2.0, 5.0].map(|m| m * decade(k))).filter(inside).collect();
    }
    // Very wide bands (a test's 1e-100…1e100) label every n-th decade only.
    let every = bold.len().div_ceil(12).max(1);
    let bold = bold.into_iter().step_by(every).collect();
    let light = (k0..=k1)
        .flat_map(|k| (1..10).map(move |m| f64::from(m) * decade(k)))
        .filter(inside)
        .collect();
    (bold, light)
}

/// Phase ticks on multiples of 45° (90° for wide ranges, 1-2-5 steps beyond a few turns).
fn degree_ticks(y: &Range<f64>) -> (Vec<f64>, Vec<f64>) {
    let span = y.end - y.start;
    let (bold, light) = if span <= 400.0 {
        (45.0, 15.0)
    } else if span <= 1000.0 {
        (90.0, 45.0)
    } else {
        let step = nice_step(span / 8.0);
        (step, step / 2.0)
    };
    let multiples = |step: f64| {
        let (a, b) = ((y.start / step).ceil(), (y.end / step).floor());
        let n = (b - a).clamp(0.0, 1000.0) as usize;
        (0..=n)
            .map(|i| (a + i as f64) * step)
            .filter(|v| *v >= y.start && *v <= y.end)
            .collect::<Vec<f64>>()
    };
    (multiples(bold), multiples(light))
}

/// A linear f64 axis with given tick positions. (`with_key_points` on a plain f64 range
/// loses the range's label formatter, and the mesh then refuses it.)
struct TickedAxis {
    inner: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Ranged for TickedAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() { self.light.clone() } else { self.bold.clone() }
    }

    fn range(&self) -> Range<f64> {
        self.inner.range()
    }
}

/// The 1-2-5 step at or above `raw`.
fn nice_step(raw: f64) -> f64 {
    let k = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * k).find(|s| *s >= raw).unwrap_or(10.0 * k)
}

/// Interpolates `f` at `w`, linearly in log ω; none outside the points or where not finite.
fn interp_log(points: &[BodePoint], w: f64, f: impl Fn(&BodePoint) -> f64) -> Option<f64> {
    let (first, last) = (points.first()?, points.last()?);
    if !(w.is_finite() && w >= first.w_rad_s && w <= last.w_rad_s) {
        return None;
    }
    let i = points.partition_point(|p| p.w_rad_s < w);
    let b = points.get(i)?;
    let v = match i.checked_sub(1).and_then(|j| points.get(j)) {
        Some(a) if b.w_rad_s > a.w_rad_s => {
            let frac = (w / a.w_rad_s).ln() / (b.w_rad_s / a.w_rad_s).ln();
            f(a) + frac * (f(b) - f(a))
        }
        _ => f(b),
    };
    v.is_finite().then(|| limit(v))
}

/// Writes a short coloured label at `offset` pixels from a point of the chart.
fn draw_tag<CT>(
    chart: &mut ChartContext<'_, BitMapBackend<'_>, CT>,
    at: (f64, f64),
    text: String,
    colour: RGBColor,
    offset: (i32, i32),
) -> DrawResult
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let style = (FONT, LEGEND_PX, FontStyle::Bold).into_font().color(&colour);
    chart.draw_series(std::iter::once(EmptyElement::at(at) + Text::new(text, offset, style)))?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Line plots: metrics against a swept parameter (`lashctl sweep`, the robustness figure).
// ---------------------------------------------------------------------------------------

/// Width of a line plot, pixels.
pub const LINES_WIDTH: u32 = 1400;

/// Height of one panel of a line plot, pixels; the title band comes on top.
pub const LINES_PANEL_H: u32 = 560;

/// Legend column of a line plot: wide enough for `adaptive, freq = 0.16 Hz`.
const LINES_LEGEND_W: u32 = 340;

/// At most this many distinct x values are each labelled on the axis (a sweep's grid);
/// more get evenly spaced ticks.
const LINES_MAX_X_TICKS: usize = 12;

/// The colours of solid series ("tab10"), chosen by [`LineSeries::colour`]: the sweep
/// plots give the compensations `none`, `pi-p`, `inverse`, `paper`, `adaptive` the first
/// five (blue, orange, green, red, purple).
const LINE_COLOURS: [RGBColor; 10] = [
    C_BLUE,
    C_ORANGE,
    C_GREEN,
    C_RED,
    C_PURPLE,
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    C_GREY,
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A figure of [`LinePanel`]s stacked over one shared horizontal axis.
#[derive(Debug, Clone)]
pub struct LinePlot {
    /// Figure title, drawn on top.
    pub title: String,
    /// Description of the horizontal axis, with its unit.
    pub x_desc: String,
    /// A vertical dashed line at this x on every panel, named in the legend (e.g. the
    /// half gap the controllers assume).
    pub x_marker: Option<(f64, String)>,
    /// Logarithmic horizontal axis (frequencies from 0.16 to 10 Hz); x ≤ 0 is left out.
    pub x_log: bool,
    /// The panels, top to bottom.
    pub panels: Vec<LinePanel>,
}

/// One panel of a [`LinePlot`].
#[derive(Debug, Clone)]
pub struct LinePanel {
    /// Description of the vertical axis, with its unit.
    pub y_desc: String,
    /// Logarithmic vertical axis; values ≤ 0 are then left out (they break the line).
    pub log_y: bool,
    /// The lines.
    pub series: Vec<LineSeries>,
}

/// One line of a [`LinePanel`]: points joined in x order, each marked with a dot.
#[derive(Debug, Clone)]
pub struct LineSeries {
    /// Legend label.
    pub label: String,
    /// (x, y) points in any order; a non-finite y breaks the line.
    pub points: Vec<(f64, f64)>,
    /// Index into the line palette of ten colours (taken modulo ten).
    pub colour: usize,
    /// A dashed dark reference line without dots (e.g. y = x) instead of a coloured one.
    pub dashed: bool,
}

/// Size of a line plot of `panels` panels, pixels.
pub fn line_plot_size(panels: usize) -> (u32, u32) {
    let panels = u32::try_from(panels.max(1)).unwrap_or(1).min(16);
    (LINES_WIDTH, TITLE_PX * 2 + LINES_PANEL_H * panels)
}

/// Plots `plot` as a PNG of [`line_plot_size`]: each panel's series as lines with dots
/// over the shared horizontal axis, legends on the right. When there are at most a dozen
/// distinct x values, each is a labelled tick.
///
/// Points with a non-finite x are left out; a plot without any other point is a
/// [`PlotError::EmptyLines`].
pub fn plot_lines(plot: &LinePlot, path: &Path) -> Result<(), PlotError> {
    // A log axis is drawn as a linear axis over log10(x), labelled with x itself.
    if plot.x_log {
        let to_x = |v: f64| if v > 0.0 { v.log10() } else { f64::NAN };
        let mut linear = plot.clone();
        linear.x_log = false;
        linear.x_marker = plot.x_marker.clone().map(|(at, label)| (to_x(at), label));
        for s in linear.panels.iter_mut().flat_map(|p| &mut p.series) {
            s.points = s.points.iter().map(|&(x, y)| (to_x(x), y)).collect();
        }
        let xs = linear.panels.iter().flat_map(|p| &p.series).flat_map(|s| &s.points);
        let Some(x_extent) = extent(xs.map(|p| p.0)) else {
            return Err(PlotError::EmptyLines { path: path.to_path_buf() });
        };
        return render(line_plot_size(plot.panels.len()), path, |root| {
            draw_lines(root, &linear, x_extent, true)
        });
    }
    let xs = plot.panels.iter().flat_map(|p| &p.series).flat_map(|s| &s.points).map(|p| p.0);
    let Some(x_extent) = extent(xs) else {
        return Err(PlotError::EmptyLines { path: path.to_path_buf() });
    };
    render(line_plot_size(plot.panels.len()), path, |root| draw_lines(root, plot, x_extent, false))
}

/// `log_labels`: the x values are log10 of what the tick labels show.
fn draw_lines(
    root: &Area<'_>,
    plot: &LinePlot,
    x_extent: (f64, f64),
    log_labels: bool,
) -> DrawResult {
    let body = titled(root, &plot.title)?;
    let x = axis_range(Some(x_extent), 0.04);
    let mut xs: Vec<f64> = plot
        .panels
        .iter()
        .flat_map(|p| &p.series)
        .flat_map(|s| &s.points)
        .map(|p| p.0)
        .filter(|v| v.is_finite())
        .map(limit)
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let x_ticks =
        if xs.len() <= LINES_MAX_X_TICKS { (xs.clone(), xs) } else { even_ticks(&x, 10.0) };
    let n = plot.panels.len().clamp(1, 16);
    let areas = body.split_evenly((n, 1));
    for (i, (area, panel)) in areas.iter().zip(&plot.panels).enumerate() {
        let x_desc = (i + 1 == n).then_some(plot.x_desc.as_str());
        draw_line_panel(area, panel, &x, &x_ticks, x_desc, plot.x_marker.as_ref(), log_labels)?;
    }
    Ok(())
}

/// One panel; `x_desc` is given to the bottom panel only, which names the axis.
fn draw_line_panel(
    panel: &Area<'_>,
    spec: &LinePanel,
    x: &Range<f64>,
    x_ticks: &(Vec<f64>, Vec<f64>),
    x_desc: Option<&str>,
    marker: Option<&(f64, String)>,
    log_labels: bool,
) -> DrawResult {
    let (area, legend) = with_legend(panel, LINES_LEGEND_W);
    // A log axis is drawn as a linear axis over log10(y) with ticks at the decades.
    let to_y = |v: f64| match (spec.log_y, v > 0.0) {
        (false, _) => v,
        (true, true) => v.log10(),
        (true, false) => f64::NAN,
    };
    let ys = spec.series.iter().flat_map(|s| &s.points).filter(|p| p.0.is_finite());
    let ys = ys.map(|p| to_y(p.1));
    let (y, (bold, light)) = if spec.log_y {
        let (lo, hi) = extent(ys).map_or((-1.0, 1.0), |(lo, hi)| (lo.floor(), hi.ceil()));
        let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 1.0, hi + 1.0) };
        let (lo, hi) = (lo.clamp(-300.0, 299.0), hi.clamp(-299.0, 300.0));
        let (bold, light) = log_ticks(10f64.powf(lo), 10f64.powf(hi));
        let pad = 0.04 * (hi - lo);
        let to_log = |v: Vec<f64>| v.into_iter().map(f64::log10).collect();
        (lo - pad..hi + pad, (to_log(bold), to_log(light)))
    } else {
        let y = axis_range(extent(ys), 0.08);
        let ticks = even_ticks(&y, 6.0);
        (y, ticks)
    };
    let span = y.end - y.start;
    let linear_fmt = tick_formatter(span);
    let y_fmt = |v: &f64| if spec.log_y { fmt_frequency(10f64.powf(*v)) } else { linear_fmt(v) };
    let x_fmt = |v: &f64| if log_labels { fmt_value(10f64.powf(*v)) } else { fmt_value(*v) };
    let x_axis =
        TickedAxis { inner: x.clone().into(), bold: x_ticks.0.clone(), light: x_ticks.1.clone() };
    let y_axis = TickedAxis { inner: y.clone().into(), bold, light };
    let mut chart = ChartBuilder::on(&area)
        .margin_top(14)
        .margin_right(12)
        .margin_left(6)
        .x_label_area_size(if x_desc.is_some() { 62 } else { 30 })
        .y_label_area_size(Y_LABEL_W)
        .build_cartesian_2d(x_axis, y_axis)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, DESC_PX))
        .light_line_style(C_GRID_LIGHT)
        .bold_line_style(C_GRID_BOLD)
        .y_desc(spec.y_desc.as_str());
    if let Some(desc) = x_desc {
        mesh.x_desc(desc);
    }
    mesh.draw()?;

    // The marker first, so the lines are drawn over it; its legend entry comes last.
    let marker = marker.filter(|(at, _)| at.is_finite() && x.contains(at));
    let marker_style = C_GREY.stroke_width(2);
    if let Some((at, _)) = marker {
        let ends = [(*at, y.start), (*at, y.end)];
        chart.draw_series(DashedLineSeries::new(ends, 12, 8, marker_style))?;
    }
    let mut entries = Vec::new();
    for s in &spec.series {
        let mut points: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| p.0.is_finite())
            .map(|&(px, py)| (limit(px), to_y(py)))
            .collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        let runs = finite_runs(points);
        if s.dashed {
            let style = C_DARK.stroke_width(2);
            for run in &runs {
                chart.draw_series(DashedLineSeries::new(run.iter().copied(), 12, 8, style))?;
            }
            entries.push(Entry::new(s.label.as_str(), Swatch::Dashed(style)));
        } else {
            let style = LINE_COLOURS[s.colour % LINE_COLOURS.len()].stroke_width(3);
            draw_runs(&mut chart, &runs, style)?;
            chart.draw_series(runs.iter().flatten().map(|&p| Circle::new(p, 5, style.filled())))?;
            entries.push(Entry::new(s.label.as_str(), Swatch::Line(style)));
        }
    }
    if let Some((_, label)) = marker {
        entries.push(Entry::new(label.as_str(), Swatch::Dashed(marker_style)));
    }
    draw_legend(&legend, &entries)
}

/// Ticks on a 1-2-5 step giving about `count` labelled ticks over `r`, with light grid
/// lines halfway between.
fn even_ticks(r: &Range<f64>, count: f64) -> (Vec<f64>, Vec<f64>) {
    let step = nice_step((r.end - r.start) / count);
    let on = |step: f64| -> Vec<f64> {
        let first = (r.start / step).ceil();
        let n = ((r.end / step).floor() - first).clamp(0.0, 1000.0) as usize;
        (0..=n).map(|i| (first + i as f64) * step).filter(|v| r.contains(v)).collect()
    };
    (on(step), on(step / 2.0))
}

// ---------------------------------------------------------------------------------------
// Shared pieces: ranges, decimation, series, legends, number formats.
// ---------------------------------------------------------------------------------------

/// The smallest and largest finite value, or none.
fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// Clamps a finite value into ±[`VALUE_LIMIT`].
fn limit(v: f64) -> f64 {
    v.clamp(-VALUE_LIMIT, VALUE_LIMIT)
}

/// An axis range over `extent` with `pad` of its span added on each side. A single value
/// gets ±10 % of itself (±1 around zero); no value at all gets −1…1.
fn axis_range(extent: Option<(f64, f64)>, pad: f64) -> Range<f64> {
    let Some((lo, hi)) = extent else {
        return -1.0..1.0;
    };
    let (lo, hi) = (limit(lo), limit(hi));
    let mid = 0.5 * lo + 0.5 * hi;
    let span = hi - lo;
    if span <= mid.abs() * 1e-9 || span < 1e-12 {
        let half = if mid.abs() < 1e-6 { 1.0 } else { mid.abs() * 0.1 };
        return mid - half..mid + half;
    }
    lo - pad * span..hi + pad * span
}

/// Splits a panel into its chart (left) and its legend column (right).
fn with_legend<'b>(panel: &Area<'b>, legend_w: u32) -> (Area<'b>, Area<'b>) {
    let (w, _) = panel.dim_in_pixel();
    panel.split_horizontally(w.saturating_sub(legend_w))
}

/// Cuts a series into runs of finite points (a NaN or an infinity breaks the line) and keeps
/// of each pixel column the first, smallest, largest and last point, in their order. A
/// column then draws exactly as with every point (a vertical stroke from min to max, joined
/// to its neighbours), so 12 500 rows cost ≈ 4 points per column and a one-tick spike stays.
fn decimate(
    xs: &[f64],
    ys: impl IntoIterator<Item = f64>,
    x: &Range<f64>,
    columns: u32,
) -> Vec<Vec<(f64, f64)>> {
    let scale = f64::from(columns.max(1)) / (x.end - x.start);
    let mut runs = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut bucket: Option<Bucket> = None;
    for (i, (&t, y)) in xs.iter().zip(ys).enumerate() {
        if !y.is_finite() {
            if let Some(b) = bucket.take() {
                b.flush(&mut run);
            }
            if !run.is_empty() {
                runs.push(std::mem::take(&mut run));
            }
            continue;
        }
        let p = (i, t, limit(y));
        let column = ((t - x.start) * scale).floor() as i64;
        match &mut bucket {
            Some(b) if b.column == column => b.add(p),
            _ => {
                if let Some(b) = bucket.replace(Bucket::new(column, p)) {
                    b.flush(&mut run);
                }
            }
        }
    }
    if let Some(b) = bucket {
        b.flush(&mut run);
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// The points of one pixel column that [`decimate`] keeps: (index, x, y).
#[derive(Debug, Clone, Copy)]
struct Bucket {
    column: i64,
    first: (usize, f64, f64),
    last: (usize, f64, f64),
    min: (usize, f64, f64),
    max: (usize, f64, f64),
}

impl Bucket {
    fn new(column: i64, p: (usize, f64, f64)) -> Bucket {
        Bucket { column, first: p, last: p, min: p, max: p }
    }

    fn add(&mut self, p: (usize, f64, f64)) {
        self.last = p;
        if p.2 < self.min.2 {
            self.min = p;
        }
        if p.2 > self.max.2 {
            self.max = p;
        }
    }

    fn flush(self, run: &mut Vec<(f64, f64)>) {
        let mut kept = [self.first, self.min, self.max, self.last];
        kept.sort_by_key(|p| p.0);
        let mut previous = None;
        for (i, t, y) in kept {
            if previous != Some(i) {
                run.push((t, y));
                previous = Some(i);
            }
        }
    }
}

/// Runs of finite points without decimation (Bode data has a few hundred points).
fn finite_runs(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut run = Vec::new();
    for (x, y) in points {
        if y.is_finite() {
            run.push((x, limit(y)));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// Draws each run as a line of `style`'s colour and width; a run that covers a single
/// pixel (one row, or one finite value between gaps) as a dot, so it is still seen.
///
/// A width above one is drawn as several one-pixel polylines side by side rather than as
/// plotters' stroked polygon: the polygon's mitre joins shoot far out of the plot at the
/// sharp reversals of a dense signal (each decimated column is a down-up zigzag).
fn draw_runs<CT>(
    chart: &mut ChartContext<'_, BitMapBackend<'_>, CT>,
    runs: &[Vec<(f64, f64)>],
    style: ShapeStyle,
) -> DrawResult
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let area = chart.plotting_area();
    let (bx, by) = area.get_base_pixel();
    let pixels = area.strip_coord_spec();
    let width = style.stroke_width.clamp(1, 5) as i32;
    let lo = -(width - 1) / 2;
    let pen: Vec<(i32, i32)> =
        (lo..lo + width).flat_map(|dx| (lo..lo + width).map(move |dy| (dx, dy))).collect();
    let thin = ShapeStyle { stroke_width: 1, ..style };
    for run in runs {
        let mut line: Vec<(i32, i32)> = run
            .iter()
            .map(|p| {
                let (x, y) = area.map_coordinate(p);
                (x - bx, y - by)
            })
            .collect();
        line.dedup();
        if let [p] = line.as_slice() {
            pixels.draw(&Circle::new(*p, width as u32 + 1, style.filled()))?;
            continue;
        }
        for &(dx, dy) in &pen {
            let shifted: Vec<(i32, i32)> = line.iter().map(|&(x, y)| (x + dx, y + dy)).collect();
            pixels.draw(&PathElement::new(shifted, thin))?;
        }
    }
    Ok(())
}

/// How a legend entry shows its series.
#[derive(Debug, Clone, Copy)]
enum Swatch {
    Line(ShapeStyle),
    Dashed(ShapeStyle),
    Band(RGBAColor),
    Ring(ShapeStyle),
}

/// One legend entry; `label` may span several lines.
#[derive(Debug, Clone)]
struct Entry {
    label: String,
    swatch: Swatch,
}

impl Entry {
    fn new(label: impl Into<String>, swatch: Swatch) -> Entry {
        Entry { label: label.into(), swatch }
    }
}

/// Draws a legend in a panel's right-hand column, top-aligned with the plotting area.
fn draw_legend(area: &Area<'_>, entries: &[Entry]) -> DrawResult {
    const LINE_H: i32 = 23;
    const SWATCH_W: i32 = 34;
    let x0 = 10;
    let mut y = 18;
    for entry in entries {
        // ab_glyph puts the baseline half a size below the anchor: the middle of the
        // lower-case letters is ≈ 4 px below it at 18 px.
        let yc = y + 4;
        match entry.swatch {
            Swatch::Line(s) => area.draw(&PathElement::new([(x0, yc), (x0 + SWATCH_W, yc)], s))?,
            Swatch::Dashed(s) => {
                for (a, b) in [(0, 9), (13, 22), (26, SWATCH_W)] {
                    area.draw(&PathElement::new([(x0 + a, yc), (x0 + b, yc)], s))?;
                }
            }
            Swatch::Band(c) => {
                area.draw(&Rectangle::new([(x0, yc - 8), (x0 + SWATCH_W, yc + 8)], c.filled()))?;
            }
            Swatch::Ring(s) => area.draw(&Circle::new((x0 + SWATCH_W / 2, yc), 7, s))?,
        }
        let mut lines = 0;
        for line in entry.label.lines() {
            area.draw(&Text::new(
                line.to_string(),
                (x0 + SWATCH_W + 10, y + lines * LINE_H),
                (FONT, LEGEND_PX).into_font().color(&BLACK),
            ))?;
            lines += 1;
        }
        y += lines.max(1) * LINE_H + 10;
    }
    Ok(())
}

/// Tick labels for an axis of `span`: as many decimals as the ticks need, no trailing zeros,
/// a true minus sign; scientific beyond 1e5 or below 1e-4.
fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
    move |v: &f64| {
        let v = *v;
        let size = v.abs().max(span);
        let text = if !(1e-4..1e5).contains(&size) {
            format!("{v:.2e}")
        } else {
            let decimals = (2.0 - span.log10().floor()).clamp(0.0, 9.0) as usize;
            trim_zeros(format!("{v:.decimals$}"))
        };
        true_minus(text)
    }
}

/// A frequency tick label: 0.1, 1, 10, 1000; scientific far from 1.
fn fmt_frequency(w: f64) -> String {
    if !(1e-3..1e6).contains(&w) {
        return true_minus(format!("{w:.0e}"));
    }
    let decimals = (-w.log10().floor()).clamp(0.0, 3.0) as usize;
    trim_zeros(format!("{w:.decimals$}"))
}

/// A value for a legend, four significant digits.
fn fmt_value(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e6).contains(&v.abs()) {
        return true_minus(format!("{v:.3e}"));
    }
    let decimals = (3.0 - v.abs().log10().floor()).clamp(0.0, 6.0) as usize;
    true_minus(trim_zeros(format!("{v:.decimals$}")))
}

/// A margin in dB or degrees, one decimal.
fn fmt_value_1(v: f64) -> String {
    true_minus(format!("{v:.1}"))
}

fn trim_zeros(s: String) -> String {
    if s.contains('.') && !s.contains('e') {
        let t = s.trim_end_matches('0').trim_end_matches('.');
        if t == "-0" { "0".into() } else { t.into() }
    } else {
        s
    }
}

fn true_minus(s: String) -> String {
    s.replace('-', "−")
}

#[cfg(test)]
mod tests {
    use super::*;
    use lashless::config::{Overrides, resolve};
    use lashless::control::design::{ContactDesignSpec, bode, design_contact_controller, margins};
    use lashless::model::params::PlantParams;

    /// A file in the temporary directory that is removed when the test ends.
    struct TempPng(PathBuf);

    impl TempPng {
        fn new(name: &str) -> TempPng {
            TempPng(
                std::env::temp_dir()
                    .join(format!("lashctl-plot-{}-{name}.png", std::process::id())),
            )
        }
    }

    impl Drop for TempPng {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    /// Decodes a PNG: width, height, RGB bytes.
    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
        let mut reader = png::Decoder::new(file).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    /// Share of pixels in rows `y0..y1` that are not white.
    fn ink(rgb: &[u8], width: u32, y0: u32, y1: u32) -> f64 {
        let row = width as usize * 3;
        let band = &rgb[y0 as usize * row..y1 as usize * row];
        let inked = band.chunks_exact(3).filter(|p| p != &[255, 255, 255]).count();
        inked as f64 / (band.len() / 3) as f64
    }

    fn meta(title: &str) -> TracePlot {
        TracePlot { title: title.into(), a_nominal_rad: 0.1, a_true_rad: 0.12 }
    }

    /// A trace with sines, a gap that opens and closes, and all three modes in both
    /// directions, `n` rows at 1 ms.
    fn synthetic(n: u64) -> Vec<TraceRow> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let theta_r = (std::f64::consts::TAU * 0.5 * t).sin();
                let theta_l = theta_r - 0.02 * (5.0 * t).cos();
                let gap = 0.11 * (std::f64::consts::TAU * 0.5 * t).cos().clamp(-1.0, 1.0);
                let phase = (k / 250) % 4;
                TraceRow {
                    tick: k,
                    t,
                    theta_r,
                    theta_m: theta_l + gap,
                    theta_l,
                    omega_m: 0.0,
                    omega_l: 0.0,
                    shaft_torque: if gap.abs() >= 0.1 { 3.0 * gap.signum() } else { 0.0 },
                    torque: 4.0 * (3.0 * t).sin() + if k % 700 == 0 { 6.0 } else { 0.0 },
                    mode: [0, 1, 2, 0][phase as usize],
                    direction: if (k / 1000) % 2 == 0 { 1 } else { -1 },
                    omega_m_hat: 0.0,
                    omega_l_hat: 0.0,
                    flags: 0,
                    contact_instance: [0; lashless::wire::NAME_LEN],
                    backlash_instance: [0; lashless::wire::NAME_LEN],
                    a_estimate: 0.1,
                    a_sigma: 1e-4,
                }
            })
            .collect()
    }

    #[test]
    fn a_synthetic_trace_renders_to_a_png_of_the_expected_size_with_ink_and_text() {
        let out = TempPng::new("synthetic");
        plot_trace(&synthetic(4000), &meta("synthetic trace"), &out.0).unwrap();
        let (w, h, rgb) = decode(&out.0);
        assert_eq!((w, h), TRACE_SIZE);
        assert!(ink(&rgb, w, 0, h) > 0.02, "the plot is (nearly) blank");
        // The title band holds nothing but the title: ink there means text was rendered.
        assert!(ink(&rgb, w, 0, 40) > 0.001, "the title was not drawn");
    }

    #[test]
    fn an_empty_trace_is_an_error_not_a_panic() {
        let out = TempPng::new("empty");
        let err = plot_trace(&[], &meta("empty"), &out.0).unwrap_err();
        assert!(matches!(err, PlotError::EmptyTrace { .. }), "{err}");
        assert!(!out.0.exists(), "a failed plot must not leave a file");
    }

    #[test]
    fn a_trace_whose_times_are_all_nan_is_an_error() {
        let mut rows = synthetic(10);
        rows.iter_mut().for_each(|r| r.t = f64::NAN);
        let out = TempPng::new("nan-times");
        let err = plot_trace(&rows, &meta("nan times"), &out.0).unwrap_err();
        assert!(matches!(err, PlotError::EmptyTrace { .. }), "{err}");
    }

    #[test]
    fn a_trace_containing_nan_and_infinities_still_renders() {
        let mut rows = synthetic(2000);
        for (k, r) in rows.iter_mut().enumerate() {
            if k % 97 == 0 {
                r.theta_l = f64::NAN;
            }
            if k == 500 {
                r.t = f64::NAN;
            }
            if k == 700 {
                r.torque = f64::INFINITY;
            }
            r.shaft_torque = f64::NAN;
        }
        let out = TempPng::new("nan");
        let nan_gap = TracePlot { a_nominal_rad: f64::NAN, ..meta("with NaN") };
        plot_trace(&rows, &nan_gap, &out.0).unwrap();
        assert_eq!(decode(&out.0).0, TRACE_SIZE.0);
    }

    #[test]
    fn a_single_row_and_constant_signals_render() {
        let one = synthetic(1);
        let out = TempPng::new("one");
        plot_trace(&one, &meta(""), &out.0).unwrap();
        let mut flat = synthetic(300);
        flat.iter_mut().for_each(|r| {
            r.theta_r = 0.5;
            r.theta_l = 0.5;
            r.theta_m = 0.5;
            r.torque = 0.0;
            r.shaft_torque = 0.0;
            r.mode = 0;
            r.direction = 0;
        });
        let same_gap = TracePlot { a_true_rad: 0.1, ..meta("constant") };
        plot_trace(&flat, &same_gap, &out.0).unwrap();
        assert_eq!(decode(&out.0).1, TRACE_SIZE.1);
    }

    #[test]
    fn absurd_values_render_without_hanging_or_panicking() {
        let mut rows = synthetic(50);
        rows[3].theta_r = f64::MAX;
        rows[4].theta_r = -f64::MAX;
        rows[5].torque = 1e-300;
        rows[6].mode = 255;
        rows[7].direction = i8::MIN;
        rows[8].t = 1e300;
        let out = TempPng::new("absurd");
        let huge_gap = TracePlot { a_nominal_rad: 1e308, a_true_rad: -3.0, ..meta("absurd") };
        plot_trace(&rows, &huge_gap, &out.0).unwrap();
    }

    #[test]
    fn decimation_keeps_a_one_sample_spike_and_breaks_lines_at_nan() {
        let xs: Vec<f64> = (0..10_000).map(f64::from).collect();
        let mut ys = vec![0.0; 10_000];
        ys[4321] = 9.0;
        ys[8000] = f64::NAN;
        let runs = decimate(&xs, ys.iter().copied(), &(0.0..10_000.0), 100);
        assert_eq!(runs.len(), 2);
        let points: Vec<(f64, f64)> = runs.concat();
        assert!(points.contains(&(4321.0, 9.0)));
        assert!(points.len() <= 4 * 101, "{} points kept", points.len());
    }

    #[test]
    fn an_unwritable_path_is_a_write_error_naming_it() {
        let path = Path::new("/nonexistent-dir-for-lashctl/plot.png");
        let err = plot_trace(&synthetic(10), &meta("x"), path).unwrap_err();
        assert!(matches!(err, PlotError::Write { .. }), "{err}");
        assert!(err.to_string().contains("/nonexistent-dir-for-lashctl/plot.png"));
    }

    fn default_bode() -> (Vec<BodePoint>, Margins) {
        let plant = PlantParams::default();
        let design =
            design_contact_controller(&plant, &ContactDesignSpec::default(), 0.001).unwrap();
        (bode(&plant, &design, 0.1, 3000.0, 400), margins(&plant, &design))
    }

    #[test]
    fn the_default_design_bode_plot_renders_and_decodes() {
        let (points, m) = default_bode();
        let out = TempPng::new("bode");
        plot_bode(&points, &m, "contact controller", &out.0).unwrap();
        let (w, h, rgb) = decode(&out.0);
        assert_eq!((w, h), BODE_SIZE);
        assert!(ink(&rgb, w, 0, h) > 0.02, "the plot is (nearly) blank");
        assert!(ink(&rgb, w, 0, 40) > 0.001, "the title was not drawn");
    }

    #[test]
    fn a_bode_plot_without_points_is_an_error_and_bad_points_or_margins_are_survived() {
        let (points, m) = default_bode();
        let out = TempPng::new("bode-bad");
        let err = plot_bode(&[], &m, "none", &out.0).unwrap_err();
        assert!(matches!(err, PlotError::EmptyBode { .. }), "{err}");
        let mut bad = points[..40].to_vec();
        bad[3].loop_db = f64::NAN;
        bad[4].w_rad_s = -1.0;
        bad[5].plant_deg = f64::INFINITY;
        let no_margins = Margins::NONE;
        plot_bode(&bad, &no_margins, "bad", &out.0).unwrap();
        plot_bode(&points[7..8], &m, "one point", &out.0).unwrap();
        assert_eq!(decode(&out.0).0, BODE_SIZE.0);
    }

    fn lines(points: Vec<(f64, f64)>, log_y: bool) -> LinePlot {
        let series = vec![
            LineSeries { label: "a".into(), points: points.clone(), colour: 13, dashed: false },
            LineSeries { label: "b".into(), points, colour: 0, dashed: true },
        ];
        LinePlot {
            title: "lines".into(),
            x_desc: "x (rad)".into(),
            x_marker: Some((0.1, "marker".into())),
            x_log: false,
            panels: vec![
                LinePanel { y_desc: "log".into(), log_y, series: series.clone() },
                LinePanel { y_desc: "linear".into(), log_y: false, series },
            ],
        }
    }

    #[test]
    fn a_line_plot_renders_log_and_linear_panels_and_survives_zeros_nan_and_one_point() {
        let out = TempPng::new("lines");
        let points = vec![(0.2, 20.0), (0.05, 0.02), (0.1, 0.0), (0.12, f64::NAN), (0.15, 3.0)];
        plot_lines(&lines(points, true), &out.0).unwrap();
        let (w, h, rgb) = decode(&out.0);
        assert_eq!((w, h), line_plot_size(2));
        assert!(ink(&rgb, w, 0, h) > 0.02, "the plot is (nearly) blank");
        assert!(ink(&rgb, w, 0, 40) > 0.001, "the title was not drawn");
        plot_lines(&lines(vec![(1.0, 1.0)], true), &out.0).unwrap();
        plot_lines(&lines(vec![(1.0, -5.0), (2.0, f64::MAX)], true), &out.0).unwrap();
        let many: Vec<(f64, f64)> = (0..40).map(|i| (f64::from(i), f64::from(i * i))).collect();
        plot_lines(&lines(many, false), &out.0).unwrap();
    }

    #[test]
    fn a_line_plot_without_a_finite_x_is_an_error_and_writes_nothing() {
        let out = TempPng::new("lines-empty");
        let err = plot_lines(&lines(vec![(f64::NAN, 1.0)], true), &out.0).unwrap_err();
        assert!(matches!(err, PlotError::EmptyLines { .. }), "{err}");
        assert!(!out.0.exists());
    }

    /// Renders the nominal scenario (true gap 0.12 rad, nominal 0.1 rad) and the default
    /// Bode design to /tmp for a person to look at: `cargo test -p lashctl plot -- --ignored`.
    #[test]
    #[ignore = "writes example pictures to /tmp for inspection"]
    fn renders_the_examples_for_inspection() {
        let overrides = Overrides { backlash_rad: Some(0.12), ..Overrides::default() };
        let cfg = resolve(None, Some("nominal"), &overrides).unwrap();
        let rows = lashless::analysis::sim::simulate(&cfg).unwrap().rows;
        let meta = TracePlot {
            title:
                "nominal scenario, paper compensation, true a = 0.12 rad (controllers assume 0.1)"
                    .into(),
            a_nominal_rad: cfg.model.backlash_rad,
            a_true_rad: cfg.plant.backlash_rad,
        };
        plot_trace(&rows, &meta, Path::new("/tmp/plot-example-trace.png")).unwrap();
        let (points, m) = default_bode();
        let title = "contact controller: Bode design on eq. (7), Tustin at 1 ms";
        plot_bode(&points, &m, title, Path::new("/tmp/plot-example-bode.png")).unwrap();
    }
}
