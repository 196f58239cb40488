//! Scene → triangles: every static surface into one vertex buffer (one draw call), each
//! occluder into its own local-frame mesh; materials into layers of one texture array.

use std::collections::HashMap;
use std::path::PathBuf;

use qualnav_scenes::texture::{self, Texture};
use qualnav_scenes::{Material, OccluderShape, Pose, Scene, TextureName};

use super::RenderError;
use super::math::{scale, unit_normal};
use super::painter::{Painter, place};
use crate::census::Surface;

/// One vertex as the shaders read it.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
    pub tint: [f32; 3],
    pub layer: u32,
    /// A fluttering leaf's motion (`[wind]`): it stands at `position + xyz · sin(rate ·
    /// t + w)` at time t; zero for everything that stands still.
    pub flutter: [f32; 4],
    /// Radians per second of `flutter`.
    pub flutter_rate: f32,
}

impl Vertex {
    /// How far the vertex can stray from `position`, metres, per axis.
    pub fn flutter_reach(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| f64::from(self.flutter[k].abs()))
    }
}

/// Where a material's texels come from.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum TexKey {
    Procedural(TextureName, u64),
    Image(PathBuf),
}

/// Texture layers in first-use order.
#[derive(Default)]
pub struct Layers {
    index: HashMap<TexKey, u32>,
    pub textures: Vec<Texture>,
}

impl Layers {
    fn layer(&mut self, scene: &Scene, m: &Material) -> Result<u32, RenderError> {
        let key = match (&m.texture, &m.image) {
            (_, Some(path)) => TexKey::Image(scene.resolve(path)),
            (Some(name), None) => TexKey::Procedural(*name, m.seed),
            (None, None) => TexKey::Procedural(TextureName::Plain, 0),
        };
        if let Some(&i) = self.index.get(&key) {
            return Ok(i);
        }
        let tex = match &key {
            TexKey::Procedural(name, seed) => texture::generate(*name, *seed),
            TexKey::Image(path) => {
                texture::load_image(path).map_err(|e| RenderError::Texture(e.to_string()))?
            }
        };
        let i = self.textures.len() as u32;
        self.textures.push(tex);
        self.index.insert(key, i);
        Ok(i)
    }
}

/// The triangles of a scene.
pub struct WorldMesh {
    /// All static surfaces, world coordinates.
    pub statics: Vec<Vertex>,
    /// The first `casters` static vertices cast shadows (everything but flat ground).
    pub casters: usize,
    /// Each occluder in its own frame (x along travel, bottom-face centre at origin).
    pub occluders: Vec<Vec<Vertex>>,
    pub layers: Layers,
    /// Static objects with a texture (for the benchmark's description).
    pub textured_objects: usize,
    /// Each static object's vertices in `statics` and the kind of surface it is (for
    /// the feature census).
    pub spans: Vec<SurfaceSpan>,
}

/// One static object's run of vertices and what kind of surface it is.
pub struct SurfaceSpan {
    pub vertices: std::ops::Range<usize>,
    pub surface: Surface,
}

/// The static world as it is built: texture layers, vertices, and per object its span.
struct Builder<'s> {
    scene: &'s Scene,
    layers: Layers,
    statics: Vec<Vertex>,
    objects: usize,
    spans: Vec<SurfaceSpan>,
}

impl Builder<'_> {
    /// Adds one static surface of `surface` kind in `material`, drawn by `draw` (given
    /// the painter and the index of its first vertex); an object with a `pose` is moved
    /// there from its local frame and counted among the textured objects.
    fn add(
        &mut self,
        material: &Material,
        pose: Option<&Pose>,
        surface: Surface,
        draw: impl FnOnce(&mut Painter, usize) -> Result<(), RenderError>,
    ) -> Result<(), RenderError> {
        let layer = self.layers.layer(self.scene, material)?;
        let start = self.statics.len();
        let mut p = Painter {
            out: &mut self.statics,
            tint: material.tint,
            layer,
            tile: material.tile_m,
        };
        draw(&mut p, start)?;
        if let Some(pose) = pose {
            place(&mut self.statics[start..], pose);
            self.objects += 1;
        }
        self.spans.push(SurfaceSpan {
            vertices: start..self.statics.len(),
            surface,
        });
        Ok(())
    }
}

