//! Tracking on noisy camera frames: with webcam sensor noise in both frames (σ ≈ 5.5
//! gray levels, as measured on the simulator's webcam preset) on a texture of half the
//! test texture's contrast, the navigator's tracker settings
//! (`KltConfig::for_camera_frames`: stop at 0.1 px, residue limit 12) keep at least as
//! many true matches as the clean-image defaults (stop at 0.01 px, residue limit 8),
//! measured here 94 % vs 91 % within 0.5 px (90 % vs 80 % before level 0 was smoothed
//! for tracking, `Pyramid::TRACKING_SMOOTHING_SIGMA_PX`, which averages much of the noise
//! away). In the simulated trials the clean-image defaults lost most features as not
//! converged (see `KltConfig::for_camera_frames`).

mod klt_common;

use klt_common::{Rng, Texture, quantile};
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{KltConfig, Point, select_features, track_features};

const W: usize = 320;
const H: usize = 240;
const NOISE_SIGMA: f32 = 5.5;
/// Rendered worlds at 320×240 have far less contrast than the test texture (σ ≈ 35):
/// most of their features have minimum eigenvalues just above the selection threshold.
const CONTRAST: f32 = 0.5;

/// Gaussian noise (Box–Muller from the test generator), rounded and clipped to 0..255.
fn noisy(clean: &[f32], rng: &mut Rng) -> GrayImage {
    let pixels = clean
        .iter()
        .map(|&v| {
            let (u1, u2) = (rng.unit().max(1e-7), rng.unit());
            let n = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
            (128.0 + CONTRAST * (v - 128.0) + NOISE_SIGMA * n)
                .round()
                .clamp(0.0, 255.0) as u8
        })
        .collect();
    GrayImage::new(W, H, pixels).expect("size matches")
}

/// (share tracked to within 0.5 px, median error of those) for `config`.
fn score(config: &KltConfig) -> (f32, f32) {
    let texture = Texture::new(31);
    let (dx, dy) = (1.3_f32, -0.7_f32);
    let first = texture.render_f32(W, H, |x, y| (x, y));
    let second = texture.render_f32(W, H, |x, y| (x - dx, y - dy));
    let mut rng = Rng::new(7);
    let (i, j) = (noisy(&first, &mut rng), noisy(&second, &mut rng));
    let (pi, pj) = (
        Pyramid::new(&i, config.pyramid_levels),
        Pyramid::new(&j, config.pyramid_levels),
    );
    let points: Vec<Point> = select_features(&pi, config, 100, &[])
        .iter()
        .map(|s| s.point)
        .collect();
    assert!(points.len() >= 80, "{} features selected", points.len());
    let errors: Vec<f32> = track_features(config, &pi, &pj, &points, None)
        .iter()
        .zip(&points)
        .filter(|(t, _)| t.status.is_tracked())
        .map(|(t, p)| t.point.distance(Point::new(p.x + dx, p.y + dy)))
        .collect();
    let errors: Vec<f32> = errors.into_iter().filter(|&e| e < 0.5).collect();
    (
        errors.len() as f32 / points.len() as f32,
        quantile(&errors, 0.5),
    )
}

#[test]
fn camera_frame_settings_keep_true_matches_under_sensor_noise() {
    let (kept, median) = score(&KltConfig::for_camera_frames());
    let (kept_clean_defaults, _) = score(&KltConfig::default());
    println!(
        "σ = {NOISE_SIGMA}: camera-frame settings keep {:.1} % (median {median:.3} px), \
         clean-image defaults {:.1} %",
        100.0 * kept,
        100.0 * kept_clean_defaults
    );
    assert!(kept >= 0.9, "kept {kept}");
    assert!(median <= 0.25, "median error {median} px");
    assert!(
        kept >= kept_clean_defaults,
        "camera settings {kept} vs clean defaults {kept_clean_defaults}"
    );
}
