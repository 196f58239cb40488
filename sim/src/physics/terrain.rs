//! Ground and static objects of a scene as fixed Rapier colliders: planes, ramps and
//! slopes, heightfields, boxes, cylinders and meshes — built from the same
//! `qualnav_scenes::Scene` the renderer draws, so what is seen is what is there
//! (ARCHITECTURE.md, "Worlds"). Ground friction comes from the surface material.

use qualnav_scenes::{Scene, TextureName, mesh};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// What the tyres roll on. The coefficients are rubber-on-surface values of the
/// usual engineering tables (dry asphalt 0.7–0.9, concrete 0.6–0.85, sealed indoor
/// floors 0.5–0.6, gravel ≈ 0.55, dry grass 0.35–0.5); they set how the robot skids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GroundMaterial {
    Asphalt,
    Concrete,
    IndoorFloor,
    Gravel,
    Grass,
}

impl GroundMaterial {
    /// Tyre–ground Coulomb friction coefficient.
    pub fn friction(self) -> f64 {
        match self {
            GroundMaterial::Asphalt => 0.8,
            GroundMaterial::Concrete => 0.75,
            GroundMaterial::IndoorFloor => 0.55,
            GroundMaterial::Gravel => 0.55,
            GroundMaterial::Grass => 0.4,
        }
    }

    /// The material a surface with this look stands for. Scene files describe looks;
    /// the ground's texture says what it is (asphalt looks like asphalt).
    pub fn for_texture(texture: Option<TextureName>) -> GroundMaterial {
        match texture {
            Some(TextureName::Asphalt) => GroundMaterial::Asphalt,
            Some(TextureName::Concrete) => GroundMaterial::Concrete,
            Some(TextureName::Grass) | Some(TextureName::Foliage) => GroundMaterial::Grass,
            Some(TextureName::Gravel) => GroundMaterial::Gravel,
            // Planks, paint, tiles, plain and test targets: indoor floors.
            _ => GroundMaterial::IndoorFloor,
        }
    }
}

/// Friction of static objects (walls, furniture, cars) against the chassis or a tyre.
const OBJECT_FRICTION: f32 = 0.5;

/// Thickness of the slab under a ground plane, metres: thick enough that nothing
/// tunnels through it at 240 Hz, thin enough never to poke out of a ramp beside it.
const PLANE_THICKNESS_M: f32 = 0.5;

/// Why a scene's geometry could not be made physical.
#[derive(Debug, thiserror::Error)]
pub enum TerrainError {
    #[error("{field}: {message}")]
    Geometry { field: String, message: String },
    #[error("{field}: {source}")]
    Mesh {
        field: String,
        #[source]
        source: mesh::MeshError,
    },
}

fn geometry(field: String, message: impl Into<String>) -> TerrainError {
    TerrainError::Geometry {
        field,
        message: message.into(),
    }
}

fn yaw_pose(position: [f64; 3], yaw_deg: f64) -> Pose {
    Pose::from_parts(
        Vector::new(position[0] as f32, position[1] as f32, position[2] as f32),
        Rotation::from_rotation_z(yaw_deg.to_radians() as f32),
    )
}

fn ground_collider(shape: ColliderBuilder, material: GroundMaterial, pose: Pose) -> Collider {
    shape
        .position(pose)
        .friction(material.friction() as f32)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
        .build()
}

fn object_collider(shape: ColliderBuilder, pose: Pose) -> Collider {
    shape
        .position(pose)
        .friction(OBJECT_FRICTION)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
        .build()
}

/// The wedge of a ramp in its own frame (foot edge centre at the origin, ascending
/// along +x): a triangular prism. Its underside rests on z = 0.
fn ramp_points(length: f32, width: f32, rise: f32) -> Vec<Vector> {
    let w = 0.5 * width;
    vec![
        Vector::new(0.0, -w, 0.0),
        Vector::new(0.0, w, 0.0),
        Vector::new(length, -w, 0.0),
        Vector::new(length, w, 0.0),
        Vector::new(length, -w, rise),
        Vector::new(length, w, rise),
    ]
}

