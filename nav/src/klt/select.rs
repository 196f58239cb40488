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
/// the others). Z sums are box filters of the gradient products, done separably: a running
/// vertical sum over whole rows (vectorises), then a running horizontal sum per row.
fn min_eigenvalue_map(data: &[f32], w: usize, h: usize, n: usize, border: usize) -> Vec<f32> {
    let half = n / 2;
    // Gradients are needed for rows/columns [border − half, w − border + half).
    let (x0, x1) = (border - half, w - border + half);
    let (y0, y1) = (border - half, h - border + half);
    let (cols, rows) = (x1 - x0, y1 - y0);
    // Products g gᵀ, central differences (x0 ≥ 2, so both neighbours exist).
    let mut gxx = vec![0.0f32; cols * rows];
    let mut gxy = vec![0.0f32; cols * rows];
    let mut gyy = vec![0.0f32; cols * rows];
    for y in y0..y1 {
        let left = &data[y * w + x0 - 1..y * w + x1 - 1];
        let right = &data[y * w + x0 + 1..y * w + x1 + 1];
        let up = &data[(y - 1) * w + x0..(y - 1) * w + x1];
        let down = &data[(y + 1) * w + x0..(y + 1) * w + x1];
        let o = (y - y0) * cols;
        let (oxx, oxy, oyy) = (
            &mut gxx[o..o + cols],
            &mut gxy[o..o + cols],
            &mut gyy[o..o + cols],
        );
        for i in 0..cols {
            let gx = 0.5 * (right[i] - left[i]);
            let gy = 0.5 * (down[i] - up[i]);
            oxx[i] = gx * gx;
            oxy[i] = gx * gy;
            oyy[i] = gy * gy;
        }
    }
    let out_cols = cols - n + 1;
    let out_rows = rows - n + 1;
    let inv = 1.0 / (n * n) as f32;
    let mut lambda = vec![0.0f32; w * h];
    // Vertical running sums over n rows, per column.
    let mut vxx: Vec<f32> = vec![0.0; cols];
    let mut vxy: Vec<f32> = vec![0.0; cols];
    let mut vyy: Vec<f32> = vec![0.0; cols];
    let add_row = |acc: &mut [f32], plane: &[f32], r: usize, sign: f32| {
        let src = &plane[r * cols..(r + 1) * cols];
        for (a, &v) in acc.iter_mut().zip(src) {
            *a += sign * v;
        }
    };
    for r in 0..n {
        add_row(&mut vxx, &gxx, r, 1.0);
        add_row(&mut vxy, &gxy, r, 1.0);
        add_row(&mut vyy, &gyy, r, 1.0);
    }
    for r in 0..out_rows {
        if r > 0 {
            for (acc, plane) in [(&mut vxx, &gxx), (&mut vxy, &gxy), (&mut vyy, &gyy)] {
                let (add, sub) = (
                    &plane[(r + n - 1) * cols..(r + n) * cols],
                    &plane[(r - 1) * cols..r * cols],
                );
                for ((a, &p), &m) in acc.iter_mut().zip(add).zip(sub) {
                    *a += p - m;
                }
            }
        }
        // Horizontal running sums along the row, then the closed-form smaller eigenvalue
        // of the symmetric 2×2 matrix [a b; b c].
        let y = border + r;
        let dst = &mut lambda[y * w + border..y * w + border + out_cols];
        let (mut a, mut b, mut c) = (
            vxx[..n].iter().sum::<f32>(),
            vxy[..n].iter().sum::<f32>(),
            vyy[..n].iter().sum::<f32>(),
        );
        for (k, d) in dst.iter_mut().enumerate() {
            if k > 0 {
                a += vxx[k + n - 1] - vxx[k - 1];
                b += vxy[k + n - 1] - vxy[k - 1];
                c += vyy[k + n - 1] - vyy[k - 1];
            }
            let (an, bn, cn) = (a * inv, b * inv, c * inv);
            let half_diff = 0.5 * (an - cn);
            *d = 0.5 * (an + cn) - (half_diff * half_diff + bn * bn).sqrt();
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
