//! Axis ranges and tick positions: the extent of the data, the padded range over it,
//! 1-2-5 steps, decade ticks, and an axis with ticks of its own.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;

use super::VALUE_LIMIT;

/// The smallest and largest finite value, or none.
pub(super) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// Clamps a finite value into ±[`VALUE_LIMIT`].
pub(super) fn limit(v: f64) -> f64 {
    v.clamp(-VALUE_LIMIT, VALUE_LIMIT)
}

/// An axis range over `extent` with `pad` of its span added on each side. A single value
/// gets ±10 % of itself (±1 around zero); no value at all gets −1…1.
pub(super) fn axis_range(extent: Option<(f64, f64)>, pad: f64) -> Range<f64> {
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

/// The 1-2-5 step at or above `raw`.
pub(super) fn nice_step(raw: f64) -> f64 {
    let k = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * k).find(|s| *s >= raw).unwrap_or(10.0 * k)
}

/// Ticks on a 1-2-5 step giving about `count` labelled ticks over `r`, with light grid
/// lines halfway between.
pub(super) fn even_ticks(r: &Range<f64>, count: f64) -> (Vec<f64>, Vec<f64>) {
    let step = nice_step((r.end - r.start) / count);
    let on = |step: f64| -> Vec<f64> {
        let first = (r.start / step).ceil();
        let n = ((r.end / step).floor() - first).clamp(0.0, 1000.0) as usize;
        (0..=n).map(|i| (first + i as f64) * step).filter(|v| r.contains(v)).collect()
    };
    (on(step), on(step / 2.0))
}

/// Labelled ticks at the decades of [lo, hi] (with 2× and 5× added when fewer than three
/// decades fall inside; at most a dozen), grid lines at every 1…9 × 10ᵏ.
pub(super) fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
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

/// A linear f64 axis with given tick positions. (`with_key_points` on a plain f64 range
/// loses the range's label formatter, and the mesh then refuses it.)
pub(super) struct TickedAxis {
    pub(super) inner: RangedCoordf64,
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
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
