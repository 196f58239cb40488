//! Small line and scatter plots as PNG: the paper's Figs. 6 and 9 (trajectories teach
//! vs replay seen from above; error vs distance travelled), Fig. 5 (MSE of the feature
//! x-coordinates against the milestone vs frame) and Fig. 8 (normalized feature
//! coordinates vs frame, and the decision space of Fig. 4). Drawn directly into an
//! `image` buffer with a built-in 3×5 pixel font for tick labels and titles, so the
//! testbed needs no plotting library or system fonts.

use image::{Rgb, RgbImage};

pub const BLUE: Rgb<u8> = Rgb([31, 90, 200]);
pub const RED: Rgb<u8> = Rgb([210, 40, 40]);
pub const GRAY: Rgb<u8> = Rgb([150, 150, 150]);
pub const LIGHT: Rgb<u8> = Rgb([228, 228, 228]);
pub const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
pub const GREEN: Rgb<u8> = Rgb([40, 150, 60]);
pub const ORANGE: Rgb<u8> = Rgb([230, 130, 20]);
pub const WHITE: Rgb<u8> = Rgb([255, 255, 255]);

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Style {
    /// Joined by a line; the first point is marked.
    Line,
    /// One dot of this radius (pixels) per point.
    Dots(f64),
}

/// One series: points in data units, a colour and a legend label.
pub struct Series<'a> {
    pub points: &'a [[f64; 2]],
    pub color: Rgb<u8>,
    pub label: &'a str,
    pub style: Style,
}

/// A labelled point in data units (e.g. the locations a, b, c of Fig. 6).
pub struct Annotation<'a> {
    pub at: [f64; 2],
    pub text: &'a str,
    pub color: Rgb<u8>,
}

/// Background colour of the plot area at data coordinates `(x, y)`; `None` leaves it
/// white.
pub type Shade<'a> = &'a dyn Fn(f64, f64) -> Option<Rgb<u8>>;

/// A plot layout.
pub struct Plot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Same scale on both axes (top views).
    pub equal_aspect: bool,
    /// Extra horizontal reference line (`y = value`), drawn dashed.
    pub reference_y: Option<f64>,
    /// Fixed x axis (no padding); default: fitted to the data.
    pub x_range: Option<[f64; 2]>,
    /// Fixed y axis (no padding); points beyond it are drawn at its edge.
    pub y_range: Option<[f64; 2]>,
    /// Background of the plot area by data coordinates (decision bands, regions).
    pub shade: Option<Shade<'a>>,
    /// Vertical marker lines (`x = value`), drawn dashed.
    pub vertical_lines_x: &'a [f64],
    /// Labelled points drawn over the series.
    pub annotations: &'a [Annotation<'a>],
    pub width: u32,
    pub height: u32,
}

impl Default for Plot<'_> {
    fn default() -> Self {
        Plot {
            title: "",
            x_label: "",
            y_label: "",
            equal_aspect: false,
            reference_y: None,
            x_range: None,
            y_range: None,
            shade: None,
            vertical_lines_x: &[],
            annotations: &[],
            width: 800,
            height: 400,
        }
    }
}

const MARGIN_LEFT: f64 = 70.0;
const MARGIN_RIGHT: f64 = 20.0;
const MARGIN_TOP: f64 = 40.0;
const MARGIN_BOTTOM: f64 = 50.0;

