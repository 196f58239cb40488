//! Symmetric pyramidal Lucas–Kanade with the gain/bias model (§III, §III-A).
//!
//! For a feature at p in I and the current estimate q in J, each Newton step linearises
//! the paper's residue Σ_W [I(x − d/2) − (αJ(x + d/2) + β)]² about the current windows:
//! Z Δ = e with Z = Σ g gᵀ, e = Σ g [I − (αJ + β)] and g = ½ ∂[I + αJ]/∂x, the gradient of
//! the average image. Because the remaining displacement is split symmetrically between
//! the two images, the full step is Δ and q ← q + Δ while the window in I stays at p. The
//! windows are sampled bilinearly at subpixel positions; the gradients are central
//! differences of the sampled (W+2)×(W+2) patch, so no gradient images are needed. Levels
//! run coarse to fine; at level l a position is its level-0 position / 2^l. Level 0 is
//! read smoothed, as Birchfield's KLT reads it ([`Pyramid::tracking_level`]): windows,
//! residue and contrast are all of the smoothed images.

use super::{Illumination, KltConfig, LostReason, Point, Track, TrackStatus};
use crate::image::{FloatImage, Pyramid};

/// Tracks each `points[i]` of `from` into `to`. `guesses[i]` (when given; missing entries
/// fall back to `points[i]`) is the initial position in `to`. Uses
/// min(`config.pyramid_levels`, `from.levels()`, `to.levels()`) levels, so a small image
/// (e.g. a stored 25×25 patch with its pyramid) can be tracked into a full frame; a coarse
/// level where the window does not fit in either image is skipped, only the finest level
/// must fit. Never panics; the result has one [`Track`] per point, in order.
pub fn track_features(
    config: &KltConfig,
    from: &Pyramid,
    to: &Pyramid,
    points: &[Point],
    guesses: Option<&[Point]>,
) -> Vec<Track> {
    let n = config.effective_window();
    let mut scratch = Scratch::new(n);
    let levels = config
        .pyramid_levels
        .max(1)
        .min(from.levels())
        .min(to.levels());
    points
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let guess = guesses.and_then(|g| g.get(i)).copied().unwrap_or(p);
            // The common window sizes get their own compiled copy with the size a constant,
            // so the short window loops unroll and vectorise; others use the general one.
            let track = match n {
                5 => track_one::<5>,
                7 => track_one::<7>,
                9 => track_one::<9>,
                11 => track_one::<11>,
                _ => track_one::<0>,
            };
            track(config, from, to, levels, p, guess, &mut scratch)
        })
        .collect()
}

/// Buffers reused across features (one allocation per `track_features` call).
struct Scratch {
    /// Window side W.
    n: usize,
    /// Sampled (W+2)² patch.
    patch: Vec<f32>,
    /// I over the window and its gradients at the current level.
    i_val: Vec<f32>,
    i_gx: Vec<f32>,
    i_gy: Vec<f32>,
    /// J over the window and its gradients at the current estimate.
    j_val: Vec<f32>,
    j_gx: Vec<f32>,
    j_gy: Vec<f32>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        let m = n * n;
        Self {
            n,
            patch: vec![0.0; (n + 2) * (n + 2)],
            i_val: vec![0.0; m],
            i_gx: vec![0.0; m],
            i_gy: vec![0.0; m],
            j_val: vec![0.0; m],
            j_gx: vec![0.0; m],
            j_gy: vec![0.0; m],
        }
    }
}

/// Longest patch row the stack buffer of the fast path holds (windows up to 61×61; larger
/// ones take the general path).
const MAX_PATCH_ROW: usize = 64;

/// The three per-window buffers a sampled window fills.
struct WindowBuf<'a> {
    val: &'a mut [f32],
    gx: &'a mut [f32],
    gy: &'a mut [f32],
}

