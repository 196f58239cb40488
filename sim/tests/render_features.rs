//! The renderer's remaining features against their models (issue 4): the equidistant
//! fisheye lens, motion blur from a turning camera, heightfield ground, OBJ triangle
//! meshes and image (PNG) textures, cloud shadows, each rendered headless and measured against the
//! position the camera model predicts; bad mesh and image files give errors naming the
//! file. Mesa llvmpipe/lavapipe (WGPU_BACKEND=gl|vulkan), one device per test binary.

mod common;

use std::path::{Path, PathBuf};

use qualnav_scenes::{Scene, SceneError};
use qualnav_sim::camera::{CameraModel, Lens, MotionBlur, Mount, Pose3, srgb_decode, srgb_encode};
use qualnav_sim::render::{Frame, RenderError, Renderer};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// Parses a test scene whose relative asset paths resolve against `base_dir`.
fn scene_in(text: &str, base_dir: &Path) -> Scene {
    Scene::parse(text, Path::new("test-scene.toml"), base_dir.to_path_buf())
        .unwrap_or_else(|e| panic!("test scene: {e}"))
}

fn scene(text: &str) -> Scene {
    scene_in(text, &fixtures())
}

/// A fresh scratch directory for files a test writes.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("render_features-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A noiseless, vignetting-free pinhole camera with fixed gain, anti-aliased over the
/// pixel area so edges land with sub-pixel precision.
fn exact_camera(hfov_deg: f64) -> CameraModel {
    CameraModel {
        hfov_deg,
        supersample: 4,
        ..CameraModel::ideal()
    }
}

/// Where the camera (on a robot at `world_from_robot`) images world point `p`.
fn project(camera: &CameraModel, world_from_robot: &Pose3, p: [f64; 3]) -> [f64; 2] {
    let world_from_camera = world_from_robot.compose(&camera.mount.robot_from_camera());
    camera
        .project(world_from_camera.inverse().transform_point(p))
        .expect("point in front of the camera")
}

fn render(scene: &Scene, camera: &CameraModel, pose: &Pose3) -> Frame {
    let mut r = Renderer::new(scene, camera).unwrap_or_else(|e| panic!("renderer: {e}"));
    r.render(pose, 0.0).unwrap()
}

/// Linear radiance of an 8-bit sRGB value.
fn linear(v: u8) -> f64 {
    srgb_decode(v as f64 / 255.0)
}

fn gray_row(f: &Frame, row: usize) -> Vec<f64> {
    (0..f.gray.width())
        .map(|x| linear(f.gray.get(x, row).unwrap()))
        .collect()
}

fn gray_column(f: &Frame, col: usize) -> Vec<f64> {
    (0..f.gray.height())
        .map(|y| linear(f.gray.get(col, y).unwrap()))
        .collect()
}

/// Channel `c` (0 = red) of the RGB frame along `row`, linear.
fn rgb_row(f: &Frame, row: usize, c: usize) -> Vec<f64> {
    let w = f.gray.width();
    (0..w)
        .map(|x| linear(f.rgba[(row * w + x) * 4 + c]))
        .collect()
}

/// Every place where `profile` (values at pixel centres `i + 0.5`) crosses `level`,
/// interpolated between pixel centres, with the direction (true = rising).
fn crossings(profile: &[f64], level: f64) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for i in 0..profile.len() - 1 {
        let (a, b) = (profile[i], profile[i + 1]);
        if (a < level) != (b < level) {
            out.push((i as f64 + 0.5 + (level - a) / (b - a), b > a));
        }
    }
    out
}

/// The one crossing of `level` in `profile`, in the given direction.
fn crossing(profile: &[f64], level: f64, rising: bool) -> f64 {
    let all: Vec<f64> = crossings(profile, level)
        .into_iter()
        .filter(|&(_, r)| r == rising)
        .map(|(x, _)| x)
        .collect();
    assert_eq!(
        all.len(),
        1,
        "expected one {} crossing of {level}: {all:?} in {profile:?}",
        if rising { "rising" } else { "falling" }
    );
    all[0]
}

/// Mean of the black→white crossings of the two rows straddling the principal point.
fn edge_at_centre_rows(f: &Frame) -> f64 {
    let h = f.gray.height();
    (crossing(&gray_row(f, h / 2 - 1), 0.5, true) + crossing(&gray_row(f, h / 2), 0.5, true)) / 2.0
}