/// Renders the series; an empty plot (no finite points) gets axes around [0, 1].
pub fn render(plot: &Plot, series: &[Series]) -> RgbImage {
    let mut img = RgbImage::from_pixel(plot.width, plot.height, Rgb([255, 255, 255]));
    let finite = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p[0].is_finite() && p[1].is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in finite {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if let Some(r) = plot.reference_y {
        y0 = y0.min(r);
        y1 = y1.max(r);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if !plot.equal_aspect {
        // Error plots start at zero.
        y0 = y0.min(0.0);
        x0 = x0.min(0.0);
    }
    let pad = |a: f64, b: f64| {
        let span = (b - a).max(1e-3);
        (a - 0.05 * span, b + 0.05 * span)
    };
    (x0, x1) = pad(x0, x1);
    (y0, y1) = pad(y0, y1);
    if let Some([a, b]) = plot.x_range.filter(|r| r[1] > r[0]) {
        (x0, x1) = (a, b);
    }
    if let Some([a, b]) = plot.y_range.filter(|r| r[1] > r[0]) {
        (y0, y1) = (a, b);
    }
    let area_w = plot.width as f64 - MARGIN_LEFT - MARGIN_RIGHT;
    let area_h = plot.height as f64 - MARGIN_TOP - MARGIN_BOTTOM;
    if plot.equal_aspect {
        let scale = (area_w / (x1 - x0)).min(area_h / (y1 - y0));
        let cx = 0.5 * (x0 + x1);
        let cy = 0.5 * (y0 + y1);
        x0 = cx - 0.5 * area_w / scale;
        x1 = cx + 0.5 * area_w / scale;
        y0 = cy - 0.5 * area_h / scale;
        y1 = cy + 0.5 * area_h / scale;
    }
    // Points beyond a fixed axis are drawn at its edge.
    let to_px = |p: [f64; 2]| -> (f64, f64) {
        let (x, y) = (p[0].clamp(x0, x1), p[1].clamp(y0, y1));
        (
            MARGIN_LEFT + (x - x0) / (x1 - x0) * area_w,
            MARGIN_TOP + (1.0 - (y - y0) / (y1 - y0)) * area_h,
        )
    };
    if let Some(shade) = plot.shade {
        for py in MARGIN_TOP as u32..(MARGIN_TOP + area_h) as u32 {
            let y = y0 + (1.0 - (py as f64 + 0.5 - MARGIN_TOP) / area_h) * (y1 - y0);
            for px in MARGIN_LEFT as u32..(MARGIN_LEFT + area_w) as u32 {
                let x = x0 + (px as f64 + 0.5 - MARGIN_LEFT) / area_w * (x1 - x0);
                if let Some(c) = shade(x, y) {
                    put(&mut img, px as i64, py as i64, c);
                }
            }
        }
    }

    // Grid and tick labels.
    // Over a shaded background the grid would hide the shading; only the ticks stay.
    let grid = plot.shade.is_none();
    for (v, is_x) in ticks(x0, x1)
        .into_iter()
        .map(|v| (v, true))
        .chain(ticks(y0, y1).into_iter().map(|v| (v, false)))
    {
        let label = tick_label(v);
        if is_x {
            let (px, _) = to_px([v, y0]);
            if grid {
                line(
                    &mut img,
                    (px, MARGIN_TOP),
                    (px, MARGIN_TOP + area_h),
                    LIGHT,
                    1,
                );
            }
            line(
                &mut img,
                (px, MARGIN_TOP + area_h),
                (px, MARGIN_TOP + area_h + 4.0),
                BLACK,
                1,
            );
            let w = text_width(&label, 2) as f64;
            text(
                &mut img,
                px - w / 2.0,
                MARGIN_TOP + area_h + 6.0,
                &label,
                BLACK,
                2,
            );
        } else {
            let (_, py) = to_px([x0, v]);
            if grid {
                line(
                    &mut img,
                    (MARGIN_LEFT, py),
                    (MARGIN_LEFT + area_w, py),
                    LIGHT,
                    1,
                );
            }
            line(
                &mut img,
                (MARGIN_LEFT - 4.0, py),
                (MARGIN_LEFT, py),
                BLACK,
                1,
            );
            let w = text_width(&label, 2) as f64;
            text(&mut img, MARGIN_LEFT - 6.0 - w, py - 5.0, &label, BLACK, 2);
        }
    }
    // Frame.
    let (l, t, r, b) = (
        MARGIN_LEFT,
        MARGIN_TOP,
        MARGIN_LEFT + area_w,
        MARGIN_TOP + area_h,
    );
    for (a, c) in [
        ((l, t), (r, t)),
        ((r, t), (r, b)),
        ((r, b), (l, b)),
        ((l, b), (l, t)),
    ] {
        line(&mut img, a, c, BLACK, 1);
    }
    if let Some(ry) = plot.reference_y {
        let (_, py) = to_px([x0, ry]);
        let mut x = l;
        while x < r {
            line(&mut img, (x, py), ((x + 6.0).min(r), py), GRAY, 2);
            x += 12.0;
        }
    }
    for &vx in plot.vertical_lines_x {
        if !(vx.is_finite() && (x0..=x1).contains(&vx)) {
            continue;
        }
        let (px, _) = to_px([vx, y0]);
        let mut y = t;
        while y < b {
            line(&mut img, (px, y), (px, (y + 4.0).min(b)), GRAY, 1);
            y += 8.0;
        }
    }
    for s in series {
        match s.style {
            Style::Line => {
                let mut prev: Option<(f64, f64)> = None;
                for p in s.points {
                    if !(p[0].is_finite() && p[1].is_finite()) {
                        prev = None;
                        continue;
                    }
                    let q = to_px(*p);
                    if let Some(a) = prev {
                        line(&mut img, a, q, s.color, 2);
                    }
                    prev = Some(q);
                }
                // Mark the start of each series.
                if let Some(p) = s
                    .points
                    .iter()
                    .find(|p| p[0].is_finite() && p[1].is_finite())
                {
                    let (px, py) = to_px(*p);
                    disc(&mut img, px, py, 4.0, s.color);
                }
            }
            Style::Dots(radius) => {
                // Infinite coordinates (eq. (1) at u_d = 0) lie beyond any axis: drawn at
                // its edge like every other point outside a fixed range.
                for p in s
                    .points
                    .iter()
                    .filter(|p| !(p[0].is_nan() || p[1].is_nan()))
                {
                    let (px, py) = to_px(*p);
                    disc(&mut img, px, py, radius, s.color);
                }
            }
        }
    }
    for a in plot.annotations {
        if !(a.at[0].is_finite() && a.at[1].is_finite()) {
            continue;
        }
        let (px, py) = to_px(a.at);
        disc(&mut img, px, py, 6.0, BLACK);
        disc(&mut img, px, py, 4.5, a.color);
        text(&mut img, px + 9.0, py - 14.0, a.text, BLACK, 2);
    }
    // Title, axis labels, legend.
    text(&mut img, MARGIN_LEFT, 10.0, plot.title, BLACK, 2);
    let xw = text_width(plot.x_label, 2) as f64;
    text(
        &mut img,
        l + area_w / 2.0 - xw / 2.0,
        b + 28.0,
        plot.x_label,
        BLACK,
        2,
    );
    text(&mut img, 6.0, MARGIN_TOP - 16.0, plot.y_label, BLACK, 2);
    let mut lx = r;
    for s in series.iter().rev() {
        lx -= text_width(s.label, 2) as f64 + 30.0;
        match s.style {
            Style::Line => line(&mut img, (lx, 31.0), (lx + 18.0, 31.0), s.color, 3),
            Style::Dots(_) => disc(&mut img, lx + 9.0, 31.0, 4.0, s.color),
        }
        text(&mut img, lx + 22.0, 26.0, s.label, BLACK, 2);
    }
    img
}

/// Lays plots out on a grid, `columns` wide, row by row; cells take the largest plot's
/// size, white where a plot is smaller.
pub fn tile(plots: &[RgbImage], columns: usize) -> RgbImage {
    let columns = columns.max(1);
    let cell_w = plots.iter().map(|p| p.width()).max().unwrap_or(1);
    let cell_h = plots.iter().map(|p| p.height()).max().unwrap_or(1);
    let rows = plots.len().div_ceil(columns).max(1);
    let mut out = RgbImage::from_pixel(cell_w * columns as u32, cell_h * rows as u32, WHITE);
    for (i, p) in plots.iter().enumerate() {
        let (ox, oy) = ((i % columns) as u32 * cell_w, (i / columns) as u32 * cell_h);
        for (x, y, c) in p.enumerate_pixels() {
            out.put_pixel(ox + x, oy + y, *c);
        }
    }
    out
}

/// Round tick values covering `[a, b]` (about 5–10 of them).
fn ticks(a: f64, b: f64) -> Vec<f64> {
    let span = b - a;
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 8.0)
        .unwrap_or(10.0 * mag);
    let mut v = (a / step).ceil() * step;
    let mut out = Vec::new();
    while v <= b + 1e-9 && out.len() < 20 {
        out.push(if v.abs() < step * 1e-6 { 0.0 } else { v });
        v += step;
    }
    out
}

fn tick_label(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A line of the given thickness (square brush), by stepping along its longer axis.
fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>, thickness: i64) {
    let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as i64;
    let lo = -(thickness - 1) / 2;
    let hi = thickness / 2;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let x = (a.0 + t * (b.0 - a.0)).round() as i64;
        let y = (a.1 + t * (b.1 - a.1)).round() as i64;
        for dx in lo..=hi {
            for dy in lo..=hi {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

fn disc(img: &mut RgbImage, cx: f64, cy: f64, r: f64, c: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, cx.round() as i64 + dx, cy.round() as i64 + dy, c);
            }
        }
    }
}

