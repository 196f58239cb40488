//! Charts for slides and reports, drawn with `plotters` into an in-memory RGB buffer
//! and handed back as an [`image::RgbImage`] (callers encode it, e.g. `img.save(path)`).
//!
//! This module holds what every chart shares: the bundled font (DejaVu Sans, compiled
//! in and registered once under [`FONT_FAMILY`], so no system fonts are needed; `text`
//! draws the charts' text with it), a common style sized to be readable on a slide,
//! the colours, `render` (runs a drawing closure on a fresh buffer) and [`ChartError`].
//! The charts themselves live in submodules:
//!
//! - [`sweep`]: a parameter sweep — success rate against one axis with Wilson
//!   intervals, a success heatmap over two axes, and the distribution of an error per
//!   cell.
//! - [`xy`]: line and dot panels on numeric axes, which the trial figures (the paper's
//!   Figs. 5, 6, 8, 9 and the error plot, in `crate::report::figures`) are made of.
//!
//! Callers pass plain data (strings, numbers, `Option`s); nothing in the public
//! signatures is a `plotters` type.

pub mod sweep;
pub mod xy;

pub use sweep::{
    CellPoint, error_distribution_chart, success_heatmap, success_rate_chart, wilson_interval,
};

mod text;

pub use text::register_font;
pub(crate) use text::{draw_text, fit_text, text_width};

use std::ops::Range;

use image::RgbImage;
use plotters::backend::RGBPixel;
use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The family name the bundled font (DejaVu Sans) is registered under with plotters.
pub const FONT_FAMILY: &str = "qualnav-dejavu-sans";

/// Default image size, pixels (width, height).
pub const SIZE: (u32, u32) = (1200, 800);
/// Text sizes, pixels: title, axis labels, tick labels, notes under the title.
pub const CAPTION_PX: f64 = 32.0;
pub const AXIS_LABEL_PX: f64 = 24.0;
pub const TICK_PX: f64 = 20.0;
pub const NOTE_PX: f64 = 19.0;
/// Space left free around the whole image, pixels.
pub(crate) const MARGIN: i32 = 20;
/// Longest a category label may be drawn (rotated or not) before it is cut with "…".
pub(crate) const MAX_LABEL_PX: u32 = 230;
/// Space between an axis and its tick labels, pixels.
pub(crate) const LABEL_GAP: i32 = 10;

/// Text and axes.
pub(crate) const INK: RGBColor = RGBColor(30, 30, 30);
/// Notes, "no runs" marks.
pub(crate) const MUTED: RGBColor = RGBColor(110, 110, 110);
/// Grid lines.
pub(crate) const GRID: RGBColor = RGBColor(225, 225, 225);
/// Data markers (success-rate dots, per-run dots).
pub(crate) const ACCENT: RGBColor = RGBColor(31, 90, 200);
/// Summary marks drawn over the data (medians).
pub(crate) const HIGHLIGHT: RGBColor = RGBColor(215, 40, 40);
/// Cells without runs.
pub(crate) const NO_DATA: RGBColor = RGBColor(200, 200, 200);

/// The drawing area every chart draws on.
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A chart could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum ChartError {
    /// The bundled font did not parse (a broken build, not bad input).
    #[error("the bundled chart font could not be loaded")]
    Font,
    /// `plotters` failed to draw (backend, layout or font error).
    #[error("drawing the chart failed: {0}")]
    Drawing(String),
    /// The data does not describe a chart (e.g. a heatmap row of the wrong length).
    #[error("chart data: {0}")]
    Data(String),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for ChartError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        ChartError::Drawing(e.to_string())
    }
}

/// Draws `draw` on a white `width × height` image and returns it.
pub(crate) fn render<F>((width, height): (u32, u32), draw: F) -> Result<RgbImage, ChartError>
where
    F: for<'a> FnOnce(&Area<'a>) -> Result<(), ChartError>,
{
    register_font()?;
    if width == 0 || height == 0 {
        return Err(ChartError::Data(format!("image size {width}×{height}")));
    }
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    {
        let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut buf, (width, height))
            .map_err(|e| ChartError::Drawing(e.to_string()))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    RgbImage::from_raw(width, height, buf)
        .ok_or_else(|| ChartError::Drawing("pixel buffer of the wrong size".into()))
}

/// Text in the chart font.
pub(crate) fn text_style(size: f64, colour: RGBColor) -> TextStyle<'static> {
    (FONT_FAMILY, size).into_font().color(&colour)
}

