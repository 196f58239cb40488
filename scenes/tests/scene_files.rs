//! Loading world files: good ones load, each kind of bad one gives its error, naming the
//! line and the field.

use qualnav_scenes::{Scene, SceneError, TextureName};

const GOOD: &str = r#"
name = "test yard"

[lighting]
sun_elevation_deg = 40
sun_intensity = 0.9

[[lighting.schedule]]
time_s = 10
sun_intensity = 0.2
ambient_intensity = 0.1

[[plane]]
center_m = [0, 0]
size_m = [20, 20]
material = { texture = "asphalt", seed = 3, tile_m = [4, 4] }

[[box]]
pose = { position_m = [5, 0, 0], yaw_deg = 30 }
size_m = [1, 2, 1.5]
material = { texture = "bricks", tint = [0.9, 0.6, 0.5] }

[[occluder]]
shape = "cylinder"
size_m = [0.5, 0.5, 1.7]
material = { texture = "noise" }
start_time_s = 2
path = [{ at_m = [0, -5], speed_mps = 1.0 }, { at_m = [0, 5] }]
"#;

#[test]
fn good_scene_loads_with_its_values() {
    let s = Scene::from_toml_str(GOOD).unwrap();
    assert_eq!(s.name, "test yard");
    assert_eq!(s.planes[0].material.texture, Some(TextureName::Asphalt));
    assert_eq!(s.boxes[0].size_m, [1.0, 2.0, 1.5]);
    assert!(s.boxes[0].collide);
    assert_eq!(s.lighting.sun_elevation_deg, 40.0);
    // Halfway to the first key at 10 s.
    let mid = s.lighting.at(5.0);
    assert!((mid.sun_intensity - 0.55).abs() < 1e-12);
    assert!((s.lighting.at(20.0).sun_intensity - 0.2).abs() < 1e-12);
}

#[test]
fn occluder_follows_its_path_in_time() {
    let s = Scene::from_toml_str(GOOD).unwrap();
    let o = &s.occluders[0];
    assert_eq!(o.pose_at(0.0).position_m, [0.0, -5.0, 0.0]);
    let p = o.pose_at(7.0); // 5 s after start at 1 m/s
    assert!((p.position_m[1] - 0.0).abs() < 1e-12);
    assert!((p.yaw_deg - 90.0).abs() < 1e-12);
    assert_eq!(o.pose_at(100.0).position_m, [0.0, 5.0, 0.0]);
}

fn err(text: &str) -> SceneError {
    match Scene::from_toml_str(text) {
        Ok(_) => panic!("scene should have been rejected:\n{text}"),
        Err(e) => e,
    }
}

/// `text` is rejected as invalid at `field`, on the line holding `to`, saying `says`.
fn assert_invalid(text: &str, to: &str, field: &str, says: &str) {
    let e = err(text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{to}: {e}");
    assert_eq!(e.field(), Some(field), "{to}: {e}");
    assert_eq!(e.line(), Some(line_with(text, to)), "{to}: {e}");
    assert!(e.to_string().contains(says), "{to}: {e}");
}

fn line_with(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn unknown_field_is_rejected_with_line_and_field() {
    let text = GOOD.replace("size_m = [1, 2, 1.5]", "size_m = [1, 2, 1.5]\ncolour = 3");
    let e = err(&text);
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(line_with(&text, "colour = 3")));
    assert!(e.to_string().contains("colour"), "{e}");
}

#[test]
fn unknown_texture_name_is_rejected() {
    let text = GOOD.replace("\"bricks\"", "\"brickz\"");
    let e = err(&text);
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(line_with(&text, "brickz")));
    assert!(e.to_string().contains("brickz"), "{e}");
    assert_eq!(e.field(), Some("box[0].material.texture"), "{e}");
}

#[test]
fn wrong_type_is_rejected() {
    let text = GOOD.replace("sun_intensity = 0.9", "sun_intensity = \"bright\"");
    let e = err(&text);
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(line_with(&text, "\"bright\"")));
    assert_eq!(e.field(), Some("lighting.sun_intensity"), "{e}");
}

