//! The consensus search at a segment start (`ReplayConfig::acquire_scan_x_px`, off by
//! default). When too few stored patches are found at their predicted positions, every
//! patch is correlated over a ±`acquire_scan_x_px` × ±`acquire_scan_y_px` window
//! (normalized cross-correlation is the gain/bias model of §III-A solved exactly over
//! the patch), and the matches that lie near the displacement most features agree on
//! are accepted at the lower `acquire_consensus_min_ncc`, refined by the gain/bias
//! tracker: fine texture under sensor noise correlates at 0.5–0.8 at its true place,
//! while chance matches scatter.

use super::{Active, Replayer, median};
use crate::image::{FloatImage, Pyramid};
use crate::klt::{Point, track_features};

impl Replayer {
    /// The consensus search of `acquire_scan_x_px` (see its docs): every stored patch not
    /// in `found` is correlated over the window around its predicted position; the
    /// displacement (match − prediction) on which most features agree — the best matches
    /// at `acquire_consensus_min_ncc` or better, and the features already `found` — is
    /// taken as the start's image motion, and each feature whose best match near that
    /// displacement correlates at `acquire_consensus_min_ncc` or better is accepted
    /// there, refined by the gain/bias tracker. Returns `found` plus the accepted ones.
    pub(super) fn find_by_consensus(&self, pyramid: &Pyramid, found: &[Active]) -> Vec<Active> {
        let (rx, ry) = (
            i64::from(self.config.acquire_scan_x_px),
            i64::from(self.config.acquire_scan_y_px),
        );
        if rx == 0 {
            return found.to_vec();
        }
        let image = pyramid.level(0);
        let sums = WindowSums::new(image);
        let min_ncc = self.config.acquire_consensus_min_ncc;
        let tol = self.config.acquire_consensus_tolerance_px;
        let mut is_found = vec![false; self.patches.len()];
        // (displacement x, y) of each vote.
        let mut votes: Vec<(f32, f32)> = Vec::new();
        for a in found {
            is_found[a.index] = true;
            let g = self.last_known[a.index];
            votes.push((a.current.x - g.x, a.current.y - g.y));
        }
        let scans: Vec<Option<Scan>> = self
            .patches
            .iter()
            .enumerate()
            .map(|(index, patch)| {
                (!is_found[index]).then(|| {
                    Scan::new(patch.level(0), image, &sums, self.last_known[index], rx, ry)
                })
            })
            .collect();
        for (index, scan) in scans.iter().enumerate() {
            let Some(scan) = scan else { continue };
            if let Some((p, score)) = scan.best_within(scan.guess, rx as f32, ry as f32)
                && score >= min_ncc
            {
                let g = self.last_known[index];
                votes.push((p.x - g.x, p.y - g.y));
            }
        }
        // The displacement with the most votes within the tolerance of it.
        let agreeing = |d: (f32, f32)| -> Vec<(f32, f32)> {
            votes
                .iter()
                .copied()
                .filter(|v| (v.0 - d.0).abs() <= tol && (v.1 - d.1).abs() <= tol)
                .collect()
        };
        let Some(support) = votes
            .iter()
            .map(|&d| agreeing(d))
            .max_by_key(|s| s.len())
            .filter(|s| s.len() >= MIN_CONSENSUS_VOTES)
        else {
            return found.to_vec();
        };
        let (mut sx, mut sy): (Vec<f32>, Vec<f32>) = support.into_iter().unzip();
        let consensus = Point::new(median(&mut sx), median(&mut sy));
        let half = (self.route.settings.patch_size / 2) as f32;
        let center = [Point::new(half, half)];
        let klt = self.acquire_klt();
        let mut all = found.to_vec();
        for (index, scan) in scans.iter().enumerate() {
            let Some(scan) = scan else { continue };
            let g = self.last_known[index];
            let expected = Point::new(g.x + consensus.x, g.y + consensus.y);
            let Some((peak, score)) = scan.best_within(expected, tol, tol) else {
                continue;
            };
            if score < min_ncc {
                continue;
            }
            // Subpixel position: the gain/bias tracker from the correlation peak, kept
            // only if it stays on the peak (on noisy texture the 7×7 window may wander).
            let track = track_features(
                &klt,
                &self.patches[index],
                pyramid,
                &center,
                Some(std::slice::from_ref(&peak)),
            );
            let current = match track.first() {
                Some(t) if t.status.is_tracked() && t.point.distance(peak) <= 1.0 => t.point,
                _ => peak,
            };
            all.push(Active {
                index,
                current,
                previous_sq_err: None,
            });
        }
        all.sort_by_key(|a| a.index);
        all
    }
}