/// The title (and an optional note under it, in gray), centred across the top of an
/// area `header_width` pixels wide; it takes [`header_height`] pixels.
pub(crate) fn draw_header(
    area: &Area<'_>,
    header_width: i32,
    title: &str,
    note: Option<&str>,
) -> Result<(), ChartError> {
    let top = MARGIN / 2;
    let caption = text_style(CAPTION_PX, INK).pos(Pos::new(HPos::Center, VPos::Top));
    let title = fit_text(title, &caption, (header_width - 2 * MARGIN).max(1) as u32);
    draw_text(area, &title, (header_width / 2, top), &caption)?;
    if let Some(note) = note {
        let style = text_style(NOTE_PX, MUTED).pos(Pos::new(HPos::Center, VPos::Top));
        let note = fit_text(note, &style, (header_width - 2 * MARGIN).max(1) as u32);
        let y = top + (CAPTION_PX * 1.35) as i32;
        draw_text(area, &note, (header_width / 2, y), &style)?;
    }
    Ok(())
}

/// Height of the header [`draw_header`] draws, pixels.
pub(crate) fn header_height(with_note: bool) -> u32 {
    let title = MARGIN / 2 + (CAPTION_PX * 1.35) as i32;
    let note = if with_note { (NOTE_PX * 1.5) as i32 } else { 0 };
    (title + note + 6) as u32
}

/// How the labels of a categorical axis are laid out.
pub(crate) struct CategoryLabels {
    /// The labels, cut to [`MAX_LABEL_PX`].
    pub labels: Vec<String>,
    /// Read bottom to top (rotated a quarter turn) instead of horizontally.
    pub rotated: bool,
    /// Every `step`-th label is drawn (1: all).
    pub step: usize,
    /// Pixels the labels take away from the axis.
    pub depth: u32,
}

/// Lays out `labels` spaced `spacing_px` apart along a horizontal axis: horizontal
/// when they all fit side by side, else rotated; rotated labels closer than a line
/// height are thinned to every `step`-th.
pub(crate) fn layout_x_categories(labels: &[String], spacing_px: f64) -> CategoryLabels {
    let style = text_style(TICK_PX, INK);
    let labels: Vec<String> = labels
        .iter()
        .map(|l| fit_text(l, &style, MAX_LABEL_PX))
        .collect();
    let widest = labels
        .iter()
        .map(|l| text_width(l, &style))
        .max()
        .unwrap_or(0);
    let line = (TICK_PX * 1.15).ceil();
    if f64::from(widest) + 10.0 <= spacing_px {
        return CategoryLabels {
            labels,
            rotated: false,
            step: 1,
            depth: line as u32,
        };
    }
    let step = ((line / spacing_px.max(1.0)).ceil() as usize).max(1);
    CategoryLabels {
        labels,
        rotated: true,
        step,
        depth: widest,
    }
}

/// Draws category labels under a horizontal axis: label `i` centred on pixel column
/// `xs[i]`, its top `gap` pixels below row `axis_y`.
pub(crate) fn draw_x_categories(
    area: &Area<'_>,
    layout: &CategoryLabels,
    xs: &[i32],
    axis_y: i32,
    gap: i32,
) -> Result<(), ChartError> {
    let upright = text_style(TICK_PX, INK).pos(Pos::new(HPos::Center, VPos::Top));
    let rotated = text_style(TICK_PX, INK)
        .transform(FontTransform::Rotate270)
        .pos(Pos::new(HPos::Right, VPos::Center));
    for (i, (label, &x)) in layout.labels.iter().zip(xs).enumerate() {
        if i % layout.step != 0 {
            continue;
        }
        if layout.rotated {
            draw_text(area, label, (x, axis_y + gap), &rotated)?;
        } else {
            draw_text(area, label, (x, axis_y + gap), &upright)?;
        }
        area.draw(&PathElement::new(vec![(x, axis_y), (x, axis_y + 5)], INK))?;
    }
    Ok(())
}

/// Labels for numeric ticks: every value with the fewest decimals (up to 6) that
/// write them all exactly; no "-0".
pub(crate) fn tick_labels(ticks: &[f64]) -> Vec<String> {
    let exact = |d: i32| {
        let f = 10f64.powi(d);
        ticks.iter().all(|v| ((v * f).round() - v * f).abs() < 1e-6)
    };
    let decimals = (0..=6).find(|&d| exact(d)).unwrap_or(6) as usize;
    ticks
        .iter()
        .map(|v| {
            let s = format!("{v:.decimals$}");
            match s.strip_prefix('-') {
                Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
                _ => s,
            }
        })
        .collect()
}

/// Height of an axis description, pixels.
pub(crate) const DESC_PX: u32 = AXIS_LABEL_PX as u32 + 4;

