//! What a pixel of a simulated frame shows: a ray cast from the camera through the pixel
//! into the scene's triangles (the same triangles the renderer draws), with the kind of
//! surface it hits first. This is the ground truth behind a trial's *feature census* —
//! what the tracked features lie on (ground, structure, vegetation, a moving occluder or
//! sky) — and behind telling a feature found at its taught place from one matched onto
//! something else, and behind telling a tracking window on one surface from one that
//! spans a depth edge ([`Census::spans_depth_edge`]).

use qualnav::klt::Point;
use qualnav_scenes::{Occluder, Scene, TextureName};

use crate::camera::{CameraModel, Pose3};
use crate::physics::RigidPose;
use crate::render::RenderError;
use crate::render::geometry;
use crate::render::math::{cross, dot, norm, normalize, sub};

/// The kind of surface a pixel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Surface {
    /// Ground planes, height fields and ramps: what the robot drives on.
    Ground,
    /// Every other static object that is not vegetation: buildings, cars, posts, kerbs.
    Structure,
    /// Static objects with a foliage or grass material: trees, bushes, hedges.
    Vegetation,
    /// A moving occluder (pedestrian, vehicle).
    Occluder,
    /// Nothing within reach: the sky.
    Sky,
}

impl Surface {
    /// Every kind, in display order.
    pub const ALL: [Surface; 5] = [
        Surface::Ground,
        Surface::Structure,
        Surface::Vegetation,
        Surface::Occluder,
        Surface::Sky,
    ];

    /// A short lower-case name (`ground`, ...), e.g. for tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Surface::Ground => "ground",
            Surface::Structure => "structure",
            Surface::Vegetation => "vegetation",
            Surface::Occluder => "occluder",
            Surface::Sky => "sky",
        }
    }

    /// The kind of a static object's surface with this material's procedural texture.
    pub(crate) fn of_static(texture: Option<TextureName>) -> Surface {
        match texture {
            Some(TextureName::Foliage | TextureName::Grass) => Surface::Vegetation,
            _ => Surface::Structure,
        }
    }
}

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub surface: Surface,
    /// The point hit, world coordinates, metres; `None` for the sky.
    pub point_m: Option<[f64; 3]>,
    /// How the surface hit moves: a leaf fluttering in the wind; `None` if it stands
    /// still (or moves as an occluder).
    pub flutter: Option<Flutter>,
}

impl Hit {
    /// The point hit as a point of its surface, which a fluttering leaf carries with
    /// it: hit at `time_s`, it stands at [`Anchor::at`] any time later.
    pub fn anchor(&self, time_s: f64) -> Option<Anchor> {
        let point = self.point_m?;
        let offset = self.flutter.map_or([0.0; 3], |f| f.offset_m(time_s));
        Some(Anchor {
            rest_m: [0, 1, 2].map(|k| point[k] - offset[k]),
            flutter: self.flutter,
        })
    }
}

/// A point on a surface, followed as the surface moves (see [`Hit::anchor`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    /// Where it stands without wind, world metres.
    pub rest_m: [f64; 3],
    pub flutter: Option<Flutter>,
}

impl Anchor {
    /// Where the point stands at `time_s`, world metres.
    pub fn at(&self, time_s: f64) -> [f64; 3] {
        let offset = self.flutter.map_or([0.0; 3], |f| f.offset_m(time_s));
        [0, 1, 2].map(|k| self.rest_m[k] + offset[k])
    }
}

/// A leaf card's flutter, as the renderer moves it (`geometry::Vertex::flutter`): it
/// stands `amplitude_m · sin(rate · t + phase)` from its place at time t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flutter {
    pub amplitude_m: [f64; 3],
    /// Radians per second.
    pub rate: f64,
    /// Radians.
    pub phase: f64,
}

impl Flutter {
    fn of(v: &geometry::Vertex) -> Option<Flutter> {
        (v.flutter_rate != 0.0).then(|| Flutter {
            amplitude_m: [0, 1, 2].map(|k| f64::from(v.flutter[k])),
            rate: f64::from(v.flutter_rate),
            phase: f64::from(v.flutter[3]),
        })
    }

