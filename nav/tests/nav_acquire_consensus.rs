//! Segment-start acquisition on fine, noise-like texture (§III, §IV-B). Outdoors the
//! stored 25×25 patches often show asphalt or a wall whose texture is barely stronger
//! than the webcam's sensor noise: at its true place such a patch correlates at only
//! σ_t² / (σ_t² + σ_n²) ≈ 0.5–0.8 with the new frame, below the strict 0.8, and the 7×7
//! tracking window cannot pull it in from more than a few pixels. Replays of the
//! simulated parking lot were lost at segment starts with 0 of 29 stored features found
//! although the robot stood 6 cm from the taught start. The consensus search
//! (`ReplayConfig::acquire_scan_x_px`) correlates every patch over a window and accepts
//! the matches that agree on one displacement.
//!
//! Each test builds a one-segment route from a synthetic teaching image and replays a
//! frame of the same texture shifted by a known amount, with fresh sensor noise. It
//! checks that the acquisition without it (`acquire_scan_x_px = 0`) finds too few features,
//! and that the consensus search finds enough — every one at its true place.

use qualnav::drive::Frame;
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{KltConfig, Point, select_features};
use qualnav::replay::{ReplayConfig, ReplayState, Replayer};
use qualnav::route::{Route, RouteSettings, Segment, StoredFeature};

const WIDTH: usize = 320;
const HEIGHT: usize = 240;
const PATCH: usize = 25;