/// Width of a y label area holding tick labels as wide as `widest` and a rotated
/// axis description.
pub(crate) fn y_area_width(widest: &str) -> u32 {
    text_width(widest, &text_style(TICK_PX, INK)) + LABEL_GAP as u32 + 12 + DESC_PX
}

/// Height of an x label area holding labels `depth` pixels deep and an axis
/// description.
pub(crate) fn x_area_height(depth: u32) -> u32 {
    LABEL_GAP as u32 + depth + 12 + DESC_PX
}

/// Tick labels of a plot whose pixels are `plot`: `x` as (pixel column, label) under
/// it, `y` as (pixel row, label) left of it.
pub(crate) fn draw_tick_labels(
    area: &Area<'_>,
    plot: &(Range<i32>, Range<i32>),
    x: &[(i32, String)],
    y: &[(i32, String)],
) -> Result<(), ChartError> {
    let below = text_style(TICK_PX, INK).pos(Pos::new(HPos::Center, VPos::Top));
    for (px, label) in x {
        draw_text(area, label, (*px, plot.1.end + LABEL_GAP), &below)?;
    }
    let left = text_style(TICK_PX, INK).pos(Pos::new(HPos::Right, VPos::Center));
    for (py, label) in y {
        draw_text(area, label, (plot.0.start - LABEL_GAP, *py), &left)?;
    }
    Ok(())
}

/// Axis descriptions of a plot whose pixels are `plot`: `x` centred under it with
/// its bottom at row `x.1`; `y` read bottom to top, centred beside it, its top at
/// column `y.1`.
pub(crate) fn draw_axis_descs(
    area: &Area<'_>,
    plot: &(Range<i32>, Range<i32>),
    x: Option<(&str, i32)>,
    y: Option<(&str, i32)>,
) -> Result<(), ChartError> {
    if let Some((desc, bottom)) = x {
        let style = text_style(AXIS_LABEL_PX, INK).pos(Pos::new(HPos::Center, VPos::Bottom));
        let width = (plot.0.end - plot.0.start).max(1) as u32;
        let desc = fit_text(desc, &style, width);
        draw_text(
            area,
            &desc,
            ((plot.0.start + plot.0.end) / 2, bottom),
            &style,
        )?;
    }
    if let Some((desc, left)) = y {
        let style = text_style(AXIS_LABEL_PX, INK)
            .transform(FontTransform::Rotate270)
            .pos(Pos::new(HPos::Center, VPos::Top));
        let height = (plot.1.end - plot.1.start).max(1) as u32;
        let desc = fit_text(desc, &style, height);
        draw_text(area, &desc, (left, (plot.1.start + plot.1.end) / 2), &style)?;
    }
    Ok(())
}

/// Viridis (matplotlib's default map: perceptually ordered, readable in gray and by
/// most colour-blind readers) at `t` in 0..=1.
pub(crate) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = t * (STOPS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(STOPS.len() - 2);
    let f = pos - i as f64;
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Black or white, whichever reads better on `background`.
pub(crate) fn text_colour_on(background: RGBColor) -> RGBColor {
    let RGBColor(r, g, b) = background;
    let luma = 0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b);
    if luma > 140.0 { INK } else { WHITE }
}

#[cfg(test)]
pub(crate) mod test_util;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn font_registers_twice_and_renders_text() {
        register_font().unwrap();
        register_font().unwrap();
        let img = render((300, 100), |root| {
            let style = text_style(CAPTION_PX, INK).pos(Pos::new(HPos::Left, VPos::Top));
            draw_text(root, "Hg 123", (10, 10), &style)
        })
        .unwrap();
        assert_eq!(img.dimensions(), (300, 100));
        assert!(test_util::dark(&img, (0, 0, 300, 100)) > 100);
    }

    #[test]
    fn tick_labels_use_the_decimals_they_need() {
        assert_eq!(tick_labels(&[0.0, 20.0, 100.0]), ["0", "20", "100"]);
        assert_eq!(
            tick_labels(&[0.1, 0.2, 0.30000000000000004]),
            ["0.1", "0.2", "0.3"]
        );
        assert_eq!(tick_labels(&[-0.0, 0.25, 0.5]), ["0.00", "0.25", "0.50"]);
    }

    #[test]
    fn zero_size_is_an_error() {
        assert!(matches!(
            render((0, 10), |_| Ok(())),
            Err(ChartError::Data(_))
        ));
    }

    #[test]
    fn viridis_ends_and_text_contrast() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(text_colour_on(viridis(0.0)), WHITE);
        assert_eq!(text_colour_on(viridis(1.0)), INK);
    }
}