/// A ramp in its local frame: x up the slope from the foot edge at x = 0, y across.
fn ramp(p: &mut Painter, start: usize, ramp: &qualnav_scenes::Ramp) {
    let (l, w, h) = (ramp.length_m, ramp.width_m, ramp.rise_m);
    let hw = w / 2.0;
    p.quad([0.0, hw, 0.0], [l, 0.0, h], [0.0, -w, 0.0]); // running surface
    p.turn_over(start); // (its `a × b` points down into the ramp)
    p.quad([l, hw, h], [0.0, -w, 0.0], [0.0, 0.0, -h]); // high end (faces +x)
    let uvs = |p: &Painter, pts: [[f64; 3]; 3]| pts.map(|q| p.uv(q[0], h - q[2], l, h));
    let right = [[0.0, -hw, 0.0], [l, -hw, 0.0], [l, -hw, h]];
    let uv_r = uvs(p, right);
    p.triangle(right, uv_r);
    let left = [[0.0, hw, 0.0], [l, hw, h], [l, hw, 0.0]];
    let uv_l = uvs(p, left);
    p.triangle(left, uv_l);
}

/// A heightfield in world coordinates, with smooth normals.
fn heightfield(p: &mut Painter, hf: &qualnav_scenes::Heightfield) {
    let rows = hf.heights_m.len();
    let cols = hf.heights_m[0].len();
    let c = hf.cell_m;
    let (w, h) = ((cols - 1) as f64 * c, (rows - 1) as f64 * c);
    let at = |r: usize, k: usize| {
        [
            hf.origin_m[0] + k as f64 * c,
            hf.origin_m[1] + r as f64 * c,
            hf.heights_m[r][k],
        ]
    };
    // Smooth normals from central differences.
    let normal = |r: usize, k: usize| {
        let zx = hf.heights_m[r][(k + 1).min(cols - 1)] - hf.heights_m[r][k.saturating_sub(1)];
        let zy = hf.heights_m[(r + 1).min(rows - 1)][k] - hf.heights_m[r.saturating_sub(1)][k];
        unit_normal([-zx / (2.0 * c), -zy / (2.0 * c), 1.0])
    };
    for r in 0..rows - 1 {
        for k in 0..cols - 1 {
            for (rr, kk) in [
                (r, k),
                (r, k + 1),
                (r + 1, k + 1),
                (r, k),
                (r + 1, k + 1),
                (r + 1, k),
            ] {
                let q = at(rr, kk);
                let uv = p.uv(q[0] - hf.origin_m[0], q[1] - hf.origin_m[1], w, h);
                p.vertex(q, normal(rr, kk), uv);
            }
        }
    }
}

/// A Wavefront OBJ mesh in its local frame, two-sided.
fn mesh(
    p: &mut Painter,
    start: usize,
    scene: &Scene,
    mesh: &qualnav_scenes::MeshObject,
) -> Result<(), RenderError> {
    let path = scene.resolve(&mesh.file);
    let tri =
        qualnav_scenes::mesh::load_obj(&path).map_err(|e| RenderError::Mesh(e.to_string()))?;
    for t in &tri.triangles {
        let pts = t.map(|i| scale(tri.positions[i as usize], mesh.scale));
        let uvs = t.map(|i| {
            let [u, v] = tri.uvs[i as usize];
            match p.tile {
                // Tiled materials ignore the file's coordinates: planar map in metres.
                Some([tu, tv]) => [(pts[0][0] / tu) as f32, (pts[0][1] / tv) as f32],
                None => [u as f32, 1.0 - v as f32],
            }
        });
        p.triangle(pts, uvs);
    }
    // Files wind their triangles either way and need not be closed.
    p.two_sided(start);
    Ok(())
}