#[test]
fn missing_required_field_is_rejected() {
    let text = GOOD.replace("size_m = [1, 2, 1.5]\n", "");
    let e = err(&text);
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert!(e.to_string().contains("size_m"), "{e}");
}

#[test]
fn toml_syntax_error_names_line() {
    let text = GOOD.replace("yaw_deg = 30 }", "yaw_deg = 30");
    let e = err(&text);
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(line_with(&text, "yaw_deg = 30")));
}

#[test]
fn negative_size_is_rejected() {
    let text = GOOD.replace("size_m = [1, 2, 1.5]", "size_m = [1, -2, 1.5]");
    let e = err(&text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("box[0].size_m"));
    assert_eq!(e.line(), Some(line_with(&text, "[1, -2, 1.5]")));
}

#[test]
fn a_billboard_in_a_face_of_a_box_is_rejected_and_one_a_centimetre_off_loads() {
    // GOOD's box (5, 0), turned 30°, 1 m deep: its +x face is 0.5 m out along 30°.
    let yaw = 30f64.to_radians();
    let sheet = |out_m: f64| {
        let (x, y) = (5.0 + out_m * yaw.cos(), out_m * yaw.sin());
        format!(
            "{GOOD}\n[[billboard]]\npose = {{ position_m = [{x:.4}, {y:.4}, 0.2], yaw_deg = 120 }}\n\
             size_m = [0.8, 0.6]\nmaterial = {{ texture = \"noise\" }}\n"
        )
    };
    let text = sheet(0.5);
    assert_invalid(
        &text,
        "yaw_deg = 120",
        "billboard[0].pose",
        "lies in a face of box[0]",
    );
    assert!(err(&text).to_string().contains("z-fighting"));
    let off = Scene::from_toml_str(&sheet(0.51)).unwrap();
    assert_eq!(off.billboards.len(), 1);
}

#[test]
fn a_billboard_overlapping_another_in_its_plane_is_rejected() {
    let text = format!(
        "{GOOD}\n[[billboard]]\npose = {{ position_m = [-3, 2, 0] }}\nsize_m = [1, 2]\n\
         material = {{ texture = \"planks\" }}\n\n[[billboard]]\n\
         pose = {{ position_m = [-2.4, 2, 1] }}\nsize_m = [0.6, 0.5]\n\
         material = {{ texture = \"noise\" }}\n"
    );
    assert_invalid(
        &text,
        "position_m = [-2.4, 2, 1]",
        "billboard[1].pose",
        "lies in billboard[0]",
    );
}

#[test]
fn a_box_flush_with_a_face_of_another_is_rejected_and_one_a_centimetre_back_loads() {
    // A low block in front of GOOD's box (5, 0), turned 30° and 1 m deep: its front (+x)
    // face 0.5 m out along 30°, the block 0.4 m deep, its own +x face at `front_m`.
    let yaw = 30f64.to_radians();
    let block = |front_m: f64| {
        let c = front_m - 0.2;
        let (x, y) = (5.0 + c * yaw.cos(), c * yaw.sin());
        format!(
            "{GOOD}\n[[box]]\npose = {{ position_m = [{x:.4}, {y:.4}, 0], yaw_deg = 30 }}\n\
             size_m = [0.4, 0.8, 0.5]\nmaterial = {{ texture = \"planks\" }}\n"
        )
    };
    let text = block(0.5);
    let pose_line = text.lines().rev().find(|l| l.starts_with("pose")).unwrap();
    assert_invalid(
        &text,
        pose_line,
        "box[1].pose",
        "shares a surface with box[0]",
    );
    assert!(err(&text).to_string().contains("z-fighting"));
    // A centimetre proud of the face, as a book stands out of its shelf: one surface
    // is in front everywhere.
    let proud = Scene::from_toml_str(&block(0.51)).unwrap();
    assert_eq!(proud.boxes.len(), 2);
}

