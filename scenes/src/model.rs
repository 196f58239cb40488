//! The scene data model: what a world file (`scenes/*.toml`) says, as serde types.
//!
//! Conventions (ARCHITECTURE.md, "Conventions"): world units are metres; the world frame has
//! z up and the ground in the (x, y) plane; yaw is about +z, counter-clockwise seen from
//! above, 0° along +x. Colours are linear RGB in 0..=1 (tints may exceed 1 to brighten).
//! An object's `position_m` is the centre of its *bottom* face, so `z = 0` stands it on
//! flat ground. Angles in degrees in files (`_deg`), radians nowhere in the file format.
//!
//! The world stands for the places of the paper's trials (§V: lab, corridor, parking
//! lot, ramp, pedestrians/van, dusk, trees).

use std::path::PathBuf;

use serde::Deserialize;

use crate::texture::TextureName;
use crate::weather::{Lighting, Sky, Wind};

/// A whole world: ground, static objects, moving occluders, lighting and sky.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Human-readable name of the place.
    #[serde(default)]
    pub name: String,
    /// What the world stands for (free text).
    #[serde(default)]
    pub description: String,
    /// Sky colours.
    #[serde(default)]
    pub sky: Sky,
    /// Sun, ambient light, their schedule over time, and cloud shadows.
    #[serde(default)]
    pub lighting: Lighting,
    /// Horizontal ground planes (`[[plane]]`).
    #[serde(default, rename = "plane")]
    pub planes: Vec<Plane>,
    /// Ramps/wedges (`[[ramp]]`).
    #[serde(default, rename = "ramp")]
    pub ramps: Vec<Ramp>,
    /// Heightfield terrain patches (`[[heightfield]]`).
    #[serde(default, rename = "heightfield")]
    pub heightfields: Vec<Heightfield>,
    /// Static boxes (`[[box]]`): walls, desks, cars, buildings.
    #[serde(default, rename = "box")]
    pub boxes: Vec<BoxObject>,
    /// Static upright cylinders (`[[cylinder]]`): poles, trunks, chair legs, bins.
    #[serde(default, rename = "cylinder")]
    pub cylinders: Vec<Cylinder>,
    /// Upright rectangles (`[[billboard]]`): posters, signs, foliage cards.
    #[serde(default, rename = "billboard")]
    pub billboards: Vec<Billboard>,
    /// Triangle meshes from Wavefront OBJ files (`[[mesh]]`).
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<MeshObject>,
    /// Clumps of leaf cards at many depths (`[[foliage]]`): crowns, bushes, hedges.
    #[serde(default, rename = "foliage")]
    pub foliage: Vec<crate::Foliage>,
    /// Moving occluders: pedestrians, vans (`[[occluder]]`).
    #[serde(default, rename = "occluder")]
    pub occluders: Vec<Occluder>,
    /// Wind in the leaves (`[wind]`): every `[[foliage]]` card flutters about its place.
    #[serde(default)]
    pub wind: Option<Wind>,
    /// Directory that relative file names (images, meshes) resolve against; set by
    /// [`Scene::load`](crate::Scene::load), the current directory for strings.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Position and orientation of an object in the world.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Position `[x, y, z]` in metres (centre of the object's bottom face).
    #[serde(deserialize_with = "crate::exact::array")]
    pub position_m: [f64; 3],
    /// Rotation about +z, degrees counter-clockwise from +x.
    #[serde(default)]
    pub yaw_deg: f64,
}

