//! The renderer and camera model against their own predictions (issue 4 "Must show"):
//! edge columns from the pinhole and distortion models, light levels from the lighting
//! model, sensor noise from the read + shot model, shadows from the sun's geometry,
//! auto-gain's time constant, occluders from their paths, determinism. Headless: Mesa
//! llvmpipe/lavapipe (WGPU_BACKEND=gl|vulkan), one device per test binary.

mod common;

use qualnav_scenes::Scene;
use qualnav_sim::camera::{AutoGain, CameraModel, Lens, Mount, Pose3, srgb_decode, srgb_encode};
use qualnav_sim::render::{Frame, Renderer, luma};

fn scene(text: &str) -> Scene {
    Scene::from_toml_str(text).unwrap_or_else(|e| panic!("test scene: {e}"))
}

/// A noiseless, vignetting-free pinhole camera with fixed gain.
fn exact_camera(width: u32, height: u32, hfov_deg: f64) -> CameraModel {
    CameraModel {
        width,
        height,
        hfov_deg,
        ..CameraModel::ideal()
    }
}

fn gray_at(f: &Frame, u: f64, v: f64) -> f64 {
    let (x, y) = (u.floor() as usize, v.floor() as usize);
    f.gray.get(x, y).expect("pixel inside the image") as f64
}

/// Linear radiance of a gray level.
fn linear(gray: f64) -> f64 {
    srgb_decode(gray / 255.0)
}

/// The column where the black→white edge on image row `row` crosses half-way in linear
/// light, with sub-pixel interpolation between pixel centres.
fn edge_column(f: &Frame, row: usize) -> f64 {
    let w = f.gray.width();
    let lin: Vec<f64> = (0..w)
        .map(|x| linear(f.gray.get(x, row).unwrap() as f64))
        .collect();
    let (lo, hi) = (0.0, 1.0);
    let mid = (lo + hi) / 2.0;
    for x in 0..w - 1 {
        if lin[x] < mid && lin[x + 1] >= mid {
            return x as f64 + 0.5 + (mid - lin[x]) / (lin[x + 1] - lin[x]);
        }
    }
    panic!("no edge on row {row}: {lin:?}");
}

/// Predicted column of the edge point at camera height.
fn predicted_edge(camera: &CameraModel, edge_y: f64) -> f64 {
    let world_from_camera = Pose3::IDENTITY.compose(&camera.mount.robot_from_camera());
    let p_in_camera =
        world_from_camera
            .inverse()
            .transform_point([5.5, edge_y, camera.mount.height_m]);
    camera.project(p_in_camera).unwrap()[0]
}

fn measured_edge(camera: &CameraModel, scene: &Scene) -> f64 {
    let mut r = Renderer::new(scene, camera).unwrap();
    let f = r.render(&Pose3::IDENTITY, 0.0).unwrap();
    // Rows 119 and 120 straddle the principal point's row (y = 120).
    let h = camera.height as usize;
    (edge_column(&f, h / 2 - 1) + edge_column(&f, h / 2)) / 2.0
}

#[test]
fn edge_appears_at_pinhole_column_and_wider_fov_shrinks_it() {
    let edge_y = 0.7;
    let s = scene_of_edge(edge_y);
    let mut offsets = Vec::new();
    for hfov in [60.0, 80.0] {
        let cam = CameraModel {
            supersample: 4,
            ..exact_camera(320, 240, hfov)
        };
        let predicted = predicted_edge(&cam, edge_y);
        let measured = measured_edge(&cam, &s);
        assert!(
            (measured - predicted).abs() < 0.5,
            "hfov {hfov}: edge at {measured:.3}, pinhole predicts {predicted:.3}"
        );
        offsets.push(160.0 - measured);
    }
    // Offset from the centre scales with the focal length, 1/tan(hfov/2).
    let predicted_ratio = 30f64.to_radians().tan() / 40f64.to_radians().tan();
    let ratio = offsets[1] / offsets[0];
    assert!(
        (ratio - predicted_ratio).abs() < 0.02,
        "wider fov ratio {ratio:.4}, predicted {predicted_ratio:.4}"
    );
}