#[test]
fn paving_slabs_overlapping_at_one_height_are_rejected() {
    let slab = |x: f64, yaw: f64, h: f64| {
        format!(
            "[[box]]\npose = {{ position_m = [{x}, -4, 0], yaw_deg = {yaw} }}\n\
             size_m = [1.5, 2.0, {h}]\nmaterial = {{ texture = \"noise\" }}\ncollide = false\n\n"
        )
    };
    let text = format!(
        "{GOOD}\n{}{}",
        slab(-3.0, 10.0, 0.01),
        slab(-1.8, 14.0, 0.01)
    );
    assert_invalid(
        &text,
        "position_m = [-1.8, -4, 0], yaw_deg = 14",
        "box[2].pose",
        "shares a surface with box[1]",
    );
    // Their tops 3 mm apart: the higher one shows where they overlap.
    let stepped = format!(
        "{GOOD}\n{}{}",
        slab(-3.0, 10.0, 0.01),
        slab(-1.8, 14.0, 0.013)
    );
    assert_eq!(Scene::from_toml_str(&stepped).unwrap().boxes.len(), 3);
}

#[test]
fn a_box_whose_top_is_flush_with_the_ground_is_rejected_and_one_raised_loads() {
    // A rug on GOOD's ground (z = 0): sunk so that its top is at the ground's height,
    // then laid on it, a centimetre thick.
    let rug = |z: f64, h: f64| {
        format!(
            "{GOOD}\n[[box]]\npose = {{ position_m = [-4, 3, {z}], yaw_deg = 20 }}\n\
             size_m = [2, 1.5, {h}]\nmaterial = {{ texture = \"noise\" }}\ncollide = false\n"
        )
    };
    let text = rug(-0.005, 0.005);
    assert_invalid(
        &text,
        "position_m = [-4, 3, -0.005]",
        "box[1].pose",
        "has its top at the height of plane[0]",
    );
    assert!(err(&text).to_string().contains("z-fighting"));
    assert_eq!(
        Scene::from_toml_str(&rug(0.0, 0.01)).unwrap().boxes.len(),
        2
    );
}

#[test]
fn ground_planes_overlapping_at_one_height_are_rejected_and_a_kerb_step_loads() {
    let patch = |z: &str| {
        format!(
            "{GOOD}\n[[plane]]\ncenter_m = [8, 0]\nsize_m = [10, 4]\nz_m = {z}\n\
             material = {{ texture = \"grass\" }}\n"
        )
    };
    let text = patch("0.0");
    assert_invalid(
        &text,
        "z_m = 0.0",
        "plane[1].z_m",
        "overlaps plane[0] at its height",
    );
    assert!(err(&text).to_string().contains("z-fighting"));
    assert_eq!(
        Scene::from_toml_str(&patch("0.01")).unwrap().planes.len(),
        2
    );
}

#[test]
fn terrain_flat_at_the_grounds_height_is_rejected_and_terrain_rising_from_it_loads() {
    // A heightfield over GOOD's ground (z = 0) whose second row starts a cell that lies
    // flat on the ground; then one whose cell rises 2 cm at one corner.
    let terrain = |second_row: &str| {
        format!(
            "{GOOD}\n[[heightfield]]\norigin_m = [-8, -8]\ncell_m = 1\nheights_m = [\n  \
             [0.2, 0.1, 0.3],\n  {second_row},\n  [0.0, 0.001, 0.2],\n]\n\
             material = {{ texture = \"grass\" }}\n"
        )
    };
    let text = terrain("[0.0, 0.0, 0.1]");
    assert_invalid(
        &text,
        "[0.0, 0.0, 0.1]",
        "heightfield[0].heights_m[1]",
        "column 0 of this row to the next row lies flat at the height of plane[0]",
    );
    assert!(err(&text).to_string().contains("z-fighting"));
    let rising = terrain("[0.0, 0.02, 0.1]");
    assert_eq!(Scene::from_toml_str(&rising).unwrap().heightfields.len(), 1);
}

#[test]
fn out_of_range_light_is_rejected() {
    let text = GOOD.replace("sun_elevation_deg = 40", "sun_elevation_deg = 120");
    let e = err(&text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("lighting.sun_elevation_deg"));
    assert_eq!(e.line(), Some(line_with(&text, "= 120")));
}