/// How a surface looks: a texture (procedural by name, or an image file) times a tint.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Name of a procedural texture (`bricks`, `asphalt`, ... see [`TextureName`]).
    /// Exactly one of `texture` and `image` must be given.
    #[serde(default)]
    pub texture: Option<TextureName>,
    /// A PNG or JPEG file, relative to the scene file's directory.
    #[serde(default)]
    pub image: Option<PathBuf>,
    /// Seed of the procedural texture (different seeds give different instances).
    #[serde(default)]
    pub seed: u64,
    /// Size of one texture repeat on the surface, metres `[u, v]`. Absent: the texture
    /// spans the whole face once (right for posters and images).
    #[serde(default)]
    #[serde(deserialize_with = "crate::exact::option_array")]
    pub tile_m: Option<[f64; 2]>,
    /// Linear RGB multiplier.
    #[serde(default = "white")]
    #[serde(deserialize_with = "crate::exact::array")]
    pub tint: [f32; 3],
}

fn white() -> [f32; 3] {
    [1.0, 1.0, 1.0]
}

impl Default for Material {
    fn default() -> Self {
        Self {
            texture: Some(TextureName::Plain),
            image: None,
            seed: 0,
            tile_m: None,
            tint: white(),
        }
    }
}

/// A horizontal rectangle of ground at height `z`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Plane {
    /// Centre `[x, y]` of the rectangle, metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub center_m: [f64; 2],
    /// Extent `[along x, along y]`, metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub size_m: [f64; 2],
    /// Height of the surface, metres.
    #[serde(default)]
    pub z_m: f64,
    pub material: Material,
}

/// A wedge: a ramp climbing `rise_m` over the horizontal run `length_m`.
///
/// `pose.position_m` is the centre of the low (foot) edge, `pose.yaw_deg` the direction
/// of ascent. The slope is `atan(rise_m / length_m)`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    pub pose: Pose,
    /// Horizontal run, metres.
    pub length_m: f64,
    /// Width across the slope, metres.
    pub width_m: f64,
    /// Height gained over the run, metres.
    pub rise_m: f64,
    pub material: Material,
}

impl Ramp {
    /// Slope of the running surface, degrees.
    pub fn slope_deg(&self) -> f64 {
        self.rise_m.atan2(self.length_m).to_degrees()
    }
}

/// A height grid: `heights_m[row][col]` is the height at
/// `(origin_m[0] + col * cell_m, origin_m[1] + row * cell_m)`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Heightfield {
    /// World `[x, y]` of sample `[0][0]` (the low-x, low-y corner), metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub origin_m: [f64; 2],
    /// Grid spacing, metres.
    pub cell_m: f64,
    /// Heights, rows along +y, columns along +x, metres; at least 2×2, rectangular.
    pub heights_m: Vec<Vec<f64>>,
    pub material: Material,
}

/// A static box; `pose.position_m` is the centre of its bottom face.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxObject {
    pub pose: Pose,
    /// Extent `[along local x, along local y, height]`, metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub size_m: [f64; 3],
    pub material: Material,
    /// Whether the physics collides with it (default true).
    #[serde(default = "yes")]
    pub collide: bool,
}

/// A static upright cylinder; `pose.position_m` is the centre of its bottom disc.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    pub pose: Pose,
    pub radius_m: f64,
    pub height_m: f64,
    pub material: Material,
    #[serde(default = "yes")]
    pub collide: bool,
}

/// An upright, double-sided rectangle in the local x–z plane (facing local ±y);
/// `pose.position_m` is the centre of its bottom edge. Never collides.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Billboard {
    pub pose: Pose,
    /// `[width, height]`, metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub size_m: [f64; 2],
    pub material: Material,
}

/// A triangle mesh from a Wavefront OBJ file (positions, optional texture coordinates;
/// z up, metres before `scale`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshObject {
    /// OBJ file, relative to the scene file's directory.
    pub file: PathBuf,
    pub pose: Pose,
    /// Uniform scale applied to the file's coordinates.
    #[serde(default = "one")]
    pub scale: f64,
    pub material: Material,
    #[serde(default = "yes")]
    pub collide: bool,
}

fn yes() -> bool {
    true
}
fn one() -> f64 {
    1.0
}

/// Shape of a moving occluder.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum OccluderShape {
    /// `size_m = [length, width, height]`; length along the direction of travel.
    Box,
    /// Upright cylinder, `size_m = [diameter, diameter, height]`.
    Cylinder,
}