/// Triangulates a heightfield grid into world-frame vertices and triangles: cell
/// `(row, col)` is split along its diagonal from `(row, col)` to `(row + 1, col + 1)`,
/// counter-clockwise seen from above.
pub fn heightfield_triangles(hf: &qualnav_scenes::Heightfield) -> (Vec<Vector>, Vec<[u32; 3]>) {
    let rows = hf.heights_m.len();
    let cols = hf.heights_m.first().map_or(0, Vec::len);
    let mut vertices = Vec::with_capacity(rows * cols);
    for (r, row) in hf.heights_m.iter().enumerate() {
        for (c, h) in row.iter().enumerate() {
            vertices.push(Vector::new(
                (hf.origin_m[0] + c as f64 * hf.cell_m) as f32,
                (hf.origin_m[1] + r as f64 * hf.cell_m) as f32,
                *h as f32,
            ));
        }
    }
    let mut triangles = Vec::new();
    for r in 0..rows.saturating_sub(1) {
        for c in 0..cols.saturating_sub(1) {
            let i = |r: usize, c: usize| (r * cols + c) as u32;
            triangles.push([i(r, c), i(r, c + 1), i(r + 1, c + 1)]);
            triangles.push([i(r, c), i(r + 1, c + 1), i(r + 1, c)]);
        }
    }
    (vertices, triangles)
}

/// Inserts every collidable static part of `scene` into `world` as fixed colliders.
/// Returns how many colliders were made.
pub fn build_static(scene: &Scene, world: &mut PhysicsWorld) -> Result<usize, TerrainError> {
    let mut colliders = Vec::new();
    for (i, plane) in scene.planes.iter().enumerate() {
        let material = GroundMaterial::for_texture(plane.material.texture);
        let half = PLANE_THICKNESS_M * 0.5;
        let shape = ColliderBuilder::cuboid(
            (0.5 * plane.size_m[0]) as f32,
            (0.5 * plane.size_m[1]) as f32,
            half,
        );
        let pose = Pose::from_translation(Vector::new(
            plane.center_m[0] as f32,
            plane.center_m[1] as f32,
            plane.z_m as f32 - half,
        ));
        let _ = i;
        colliders.push(ground_collider(shape, material, pose));
    }
    for (i, ramp) in scene.ramps.iter().enumerate() {
        let material = GroundMaterial::for_texture(ramp.material.texture);
        let points = ramp_points(
            ramp.length_m as f32,
            ramp.width_m as f32,
            ramp.rise_m as f32,
        );
        let shape = ColliderBuilder::convex_hull(&points)
            .ok_or_else(|| geometry(format!("ramp[{i}]"), "degenerate wedge"))?;
        let pose = yaw_pose(ramp.pose.position_m, ramp.pose.yaw_deg);
        colliders.push(ground_collider(shape, material, pose));
    }
    for (i, hf) in scene.heightfields.iter().enumerate() {
        let material = GroundMaterial::for_texture(hf.material.texture);
        let (vertices, triangles) = heightfield_triangles(hf);
        // FIX_INTERNAL_EDGES: a wheel rolling across a triangle edge must not feel a
        // bump from the edge's normal (parry's pseudo-normal correction).
        let shape = ColliderBuilder::trimesh_with_flags(
            vertices,
            triangles,
            TriMeshFlags::FIX_INTERNAL_EDGES,
        )
        .map_err(|e| geometry(format!("heightfield[{i}]"), e.to_string()))?;
        colliders.push(ground_collider(shape, material, Pose::IDENTITY));
    }
    for (i, b) in scene.boxes.iter().enumerate() {
        if !b.collide {
            continue;
        }
        let [sx, sy, sz] = b.size_m;
        if !(sx > 0.0 && sy > 0.0 && sz > 0.0) {
            return Err(geometry(format!("box[{i}].size_m"), "sizes must be > 0"));
        }
        let shape =
            ColliderBuilder::cuboid((0.5 * sx) as f32, (0.5 * sy) as f32, (0.5 * sz) as f32);
        // position_m is the centre of the bottom face.
        let pose = yaw_pose(b.pose.position_m, b.pose.yaw_deg)
            * Pose::from_translation(Vector::new(0.0, 0.0, (0.5 * sz) as f32));
        // A box lying on the ground is ground too when the robot drives onto it.
        let material = GroundMaterial::for_texture(b.material.texture);
        colliders.push(ground_collider(shape, material, pose));
    }
    for (i, cyl) in scene.cylinders.iter().enumerate() {
        if !cyl.collide {
            continue;
        }
        if !(cyl.radius_m > 0.0 && cyl.height_m > 0.0) {
            return Err(geometry(
                format!("cylinder[{i}]"),
                "radius_m and height_m must be > 0",
            ));
        }
        let shape = ColliderBuilder::cylinder((0.5 * cyl.height_m) as f32, cyl.radius_m as f32);
        // Parry's cylinders stand along local y; turn them upright along world z.
        let pose = yaw_pose(cyl.pose.position_m, cyl.pose.yaw_deg)
            * Pose::from_translation(Vector::new(0.0, 0.0, (0.5 * cyl.height_m) as f32))
            * Pose::from_rotation(Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2));
        colliders.push(object_collider(shape, pose));
    }
    for (i, m) in scene.meshes.iter().enumerate() {
        if !m.collide {
            continue;
        }
        let field = format!("mesh[{i}].file");
        let tri = mesh::load_obj(&scene.resolve(&m.file)).map_err(|source| TerrainError::Mesh {
            field: field.clone(),
            source,
        })?;
        let s = m.scale;
        let vertices = tri
            .positions
            .iter()
            .map(|p| Vector::new((p[0] * s) as f32, (p[1] * s) as f32, (p[2] * s) as f32))
            .collect();
        let shape = ColliderBuilder::trimesh_with_flags(
            vertices,
            tri.triangles.clone(),
            TriMeshFlags::FIX_INTERNAL_EDGES,
        )
        .map_err(|e| geometry(field, e.to_string()))?;
        let material = GroundMaterial::for_texture(m.material.texture);
        colliders.push(ground_collider(
            shape,
            material,
            yaw_pose(m.pose.position_m, m.pose.yaw_deg),
        ));
    }
    let n = colliders.len();
    for c in colliders {
        world.colliders.insert(c);
    }
    Ok(n)
}

