//! The tracker never panics and reports why a feature is lost: features walking off the
//! image, non-finite input, flat windows, tiny images, and tracking a small stored patch
//! (25×25, as teaching stores) into a full frame.

mod klt_common;

use klt_common::{Texture, Warp};
use qualnav::image::{FloatImage, GrayImage, Pyramid};
use qualnav::klt::{
    Illumination, KltConfig, LostReason, Point, TrackStatus, select_features, track_features,
};

const W: usize = 160;
const H: usize = 120;

fn frames(shift: Point) -> (Pyramid, Pyramid) {
    let t = Texture::new(3);
    let a = t.render(W, H, 1.0, 0.0, |x, y| (x, y));
    let b = t.render(W, H, 1.0, 0.0, |x, y| (x - shift.x, y - shift.y));
    (Pyramid::new(&a, 4), Pyramid::new(&b, 4))
}

#[test]
fn features_walking_off_the_image_are_lost_out_of_image() {
    let (a, b) = frames(Point::new(-6.0, 0.0));
    let config = KltConfig::default();
    // Near the left edge: the scene moves 6 px left, out of the frame.
    let points = [
        Point::new(6.0, 60.0),
        Point::new(3.0, 30.0),
        Point::new(80.0, 60.0),
    ];
    let tracks = track_features(&config, &a, &b, &points, None);
    assert_eq!(tracks[0].status, TrackStatus::Lost(LostReason::OutOfImage));
    assert_eq!(tracks[1].status, TrackStatus::Lost(LostReason::OutOfImage));
    assert!(tracks[2].status.is_tracked());
    assert!(tracks[2].point.distance(Point::new(74.0, 60.0)) < 0.1);
    // A guess far outside the image.
    let far = [Point::new(1e7, -1e7)];
    let t = track_features(&config, &a, &b, &points[2..], Some(&far));
    assert_eq!(t[0].status, TrackStatus::Lost(LostReason::OutOfImage));
}

#[test]
fn non_finite_input_never_panics() {
    let (a, b) = frames(Point::new(1.0, 1.0));
    let points = [
        Point::new(f32::NAN, 10.0),
        Point::new(f32::INFINITY, 10.0),
        Point::new(50.0, 50.0),
    ];
    let guesses = [
        Point::new(1.0, 1.0),
        Point::new(1.0, 1.0),
        Point::new(f32::NAN, 0.0),
    ];
    for illumination in [
        Illumination::Constant,
        Illumination::GainBiasPaper,
        Illumination::GainBiasMoments,
    ] {
        let config = KltConfig {
            illumination,
            ..KltConfig::default()
        };
        let t = track_features(&config, &a, &b, &points, Some(&guesses));
        assert_eq!(t.len(), 3);
        assert!(t.iter().all(|t| !t.status.is_tracked()));
        // Fewer guesses than points: the rest start at their own position.
        let t = track_features(&config, &a, &b, &points[2..], Some(&[]));
        assert!(t[0].status.is_tracked());
    }
    // NaN pixels (a float image from anywhere) must not panic either.
    let nan = FloatImage::new(W, H, vec![f32::NAN; W * H]).unwrap();
    let pn = Pyramid::from_float(nan, 3);
    let t = track_features(&KltConfig::default(), &pn, &b, &points[2..], None);
    assert!(!t[0].status.is_tracked());
    assert!(select_features(&pn, &KltConfig::default(), 10, &[]).is_empty());
}

#[test]
fn flat_windows_are_lost_with_small_determinant() {
    let flat = Pyramid::new(&GrayImage::from_fn(W, H, |_, _| 90), 3);
    let t = track_features(
        &KltConfig::default(),
        &flat,
        &flat,
        &[Point::new(80.0, 60.0)],
        None,
    );
    assert_eq!(t[0].status, TrackStatus::Lost(LostReason::SmallDeterminant));
}

#[test]
fn a_changed_scene_is_lost_with_large_residue() {
    let a = Texture::new(3).render(W, H, 1.0, 0.0, |x, y| (x, y));
    let b = Texture::new(4).render(W, H, 1.0, 0.0, |x, y| (x, y));
    let (a, b) = (Pyramid::new(&a, 3), Pyramid::new(&b, 3));
    // Correct matches of these clean frames have residues near 1; wrong fits of a 7×7
    // window (α, β free) rarely get under 6.
    let config = KltConfig {
        max_residue: 5.0,
        ..KltConfig::default()
    };
    let points: Vec<Point> = select_features(&a, &config, 40, &[])
        .iter()
        .map(|s| s.point)
        .collect();
    let t = track_features(&config, &a, &b, &points, None);
    let tracked = t.iter().filter(|t| t.status.is_tracked()).count();
    assert!(
        tracked <= points.len() / 10,
        "{tracked} of {} tracked",
        points.len()
    );
    assert!(
        t.iter()
            .any(|t| t.status == TrackStatus::Lost(LostReason::LargeResidue))
    );
}

#[test]
fn tiny_and_degenerate_images_never_panic() {
    let config = KltConfig {
        pyramid_levels: 8,
        window: 0,
        max_iterations: 0,
        ..KltConfig::default()
    };
    for (w, h) in [(1, 1), (2, 7), (9, 9), (13, 4)] {
        let img = GrayImage::from_fn(w, h, |x, y| (x * 31 + y * 17) as u8);
        let p = Pyramid::new(&img, 8);
        assert!(p.levels() >= 1);
        let t = track_features(
            &config,
            &p,
            &p,
            &[Point::new(0.0, 0.0), Point::new(4.0, 4.0)],
            None,
        );
        assert_eq!(t.len(), 2);
        let _ = select_features(&p, &config, 5, &[]);
    }
}

