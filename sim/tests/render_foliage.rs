//! Foliage with depth (`[[foliage]]`, issue 13): a clump of leaf cards renders inside the
//! outline its ellipsoid projects to, with the gaps and the leaf-to-leaf shading its
//! scatter predicts, and the census finds its leaves in the clump's shell, as vegetation.
//! In a wind (`[wind]`) the leaves flutter, and the census sees them where the image does.
//! Mesa llvmpipe/lavapipe (WGPU_BACKEND=gl|vulkan), one device per test binary.

use qualnav::klt::Point;
use qualnav_scenes::Scene;
use qualnav_scenes::foliage::TILT;
use qualnav_sim::camera::{CameraModel, Pose3, srgb_decode};
use qualnav_sim::census::{Census, Surface};
use qualnav_sim::physics::RigidPose;
use qualnav_sim::render::Renderer;

/// Distance of the clump ahead of the camera, its radius and its leaves' length, metres.
const AHEAD_M: f64 = 6.0;
const RADIUS_M: f64 = 1.0;
const LEAF_M: f64 = 0.25;
const LEAVES: u32 = 1500;
const DEPTH: f64 = 0.4;

/// A white, unlit (ambient 1) clump of radius 1 m ahead of the camera, at its height,
/// against a black sky.
fn clump_scene(camera: &CameraModel) -> Scene {
    windy_clump_scene(camera, "")
}

/// The clump with `extra` (a `[wind]` table) appended.
fn windy_clump_scene(camera: &CameraModel, extra: &str) -> Scene {
    let text = format!(
        r#"
        [sky]
        zenith_rgb = [0, 0, 0]
        horizon_rgb = [0, 0, 0]
        [lighting]
        sun_intensity = 0
        ambient_intensity = 1
        [[foliage]]
        center_m = [{x}, 0, {z}]
        radii_m = [{RADIUS_M}, {RADIUS_M}, {RADIUS_M}]
        leaf_m = {LEAF_M}
        leaves = {LEAVES}
        depth = {DEPTH}
        shade_spread = 0.3
        seed = 7
        material = {{ texture = "plain", tint = [0.8, 0.8, 0.8] }}
        {extra}
        "#,
        x = camera.mount.forward_m + AHEAD_M,
        z = camera.mount.height_m,
    );
    Scene::from_toml_str(&text).unwrap_or_else(|e| panic!("test scene: {e}"))
}

/// The noiseless pinhole camera with fixed gain, one sample per pixel.
fn camera() -> CameraModel {
    CameraModel::ideal()
}