    /// The card's displacement from its place at `time_s`, metres.
    pub fn offset_m(&self, time_s: f64) -> [f64; 3] {
        let s = (self.rate * time_s + self.phase).sin();
        self.amplitude_m.map(|a| a * s)
    }
}

type Triangle = [[f64; 3]; 3];

/// One static object's triangles and their bounding box (which holds every place a
/// fluttering leaf can reach).
struct Object {
    surface: Surface,
    min: [f64; 3],
    max: [f64; 3],
    triangles: Vec<Triangle>,
    /// Per triangle, its flutter in the wind; empty where nothing of the object moves.
    flutter: Vec<Option<Flutter>>,
    /// A sphere (centre, radius) that holds the bounding box.
    bound: ([f64; 3], f64),
    /// Per triangle, a sphere (centre, radius) that holds it wherever it flutters.
    spheres: Vec<([f64; 3], f64)>,
}

/// Rays are followed this far, metres; beyond it is sky.
const MAX_RANGE_M: f64 = 10_000.0;

/// How far, as a fraction of the distance, a surface seen in a tracking window may lie
/// off the plane of the surface under its centre before the window counts as spanning
/// a depth edge ([`Census::spans_depth_edge`]). A plane seen at a grazing angle keeps
/// every pixel on it; a leaf 2 m before a hedge 3 m away is 50 % off.
pub const DEPTH_EDGE_STEP: f64 = 0.1;

/// Ray casts against a scene seen through one camera.
pub struct Census {
    camera: CameraModel,
    objects: Vec<Object>,
    /// Each occluder with its triangles in its own frame (as the renderer moves them).
    occluders: Vec<(Occluder, Vec<Triangle>)>,
}