/// Multisampling integrates an edge between two surfaces over the pixel: moved by a
/// quarter pixel at a time, the edge's measured column follows the pinhole's to within
/// a quarter pixel, where one sample per pixel steps it by whole pixels.
#[test]
fn multisampling_moves_an_edge_by_fractions_of_a_pixel() {
    let worst_error = |multisample: u32| {
        let cam = CameraModel {
            multisample,
            ..exact_camera(320, 240, 60.0)
        };
        // 8 positions over about one pixel (5.5 m away, f = 277 px: 2 cm a pixel).
        (0..8)
            .map(|k| {
                let edge_y = 0.7 + 0.0025 * k as f64;
                let s = scene_of_edge(edge_y);
                (measured_edge(&cam, &s) - predicted_edge(&cam, edge_y)).abs()
            })
            .fold(0.0f64, f64::max)
    };
    let (one, four) = (worst_error(1), worst_error(4));
    assert!(four < 0.3, "4 samples: edge off by up to {four:.3} px");
    assert!(
        one > 0.3,
        "1 sample: edge off by up to {one:.3} px (steps expected)"
    );
}

#[test]
fn edge_appears_at_distorted_column_with_barrel_lens() {
    let edge_y = 2.6;
    let s = scene_of_edge(edge_y);
    let cam = CameraModel {
        lens: Lens::BrownConrady {
            k1: -0.25,
            k2: 0.02,
        },
        supersample: 4,
        ..exact_camera(320, 240, 60.0)
    };
    let predicted = predicted_edge(&cam, edge_y);
    let pinhole = predicted_edge(&exact_camera(320, 240, 60.0), edge_y);
    // The lens moves this edge by several pixels, so the check below means something.
    assert!(
        (predicted - pinhole).abs() > 3.0,
        "{predicted} vs {pinhole}"
    );
    let measured = measured_edge(&cam, &s);
    assert!(
        (measured - predicted).abs() < 0.5,
        "edge at {measured:.3}, distortion model predicts {predicted:.3} (pinhole {pinhole:.3})"
    );
}

/// A gray wall facing the camera 4 m ahead; sun from behind the camera at 30° elevation.
fn wall_scene(sun: f64, ambient: f64, extra: &str) -> Scene {
    scene(&format!(
        r#"
        [lighting]
        sun_azimuth_deg = 180
        sun_elevation_deg = 30
        sun_intensity = {sun}
        ambient_intensity = {ambient}
        {extra}
        [[billboard]]
        pose = {{ position_m = [4, 0, -10], yaw_deg = 90 }}
        size_m = [40, 30]
        material = {{ texture = "plain", tint = [0.5, 0.5, 0.5] }}
        "#
    ))
}

#[test]
fn brighter_sun_and_ambient_raise_mean_gray_as_modelled() {
    let cam = exact_camera(80, 60, 60.0);
    let cos_incidence = 30f64.to_radians().cos();
    let mut previous = -1.0;
    for (sun, ambient) in [(0.0, 0.1), (0.2, 0.1), (0.2, 0.3), (0.6, 0.3), (0.9, 0.5)] {
        let mut r = Renderer::new(&wall_scene(sun, ambient, ""), &cam).unwrap();
        let f = r.render(&Pose3::IDENTITY, 0.0).unwrap();
        let model = 255.0 * srgb_encode(0.5 * (ambient + sun * cos_incidence));
        let mean = f.mean_gray();
        assert!(
            (mean - model).abs() < 1.5,
            "sun {sun}, ambient {ambient}: mean gray {mean:.2}, model {model:.2}"
        );
        assert!(mean > previous, "more light must be brighter");
        previous = mean;
    }
}

/// The exact camera 12 m above the origin, looking straight down.
fn overhead_camera() -> CameraModel {
    CameraModel {
        mount: Mount {
            forward_m: 0.0,
            left_m: 0.0,
            height_m: 12.0,
            pitch_down_deg: 90.0,
        },
        ..exact_camera(160, 120, 60.0)
    }
}