#[test]
fn fisheye_edge_lands_where_r_equals_f_theta() {
    // The edge 3.7 m left of the axis at 5.3 m from the camera: about 35° off axis,
    // where r = f θ and the pinhole's f tan θ differ by about 16 px.
    let edge_y = 3.7;
    let cam = CameraModel {
        lens: Lens::Fisheye,
        supersample: 3,
        ..exact_camera(100.0)
    };
    let pose = Pose3::IDENTITY;
    let edge = [5.5, edge_y, cam.mount.height_m];
    let predicted = project(&cam, &pose, edge)[0];
    // The model itself, by hand: the edge's angle off the optical axis times f.
    let p_cam = [
        -edge_y,
        0.0,
        edge[0] - cam.mount.forward_m, // depth along the axis
    ];
    let theta = p_cam[0].atan2(p_cam[2]);
    let f = cam.focal_px();
    assert!((predicted - (160.0 + f * theta)).abs() < 1e-9);
    let pinhole = 160.0 + f * theta.tan();
    assert!(
        (predicted - pinhole).abs() > 10.0,
        "fisheye {predicted:.2} vs pinhole {pinhole:.2}: too close to tell apart"
    );
    let measured = edge_at_centre_rows(&render(&scene_of_edge(edge_y), &cam, &pose));
    eprintln!("fisheye edge: measured {measured:.3}, r = fθ {predicted:.3}, pinhole {pinhole:.3}");
    assert!(
        (measured - predicted).abs() < 0.5,
        "edge at {measured:.3}, fisheye model predicts {predicted:.3} (pinhole {pinhole:.3})"
    );
}

/// Cloud shadows on plain white ground seen straight down from 20 m: the shaded parts
/// receive `1 - darkness` of the sun (ambient unchanged), and the pattern drifts with the
/// wind: 3 s at 2 m/s later it stands 6 m further along +x, i.e. 6 m × f / 20 m pixels up
/// the image (the camera's top edge faces +x), and not sideways.
#[test]
fn cloud_shadows_darken_by_their_darkness_and_drift_with_the_wind() {
    let (sun, ambient, darkness, elevation_deg) = (0.5, 0.2, 0.6, 60.0f64);
    let s = scene(&format!(
        r#"
        [lighting]
        sun_elevation_deg = {elevation_deg}
        sun_intensity = {sun}
        ambient_intensity = {ambient}
        [lighting.clouds]
        cover = 0.5
        scale_m = 8
        velocity_mps = [2, 0]
        darkness = {darkness}
        seed = 5
        [[plane]]
        center_m = [0, 0]
        size_m = [400, 400]
        material = {{ texture = "plain" }}
        "#
    ));
    let cam = CameraModel {
        mount: Mount {
            forward_m: 0.0,
            left_m: 0.0,
            height_m: 20.0,
            pitch_down_deg: 90.0,
        },
        ..exact_camera(60.0)
    };
    let mut r = Renderer::new(&s, &cam).unwrap();
    let a = r.render(&Pose3::IDENTITY, 0.0).unwrap();
    let b = r.render(&Pose3::IDENTITY, 3.0).unwrap();
    let (w, h) = (a.gray.width(), a.gray.height());
    let lin = |f: &Frame, x: usize, y: usize| linear(f.gray.get(x, y).unwrap());

    // Darkness: the brightest and darkest ground against the lighting model.
    let mut values: Vec<f64> = (0..w * h).map(|i| lin(&a, i % w, i / w)).collect();
    values.sort_by(f64::total_cmp);
    let (shaded, lit) = (values[values.len() / 50], values[values.len() * 49 / 50]);
    let direct = sun * elevation_deg.to_radians().sin();
    let lit_model = ambient + direct;
    let shaded_model = ambient + direct * (1.0 - darkness);
    eprintln!(
        "clouds: lit {lit:.4} (model {lit_model:.4}), shaded {shaded:.4} (model {shaded_model:.4})"
    );
    assert!(
        (lit - lit_model).abs() < 0.02 * lit_model,
        "lit ground {lit:.4} vs {lit_model:.4}"
    );
    assert!(
        (shaded - shaded_model).abs() < 0.03 * shaded_model,
        "cloud-shaded ground {shaded:.4} vs {shaded_model:.4}"
    );

    // Drift: the shift (dx, dy) with b(x, y) = a(x + dx, y + dy) that fits best; dy > 0
    // means the pattern moved up the image.
    let predicted_px = 6.0 * cam.focal_px() / 20.0;
    let mismatch = |dx: i64, dy: i64| {
        let (mut sum, mut n) = (0.0, 0usize);
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let (x0, y0) = (x + dx, y + dy);
                if x0 >= 0 && y0 >= 0 && (x0 as usize) < w && (y0 as usize) < h {
                    sum +=
                        (lin(&b, x as usize, y as usize) - lin(&a, x0 as usize, y0 as usize)).abs();
                    n += 1;
                }
            }
        }
        sum / n as f64
    };
    let mut best = (f64::INFINITY, 0, 0);
    for dy in -110..=110 {
        for dx in (-6..=6).step_by(2) {
            let m = mismatch(dx, dy);
            if m < best.0 {
                best = (m, dx, dy);
            }
        }
    }
    let (m, dx, dy) = best;
    eprintln!(
        "clouds: drift {dy} rows, {dx} columns (predicted {predicted_px:.1} rows), mismatch {m:.4} vs {:.4} unshifted",
        mismatch(0, 0)
    );
    assert!(
        (dy as f64 - predicted_px).abs() <= 2.0 && dx == 0,
        "pattern moved {dy} rows up, {dx} columns; the wind predicts {predicted_px:.1} rows up"
    );
    assert!(
        m < 0.2 * mismatch(0, 0),
        "shifted frames still differ: {m:.4}"
    );
}