/// Samples the window centred at (cx, cy) and its central-difference gradients into `out`.
/// Returns `false` when the centre is not finite or the (W+2)² patch (plus the bilinear
/// neighbour) does not fit inside `img` — unless `clamp_border` is set and the centre lies
/// inside the image, in which case samples beyond the edge repeat the edge pixels. Coarse
/// levels clamp, so features near the border still get a coarse estimate; the finest level
/// never does, so a final window is always real image data.
///
/// `N` is the window side when known at compile time (0: use `n`).
fn sample_window<const N: usize>(
    img: &FloatImage,
    cx: f32,
    cy: f32,
    n: usize,
    clamp_border: bool,
    patch: &mut [f32],
    out: WindowBuf<'_>,
) -> bool {
    let n = if N == 0 { n } else { N };
    if !(cx.is_finite() && cy.is_finite()) {
        return false;
    }
    let ext = (n / 2 + 1) as f32; // patch half-extent: window half + 1 for the gradient
    let (w, h) = (img.width(), img.height());
    let (fx, fy) = (cx.floor(), cy.floor());
    let (ax, ay) = (cx - fx, cy - fy);
    let (w00, w01, w10, w11) = (
        (1.0 - ax) * (1.0 - ay),
        ax * (1.0 - ay),
        (1.0 - ax) * ay,
        ax * ay,
    );
    let s = n + 2;
    let data = img.data();
    // Top-left integer sample and the last one the bilinear weights touch.
    let inside = fx - ext >= 0.0
        && fy - ext >= 0.0
        && fx + ext + 1.0 <= (w - 1) as f32
        && fy + ext + 1.0 <= (h - 1) as f32;
    if inside && s < MAX_PATCH_ROW {
        let x0 = (fx - ext) as usize;
        let y0 = (fy - ext) as usize;
        // Bilinear weights are the same for every sample of the window: blend the two
        // source rows, then neighbouring columns.
        let mut blended = [0.0f32; MAX_PATCH_ROW];
        let blended = &mut blended[..s + 1];
        for r in 0..s {
            let row0 = &data[(y0 + r) * w + x0..(y0 + r) * w + x0 + s + 1];
            let row1 = &data[(y0 + r + 1) * w + x0..(y0 + r + 1) * w + x0 + s + 1];
            for ((b, &a0), &a1) in blended.iter_mut().zip(row0).zip(row1) {
                *b = a0 + ay * (a1 - a0);
            }
            let dst = &mut patch[r * s..(r + 1) * s];
            for (d, pair) in dst.iter_mut().zip(blended.windows(2)) {
                *d = pair[0] + ax * (pair[1] - pair[0]);
            }
        }
    } else {
        let centre_inside = cx >= 0.0 && cy >= 0.0 && cx <= (w - 1) as f32 && cy <= (h - 1) as f32;
        if !inside && (!clamp_border || !centre_inside) {
            return false;
        }
        // The centre is inside, so these integer offsets are small.
        let (x0, y0) = (fx as i64 - ext as i64, fy as i64 - ext as i64);
        let cx_of = |i: i64| i.clamp(0, w as i64 - 1) as usize;
        let cy_of = |i: i64| i.clamp(0, h as i64 - 1) as usize;
        for r in 0..s {
            let (ya, yb) = (cy_of(y0 + r as i64), cy_of(y0 + r as i64 + 1));
            for c in 0..s {
                let (xa, xb) = (cx_of(x0 + c as i64), cx_of(x0 + c as i64 + 1));
                patch[r * s + c] = w00 * data[ya * w + xa]
                    + w01 * data[ya * w + xb]
                    + w10 * data[yb * w + xa]
                    + w11 * data[yb * w + xb];
            }
        }
    }
    for r in 0..n {
        let up = &patch[r * s..(r + 1) * s];
        let mid = &patch[(r + 1) * s..(r + 2) * s];
        let down = &patch[(r + 2) * s..(r + 3) * s];
        let o = r * n;
        for c in 0..n {
            out.val[o + c] = mid[c + 1];
            out.gx[o + c] = 0.5 * (mid[c + 2] - mid[c]);
            out.gy[o + c] = 0.5 * (down[c + 1] - up[c + 1]);
        }
    }
    true
}

