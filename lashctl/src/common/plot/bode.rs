//! The Bode plot: magnitude and phase of plant, controller and loop over log frequency,
//! with the margins marked where they lie in the plotted band.

use std::ops::Range;

use lashless::control::design::{BodePoint, Margins};
use plotters::coord::CoordTranslate;
use plotters::coord::combinators::{BindKeyPoints, IntoLogRange, LogCoord, WithKeyPoints};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::axis::{TickedAxis, axis_range, extent, limit, log_ticks, nice_step};
use super::format::{fmt_frequency, fmt_value, fmt_value_1, tick_formatter};
use super::legend::{Entry, Swatch, draw_legend, with_legend};
use super::series::{draw_runs, finite_runs};
use super::{
    Area, C_BLUE, C_DARK, C_GREEN, C_GREY, C_ORANGE, C_PURPLE, C_RED, DEFAULT_LABELS, DrawResult,
    FONT, LEGEND_PX, PanelAxes, PanelChart, panel_chart, titled,
};

/// Width of the column on the right of each panel that holds its legend, pixels. Legends
/// stay outside the data so they never hide a curve.
const BODE_LEGEND_W: u32 = 300;

/// A curve of the Bode data: the value it draws of each point.
type Curve = fn(&BodePoint) -> f64;

/// Draws the title, the magnitude panel on top and the phase panel below it.
pub(super) fn draw_bode(
    root: &Area<'_>,
    points: &[BodePoint],
    m: &Margins,
    title: &str,
) -> DrawResult {
    let body = titled(root, title)?;
    let (_, h) = body.dim_in_pixel();
    let (p_mag, p_phase) = body.split_vertically(h * 52 / 100);
    let frame = BodeFrame::new(points, m);
    magnitude_panel(&p_mag, &frame)?;
    phase_panel(&p_phase, &frame)
}

/// What both panels share: the points and margins, the plotted band and its ticks, the
/// line styles and the loop gain at the resonance.
struct BodeFrame<'a> {
    points: &'a [BodePoint],
    m: &'a Margins,
    w_lo: f64,
    w_hi: f64,
    bold_w: Vec<f64>,
    light_w: Vec<f64>,
    /// The margins' loop gain at the resonance, else interpolated from the points.
    resonance_db: Option<f64>,
    s_plant: ShapeStyle,
    s_controller: ShapeStyle,
    s_loop: ShapeStyle,
    s_ref: ShapeStyle,
    s_pm: ShapeStyle,
    s_gm: ShapeStyle,
    s_res: ShapeStyle,
}

impl<'a> BodeFrame<'a> {
    fn new(points: &'a [BodePoint], m: &'a Margins) -> BodeFrame<'a> {
        let (w_lo, w_hi) = log_extent(points);
        let (bold_w, light_w) = log_ticks(w_lo, w_hi);
        let resonance_db = if m.resonance_loop_gain_db.is_finite() {
            Some(limit(m.resonance_loop_gain_db))
        } else {
            interp_log(points, m.resonance_rad_s, |p| p.loop_db)
        };
        BodeFrame {
            points,
            m,
            w_lo,
            w_hi,
            bold_w,
            light_w,
            resonance_db,
            s_plant: C_BLUE.stroke_width(2),
            s_controller: C_ORANGE.stroke_width(2),
            s_loop: C_DARK.stroke_width(3),
            s_ref: C_GREY.stroke_width(2),
            s_pm: C_GREEN.stroke_width(4),
            s_gm: C_PURPLE.stroke_width(4),
            s_res: C_RED.stroke_width(2),
        }
    }

    /// A finite frequency inside the plotted band.
    fn in_band(&self, w: f64) -> bool {
        w.is_finite() && w >= self.w_lo && w <= self.w_hi
    }

    /// `f` interpolated at `w` (see [`interp_log`]).
    fn at(&self, w: f64, f: Curve) -> Option<f64> {
        interp_log(self.points, w, f)
    }

    /// A circle of `radius` on `curve` at `w`, if `w` lies in the band and the curve has a
    /// value there.
    fn circle_on(&self, w: f64, curve: Curve, radius: i32, style: ShapeStyle) -> Option<Mark> {
        if !self.in_band(w) {
            return None;
        }
        Some(Mark::Circle((w, self.at(w, curve)?), radius, style))
    }

    /// Draws the plant, controller and loop curves `[plant, controller, loop]`.
    fn draw_curves<CT>(
        &self,
        chart: &mut ChartContext<'_, BitMapBackend<'_>, CT>,
        curves: [Curve; 3],
    ) -> DrawResult
    where
        CT: CoordTranslate<From = (f64, f64)>,
    {
        let styles = [self.s_plant, self.s_controller, self.s_loop];
        for (f, style) in curves.into_iter().zip(styles) {
            let runs = finite_runs(self.points.iter().map(|p| (limit(p.w_rad_s), f(p))));
            draw_runs(chart, &runs, style)?;
        }
        Ok(())
    }
}

