//! Shi–Tomasi feature selection (§III, "features are automatically selected as those
//! points in the image for which both eigenvalues of Z are greater than a specified minimum
//! threshold"): best first, a minimum distance apart, away from the border and from
//! features already tracked.

use super::{KltConfig, Point, Selected};
use crate::image::Pyramid;

/// Selects up to `max_features` features in level 0 of `image`, best (largest smaller
/// eigenvalue of Z) first. Every returned feature has both eigenvalues of Z / (W·W) at
/// least `config.min_eigenvalue`, lies at least `config.border_px` (and the half window
/// plus 2) inside the image, and is at least `config.min_distance_px` from every other
/// returned feature and from every point of `existing` (top-up selection).
pub fn select_features(
    image: &Pyramid,
    config: &KltConfig,
    max_features: usize,
    existing: &[Point],
) -> Vec<Selected> {
    let img = image.level(0);
    let (w, h) = (img.width(), img.height());
    let n = config.effective_window();
    let half = n / 2;
    let border = config.border_px.max(half + 2);
    if max_features == 0 || w <= 2 * border || h <= 2 * border {
        return Vec::new();
    }
    let threshold = if config.min_eigenvalue.is_finite() {
        config.min_eigenvalue
    } else {
        return Vec::new();
    };
    let lambda = min_eigenvalue_map(img.data(), w, h, n, border);

    // Candidates: local maxima (3×3) of λ_min above the threshold; only these can be the
    // best point of their neighbourhood, and this keeps the sort short.
    let mut candidates: Vec<u64> = Vec::new();
    for y in border..h - border {
        let row = &lambda[y * w..(y + 1) * w];
        let up = &lambda[(y - 1) * w..y * w];
        let down = &lambda[(y + 1) * w..(y + 2) * w];
        for x in border..w - border {
            let v = row[x];
            if v.is_nan() || v < threshold {
                continue;
            }
            let is_max = v >= row[x - 1]
                && v >= row[x + 1]
                && v >= up[x - 1]
                && v >= up[x]
                && v >= up[x + 1]
                && v >= down[x - 1]
                && v >= down[x]
                && v >= down[x + 1];
            if is_max {
                // λ ≥ threshold is finite and may be ≤ 0 only if the threshold is; clamp
                // so the bit pattern orders like the value (non-negative floats do).
                let key = (!v.max(0.0).to_bits()) as u64;
                candidates.push((key << 32) | (y * w + x) as u64);
            }
        }
    }
    // Ascending keys = descending λ, ties by raster order: deterministic best-first.
    candidates.sort_unstable();

    let min_dist = config.min_distance_px;
    let use_distance = min_dist.is_finite() && min_dist > 0.0;
    let mut taken = if use_distance {
        vec![false; w * h]
    } else {
        Vec::new()
    };
    if use_distance {
        for p in existing {
            mark_disc(&mut taken, w, h, *p, min_dist);
        }
    }
    let mut out = Vec::with_capacity(max_features.min(candidates.len()));
    for key in candidates {
        let idx = (key & 0xffff_ffff) as usize;
        if use_distance && taken[idx] {
            continue;
        }
        let point = Point::new((idx % w) as f32, (idx / w) as f32);
        out.push(Selected {
            point,
            min_eigenvalue: lambda[idx],
        });
        if out.len() == max_features {
            break;
        }
        if use_distance {
            mark_disc(&mut taken, w, h, point, min_dist);
        }
    }
    out
}