#[test]
fn fill_light_is_read_and_its_bad_values_are_rejected() {
    let with = |fill: &str| {
        GOOD.replace(
            "sun_intensity = 0.9",
            &format!("sun_intensity = 0.9\nfill = {{ {fill} }}"),
        )
    };
    let s = Scene::from_toml_str(&with(
        "azimuth_deg = 90, elevation_deg = 60, intensity = 0.3",
    ))
    .unwrap();
    let fill = s.lighting.fill.expect("fill light");
    let d = fill.direction();
    assert!(d[0].abs() < 1e-12 && (d[1] - 0.5).abs() < 1e-12, "{d:?}");
    assert!((d[2] - 60f64.to_radians().sin()).abs() < 1e-12, "{d:?}");
    assert_eq!(fill.intensity, 0.3);
    assert_eq!(Scene::from_toml_str(GOOD).unwrap().lighting.fill, None);

    for (fill, field, says) in [
        (
            "azimuth_deg = 0, elevation_deg = -10, intensity = 0.3",
            "lighting.fill.elevation_deg",
            "must be in 0..=90, got -10",
        ),
        (
            "azimuth_deg = 0, elevation_deg = 30, intensity = -1",
            "lighting.fill.intensity",
            "must be in 0..=100, got -1",
        ),
        (
            "azimuth_deg = 0, elevation_deg = 30, intensity = 1e9",
            "lighting.fill.intensity",
            "must be in 0..=100, got 1000000000",
        ),
    ] {
        assert_invalid(&with(fill), "fill = ", field, says);
    }
    // A missing or misspelt key is refused by name, not defaulted.
    for (fill, says) in [
        (
            "azimuth_deg = 0, elevation_deg = 30",
            "missing field `intensity`",
        ),
        (
            "azimuth_deg = 0, elevation_deg = 30, intensity = 0.3, colour = 1",
            "unknown field `colour`",
        ),
    ] {
        let text = with(fill);
        let e = err(&text);
        assert!(e.to_string().contains(says), "{e}");
        assert_eq!(e.line(), Some(line_with(&text, "fill = ")), "{e}");
    }
}

#[test]
fn schedule_out_of_order_is_rejected() {
    let text = format!("{GOOD}\n[[lighting.schedule]]\ntime_s = 5\n").replace(
        "[[plane]]",
        "[[lighting.schedule]]\ntime_s = 5\n\n[[plane]]",
    );
    let e = err(&text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("lighting.schedule[1].time_s"), "{e}");
}

#[test]
fn short_occluder_path_is_rejected() {
    let text = GOOD.replace(", { at_m = [0, 5] }]", "]");
    let e = err(&text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("occluder[0].path"));
    assert_eq!(e.line(), Some(line_with(&text, "path = ")));
}

#[test]
fn material_without_texture_or_image_is_rejected() {
    let text = GOOD.replace("{ texture = \"noise\" }", "{ seed = 4 }");
    let e = err(&text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("occluder[0].material"));
}

#[test]
fn missing_image_file_is_rejected() {
    let text = GOOD.replace(
        "{ texture = \"noise\" }",
        "{ image = \"nowhere/poster.png\" }",
    );
    let e = err(&text);
    assert!(matches!(e, SceneError::Asset { .. }), "{e}");
    assert_eq!(e.field(), Some("occluder[0].material.image"));
    assert!(e.to_string().contains("poster.png"), "{e}");
}

#[test]
fn ragged_heightfield_is_rejected() {
    let text = format!(
        "{GOOD}\n[[heightfield]]\norigin_m = [0, 0]\ncell_m = 1\nheights_m = [[0, 0], [0]]\nmaterial = {{ texture = \"grass\" }}\n"
    );
    let e = err(&text);
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("heightfield[0].heights_m[1]"));
}

#[test]
fn load_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, GOOD.replace("= [1, 2, 1.5]", "= [0, 2, 1.5]")).unwrap();
    let e = Scene::load(&path).unwrap_err();
    assert!(e.to_string().contains("bad.toml"), "{e}");
    let missing = Scene::load(dir.path().join("none.toml")).unwrap_err();
    assert!(matches!(missing, SceneError::Io { .. }));
}

