//! Value checks after parsing, naming the field and its line ([`crate::toml_locate`]).
//!
//! serde/toml reject unknown fields and wrong types; this rejects values that parse but
//! make no world (negative sizes, a ramp without rise, a path of one point, a missing
//! image), naming the field and the line it is on.

use std::path::Path;

use crate::toml_locate::line_of_field;
use crate::{Material, Scene, SceneError};

/// One step of a field path: a key or an array index.
#[derive(Clone, Debug)]
enum Seg {
    Key(&'static str),
    Index(usize),
}

/// A field path like `box[2].material.tile_m`.
#[derive(Clone, Debug, Default)]
struct FieldPath(Vec<Seg>);

impl FieldPath {
    fn key(&self, k: &'static str) -> FieldPath {
        let mut p = self.clone();
        p.0.push(Seg::Key(k));
        p
    }
    fn index(&self, i: usize) -> FieldPath {
        let mut p = self.clone();
        p.0.push(Seg::Index(i));
        p
    }
    fn display(&self) -> String {
        let mut s = String::new();
        for seg in &self.0 {
            match seg {
                Seg::Key(k) => {
                    if !s.is_empty() {
                        s.push('.');
                    }
                    s.push_str(k);
                }
                Seg::Index(i) => s.push_str(&format!("[{i}]")),
            }
        }
        s
    }
}

struct Checker<'a> {
    text: &'a str,
    file: &'a Path,
}

impl Checker<'_> {
    fn invalid(&self, path: &FieldPath, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            file: self.file.to_path_buf(),
            line: line_of_field(self.text, &path.display()),
            field: path.display(),
            message: message.into(),
        }
    }

    fn asset(&self, path: &FieldPath, message: impl Into<String>) -> SceneError {
        SceneError::Asset {
            file: self.file.to_path_buf(),
            line: line_of_field(self.text, &path.display()),
            field: path.display(),
            message: message.into(),
        }
    }

    fn finite(&self, path: &FieldPath, values: &[f64]) -> Result<(), SceneError> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(path, "must be a finite number"))
        }
    }

    fn positive(&self, path: &FieldPath, values: &[f64]) -> Result<(), SceneError> {
        self.finite(path, values)?;
        if values.iter().all(|&v| v > 0.0) {
            Ok(())
        } else {
            Err(self.invalid(
                path,
                format!("must be greater than 0 (metres), got {values:?}"),
            ))
        }
    }

    fn in_range(&self, path: &FieldPath, v: f64, lo: f64, hi: f64) -> Result<(), SceneError> {
        self.finite(path, &[v])?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(path, format!("must be in {lo}..={hi}, got {v}")))
        }
    }

    fn colour(&self, path: &FieldPath, rgb: &[f32; 3]) -> Result<(), SceneError> {
        if rgb.iter().all(|c| c.is_finite() && *c >= 0.0) {
            Ok(())
        } else {
            Err(self.invalid(path, format!("colour components must be ≥ 0, got {rgb:?}")))
        }
    }

    fn pose(&self, path: &FieldPath, pose: &crate::Pose) -> Result<(), SceneError> {
        self.finite(&path.key("position_m"), &pose.position_m)?;
        self.finite(&path.key("yaw_deg"), &[pose.yaw_deg])
    }

    fn material(&self, scene: &Scene, path: &FieldPath, m: &Material) -> Result<(), SceneError> {
        match (&m.texture, &m.image) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(path, "give either `texture` or `image`, not both"));
            }
            (None, None) => {
                return Err(self.invalid(
                    path,
                    "needs `texture = \"<name>\"` (procedural) or `image = \"file.png\"`",
                ));
            }
            (None, Some(image)) => {
                let p = path.key("image");
                let ext = image
                    .extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_ascii_lowercase);
                if !matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg")) {
                    return Err(self.invalid(&p, "image must be a .png, .jpg or .jpeg file"));
                }
                let full = scene.resolve(image);
                if !full.is_file() {
                    return Err(self.asset(&p, format!("image {} not found", full.display())));
                }
            }
            (Some(_), None) => {}
        }
        if let Some(tile) = m.tile_m {
            self.positive(&path.key("tile_m"), &tile)?;
        }
        self.colour(&path.key("tint"), &m.tint)
    }
}

