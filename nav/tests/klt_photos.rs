//! The loss test of the tracker on real photographs (scikit-image's sample images,
//! `tests/fixtures/photos/`, licences in `LICENSE.md` there) warped by known shifts, a
//! rotation, a scale change and a gain/bias change: correct tracks on strong texture are
//! kept — the residue limit scales with the window's contrast — and features tracked
//! into an unrelated photograph are still reported lost. `cargo run -p qualnav --example
//! klt_photos` prints the whole comparison with OpenCV's pyramidal Lucas–Kanade.

mod klt_photos_common;

use klt_photos_common::{cases, configs, track, within};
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