/// The width of the smeared edge on the centre row: from the first sub-frame's copy of
/// the edge (half a step up the staircase) to the last (half a step below white).
fn smear(f: &Frame, steps: u32) -> (f64, f64, usize) {
    let row = gray_row(f, f.gray.height() / 2);
    let half_step = 0.5 / steps as f64;
    let first = crossing(&row, half_step, true);
    let last = crossing(&row, 1.0 - half_step, true);
    // Pixels strictly between black and white.
    let grey = row.iter().filter(|&&v| v > 0.03 && v < 0.97).count();
    (first, last, grey)
}

#[test]
fn motion_blur_smears_an_edge_over_the_turn_during_the_exposure() {
    let s = scene_of_edge(0.0);
    let rate_dps = 60.0;
    let frame_dt_s = 1.0 / 15.0;
    let exposure_s = 1.0 / 30.0;
    let samples = 8;
    let blur = MotionBlur {
        exposure_s,
        samples,
    };
    // Turning left at 60°/s; the second frame ends the exposure at yaw +1°, so the
    // exposure spans yaw -1°..+1° and the edge's copies straddle the image centre.
    let end_yaw = 1.0;
    let yaw_at = |t: f64| end_yaw - rate_dps * (frame_dt_s - t);
    let run = |cam: &CameraModel, turning: bool| {
        let mut r = Renderer::new(&s, cam).unwrap();
        let pose = |t: f64| Pose3::from_ground(0.0, 0.0, if turning { yaw_at(t) } else { end_yaw });
        r.render(&pose(0.0), 0.0).unwrap();
        r.render(&pose(frame_dt_s), frame_dt_s).unwrap()
    };
    // The optical centre on the turning axis (no lever arm), so the turn is a pure
    // rotation of the camera and the rule of thumb below holds exactly.
    let on_axis = |cam: CameraModel| CameraModel {
        mount: Mount {
            forward_m: 0.0,
            ..cam.mount
        },
        ..cam
    };
    let blurred_cam = on_axis(CameraModel {
        motion_blur: Some(blur),
        ..exact_camera(60.0)
    });
    let edge = [5.5, 0.0, blurred_cam.mount.height_m];
    let u_of_yaw =
        |cam: &CameraModel, yaw: f64| project(cam, &Pose3::from_ground(0.0, 0.0, yaw), edge)[0];
    let start_u = u_of_yaw(&blurred_cam, end_yaw - rate_dps * exposure_s);
    let end_u = u_of_yaw(&blurred_cam, end_yaw);
    let predicted_width = end_u - start_u;
    // The rule of thumb: angular rate × exposure × focal length in pixels.
    let rule = (rate_dps * exposure_s).to_radians() * blurred_cam.focal_px();
    assert!(
        (predicted_width - rule).abs() < 0.05,
        "{predicted_width} vs {rule}"
    );

    let (first, last, grey) = smear(&run(&blurred_cam, true), samples);
    let width = last - first;
    eprintln!(
        "motion blur: edge smeared {first:.2}..{last:.2} = {width:.2} px, predicted \
         {start_u:.2}..{end_u:.2} = {predicted_width:.2} px ({grey} grey pixels)"
    );
    assert!(
        (first - start_u).abs() < 0.5 && (last - end_u).abs() < 0.5,
        "smear {first:.2}..{last:.2}, predicted {start_u:.2}..{end_u:.2}"
    );
    assert!(
        (width - predicted_width).abs() < 0.5,
        "smear width {width:.2} px, predicted {predicted_width:.2} px"
    );
    assert!(
        grey >= 8,
        "a {width:.1} px smear must leave grey pixels: {grey}"
    );

    // Blur off, same turn: a sharp edge where the exposure ends.
    let sharp_cam = on_axis(exact_camera(60.0));
    let f = run(&sharp_cam, true);
    let (first, last, grey) = smear(&f, samples);
    let mid = edge_at_centre_rows(&f);
    eprintln!("no blur: edge at {mid:.2} ({first:.2}..{last:.2}, {grey} grey pixels)");
    assert!(
        grey <= 2,
        "without blur the edge must stay sharp: {grey} grey pixels"
    );
    // One anti-aliased pixel between black and white: interpolated between pixel
    // centres the two thresholds lie under 2 px apart.
    assert!(last - first < 2.0, "without blur: {first:.2}..{last:.2}");
    assert!(
        (mid - end_u).abs() < 0.5,
        "edge at {mid:.2}, predicted {end_u:.2}"
    );

    // Blur on, camera still: sharp too.
    let (first, last, grey) = smear(&run(&blurred_cam, false), samples);
    eprintln!("still camera, blur on: {first:.2}..{last:.2}, {grey} grey pixels");
    assert!(
        grey <= 2,
        "a still camera must not blur: {grey} grey pixels"
    );
    assert!(last - first < 2.0, "still camera: {first:.2}..{last:.2}");
}

