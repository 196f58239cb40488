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
    if max_features == 0 || w <= border.saturating_mul(2) || h <= border.saturating_mul(2) {
        return Vec::new();
    }
    let threshold = if config.min_eigenvalue.is_finite() {
        config.min_eigenvalue
    } else {
        return Vec::new();
    };
    let lambda = min_eigenvalue_map(img.data(), w, h, n, border);

    // Candidates: local maxima (3×3) of λ_min above the threshold; only these can be the
    // best point of their neighbourhood, and this keeps the sort short. The 3×3 maximum is
    // separable: a ring of three row-wise maxima of 3, then the max of the three rows.
    let mut candidates: Vec<u64> = Vec::new();
    let mut row_max = vec![0.0f32; 3 * w];
    let fill_row_max = |y: usize, dst: &mut [f32]| {
        let r = &lambda[y * w..(y + 1) * w];
        for (d, t) in dst[1..w - 1].iter_mut().zip(r.windows(3)) {
            *d = t[0].max(t[1]).max(t[2]);
        }
    };
    for y in border - 1..border + 1 {
        fill_row_max(y, &mut row_max[(y % 3) * w..(y % 3 + 1) * w]);
    }
    for y in border..h - border {
        let next = (y + 1) % 3;
        fill_row_max(y + 1, &mut row_max[next * w..(next + 1) * w]);
        let row = &lambda[y * w + border..y * w + w - border];
        let a = &row_max[border..w - border];
        let b = &row_max[w + border..2 * w - border];
        let c = &row_max[2 * w + border..3 * w - border];
        for (i, &v) in row.iter().enumerate() {
            let m = a[i].max(b[i]).max(c[i]);
            if v >= m && v >= threshold {
                // λ ≥ threshold is finite and may be ≤ 0 only if the threshold is; clamp
                // so the bit pattern orders like the value (non-negative floats do).
                let key = (!v.max(0.0).to_bits()) as u64;
                candidates.push((key << 32) | (y * w + border + i) as u64);
            }
        }
    }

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
    // Ascending keys = descending λ, ties by raster order: deterministic best-first. Only
    // the best few are usually needed, so sort them in batches (select_nth, then sort the
    // head) instead of sorting every candidate; the order visited is the same.
    let mut remaining = &mut candidates[..];
    'batches: while !remaining.is_empty() {
        let batch = (8 * max_features).max(64).min(remaining.len());
        if batch < remaining.len() {
            remaining.select_nth_unstable(batch - 1);
        }
        let (head, tail) = remaining.split_at_mut(batch);
        head.sort_unstable();
        for &key in head.iter() {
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
                break 'batches;
            }
            if use_distance {
                mark_disc(&mut taken, w, h, point, min_dist);
            }
        }
        remaining = tail;
    }
    out
}

/// λ_min of Z / (W·W) at every pixel whose window lies `border` inside the image (0 for
/// the others). Z sums are box filters of the gradient products, done separably: a running
/// vertical sum over whole rows, fed from a ring of the last W product rows (so the working
/// set stays in L1), then a running horizontal sum per row and a vectorisable eigenvalue
/// pass.
fn min_eigenvalue_map(data: &[f32], w: usize, h: usize, n: usize, border: usize) -> Vec<f32> {
    let half = n / 2;
    // Gradients are needed for rows/columns [border − half, w − border + half).
    let (x0, x1) = (border - half, w - border + half);
    let y0 = border - half;
    let cols = x1 - x0;
    let out_cols = w - 2 * border;
    let out_rows = h - 2 * border;
    let inv = 1.0 / (n * n) as f32;
    let mut lambda = vec![0.0f32; w * h];

    // Ring of the last n rows of products g gᵀ (central differences; x0 ≥ 2 and the rows
    // y0 − 1 … y1 exist because border ≥ half + 2).
    let mut ring = vec![0.0f32; 3 * n * cols];
    let products = |y: usize, slot: &mut [f32]| {
        let left = &data[y * w + x0 - 1..y * w + x1 - 1];
        let right = &data[y * w + x0 + 1..y * w + x1 + 1];
        let up = &data[(y - 1) * w + x0..(y - 1) * w + x1];
        let down = &data[(y + 1) * w + x0..(y + 1) * w + x1];
        let (oxx, rest) = slot.split_at_mut(cols);
        let (oxy, oyy) = rest.split_at_mut(cols);
        for i in 0..cols {
            let gx = 0.5 * (right[i] - left[i]);
            let gy = 0.5 * (down[i] - up[i]);
            oxx[i] = gx * gx;
            oxy[i] = gx * gy;
            oyy[i] = gy * gy;
        }
    };
    // Vertical sums of the products over rows [r, r + n), per column, as [xx | xy | yy].
    let mut vsum = vec![0.0f32; 3 * cols];
    for k in 0..n {
        let slot = &mut ring[k * 3 * cols..(k + 1) * 3 * cols];
        products(y0 + k, slot);
        for (a, &v) in vsum.iter_mut().zip(slot.iter()) {
            *a += v;
        }
    }
    let mut sums = vec![0.0f32; 3 * out_cols];
    for r in 0..out_rows {
        if r > 0 {
            // Slide down one row: drop row r − 1, add row r + n − 1 (same ring slot).
            let k = (r - 1) % n;
            let slot = &mut ring[k * 3 * cols..(k + 1) * 3 * cols];
            for (a, &v) in vsum.iter_mut().zip(slot.iter()) {
                *a -= v;
            }
            products(y0 + r + n - 1, slot);
            for (a, &v) in vsum.iter_mut().zip(slot.iter()) {
                *a += v;
            }
        }
        // Horizontal running sums along the row.
        for plane in 0..3 {
            let v = &vsum[plane * cols..(plane + 1) * cols];
            let dst = &mut sums[plane * out_cols..(plane + 1) * out_cols];
            let mut acc: f32 = v[..n].iter().sum();
            dst[0] = acc;
            for k in 1..out_cols {
                acc += v[k + n - 1] - v[k - 1];
                dst[k] = acc;
            }
        }
        // Closed-form smaller eigenvalue of the symmetric 2×2 matrix [a b; b c].
        let (a, rest) = sums.split_at(out_cols);
        let (b, c) = rest.split_at(out_cols);
        let y = border + r;
        let dst = &mut lambda[y * w + border..y * w + border + out_cols];
        for k in 0..out_cols {
            let (an, bn, cn) = (a[k] * inv, b[k] * inv, c[k] * inv);
            let half_diff = 0.5 * (an - cn);
            dst[k] = 0.5 * (an + cn) - (half_diff * half_diff + bn * bn).sqrt();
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