/// The consensus search accepts nothing unless at least this many features (votes)
/// agree on the displacement: with fewer there is no majority to tell a chance match by.
pub(crate) const MIN_CONSENSUS_VOTES: usize = 3;
/// Largest half-range of the consensus search, pixels (a wider one is a configuration
/// mistake: it would cost seconds per frame and span most of the image).
pub(crate) const MAX_ACQUIRE_SCAN_PX: u32 = 200;

/// Sums of an image and of its square over every rectangle, from integral images
/// (for the window statistics of [`Scan`]).
struct WindowSums {
    width: usize,
    height: usize,
    /// (width + 1) × (height + 1), row-major; entry (x, y) sums the pixels above-left.
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl WindowSums {
    fn new(image: &FloatImage) -> Self {
        let (w, h) = (image.width(), image.height());
        let stride = w + 1;
        let mut sum = vec![0.0f64; stride * (h + 1)];
        let mut sum_sq = vec![0.0f64; stride * (h + 1)];
        for y in 0..h {
            let (mut row, mut row_sq) = (0.0f64, 0.0f64);
            for x in 0..w {
                let v = f64::from(image.data()[y * w + x]);
                row += v;
                row_sq += v * v;
                sum[(y + 1) * stride + x + 1] = sum[y * stride + x + 1] + row;
                sum_sq[(y + 1) * stride + x + 1] = sum_sq[y * stride + x + 1] + row_sq;
            }
        }
        Self {
            width: w,
            height: h,
            sum,
            sum_sq,
        }
    }

    /// (Σ v, Σ v²) over the `side × side` window with top-left pixel (x0, y0), which
    /// must lie inside the image.
    fn window(&self, x0: usize, y0: usize, side: usize) -> (f64, f64) {
        let stride = self.width + 1;
        let at = |v: &[f64], x: usize, y: usize| v[y * stride + x];
        let rect = |v: &[f64]| {
            at(v, x0 + side, y0 + side) - at(v, x0, y0 + side) - at(v, x0 + side, y0)
                + at(v, x0, y0)
        };
        (rect(&self.sum), rect(&self.sum_sq))
    }
}

/// A stored patch's normalized cross-correlation with the image at every integer
/// position of a window around a predicted position.
struct Scan {
    /// The predicted position.
    guess: Point,
    /// Integer centre of the window (the rounded prediction).
    cx: i64,
    cy: i64,
    rx: i64,
    ry: i64,
    /// NCC per position, row-major over (2ry + 1) × (2rx + 1); NaN where the patch
    /// window leaves the image or is flat.
    scores: Vec<f32>,
}

impl Scan {
    fn new(
        patch: &FloatImage,
        image: &FloatImage,
        sums: &WindowSums,
        guess: Point,
        rx: i64,
        ry: i64,
    ) -> Self {
        let side = patch.width();
        let half = (side / 2) as i64;
        let n = (side * patch.height()) as f64;
        let mean_p = patch.data().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let centred: Vec<f32> = patch.data().iter().map(|&v| v - mean_p as f32).collect();
        let var_p: f64 = centred.iter().map(|&v| f64::from(v) * f64::from(v)).sum();
        let (cx, cy) = if guess.x.is_finite() && guess.y.is_finite() {
            (guess.x.round() as i64, guess.y.round() as i64)
        } else {
            (i64::MIN / 4, i64::MIN / 4)
        };
        let cols = (2 * rx + 1) as usize;
        let mut scores = vec![f32::NAN; cols * (2 * ry + 1) as usize];
        let (w, h) = (image.width() as i64, image.height() as i64);
        let data = image.data();
        for dy in -ry..=ry {
            let y0 = cy + dy - half;
            if var_p <= 1e-6 || y0 < 0 || y0 + side as i64 > h {
                continue;
            }
            for dx in -rx..=rx {
                let x0 = cx + dx - half;
                if x0 < 0 || x0 + side as i64 > w {
                    continue;
                }
                let (x0, y0) = (x0 as usize, y0 as usize);
                let (s, ss) = sums.window(x0, y0, side);
                let var_i = ss - s * s / n;
                if var_i <= 1e-6 {
                    continue;
                }
                // Σ (p − p̄) I = Σ (p − p̄)(I − Ī): the patch side is centred.
                let mut cov = 0.0f32;
                for j in 0..patch.height() {
                    let row = &data[(y0 + j) * sums.width + x0..][..side];
                    let prow = &centred[j * side..][..side];
                    cov += row.iter().zip(prow).map(|(a, b)| a * b).sum::<f32>();
                }
                let ncc = f64::from(cov) / (var_p * var_i).sqrt();
                scores[((dy + ry) as usize) * cols + (dx + rx) as usize] = ncc as f32;
            }
        }
        debug_assert_eq!(sums.height, image.height());
        Self {
            guess,
            cx,
            cy,
            rx,
            ry,
            scores,
        }
    }