#[test]
fn every_world_file_loads() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") && !path.ends_with("Cargo.toml") {
            let s = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(!s.name.is_empty(), "{} has no name", path.display());
            n += 1;
        }
    }
    assert!(n >= 7, "expected the world files in scenes/, found {n}");
}

fn world(file: &str) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    Scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Whether ground point `p` lies inside the footprint of a box at least `min_height_m`
/// tall.
fn inside_a_box(s: &Scene, p: [f64; 2], min_height_m: f64) -> bool {
    s.boxes.iter().any(|b| {
        let (sin, cos) = b.pose.yaw_deg.to_radians().sin_cos();
        let (dx, dy) = (p[0] - b.pose.position_m[0], p[1] - b.pose.position_m[1]);
        // Into the box's own axes.
        let (lx, ly) = (cos * dx + sin * dy, -sin * dx + cos * dy);
        b.size_m[2] >= min_height_m && lx.abs() < b.size_m[0] / 2.0 && ly.abs() < b.size_m[1] / 2.0
    })
}

/// Whether the ground-level sight line from `a` to `b` passes through a box at least
/// `min_height_m` tall (sampled every 5 cm).
fn sight_blocked(s: &Scene, a: [f64; 2], b: [f64; 2], min_height_m: f64) -> bool {
    let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.05).ceil() as usize;
    (1..n).any(|i| {
        let f = i as f64 / n as f64;
        let p = [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f];
        inside_a_box(s, p, min_height_m)
    })
}

/// When and where an occluder first crosses the line y = 0 (the campus route's first
/// leg), sampled every 10 ms over its first `span_s` seconds of motion.
fn crossing_of_y0(o: &qualnav_scenes::Occluder, span_s: f64) -> (f64, f64) {
    let mut previous = o.pose_at(o.start_time_s).position_m;
    let steps = (span_s / 0.01) as usize;
    for i in 1..=steps {
        let t = o.start_time_s + i as f64 * 0.01;
        let p = o.pose_at(t).position_m;
        if (previous[1] > 0.0) != (p[1] > 0.0) {
            return (t, p[0]);
        }
        previous = p;
    }
    panic!("{} never crosses y = 0", o.name);
}

#[test]
fn campus_occluders_are_hidden_until_they_cross_the_route_in_front_of_the_replay() {
    // experiments/dynamic-objects.toml replays the sidewalk y = 0 eastwards from x = 0
    // at 0.35 m/s: at x - 4 m (four metres short of the crossing) after (x - 4) / 0.35 s.
    let s = world("campus.toml");
    assert!(s.occluders.len() >= 3, "pedestrian (two parts) and van");
    let replay_mps = 0.35;
    for o in &s.occluders {
        let start = o.pose_at(0.0).position_m;
        // Before it moves it stands inside a building, invisible to the teach.
        assert!(
            inside_a_box(&s, [start[0], start[1]], o.size_m[2] + o.z_m),
            "{} waits at {start:?}, not inside a building",
            o.name
        );
        assert_eq!(o.pose_at(o.start_time_s).position_m, start);
        let (t, x) = crossing_of_y0(o, 60.0);
        let robot_x = replay_mps * t;
        let ahead = x - robot_x;
        assert!(
            (3.0..6.0).contains(&ahead),
            "{} crosses the route at x = {x:.1}, t = {t:.1} s: {ahead:.1} m ahead of the              replaying robot (at x = {robot_x:.1})",
            o.name
        );
        // The teach (0.75 m/s) was well past that place by then.
        assert!(0.75 * o.start_time_s > x + 5.0, "{}", o.name);
        // Where it ends up, nothing on the first leg can see it: behind the camera
        // (west of the robot by then) or behind a building.
        let end = o.pose_at(1e6).position_m;
        if end[0] > robot_x {
            for k in 0..=40 {
                let from = [k as f64, 0.0];
                assert!(
                    sight_blocked(&s, from, [end[0], end[1]], 2.0),
                    "{} parked at {end:?} is in sight from {from:?}",
                    o.name
                );
            }
        }
    }
    let names: Vec<&str> = s.occluders.iter().map(|o| o.name.as_str()).collect();
    assert!(names.iter().any(|n| n.contains("pedestrian")), "{names:?}");
    assert!(names.iter().any(|n| n.contains("van")), "{names:?}");
    // The pedestrian first, the van later (Fig. 11: frames 265 and 684).
    let first = |needle: &str| {
        s.occluders
            .iter()
            .filter(|o| o.name.contains(needle))
            .map(|o| crossing_of_y0(o, 60.0).0)
            .fold(f64::MAX, f64::min)
    };
    assert!(first("pedestrian") + 30.0 < first("van"));
}