/// The magnitude panel: the three curves over the 0 dB line, the gain crossover, the gain
/// margin as a segment up from the phase crossover, the resonance ringed.
fn magnitude_panel(panel: &Area<'_>, f: &BodeFrame<'_>) -> DrawResult {
    let (area, legend) = with_legend(panel, BODE_LEGEND_W);
    let values = f.points.iter().flat_map(|p| [p.plant_db, p.controller_db, p.loop_db]);
    let y = axis_range(extent(values.chain([0.0])), 0.05);
    let y_fmt = tick_formatter(y.end - y.start);
    let mut chart =
        bode_chart(&area, f, RangedCoordf64::from(y), &y_fmt, "magnitude (dB)", 12, None)?;
    chart.draw_series(DashedLineSeries::new([(f.w_lo, 0.0), (f.w_hi, 0.0)], 12, 8, f.s_ref))?;
    f.draw_curves(&mut chart, [|p| p.plant_db, |p| p.controller_db, |p| p.loop_db])?;
    draw_marks(&mut chart, magnitude_marks(f))?;
    draw_legend(
        &legend,
        &[
            Entry::new("plant G, eq. (7)", Swatch::Line(f.s_plant)),
            Entry::new("controller C", Swatch::Line(f.s_controller)),
            Entry::new("loop L = C·G", Swatch::Line(f.s_loop)),
            Entry::new("0 dB", Swatch::Dashed(f.s_ref)),
        ],
    )
}

/// The frequency axis of both panels: log ω over the plotted band with its ticks.
type FrequencyAxis = WithKeyPoints<LogCoord<f64>>;

/// Builds a panel's chart over the plotted band and draws its grid and axes: frequency
/// tick labels on every panel, `y_labels` value labels and `y_desc`; only the bottom panel
/// (with `x_desc`) names the frequency axis.
fn bode_chart<'a, 'b, Y>(
    area: &'a Area<'b>,
    f: &BodeFrame<'_>,
    y: Y,
    y_fmt: &dyn Fn(&f64) -> String,
    y_desc: &str,
    y_labels: usize,
    x_desc: Option<&str>,
) -> DrawResult<PanelChart<'a, 'b, FrequencyAxis, Y>>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let w_fmt = |w: &f64| fmt_frequency(*w);
    let x_axis = (f.w_lo..f.w_hi).log_scale().with_key_points(f.bold_w.clone());
    let x_axis = x_axis.with_light_points(f.light_w.clone());
    let axes =
        PanelAxes { labels: (DEFAULT_LABELS, y_labels), x_fmt: &w_fmt, y_fmt, x_desc, y_desc };
    panel_chart(area, x_axis, y, &axes)
}

/// The margins on the magnitude panel: a dot at the gain crossover, the gain margin as a
/// segment from the loop gain at the phase crossover up by the margin, the resonance.
fn magnitude_marks(f: &BodeFrame<'_>) -> Vec<Mark> {
    let (m, crossover, phase_crossover) = (f.m, f.m.crossover_rad_s, f.m.phase_crossover_rad_s);
    let mut marks = Vec::new();
    marks.extend(f.circle_on(crossover, |p| p.loop_db, 6, f.s_pm.filled()));
    if f.in_band(phase_crossover)
        && m.gain_margin_db.is_finite()
        && let Some(db) = f.at(phase_crossover, |p| p.loop_db)
    {
        let top = limit(db + m.gain_margin_db);
        marks.push(Mark::Segment([(phase_crossover, db), (phase_crossover, top)], f.s_gm));
        marks.push(Mark::Circle((phase_crossover, db), 5, f.s_gm.filled()));
        let label = format!("GM {} dB", fmt_value_1(m.gain_margin_db));
        // Above the 0 dB line, clear of the loop curve that falls away below it.
        marks.push(Mark::Tag((phase_crossover, top), label, C_PURPLE, (8, -24)));
    }
    if f.in_band(m.resonance_rad_s)
        && let Some(db) = f.resonance_db
    {
        marks.push(Mark::Circle((m.resonance_rad_s, db), 7, f.s_res));
        marks.push(Mark::Tag((m.resonance_rad_s, db), "resonance".into(), C_RED, (10, -9)));
    }
    marks
}