/// The gray level where the ground point (x, y, 0) appears in `f`, seen by `cam`.
fn ground_gray(cam: &CameraModel, f: &Frame, x: f64, y: f64) -> f64 {
    let camera_from_world = cam.mount.robot_from_camera().inverse();
    let [u, v] = cam
        .project(camera_from_world.transform_point([x, y, 0.0]))
        .unwrap();
    gray_at(f, u, v)
}

#[test]
fn shadow_falls_where_the_box_blocks_the_sun_and_nowhere_else() {
    // Camera 12 m up looking straight down; a 2 m tall box at the origin; sun due +x at
    // 45°, so the shadow runs 2 m towards -x from the box's -x face (x = -0.5).
    let s = scene(
        r#"
        [lighting]
        sun_azimuth_deg = 0
        sun_elevation_deg = 45
        sun_intensity = 0.8
        ambient_intensity = 0.2
        [[plane]]
        center_m = [0, 0]
        size_m = [60, 60]
        material = { texture = "plain", tint = [0.8, 0.8, 0.8] }
        [[box]]
        pose = { position_m = [0, 0, 0] }
        size_m = [1, 1, 2]
        material = { texture = "plain", tint = [0.3, 0.3, 0.3] }
        "#,
    );
    let cam = overhead_camera();
    let mut r = Renderer::new(&s, &cam).unwrap();
    let f = r.render(&Pose3::IDENTITY, 0.0).unwrap();
    let gray_of = |x: f64, y: f64| ground_gray(&cam, &f, x, y);
    let lit = 255.0 * srgb_encode(0.8 * (0.2 + 0.8 * 45f64.to_radians().sin()));
    let shadowed = 255.0 * srgb_encode(0.8 * 0.2);
    for (x, y) in [(-1.0, 0.0), (-1.5, 0.2), (-2.2, -0.3)] {
        let g = gray_of(x, y);
        assert!(
            (g - shadowed).abs() < 3.0,
            "({x}, {y}) should be in shadow: {g}, model {shadowed:.1}"
        );
    }
    for (x, y) in [
        (2.0, 0.0),
        (0.0, 2.0),
        (-1.5, 1.5),
        (-3.2, 0.0),
        (1.5, -1.5),
    ] {
        let g = gray_of(x, y);
        assert!(
            (g - lit).abs() < 3.0,
            "({x}, {y}) should be lit: {g}, model {lit:.1}"
        );
    }
}

#[test]
fn fill_light_lights_what_faces_it_and_casts_no_shadow() {
    // A wall facing the camera, lit by ambient light and a fill from behind the camera
    // (the seen side faces it) or from behind the wall (the seen side faces away).
    let cam = exact_camera(80, 60, 60.0);
    let (ambient, fill) = (0.2, 0.6);
    let wall = |azimuth: f64| {
        let extra =
            format!("fill = {{ azimuth_deg = {azimuth}, elevation_deg = 30, intensity = {fill} }}");
        let mut r = Renderer::new(&wall_scene(0.0, ambient, &extra), &cam).unwrap();
        r.render(&Pose3::IDENTITY, 0.0).unwrap().mean_gray()
    };
    let facing = 255.0 * srgb_encode(0.5 * (ambient + fill * 30f64.to_radians().cos()));
    let away = 255.0 * srgb_encode(0.5 * ambient);
    let (lit, unlit) = (wall(180.0), wall(0.0));
    assert!(
        (lit - facing).abs() < 1.5,
        "facing: {lit:.2}, model {facing:.2}"
    );
    assert!(
        (unlit - away).abs() < 1.5,
        "turned away: {unlit:.2}, model {away:.2}"
    );

    // Seen from 12 m up: the floor round a 2 m box is lit alike on every side, also
    // where the box stands between the floor and the fill (a sun there would shade it).
    let s = scene(&format!(
        r#"
        [lighting]
        sun_intensity = 0
        ambient_intensity = {ambient}
        fill = {{ azimuth_deg = 0, elevation_deg = 45, intensity = {fill} }}
        [[plane]]
        center_m = [0, 0]
        size_m = [60, 60]
        material = {{ texture = "plain", tint = [0.8, 0.8, 0.8] }}
        [[box]]
        pose = {{ position_m = [0, 0, 0] }}
        size_m = [1, 1, 2]
        material = {{ texture = "plain", tint = [0.3, 0.3, 0.3] }}
        "#
    ));
    let cam = overhead_camera();
    let f = Renderer::new(&s, &cam)
        .unwrap()
        .render(&Pose3::IDENTITY, 0.0)
        .unwrap();
    let floor = 255.0 * srgb_encode(0.8 * (ambient + fill * 45f64.to_radians().sin()));
    for (x, y) in [
        (-1.0, 0.0),
        (-1.5, 0.2),
        (-2.2, -0.3),
        (2.0, 0.0),
        (0.0, 2.0),
    ] {
        let g = ground_gray(&cam, &f, x, y);
        assert!((g - floor).abs() < 3.0, "({x}, {y}): {g}, model {floor:.1}");
    }
}