/// Whether the W×W window at `p` and its gradient margin lie inside `img` (the condition
/// of the fast path of [`sample_window`]).
fn window_fits(img: &FloatImage, p: Point, n: usize) -> bool {
    let ext = (n / 2 + 1) as f32;
    let (fx, fy) = (p.x.floor(), p.y.floor());
    fx - ext >= 0.0
        && fy - ext >= 0.0
        && fx + ext + 1.0 <= (img.width() - 1) as f32
        && fy + ext + 1.0 <= (img.height() - 1) as f32
}

/// Convergence threshold on coarse pyramid levels, pixels of that level (KLT's default
/// minimum displacement).
const COARSE_MIN_DISPLACEMENT_PX: f32 = 0.1;

/// Accumulation lanes: independent partial sums let the compiler vectorise the short
/// window loops instead of waiting on one floating-point add chain.
const LANES: usize = 8;

#[inline]
/// Mean, variance and mean square of a window. Values are shifted by the centre sample
/// before squaring so the one-pass variance does not cancel catastrophically.
fn moments(v: &[f32]) -> (f32, f32, f32) {
    let shift = v[v.len() / 2];
    let (mut s1, mut s2) = ([0.0f32; LANES], [0.0f32; LANES]);
    let chunks = v.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for l in 0..LANES {
            let d = chunk[l] - shift;
            s1[l] += d;
            s2[l] += d * d;
        }
    }
    let (mut t1, mut t2) = (s1.iter().sum::<f32>(), s2.iter().sum::<f32>());
    for &x in rest {
        let d = x - shift;
        t1 += d;
        t2 += d * d;
    }
    let inv = 1.0 / v.len() as f32;
    let mean_shifted = t1 * inv;
    let var = (t2 * inv - mean_shifted * mean_shifted).max(0.0);
    let mean = mean_shifted + shift;
    (mean, var, var + mean * mean)
}

/// Z = Σ g gᵀ and e = Σ g [I − (αJ + β)] with g = ½ ∂[I + αJ]/∂x (§III-A), as
/// [Zxx, Zxy, Zyy, ex, ey, Σ|I − (αJ + β)|].
fn normal_equations<const N: usize>(s: &Scratch, alpha: f32, beta: f32) -> [f32; 6] {
    let n = if N == 0 { s.n } else { N };
    let m = n * n;
    let (igx, igy, iv) = (&s.i_gx[..m], &s.i_gy[..m], &s.i_val[..m]);
    let (jgx, jgy, jv) = (&s.j_gx[..m], &s.j_gy[..m], &s.j_val[..m]);
    let term = |k: usize| {
        let gx = 0.5 * (igx[k] + alpha * jgx[k]);
        let gy = 0.5 * (igy[k] + alpha * jgy[k]);
        let diff = iv[k] - (alpha * jv[k] + beta);
        [gx * gx, gx * gy, gy * gy, gx * diff, gy * diff, diff.abs()]
    };
    let mut acc = [[0.0f32; LANES]; 6];
    let full = m - m % LANES;
    for k0 in (0..full).step_by(LANES) {
        // Fixed-size views: no bounds checks inside, so the lanes vectorise.
        let lane = |v: &[f32]| -> [f32; LANES] {
            let mut out = [0.0; LANES];
            out.copy_from_slice(&v[k0..k0 + LANES]);
            out
        };
        let (a, b, c) = (lane(igx), lane(igy), lane(iv));
        let (d, e, f) = (lane(jgx), lane(jgy), lane(jv));
        for l in 0..LANES {
            let gx = 0.5 * (a[l] + alpha * d[l]);
            let gy = 0.5 * (b[l] + alpha * e[l]);
            let diff = c[l] - (alpha * f[l] + beta);
            acc[0][l] += gx * gx;
            acc[1][l] += gx * gy;
            acc[2][l] += gy * gy;
            acc[3][l] += gx * diff;
            acc[4][l] += gy * diff;
            acc[5][l] += diff.abs();
        }
    }
    let mut out = acc.map(|a| a.iter().sum::<f32>());
    for k in full..m {
        for (o, v) in out.iter_mut().zip(term(k)) {
            *o += v;
        }
    }
    out
}