impl Census {
    /// The scene's triangles, grouped by object, for `camera`.
    pub fn new(scene: &Scene, camera: &CameraModel) -> Result<Census, RenderError> {
        let mesh = geometry::build(scene)?;
        let triangles_of = |vertices: &[geometry::Vertex]| -> Vec<Triangle> {
            vertices
                .chunks_exact(3)
                .map(|t| [0, 1, 2].map(|k| t[k].position.map(f64::from)))
                .collect()
        };
        let objects = mesh
            .spans
            .iter()
            .map(|span| {
                let vertices = &mesh.statics[span.vertices.clone()];
                let triangles = triangles_of(vertices);
                let (mut min, mut max) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
                for v in vertices {
                    let (p, reach) = (v.position.map(f64::from), v.flutter_reach());
                    for k in 0..3 {
                        min[k] = min[k].min(p[k] - reach[k]);
                        max[k] = max[k].max(p[k] + reach[k]);
                    }
                }
                // A leaf card moves as a whole: its first vertex's flutter is its own.
                let mut flutter: Vec<_> = vertices
                    .chunks_exact(3)
                    .map(|t| Flutter::of(&t[0]))
                    .collect();
                if flutter.iter().all(Option::is_none) {
                    flutter.clear();
                }
                let spheres = triangles
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        let centre = [0, 1, 2].map(|k| (t[0][k] + t[1][k] + t[2][k]) / 3.0);
                        let reach = flutter
                            .get(i)
                            .copied()
                            .flatten()
                            .map_or(0.0, |f| norm(f.amplitude_m));
                        let radius = t.iter().map(|v| norm(sub(*v, centre))).fold(0.0, f64::max);
                        (centre, radius + reach)
                    })
                    .collect();
                let centre = [0, 1, 2].map(|k| (min[k] + max[k]) / 2.0);
                Object {
                    surface: span.surface,
                    min,
                    max,
                    bound: (centre, norm(sub(max, centre))),
                    triangles,
                    flutter,
                    spheres,
                }
            })
            .collect();
        let occluders = scene
            .occluders
            .iter()
            .cloned()
            .zip(mesh.occluders.iter().map(|v| triangles_of(v)))
            .collect();
        Ok(Census {
            camera: camera.clone(),
            objects,
            occluders,
        })
    }

    /// The camera frame of a robot at `world_from_robot` (the physics' pose, as the
    /// renderer is given it).
    fn world_from_camera(&self, world_from_robot: &RigidPose) -> Pose3 {
        let [x, y, z, w] = world_from_robot.rotation_xyzw;
        Pose3::from_quaternion([w, x, y, z], world_from_robot.translation_m)
            .compose(&self.camera.mount.robot_from_camera())
    }

    /// What the pixel at `pixel` (the tracker's coordinates: pixel centres at integers)
    /// shows at simulated time `time_s` to the camera of a robot at `world_from_robot`.
    pub fn look(&self, world_from_robot: &RigidPose, time_s: f64, pixel: Point) -> Hit {
        let world_from_camera = self.world_from_camera(world_from_robot);
        let origin = world_from_camera.translation_m;
        let dir = self.ray(&world_from_camera, pixel);
        let hit = self.cast(origin, dir, time_s, None);
        Hit {
            surface: hit.as_ref().map_or(Surface::Sky, |h| h.surface),
            point_m: hit
                .as_ref()
                .map(|h| [0, 1, 2].map(|k| origin[k] + h.t * dir[k])),
            flutter: hit.and_then(|h| h.flutter),
        }
    }

    /// Whether the tracking window of side `2 half_px + 1` centred on `pixel` spans a
    /// depth edge: one of its pixels shows the sky where the centre shows a surface (or
    /// the reverse), or a surface more than [`DEPTH_EDGE_STEP`] nearer or farther than
    /// the plane of the surface under the centre would be along that pixel's ray. Such a
    /// window holds two surfaces that slide over one another as the camera moves (a
    /// leaf's edge against what lies behind it, a post before a wall), so its corner is
    /// no point of either, and a tracker that follows it correctly still drifts off the
    /// point under its centre. A crease of one surface (a building's corner) bends the
    /// plane too and is counted the same way when it bends it that much in the window.
    pub fn spans_depth_edge(
        &self,
        world_from_robot: &RigidPose,
        time_s: f64,
        pixel: Point,
        half_px: i32,
    ) -> bool {
        let world_from_camera = self.world_from_camera(world_from_robot);
        let origin = world_from_camera.translation_m;
        let centre_dir = self.ray(&world_from_camera, pixel);
        let centre = self.cast(origin, centre_dir, time_s, None);
        // The window's rays all leave the camera within a narrow cone: only the triangles
        // whose bounding spheres meet it can be hit, so each ray is tried against those
        // alone (a world's ground alone can hold thousands).
        let corners = [(-1, -1), (1, -1), (-1, 1), (1, 1)].map(|(sx, sy)| {
            let at = Point::new(
                pixel.x + (sx * half_px) as f32,
                pixel.y + (sy * half_px) as f32,
            );
            self.ray(&world_from_camera, at)
        });
        let candidates = self.candidates_in_cone(origin, centre_dir, &corners);
        // The centre's plane n · (x - p) = 0, as n and n · (p - origin).
        let plane = centre.as_ref().map(|c| {
            let p = [0, 1, 2].map(|k| origin[k] + c.t * centre_dir[k]);
            (c.normal, dot(c.normal, sub(p, origin)))
        });
        for dy in -half_px..=half_px {
            for dx in -half_px..=half_px {
                if dx == 0 && dy == 0 {
                    continue;
                }
                let at = Point::new(pixel.x + dx as f32, pixel.y + dy as f32);
                let dir = self.ray(&world_from_camera, at);
                let hit = self.cast(origin, dir, time_s, Some(&candidates));
                let on_centre_plane = match (plane, hit) {
                    (None, None) => true,
                    (Some((normal, offset)), Some(h)) => {
                        // Where the ray meets the centre's plane.
                        let along = dot(normal, dir);
                        let t_plane = offset / along;
                        along.abs() > 1e-12
                            && t_plane > 0.0
                            && (h.t - t_plane).abs() <= DEPTH_EDGE_STEP * t_plane
                    }
                    _ => false,
                };
                if !on_centre_plane {
                    return true;
                }
            }
        }
        false
    }

    /// The direction (world, not of unit length) of the ray through `pixel` of the
    /// camera at `world_from_camera`.
    fn ray(&self, world_from_camera: &Pose3, pixel: Point) -> [f64; 3] {
        let f = self.camera.focal_px();
        let [cx, cy] = self.camera.principal_point();
        // The renderer's image spans [0, width]: pixel i's centre is at i + 0.5.
        let xd = (f64::from(pixel.x) + 0.5 - cx) / f;
        let yd = (f64::from(pixel.y) + 0.5 - cy) / f;
        let [xu, yu] = self.camera.undistort(xd, yd);
        let r = &world_from_camera.rotation;
        [0, 1, 2].map(|i| r[i][0] * xu + r[i][1] * yu + r[i][2])
    }

    /// Where `point_m` (world) appears in the frame of a robot at `world_from_robot`, in
    /// the tracker's pixel coordinates; `None` behind the camera.
    pub fn project(&self, world_from_robot: &RigidPose, point_m: [f64; 3]) -> Option<Point> {
        let camera_from_world = self.world_from_camera(world_from_robot).inverse();
        let [u, v] = self
            .camera
            .project(camera_from_world.transform_point(point_m))?;
        Some(Point::new((u - 0.5) as f32, (v - 0.5) as f32))
    }

    /// The static objects, and of each the triangles, whose bounding spheres meet the
    /// cone from `origin` around `axis` that holds the rays `edges`: all a ray inside the
    /// cone can hit, in the order a cast among all of them tries them.
    fn candidates_in_cone(
        &self,
        origin: [f64; 3],
        axis: [f64; 3],
        edges: &[[f64; 3]],
    ) -> Vec<(usize, Vec<usize>)> {
        let cone = Cone::new(origin, axis, edges);
        let mut candidates = Vec::new();
        for (i, object) in self.objects.iter().enumerate() {
            let (centre, radius) = object.bound;
            if !cone.meets(centre, radius) {
                continue;
            }
            let triangles: Vec<usize> = (object.spheres.iter().enumerate())
                .filter(|(_, (c, r))| cone.meets(*c, *r))
                .map(|(t, _)| t)
                .collect();
            if !triangles.is_empty() {
                candidates.push((i, triangles));
            }
        }
        candidates
    }

    /// The first surface along the ray `origin + t·dir`, t > 0; `None`: the sky. Only
    /// the static triangles `among` are tried, when given (see `candidates_in_cone`).
    fn cast(
        &self,
        origin: [f64; 3],
        dir: [f64; 3],
        time_s: f64,
        among: Option<&[(usize, Vec<usize>)]>,
    ) -> Option<RayHit> {
        let mut best: Option<RayHit> = None;
        let ray = (origin, dir, time_s);
        match among {
            Some(among) => {
                for (i, triangles) in among {
                    let object = &self.objects[*i];
                    hit_object(object, triangles.iter().copied(), ray, &mut best);
                }
            }
            None => {
                for object in &self.objects {
                    hit_object(object, 0..object.triangles.len(), ray, &mut best);
                }
            }
        }
        let reach = |best: &Option<RayHit>| best.as_ref().map_or(MAX_RANGE_M, |b| b.t);
        for (occluder, triangles) in &self.occluders {
            // Into the occluder's frame: bottom-face centre at the origin, x along travel.
            let pose = occluder.pose_at(time_s);
            let (s, c) = pose.yaw_deg.to_radians().sin_cos();
            let o = [0, 1, 2].map(|k| origin[k] - pose.position_m[k]);
            let local_o = [c * o[0] + s * o[1], -s * o[0] + c * o[1], o[2]];
            let local_d = [c * dir[0] + s * dir[1], -s * dir[0] + c * dir[1], dir[2]];
            for t in triangles {
                if let Some(at) = ray_triangle(local_o, local_d, t)
                    && at < reach(&best)
                {
                    let [nx, ny, nz] = triangle_normal(t);
                    best = Some(RayHit {
                        t: at,
                        surface: Surface::Occluder,
                        normal: [c * nx - s * ny, s * nx + c * ny, nz],
                        flutter: None,
                    });
                }
            }
        }
        best
    }
}