#[test]
fn auto_gain_pulls_the_mean_back_over_its_time_constant() {
    let tau: f64 = 0.5;
    let step_s: f64 = 3.0;
    // Ambient light drops fourfold at 3 s.
    let s = wall_scene(
        0.0,
        0.6,
        "[[lighting.schedule]]\ntime_s = 3.0\nambient_intensity = 0.6\nsun_intensity = 0\n\
         [[lighting.schedule]]\ntime_s = 3.0001\nambient_intensity = 0.15\nsun_intensity = 0\n",
    );
    let target = 110.0;
    let cam = CameraModel {
        auto_gain: Some(AutoGain {
            target_gray: target,
            time_constant_s: tau,
            min_gain: 0.05,
            max_gain: 20.0,
        }),
        ..exact_camera(64, 48, 60.0)
    };
    let mut r = Renderer::new(&s, &cam).unwrap();
    let dt = 1.0 / 30.0;
    let log_error = |f: &Frame| (linear(f.mean_gray()) / linear(target)).ln();
    let mut before = None;
    let mut after = Vec::new();
    for i in 0..=((step_s + 3.0 * tau) / dt).round() as usize {
        let t = i as f64 * dt;
        let f = r.render(&Pose3::IDENTITY, t).unwrap();
        if t < step_s - 1e-9 {
            before = Some(f);
        } else {
            after.push((t, log_error(&f), f.mean_gray()));
        }
    }
    // Converged before the step (6 τ of adaptation).
    let before = before.unwrap();
    assert!(
        (before.mean_gray() - target).abs() < 2.0,
        "before: {}",
        before.mean_gray()
    );
    // The first frame after the step is dark by the light's factor (log 4).
    let (t0, e0, _) = after[1];
    assert!((e0 + 4f64.ln()).abs() < 0.1, "step error {e0}");
    // One time constant later the error has fallen to 1/e of its size.
    let at_tau = after
        .iter()
        .find(|(t, _, _)| *t >= t0 + tau - 1e-9)
        .unwrap();
    let remaining = at_tau.1 / e0;
    assert!(
        (remaining - (-1f64).exp()).abs() < 0.05,
        "after τ the error is {remaining:.3} of the step, expected {:.3}",
        (-1f64).exp()
    );
    // It recovers monotonically, to within 10 gray levels after 3 τ.
    for w in after[1..].windows(2) {
        assert!(
            w[1].2 >= w[0].2 - 0.5,
            "mean must not fall while recovering: {w:?}"
        );
    }
    let last = after.last().unwrap();
    assert!((last.2 - target).abs() < 10.0, "after 3τ: {}", last.2);
}

