//! View-frustum culling of the static world, in chunks of consecutive triangles.
//!
//! The static world is one vertex buffer. Drawing all of it every pass costs twice on a
//! software rasteriser (Mesa's llvmpipe/lavapipe, where this simulator mostly runs):
//! every vertex is shaded and binned, visible or not, and a draw that holds one vertex
//! outside the view volume (always so with ground and buildings around the camera) goes
//! through the rasteriser's clipping path for *all* its triangles, whose cost grows with
//! the square of the draw's length (it resets every vertex of the draw each time its
//! small output buffer fills). So the world is cut into chunks with bounding boxes; per
//! pass, chunks wholly outside the view are skipped, chunks wholly inside are drawn in
//! long runs, and chunks that cross the view's boundary in short runs.
//!
//! Culling only leaves out triangles that could put no fragment on the target, and the
//! triangles that are drawn keep their order, so the image is the one drawing everything
//! gives, bit for bit.

use std::ops::Range;

use super::geometry::Vertex;
use super::math::{add, sub};

/// Vertices per chunk (a whole number of triangles).
pub const CHUNK_VERTICES: usize = 96;
/// The longest run of boundary-crossing chunks drawn as one draw call, vertices.
pub const MAX_CROSSING_RUN: u32 = 2 * CHUNK_VERTICES as u32;

/// Consecutive triangles and their axis-aligned bounding box, world metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Chunk {
    pub vertices: Range<u32>,
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

/// Chunks of `CHUNK_VERTICES` over `vertices[range]` (the last one may be shorter).
pub fn chunks(vertices: &[Vertex], range: Range<usize>) -> Vec<Chunk> {
    let mut out = Vec::new();
    let mut start = range.start;
    while start < range.end {
        let end = (start + CHUNK_VERTICES).min(range.end);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &vertices[start..end] {
            // A fluttering leaf may stand anywhere within its reach of its place.
            let reach = v.flutter_reach();
            for k in 0..3 {
                lo[k] = lo[k].min(v.position[k] as f64 - reach[k]);
                hi[k] = hi[k].max(v.position[k] as f64 + reach[k]);
            }
        }
        out.push(Chunk {
            vertices: start as u32..end as u32,
            lo,
            hi,
        });
        start = end;
    }
    out
}

/// Where a box lies against a view volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Wholly outside one of the volume's planes: nothing of it can be seen.
    Outside,
    /// Wholly inside every plane: no triangle of it needs clipping.
    Inside,
    /// Anything else.
    Crossing,
}

/// Classifies the box `lo..hi` against the view volume of `clip_from_world` (row-major;
/// wgpu's clip volume −w ≤ x, y ≤ w, 0 ≤ z ≤ w). Conservative: a margin of a few
/// millionths of the box's scale keeps f32 rounding on the GPU from ever making a
/// culled box visible or an "inside" box need clipping.
pub fn classify(clip_from_world: &[[f64; 4]; 4], lo: [f64; 3], hi: [f64; 3]) -> Side {
    let [rx, ry, rz, rw] = clip_from_world;
    let planes = [
        add(*rw, *rx),
        sub(*rw, *rx),
        add(*rw, *ry),
        sub(*rw, *ry),
        *rz,
        sub(*rw, *rz),
    ];
    let mut inside = true;
    for p in planes {
        let (mut min, mut max, mut scale) = (p[3], p[3], p[3].abs());
        for k in 0..3 {
            let (a, b) = (p[k] * lo[k], p[k] * hi[k]);
            min += a.min(b);
            max += a.max(b);
            scale += a.abs().max(b.abs());
        }
        let margin = 1e-5 * scale;
        if max < -margin {
            return Side::Outside;
        }
        if min <= margin {
            inside = false;
        }
    }
    if inside { Side::Inside } else { Side::Crossing }
}