/// The standard deviation of a W×W window about its best-fitting plane: its texture,
/// without the ramp. A window that is mostly a smooth brightness ramp fits a wrong place
/// along any similar ramp almost perfectly after the gain/bias fit, and resamples
/// without error at the right place, so its ramp must not raise the residue limit.
fn texture_sigma(v: &[f32], n: usize, (mean, var, _): (f32, f32, f32)) -> f32 {
    let h = (n / 2) as f32;
    let (mut sx, mut sy) = (0.0f32, 0.0f32);
    for (k, &value) in v.iter().enumerate() {
        let (x, y) = ((k % n) as f32 - h, (k / n) as f32 - h);
        sx += x * (value - mean);
        sy += y * (value - mean);
    }
    // Σx² over the window (the same for y): n rows of Σ_{k=-h..h} k².
    let sum_sq = n as f32 * (h * (h + 1.0) * (2.0 * h + 1.0) / 3.0);
    let m = (n * n) as f32;
    let plane_var = (sx * sx + sy * sy) / (sum_sq * m);
    (var - plane_var).max(0.0).sqrt()
}

/// Gain α and bias β with I ≈ αJ + β over the window (§III-A), from the moments of I and J.
fn gain_bias(model: Illumination, i_mom: (f32, f32, f32), j_mom: (f32, f32, f32)) -> (f32, f32) {
    let (mi, vi, sqi) = i_mom;
    let (mj, vj, sqj) = j_mom;
    let alpha = match model {
        Illumination::Constant => return (1.0, 0.0),
        // E(I²) = α² E(J²)
        Illumination::GainBiasPaper => (sqi / sqj).sqrt(),
        // σ(αJ + β) = σ(I)
        Illumination::GainBiasMoments => (vi / vj).sqrt(),
    };
    // A flat or empty window gives no gain information: keep brightness constant rather
    // than divide by zero (Z will then be rejected as singular anyway).
    let alpha = if alpha.is_finite() && alpha > 0.0 {
        alpha.clamp(1.0 / 64.0, 64.0)
    } else {
        1.0
    };
    // E(I) = α E(J) + β
    (alpha, mi - alpha * mj)
}

enum LevelOutcome {
    Converged,
    NotConverged,
    Lost(LostReason),
}

