//! Lines of data: runs of finite points, decimated to a few points per pixel column for
//! long traces, drawn as polylines of one-pixel strokes.

use std::ops::Range;

use plotters::coord::CoordTranslate;
use plotters::prelude::*;

use super::DrawResult;
use super::axis::limit;

/// Cuts a series into runs of finite points (a NaN or an infinity breaks the line) and keeps
/// of each pixel column the first, smallest, largest and last point, in their order. A
/// column then draws exactly as with every point (a vertical stroke from min to max, joined
/// to its neighbours), so 12 500 rows cost ≈ 4 points per column and a one-tick spike stays.
pub(super) fn decimate(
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
pub(super) fn finite_runs(points: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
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
pub(super) fn draw_runs<CT>(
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

#[cfg(test)]
mod tests {
    use super::decimate;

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
}
