//! The trace plot: θr/θl, θd with the ±a band, Tm/Ts and the supervisor mode, stacked
//! over one time axis.

use std::ops::Range;

use lashless::analysis::trace::TraceRow;
use lashless::wire::ModeCode;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::axis::{axis_range, extent, limit};
use super::format::{fmt_value, tick_formatter};
use super::legend::{Entry, Swatch, draw_legend, with_legend};
use super::series::{decimate, draw_runs};
use super::{
    Area, C_BAND, C_BLUE, C_DARK, C_GREEN, C_GREY, C_ORANGE, C_RED, DrawResult, PanelAxes,
    PanelChart, panel_chart, titled,
};

/// What [`plot_trace`](super::plot_trace) draws besides the rows.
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

/// Width of the column on the right of each panel that holds its legend, pixels. Legends
/// stay outside the data so they never hide a curve.
const TRACE_LEGEND_W: u32 = 270;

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

/// Draws the title and the four panels of [`plot_trace`](super::plot_trace).
pub(super) fn draw_trace(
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
    gap_panel(p_gap, &x, &ts, rows, meta)?;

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
    mode_panel(p_mode, &x, &ts, rows)
}

/// The θd = θm − θl panel: the nominal ±a band shaded under the line, the true ±a dashed
/// when it differs.
fn gap_panel(
    panel: &Area<'_>,
    x: &Range<f64>,
    ts: &[f64],
    rows: &[&TraceRow],
    meta: &TracePlot,
) -> DrawResult {
    let (area, legend) = with_legend(panel, TRACE_LEGEND_W);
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
        entries.push(Entry::new(format!("±a nominal = {} rad", fmt_value(a)), Swatch::Band(band)));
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
        entries.push(Entry::new(format!("±a true = {} rad", fmt_value(a)), Swatch::Dashed(s_true)));
    }
    draw_runs(&mut chart, &decimate(ts, rows.iter().map(gap), x, columns), s_gap)?;
    draw_legend(&legend, &entries)
}

/// The mode panel: each stretch of constant mode a thick step coloured by its direction,
/// joined by thin grey risers where the mode changes.
fn mode_panel(panel: &Area<'_>, x: &Range<f64>, ts: &[f64], rows: &[&TraceRow]) -> DrawResult {
    let (area, legend) = with_legend(panel, TRACE_LEGEND_W);
    let top = rows.iter().map(|r| r.mode).max().unwrap_or(0).max(2);
    let y = -0.5..f64::from(top) + 0.5;
    let mut chart = time_chart(&area, x.clone(), y, "mode", true, &mode_label, 4)?;
    let runs = mode_runs(rows, ts, x);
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
    draw_legend(&legend, &entries)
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

type TimeChart<'a, 'b> = PanelChart<'a, 'b, RangedCoordf64, RangedCoordf64>;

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
    let x_desc = bottom.then_some("time (s)");
    let axes = PanelAxes { labels: (14, y_labels), x_fmt: &x_fmt, y_fmt, x_desc, y_desc };
    panel_chart(area, x, y, &axes)
}

#[cfg(test)]
mod tests {
    use crate::common::plot::test_support::{TempPng, decode, ink, meta, synthetic};
    use crate::common::plot::{PlotError, TRACE_SIZE, TracePlot, plot_trace};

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
}