#[test]
fn a_clump_renders_inside_its_outline_with_gaps_and_shaded_leaves() {
    let cam = camera();
    let scene = clump_scene(&cam);
    let mut r = Renderer::new(&scene, &cam).unwrap_or_else(|e| panic!("renderer: {e}"));
    let frame = r.render(&Pose3::IDENTITY, 0.0).unwrap();
    let [cx, cy] = cam.principal_point();
    let f = cam.focal_px();
    // A sphere of radius R at distance d spans the angle asin(R / d) about its centre;
    // cards reach half their length beyond the surface.
    let outline_px = |r: f64| f * (r / AHEAD_M).asin().tan();
    let outer = outline_px(RADIUS_M + LEAF_M / 2.0) + 1.5;
    let inner = outline_px(0.7 * RADIUS_M);
    let (mut lit_outside, mut inside, mut covered) = (0, 0, Vec::new());
    for y in 0..frame.gray.height() {
        for x in 0..frame.gray.width() {
            let v = srgb_decode(f64::from(frame.gray.get(x, y).unwrap()) / 255.0);
            let r = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
            if r > outer && v > 0.0 {
                lit_outside += 1;
            }
            if r < inner {
                inside += 1;
                if v > 0.05 {
                    covered.push(v);
                }
            }
        }
    }
    assert_eq!(lit_outside, 0, "leaves drawn outside the clump's outline");
    // Mostly the near half of the shell faces the camera (cards face outwards). Along a
    // ray through the middle it is DEPTH·R thick: with n cards in the shell's volume,
    // each presenting on average c of its area, a ray meets on average
    // m = n / V · c · area · DEPTH·R cards, and a pixel is sky with odds e^-m. A card
    // faces along o + TILT·u (o outward, u uniform on the sphere, whose component along
    // o is uniform in [-1, 1]): c is the mean of (1 + TILT·z) / |o + TILT·u| over z.
    let volume = 4.0 / 3.0 * std::f64::consts::PI * (1.0 - (1.0 - DEPTH).powi(3));
    let area = LEAF_M * LEAF_M / 4.0;
    let steps = 10_000;
    let c = (0..steps)
        .map(|i| {
            let z = -1.0 + 2.0 * (i as f64 + 0.5) / steps as f64;
            (1.0 + TILT * z) / (1.0 + 2.0 * TILT * z + TILT * TILT).sqrt()
        })
        .sum::<f64>()
        / steps as f64;
    let m = f64::from(LEAVES) / volume * c * area * DEPTH * RADIUS_M;
    let expected = 1.0 - (-m).exp();
    let coverage = covered.len() as f64 / inside as f64;
    eprintln!("coverage {coverage:.3} inside {inside} px, expected about {expected:.3}");
    assert!(
        (coverage - expected).abs() < 0.08 && coverage < 0.99,
        "coverage {coverage:.3}, the scatter predicts {expected:.3} with gaps"
    );
    // Shades spread ±30 % about the tint: a uniform spread's deviation is 0.3/√3 of
    // the mean (less where a pixel mixes two cards).
    let mean = covered.iter().sum::<f64>() / covered.len() as f64;
    let sd =
        (covered.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / covered.len() as f64).sqrt();
    eprintln!("covered pixels: mean {mean:.3}, sd {sd:.3}");
    assert!((mean - 0.8).abs() < 0.08, "mean {mean:.3} of tint 0.8");
    assert!(
        (0.1..0.2).contains(&(sd / mean)),
        "relative spread {:.3}",
        sd / mean
    );
}