#[test]
fn heightfield_plateau_edges_stand_at_their_heights() {
    // Flat ground up to x = 7.5 m, then within one 0.5 m cell a plateau: 1.0 m high on
    // the right (y < 0), 1.6 m on the left (y > 0). Sky black, ground white: the
    // plateau's top edge at x = 8 m is the white→black line, at the row its height and
    // distance predict.
    let (cell, cols, rows) = (0.5, 25, 41);
    let height = |x: f64, y: f64| {
        if x < 7.75 {
            0.0
        } else if y < -0.25 {
            1.0
        } else if y > 0.25 {
            1.6
        } else {
            1.3
        }
    };
    let grid: Vec<String> = (0..rows)
        .map(|r| {
            let y = -10.0 + r as f64 * cell;
            let row: Vec<String> = (0..cols)
                .map(|k| format!("{}", height(k as f64 * cell, y)))
                .collect();
            format!("[{}]", row.join(", "))
        })
        .collect();
    let s = scene(&format!(
        r#"
        [sky]
        zenith_rgb = [0, 0, 0]
        horizon_rgb = [0, 0, 0]
        [lighting]
        sun_intensity = 0
        ambient_intensity = 1
        [[heightfield]]
        origin_m = [0, -10]
        cell_m = {cell}
        heights_m = [{}]
        material = {{ texture = "plain" }}
        "#,
        grid.join(",\n")
    ));
    let cam = exact_camera(60.0);
    let pose = Pose3::IDENTITY;
    let f = render(&s, &cam, &pose);
    for (y, h) in [(-2.0, 1.0), (-1.0, 1.0), (1.0, 1.6), (2.5, 1.6)] {
        let [u, v] = project(&cam, &pose, [8.0, y, h]);
        let col = gray_column(&f, u.floor() as usize);
        // Sky above (rows grow downwards): the edge is where it turns white.
        let measured = crossing(&col, 0.5, true);
        eprintln!("heightfield {h} m at y = {y}: edge row {measured:.3}, predicted {v:.3}");
        assert!(
            (measured - v).abs() < 0.5,
            "plateau {h} m at y = {y} (column {u:.0}): edge at row {measured:.3}, predicted {v:.3}"
        );
    }
    // And the ground in front is ground: the row of the foot of the rise (x = 7.5 m on
    // the floor, below the horizon) is white, the row of the top edge plus 2 px black.
    let [u, v_foot] = project(&cam, &pose, [7.5, -2.0, 0.0]);
    assert!(gray_column(&f, u.floor() as usize)[v_foot.floor() as usize] > 0.9);
}

