//! Line and dot panels on two numeric axes, and [`tile`] to set panels side by side:
//! the trial figures (the paper's Figs. 5, 6, 8 and 9 and the error plot, drawn by
//! `crate::report::figures`) are built from these.
//!
//! A [`Panel`] is plain data: a title, axis descriptions with their units, fixed or
//! fitted ranges, an optional background shade by data coordinates (the decision bands
//! of eq. (1), the vote regions of Fig. 4), dashed marker lines and labelled points.
//! The legend lists the series and the dashed lines in one row under the title.

use image::{Rgb, RgbImage};
use plotters::coord::ReverseCoordTranslate;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{
    Area, ChartError, GRID, INK, MARGIN, NOTE_PX, TICK_PX, draw_axis_descs, draw_header, draw_text,
    draw_tick_labels, header_height, render, text_style, text_width, tick_labels, x_area_height,
    y_area_width,
};

/// Series colours: teach and turn-right votes.
pub const BLUE: Rgb<u8> = Rgb([31, 90, 200]);
/// Replay, the MSE and turn-left votes.
pub const RED: Rgb<u8> = Rgb([210, 40, 40]);
/// No vote; dashed marker lines.
pub const GRAY: Rgb<u8> = Rgb([150, 150, 150]);
/// Labelled points.
pub const GREEN: Rgb<u8> = Rgb([40, 150, 60]);

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Style {
    /// Joined by a 2 px line, broken where a point is not finite.
    Line,
    /// One filled dot of this radius (pixels) per point.
    Dots(u32),
}

/// One series: points in data units, a colour and its legend label.
pub struct Series<'a> {
    pub points: &'a [[f64; 2]],
    pub colour: Rgb<u8>,
    pub label: &'a str,
    pub style: Style,
}

/// A labelled point in data units (the locations a, b, c of Fig. 6).
pub struct Mark<'a> {
    pub at: [f64; 2],
    pub text: &'a str,
    pub colour: Rgb<u8>,
}

/// Background colour of the plot area at data coordinates `(x, y)`; `None`: white.
pub type Shade<'a> = &'a dyn Fn(f64, f64) -> Option<Rgb<u8>>;

/// Dashed lines across the plot at fixed values, with their legend label.
pub struct Dashed<'a> {
    pub at: &'a [f64],
    pub label: &'a str,
}

/// A panel's layout and decorations.
pub struct Panel<'a> {
    pub title: &'a str,
    /// Axis descriptions, with units.
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Image size, pixels.
    pub size: (u32, u32),
    /// Same scale on both axes (top views); fitted ranges grow to fill the panel.
    pub equal_aspect: bool,
    /// Fixed x range; default: fitted to the data, from 0 unless `equal_aspect`.
    pub x_range: Option<[f64; 2]>,
    /// Fixed y range; points beyond it are drawn at its edge.
    pub y_range: Option<[f64; 2]>,
    pub shade: Option<Shade<'a>>,
    /// Vertical dashed lines (`x = value`).
    pub vertical: Option<Dashed<'a>>,
    /// Horizontal dashed lines (`y = value`).
    pub horizontal: Option<Dashed<'a>>,
    pub marks: &'a [Mark<'a>],
}

impl Default for Panel<'_> {
    fn default() -> Self {
        Panel {
            title: "",
            x_label: "",
            y_label: "",
            size: (1200, 500),
            equal_aspect: false,
            x_range: None,
            y_range: None,
            shade: None,
            vertical: None,
            horizontal: None,
            marks: &[],
        }
    }
}