#[test]
fn trees_world_is_mostly_foliage() {
    // The failure case needs leaves to fill the view: most of the world's objects are
    // foliage (crowns, bushes, foliage walls).
    let s = world("trees.toml");
    let foliage = |m: &qualnav_scenes::Material| m.texture == Some(TextureName::Foliage);
    let n_foliage = s.boxes.iter().filter(|b| foliage(&b.material)).count()
        + s.cylinders.iter().filter(|c| foliage(&c.material)).count()
        + s.billboards.iter().filter(|b| foliage(&b.material)).count();
    assert!(
        n_foliage * 2 > s.object_count() && n_foliage > 200,
        "{n_foliage} foliage objects of {}",
        s.object_count()
    );
}

#[test]
fn woods_world_is_the_trees_path_with_leaves_at_depth_beside_it() {
    // The same path, trunks and ground as trees.toml; every bush, every foliage wall and
    // every crown within 8 m of the path is a clump of leaf cards (all of them within
    // 12 m of it, the wall of trees at its end included), the farther crowns stay
    // textured solids.
    let (trees, woods) = (world("trees.toml"), world("woods.toml"));
    assert_eq!(woods.planes, trees.planes);
    let solid = |s: &Scene| {
        s.cylinders
            .iter()
            .filter(|c| c.material.texture != Some(TextureName::Foliage))
            .count()
    };
    assert_eq!(solid(&woods), solid(&trees), "trunks");
    let near = |f: &qualnav_scenes::Foliage| {
        let [x, y, _] = f.center_m;
        (0..=500).any(|t| {
            let px = -5.0 + t as f64 / 10.0;
            let py = 1.5 * (std::f64::consts::TAU * px / 30.0).sin();
            (x - px).hypot(y - py) < 12.0
        })
    };
    assert!(woods.foliage.len() > 100, "{} clumps", woods.foliage.len());
    assert!(woods.foliage.iter().all(near));
    let leaves: u32 = woods.foliage.iter().map(|f| f.leaves).sum();
    assert!(leaves > 20_000, "{leaves} leaf cards");
}

#[test]
fn an_array_with_an_extra_element_is_rejected() {
    let text = GOOD.replace("size_m = [1, 2, 1.5]", "size_m = [14, 0.2, 3, 99]");
    let e = err(&text);
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(line_with(&text, "[14, 0.2, 3, 99]")));
    assert!(e.to_string().contains("exactly 3"), "{e}");
}

#[test]
fn sizes_too_large_to_draw_are_rejected_with_their_unit() {
    for (from, to, needle) in [
        ("size_m = [1, 2, 1.5]", "size_m = [1e308, 1, 1]", "1e308"),
        ("size_m = [20, 20]", "size_m = [1e9, 20]", "1e9"),
        (
            "size_m = [0.5, 0.5, 1.7]",
            "size_m = [0.5, 0.5, 1e308]",
            "1e308",
        ),
    ] {
        let text = GOOD.replace(from, to);
        let e = err(&text);
        assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
        assert_eq!(e.line(), Some(line_with(&text, needle)), "{e}");
        assert!(e.to_string().contains("10000 m"), "{e}");
    }
    let ramp = format!(
        "{GOOD}\n[[ramp]]\npose = {{ position_m = [0, 0, 0] }}\nwidth_m = 3\nlength_m = 10\nrise_m = 1e300\nmaterial = {{ texture = \"noise\" }}\n"
    );
    let e = Scene::from_toml_str(&ramp).expect_err("a ramp 1e300 m high");
    assert!(e.field().is_some_and(|f| f.contains("rise_m")), "{e}");
}