/// The vertex ranges to draw, in order, for the view `clip_from_world`: consecutive
/// chunks of the same side merged, crossing runs no longer than `MAX_CROSSING_RUN`.
pub fn draw_ranges(chunks: &[Chunk], clip_from_world: &[[f64; 4]; 4], out: &mut Vec<Range<u32>>) {
    out.clear();
    let mut run: Option<(Range<u32>, Side)> = None;
    for c in chunks {
        let side = classify(clip_from_world, c.lo, c.hi);
        if side == Side::Outside {
            if let Some((r, _)) = run.take() {
                out.push(r);
            }
            continue;
        }
        match &mut run {
            Some((r, s))
                if *s == side
                    && r.end == c.vertices.start
                    && (side == Side::Inside || c.vertices.end - r.start <= MAX_CROSSING_RUN) =>
            {
                r.end = c.vertices.end;
            }
            _ => {
                if let Some((r, _)) = run.replace((c.vertices.clone(), side)) {
                    out.push(r);
                }
            }
        }
    }
    if let Some((r, _)) = run {
        out.push(r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera at the origin looking along +x (world z up), 90° fields, near 1, far 100.
    fn view() -> [[f64; 4]; 4] {
        // clip x = -world y, clip y = world z, w = world x, z = (x - 1) * 100/99 / ...:
        // depth 0 at x = 1 and 1 at x = 100 for the z ≤ w plane.
        let (n, f) = (1.0, 100.0);
        let a = f / (f - n);
        [
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [a, 0.0, 0.0, -a * n],
            [1.0, 0.0, 0.0, 0.0],
        ]
    }

    #[test]
    fn boxes_are_classified_against_every_plane() {
        let m = view();
        assert_eq!(
            classify(&m, [9.0, -1.0, -1.0], [11.0, 1.0, 1.0]),
            Side::Inside
        );
        // Behind the camera, beyond the far plane, off to each side.
        assert_eq!(
            classify(&m, [-5.0, -1.0, -1.0], [-2.0, 1.0, 1.0]),
            Side::Outside
        );
        assert_eq!(
            classify(&m, [150.0, -1.0, -1.0], [160.0, 1.0, 1.0]),
            Side::Outside
        );
        assert_eq!(
            classify(&m, [10.0, 11.5, -1.0], [11.0, 12.0, 1.0]),
            Side::Outside
        );
        assert_eq!(
            classify(&m, [10.0, -1.0, 11.5], [11.0, 1.0, 12.0]),
            Side::Outside
        );
        // Straddling the near plane, a side plane, the far plane.
        assert_eq!(
            classify(&m, [0.5, -0.1, -0.1], [2.0, 0.1, 0.1]),
            Side::Crossing
        );
        assert_eq!(
            classify(&m, [10.0, 9.0, -1.0], [11.0, 12.0, 1.0]),
            Side::Crossing
        );
        assert_eq!(
            classify(&m, [90.0, -1.0, -1.0], [110.0, 1.0, 1.0]),
            Side::Crossing
        );
        // A ground plane under and around the camera.
        assert_eq!(
            classify(&m, [-200.0, -200.0, -0.5], [200.0, 200.0, -0.5]),
            Side::Crossing
        );
    }

    #[test]
    fn runs_merge_like_chunks_and_skip_unseen_ones() {
        let chunk = |i: u32, x: f64| Chunk {
            vertices: 96 * i..96 * (i + 1),
            lo: [x, -0.5, -0.5],
            hi: [x + 1.0, 0.5, 0.5],
        };
        // inside, inside, outside, inside, crossing ×3, inside
        let cs = [
            chunk(0, 10.0),
            chunk(1, 12.0),
            chunk(2, -10.0),
            chunk(3, 20.0),
            chunk(4, 0.5),
            chunk(5, 0.5),
            chunk(6, 0.5),
            chunk(7, 30.0),
        ];
        let mut out = Vec::new();
        draw_ranges(&cs, &view(), &mut out);
        assert_eq!(out, vec![0..192, 288..384, 384..576, 576..672, 672..768]);
    }
}