fn track_one<const N: usize>(
    config: &KltConfig,
    from: &Pyramid,
    to: &Pyramid,
    levels: usize,
    p: Point,
    guess: Point,
    s: &mut Scratch,
) -> Track {
    let lost = |point: Point, reason| Track {
        point,
        status: TrackStatus::Lost(reason),
        alpha: 1.0,
        beta: 0.0,
        residue: 0.0,
        contrast: 0.0,
    };
    if !(p.x.is_finite() && p.y.is_finite() && guess.x.is_finite() && guess.y.is_finite()) {
        return lost(guess, LostReason::OutOfImage);
    }
    let n = if N == 0 { s.n } else { N };
    let m = n * n;
    let model = config.illumination;
    // NaN would never compare as converged: treat it as 0 (iterate to the limit).
    let min_step = if config.min_displacement_px.is_nan() {
        0.0
    } else {
        config.min_displacement_px
    };
    // A coarse level only has to land in the basin of the next finer one (several pixels
    // wide), so it stops at a looser step; the finest level decides the accuracy.
    let coarse_min_step = min_step.max(COARSE_MIN_DISPLACEMENT_PX);
    let npix = (n * n) as f32;
    // Displacement d = q − p, carried from level to level (×2 per finer level).
    let top_scale = 2.0f32.powi((levels - 1) as i32);
    let mut dx = (guess.x - p.x) / top_scale;
    let mut dy = (guess.y - p.y) / top_scale;
    let mut fit = (1.0f32, 0.0f32, 0.0f32);
    let mut contrast = 0.0f32;
    for level in (0..levels).rev() {
        let scale = 0.5f32.powi(level as i32);
        let (px, py) = (p.x * scale, p.y * scale);
        let (img_i, img_j) = (from.tracking_level(level), to.tracking_level(level));
        let finest = level == 0;
        let outcome = 'level: {
            // A level smaller than the window (the top of a small patch's pyramid) would
            // only give clamped-border guesses: skip it. A level that just holds the window
            // (a 25×25 patch at level 2 holds 7×7) is used, its gradient margin clamped.
            let big_enough = |img: &FloatImage| img.width() >= n && img.height() >= n;
            if !finest && (!big_enough(img_i) || !big_enough(img_j)) {
                break 'level LevelOutcome::Lost(LostReason::OutOfImage);
            }
            let i_buf = WindowBuf {
                val: &mut s.i_val,
                gx: &mut s.i_gx,
                gy: &mut s.i_gy,
            };
            if !sample_window::<N>(img_i, px, py, n, !finest, &mut s.patch, i_buf) {
                break 'level LevelOutcome::Lost(LostReason::OutOfImage);
            }
            let i_mom = moments(&s.i_val[..m]);
            if finest {
                contrast = texture_sigma(&s.i_val[..m], n, i_mom);
            }
            let (start_dx, start_dy) = (dx, dy);
            let mut outcome = LevelOutcome::NotConverged;
            for _ in 0..config.max_iterations.clamp(1, KltConfig::MAX_ITERATIONS) {
                let j_buf = WindowBuf {
                    val: &mut s.j_val,
                    gx: &mut s.j_gx,
                    gy: &mut s.j_gy,
                };
                if !sample_window::<N>(img_j, px + dx, py + dy, n, !finest, &mut s.patch, j_buf) {
                    outcome = LevelOutcome::Lost(LostReason::OutOfImage);
                    break;
                }
                let (alpha, beta) = match model {
                    Illumination::Constant => (1.0, 0.0),
                    _ => gain_bias(model, i_mom, moments(&s.j_val[..m])),
                };
                let [zxx, zxy, zyy, ex, ey, abs_sum] = normal_equations::<N>(s, alpha, beta);
                fit = (alpha, beta, abs_sum / npix);
                let det = zxx * zyy - zxy * zxy;
                let textured = det / (npix * npix) >= config.min_determinant; // false for NaN
                if !textured {
                    outcome = LevelOutcome::Lost(LostReason::SmallDeterminant);
                    break;
                }
                // Closed-form 2×2 solve of Z Δ = e.
                let step_x = (zyy * ex - zxy * ey) / det;
                let step_y = (zxx * ey - zxy * ex) / det;
                if !(step_x.is_finite() && step_y.is_finite()) {
                    outcome = LevelOutcome::Lost(LostReason::SmallDeterminant);
                    break;
                }
                dx += step_x;
                dy += step_y;
                let stop = if finest { min_step } else { coarse_min_step };
                if step_x * step_x + step_y * step_y < stop * stop {
                    outcome = LevelOutcome::Converged;
                    break;
                }
            }
            if !finest && matches!(outcome, LevelOutcome::Lost(_)) {
                // A coarse level that cannot be used (window off the image, too blurred
                // to have texture) leaves the estimate as it was; the finer levels decide.
                dx = start_dx;
                dy = start_dy;
            }
            outcome
        };
        if finest {
            let point = Point::new(p.x + dx, p.y + dy);
            let reason = match outcome {
                LevelOutcome::Lost(reason) => Some(reason),
                LevelOutcome::NotConverged => Some(LostReason::NotConverged),
                LevelOutcome::Converged => None,
            };
            if let Some(reason) = reason {
                let point = if point.x.is_finite() && point.y.is_finite() {
                    point
                } else {
                    guess
                };
                return lost(point, reason);
            }
            // α, β and the residue of the last iteration's windows, which lie within
            // `min_displacement_px` of the final position (sampling J once more there
            // would cost a twelfth of the tracking time for no visible change).
            let (alpha, beta, residue) = fit;
            if !window_fits(to.level(0), point, n) {
                return lost(point, LostReason::OutOfImage);
            }
            // The limit grows with the window's contrast (see `max_relative_residue`);
            // NaN limits compare false and reject, as a NaN residue does. The absolute
            // limit is of the unsmoothed images' noise, which the smoothing scales down.
            let relative_limit = config.max_relative_residue * contrast;
            let absolute_limit = config.max_residue * from.tracking_noise_gain();
            let status = if residue <= absolute_limit || residue <= relative_limit {
                TrackStatus::Tracked
            } else {
                TrackStatus::Lost(LostReason::LargeResidue)
            };
            return Track {
                point,
                status,
                alpha,
                beta,
                residue,
                contrast,
            };
        }
        dx *= 2.0;
        dy *= 2.0;
    }
    // `levels` ≥ 1, so the loop above always reaches level 0 and returns there.
    lost(guess, LostReason::OutOfImage)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(f: impl Fn(usize) -> f32) -> Vec<f32> {
        (0..49).map(f).collect()
    }

    #[test]
    fn moments_are_mean_variance_and_mean_square() {
        let v = window(|k| 100.0 + (k % 7) as f32 * 3.0);
        let (mean, var, sq) = moments(&v);
        let m = v.iter().sum::<f32>() / 49.0;
        let va = v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / 49.0;
        assert!((mean - m).abs() < 1e-4 && (var - va).abs() < 1e-3);
        assert!((sq - v.iter().map(|x| x * x).sum::<f32>() / 49.0).abs() < 0.05);
    }

    #[test]
    fn exact_moment_match_recovers_gain_and_bias() {
        // I = α·J + β with α = 1/0.6, β = −30/0.6: J = 0.6 I + 30.
        let i = window(|k| 60.0 + ((k * 37) % 101) as f32);
        let j: Vec<f32> = i.iter().map(|&v| 0.6 * v + 30.0).collect();
        let (alpha, beta) = gain_bias(Illumination::GainBiasMoments, moments(&i), moments(&j));
        assert!((alpha - 1.0 / 0.6).abs() < 1e-3, "{alpha}");
        assert!((beta + 50.0).abs() < 0.05, "{beta}");
        // The paper's equations match the mean but not the contrast when β ≠ 0.
        let (a2, b2) = gain_bias(Illumination::GainBiasPaper, moments(&i), moments(&j));
        let mean_i = moments(&i).0;
        assert!((a2 * moments(&j).0 + b2 - mean_i).abs() < 1e-3);
        assert!((a2 - 1.0 / 0.6).abs() > 0.2);
        // Without a bias both agree.
        let j: Vec<f32> = i.iter().map(|&v| 0.5 * v).collect();
        let (a3, b3) = gain_bias(Illumination::GainBiasPaper, moments(&i), moments(&j));
        assert!((a3 - 2.0).abs() < 1e-3 && b3.abs() < 0.05);
        assert_eq!(
            gain_bias(Illumination::Constant, moments(&i), moments(&j)),
            (1.0, 0.0)
        );
    }

    #[test]
    fn texture_sigma_ignores_a_ramp_and_keeps_the_texture() {
        let ramp = window(|k| 100.0 + 6.0 * (k % 7) as f32 - 4.0 * (k / 7) as f32);
        assert!(texture_sigma(&ramp, 7, moments(&ramp)) < 1e-2);
        let texture = window(|k| {
            if (k % 7 + k / 7) % 2 == 0 {
                80.0
            } else {
                120.0
            }
        });
        let sigma = moments(&texture).1.sqrt();
        assert!((texture_sigma(&texture, 7, moments(&texture)) - sigma).abs() < 0.05 * sigma);
        let both: Vec<f32> = ramp
            .iter()
            .zip(&texture)
            .map(|(a, b)| a + b - 100.0)
            .collect();
        let t = texture_sigma(&both, 7, moments(&both));
        assert!((t - sigma).abs() < 0.05 * sigma, "{t} vs {sigma}");
    }

    #[test]
    fn flat_or_empty_windows_keep_unit_gain() {
        let i = window(|k| k as f32);
        let flat = window(|_| 0.0);
        for model in [Illumination::GainBiasPaper, Illumination::GainBiasMoments] {
            let (alpha, beta) = gain_bias(model, moments(&i), moments(&flat));
            assert_eq!(alpha, 1.0);
            assert!(beta.is_finite());
        }
    }
}