/// Tracks 25×25 patches cut around features of one frame into a frame whose scene moved
/// by `shift`, starting at the stored positions; returns (found within 0.2 px, checked).
/// (0.2 px: the tracker reads level 0 smoothed, which on this synthetic texture leaves a
/// few of the found patches 0.10–0.15 px off; the test is of the patch pyramid's reach.)
fn find_patches(shift: Point) -> (usize, usize) {
    let texture = Texture::new(11);
    let frame0 = texture.render(W, H, 1.0, 0.0, |x, y| (x, y));
    let warp = Warp::translation(shift.x, shift.y);
    let frame1 = texture.render(W, H, 1.0, 0.0, |x, y| (x - shift.x, y - shift.y));
    let full0 = Pyramid::new(&frame0, 4);
    let full1 = Pyramid::new(&frame1, 4);
    let config = KltConfig::default();
    let (mut found, mut checked) = (0, 0);
    for f in select_features(&full0, &config, 30, &[]) {
        let (cx, cy) = (f.point.x as usize, f.point.y as usize);
        let truth = warp.apply(f.point);
        let inside = |v: f32, n: usize| v >= 8.0 && v <= (n - 9) as f32;
        if cx < 12
            || cy < 12
            || cx + 12 >= W
            || cy + 12 >= H
            || !inside(truth.x, W)
            || !inside(truth.y, H)
        {
            continue;
        }
        checked += 1;
        let patch =
            GrayImage::from_fn(25, 25, |x, y| frame0.get(cx - 12 + x, cy - 12 + y).unwrap());
        let patch_pyr = Pyramid::new(&patch, 4);
        let t = track_features(
            &config,
            &patch_pyr,
            &full1,
            &[Point::new(12.0, 12.0)],
            Some(&[f.point]),
        );
        if t[0].status.is_tracked() && t[0].point.distance(truth) < 0.2 {
            found += 1;
        }
    }
    (found, checked)
}

#[test]
fn a_stored_patch_is_found_in_a_full_frame() {
    // Teaching stores a 25×25 patch around each feature; replay tracks that patch (its own
    // small pyramid) into the current full frame, starting from the stored position.
    // A patch's pyramid has three usable levels for a 7×7 window (25, 13, 7 px), so it
    // reaches about ±10 px; 20 of 22 are found at (−9.5, 6.2), all at (4.3, −2.6).
    for (shift, bar) in [(Point::new(4.3, -2.6), 0.9), (Point::new(-9.5, 6.2), 0.8)] {
        let (found, checked) = find_patches(shift);
        assert!(checked >= 10);
        assert!(
            found as f32 >= bar * checked as f32,
            "{shift:?}: {found} of {checked}"
        );
    }
}

#[test]
fn every_window_size_tracks_the_same_shift() {
    // Sizes 5–11 run compiled-in copies of the tracker, the others the general one (4 is
    // rounded up to 5). A 3×3 window is too small to be accurate and is left out.
    let shift = Point::new(1.6, -0.7);
    let (a, b) = frames(shift);
    for window in [4, 5, 7, 9, 11, 13, 15, 21] {
        let config = KltConfig {
            window,
            ..KltConfig::default()
        };
        let points: Vec<Point> = select_features(&a, &config, 20, &[])
            .iter()
            .map(|s| s.point)
            .collect();
        assert!(points.len() >= 10, "window {window}");
        let t = track_features(&config, &a, &b, &points, None);
        let good = points
            .iter()
            .zip(&t)
            .filter(|(p, t)| {
                t.status.is_tracked()
                    && t.point.distance(Point::new(p.x + shift.x, p.y + shift.y)) < 0.25
            })
            .count();
        assert!(
            good * 10 >= points.len() * 9,
            "window {window}: {good} of {}",
            points.len()
        );
    }
}

#[test]
fn absurd_configurations_never_panic() {
    let (a, b) = frames(Point::new(1.0, 0.5));
    let absurd = [
        KltConfig {
            window: usize::MAX,
            ..KltConfig::default()
        },
        KltConfig {
            border_px: usize::MAX,
            pyramid_levels: usize::MAX,
            ..KltConfig::default()
        },
        KltConfig {
            min_eigenvalue: f32::NAN,
            ..KltConfig::default()
        },
        KltConfig {
            min_distance_px: f32::INFINITY,
            min_displacement_px: f32::NAN,
            max_residue: f32::NAN,
            min_determinant: f32::NEG_INFINITY,
            max_iterations: usize::MAX / 2,
            ..KltConfig::default()
        },
        KltConfig {
            min_eigenvalue: -1.0,
            min_distance_px: -5.0,
            min_displacement_px: -1.0,
            max_iterations: 3,
            ..KltConfig::default()
        },
    ];
    for (k, config) in absurd.iter().enumerate() {
        let _ = Pyramid::new(&GrayImage::from_fn(8, 8, |x, _| x as u8), usize::MAX);
        let sel = select_features(&a, config, 10, &[]);
        let points: Vec<Point> = sel.iter().map(|s| s.point).collect();
        // A 127-px window or an endless border leave no room and a NaN threshold accepts
        // nothing; the last two configurations still select (and track).
        if k >= 3 {
            assert!(!points.is_empty(), "config {k}");
        }
        let mut all = points.clone();
        all.push(Point::new(80.0, 60.0));
        let t = track_features(config, &a, &b, &all, None);
        assert_eq!(t.len(), all.len());
    }
}
