//! Legends: the column right of each panel that holds them, their entries and swatches.

use plotters::prelude::*;

use super::{Area, DrawResult, FONT, LEGEND_PX};

/// Splits a panel into its chart (left) and its legend column (right).
pub(super) fn with_legend<'b>(panel: &Area<'b>, legend_w: u32) -> (Area<'b>, Area<'b>) {
    let (w, _) = panel.dim_in_pixel();
    panel.split_horizontally(w.saturating_sub(legend_w))
}

/// How a legend entry shows its series.
#[derive(Debug, Clone, Copy)]
pub(super) enum Swatch {
    Line(ShapeStyle),
    Dashed(ShapeStyle),
    Band(RGBAColor),
    Ring(ShapeStyle),
}

/// One legend entry; `label` may span several lines.
#[derive(Debug, Clone)]
pub(super) struct Entry {
    label: String,
    swatch: Swatch,
}

impl Entry {
    pub(super) fn new(label: impl Into<String>, swatch: Swatch) -> Entry {
        Entry { label: label.into(), swatch }
    }
}

/// Draws a legend in a panel's right-hand column, top-aligned with the plotting area.
pub(super) fn draw_legend(area: &Area<'_>, entries: &[Entry]) -> DrawResult {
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