#[test]
fn occluder_appears_only_while_its_path_is_in_view() {
    // A red van-sized box crossing 8 m ahead from left (+y) to right at 3 m/s; no sun, so
    // it casts no shadow into view while it is out of view.
    let s = scene(
        r#"
        [lighting]
        sun_intensity = 0
        ambient_intensity = 0.8
        [[plane]]
        center_m = [0, 0]
        size_m = [80, 80]
        material = { texture = "noise", tile_m = [2, 2] }
        [[billboard]]
        pose = { position_m = [20, 0, 0], yaw_deg = 90 }
        size_m = [60, 10]
        material = { texture = "bricks", tile_m = [2, 1] }
        [[occluder]]
        shape = "box"
        size_m = [2, 1.5, 1.8]
        material = { texture = "plain", tint = [0.8, 0.1, 0.1] }
        path = [{ at_m = [8, 16], speed_mps = 3 }, { at_m = [8, -16] }]
        "#,
    );
    let cam = exact_camera(96, 72, 60.0);
    let mut r = Renderer::new(&s, &cam).unwrap();
    let pose = Pose3::IDENTITY;
    let empty = r.render(&pose, 0.0).unwrap();
    let camera_from_world = cam.mount.robot_from_camera().inverse();
    let half_w = cam.width as f64 / 2.0;
    let (mut seen, mut unseen) = (0, 0);
    for i in 0..=22 {
        let t = i as f64 * 0.5;
        let f = r.render(&pose, t).unwrap();
        let changed = f
            .gray
            .pixels()
            .iter()
            .zip(empty.gray.pixels())
            .filter(|(a, b)| a != b)
            .count();
        // The box's near corners, projected: in view if any lies inside the image.
        let p = s.occluders[0].pose_at(t).position_m;
        let us: Vec<f64> = [-1.0, 1.0]
            .iter()
            .flat_map(|dx| [-0.75, 0.75].map(|dy| [p[0] + dx, p[1] + dy, 0.9]))
            .map(|q| cam.project(camera_from_world.transform_point(q)).unwrap()[0])
            .collect();
        let (u_min, u_max) = us
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &u| (a.min(u), b.max(u)));
        let margin = 2.0;
        if u_max > margin && u_min < 2.0 * half_w - margin {
            assert!(
                changed > 40,
                "t = {t}: occluder at u {u_min:.0}..{u_max:.0} should show, {changed} px changed"
            );
            seen += 1;
        } else if u_max < -margin || u_min > 2.0 * half_w + margin {
            assert_eq!(
                changed, 0,
                "t = {t}: occluder out of view (u {u_min:.0}..{u_max:.0}) changed the frame"
            );
            unseen += 1;
        }
    }
    assert!(seen >= 3 && unseen >= 10, "seen {seen}, unseen {unseen}");
}