fn rgb(c: Rgb<u8>) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// The axis ranges: fixed ones as given; fitted ones around the finite points (and
/// the dashed lines), padded 5 %, starting at 0 for plots of a quantity (not a place).
fn ranges(panel: &Panel, series: &[Series]) -> ([f64; 2], [f64; 2]) {
    let finite = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .chain(panel.marks.iter().map(|m| m.at))
        .filter(|p| p[0].is_finite() && p[1].is_finite());
    let mut x = [f64::INFINITY, f64::NEG_INFINITY];
    let mut y = x;
    let widen = |r: &mut [f64; 2], v: f64| {
        r[0] = r[0].min(v);
        r[1] = r[1].max(v);
    };
    for p in finite {
        widen(&mut x, p[0]);
        widen(&mut y, p[1]);
    }
    for v in panel.horizontal.iter().flat_map(|d| d.at) {
        widen(&mut y, *v);
    }
    for v in panel.vertical.iter().flat_map(|d| d.at) {
        widen(&mut x, *v);
    }
    if !x[0].is_finite() || !y[0].is_finite() {
        (x, y) = ([0.0, 1.0], [0.0, 1.0]);
    }
    if !panel.equal_aspect {
        x[0] = x[0].min(0.0);
        y[0] = y[0].min(0.0);
    }
    let pad = |r: [f64; 2]| {
        let span = (r[1] - r[0]).max(1e-3);
        [r[0] - 0.05 * span, r[1] + 0.05 * span]
    };
    let fixed = |r: Option<[f64; 2]>| r.filter(|r| r[0].is_finite() && r[1] > r[0]);
    (
        fixed(panel.x_range).unwrap_or_else(|| pad(x)),
        fixed(panel.y_range).unwrap_or_else(|| pad(y)),
    )
}

/// Widens the fitted ranges so that a data unit takes as many pixels on both axes.
fn equal_scale(x: [f64; 2], y: [f64; 2], (w, h): (f64, f64)) -> ([f64; 2], [f64; 2]) {
    let scale = (w / (x[1] - x[0])).min(h / (y[1] - y[0]));
    let (cx, cy) = (0.5 * (x[0] + x[1]), 0.5 * (y[0] + y[1]));
    let (hw, hh) = (0.5 * w / scale, 0.5 * h / scale);
    ([cx - hw, cx + hw], [cy - hh, cy + hh])
}

/// At most one tick every `spacing` px along `pixels` (at least 4), at round values.
fn ticks(range: [f64; 2], pixels: i32, spacing: i32) -> Vec<f64> {
    let n = (pixels / spacing).clamp(4, 16) as usize;
    RangedCoordf64::from(range[0]..range[1]).key_points(n)
}

/// Tick spacing, pixels: labels across need room for their width, labels up the side
/// only for their height.
const X_TICK_PX: i32 = 90;
const Y_TICK_PX: i32 = 55;

/// Renders one panel.
pub fn panel(panel: &Panel, series: &[Series]) -> Result<RgbImage, ChartError> {
    render(panel.size, |root| draw_panel(root, panel, series))
}

