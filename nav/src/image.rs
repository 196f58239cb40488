//! Grayscale images: the 8-bit frames the navigator is fed.

use thiserror::Error;

/// Errors building an image from raw data.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ImageError {
    /// The pixel buffer does not hold width × height pixels.
    #[error("image of {width}×{height} needs {expected} pixels, got {actual}")]
    WrongLength {
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
        /// width × height.
        expected: usize,
        /// Pixels given.
        actual: usize,
    },
    /// A side is zero.
    #[error("image must be at least 1×1, got {width}×{height}")]
    Empty {
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
    },
}

/// An 8-bit grayscale image, row-major, origin top-left, x right, y down.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
}

impl GrayImage {
    /// Wraps row-major pixels; `pixels.len()` must be `width * height`.
    pub fn new(width: usize, height: usize, pixels: Vec<u8>) -> Result<Self, ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        let expected = width * height;
        if pixels.len() != expected {
            return Err(ImageError::WrongLength {
                width,
                height,
                expected,
                actual: pixels.len(),
            });
        }
        Ok(Self {
            width,
            height,
            pixels,
        })
    }

    /// Builds an image from a function of the pixel coordinates.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> u8) -> Self {
        assert!(width > 0 && height > 0, "image must be at least 1×1");
        let mut pixels = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                pixels.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            pixels,
        }
    }

    /// Width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major pixels.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    /// Mutable row-major pixels (e.g. for blanking a region in a test).
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        &mut self.pixels
    }

    /// The pixel at (x, y), or `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<u8> {
        (x < self.width && y < self.height).then(|| self.pixels[y * self.width + x])
    }
}