/// λ_min of Z / (W·W) at every pixel whose window lies `border` inside the image (0 for
/// the others). Z sums are box filters of the gradient products, done separably.
fn min_eigenvalue_map(data: &[f32], w: usize, h: usize, n: usize, border: usize) -> Vec<f32> {
    let half = n / 2;
    // Gradients are needed for rows/columns [border − half, w − border + half).
    let (x0, x1) = (border - half, w - border + half);
    let (y0, y1) = (border - half, h - border + half);
    let cols = x1 - x0;
    // Products g gᵀ, central differences (x0 ≥ 2, so both neighbours exist).
    let mut gxx = vec![0.0f32; cols * (y1 - y0)];
    let mut gxy = vec![0.0f32; cols * (y1 - y0)];
    let mut gyy = vec![0.0f32; cols * (y1 - y0)];
    for y in y0..y1 {
        let row = &data[y * w..(y + 1) * w];
        let up = &data[(y - 1) * w..y * w];
        let down = &data[(y + 1) * w..(y + 2) * w];
        let o = (y - y0) * cols;
        for (i, x) in (x0..x1).enumerate() {
            let gx = 0.5 * (row[x + 1] - row[x - 1]);
            let gy = 0.5 * (down[x] - up[x]);
            gxx[o + i] = gx * gx;
            gxy[o + i] = gx * gy;
            gyy[o + i] = gy * gy;
        }
    }
    // Horizontal box sums: output column c sums product columns c..c+n.
    let out_cols = cols - n + 1;
    let rows = y1 - y0;
    let hsum = |src: &[f32]| -> Vec<f32> {
        let mut dst = vec![0.0f32; out_cols * rows];
        for r in 0..rows {
            let s = &src[r * cols..(r + 1) * cols];
            let d = &mut dst[r * out_cols..(r + 1) * out_cols];
            let mut acc: f32 = s[..n].iter().sum();
            d[0] = acc;
            for c in 1..out_cols {
                acc += s[c + n - 1] - s[c - 1];
                d[c] = acc;
            }
        }
        dst
    };
    let (hxx, hxy, hyy) = (hsum(&gxx), hsum(&gxy), hsum(&gyy));
    let mut lambda = vec![0.0f32; w * h];
    let inv = 1.0 / (n * n) as f32;
    // Vertical box sums, accumulated row by row, then the closed-form smaller eigenvalue
    // of the symmetric 2×2 matrix [a b; b c].
    let mut sxx: Vec<f32> = vec![0.0; out_cols];
    let mut sxy: Vec<f32> = vec![0.0; out_cols];
    let mut syy: Vec<f32> = vec![0.0; out_cols];
    for r in 0..n {
        for c in 0..out_cols {
            sxx[c] += hxx[r * out_cols + c];
            sxy[c] += hxy[r * out_cols + c];
            syy[c] += hyy[r * out_cols + c];
        }
    }
    let out_rows = rows - n + 1;
    for r in 0..out_rows {
        if r > 0 {
            let (add, sub) = ((r + n - 1) * out_cols, (r - 1) * out_cols);
            for c in 0..out_cols {
                sxx[c] += hxx[add + c] - hxx[sub + c];
                sxy[c] += hxy[add + c] - hxy[sub + c];
                syy[c] += hyy[add + c] - hyy[sub + c];
            }
        }
        let y = border + r;
        let dst = &mut lambda[y * w + border..y * w + border + out_cols];
        for c in 0..out_cols {
            let (a, b, cc) = (sxx[c] * inv, sxy[c] * inv, syy[c] * inv);
            let half_diff = 0.5 * (a - cc);
            dst[c] = 0.5 * (a + cc) - (half_diff * half_diff + b * b).sqrt();
        }
    }
    lambda
}

/// Marks every pixel closer than `radius` to `p` (pixels outside the image are skipped).
fn mark_disc(taken: &mut [bool], w: usize, h: usize, p: Point, radius: f32) {
    if !(p.x.is_finite() && p.y.is_finite()) {
        return;
    }
    let r2 = radius * radius;
    let ylo = (p.y - radius).floor().max(0.0);
    let yhi = (p.y + radius).ceil().min((h - 1) as f32);
    let xlo = (p.x - radius).floor().max(0.0);
    let xhi = (p.x + radius).ceil().min((w - 1) as f32);
    if ylo > yhi || xlo > xhi {
        return;
    }
    for y in ylo as usize..=yhi as usize {
        let dy = y as f32 - p.y;
        for x in xlo as usize..=xhi as usize {
            let dx = x as f32 - p.x;
            if dx * dx + dy * dy < r2 {
                taken[y * w + x] = true;
            }
        }
    }
}
