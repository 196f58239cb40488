//! Small line plots as PNG (the paper's Figs. 6 and 9: trajectories teach vs replay
//! seen from above; error vs distance travelled). Drawn directly into an `image`
//! buffer with a built-in 3×5 pixel font for tick labels and titles, so the testbed
//! needs no plotting library or system fonts.

use image::{Rgb, RgbImage};

pub const BLUE: Rgb<u8> = Rgb([31, 90, 200]);
pub const RED: Rgb<u8> = Rgb([210, 40, 40]);
pub const GRAY: Rgb<u8> = Rgb([150, 150, 150]);
pub const LIGHT: Rgb<u8> = Rgb([228, 228, 228]);
pub const BLACK: Rgb<u8> = Rgb([0, 0, 0]);

/// One series: points in data units, a colour and a legend label.
pub struct Series<'a> {
    pub points: &'a [[f64; 2]],
    pub color: Rgb<u8>,
    pub label: &'a str,
}

/// A plot layout.
pub struct Plot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Same scale on both axes (top views).
    pub equal_aspect: bool,
    /// Extra horizontal reference line (`y = value`), drawn dashed.
    pub reference_y: Option<f64>,
    pub width: u32,
    pub height: u32,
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
    let to_px = |p: [f64; 2]| -> (f64, f64) {
        (
            MARGIN_LEFT + (p[0] - x0) / (x1 - x0) * area_w,
            MARGIN_TOP + (1.0 - (p[1] - y0) / (y1 - y0)) * area_h,
        )
    };

    // Grid and tick labels.
    for (v, is_x) in ticks(x0, x1)
        .into_iter()
        .map(|v| (v, true))
        .chain(ticks(y0, y1).into_iter().map(|v| (v, false)))
    {
        let label = tick_label(v);
        if is_x {
            let (px, _) = to_px([v, y0]);
            line(
                &mut img,
                (px, MARGIN_TOP),
                (px, MARGIN_TOP + area_h),
                LIGHT,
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
            line(
                &mut img,
                (MARGIN_LEFT, py),
                (MARGIN_LEFT + area_w, py),
                LIGHT,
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
    for s in series {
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
        line(&mut img, (lx, 31.0), (lx + 18.0, 31.0), s.color, 3);
        text(&mut img, lx + 22.0, 26.0, s.label, BLACK, 2);
    }
    img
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
                reference_y: None,
                width: 400,
                height: 300,
            },
            &[Series {
                points: &pts,
                color: RED,
                label: "REPLAY",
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