/// One point of an occluder's path.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Ground position `[x, y]`, metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub at_m: [f64; 2],
    /// Speed on the leg that leaves this waypoint, metres per second (0 = wait).
    #[serde(default)]
    pub speed_mps: f64,
    /// Time to stand at this waypoint before leaving it, seconds.
    #[serde(default)]
    pub wait_s: f64,
}

/// A kinematic object that walks or drives along waypoints: a pedestrian, a van.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Occluder {
    /// Name for logs.
    #[serde(default)]
    pub name: String,
    pub shape: OccluderShape,
    /// See [`OccluderShape`], metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub size_m: [f64; 3],
    pub material: Material,
    /// Height of the bottom face, metres.
    #[serde(default)]
    pub z_m: f64,
    /// Simulated time when it leaves its first waypoint, seconds; it stands there before.
    #[serde(default)]
    pub start_time_s: f64,
    /// After the last waypoint go back to the first and repeat (default: stop there).
    #[serde(default)]
    pub repeat: bool,
    /// At least two waypoints.
    pub path: Vec<Waypoint>,
}

/// Where an occluder stands at a time: ground position, heading of travel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OccluderPose {
    /// Centre of the bottom face, metres.
    pub position_m: [f64; 3],
    /// Heading of travel, degrees CCW from +x.
    pub yaw_deg: f64,
}

impl Occluder {
    /// Pose at simulated time `time_s`: standing at the first waypoint until
    /// `start_time_s`, then moving leg by leg (waiting `wait_s` at each waypoint), and
    /// standing at the last waypoint afterwards unless `repeat`.
    pub fn pose_at(&self, time_s: f64) -> OccluderPose {
        let pts = &self.path;
        let at = |p: [f64; 2], yaw: f64| OccluderPose {
            position_m: [p[0], p[1], self.z_m],
            yaw_deg: yaw,
        };
        if pts.len() < 2 {
            return at(pts.first().map_or([0.0, 0.0], |w| w.at_m), 0.0);
        }
        let leg_yaw = |a: [f64; 2], b: [f64; 2]| (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
        let n_legs = if self.repeat {
            pts.len()
        } else {
            pts.len() - 1
        };
        // Durations of each leg's wait + travel.
        let legs: Vec<(f64, f64, f64)> = (0..n_legs)
            .map(|i| {
                let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
                let len = (b.at_m[0] - a.at_m[0]).hypot(b.at_m[1] - a.at_m[1]);
                let travel = if a.speed_mps > 0.0 {
                    len / a.speed_mps
                } else if len == 0.0 {
                    0.0
                } else {
                    f64::INFINITY // speed 0: waits there forever
                };
                (a.wait_s.max(0.0), travel, len)
            })
            .collect();
        let cycle: f64 = legs.iter().map(|l| l.0 + l.1).sum();
        let mut t = time_s - self.start_time_s;
        let first_yaw = leg_yaw(pts[0].at_m, pts[1].at_m);
        if t <= 0.0 {
            return at(pts[0].at_m, first_yaw);
        }
        if self.repeat && cycle.is_finite() && cycle > 0.0 {
            t %= cycle;
        }
        for (i, &(wait, travel, _len)) in legs.iter().enumerate() {
            let (a, b) = (pts[i].at_m, pts[(i + 1) % pts.len()].at_m);
            let yaw = leg_yaw(a, b);
            if t <= wait {
                return at(a, yaw);
            }
            t -= wait;
            if t <= travel {
                let f = if travel > 0.0 { t / travel } else { 1.0 };
                return at([a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f], yaw);
            }
            t -= travel;
        }
        let n = pts.len();
        let end = if self.repeat {
            pts[0].at_m
        } else {
            pts[n - 1].at_m
        };
        at(end, leg_yaw(pts[n - 2].at_m, pts[n - 1].at_m))
    }
}