/// The phase panel: the three curves over the −180° line, the phase margin as a segment
/// down from the gain crossover, the phase crossover, the resonance ringed; the legend
/// states the margins.
fn phase_panel(panel: &Area<'_>, f: &BodeFrame<'_>) -> DrawResult {
    let (area, legend) = with_legend(panel, BODE_LEGEND_W);
    let values = f.points.iter().flat_map(|p| [p.plant_deg, p.controller_deg, p.loop_deg]);
    let y = axis_range(extent(values.chain([-180.0])), 0.05);
    let y_fmt = tick_formatter(y.end - y.start);
    let (bold_deg, light_deg) = degree_ticks(&y);
    let y_axis = TickedAxis { inner: y.clone().into(), bold: bold_deg, light: light_deg };
    // The phase's own ticks are all labelled, whatever the count.
    let x_desc = Some("ω (rad/s)");
    let mut chart = bode_chart(&area, f, y_axis, &y_fmt, "phase (deg)", DEFAULT_LABELS, x_desc)?;
    let reference = [(f.w_lo, -180.0), (f.w_hi, -180.0)];
    chart.draw_series(DashedLineSeries::new(reference, 12, 8, f.s_ref))?;
    f.draw_curves(&mut chart, [|p| p.plant_deg, |p| p.controller_deg, |p| p.loop_deg])?;
    draw_marks(&mut chart, phase_marks(f))?;
    draw_legend(&legend, &margin_entries(f))
}

/// The margins on the phase panel: the phase margin as a segment from the loop phase at
/// the gain crossover down by the margin, a dot at the phase crossover, the resonance.
fn phase_marks(f: &BodeFrame<'_>) -> Vec<Mark> {
    let (m, crossover, phase_crossover) = (f.m, f.m.crossover_rad_s, f.m.phase_crossover_rad_s);
    let mut marks = Vec::new();
    if f.in_band(crossover)
        && m.phase_margin_deg.is_finite()
        && let Some(deg) = f.at(crossover, |p| p.loop_deg)
    {
        let bottom = limit(deg - m.phase_margin_deg);
        marks.push(Mark::Segment([(crossover, bottom), (crossover, deg)], f.s_pm));
        marks.push(Mark::Circle((crossover, deg), 5, f.s_pm.filled()));
        // Below the end of the segment, where nothing else is drawn: beside it the
        // label would sit on the loop's phase curve.
        let label = format!("PM {}°", fmt_value_1(m.phase_margin_deg));
        marks.push(Mark::Tag((crossover, bottom), label, C_GREEN, (-20, 14)));
    }
    marks.extend(f.circle_on(phase_crossover, |p| p.loop_deg, 6, f.s_gm.filled()));
    marks.extend(f.circle_on(m.resonance_rad_s, |p| p.loop_deg, 7, f.s_res));
    marks
}

/// The phase panel's legend: the phase margin, the gain margin and the resonance as
/// numbers (or why there is none), and the −180° line.
fn margin_entries(f: &BodeFrame<'_>) -> [Entry; 4] {
    let m = f.m;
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
    let res = match (m.resonance_rad_s.is_finite(), f.resonance_db) {
        (true, Some(db)) => format!(
            "resonance {} rad/s\nloop gain {} dB",
            fmt_value(m.resonance_rad_s),
            fmt_value_1(db)
        ),
        _ => "resonance: not found".to_string(),
    };
    [
        Entry::new(pm, Swatch::Line(f.s_pm)),
        Entry::new(gm, Swatch::Line(f.s_gm)),
        Entry::new(res, Swatch::Ring(f.s_res)),
        Entry::new("−180°", Swatch::Dashed(f.s_ref)),
    ]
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

/// One mark of a margin on a Bode panel.
#[derive(Debug, Clone)]
enum Mark {
    /// A dot (a filled style) or a ring around a point, radius in pixels.
    Circle((f64, f64), i32, ShapeStyle),
    /// A straight line between two points.
    Segment([(f64, f64); 2], ShapeStyle),
    /// A short bold label of a colour at a pixel offset from a point (see [`draw_tag`]).
    Tag((f64, f64), String, RGBColor, (i32, i32)),
}

/// Draws the marks in their order, each over the ones before.
fn draw_marks<CT>(
    chart: &mut ChartContext<'_, BitMapBackend<'_>, CT>,
    marks: Vec<Mark>,
) -> DrawResult
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    for mark in marks {
        match mark {
            Mark::Circle(at, radius, style) => {
                chart.draw_series(std::iter::once(Circle::new(at, radius, style)))?;
            }
            Mark::Segment(ends, style) => {
                chart.draw_series(std::iter::once(PathElement::new(ends, style)))?;
            }
            Mark::Tag(at, text, colour, offset) => draw_tag(chart, at, text, colour, offset)?,
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use lashless::control::design::Margins;

    use crate::common::plot::test_support::{TempPng, decode, default_bode, ink};
    use crate::common::plot::{BODE_SIZE, PlotError, plot_bode};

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
}