/// Builds every surface of `scene`.
pub fn build(scene: &Scene) -> Result<WorldMesh, RenderError> {
    let mut b = Builder {
        scene,
        layers: Layers::default(),
        statics: Vec::new(),
        objects: 0,
        spans: Vec::new(),
    };
    for r in &scene.ramps {
        b.add(&r.material, Some(&r.pose), Surface::Ground, |p, start| {
            ramp(p, start, r);
            Ok(())
        })?;
    }
    for hf in &scene.heightfields {
        b.add(&hf.material, None, Surface::Ground, |p, _| {
            heightfield(p, hf);
            Ok(())
        })?;
    }
    for x in &scene.boxes {
        let surface = Surface::of_static(x.material.texture);
        b.add(&x.material, Some(&x.pose), surface, |p, _| {
            p.cuboid(x.size_m);
            Ok(())
        })?;
    }
    for cy in &scene.cylinders {
        let surface = Surface::of_static(cy.material.texture);
        b.add(&cy.material, Some(&cy.pose), surface, |p, _| {
            p.cylinder(cy.radius_m, cy.height_m);
            Ok(())
        })?;
    }
    for bb in &scene.billboards {
        let surface = Surface::of_static(bb.material.texture);
        b.add(&bb.material, Some(&bb.pose), surface, |p, start| {
            let [w, h] = bb.size_m;
            // In the local x–z plane, facing -y; u left to right seen from -y, v
            // downwards. A sheet: seen from both sides (the back shows the texture
            // mirrored).
            p.quad([-w / 2.0, 0.0, h], [w, 0.0, 0.0], [0.0, 0.0, -h]);
            p.two_sided(start);
            Ok(())
        })?;
    }
    for m in &scene.meshes {
        let surface = Surface::of_static(m.material.texture);
        b.add(&m.material, Some(&m.pose), surface, |p, start| {
            mesh(p, start, scene, m)
        })?;
    }
    for f in &scene.foliage {
        // Its cards are placed in world coordinates already: no pose to move them by.
        b.add(&f.material, None, Surface::Vegetation, |p, _| {
            for leaf in f.leaves() {
                p.leaf(&leaf, scene.wind.as_ref());
            }
            Ok(())
        })?;
        b.objects += 1;
    }

    // Flat ground last: it receives shadows but casts none onto anything above it, so
    // the sun's pass draws only the vertices before it.
    let casters = b.statics.len();
    // Highest planes first: a ground plane laid over a larger one below it (asphalt on
    // grass) then hides the lower one by the early depth test instead of overdrawing.
    let mut planes: Vec<_> = scene.planes.iter().collect();
    planes.sort_by(|a, b| b.z_m.total_cmp(&a.z_m));
    for plane in planes {
        b.add(&plane.material, None, Surface::Ground, |p, _| {
            let [cx, cy] = plane.center_m;
            let [sx, sy] = plane.size_m;
            p.quad(
                [cx - sx / 2.0, cy - sy / 2.0, plane.z_m],
                [sx, 0.0, 0.0],
                [0.0, sy, 0.0],
            );
            Ok(())
        })?;
    }
    let mut occluders = Vec::new();
    for o in &scene.occluders {
        let layer = b.layers.layer(scene, &o.material)?;
        let mut out = Vec::new();
        let mut p = Painter {
            out: &mut out,
            tint: o.material.tint,
            layer,
            tile: o.material.tile_m,
        };
        match o.shape {
            OccluderShape::Box => p.cuboid(o.size_m),
            OccluderShape::Cylinder => p.cylinder(o.size_m[0] / 2.0, o.size_m[2]),
        }
        occluders.push(out);
    }
    let mut layers = b.layers;
    if layers.textures.is_empty() {
        layers.layer(scene, &Material::default())?;
    }
    Ok(WorldMesh {
        statics: b.statics,
        casters,
        occluders,
        layers,
        textured_objects: b.objects,
        spans: b.spans,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::math::{cross, dot, norm, sub};
    use std::path::Path;

    fn winding_normal(t: &[Vertex]) -> [f64; 3] {
        let p = |i: usize| t[i].position.map(f64::from);
        cross(sub(p(1), p(0)), sub(p(2), p(0)))
    }

    /// Back-face culling shows a triangle only from the side it is wound
    /// counter-clockwise from, so that side must be the one its normals light: in every
    /// world the project ships, every static and occluder triangle's winding agrees with
    /// its vertex normals.
    #[test]
    fn every_triangle_is_wound_towards_its_normal_in_every_world() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
        let mut worlds = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") || path.ends_with("Cargo.toml") {
                continue;
            }
            let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let mesh = build(&scene).unwrap();
            let all = mesh.statics.iter().chain(mesh.occluders.iter().flatten());
            let vertices: Vec<Vertex> = all.copied().collect();
            for (k, t) in vertices.chunks_exact(3).enumerate() {
                let w = winding_normal(t);
                for v in t {
                    assert!(
                        dot(w, v.normal.map(f64::from)) > 0.0,
                        "{}: triangle {k} is wound away from its normal",
                        path.display()
                    );
                }
            }
            worlds += 1;
        }
        assert!(worlds >= 7, "{worlds} worlds found in {}", dir.display());
    }

    /// Solids (boxes, cylinders, ramps) are closed and face outwards, so culling hides
    /// only their insides; sheets (billboards) are two-sided.
    #[test]
    fn solids_face_outwards_and_sheets_both_ways() {
        let text = r#"
            [[box]]
            pose = { position_m = [0, 0, 0], yaw_deg = 30 }
            size_m = [2, 1, 1.5]
            material = { texture = "bricks" }
            [[cylinder]]
            pose = { position_m = [5, 0, 0] }
            radius_m = 0.5
            height_m = 2
            material = { texture = "noise" }
            [[ramp]]
            pose = { position_m = [10, 0, 0], yaw_deg = -20 }
            length_m = 4
            width_m = 2
            rise_m = 0.8
            material = { texture = "concrete" }
            [[billboard]]
            pose = { position_m = [0, 6, 0], yaw_deg = 10 }
            size_m = [2, 1]
            material = { texture = "noise" }
        "#;
        let scene = Scene::parse(text, Path::new("solids.toml"), ".".into()).unwrap();
        let mesh = build(&scene).unwrap();
        let tris: Vec<&[Vertex]> = mesh.statics.chunks_exact(3).collect();
        // Inside points of each solid, in world coordinates.
        let (yaw, s) = ((-20f64).to_radians(), 4.0 * 2.0 / 3.0);
        let insides = [
            [0.0, 0.0, 0.75],
            [5.0, 0.0, 1.0],
            [10.0 + s * yaw.cos(), s * yaw.sin(), 0.2],
        ];
        let mut sheet = Vec::new();
        for t in &tris {
            let c = [0, 1, 2].map(|a| t.iter().map(|v| v.position[a] as f64).sum::<f64>() / 3.0);
            let w = winding_normal(t);
            if c[1] > 3.0 {
                sheet.push(w);
                continue;
            }
            let inside = insides
                .iter()
                .min_by(|a, b| norm(sub(c, **a)).total_cmp(&norm(sub(c, **b))))
                .unwrap();
            assert!(
                dot(w, sub(c, *inside)) > 0.0,
                "triangle at {c:?} faces into its solid"
            );
        }
        // Box: 6 faces of 2 triangles; cylinder: 20 segments of a side quad and two cap
        // triangles; ramp: slope and high end (2 each) and 2 sides.
        assert_eq!(tris.len() - sheet.len(), 12 + 20 * 4 + 6);
        assert_eq!(sheet.len(), 4, "billboard: two triangles per side");
        let front = unit_normal(sheet[0]);
        assert!(
            sheet
                .iter()
                .filter(|w| dot(unit_normal(**w), front) < -0.99)
                .count()
                == 2
        );
    }
}
