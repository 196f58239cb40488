//! Pixel checks the chart tests share.

use image::RgbImage;
use plotters::style::RGBColor;

use super::SIZE;

/// Pixels in the rectangle `x0..x1 × y0..y1` for which `pred` holds.
pub fn count(
    img: &RgbImage,
    (x0, y0, x1, y1): (u32, u32, u32, u32),
    pred: impl Fn([u8; 3]) -> bool,
) -> usize {
    let mut n = 0;
    for y in y0..y1.min(img.height()) {
        for x in x0..x1.min(img.width()) {
            if pred(img.get_pixel(x, y).0) {
                n += 1;
            }
        }
    }
    n
}

/// Dark (text-like) pixels in a rectangle.
pub fn dark(img: &RgbImage, rect: (u32, u32, u32, u32)) -> usize {
    count(img, rect, |[r, g, b]| {
        u32::from(r) + u32::from(g) + u32::from(b) < 3 * 100
    })
}

/// Size, title and the y-axis description (every chart has both).
pub fn assert_frame(img: &RgbImage) {
    assert_eq!(img.dimensions(), SIZE);
    assert!(dark(img, (300, 0, 900, 50)) > 300, "title");
    assert!(dark(img, (0, 150, 60, 700)) > 150, "y-axis label");
}

/// The x-axis description, at the bottom.
pub fn assert_x_label(img: &RgbImage) {
    assert!(dark(img, (200, 750, 1000, 800)) > 150, "x-axis label");
}

pub fn is(c: RGBColor) -> impl Fn([u8; 3]) -> bool {
    move |p| p == [c.0, c.1, c.2]
}

/// Groups the pixels of colour `c` into clusters of columns (gaps over 12 px split
/// them) and returns each cluster's mean (x, y), left to right.
pub fn clusters(img: &RgbImage, c: RGBColor) -> Vec<(f64, f64)> {
    let mut columns: Vec<(u32, f64, usize)> = Vec::new();
    for x in 0..img.width() {
        let ys: Vec<u32> = (0..img.height())
            .filter(|&y| is(c)(img.get_pixel(x, y).0))
            .collect();
        if !ys.is_empty() {
            columns.push((x, ys.iter().map(|&y| f64::from(y)).sum::<f64>(), ys.len()));
        }
    }
    let mut out: Vec<(f64, f64, usize)> = Vec::new();
    let mut last_x = None;
    for (x, ysum, n) in columns {
        match (last_x, out.last_mut()) {
            (Some(lx), Some(cl)) if x - lx <= 12 => {
                cl.0 += f64::from(x) * n as f64;
                cl.1 += ysum;
                cl.2 += n;
            }
            _ => out.push((f64::from(x) * n as f64, ysum, n)),
        }
        last_x = Some(x);
    }
    out.into_iter()
        .map(|(xs, ys, n)| (xs / n as f64, ys / n as f64))
        .collect()
}

/// Owned strings.
pub fn ticks(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// A panel's text at offset `(ox, oy)` and size `(w, h)`: the title across the top, the
/// y-axis description at the left, the x-axis description at the bottom.
pub fn assert_panel_text(img: &RgbImage, (ox, oy, w, h): (u32, u32, u32, u32)) {
    assert!(
        dark(img, (ox + w / 4, oy, ox + 3 * w / 4, oy + 50)) > 100,
        "title of the panel at ({ox}, {oy})"
    );
    assert!(
        dark(img, (ox, oy + h / 4, ox + 50, oy + 3 * h / 4)) > 80,
        "y-axis label of the panel at ({ox}, {oy})"
    );
    assert!(
        dark(img, (ox + w / 4, oy + h - 48, ox + 3 * w / 4, oy + h)) > 80,
        "x-axis label of the panel at ({ox}, {oy})"
    );
}
