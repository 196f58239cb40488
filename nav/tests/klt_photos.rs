//! The loss test of the tracker on real photographs (scikit-image's sample images,
//! `tests/fixtures/photos/`, licences in `LICENSE.md` there) warped by known shifts, a
//! rotation, a scale change and a gain/bias change: correct tracks on strong texture are
//! kept — the residue limit scales with the window's contrast — and features tracked
//! into an unrelated photograph are still reported lost. `cargo run -p qualnav --example
//! klt_photos` prints the whole comparison with OpenCV's pyramidal Lucas–Kanade.

mod klt_photos_common;

use klt_photos_common::{Feature, cases, configs, track, within};
use qualnav::klt::{KltConfig, LostReason, TrackStatus};

/// Over every warped case: (tracks ending within 0.5 px of the truth but reported lost
/// for their residue, features).
fn correct_but_lost_for_residue(config: &KltConfig) -> (usize, usize) {
    let (mut lost, mut total) = (0, 0);
    for ((photo, case), features) in cases() {
        if case.starts_with("unrelated:") {
            continue;
        }
        let tracks = track(config, &photo, &case, &features);
        for (t, f) in tracks.iter().zip(&features) {
            total += 1;
            if t.status == TrackStatus::Lost(LostReason::LargeResidue)
                && within(t.point, f.truth.expect("a warped case has the truth"))
            {
                lost += 1;
            }
        }
    }
    (lost, total)
}

#[test]
fn correct_tracks_on_strong_texture_are_not_lost_for_their_residue() {
    for (label, config) in configs() {
        let (lost, total) = correct_but_lost_for_residue(&config);
        assert!(total > 1000, "{total}");
        assert!(
            lost * 100 <= total,
            "{label}: {lost} of {total} correct tracks reported lost for their residue"
        );
    }
}

#[test]
fn an_absolute_residue_limit_alone_loses_the_strongest_windows() {
    // The scaled part turned off: the absolute limit rejects the correct tracks of the
    // highest-contrast windows (their resampling residue is 8–11 gray levels) — the
    // behaviour the contrast-scaled limit exists to fix.
    let absolute_only = KltConfig {
        max_relative_residue: 0.0,
        ..KltConfig::default()
    };
    let (lost_abs, total) = correct_but_lost_for_residue(&absolute_only);
    let (lost_scaled, _) = correct_but_lost_for_residue(&KltConfig::default());
    assert!(lost_abs * 10 >= total, "{lost_abs} of {total}");
    assert!(lost_scaled * 10 <= lost_abs, "{lost_scaled} vs {lost_abs}");
}

#[test]
fn features_tracked_into_an_unrelated_photograph_are_lost() {
    // 7×7 windows do meet look-alikes by chance (a correlation of 0.9 somewhere within
    // the pyramid's reach), so a few survive; almost all must be reported lost.
    let config = KltConfig::default();
    let (mut kept, mut total) = (0, 0);
    for ((photo, case), features) in cases() {
        if !case.starts_with("unrelated:") {
            continue;
        }
        let tracks = track(&config, &photo, &case, &features);
        let here = tracks.iter().filter(|t| t.status.is_tracked()).count();
        assert!(
            here * 10 <= features.len(),
            "{photo} → {case}: {here} of {} kept",
            features.len()
        );
        kept += here;
        total += features.len();
    }
    assert!(total > 200, "{total}");
    assert!(kept * 100 <= total * 6, "{kept} of {total} kept");
}

#[test]
fn the_scaled_limit_still_rejects_what_the_absolute_limit_rejects_in_unrelated_images() {
    // Scaling the limit up for strong windows must not let mistracks through: on the
    // unrelated pairs it keeps no more than the absolute limit alone, give or take two.
    let absolute_only = KltConfig {
        max_relative_residue: 0.0,
        ..KltConfig::default()
    };
    let kept = |config: &KltConfig| {
        cases()
            .into_iter()
            .filter(|((_, case), _)| case.starts_with("unrelated:"))
            .map(|((photo, case), features)| {
                track(config, &photo, &case, &features)
                    .iter()
                    .filter(|t| t.status.is_tracked())
                    .count()
            })
            .sum::<usize>()
    };
    let (abs, scaled) = (kept(&absolute_only), kept(&KltConfig::default()));
    assert!(scaled <= abs + 2, "scaled {scaled}, absolute {abs}");
}

/// One warped case's count of features tracked to within 0.5 px of the truth, against
/// OpenCV's pyramidal LK's (same 7×7 window and 4 levels; its results are in the
/// fixtures).
struct WithinCount {
    label: &'static str,
    photo: String,
    case: String,
    features: usize,
    ours: usize,
    opencv: usize,
}

/// The counts of every config and every warped case whose name `wanted` accepts.
fn within_counts(wanted: impl Fn(&str) -> bool) -> Vec<WithinCount> {
    let mut out = Vec::new();
    for (label, config) in configs() {
        for ((photo, case), features) in cases() {
            if case.starts_with("unrelated:") || !wanted(&case) {
                continue;
            }
            let truth = |f: &Feature| f.truth.expect("a warped case has the truth");
            let tracks = track(&config, &photo, &case, &features);
            let ours = tracks
                .iter()
                .zip(&features)
                .filter(|(t, f)| t.status.is_tracked() && within(t.point, truth(f)))
                .count();
            let opencv = features
                .iter()
                .filter(|f| f.opencv.is_some_and(|o| within(o, truth(f))))
                .count();
            out.push(WithinCount {
                label,
                features: features.len(),
                photo,
                case,
                ours,
                opencv,
            });
        }
    }
    out
}

/// Asserts that on every case `wanted` accepts (`expected` of them over both configs)
/// this tracker has at least `share` × OpenCV's count within 0.5 px.
fn at_least_share_of_opencv(wanted: impl Fn(&str) -> bool, expected: usize, share: f32) {
    let counts = within_counts(wanted);
    assert_eq!(counts.len(), expected);
    for c in counts {
        assert!(
            c.ours as f32 >= share * c.opencv as f32,
            "{} {} {}: {} vs OpenCV's {}",
            c.label,
            c.photo,
            c.case,
            c.ours,
            c.opencv
        );
    }
}

#[test]
fn as_many_tracks_within_half_a_pixel_as_opencv_under_shifts_and_scale() {
    // Under the 4° rotation this tracker falls short of OpenCV by up to an eighth (next
    // test).
    at_least_share_of_opencv(|case| case.starts_with("shift") || case == "scale", 24, 1.0);
}

#[test]
fn a_small_rotation_keeps_nearly_as_many_tracks_within_half_a_pixel_as_opencv() {
    // A translation-only window under a 4° rotation: this tracker ends 0–5 fewer of
    // 49–83 features within 0.5 px than OpenCV (the most on the coffee photograph's fine
    // wood grain with the navigator's 0.1 px stop). A regression bound, not parity.
    at_least_share_of_opencv(|case| case == "rotate", 8, 0.85);
}

#[test]
fn nine_in_ten_tracks_end_within_half_a_pixel_under_gain_and_bias() {
    // Frame 1 is 0.7 × frame 0 + 30 (and shifted): no window saturates. OpenCV's LK,
    // with no brightness model, keeps 23–43 of 49–83 within 0.5 px.
    let counts = within_counts(|case| case == "gain-bias");
    assert_eq!(counts.len(), 2 * 4);
    for c in counts {
        let (label, photo, ours, n) = (c.label, c.photo, c.ours, c.features);
        assert!(ours * 10 >= n * 9, "{label} {photo}: {ours} of {n}");
    }
}