#[test]
fn an_empty_world_is_rejected() {
    let e = err("");
    assert!(matches!(e, SceneError::Invalid { .. }), "{e}");
    assert!(e.to_string().contains("the world is empty"), "{e}");
}

#[test]
fn non_finite_numbers_are_rejected_wherever_they_are() {
    let text = GOOD.replace("yaw_deg = 30", "yaw_deg = nan");
    let e = err(&text);
    assert_eq!(e.line(), Some(line_with(&text, "yaw_deg = nan")), "{e}");
    assert!(e.to_string().contains("finite"), "{e}");
}

const FOLIAGE: &str = r#"
[[plane]]
center_m = [0, 0]
size_m = [20, 20]
material = { texture = "grass" }

[[foliage]]
center_m = [5, 0, 3]
radii_m = [2, 2, 2.5]
leaf_m = 0.3
leaves = 800
material = { texture = "foliage", seed = 3 }

[[foliage]]
center_m = [-5, 0, 1]
radii_m = [3, 1, 1]
leaf_m = 0.2
leaves = 600
depth = 0.3
shade_spread = 0.2
seed = 9
material = { texture = "foliage" }
"#;

#[test]
fn foliage_clumps_load_with_their_defaults() {
    let s = Scene::from_toml_str(FOLIAGE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.foliage.len(), 2);
    assert_eq!(s.object_count(), 2);
    let (a, b) = (&s.foliage[0], &s.foliage[1]);
    assert_eq!((a.depth, a.shade_spread, a.seed), (0.4, 0.3, 0));
    assert_eq!((b.depth, b.shade_spread, b.seed), (0.3, 0.2, 9));
    assert_eq!(a.leaves().len(), 800);
}

#[test]
fn bad_foliage_is_rejected_naming_the_field_and_its_line() {
    for (from, to, field, says) in [
        ("leaves = 800", "leaves = 0", "foliage[0].leaves", "1..="),
        (
            "leaves = 800",
            "leaves = 5000000",
            "foliage[0].leaves",
            "1..=",
        ),
        (
            "leaf_m = 0.3",
            "leaf_m = 2.6",
            "foliage[0].leaf_m",
            "largest radius",
        ),
        (
            "leaf_m = 0.3",
            "leaf_m = 0",
            "foliage[0].leaf_m",
            "greater than 0",
        ),
        (
            "radii_m = [2, 2, 2.5]",
            "radii_m = [2, -2, 2.5]",
            "foliage[0].radii_m",
            "greater than 0",
        ),
        ("depth = 0.3", "depth = 0", "foliage[1].depth", "(0, 1]"),
        ("depth = 0.3", "depth = 1.5", "foliage[1].depth", "(0, 1]"),
        (
            "shade_spread = 0.2",
            "shade_spread = 1",
            "foliage[1].shade_spread",
            "0..=0.99",
        ),
    ] {
        assert_invalid(&FOLIAGE.replace(from, to), to, field, says);
    }
    // A missing field and a negative count are the parser's to catch.
    let e = err(&FOLIAGE.replace("leaves = 600\n", ""));
    assert!(e.to_string().contains("leaves"), "{e}");
    let e = err(&FOLIAGE.replace("leaves = 800", "leaves = -3"));
    assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    assert_eq!(e.field(), Some("foliage[0].leaves"), "{e}");
}