/// Checks every value of a parsed scene.
pub(crate) fn validate(scene: &Scene, text: &str, file: &Path) -> Result<(), SceneError> {
    let c = Checker { text, file };
    let root = FieldPath::default();

    let sky = root.key("sky");
    c.colour(&sky.key("zenith_rgb"), &scene.sky.zenith_rgb)?;
    c.colour(&sky.key("horizon_rgb"), &scene.sky.horizon_rgb)?;

    let light = root.key("lighting");
    let keys = std::iter::once((light.clone(), scene.lighting.base())).chain(
        scene
            .lighting
            .schedule
            .iter()
            .enumerate()
            .map(|(i, k)| (light.key("schedule").index(i), *k)),
    );
    let mut previous_time: Option<f64> = None;
    for (i, (p, k)) in keys.enumerate() {
        c.in_range(&p.key("sun_elevation_deg"), k.sun_elevation_deg, 0.0, 90.0)?;
        c.finite(&p.key("sun_azimuth_deg"), &[k.sun_azimuth_deg])?;
        c.in_range(&p.key("sun_intensity"), k.sun_intensity, 0.0, 100.0)?;
        c.in_range(&p.key("ambient_intensity"), k.ambient_intensity, 0.0, 100.0)?;
        c.in_range(&p.key("sky_intensity"), k.sky_intensity, 0.0, 100.0)?;
        if i > 0 {
            c.finite(&p.key("time_s"), &[k.time_s])?;
            if let Some(t) = previous_time
                && k.time_s <= t
            {
                return Err(c.invalid(
                    &p.key("time_s"),
                    format!("schedule times must increase, {} follows {t}", k.time_s),
                ));
            }
            previous_time = Some(k.time_s);
        }
    }
    if let Some(clouds) = &scene.lighting.clouds {
        let p = light.key("clouds");
        c.in_range(&p.key("cover"), clouds.cover, 0.0, 1.0)?;
        c.in_range(&p.key("darkness"), clouds.darkness, 0.0, 1.0)?;
        c.positive(&p.key("scale_m"), &[clouds.scale_m])?;
        c.finite(&p.key("velocity_mps"), &clouds.velocity_mps)?;
    }
    if let Some(fill) = &scene.lighting.fill {
        let p = light.key("fill");
        c.finite(&p.key("azimuth_deg"), &[fill.azimuth_deg])?;
        c.in_range(&p.key("elevation_deg"), fill.elevation_deg, 0.0, 90.0)?;
        c.in_range(&p.key("intensity"), fill.intensity, 0.0, 100.0)?;
    }

    if let Some(wind) = &scene.wind {
        let p = root.key("wind");
        c.in_range(&p.key("sway_m"), wind.sway_m, 0.0, 1.0)?;
        // Shorter than a tenth of a second would alias at any camera's frame rate.
        c.in_range(&p.key("period_s"), wind.period_s, 0.1, 600.0)?;
        // Wind moves [[foliage]] cards only: in a world without them it would be a
        // setting that silently does nothing.
        if scene.foliage.is_empty() {
            return Err(c.invalid(&p, "wind moves [[foliage]] cards, and this world has none"));
        }
    }

    for (i, plane) in scene.planes.iter().enumerate() {
        let p = root.key("plane").index(i);
        c.finite(&p.key("center_m"), &plane.center_m)?;
        c.positive(&p.key("size_m"), &plane.size_m)?;
        c.finite(&p.key("z_m"), &[plane.z_m])?;
        c.material(scene, &p.key("material"), &plane.material)?;
        if let Some(j) = crate::coplanar::plane_in_a_plane(i, &scene.planes) {
            return Err(c.invalid(
                &p.key("z_m"),
                z_fighting(
                    &format!("overlaps plane[{j}] at its height (closer than {GAP_MM} mm)"),
                    "set one a centimetre higher, or let them meet edge to edge",
                ),
            ));
        }
    }
    for (i, ramp) in scene.ramps.iter().enumerate() {
        let p = root.key("ramp").index(i);
        c.pose(&p.key("pose"), &ramp.pose)?;
        c.positive(&p.key("length_m"), &[ramp.length_m])?;
        c.positive(&p.key("width_m"), &[ramp.width_m])?;
        c.positive(&p.key("rise_m"), &[ramp.rise_m])?;
        c.material(scene, &p.key("material"), &ramp.material)?;
    }
    for (i, hf) in scene.heightfields.iter().enumerate() {
        let p = root.key("heightfield").index(i);
        c.finite(&p.key("origin_m"), &hf.origin_m)?;
        c.positive(&p.key("cell_m"), &[hf.cell_m])?;
        let hp = p.key("heights_m");
        let cols = hf.heights_m.first().map_or(0, Vec::len);
        if hf.heights_m.len() < 2 || cols < 2 {
            return Err(c.invalid(&hp, "needs at least 2 rows of at least 2 heights"));
        }
        for (r, row) in hf.heights_m.iter().enumerate() {
            if row.len() != cols {
                return Err(c.invalid(
                    &hp.index(r),
                    format!("row has {} heights, the first row has {cols}", row.len()),
                ));
            }
            c.finite(&hp.index(r), row)?;
        }
        c.material(scene, &p.key("material"), &hf.material)?;
        if let Some((r, col, j)) = crate::coplanar::heightfield_cell_on_a_plane(hf, &scene.planes) {
            return Err(c.invalid(
                &hp.index(r),
                z_fighting(
                    &format!(
                        "the cell from column {col} of this row to the next row lies flat at \
                         the height of plane[{j}] (closer than {GAP_MM} mm) where it overlaps it"
                    ),
                    "lift the terrain a centimetre above the plane, or sink the plane below it",
                ),
            ));
        }
    }
    for (i, b) in scene.boxes.iter().enumerate() {
        let p = root.key("box").index(i);
        c.pose(&p.key("pose"), &b.pose)?;
        c.positive(&p.key("size_m"), &b.size_m)?;
        c.material(scene, &p.key("material"), &b.material)?;
        if let Some(j) = crate::coplanar::box_in_a_plane(i, &scene.boxes) {
            return Err(c.invalid(
                &p.key("pose"),
                z_fighting(
                    &format!(
                        "shares a surface with box[{j}] (a face closer than {GAP_MM} mm to one \
                         of its faces, facing the same way and overlapping it)"
                    ),
                    "set one a centimetre back, or make them one box",
                ),
            ));
        }
        if let Some(j) = crate::coplanar::box_top_on_a_plane(b, &scene.planes) {
            return Err(c.invalid(
                &p.key("pose"),
                z_fighting(
                    &format!(
                        "has its top at the height of plane[{j}] (closer than {GAP_MM} mm) \
                         where it overlaps it"
                    ),
                    "raise the box a centimetre above the plane, or sink it below",
                ),
            ));
        }
    }
    for (i, cy) in scene.cylinders.iter().enumerate() {
        let p = root.key("cylinder").index(i);
        c.pose(&p.key("pose"), &cy.pose)?;
        c.positive(&p.key("radius_m"), &[cy.radius_m])?;
        c.positive(&p.key("height_m"), &[cy.height_m])?;
        c.material(scene, &p.key("material"), &cy.material)?;
    }
    for (i, b) in scene.billboards.iter().enumerate() {
        let p = root.key("billboard").index(i);
        c.pose(&p.key("pose"), &b.pose)?;
        c.positive(&p.key("size_m"), &b.size_m)?;
        c.material(scene, &p.key("material"), &b.material)?;
        if let Some(other) =
            crate::coplanar::billboard_in_a_plane(i, &scene.billboards, &scene.boxes)
        {
            return Err(c.invalid(
                &p.key("pose"),
                z_fighting(
                    &format!(
                        "lies in {other} (closer than {GAP_MM} mm to its plane, overlapping it)"
                    ),
                    "move it a centimetre off, as a poster hangs off its wall",
                ),
            ));
        }
    }
    for (i, m) in scene.meshes.iter().enumerate() {
        let p = root.key("mesh").index(i);
        c.pose(&p.key("pose"), &m.pose)?;
        c.positive(&p.key("scale"), &[m.scale])?;
        let fp = p.key("file");
        let ext = m.file.extension().and_then(|e| e.to_str());
        if !ext.is_some_and(|e| e.eq_ignore_ascii_case("obj")) {
            return Err(c.invalid(&fp, "mesh must be a Wavefront .obj file"));
        }
        let full = scene.resolve(&m.file);
        if let Err(e) = crate::mesh::load_obj(&full) {
            return Err(c.asset(&fp, e.to_string()));
        }
        c.material(scene, &p.key("material"), &m.material)?;
    }
    for (i, f) in scene.foliage.iter().enumerate() {
        let p = root.key("foliage").index(i);
        c.finite(&p.key("center_m"), &f.center_m)?;
        c.finite(&p.key("yaw_deg"), &[f.yaw_deg])?;
        c.positive(&p.key("radii_m"), &f.radii_m)?;
        c.positive(&p.key("leaf_m"), &[f.leaf_m])?;
        let widest = f.radii_m.iter().copied().fold(0.0, f64::max);
        if f.leaf_m > widest {
            return Err(c.invalid(
                &p.key("leaf_m"),
                format!("a leaf longer than the clump's largest radius ({widest} m)"),
            ));
        }
        if !(1..=crate::foliage::MAX_LEAVES).contains(&f.leaves) {
            return Err(c.invalid(
                &p.key("leaves"),
                format!(
                    "must be in 1..={} (cards in one clump), got {}",
                    crate::foliage::MAX_LEAVES,
                    f.leaves
                ),
            ));
        }
        if !(f.depth > 0.0 && f.depth <= 1.0) {
            return Err(c.invalid(
                &p.key("depth"),
                format!(
                    "the shell's depth is a fraction of the radii in (0, 1], got {}",
                    f.depth
                ),
            ));
        }
        c.in_range(&p.key("shade_spread"), f.shade_spread, 0.0, 0.99)?;
        c.material(scene, &p.key("material"), &f.material)?;
    }
    for (i, o) in scene.occluders.iter().enumerate() {
        let p = root.key("occluder").index(i);
        c.positive(&p.key("size_m"), &o.size_m)?;
        if o.shape == crate::OccluderShape::Cylinder && o.size_m[0] != o.size_m[1] {
            return Err(c.invalid(
                &p.key("size_m"),
                "a cylinder's size_m is [diameter, diameter, height]",
            ));
        }
        c.finite(&p.key("z_m"), &[o.z_m])?;
        c.finite(&p.key("start_time_s"), &[o.start_time_s])?;
        c.material(scene, &p.key("material"), &o.material)?;
        let pp = p.key("path");
        if o.path.len() < 2 {
            return Err(c.invalid(&pp, "an occluder's path needs at least 2 waypoints"));
        }
        for (w, wp) in o.path.iter().enumerate() {
            let wpath = pp.index(w);
            c.finite(&wpath.key("at_m"), &wp.at_m)?;
            c.in_range(&wpath.key("speed_mps"), wp.speed_mps, 0.0, 100.0)?;
            c.in_range(&wpath.key("wait_s"), wp.wait_s, 0.0, 1e9)?;
        }
    }
    // A world with nothing in it renders an empty sky: almost certainly the wrong file
    // (or an empty one). A world of objects without ground is fine to render.
    if scene.object_count() == 0
        && scene.occluders.is_empty()
        && scene.planes.is_empty()
        && scene.ramps.is_empty()
        && scene.heightfields.is_empty()
    {
        return Err(c.invalid(
            &root.key("plane"),
            "the world is empty: add ground ([[plane]], [[ramp]], [[heightfield]]) or objects",
        ));
    }
    Ok(())
}

/// [`crate::coplanar::MIN_GAP_M`] in millimetres, for the messages.
const GAP_MM: f64 = crate::coplanar::MIN_GAP_M * 1e3;

/// The message for two surfaces the depth test cannot order: `what` says which and
/// where, `fix` what to do about it.
fn z_fighting(what: &str, fix: &str) -> String {
    format!(
        "{what}: the depth test cannot tell which is in front, so their textures flicker \
         through each other (z-fighting); {fix}"
    )
}