    fn score(&self, dx: i64, dy: i64) -> Option<f32> {
        if dx.abs() > self.rx || dy.abs() > self.ry {
            return None;
        }
        let cols = (2 * self.rx + 1) as usize;
        let v = self.scores[((dy + self.ry) as usize) * cols + (dx + self.rx) as usize];
        (!v.is_nan()).then_some(v)
    }

    /// The best-scoring position within ±(tx, ty) pixels of `around`, refined to
    /// subpixel by a parabola through its neighbours; with its score. `None` when there
    /// is none or it lies on the border of the scanned window.
    fn best_within(&self, around: Point, tx: f32, ty: f32) -> Option<(Point, f32)> {
        let lo_x = ((around.x - tx).ceil() as i64 - self.cx).max(-self.rx);
        let hi_x = ((around.x + tx).floor() as i64 - self.cx).min(self.rx);
        let lo_y = ((around.y - ty).ceil() as i64 - self.cy).max(-self.ry);
        let hi_y = ((around.y + ty).floor() as i64 - self.cy).min(self.ry);
        let mut best: Option<(i64, i64, f32)> = None;
        for dy in lo_y..=hi_y {
            for dx in lo_x..=hi_x {
                if let Some(v) = self.score(dx, dy)
                    && best.is_none_or(|b| v > b.2)
                {
                    best = Some((dx, dy, v));
                }
            }
        }
        let (dx, dy, v) = best?;
        // A best score on the window's border is no peak: the correlation may rise
        // further outside (a smooth shading gradient does), so it says nothing about
        // where the patch is.
        if dx.abs() == self.rx || dy.abs() == self.ry {
            return None;
        }
        let vertex = |a: Option<f32>, b: Option<f32>| match (a, b) {
            (Some(a), Some(b)) => {
                let curvature = a + b - 2.0 * v;
                if curvature < 0.0 {
                    (0.5 * (a - b) / curvature).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let sub_x = vertex(self.score(dx - 1, dy), self.score(dx + 1, dy));
        let sub_y = vertex(self.score(dx, dy - 1), self.score(dx, dy + 1));
        Some((
            Point::new((self.cx + dx) as f32 + sub_x, (self.cy + dy) as f32 + sub_y),
            v,
        ))
    }
}