/// A single-channel `f32` image, row-major, origin top-left: the working buffer of the
/// tracker (intensities keep the 0..255 scale of [`GrayImage`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatImage {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl FloatImage {
    /// Wraps row-major values; `data.len()` must be `width * height`.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self, ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        let expected = width * height;
        if data.len() != expected {
            return Err(ImageError::WrongLength {
                width,
                height,
                expected,
                actual: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Converts an 8-bit image (0..255 kept as is).
    pub fn from_gray(image: &GrayImage) -> Self {
        Self {
            width: image.width(),
            height: image.height(),
            data: image.pixels().iter().map(|&p| f32::from(p)).collect(),
        }
    }

    /// Width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major values.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The value at (x, y), or `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        (x < self.width && y < self.height).then(|| self.data[y * self.width + x])
    }

    /// Bilinear interpolation at the subpixel position (x, y) (pixel centres at integer
    /// coordinates); `None` outside `[0, width−1] × [0, height−1]` or for non-finite input.
    pub fn bilinear(&self, x: f32, y: f32) -> Option<f32> {
        let max_x = (self.width - 1) as f32;
        let max_y = (self.height - 1) as f32;
        // `!(a >= b)` is also true for NaN.
        if !(x >= 0.0 && y >= 0.0 && x <= max_x && y <= max_y) {
            return None;
        }
        let x0 = (x.floor() as usize).min(self.width.saturating_sub(2));
        let y0 = (y.floor() as usize).min(self.height.saturating_sub(2));
        let ax = x - x0 as f32;
        let ay = y - y0 as f32;
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let w = self.width;
        let d = &self.data;
        let top = d[y0 * w + x0] * (1.0 - ax) + d[y0 * w + x1] * ax;
        let bottom = d[y1 * w + x0] * (1.0 - ax) + d[y1 * w + x1] * ax;
        Some(top * (1.0 - ay) + bottom * ay)
    }

    /// Central-difference gradients (∂/∂x, ∂/∂y) in intensity per pixel; one-sided at the
    /// image border.
    pub fn gradients(&self) -> (FloatImage, FloatImage) {
        let (w, h) = (self.width, self.height);
        let d = &self.data;
        let mut gx = vec![0.0f32; w * h];
        let mut gy = vec![0.0f32; w * h];
        if w > 1 {
            for y in 0..h {
                let row = &d[y * w..(y + 1) * w];
                let out = &mut gx[y * w..(y + 1) * w];
                out[0] = row[1] - row[0];
                out[w - 1] = row[w - 1] - row[w - 2];
                for x in 1..w - 1 {
                    out[x] = 0.5 * (row[x + 1] - row[x - 1]);
                }
            }
        }
        if h > 1 {
            for y in 0..h {
                let (up, down, scale) = if y == 0 {
                    (0, 1, 1.0)
                } else if y == h - 1 {
                    (h - 2, h - 1, 1.0)
                } else {
                    (y - 1, y + 1, 0.5)
                };
                let out = &mut gy[y * w..(y + 1) * w];
                let (a, b) = (&d[up * w..(up + 1) * w], &d[down * w..(down + 1) * w]);
                for x in 0..w {
                    out[x] = scale * (b[x] - a[x]);
                }
            }
        }
        (
            FloatImage {
                width: w,
                height: h,
                data: gx,
            },
            FloatImage {
                width: w,
                height: h,
                data: gy,
            },
        )
    }

    /// Half-size image: blur with the 5-tap binomial kernel [1 4 6 4 1]/16 (separable,
    /// mirrored border) and keep every second pixel, so pixel (i, j) of the result sits at
    /// (2i, 2j) of `self` and coordinates scale by exactly ½ between levels.
    pub fn downsample(&self) -> FloatImage {
        let (w, h) = (self.width, self.height);
        let (ow, oh) = (w.div_ceil(2), h.div_ceil(2));
        // Per output row: the vertical pass over the whole source row (contiguous, so it
        // vectorises) into one row buffer, then the horizontal pass on that row. Splitting
        // the row into even and odd samples makes the 5-tap kernel at the even positions
        // contiguous arithmetic too: out[i] = (e[i−1] + e[i+1])/16 + (o[i−1] + o[i])/4 +
        // 3/8·e[i].
        let mut data = vec![0.0f32; ow * oh];
        let mut vertical = vec![0.0f32; w];
        let mut even = vec![0.0f32; ow];
        let mut odd = vec![0.0f32; w / 2];
        for oy in 0..oh {
            let y = 2 * oy as isize;
            let r = |k: isize| {
                let yy = mirror(y + k, h);
                &self.data[yy * w..(yy + 1) * w]
            };
            let (m2, m1, c, p1, p2) = (r(-2), r(-1), r(0), r(1), r(2));
            for (x, o) in vertical.iter_mut().enumerate() {
                *o = (m2[x] + p2[x]) * 0.0625 + (m1[x] + p1[x]) * 0.25 + c[x] * 0.375;
            }
            let row = &vertical[..];
            let out = &mut data[oy * ow..(oy + 1) * ow];
            for ((e, o), pair) in even.iter_mut().zip(odd.iter_mut()).zip(row.chunks_exact(2)) {
                *e = pair[0];
                *o = pair[1];
            }
            if w % 2 == 1 {
                even[ow - 1] = row[w - 1];
            }
            // Interior outputs 1..=last have all five taps inside the row (2·last + 2 ≤ w − 1).
            let last = if w >= 5 { (w - 3) / 2 } else { 0 };
            if last >= 1 {
                let (e_m, e_c, e_p) = (&even[..last], &even[1..last + 1], &even[2..last + 2]);
                let (o_m, o_c) = (&odd[..last], &odd[1..last + 1]);
                for (k, o) in out[1..last + 1].iter_mut().enumerate() {
                    *o = (e_m[k] + e_p[k]) * 0.0625 + (o_m[k] + o_c[k]) * 0.25 + e_c[k] * 0.375;
                }
            }
            // Border outputs (and every output of rows too short for the interior).
            let edge = |x: usize| {
                let t = |k: isize| row[mirror(x as isize + k, w)];
                (t(-2) + t(2)) * 0.0625 + (t(-1) + t(1)) * 0.25 + t(0) * 0.375
            };
            let interior_end = if last >= 1 { last + 1 } else { 0 };
            out[0] = edge(0);
            for (ox, o) in out.iter_mut().enumerate().skip(interior_end.max(1)) {
                *o = edge(2 * ox);
            }
        }
        FloatImage {
            width: ow,
            height: oh,
            data,
        }
    }
}

impl FloatImage {
    /// The image blurred by a Gaussian of standard deviation `sigma_px` (separable, taps
    /// out to 3σ, mirrored border); a copy when `sigma_px` is not positive.
    pub fn gaussian_blur(&self, sigma_px: f32) -> FloatImage {
        let Some(taps) = gaussian_taps(sigma_px) else {
            return self.clone();
        };
        let radius = (taps.len() / 2) as isize;
        let (w, h) = (self.width, self.height);
        // Horizontal pass into `rows`, then the vertical pass over whole rows. Both add
        // the taps in one order, from 0, so every pixel's sum is the same expression;
        // in the interior the horizontal pass adds each tap to a run of pixels at once
        // (contiguous, so it vectorises), and only the border pixels mirror.
        let r = radius as usize;
        let mut rows = vec![0.0f32; w * h];
        for y in 0..h {
            let src = &self.data[y * w..(y + 1) * w];
            let dst = &mut rows[y * w..(y + 1) * w];
            let interior = if w > 2 * r { r..w - r } else { 0..0 };
            if !interior.is_empty() {
                for (k, t) in taps.iter().enumerate() {
                    let shifted = &src[interior.start + k - r..interior.end + k - r];
                    for (d, &v) in dst[interior.clone()].iter_mut().zip(shifted) {
                        *d += t * v;
                    }
                }
            }
            for x in (0..interior.start).chain(interior.end..w) {
                let mut acc = 0.0;
                for (k, t) in taps.iter().enumerate() {
                    acc += t * src[mirror(x as isize + k as isize - radius, w)];
                }
                dst[x] = acc;
            }
        }
        let mut data = vec![0.0f32; w * h];
        for y in 0..h {
            let out = &mut data[y * w..(y + 1) * w];
            for (k, t) in taps.iter().enumerate() {
                let yy = mirror(y as isize + k as isize - radius, h);
                for (o, &v) in out.iter_mut().zip(&rows[yy * w..(yy + 1) * w]) {
                    *o += t * v;
                }
            }
        }
        FloatImage {
            width: w,
            height: h,
            data,
        }
    }
}

/// The normalised taps of a Gaussian of standard deviation `sigma_px`, out to 3σ (at most
/// 64 each side); `None` when `sigma_px` is not positive.
fn gaussian_taps(sigma_px: f32) -> Option<Vec<f32>> {
    if sigma_px.is_nan() || sigma_px <= 0.0 {
        return None;
    }
    let radius = (3.0 * sigma_px).ceil().min(64.0) as isize;
    let taps: Vec<f32> = (-radius..=radius)
        .map(|i| (-((i * i) as f32) / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let total: f32 = taps.iter().sum();
    Some(taps.iter().map(|t| t / total).collect())
}

/// How much [`FloatImage::gaussian_blur`] by `sigma_px` scales the standard deviation of
/// pixel-independent noise: √(Σ of the 2-D kernel's squared taps), which for a separable
/// kernel is the 1-D taps' Σ t². 1 for no blur.
pub fn gaussian_noise_gain(sigma_px: f32) -> f32 {
    gaussian_taps(sigma_px).map_or(1.0, |taps| taps.iter().map(|t| t * t).sum())
}

/// Reflects index `i` into `0..n` (…, 2, 1, 0, 1, 2, …, n−1, n−2, …).
fn mirror(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let n = n as isize;
    let mut i = i;
    while i < 0 || i >= n {
        i = if i < 0 { -i } else { 2 * (n - 1) - i };
    }
    i as usize
}

/// A Gaussian pyramid: level 0 is the image itself, each further level is the previous one
/// blurred and halved ([`FloatImage::downsample`]). The coarse-to-fine tracker of §III
/// starts at the coarsest level.
#[derive(Clone, Debug, PartialEq)]
pub struct Pyramid {
    levels: Vec<FloatImage>,
    /// Level 0 smoothed by [`Pyramid::TRACKING_SMOOTHING_SIGMA_PX`]: where the tracker
    /// finds the finest displacement ([`Pyramid::tracking_level`]).
    smoothed_base: FloatImage,
}

impl Pyramid {
    /// The smallest side a level may have; coarser levels would hold no usable window.
    pub const MIN_LEVEL_SIDE: usize = 4;

    /// Standard deviation of the Gaussian that smooths level 0 before the tracker
    /// searches it, pixels. Birchfield's KLT (the tracker the paper used, §III) smooths
    /// every image before tracking by 0.1 × the window side, 0.7 px for its 7×7 window.
    /// Without it the sum of squared differences of a 7×7 window on a real photograph has
    /// its minimum up to a pixel from the true position wherever the window's texture is
    /// nearly one-dimensional: the camera's sampling aliases the finest texture
    /// differently at every subpixel phase, and that aliasing, not the image's
    /// structure, then places the minimum along the edge. Smoothed, the tracker ends
    /// within 0.5 px of the truth on about 7 % more of the real-photograph fixtures'
    /// features and drops far fewer correct tracks for their residue
    /// (`nav/tests/klt_photos.rs`, `cargo run -p qualnav --example klt_photos`).
    pub const TRACKING_SMOOTHING_SIGMA_PX: f32 = 0.7;

    /// Builds up to `levels` levels (at least 1; level 0 = full size). Halving stops early
    /// once a side would drop below [`Pyramid::MIN_LEVEL_SIDE`], so [`Pyramid::levels`] may
    /// be smaller than asked for tiny images (e.g. a 25×25 patch).
    pub fn new(image: &GrayImage, levels: usize) -> Pyramid {
        Self::from_float(FloatImage::from_gray(image), levels)
    }

    /// As [`Pyramid::new`], from a float image.
    pub fn from_float(base: FloatImage, levels: usize) -> Pyramid {
        // Halving stops long before 64 levels; the clamp keeps absurd requests cheap.
        let mut all = Vec::with_capacity(levels.clamp(1, 64));
        let smoothed_base = base.gaussian_blur(Self::TRACKING_SMOOTHING_SIGMA_PX);
        all.push(base);
        while all.len() < levels {
            let last = &all[all.len() - 1];
            if last.width().div_ceil(2) < Self::MIN_LEVEL_SIDE
                || last.height().div_ceil(2) < Self::MIN_LEVEL_SIDE
            {
                break;
            }
            let next = last.downsample();
            all.push(next);
        }
        Pyramid {
            levels: all,
            smoothed_base,
        }
    }

    /// Number of levels actually built (≥ 1).
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Level `i` (0 = full size). Panics if `i >= self.levels()`.
    pub fn level(&self, i: usize) -> &FloatImage {
        &self.levels[i]
    }

    /// How the smoothing of [`Pyramid::tracking_level`] 0 scales pixel noise (about
    /// 0.41): the tracker's absolute residue limit, set in the unsmoothed images' gray
    /// levels, is scaled by it. Computed once per process (the tracker asks per feature).
    pub fn tracking_noise_gain(&self) -> f32 {
        static GAIN: std::sync::OnceLock<f32> = std::sync::OnceLock::new();
        *GAIN.get_or_init(|| gaussian_noise_gain(Self::TRACKING_SMOOTHING_SIGMA_PX))
    }

    /// Level `i` as the tracker reads it: level 0 smoothed by
    /// [`Pyramid::TRACKING_SMOOTHING_SIGMA_PX`], the coarser levels as they are (their
    /// binomial blur already smooths them). Panics if `i >= self.levels()`.
    pub fn tracking_level(&self, i: usize) -> &FloatImage {
        if i == 0 {
            &self.smoothed_base
        } else {
            &self.levels[i]
        }
    }
}

#[cfg(test)]
mod tests;