/// The first surface a ray meets.
struct RayHit {
    /// The ray parameter (in units of the ray's direction vector).
    t: f64,
    surface: Surface,
    /// The unit normal of the triangle hit, world.
    normal: [f64; 3],
    flutter: Option<Flutter>,
}

/// Makes `best` the nearer of itself and the first front among `triangles` of `object`
/// along the ray `origin + t·dir` at `time_s`.
fn hit_object(
    object: &Object,
    triangles: impl Iterator<Item = usize>,
    (origin, dir, time_s): ([f64; 3], [f64; 3], f64),
    best: &mut Option<RayHit>,
) {
    let reach = |best: &Option<RayHit>| best.as_ref().map_or(MAX_RANGE_M, |b| b.t);
    if !ray_meets_box(origin, dir, object.min, object.max, reach(best)) {
        return;
    }
    for i in triangles {
        let t = &object.triangles[i];
        // A fluttering card, shifted by d, meets the ray where the card at rest meets
        // the ray shifted by -d.
        let flutter = object.flutter.get(i).copied().flatten();
        let o = match flutter {
            Some(f) => {
                let d = f.offset_m(time_s);
                [0, 1, 2].map(|k| origin[k] - d[k])
            }
            None => origin,
        };
        if let Some(at) = ray_triangle(o, dir, t)
            && at < reach(best)
        {
            // A card's flutter shifts it without turning it: its normal stands.
            *best = Some(RayHit {
                t: at,
                surface: object.surface,
                normal: triangle_normal(t),
                flutter,
            });
        }
    }
}