#[test]
fn obj_mesh_renders_at_its_pose_with_its_material() {
    // panel.obj: a 2 × 2 m panel in its local x–z plane with texture coordinates u along
    // +x. Scaled 1.5, turned 90° and put 6 m ahead, it spans world y -1..2, z -1..2;
    // the `edge` texture is black for u < 0.5, i.e. world y < 0.5 (image right).
    let tint = [0.9, 0.3, 0.1];
    let s = scene(&format!(
        r#"
        [sky]
        zenith_rgb = [0, 0, 0]
        horizon_rgb = [0, 0, 0]
        [lighting]
        sun_intensity = 0
        ambient_intensity = 1
        [[mesh]]
        file = "panel.obj"
        pose = {{ position_m = [6, 0.5, -1], yaw_deg = 90 }}
        scale = 1.5
        material = {{ texture = "edge", tint = {tint:?} }}
        "#
    ));
    assert_eq!(s.meshes.len(), 1);
    let cam = exact_camera(60.0);
    let pose = Pose3::IDENTITY;
    let f = render(&s, &cam, &pose);
    let h = cam.mount.height_m;
    let left = project(&cam, &pose, [6.0, 2.0, h])[0];
    let texture_edge = project(&cam, &pose, [6.0, 0.5, h])[0];
    let [top_u, top_v] = project(&cam, &pose, [6.0, 1.2, 2.0]);
    for row in [119, 120] {
        let red = rgb_row(&f, row, 0);
        // Half of the tinted panel's red level.
        let level = tint[0] / 2.0;
        let rise = crossing(&red, level, true);
        let fall = crossing(&red, level, false);
        eprintln!(
            "mesh row {row}: panel from {rise:.3} (pose predicts {left:.3}), texture edge \
             {fall:.3} (file's uv predict {texture_edge:.3})"
        );
        assert!(
            (rise - left).abs() < 0.5,
            "left edge {rise:.3}, predicted {left:.3}"
        );
        assert!(
            (fall - texture_edge).abs() < 0.5,
            "texture edge {fall:.3}, predicted {texture_edge:.3}"
        );
    }
    // The top edge at the row the scale puts it.
    let col = gray_column(&f, top_u.floor() as usize);
    let top = crossing(&col, crossing_level(&col), true);
    assert!(
        (top - top_v).abs() < 0.5,
        "top edge at row {top:.3}, predicted {top_v:.3}"
    );
    // Its colour is the material's tint under ambient light 1.
    let u_mid = ((left + texture_edge) / 2.0) as usize;
    let px = &f.rgba[(120 * cam.width as usize + u_mid) * 4..][..3];
    for c in 0..3 {
        let model = 255.0 * srgb_encode(tint[c]);
        assert!(
            (px[c] as f64 - model).abs() <= 2.0,
            "channel {c}: {} vs tint model {model:.1}",
            px[c]
        );
    }
}

/// Half-way between the darkest and brightest values of a profile.
fn crossing_level(profile: &[f64]) -> f64 {
    let (lo, hi) = profile
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    (lo + hi) / 2.0
}

fn mesh_scene_text(file: &str) -> String {
    format!(
        r#"
        [[mesh]]
        file = "{file}"
        pose = {{ position_m = [6, 0, 0] }}
        material = {{ texture = "plain" }}
        "#
    )
}

#[test]
fn bad_obj_file_is_an_error_naming_the_file_and_line() {
    let dir = scratch("bad-obj");
    let bad =
        "# three vertices and a face, one vertex broken\nv 0 0 0\nv 1 zero 0\nv 0 0 1\nf 1 2 3\n";
    std::fs::write(dir.join("broken.obj"), bad).unwrap();
    let text = mesh_scene_text("broken.obj");
    let e = Scene::parse(&text, Path::new("yard.toml"), dir.clone()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, SceneError::Asset { .. }), "{msg}");
    assert_eq!(e.field(), Some("mesh[0].file"));
    assert!(msg.contains("yard.toml:"), "{msg}");
    assert!(
        msg.contains("broken.obj:3"),
        "names the mesh file and line: {msg}"
    );

    // A face pointing at a vertex the file does not have.
    std::fs::write(dir.join("short.obj"), "v 0 0 0\nv 1 0 0\nf 1 2 7\n").unwrap();
    let e = Scene::parse(
        &mesh_scene_text("short.obj"),
        Path::new("yard.toml"),
        dir.clone(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("short.obj:3"), "{e}");
    assert!(e.to_string().contains("out of range"), "{e}");

    // The renderer reads the mesh itself: a file that broke after the scene loaded
    // gives the renderer's mesh error with the same file and line.
    std::fs::copy(fixtures().join("panel.obj"), dir.join("changing.obj")).unwrap();
    let s = Scene::parse(
        &mesh_scene_text("changing.obj"),
        Path::new("yard.toml"),
        dir.clone(),
    )
    .unwrap();
    std::fs::write(dir.join("changing.obj"), bad).unwrap();
    match Renderer::new(&s, &exact_camera(60.0)) {
        Ok(_) => panic!("a broken mesh must not render"),
        Err(e) => {
            assert!(matches!(e, RenderError::Mesh(_)), "{e}");
            assert!(e.to_string().contains("changing.obj:3"), "{e}");
        }
    }
}