/// Deterministic hash to [0, 1).
fn hash(a: i64, b: i64, seed: u64) -> f64 {
    let mut h = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Standard normal sample from two hashes (Box–Muller).
fn gauss(a: i64, b: i64, seed: u64) -> f64 {
    let u1 = hash(a, b, seed).max(1e-12);
    let u2 = hash(a, b, seed ^ 0xABCD_EF01);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Fine texture over the plane: a 2-px lattice of random gray levels, bilinearly
/// interpolated, of standard deviation about `contrast`, around 128.
fn texture(x: i64, y: i64, contrast: f64) -> f64 {
    let (gx, gy) = (x.div_euclid(2), y.div_euclid(2));
    let (fx, fy) = (x.rem_euclid(2) as f64 / 2.0, y.rem_euclid(2) as f64 / 2.0);
    let v = |i: i64, j: i64| gauss(i, j, 7);
    let top = v(gx, gy) * (1.0 - fx) + v(gx + 1, gy) * fx;
    let bottom = v(gx, gy + 1) * (1.0 - fx) + v(gx + 1, gy + 1) * fx;
    // Bilinear mixing lowers the lattice's unit variance; 1.6 restores about `contrast`.
    128.0 + 1.6 * contrast * (top * (1.0 - fy) + bottom * fy)
}

/// The texture seen shifted by (dx, dy) pixels (a feature at p appears at p + d), with
/// sensor noise of σ `noise` drawn with `seed`.
fn frame(dx: i64, dy: i64, contrast: f64, noise: f64, seed: u64) -> GrayImage {
    GrayImage::from_fn(WIDTH, HEIGHT, |x, y| {
        let (x, y) = (x as i64, y as i64);
        let v = texture(x - dx, y - dy, contrast) + noise * gauss(x, y, seed);
        v.round().clamp(0.0, 255.0) as u8
    })
}

/// A one-segment route taught on `image`: the best-textured features away from the
/// border (so a shifted start keeps them in view), with their 25×25 patches.
fn route_from(image: &GrayImage) -> Route {
    let klt = KltConfig::for_camera_frames();
    let pyramid = Pyramid::new(image, klt.pyramid_levels);
    let half = (PATCH / 2) as f32;
    let margin = 60.0;
    let features: Vec<StoredFeature> = select_features(&pyramid, &klt, 200, &[])
        .into_iter()
        .map(|s| Point::new(s.point.x.round(), s.point.y.round()))
        .filter(|p| {
            p.x >= margin
                && p.x < WIDTH as f32 - margin
                && p.y >= margin / 2.0
                && p.y < HEIGHT as f32 - margin / 2.0
        })
        .take(30)
        .map(|p| {
            let (x0, y0) = ((p.x - half) as usize, (p.y - half) as usize);
            let patch = (0..PATCH)
                .flat_map(|j| (0..PATCH).map(move |i| (i, j)))
                .map(|(i, j)| image.get(x0 + i, y0 + j).expect("patch inside the image"))
                .collect();
            StoredFeature {
                patch,
                first: p,
                milestone: p,
            }
        })
        .collect();
    assert!(
        features.len() >= 20,
        "only {} features selected",
        features.len()
    );
    Route {
        settings: RouteSettings {
            image_width: WIDTH as u32,
            image_height: HEIGHT as u32,
            segment_duration_s: 0.8,
            patch_size: PATCH as u32,
            max_features: 50,
        },
        segments: vec![Segment {
            first_frame: 0,
            milestone_frame: 12,
            first_time_s: 0.0,
            milestone_time_s: 0.8,
            features,
        }],
    }
}

struct Outcome {
    state: ReplayState,
    tracked: usize,
    stored: usize,
    /// Largest distance of an acquired feature from its true place, pixels.
    worst_error_px: f32,
}

fn acquire(route: &Route, image: GrayImage, shift: (i64, i64), config: ReplayConfig) -> Outcome {
    let mut replayer = Replayer::new(route.clone(), config).expect("valid route and config");
    let decision = replayer
        .step(&Frame { time_s: 0.0, image })
        .expect("frame of the route's size");
    assert!(decision.acquired);
    let seg = &route.segments[0];
    let worst_error_px = decision
        .features
        .iter()
        .map(|f| {
            let truth = seg.features[f.index].first;
            f.current.distance(Point::new(
                truth.x + shift.0 as f32,
                truth.y + shift.1 as f32,
            ))
        })
        .fold(0.0, f32::max);
    Outcome {
        state: decision.state,
        tracked: decision.tracked,
        stored: decision.stored,
        worst_error_px,
    }
}

/// Without the consensus search: strict correlation at the predicted positions, then
/// the ±8/16/24 px offsets.
fn old_acquisition() -> ReplayConfig {
    ReplayConfig {
        acquire_scan_x_px: 0,
        acquire_neighbours: 0,
        ..ReplayConfig::default()
    }
}

/// The consensus search at its measured setting (see `acquire_scan_x_px`).
fn consensus() -> ReplayConfig {
    ReplayConfig {
        acquire_scan_x_px: 40,
        acquire_scan_y_px: 10,
        ..ReplayConfig::default()
    }
}

/// Teaches on `frame(0, 0, ..)` (noise seed `seed`), starts the replay at `shift` (seed
/// `seed + 1`): the old acquisition must find fewer than its 25 % (else the case tests
/// nothing), the consensus search at least `found_fraction` of the stored features, each
/// within 1 px of its true place. Returns the old acquisition's outcome.
fn old_misses_and_consensus_finds(
    contrast: f64,
    noise: f64,
    seed: u64,
    shift: (i64, i64),
    found_fraction: f64,
) -> Outcome {
    let route = route_from(&frame(0, 0, contrast, noise, seed));
    let old = acquire(
        &route,
        frame(shift.0, shift.1, contrast, noise, seed + 1),
        shift,
        old_acquisition(),
    );
    let needed = (0.25 * old.stored as f32).ceil() as usize;
    assert!(
        old.tracked < needed,
        "the old acquisition found {} of {} (needs fewer than {needed} for this test to mean anything)",
        old.tracked,
        old.stored
    );
    let new = acquire(
        &route,
        frame(shift.0, shift.1, contrast, noise, seed + 1),
        shift,
        consensus(),
    );
    assert_eq!(new.state, ReplayState::Driving);
    assert!(
        new.tracked as f64 >= found_fraction * new.stored as f64,
        "found only {} of {} stored features",
        new.tracked,
        new.stored
    );
    assert!(
        new.worst_error_px <= 1.0,
        "a feature was acquired {} px from its true place",
        new.worst_error_px
    );
    old
}

/// Webcam-like noise (σ 6 gray levels) on texture of σ ≈ 8: the true matches correlate
/// at about 0.64, below the strict 0.8, so the old acquisition finds (almost) none even
/// from a start only a few pixels off, and stops. (At σ ≈ 9 the tracker, which reads
/// level 0 smoothed, brings a third of the patches home to where they pass 0.8.)
#[test]
fn noisy_fine_texture_is_acquired_below_the_strict_correlation() {
    let old = old_misses_and_consensus_finds(8.0, 6.0, 1, (5, 2), 0.5);
    assert_eq!(old.state, ReplayState::OccludedStopped);
}

/// A start 38 px off to the side (and 4 px vertically): beyond the old ±24 px offset
/// search's reach on fine texture, within the consensus search's ±40 px.
#[test]
fn start_shifted_beyond_the_old_offset_search_is_acquired() {
    old_misses_and_consensus_finds(14.0, 3.0, 3, (-38, 4), 0.75);
}

/// Texture unrelated to the taught one (another place): the consensus search must not
/// invent a match — the correlations peak by chance, at displacements that disagree.
#[test]
fn unrelated_texture_is_not_acquired() {
    let (contrast, noise) = (9.0, 6.0);
    let route = route_from(&frame(0, 0, contrast, noise, 5));
    // 1000 px away on the texture plane: a different patch of asphalt.
    let other = frame(1000, 517, contrast, noise, 6);
    let mut replayer = Replayer::new(route, consensus()).expect("valid");
    let decision = replayer
        .step(&Frame {
            time_s: 0.0,
            image: other,
        })
        .expect("frame of the route's size");
    assert_eq!(decision.state, ReplayState::OccludedStopped);
    assert_eq!(decision.tracked, 0);
}
