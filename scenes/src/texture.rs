//! Procedural textures, by name and seed, generated deterministically; and image files.
//!
//! A world must look like its place at 320×240 with as much texture as the place has
//! (paper §V: the tracker lives on real texture; bare walls starve it).

use serde::Deserialize;

/// The procedural textures a material may name (`texture = "bricks"`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Hash)]
#[serde(rename_all = "kebab-case")]
pub enum TextureName {
    /// Uniform white (the tint gives the colour): bare walls, test targets.
    Plain,
    /// Value noise at several scales (fractal), gray around mid level.
    Noise,
    /// Brick courses with mortar joints.
    Bricks,
    /// Wooden planks with grain.
    Planks,
    /// Painted wall, faint roller texture, with posters/notices.
    PaintedWall,
    /// Bare paint: the painted wall's roller texture alone (a hallway's walls, whose
    /// notices and doors are objects of their own).
    Paint,
    /// Asphalt aggregate with painted parking-bay markings.
    Asphalt,
    /// Grass blades at several scales.
    Grass,
    /// Gravel stones.
    Gravel,
    /// Leaves and gaps (tree crowns, hedges).
    Foliage,
    /// Glossy-looking car paint with a window band and panel lines.
    CarPaint,
    /// Concrete with stains and form lines.
    Concrete,
    /// Black left half, white right half (a geometric target for tests and calibration).
    Edge,
    /// Checkerboard 8×8 (calibration-style target).
    Checker,
}

impl TextureName {
    /// Every texture name, for listings.
    pub const ALL: [TextureName; 14] = [
        TextureName::Plain,
        TextureName::Noise,
        TextureName::Bricks,
        TextureName::Planks,
        TextureName::PaintedWall,
        TextureName::Paint,
        TextureName::Asphalt,
        TextureName::Grass,
        TextureName::Gravel,
        TextureName::Foliage,
        TextureName::CarPaint,
        TextureName::Concrete,
        TextureName::Edge,
        TextureName::Checker,
    ];
}

/// Side of every generated texture, texels (textures repeat, so they are tileable).
pub const TEXTURE_SIZE: usize = 256;

/// An RGBA8 texture in sRGB encoding, row-major, `size × size`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Texture {
    pub size: usize,
    pub rgba: Vec<[u8; 4]>,
}

/// Why an image texture could not be made.
#[derive(Debug, thiserror::Error)]
#[error("cannot read texture image {path}: {source}")]
pub struct TextureError {
    pub path: String,
    pub source: image::ImageError,
}

/// Reads a PNG/JPEG and resamples it to the common texture size.
pub fn load_image(path: &std::path::Path) -> Result<Texture, TextureError> {
    let img = image::open(path).map_err(|source| TextureError {
        path: path.display().to_string(),
        source,
    })?;
    let n = TEXTURE_SIZE as u32;
    let img = img
        .resize_exact(n, n, image::imageops::FilterType::Triangle)
        .to_rgba8();
    let rgba = img.pixels().map(|p| p.0).collect();
    Ok(Texture {
        size: TEXTURE_SIZE,
        rgba,
    })
}