/// A cone of rays from one point (a tracking window's rays from the camera).
struct Cone {
    apex: [f64; 3],
    /// Unit axis.
    axis: [f64; 3],
    cos: f64,
    sin: f64,
}

impl Cone {
    /// The cone around `axis` that holds the rays `edges` (with a margin for the
    /// lens, which bends the rays between a window's corners a little).
    fn new(apex: [f64; 3], axis: [f64; 3], edges: &[[f64; 3]]) -> Cone {
        let axis = normalize(axis);
        let half_angle = edges
            .iter()
            .map(|&e| dot(axis, normalize(e)).clamp(-1.0, 1.0).acos())
            .fold(0.0f64, f64::max)
            * 1.05
            + 1e-6;
        Cone {
            apex,
            axis,
            cos: half_angle.cos(),
            sin: half_angle.sin(),
        }
    }

    /// Whether the sphere meets the cone. `d⊥ cos θ − a sin θ` (a along the axis, d⊥
    /// off it) is the distance from the centre to the cone's side where the nearest
    /// point lies on it, and less than the distance to the apex elsewhere: conservative.
    fn meets(&self, centre: [f64; 3], radius: f64) -> bool {
        let v = sub(centre, self.apex);
        let along = dot(v, self.axis);
        let off = (dot(v, v) - along * along).max(0.0).sqrt();
        off * self.cos - along * self.sin <= radius + 1e-9
    }
}

fn triangle_normal(t: &Triangle) -> [f64; 3] {
    normalize(cross(sub(t[1], t[0]), sub(t[2], t[0])))
}

/// The ray parameter t > 0 where `origin + t·dir` crosses triangle `t` from its front
/// (the side it is wound counter-clockwise from), Möller–Trumbore. The renderer culls
/// back faces, so a triangle seen from behind shows nothing there: two-sided sheets are
/// two triangles, and one-sided leaf cards let the ray pass on, as the image does.
fn ray_triangle(origin: [f64; 3], dir: [f64; 3], tri: &Triangle) -> Option<f64> {
    let e1 = sub(tri[1], tri[0]);
    let e2 = sub(tri[2], tri[0]);
    let p = cross(dir, e2);
    // det = -dir · (e1 × e2): positive when the ray meets the front.
    let det = dot(e1, p);
    if det < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = sub(origin, tri[0]);
    let u = dot(s, p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = cross(s, e1);
    let v = dot(dir, q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = dot(e2, q) * inv;
    (t > 1e-6).then_some(t)
}

/// Whether the ray meets the box [min, max] before `t_max` (slab test).
fn ray_meets_box(
    origin: [f64; 3],
    dir: [f64; 3],
    min: [f64; 3],
    max: [f64; 3],
    t_max: f64,
) -> bool {
    let (mut t0, mut t1) = (0.0f64, t_max);
    for k in 0..3 {
        // Planes and flat quads have zero thickness: pad the box a little.
        let (lo, hi) = (min[k] - 1e-6, max[k] + 1e-6);
        if dir[k].abs() < 1e-15 {
            if origin[k] < lo || origin[k] > hi {
                return false;
            }
            continue;
        }
        let (a, b) = ((lo - origin[k]) / dir[k], (hi - origin[k]) / dir[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
        if t0 > t1 {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests;
