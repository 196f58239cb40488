//! The tracker against OpenCV's pyramidal Lucas–Kanade on the real-photograph fixtures
//! of `nav/tests/fixtures/photos/`: per photograph and warp, how many of the features end
//! within 0.5 px of the truth, how many are tracked further off, how many are lost with
//! a correct position (and why), and OpenCV's count within 0.5 px (7×7 window, 4 levels
//! both). `cargo run -p qualnav --example klt_photos`.

#[path = "../tests/klt_photos_common/mod.rs"]
mod klt_photos_common;

use klt_photos_common::{cases, configs, track, within};

fn main() {
    println!(
        "config         photo      case                   n  within  off  lost-correct  lost  opencv-within"
    );
    for (label, config) in configs() {
        for ((photo, case), features) in cases() {
            let tracks = track(&config, &photo, &case, &features);
            let (mut ok, mut off, mut lost_ok, mut lost) = (0, 0, 0, 0);
            for (t, f) in tracks.iter().zip(&features) {
                let correct = f.truth.is_some_and(|q| within(t.point, q));
                match (t.status.is_tracked(), correct) {
                    (true, true) => ok += 1,
                    (true, false) => off += 1,
                    (false, true) => lost_ok += 1,
                    (false, false) => lost += 1,
                }
            }
            let opencv = features
                .iter()
                .filter(|f| {
                    f.opencv
                        .is_some_and(|p| f.truth.is_some_and(|q| within(p, q)))
                })
                .count();
            println!(
                "{label:14} {photo:10} {case:20} {:3} {ok:7} {off:4} {lost_ok:13} {lost:5} {opencv:14}",
                features.len()
            );
        }
    }
}