#[test]
fn png_texture_shows_its_own_edge_on_a_wall() {
    // quarter_black.png: 256 × 64, black for the left quarter of its width. On a 4 m
    // billboard turned to face the camera its u runs along world +y from y = -2, so the
    // black quarter is world y -2..-1 (image right) and the edge stands at y = -1.
    let s = scene(
        r#"
        [sky]
        zenith_rgb = [0, 0, 0]
        horizon_rgb = [0, 0, 0]
        [lighting]
        sun_intensity = 0
        ambient_intensity = 1
        [[billboard]]
        pose = { position_m = [6, 0, -1], yaw_deg = 90 }
        size_m = [4, 3]
        material = { image = "quarter_black.png" }
        "#,
    );
    let cam = exact_camera(60.0);
    let pose = Pose3::IDENTITY;
    let f = render(&s, &cam, &pose);
    let h = cam.mount.height_m;
    let left = project(&cam, &pose, [6.0, 2.0, h])[0];
    let image_edge = project(&cam, &pose, [6.0, -1.0, h])[0];
    // Not the procedural `edge` texture's half-way line.
    let half = project(&cam, &pose, [6.0, 0.0, h])[0];
    assert!((image_edge - half).abs() > 20.0);
    for row in [119, 120] {
        let g = gray_row(&f, row);
        let rise = crossing(&g, 0.5, true);
        let fall = crossing(&g, 0.5, false);
        eprintln!(
            "png row {row}: wall from {rise:.3} (predicted {left:.3}), image edge {fall:.3} \
             (predicted {image_edge:.3})"
        );
        assert!(
            (rise - left).abs() < 0.5,
            "wall edge {rise:.3}, predicted {left:.3}"
        );
        assert!(
            (fall - image_edge).abs() < 0.5,
            "image's edge at {fall:.3}, predicted {image_edge:.3}"
        );
    }
    // White in the file is full scale under ambient 1.
    let white = gray_row(&f, 120)[((left + image_edge) / 2.0) as usize];
    assert!(white > 0.97, "white part of the image: {white}");
}

#[test]
fn missing_or_corrupt_image_is_an_error_naming_the_file() {
    let dir = scratch("bad-image");
    let text = |image: &str| {
        format!(
            "[[billboard]]\npose = {{ position_m = [6, 0, 0], yaw_deg = 90 }}\nsize_m = [2, 2]\n\
             material = {{ image = \"{image}\" }}\n"
        )
    };
    // Missing: the scene file itself is rejected, naming it, the line and the image.
    let scene_file = dir.join("wall.toml");
    std::fs::write(&scene_file, text("posters/missing.png")).unwrap();
    let e = Scene::load(&scene_file).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, SceneError::Asset { .. }), "{msg}");
    assert_eq!(e.line(), Some(4), "{msg}");
    assert_eq!(e.field(), Some("billboard[0].material.image"));
    assert!(
        msg.contains("wall.toml:4") && msg.contains("missing.png"),
        "{msg}"
    );

    // Corrupt: the file exists but is no PNG; the renderer's texture error names it.
    std::fs::write(dir.join("corrupt.png"), b"this is not a PNG file at all").unwrap();
    std::fs::write(&scene_file, text("corrupt.png")).unwrap();
    let s = Scene::load(&scene_file).unwrap();
    match Renderer::new(&s, &exact_camera(60.0)) {
        Ok(_) => panic!("a corrupt image must not render"),
        Err(e) => {
            assert!(matches!(e, RenderError::Texture(_)), "{e}");
            assert!(e.to_string().contains("corrupt.png"), "{e}");
        }
    }
}

/// The shared wall-and-panel edge scene (`common::edge_scene_toml`).
fn scene_of_edge(edge_y: f64) -> Scene {
    scene(&common::edge_scene_toml(edge_y))
}
