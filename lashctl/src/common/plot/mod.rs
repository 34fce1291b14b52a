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
//!
//! By concern: `trace` draws the four-panel trace plot, `bode` the Bode diagram and
//! `lines` the line plots of swept metrics; `axis` holds the ranges and tick positions,
//! `format` the number formats, `series` the decimation and drawing of lines and
//! `legend` the legend column. This file holds the public entry points, the error, the
//! picture sizes, the font, text sizes and colours all plots share, and the rendering
//! frame (font, bitmap, PNG, file, title).

mod axis;
mod bode;
mod format;
mod legend;
mod lines;
mod series;
#[cfg(test)]
mod test_support;
mod trace;

use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use lashless::analysis::trace::TraceRow;
use lashless::control::design::{BodePoint, Margins};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub use lines::{LinePanel, LinePlot, LineSeries};
pub use trace::TracePlot;

use axis::extent;
use bode::draw_bode;
use lines::draw_lines;
use trace::draw_trace;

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

/// Width of a line plot, pixels.
pub const LINES_WIDTH: u32 = 1400;

/// Height of one panel of a line plot, pixels; the title band comes on top.
pub const LINES_PANEL_H: u32 = 560;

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

// ---------------------------------------------------------------------------------------
// Rendering frame: font, bitmap, PNG, file, title.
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

/// Labelled ticks plotters puts along an axis unless told otherwise.
const DEFAULT_LABELS: usize = 11;

/// A panel's chart on the bitmap, over axes `X` and `Y`.
type PanelChart<'a, 'b, X, Y> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>;

/// How a panel labels its grid and axes.
struct PanelAxes<'f> {
    /// About this many labelled ticks along x and along y (an axis with ticks of its own,
    /// a [`TickedAxis`](axis::TickedAxis), has them all).
    labels: (usize, usize),
    x_fmt: &'f dyn Fn(&f64) -> String,
    y_fmt: &'f dyn Fn(&f64) -> String,
    /// Given to the bottom panel only, which names the horizontal axis.
    x_desc: Option<&'f str>,
    y_desc: &'f str,
}

/// A panel's chart over `x` and `y` with its grid and axes drawn. Every panel has the
/// same margins and shows its horizontal tick labels (to read values in the upper panels
/// too); the bottom one leaves room below them for the axis description.
fn panel_chart<'a, 'b, X, Y>(
    area: &'a Area<'b>,
    x: X,
    y: Y,
    axes: &PanelAxes<'_>,
) -> DrawResult<PanelChart<'a, 'b, X::CoordDescType, Y::CoordDescType>>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .margin_top(14)
        .margin_right(12)
        .margin_left(6)
        .x_label_area_size(if axes.x_desc.is_some() { 62 } else { 30 })
        .y_label_area_size(Y_LABEL_W)
        .build_cartesian_2d(x, y)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(axes.labels.0)
        .y_labels(axes.labels.1)
        .x_label_formatter(axes.x_fmt)
        .y_label_formatter(axes.y_fmt)
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, DESC_PX))
        .light_line_style(C_GRID_LIGHT)
        .bold_line_style(C_GRID_BOLD)
        .y_desc(axes.y_desc);
    if let Some(desc) = axes.x_desc {
        mesh.x_desc(desc);
    }
    mesh.draw()?;
    Ok(chart)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::plot::test_support::{default_bode, meta, synthetic};
    use lashless::config::{Overrides, resolve};

    #[test]
    fn an_unwritable_path_is_a_write_error_naming_it() {
        let path = Path::new("/nonexistent-dir-for-lashctl/plot.png");
        let err = plot_trace(&synthetic(10), &meta("x"), path).unwrap_err();
        assert!(matches!(err, PlotError::Write { .. }), "{err}");
        assert!(err.to_string().contains("/nonexistent-dir-for-lashctl/plot.png"));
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
