//! The painter: emits one material's triangles (quads, boxes, cylinders, leaf cards)
//! into a vertex list, in an object's local frame, and moves them into the world.

use qualnav_scenes::{Pose, Wind};

use super::geometry::Vertex;
use super::math::{add, cross, norm, scale, sub, unit_normal};

/// A mesh builder for one material.
pub(super) struct Painter<'a> {
    pub out: &'a mut Vec<Vertex>,
    pub tint: [f32; 3],
    pub layer: u32,
    pub tile: Option<[f64; 2]>,
}

impl Painter<'_> {
    /// Texture coordinates for surface coordinates `(s, t)` metres on a face of size
    /// `(w, h)`: repeats every `tile_m`, or the whole face once.
    pub fn uv(&self, s: f64, t: f64, w: f64, h: f64) -> [f32; 2] {
        match self.tile {
            Some([tu, tv]) => [(s / tu) as f32, (t / tv) as f32],
            None => [(s / w) as f32, (t / h) as f32],
        }
    }

    pub fn vertex(&mut self, p: [f64; 3], n: [f64; 3], uv: [f32; 2]) {
        self.out.push(Vertex {
            position: [p[0] as f32, p[1] as f32, p[2] as f32],
            normal: [n[0] as f32, n[1] as f32, n[2] as f32],
            uv,
            tint: self.tint,
            layer: self.layer,
            flutter: [0.0; 4],
            flutter_rate: 0.0,
        });
    }

    /// A planar quad with corners `o`, `o + a`, `o + a + b`, `o + b`; `u` along `a` and
    /// `v` along `b`, metres; normal `a × b`.
    pub fn quad(&mut self, o: [f64; 3], a: [f64; 3], b: [f64; 3]) {
        let (la, lb) = (norm(a), norm(b));
        let n = unit_normal(cross(a, b));
        let p = |i: f64, j: f64| add(o, add(scale(a, i), scale(b, j)));
        let c = [
            (p(0.0, 0.0), self.uv(0.0, 0.0, la, lb)),
            (p(1.0, 0.0), self.uv(la, 0.0, la, lb)),
            (p(1.0, 1.0), self.uv(la, lb, la, lb)),
            (p(0.0, 1.0), self.uv(0.0, lb, la, lb)),
        ];
        for k in [0, 1, 2, 0, 2, 3] {
            self.vertex(c[k].0, n, c[k].1);
        }
    }

    /// Turns the triangles emitted since `start` inside out: each is wound the other way
    /// round and its normals flipped, so it faces the other side. The renderer culls
    /// back faces, so every surface is wound counter-clockwise seen from the side it
    /// shows, with its normal towards that side.
    pub fn turn_over(&mut self, start: usize) {
        for t in self.out[start..].chunks_exact_mut(3) {
            t.swap(1, 2);
            for v in t.iter_mut() {
                v.normal = v.normal.map(|c| -c);
            }
        }
    }

    /// Makes the triangles emitted since `start` two-sided: adds a copy of each facing
    /// the other way (sheets such as billboards, and meshes whose winding is unknown).
    pub fn two_sided(&mut self, start: usize) {
        let end = self.out.len();
        self.out.extend_from_within(start..end);
        self.turn_over(end);
    }

    pub fn triangle(&mut self, p: [[f64; 3]; 3], uv: [[f32; 2]; 3]) {
        let n = unit_normal(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        for k in 0..3 {
            self.vertex(p[k], n, uv[k]);
        }
    }

    /// A leaf card (a lozenge) in world coordinates, one-sided: it faces the way its
    /// normal `along × across` points (out of its clump), brightness `shade`; in a
    /// `wind` the whole card flutters along its own direction (a rigid shift, so it
    /// keeps its shape and facing).
    pub fn leaf(&mut self, leaf: &qualnav_scenes::foliage::Leaf, wind: Option<&Wind>) {
        let start = self.out.len();
        let c = leaf.center_m;
        let (a, b) = (leaf.along_m, leaf.across_m);
        let (la, lb) = (2.0 * norm(a), 2.0 * norm(b));
        let corner = |i: f64, j: f64| add(c, add(scale(a, i), scale(b, j)));
        // Corners back, right, front, left of the card; texture across its extent.
        let p = [
            corner(-1.0, 0.0),
            corner(0.0, -1.0),
            corner(1.0, 0.0),
            corner(0.0, 1.0),
        ];
        let uv = [
            self.uv(0.0, lb / 2.0, la, lb),
            self.uv(la / 2.0, 0.0, la, lb),
            self.uv(la, lb / 2.0, la, lb),
            self.uv(la / 2.0, lb, la, lb),
        ];
        self.triangle([p[0], p[1], p[2]], [uv[0], uv[1], uv[2]]);
        self.triangle([p[0], p[2], p[3]], [uv[0], uv[2], uv[3]]);
        let (flutter, rate) = match wind {
            Some(w) if w.sway_m > 0.0 => {
                let fl = &leaf.flutter;
                let d = scale(fl.direction, w.sway_m);
                let rate = std::f64::consts::TAU / (w.period_s * fl.period_factor);
                (
                    [d[0] as f32, d[1] as f32, d[2] as f32, fl.phase as f32],
                    rate as f32,
                )
            }
            _ => ([0.0; 4], 0.0),
        };
        for v in &mut self.out[start..] {
            v.tint = v.tint.map(|t| t * leaf.shade);
            v.flutter = flutter;
            v.flutter_rate = rate;
        }
    }

    /// A closed box with its bottom-face centre at the origin, in local axes.
    pub fn cuboid(&mut self, size: [f64; 3]) {
        let [sx, sy, sz] = size;
        let (hx, hy) = (sx / 2.0, sy / 2.0);
        let start = self.out.len();
        // Sides: u along the bottom edge (counter-clockwise seen from outside), v from
        // the top edge downwards. These `a × b` point inwards: turned over below.
        self.quad([-hx, -hy, sz], [sx, 0.0, 0.0], [0.0, 0.0, -sz]); // -y face
        self.quad([hx, -hy, sz], [0.0, sy, 0.0], [0.0, 0.0, -sz]); // +x face
        self.quad([hx, hy, sz], [-sx, 0.0, 0.0], [0.0, 0.0, -sz]); // +y face
        self.quad([-hx, hy, sz], [0.0, -sy, 0.0], [0.0, 0.0, -sz]); // -x face
        self.quad([-hx, -hy, sz], [0.0, sy, 0.0], [sx, 0.0, 0.0]); // top
        self.quad([-hx, -hy, 0.0], [sx, 0.0, 0.0], [0.0, sy, 0.0]); // bottom
        self.turn_over(start);
    }

    /// An upright cylinder on the origin.
    pub fn cylinder(&mut self, radius: f64, height: f64) {
        // Enough segments that the silhouette reads as round at 320×240.
        let n = 20;
        let circ = std::f64::consts::TAU * radius;
        let at = |k: usize| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (a.cos() * radius, a.sin() * radius, a)
        };
        for k in 0..n {
            let (x0, y0, a0) = at(k);
            let (x1, y1, a1) = at(k + 1);
            let (n0, n1) = ([a0.cos(), a0.sin(), 0.0], [a1.cos(), a1.sin(), 0.0]);
            let (s0, s1) = (circ * k as f64 / n as f64, circ * (k + 1) as f64 / n as f64);
            let v = [
                ([x0, y0, height], n0, self.uv(s0, 0.0, circ, height)),
                ([x1, y1, height], n1, self.uv(s1, 0.0, circ, height)),
                ([x1, y1, 0.0], n1, self.uv(s1, height, circ, height)),
                ([x0, y0, 0.0], n0, self.uv(s0, height, circ, height)),
            ];
            for i in [0, 3, 2, 0, 2, 1] {
                self.vertex(v[i].0, v[i].1, v[i].2);
            }
            let d = 2.0 * radius;
            self.triangle(
                [[0.0, 0.0, height], [x0, y0, height], [x1, y1, height]],
                [
                    self.uv(radius, radius, d, d),
                    self.uv(x0 + radius, y0 + radius, d, d),
                    self.uv(x1 + radius, y1 + radius, d, d),
                ],
            );
            // Bottom cap, facing down: closes the solid.
            self.triangle(
                [[0.0, 0.0, 0.0], [x1, y1, 0.0], [x0, y0, 0.0]],
                [
                    self.uv(radius, radius, d, d),
                    self.uv(x1 + radius, y1 + radius, d, d),
                    self.uv(x0 + radius, y0 + radius, d, d),
                ],
            );
        }
    }
}

/// Moves vertices `from..` from an object's local frame into the world.
pub fn place(out: &mut [Vertex], pose: &Pose) {
    let (s, c) = pose.yaw_deg.to_radians().sin_cos();
    let t = pose.position_m;
    for v in out {
        let [x, y, z] = v.position.map(f64::from);
        v.position = [
            (c * x - s * y + t[0]) as f32,
            (s * x + c * y + t[1]) as f32,
            (z + t[2]) as f32,
        ];
        let [nx, ny, nz] = v.normal.map(f64::from);
        v.normal = [
            (c * nx - s * ny) as f32,
            (s * nx + c * ny) as f32,
            nz as f32,
        ];
    }
}