fn draw_panel(root: &Area<'_>, panel: &Panel, series: &[Series]) -> Result<(), ChartError> {
    let (w, h) = root.dim_in_pixel();
    draw_header(root, w as i32, panel.title, None)?;
    let header = header_height(true);
    draw_legend(root, panel, series, (w as i32 / 2, header as i32 - 8))?;
    let (_, body) = root.split_vertically(header);
    let (fitted_x, fitted_y) = ranges(panel, series);
    let x_area = x_area_height((TICK_PX * 1.15) as u32);
    let plot_h = f64::from(h - header) - f64::from(2 * MARGIN) - f64::from(x_area);
    // The y labels' width decides the plot's width, which (with equal scales) decides
    // the y range and so the labels: settle it in two rounds.
    let label_area = |y: [f64; 2]| {
        let labels = tick_labels(&ticks(y, plot_h as i32, Y_TICK_PX));
        let style = text_style(TICK_PX, INK);
        let widest = labels.iter().max_by_key(|l| text_width(l, &style));
        y_area_width(widest.map_or("0", String::as_str))
    };
    let equal = panel.equal_aspect && panel.x_range.is_none() && panel.y_range.is_none();
    let fit = |y_area: u32| {
        let plot_w = f64::from(w) - f64::from(2 * MARGIN) - f64::from(y_area);
        if equal {
            equal_scale(fitted_x, fitted_y, (plot_w.max(1.0), plot_h.max(1.0)))
        } else {
            (fitted_x, fitted_y)
        }
    };
    let mut y_area = label_area(fitted_y);
    let (mut x, mut y) = fit(y_area);
    if label_area(y) > y_area {
        y_area = label_area(y);
        (x, y) = fit(y_area);
    }
    let chart = ChartBuilder::on(&body)
        .margin(MARGIN)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x[0]..x[1], y[0]..y[1])?;
    let plot = chart.plotting_area().get_pixel_range();
    let at = |p: [f64; 2]| chart.backend_coord(&(p[0].clamp(x[0], x[1]), p[1].clamp(y[0], y[1])));
    if let Some(shade) = panel.shade {
        let coords = chart.as_coord_spec();
        for py in plot.1.clone() {
            for px in plot.0.clone() {
                let colour = coords
                    .reverse_translate((px, py))
                    .and_then(|(dx, dy)| shade(dx, dy));
                if let Some(c) = colour {
                    root.draw_pixel((px, py), &rgb(c))?;
                }
            }
        }
    }
    let x_ticks = ticks(x, plot.0.end - plot.0.start, X_TICK_PX);
    let y_ticks = ticks(y, plot.1.end - plot.1.start, Y_TICK_PX);
    for &v in &x_ticks {
        let px = at([v, y[0]]).0;
        root.draw(&PathElement::new(
            vec![(px, plot.1.start), (px, plot.1.end)],
            GRID,
        ))?;
    }
    for &v in &y_ticks {
        let py = at([x[0], v]).1;
        root.draw(&PathElement::new(
            vec![(plot.0.start, py), (plot.0.end, py)],
            GRID,
        ))?;
    }
    let dash = |a: (i32, i32), b: (i32, i32)| {
        DashedPathElement::new(vec![a, b], 6, 4, rgb(GRAY).stroke_width(1))
    };
    for &v in panel.vertical.iter().flat_map(|d| d.at) {
        let px = at([v, y[0]]).0;
        root.draw(&dash((px, plot.1.start), (px, plot.1.end)))?;
    }
    for &v in panel.horizontal.iter().flat_map(|d| d.at) {
        let py = at([x[0], v]).1;
        root.draw(&dash((plot.0.start, py), (plot.0.end, py)))?;
    }
    for s in series {
        draw_series(root, s, &at)?;
    }
    // Labels alternate above and below their points, so neighbours do not collide, and
    // run towards the middle of the plot, so that none is cut at its edge.
    let mid_x = (plot.0.start + plot.0.end) / 2;
    for (i, m) in panel.marks.iter().enumerate() {
        let (px, py) = at(m.at);
        root.draw(&Circle::new((px, py), 7, rgb(m.colour).filled()))?;
        root.draw(&Circle::new((px, py), 7, INK.stroke_width(1)))?;
        let (h, tx) = if px > mid_x {
            (HPos::Right, px - 9)
        } else {
            (HPos::Left, px + 9)
        };
        let (v, ty) = if i % 2 == 0 {
            (VPos::Bottom, py - 6)
        } else {
            (VPos::Top, py + 6)
        };
        let style = text_style(NOTE_PX, INK).pos(Pos::new(h, v));
        draw_text(root, m.text, (tx, ty), &style)?;
    }
    root.draw(&Rectangle::new(
        [(plot.0.start, plot.1.start), (plot.0.end, plot.1.end)],
        INK.stroke_width(1),
    ))?;
    let mut x_labels = Vec::new();
    for (&v, l) in x_ticks.iter().zip(tick_labels(&x_ticks)) {
        let px = at([v, y[0]]).0;
        root.draw(&PathElement::new(
            vec![(px, plot.1.end), (px, plot.1.end + 5)],
            INK,
        ))?;
        x_labels.push((px, l));
    }
    let mut y_labels = Vec::new();
    for (&v, l) in y_ticks.iter().zip(tick_labels(&y_ticks)) {
        let py = at([x[0], v]).1;
        root.draw(&PathElement::new(
            vec![(plot.0.start - 5, py), (plot.0.start, py)],
            INK,
        ))?;
        y_labels.push((py, l));
    }
    draw_tick_labels(root, &plot, &x_labels, &y_labels)?;
    draw_axis_descs(
        root,
        &plot,
        Some((panel.x_label, plot.1.end + x_area as i32)),
        Some((panel.y_label, plot.0.start - y_area as i32)),
    )
}