#[test]
fn wind_loads_with_its_default_period_and_only_where_given() {
    let calm = Scene::from_toml_str(FOLIAGE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(calm.wind, None);
    let text = format!("{FOLIAGE}\n[wind]\nsway_m = 0.05\n");
    let s = Scene::from_toml_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let w = s.wind.expect("a wind");
    assert_eq!((w.sway_m, w.period_s), (0.05, 1.0));
    // The wind moves the cards, not where they are.
    assert_eq!(
        s.foliage[0]
            .leaves()
            .iter()
            .map(|l| l.center_m)
            .collect::<Vec<_>>(),
        calm.foliage[0]
            .leaves()
            .iter()
            .map(|l| l.center_m)
            .collect::<Vec<_>>()
    );
}

#[test]
fn bad_wind_is_rejected_naming_the_field_and_its_line() {
    let base = format!("{FOLIAGE}\n[wind]\nsway_m = 0.05\nperiod_s = 2\n");
    for (from, to, field, says) in [
        ("sway_m = 0.05", "sway_m = -0.1", "wind.sway_m", "0..=1"),
        ("sway_m = 0.05", "sway_m = 3", "wind.sway_m", "0..=1"),
        ("period_s = 2", "period_s = 0", "wind.period_s", "0.1..=600"),
        ("period_s = 2", "period_s = nan", "wind.period_s", "finite"),
    ] {
        assert_invalid(&base.replace(from, to), to, field, says);
    }
    let e = err(&base.replace("sway_m = 0.05\n", ""));
    assert!(e.to_string().contains("sway_m"), "{e}");
    let e = err(&base.replace("period_s = 2", "gusts = 2"));
    assert!(e.to_string().contains("gusts"), "{e}");
}

#[test]
fn wind_in_a_world_without_foliage_is_rejected() {
    let text = format!("{GOOD}\n[wind]\nsway_m = 0.05\n");
    assert_invalid(&text, "[wind]", "wind", "[[foliage]]");
}

#[test]
fn the_corridor_corner_is_bare_but_for_its_end_wall_and_the_diagnostic_barer() {
    // Within 1.6 m of the corner (x > 16, y < 2.8) the corridor's side walls are bare
    // paint and nothing but the skirting hangs on them; the end wall the first leg
    // drives towards (x = 20.1) keeps the painted-wall texture's notices, and ceiling
    // lamps (a fill light) light the hallway. The diagnostic has that end wall bare too
    // and no lamps. Elsewhere the two are the same hallway.
    let (corridor, bare) = (world("corridor.toml"), world("corridor-bare-corner.toml"));
    assert_eq!(bare.planes, corridor.planes);
    assert!(corridor.lighting.fill.is_some());
    let unlit = qualnav_scenes::Lighting {
        fill: None,
        ..corridor.lighting.clone()
    };
    assert_eq!(bare.lighting, unlit);
    let at_corner = |[x, y, _]: [f64; 3]| x > 16.0 && y < 2.8;
    // The walls (upright, not turned) whose footprint reaches into that square, and
    // whether each is the end wall.
    let walls_at_corner = |s: &Scene| -> Vec<(bool, Option<TextureName>)> {
        s.boxes
            .iter()
            .filter(|b| {
                let ([x, y, _], [sx, sy, h]) = (b.pose.position_m, b.size_m);
                assert_eq!(b.pose.yaw_deg, 0.0);
                h > 2.0 && x + sx / 2.0 > 16.0 && y - sy / 2.0 < 2.8
            })
            .map(|b| (b.pose.position_m[0] > 20.0, b.material.texture))
            .collect()
    };
    for (s, end_wall) in [
        (&corridor, Some(TextureName::PaintedWall)),
        (&bare, Some(TextureName::Paint)),
    ] {
        let walls = walls_at_corner(s);
        assert!(walls.len() >= 4, "{walls:?}");
        for (is_end, texture) in walls {
            let want = if is_end {
                end_wall
            } else {
                Some(TextureName::Paint)
            };
            assert_eq!(texture, want, "{}", s.name);
        }
        let hung_at_corner = s
            .billboards
            .iter()
            .filter(|b| b.size_m[1] > 0.2 && at_corner(b.pose.position_m))
            .count();
        assert_eq!(hung_at_corner, 0, "{}", s.name);
    }
    let doors = |s: &Scene| {
        s.billboards
            .iter()
            .filter(|b| b.material.texture == Some(TextureName::Planks))
            .map(|b| b.pose.position_m)
            .collect::<Vec<_>>()
    };
    assert_eq!(doors(&bare), doors(&corridor));
}