#[test]
fn same_inputs_give_identical_frames() {
    let s = scene(
        r#"
        [lighting]
        sun_elevation_deg = 40
        [lighting.clouds]
        cover = 0.5
        velocity_mps = [2, 1]
        [[plane]]
        center_m = [0, 0]
        size_m = [60, 60]
        material = { texture = "asphalt", tile_m = [4, 4] }
        [[box]]
        pose = { position_m = [7, 1, 0], yaw_deg = 25 }
        size_m = [2, 3, 2]
        material = { texture = "bricks", tile_m = [2, 1] }
        [[occluder]]
        shape = "cylinder"
        size_m = [0.5, 0.5, 1.7]
        material = { texture = "noise" }
        path = [{ at_m = [5, -3], speed_mps = 1.2 }, { at_m = [5, 3] }]
        "#,
    );
    // The webcam: barrel lens, noise, auto-gain, vignetting — everything that could vary.
    let cam = CameraModel {
        width: 160,
        height: 120,
        ..CameraModel::webcam()
    };
    let run = || {
        let mut r = Renderer::new(&s, &cam).unwrap();
        (0..4)
            .map(|i| {
                let t = i as f64 / 15.0;
                r.render(&Pose3::from_ground(0.3 * t, 0.0, 5.0 * t), t)
                    .unwrap()
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    // And the noise is really there: consecutive frames of a still scene differ.
    assert_ne!(a[2].gray, a[3].gray);
}

/// Mean and standard deviation of the gray level the sensor model gives a flat surface
/// of exposed linear radiance `signal` at analog gain `analog`, by Monte Carlo: per
/// channel read plus shot noise at the sensor, amplified with the signal by the analog
/// gain (σ² = a² read² + a shot² · signal), drawn as the sensor draws it (the sum of four
/// uniform bytes, centred and scaled to unit variance), clipped, sRGB-encoded, rounded to
/// 8 bits, then the renderer's luma of the three channels.
fn modelled_gray(signal: f64, read: f64, shot: f64, analog: f64) -> (f64, f64) {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut byte = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 56) as f64
    };
    let sigma = (analog * analog * read * read + analog * shot * shot * signal).sqrt();
    let n = 200_000;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..n {
        let mut code = [0u8; 3];
        for c in &mut code {
            let unit = ((byte() + byte() + byte() + byte() + 2.0) / 256.0 - 2.0) * 3f64.sqrt();
            *c = (255.0 * srgb_encode(signal + sigma * unit)).round() as u8;
        }
        let gray = f64::from(luma(code[0], code[1], code[2]));
        sum += gray;
        sum2 += gray * gray;
    }
    let mean = sum / n as f64;
    (mean, (sum2 / n as f64 - mean * mean).sqrt())
}

#[test]
fn sensor_noise_has_the_modelled_mean_and_spread() {
    // The webcam's noise on a pinhole camera without vignetting or auto-gain, looking at a
    // flat, evenly lit gray wall: every pixel sees the same radiance. Up to the longest
    // exposure (gain 2 here) the gain only brightens; beyond it the analog gain amplifies
    // the noise too, so a dim wall exposed to the same gray is noisier.
    let webcam = CameraModel::webcam();
    // The amplified cases sit on 8-bit steps of the render's storage (25/255, 102/255),
    // so its rounding does not shift their mean, which the larger noise would magnify.
    let step = 1.0 / 255.0;
    for (gain, signal) in [
        (1.0, 0.02),
        (1.0, 0.1),
        (1.0, 0.4),
        (2.0, 25.0 * step),
        (8.0, 25.0 * step),
        (8.0, 102.0 * step),
    ] {
        let cam = CameraModel {
            read_noise: webcam.read_noise,
            shot_noise: webcam.shot_noise,
            exposure_gain: gain,
            max_exposure_gain: 2.0,
            seed: 7,
            ..exact_camera(160, 120, 60.0)
        };
        let analog = cam.analog_gain(gain);
        assert_eq!(analog, (gain / 2.0).max(1.0));
        // Ambient only, on a wall of albedo 0.5, dim enough that the gain exposes it to
        // `signal`.
        let mut r = Renderer::new(&wall_scene(0.0, 2.0 * signal / gain, ""), &cam).unwrap();
        let f = r.render(&Pose3::IDENTITY, 0.0).unwrap();
        let px: Vec<f64> = f.gray.pixels().iter().map(|&v| v as f64).collect();
        let mean = px.iter().sum::<f64>() / px.len() as f64;
        let sd = (px.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / px.len() as f64).sqrt();
        let (model_mean, model_sd) = modelled_gray(signal, cam.read_noise, cam.shot_noise, analog);
        // The render stores radiance in 8 bits before the noise is added: the mean may be
        // off by what half a step of 1/255 (linear) moves the gray level, plus 0.3 for
        // the Monte Carlo's and the luma's rounding.
        let half_step = 255.0 * (srgb_encode(signal + 0.5 / 255.0) - srgb_encode(signal));
        assert!(
            (mean - model_mean).abs() < half_step + 0.3,
            "gain {gain}, signal {signal}: mean gray {mean:.2}, model {model_mean:.2} (± {:.2})",
            half_step + 0.3
        );
        assert!(
            (sd / model_sd - 1.0).abs() < 0.06,
            "gain {gain}, signal {signal}: gray σ {sd:.3}, model {model_sd:.3}"
        );
    }
}

/// The shared wall-and-panel edge scene (`common::edge_scene_toml`).
fn scene_of_edge(edge_y: f64) -> Scene {
    scene(&common::edge_scene_toml(edge_y))
}
