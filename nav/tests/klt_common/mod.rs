//! Test frames for the KLT tests: a continuous multi-scale value-noise texture sampled at
//! warped coordinates with area (box) sampling, so a shifted frame is the exact image of a
//! shifted scene — no interpolation step that could favour the tracker's own bilinear
//! interpolation. Shared by `nav/tests/klt_*.rs`, `nav/benches/klt.rs` and the CLI tests.
#![allow(dead_code)] // each test binary uses a different part

use qualnav::image::GrayImage;
use qualnav::klt::Point;

/// A continuous texture: octaves of value noise (random values on lattices of spacing
/// 48, 24, 12, 6 and 3 px, quintic-smoothstep interpolation, so C² continuous), mean 128.
#[derive(Clone, Copy, Debug)]
pub struct Texture {
    pub seed: u64,
}

const OCTAVES: [(f32, f32); 5] = [
    (48.0, 1.0),
    (24.0, 0.8),
    (12.0, 0.65),
    (6.0, 0.5),
    (3.0, 0.35),
];

fn hash(mut x: u64) -> u64 {
    // splitmix64 finaliser
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

fn lattice(seed: u64, octave: u64, ix: i64, iy: i64) -> f32 {
    let h = hash(seed ^ hash(octave ^ hash((ix as u64) ^ hash(iy as u64))));
    // uniform in [−1, 1)
    (h >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

impl Texture {
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    /// Intensity (roughly 128 ± 3σ with σ ≈ 35) at texture coordinates (u, v).
    pub fn value(&self, u: f32, v: f32) -> f32 {
        let mut sum = 0.0;
        for (k, &(spacing, amp)) in OCTAVES.iter().enumerate() {
            let (x, y) = (u / spacing, v / spacing);
            let (fx, fy) = (x.floor(), y.floor());
            let (tx, ty) = (fade(x - fx), fade(y - fy));
            let (ix, iy) = (fx as i64, fy as i64);
            let o = k as u64;
            let a = lattice(self.seed, o, ix, iy);
            let b = lattice(self.seed, o, ix + 1, iy);
            let c = lattice(self.seed, o, ix, iy + 1);
            let d = lattice(self.seed, o, ix + 1, iy + 1);
            let top = a + (b - a) * tx;
            let bottom = c + (d - c) * tx;
            sum += amp * (top + (bottom - top) * ty);
        }
        128.0 + 70.0 * sum
    }

    /// A `width × height` float frame whose pixel (x, y) is the mean of the texture over
    /// the pixel's square, mapped through `texture_from_image` (area sampling with 3×3
    /// sub-samples; exact in spirit for the affine warps the tests use).
    pub fn render_f32(
        &self,
        width: usize,
        height: usize,
        texture_from_image: impl Fn(f32, f32) -> (f32, f32),
    ) -> Vec<f32> {
        const SS: usize = 3;
        let mut out = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                let mut acc = 0.0;
                for sy in 0..SS {
                    for sx in 0..SS {
                        let px = x as f32 + (sx as f32 + 0.5) / SS as f32 - 0.5;
                        let py = y as f32 + (sy as f32 + 0.5) / SS as f32 - 0.5;
                        let (u, v) = texture_from_image(px, py);
                        acc += self.value(u, v);
                    }
                }
                out.push(acc / (SS * SS) as f32);
            }
        }
        out
    }

    /// As [`Texture::render_f32`], then `gain · value + bias`, rounded and clipped to 0..255.
    pub fn render(
        &self,
        width: usize,
        height: usize,
        gain: f32,
        bias: f32,
        texture_from_image: impl Fn(f32, f32) -> (f32, f32),
    ) -> GrayImage {
        let v = self.render_f32(width, height, texture_from_image);
        let pixels = v
            .iter()
            .map(|&p| (gain * p + bias).round().clamp(0.0, 255.0) as u8)
            .collect();
        GrayImage::new(width, height, pixels).expect("size matches")
    }
}

/// An affine warp of the image plane about `centre`: p ↦ A (p − c) + c + t, with A a
/// rotation by `angle_deg` (counter-clockwise on screen is negative in y-down images; the
/// sign does not matter to the tests) times `scale`.
#[derive(Clone, Copy, Debug)]
pub struct Warp {
    pub centre: Point,
    pub angle_deg: f32,
    pub scale: f32,
    pub shift: Point,
}

impl Warp {
    pub fn translation(dx: f32, dy: f32) -> Self {
        Self {
            centre: Point::new(0.0, 0.0),
            angle_deg: 0.0,
            scale: 1.0,
            shift: Point::new(dx, dy),
        }
    }

    /// Where the scene point seen at `p` in the first frame appears in the warped frame.
    pub fn apply(&self, p: Point) -> Point {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (x, y) = (p.x - self.centre.x, p.y - self.centre.y);
        Point::new(
            self.scale * (c * x - s * y) + self.centre.x + self.shift.x,
            self.scale * (s * x + c * y) + self.centre.y + self.shift.y,
        )
    }

    /// The inverse map, warped frame → first frame (= texture coordinates).
    pub fn invert(&self, q: Point) -> Point {
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        let (x, y) = (
            (q.x - self.centre.x - self.shift.x) / self.scale,
            (q.y - self.centre.y - self.shift.y) / self.scale,
        );
        Point::new(
            c * x + s * y + self.centre.x,
            -s * x + c * y + self.centre.y,
        )
    }
}

/// A tiny deterministic generator for test parameters (xorshift64*).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(hash(seed) | 1)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// The p-quantile (0..=1) of `values` (sorted copy, nearest rank); NaN when empty.
pub fn quantile(values: &[f32], q: f32) -> f32 {
    if values.is_empty() {
        return f32::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let rank = ((q * v.len() as f32).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}