/// 3×5 glyphs, rows top to bottom, bits left to right.
fn glyph(ch: char) -> [u8; 5] {
    match ch.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '/' => [1, 1, 2, 4, 4],
        ':' => [0, 2, 0, 2, 0],
        '%' => [5, 1, 2, 4, 5],
        '<' => [1, 2, 4, 2, 1],
        '>' => [4, 2, 1, 2, 4],
        '=' => [0, 7, 0, 7, 0],
        ',' => [0, 0, 0, 2, 4],
        '_' => [0, 0, 0, 0, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        _ => [0, 0, 0, 0, 0],
    }
}

fn text_width(s: &str, scale: i64) -> i64 {
    s.chars().count() as i64 * 4 * scale
}

fn text(img: &mut RgbImage, x: f64, y: f64, s: &str, c: Rgb<u8>, scale: i64) {
    let (x, y) = (x.round() as i64, y.round() as i64);
    for (i, ch) in s.chars().enumerate() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(
                                img,
                                x + (i as i64 * 4 + col) * scale + sx,
                                y + row as i64 * scale + sy,
                                c,
                            );
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_series_is_drawn_in_its_colour_inside_the_frame() {
        let pts = [[0.0, 0.0], [1.0, 1.0]];
        let img = render(
            &Plot {
                title: "T",
                x_label: "X (M)",
                y_label: "Y (M)",
                equal_aspect: true,
                width: 400,
                height: 300,
                ..Plot::default()
            },
            &[Series {
                points: &pts,
                color: RED,
                label: "REPLAY",
                style: Style::Line,
            }],
        );
        let red = img
            .enumerate_pixels()
            .filter(|(x, y, p)| **p == RED && *x > 70 && *y > 40 && *y < 250)
            .count();
        assert!(red > 100, "{red} red pixels");
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        let t = ticks(-0.3, 2.7);
        assert!(t.len() >= 4 && t.len() <= 9, "{t:?}");
        assert!(t.iter().all(|v| (v * 2.0).fract().abs() < 1e-9), "{t:?}");
        assert_eq!(tick_label(0.5), "0.5");
        assert_eq!(tick_label(2.0), "2");
    }
}
