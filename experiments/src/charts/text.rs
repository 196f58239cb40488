//! Text in the bundled font, laid out and rasterised with `ab_glyph` and drawn pixel by
//! pixel onto the chart.
//!
//! The font is also registered with `plotters` (so anything plotters itself writes uses
//! it), but the charts write their own text: plotters' `ab_glyph` text places each
//! glyph at its ink box instead of its origin, dropping the side bearing, which makes
//! the letter spacing visibly uneven ("th at"), and it puts the baseline half a size
//! below the anchor. Here glyphs go at their advances, with kerning and bearings, and
//! anchors refer to the font's ascent and descent.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::{Area, ChartError, FONT_FAMILY};

/// DejaVu Sans 2.37 (licence: `experiments/fonts/LICENSE-DejaVu.txt`).
static FONT_BYTES: &[u8] = include_bytes!("../../fonts/DejaVuSans.ttf");

/// The bundled font, parsed and registered with plotters under [`FONT_FAMILY`] on
/// first use; `None` if the bytes do not parse.
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| {
        let font = FontRef::try_from_slice(FONT_BYTES).ok()?;
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_BYTES).ok()?;
        Some(font)
    })
    .as_ref()
}

/// Registers the bundled font under [`FONT_FAMILY`], once per process.
pub fn register_font() -> Result<(), ChartError> {
    font().map(|_| ()).ok_or(ChartError::Font)
}

/// Width of `text` at `size` pixels (the advances and kerning), pixels.
fn advance_width(font: &FontRef<'static>, size: f32, text: &str) -> f32 {
    let scaled = font.as_scaled(PxScale::from(size));
    let mut width = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            width += scaled.kern(p, id);
        }
        width += scaled.h_advance(id);
        prev = Some(id);
    }
    width
}

/// Width of `text` in `style`, pixels (along the text, whatever its rotation).
pub(crate) fn text_width(text: &str, style: &TextStyle<'_>) -> u32 {
    font().map_or(0, |f| {
        advance_width(f, style.font.get_size() as f32, text).ceil() as u32
    })
}

/// `text`, cut with "…" so it is at most `max_px` wide in `style`.
pub(crate) fn fit_text(text: &str, style: &TextStyle<'_>, max_px: u32) -> String {
    if text_width(text, style) <= max_px {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    for keep in (1..chars.len()).rev() {
        let cut: String = chars[..keep].iter().collect::<String>() + "…";
        if text_width(&cut, style) <= max_px {
            return cut;
        }
    }
    "…".to_string()
}

/// Draws `text` in `style` (size, colour, anchor, rotation) with its anchor at pixel
/// `pos` of `area`. The anchor's vertical part refers to the line box: `Top` is the
/// ascent, `Bottom` the descent, `Center` halfway between.
pub(crate) fn draw_text(
    area: &Area<'_>,
    text: &str,
    pos: (i32, i32),
    style: &TextStyle<'_>,
) -> Result<(), ChartError> {
    let font = font().ok_or(ChartError::Font)?;
    let size = style.font.get_size() as f32;
    let scale = PxScale::from(size);
    let scaled = font.as_scaled(scale);
    let width = advance_width(font, size, text);
    let start = match style.pos.h_pos {
        HPos::Left => 0.0,
        HPos::Center => -width / 2.0,
        HPos::Right => -width,
    };
    let baseline = match style.pos.v_pos {
        VPos::Top => scaled.ascent(),
        VPos::Center => (scaled.ascent() + scaled.descent()) / 2.0,
        VPos::Bottom => scaled.descent(),
    };
    let transform = style.font.get_transform();
    let colour = style.color;
    let (r, g, b) = colour.rgb;
    let mut pixels = Vec::new();
    let mut x = start;
    let mut prev = None;
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            x += scaled.kern(p, id);
        }
        let glyph = id.with_scale_and_position(scale, point(x, baseline));
        if let Some(outline) = font.outline_glyph(glyph) {
            let bounds = outline.px_bounds();
            let (x0, y0) = (bounds.min.x as i32, bounds.min.y as i32);
            outline.draw(|gx, gy, coverage| {
                if coverage > 0.0 {
                    let (sx, sy) = transform.transform(x0 + gx as i32, y0 + gy as i32);
                    pixels.push(((pos.0 + sx, pos.1 + sy), coverage.min(1.0)));
                }
            });
        }
        x += scaled.h_advance(id);
        prev = Some(id);
    }
    for (at, coverage) in pixels {
        let alpha = colour.alpha * f64::from(coverage);
        area.draw_pixel(at, &RGBAColor(r, g, b, alpha))?;
    }
    Ok(())
}