fn draw_series(
    root: &Area<'_>,
    s: &Series,
    at: &dyn Fn([f64; 2]) -> (i32, i32),
) -> Result<(), ChartError> {
    let colour = rgb(s.colour);
    match s.style {
        Style::Line => {
            for run in s
                .points
                .split(|p| !(p[0].is_finite() && p[1].is_finite()))
                .filter(|r| !r.is_empty())
            {
                let path: Vec<(i32, i32)> = run.iter().map(|&p| at(p)).collect();
                if path.len() == 1 {
                    root.draw(&Circle::new(path[0], 2, colour.filled()))?;
                }
                // Segment by segment: plotters joins a thick polyline's segments with
                // unlimited miters, which at a sharp spike (an MSE peak one frame wide)
                // reach far beyond the plot.
                for pair in path.windows(2).filter(|w| w[0] != w[1]) {
                    root.draw(&PathElement::new(pair.to_vec(), colour.stroke_width(2)))?;
                }
            }
        }
        Style::Dots(radius) => {
            for &p in s
                .points
                .iter()
                .filter(|p| p[0].is_finite() && p[1].is_finite())
            {
                root.draw(&Circle::new(at(p), radius, colour.filled()))?;
            }
        }
    }
    Ok(())
}

/// One legend entry: a swatch (a line, a dot or a dash) and its label.
enum Swatch {
    Line(RGBColor),
    Dot(RGBColor),
    Dash,
}

/// The legend, centred on `(cx, bottom)`: the series, then the dashed lines.
fn draw_legend(
    root: &Area<'_>,
    panel: &Panel,
    series: &[Series],
    (cx, bottom): (i32, i32),
) -> Result<(), ChartError> {
    let mut entries: Vec<(Swatch, &str)> = series
        .iter()
        .filter(|s| !s.label.is_empty())
        .map(|s| match s.style {
            Style::Line => (Swatch::Line(rgb(s.colour)), s.label),
            Style::Dots(_) => (Swatch::Dot(rgb(s.colour)), s.label),
        })
        .collect();
    for d in panel.vertical.iter().chain(&panel.horizontal) {
        if !d.label.is_empty() {
            entries.push((Swatch::Dash, d.label));
        }
    }
    if entries.is_empty() {
        return Ok(());
    }
    const SWATCH: i32 = 26;
    const GAP: i32 = 24;
    let style = text_style(NOTE_PX, INK).pos(Pos::new(HPos::Left, VPos::Bottom));
    let width: i32 = entries
        .iter()
        .map(|(_, l)| SWATCH + 6 + text_width(l, &style) as i32)
        .sum::<i32>()
        + GAP * (entries.len() as i32 - 1);
    let mid = bottom - (NOTE_PX * 0.45) as i32;
    let mut x = cx - width / 2;
    for (swatch, label) in entries {
        match swatch {
            Swatch::Line(c) => {
                root.draw(&PathElement::new(
                    vec![(x, mid), (x + SWATCH, mid)],
                    c.stroke_width(3),
                ))?;
            }
            Swatch::Dot(c) => root.draw(&Circle::new((x + SWATCH / 2, mid), 6, c.filled()))?,
            Swatch::Dash => root.draw(&DashedPathElement::new(
                vec![(x, mid), (x + SWATCH, mid)],
                6,
                4,
                rgb(GRAY).stroke_width(2),
            ))?,
        }
        x += SWATCH + 6;
        draw_text(root, label, (x, bottom), &style)?;
        x += text_width(label, &style) as i32 + GAP;
    }
    Ok(())
}

/// Sets `panels` in a grid of `columns`, each in a cell as large as the largest panel,
/// on white.
pub fn tile(panels: &[RgbImage], columns: usize) -> RgbImage {
    let columns = columns.max(1);
    let cell_w = panels.iter().map(|p| p.width()).max().unwrap_or(1);
    let cell_h = panels.iter().map(|p| p.height()).max().unwrap_or(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let mut out = RgbImage::from_pixel(
        cell_w * columns as u32,
        cell_h * rows as u32,
        Rgb([255, 255, 255]),
    );
    for (i, p) in panels.iter().enumerate() {
        let (ox, oy) = ((i % columns) as u32 * cell_w, (i / columns) as u32 * cell_h);
        for (x, y, c) in p.enumerate_pixels() {
            out.put_pixel(ox + x, oy + y, *c);
        }
    }
    out
}

#[cfg(test)]
mod tests;
