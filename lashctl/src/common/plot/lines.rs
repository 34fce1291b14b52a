//! Line plots: metrics against a swept parameter (`lashctl sweep`, the robustness and
//! frequency figures), panels stacked over one shared horizontal axis.

use std::ops::Range;

use plotters::prelude::*;

use super::axis::{TickedAxis, axis_range, even_ticks, extent, limit, log_ticks};
use super::format::{fmt_frequency, fmt_value, tick_formatter};
use super::legend::{Entry, Swatch, draw_legend, with_legend};
use super::series::{draw_runs, finite_runs};
use super::{
    Area, C_BLUE, C_DARK, C_GREEN, C_GREY, C_ORANGE, C_PURPLE, C_RED, DEFAULT_LABELS, DrawResult,
    PanelAxes, panel_chart, titled,
};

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

/// `log_labels`: the x values are log10 of what the tick labels show.
pub(super) fn draw_lines(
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
    let axes = PanelAxes {
        labels: (DEFAULT_LABELS, DEFAULT_LABELS),
        x_fmt: &x_fmt,
        y_fmt: &y_fmt,
        x_desc,
        y_desc: spec.y_desc.as_str(),
    };
    let mut chart = panel_chart(&area, x_axis, y_axis, &axes)?;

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

#[cfg(test)]
mod tests {
    use crate::common::plot::test_support::{TempPng, decode, ink};
    use crate::common::plot::{
        LinePanel, LinePlot, LineSeries, PlotError, line_plot_size, plot_lines,
    };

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
}