#[test]
fn the_census_finds_the_leaves_in_the_clumps_shell_as_vegetation() {
    let cam = camera();
    let scene = clump_scene(&cam);
    let census = Census::new(&scene, &cam).expect("census");
    let robot = RigidPose {
        translation_m: [0.0, 0.0, 0.0],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
    let centre = [cam.mount.forward_m + AHEAD_M, 0.0, cam.mount.height_m];
    let [cx, cy] = cam.principal_point();
    let (mut leaves, mut sky) = (0, 0);
    for dy in -10..=10 {
        for dx in -10..=10 {
            let pixel = Point::new((cx + 2.0 * dx as f64) as f32, (cy + 2.0 * dy as f64) as f32);
            let hit = census.look(&robot, 0.0, pixel);
            match hit.surface {
                Surface::Vegetation => {
                    let p = hit.point_m.expect("a leaf has a point");
                    let r = (0..3)
                        .map(|k| (p[k] - centre[k]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    // In the shell, give or take the cards' half-length.
                    assert!(
                        r > (1.0 - DEPTH) * RADIUS_M - LEAF_M / 2.0 && r < RADIUS_M + LEAF_M / 2.0,
                        "{pixel:?} hit a leaf {r:.2} m from the centre"
                    );
                    leaves += 1;
                }
                Surface::Sky => sky += 1,
                other => panic!("{pixel:?} shows {other:?}"),
            }
        }
    }
    assert!(leaves > 200 && sky > 0, "{leaves} leaves, {sky} sky");
}

/// Whether each pixel of a frame shows a leaf (the sky is black).
fn leaf_pixels(r: &mut Renderer, time_s: f64) -> Vec<bool> {
    let frame = r.render(&Pose3::IDENTITY, time_s).unwrap();
    let (w, h) = (frame.gray.width(), frame.gray.height());
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| frame.gray.get(x, y).unwrap() > 10)
        .collect()
}

#[test]
fn in_a_wind_the_leaves_flutter_and_the_census_sees_them_where_the_image_does() {
    let cam = camera();
    let wind = "[wind]\nsway_m = 0.08\nperiod_s = 1.0";
    let still = clump_scene(&cam);
    let windy = windy_clump_scene(&cam, wind);
    assert_eq!(windy.wind.map(|w| w.sway_m), Some(0.08));
    let mut r_still = Renderer::new(&still, &cam).unwrap_or_else(|e| panic!("renderer: {e}"));
    let mut r = Renderer::new(&windy, &cam).unwrap_or_else(|e| panic!("renderer: {e}"));
    let census = Census::new(&windy, &cam).expect("census");
    let robot = RigidPose {
        translation_m: [0.0, 0.0, 0.0],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
    let (t0, t1) = (0.0, 0.3);
    // Without wind nothing moves; in one, the leaves have moved by a third of a period.
    assert_eq!(leaf_pixels(&mut r_still, t0), leaf_pixels(&mut r_still, t1));
    let (image0, image1) = (leaf_pixels(&mut r, t0), leaf_pixels(&mut r, t1));
    let w = cam.width as usize;
    let disagree = |image: &[bool], time_s: f64| {
        let (mut n, mut differ) = (0, 0);
        for (i, &leaf) in image.iter().enumerate() {
            let pixel = Point::new((i % w) as f32, (i / w) as f32);
            let seen = census.look(&robot, time_s, pixel).surface == Surface::Vegetation;
            if leaf || seen {
                n += 1;
                differ += usize::from(leaf != seen);
            }
        }
        differ as f64 / n as f64
    };
    let moved = image0.iter().zip(&image1).filter(|(a, b)| a != b).count();
    let leafy = image0.iter().filter(|&&v| v).count();
    eprintln!("{moved} of {leafy} leaf pixels changed between t = {t0} and {t1} s");
    assert!(
        moved * 10 > leafy,
        "the leaves barely moved: {moved} of {leafy}"
    );
    let (same0, same1, crossed) = (
        disagree(&image0, t0),
        disagree(&image1, t1),
        disagree(&image0, t1),
    );
    eprintln!("census vs image: {same0:.3} / {same1:.3} at the same time, {crossed:.3} crossed");
    assert!(
        same0 < 0.02 && same1 < 0.02,
        "the census disagrees with the image at its own time: {same0:.3}, {same1:.3}"
    );
    assert!(
        crossed > 0.1 && crossed > 5.0 * same0.max(same1),
        "the census at another time should not match the image: {crossed:.3}"
    );
    // A point on a leaf, followed with the leaf: where it stands later is what the
    // census sees at its new projection, unless a leaf has moved in front of it; it is
    // not seen through (only a card turned edge-on by the small change of view could).
    let [cx, cy] = cam.principal_point();
    let (mut followed, mut hidden, mut seen_through, mut leaves) = (0, 0, 0, 0);
    for dy in -10..=10 {
        for dx in -10..=10 {
            let pixel = Point::new((cx + 2.0 * dx as f64) as f32, (cy + 2.0 * dy as f64) as f32);
            let Some(anchor) = census.look(&robot, t0, pixel).anchor(t0) else {
                continue;
            };
            leaves += 1;
            let later = anchor.at(t1);
            // A card strays no farther than the sway from its place.
            let strayed_m = (0..3)
                .map(|k| (later[k] - anchor.rest_m[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(strayed_m <= 0.08 + 1e-6, "a leaf strayed {strayed_m:.3} m");
            let q = census
                .project(&robot, later)
                .expect("in front of the camera");
            // The camera looks along +x: x is depth.
            match census.look(&robot, t1, q).point_m {
                Some(p) if (p[0] - later[0]).abs() < 0.01 => followed += 1,
                Some(p) if p[0] < later[0] => hidden += 1,
                _ => seen_through += 1,
            }
        }
    }
    eprintln!(
        "of {leaves} leaf points moved with their leaves: {followed} found there, \
         {hidden} hidden by a nearer leaf, {seen_through} seen through"
    );
    assert!(leaves > 200, "{leaves} leaf points");
    assert!(followed * 2 > leaves, "{followed} of {leaves} found");
    assert!(
        seen_through * 33 < leaves,
        "{seen_through} of {leaves} seen through"
    );
}