/// Height of the floor under `(x, y)` for placing the robot: the lowest fixed surface
/// there with `headroom_m` of free space above it. Not the highest surface: the top of a
/// room's ceiling slab is the highest surface under every point of the room, and a robot
/// that starts under a desk stands on the floor, not on the desk. A surface buried inside
/// another solid (the ground under a platform) has no headroom and is passed over.
pub fn floor_below(world: &PhysicsWorld, x_m: f64, y_m: f64, headroom_m: f64) -> Option<f64> {
    let top = 100.0_f32;
    let pipeline = world.query_pipeline_with_filter(QueryFilter::only_fixed());
    // The same jitter as `ground_below`, for rays through a shared triangle edge.
    [[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3], [-1e-3, -1e-3]]
        .iter()
        .find_map(|[dx, dy]| {
            let (x, y) = ((x_m + dx) as f32, (y_m + dy) as f32);
            let mut surfaces: Vec<f32> = pipeline
                .intersect_ray(
                    Ray::new(Vector::new(x, y, top), -Vector::Z),
                    2.0 * top,
                    true,
                )
                .map(|(_, _, hit)| top - hit.time_of_impact)
                .collect();
            surfaces.sort_by(f32::total_cmp);
            surfaces.into_iter().find(|&z| {
                // Starting a solid ray inside a collider hits it at once: no headroom.
                let up = Ray::new(Vector::new(x, y, z + 1e-3), Vector::Z);
                pipeline.cast_ray(&up, headroom_m as f32, true).is_none()
            })
        })
        .map(f64::from)
}

/// Height of the highest ground surface under `(x, y)` and its material, by a ray cast
/// straight down (for placing the robot and for tests); `None` over nothing.
pub fn ground_below(
    world: &PhysicsWorld,
    x_m: f64,
    y_m: f64,
    exclude: Option<RigidBodyHandle>,
) -> Option<f64> {
    // From 100 m up, not from far away: a ray's edge tests lose precision with the
    // distance, and a ray exactly through a shared triangle edge can slip between the
    // two triangles; a millimetre's jitter finds the surface there.
    let top = 100.0_f32;
    let mut filter = QueryFilter::only_fixed();
    if let Some(body) = exclude {
        filter = filter.exclude_rigid_body(body);
    }
    let pipeline = world.query_pipeline_with_filter(filter);
    [[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3], [-1e-3, -1e-3]]
        .iter()
        .find_map(|[dx, dy]| {
            let origin = Vector::new((x_m + dx) as f32, (y_m + dy) as f32, top);
            pipeline
                .cast_ray(&Ray::new(origin, -Vector::Z), 2.0 * top, true)
                .map(|(_, toi)| f64::from(top - toi))
        })
}