/// A 32-bit integer hash (lowbias32) of lattice coordinates and a seed.
fn hash(x: i64, y: i64, seed: u64) -> u32 {
    let mut h = (x as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(seed.wrapping_mul(0x1656_67B1_9E37_79F9));
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    h as u32
}

/// Hash to 0..1.
fn unit(x: i64, y: i64, seed: u64) -> f64 {
    hash(x, y, seed) as f64 / u32::MAX as f64
}

/// Faint roller texture: little for the tracker, as on a real painted wall.
fn roller_paint(u: f64, v: f64, seed: u64) -> [f64; 3] {
    let g = 0.82 + 0.03 * fbm(u, v, 16, 4, seed);
    [g, g * 0.99, g * 0.95]
}

/// Tileable value noise with `period` lattice cells across the unit square, 0..1
/// (smoothstep-interpolated hashes of the lattice corners; the renderer bakes its cloud
/// field from it too).
pub fn value_noise(u: f64, v: f64, period: i64, seed: u64) -> f64 {
    let (x, y) = (u * period as f64, v * period as f64);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let at = |i: i64, j: i64| unit(i.rem_euclid(period), j.rem_euclid(period), seed);
    let (i, j) = (x0 as i64, y0 as i64);
    let a = at(i, j) + (at(i + 1, j) - at(i, j)) * sx;
    let b = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * sx;
    a + (b - a) * sy
}

/// Fractal noise: octaves from `period` doubling, amplitude halving; 0..1.
fn fbm(u: f64, v: f64, period: i64, octaves: u32, seed: u64) -> f64 {
    let (mut sum, mut amp, mut norm, mut p) = (0.0, 1.0, 0.0, period);
    for o in 0..octaves {
        sum += amp * value_noise(u, v, p, seed.wrapping_add(o as u64 * 7919));
        norm += amp;
        amp *= 0.5;
        p *= 2;
    }
    sum / norm
}

/// Cell (Worley-like) noise: distance to the nearest and the id of the nearest feature
/// point, `period` cells across, tileable.
fn cells(u: f64, v: f64, period: i64, seed: u64) -> (f64, f64, u32) {
    let (x, y) = (u * period as f64, v * period as f64);
    let (cx, cy) = (x.floor() as i64, y.floor() as i64);
    let (mut d1, mut d2, mut id) = (f64::MAX, f64::MAX, 0);
    for j in -1..=1 {
        for i in -1..=1 {
            let (gx, gy) = ((cx + i).rem_euclid(period), (cy + j).rem_euclid(period));
            let px = (cx + i) as f64 + unit(gx, gy, seed);
            let py = (cy + j) as f64 + unit(gx, gy, seed ^ 0xABCD);
            let d = (px - x).hypot(py - y);
            if d < d1 {
                d2 = d1;
                d1 = d;
                id = hash(gx, gy, seed ^ 0x55);
            } else if d < d2 {
                d2 = d;
            }
        }
    }
    (d1, d2, id)
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Generates a procedural texture; the same name and seed give the same texels.
pub fn generate(name: TextureName, seed: u64) -> Texture {
    let n = TEXTURE_SIZE;
    let mut rgba = Vec::with_capacity(n * n);
    for y in 0..n {
        for x in 0..n {
            // Texel centres in 0..1; v grows downwards (top of a wall is v = 0).
            let (u, v) = ((x as f64 + 0.5) / n as f64, (y as f64 + 0.5) / n as f64);
            let c = texel(name, seed, u, v);
            let q = |c: f64| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
            rgba.push([q(c[0]), q(c[1]), q(c[2]), 255]);
        }
    }
    Texture { size: n, rgba }
}

/// The colour (sRGB-encoded, 0..1) of texture `name` at `(u, v)`.
fn texel(name: TextureName, seed: u64, u: f64, v: f64) -> [f64; 3] {
    use TextureName as T;
    match name {
        T::Plain => [1.0, 1.0, 1.0],
        T::Edge => {
            if u < 0.5 {
                [0.0; 3]
            } else {
                [1.0; 3]
            }
        }
        T::Checker => {
            let (i, j) = ((u * 8.0) as i64, (v * 8.0) as i64);
            if (i + j) % 2 == 0 {
                [0.05; 3]
            } else {
                [0.95; 3]
            }
        }
        T::Noise => {
            let g = 0.2 + 0.65 * fbm(u, v, 4, 6, seed);
            [g, g, g]
        }
        T::Bricks => {
            let rows = 16.0;
            let cols = 4.0;
            let row = (v * rows).floor();
            let shift = if row as i64 % 2 == 0 { 0.0 } else { 0.5 };
            let col = (u * cols + shift).floor();
            let (fu, fv) = ((u * cols + shift).fract(), (v * rows).fract());
            let mortar = fu < 0.04 || fv < 0.12;
            let grain = fbm(u, v, 32, 3, seed ^ 3);
            if mortar {
                let g = 0.62 + 0.15 * grain;
                [g, g * 0.98, g * 0.94]
            } else {
                let k = unit(col as i64 % cols as i64, row as i64, seed);
                let base = mix([0.55, 0.22, 0.15], [0.72, 0.38, 0.26], k);
                scale(base, 0.75 + 0.4 * grain)
            }
        }
        T::Planks => {
            let planks = 6.0;
            let p = (u * planks).floor();
            let fu = (u * planks).fract();
            let k = unit(p as i64, 0, seed);
            let warp = fbm(u, v, 4, 3, seed ^ 9);
            let grain = ((fu * 14.0 + warp * 6.0 + k * 10.0) * std::f64::consts::TAU).sin();
            let base = mix([0.45, 0.3, 0.17], [0.68, 0.5, 0.3], k);
            let mut c = scale(base, 0.85 + 0.12 * grain + 0.1 * fbm(u, v, 64, 2, seed));
            // Butt joints at a random height per plank, and the gaps between planks.
            let joint = unit(p as i64, 1, seed);
            if fu < 0.03 || (v - joint).abs() < 0.006 {
                c = scale(c, 0.35);
            }
            c
        }
        T::Paint => roller_paint(u, v, seed),
        T::PaintedWall => {
            let mut c = roller_paint(u, v, seed);
            // Two posters with blocky print, placed by the seed.
            for k in 0..2u64 {
                let cx = 0.2 + 0.6 * unit(k as i64, 10, seed);
                let cy = 0.35 + 0.3 * unit(k as i64, 11, seed);
                let (hw, hh) = (0.08 + 0.05 * unit(k as i64, 12, seed), 0.12);
                if (u - cx).abs() < hw && (v - cy).abs() < hh {
                    let paper = mix([0.9, 0.85, 0.6], [0.3, 0.5, 0.8], unit(k as i64, 13, seed));
                    let (lu, lv) = ((u - cx + hw) / (2.0 * hw), (v - cy + hh) / (2.0 * hh));
                    // Title band, then lines of "text" blocks.
                    let line = (lv * 12.0).floor() as i64;
                    let word = (lu * 9.0).floor() as i64;
                    let ink = if lv < 0.25 {
                        (lv * 12.0).fract() < 0.8 && unit(word, 99, seed + k) > 0.3
                    } else {
                        (lv * 12.0).fract() < 0.45 && unit(word, line, seed + k) > 0.35
                    };
                    c = if ink { scale(paper, 0.25) } else { paper };
                }
            }
            c
        }
        T::Asphalt => {
            let fine = fbm(u, v, 64, 2, seed);
            let stains = fbm(u, v, 3, 3, seed ^ 5);
            let g = 0.2 + 0.12 * fine + 0.08 * stains;
            let speck = if unit((u * 512.0) as i64, (v * 512.0) as i64, seed) > 0.97 {
                0.15
            } else {
                0.0
            };
            // Parking-bay lines along the texture's left edge and across its top.
            let paint = u < 0.035 || (v < 0.03 && u < 0.5);
            if paint {
                let wear = 0.75 + 0.2 * fine;
                [wear, wear, wear * 0.95]
            } else {
                [g + speck, g + speck, g * 1.02 + speck]
            }
        }
        T::Grass => {
            let blades = fbm(u * 1.0, v, 64, 2, seed);
            let patches = fbm(u, v, 4, 3, seed ^ 1);
            let streak = value_noise(u * 0.25, v, 128, seed ^ 2);
            let k = 0.55 * blades + 0.25 * patches + 0.2 * streak;
            mix([0.12, 0.28, 0.06], [0.42, 0.6, 0.2], k)
        }
        T::Gravel => {
            let (d1, d2, id) = cells(u, v, 24, seed);
            let stone = 0.4 + 0.45 * (id as f64 / u32::MAX as f64);
            let edge = ((d2 - d1) * 6.0).clamp(0.0, 1.0);
            let g = stone * (0.35 + 0.65 * edge) * (0.85 + 0.15 * fbm(u, v, 64, 1, seed));
            [g, g * 0.97, g * 0.92]
        }
        T::Foliage => {
            let (d1, _d2, id) = cells(u, v, 20, seed);
            let leaf = (1.0 - d1 * 1.6).clamp(0.0, 1.0);
            let clump = fbm(u, v, 4, 3, seed ^ 4);
            let k = id as f64 / u32::MAX as f64;
            let lit = leaf * (0.5 + 0.5 * clump);
            let gap = if clump < 0.35 { 0.3 } else { 1.0 };
            scale(
                mix([0.05, 0.16, 0.04], [0.3, 0.5, 0.15], 0.4 * k + 0.6 * lit),
                gap,
            )
        }
        T::CarPaint => {
            // Side of a car: body colour (the tint), a window band, a wheel-arch shadow
            // line and a door seam.
            let shine = 0.9 + 0.1 * (1.0 - (v - 0.55).abs() * 2.0);
            if (0.08..0.4).contains(&v) && (0.12..0.88).contains(&u) {
                let g = 0.12 + 0.1 * fbm(u, v, 8, 2, seed);
                [g, g * 1.05, g * 1.15]
            } else if (u - 0.5).abs() < 0.004 && v > 0.4 || (v - 0.45).abs() < 0.006 {
                [0.25, 0.25, 0.25]
            } else if v > 0.85 {
                [0.1, 0.1, 0.1]
            } else {
                [shine, shine, shine]
            }
        }
        T::Concrete => {
            let g = 0.55 + 0.15 * fbm(u, v, 8, 5, seed) - 0.1 * fbm(u, v, 2, 2, seed ^ 8);
            let form = if (v * 4.0).fract() < 0.01 { 0.8 } else { 1.0 };
            let pore = if unit((u * 256.0) as i64, (v * 256.0) as i64, seed) > 0.985 {
                0.6
            } else {
                1.0
            };
            scale([g, g, g * 0.97], form * pore)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_deterministic_and_seed_dependent() {
        for name in TextureName::ALL {
            assert_eq!(generate(name, 7), generate(name, 7), "{name:?}");
        }
        assert_ne!(
            generate(TextureName::Bricks, 1),
            generate(TextureName::Bricks, 2)
        );
    }

    #[test]
    fn bare_paint_is_the_painted_wall_without_its_posters() {
        let range = |t: &Texture| {
            let g = t.rgba.iter().map(|p| p[1]);
            g.clone().max().unwrap() - g.min().unwrap()
        };
        for seed in 0..4 {
            let paint = generate(TextureName::Paint, seed);
            let wall = generate(TextureName::PaintedWall, seed);
            // The posters' ink spans most of the gray scale; bare paint a few levels.
            assert!(range(&wall) > 100, "seed {seed}: {}", range(&wall));
            assert!(range(&paint) < 16, "seed {seed}: {}", range(&paint));
            // Outside the posters the two are the same paint.
            let same = paint
                .rgba
                .iter()
                .zip(&wall.rgba)
                .filter(|(a, b)| a == b)
                .count();
            assert!(same * 2 > paint.rgba.len(), "seed {seed}: {same}");
            assert!(same < paint.rgba.len(), "seed {seed}: no posters");
        }
    }

    #[test]
    fn bare_wall_has_less_texture_than_bricks() {
        let contrast = |t: &Texture| {
            let g: Vec<f64> = t.rgba.iter().map(|p| p[1] as f64).collect();
            let m = g.iter().sum::<f64>() / g.len() as f64;
            g.iter().map(|x| (x - m).powi(2)).sum::<f64>() / g.len() as f64
        };
        // The top band of the painted wall (above the posters) against the same band
        // of bricks: a bare wall must starve the tracker as a real one does.
        let band = |t: &Texture| Texture {
            size: t.size,
            rgba: t.rgba[..t.size * t.size / 8].to_vec(),
        };
        let wall = band(&generate(TextureName::PaintedWall, 0));
        let bricks = band(&generate(TextureName::Bricks, 0));
        assert!(contrast(&wall) * 20.0 < contrast(&bricks));
    }
}
