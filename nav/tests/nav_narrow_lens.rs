//! Teaching and closed-loop replay through a narrow lens (§V-C: the paper follows the
//! same kind of route with a webcam and with a machine-vision camera behind an 8 mm lens,
//! about 25° wide, "without changing any parameters between runs"). Through a lens 2.4×
//! longer than the test corridor's 60° one the same surfaces are magnified 2.4×: their
//! image gradients are that much weaker and the structure tensor's eigenvalues about 6×
//! smaller, while a low-noise camera still sees the texture far above its noise. The
//! selection threshold must let that texture be selected; with too high a threshold
//! (10 (gray/px)², the default before this test) the corridor seen through this lens gave
//! 5, 2, 1, 0 and 0 features for its five segments, and the replay could not start.

mod support;

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::sync::OnceLock;

use qualnav::control::ControlConfig;
use qualnav::replay::{ReplayConfig, Replayer};
use qualnav::route::Route;
use qualnav::run::{ReplayEnd, replay_loop};
use support::*;

/// The test corridor seen through a 25° lens (the simulated machine-vision camera's
/// 25.4°), with the low sensor noise of the other tests (σ = 1 gray level).
fn narrow_scene() -> Scene {
    Scene {
        hfov_deg: 25.0,
        ..Scene::default()
    }
}

/// The route taught along the corridor's centre line with the default configuration.
fn route() -> &'static Route {
    static ROUTE: OnceLock<Route> = OnceLock::new();
    ROUTE.get_or_init(|| teach(&taught_frames(&narrow_scene())))
}

#[test]
fn a_narrow_lens_still_gives_features_on_both_sides_of_every_segment() {
    let route = route();
    assert_eq!(route.segments.len(), 5);
    let min_features = ReplayConfig::default().min_features;
    let centre_x = WIDTH as f32 / 2.0;
    for (i, seg) in route.segments.iter().enumerate() {
        let left = seg.features.iter().filter(|f| f.first.x < centre_x).count();
        let right = seg.features.len() - left;
        // Enough to drive on (the replayer stops below `min_features`), and on both
        // halves of the image: §II-D needs features on both sides to see both turns.
        assert!(
            seg.features.len() >= min_features && left >= 1 && right >= 1,
            "segment {i}: {left} features left and {right} right of the centre"
        );
    }
    // The first segments, whose view is least magnified, are as rich as a wide lens's.
    assert!(route.segments[0].features.len() >= 40);
}

/// Replays the route closed loop from a start yawed by `yaw_deg` (positive left).
fn replay_from_yaw(yaw_deg: f64, seed: u64) -> (ReplayEnd, Pose) {
    let scene = narrow_scene();
    let body = RefCell::new(Body::new(
        &scene,
        Pose {
            x_m: 0.0,
            z_m: 0.0,
            yaw_deg,
        },
        400,
        Noise { sigma: SIGMA, seed },
    ));
    // A faster turn than the paper's 3°/s: the taught path is only 4 s long.
    let config = ReplayConfig {
        control: ControlConfig {
            forward_speed_mps: SPEED_MPS,
            turn_rate_dps: 6.0,
            ..ControlConfig::default()
        },
        lost_timeout_s: 1.0,
        ..ReplayConfig::default()
    };
    let mut replayer = Replayer::new(route().clone(), config).unwrap();
    let outcome = replay_loop(
        &mut BodyCamera(&body),
        &mut BodyBase(&body),
        &mut replayer,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    let pose = body.borrow().pose;
    (outcome.end, pose)
}

#[test]
fn closed_loop_replay_through_a_narrow_lens_corrects_a_yawed_start_either_way() {
    // The simulated machine-vision trial starts 2° off the taught heading.
    for (yaw_deg, seed) in [(2.0, 13), (-2.0, 14)] {
        let (end, pose) = replay_from_yaw(yaw_deg, seed);
        assert_eq!(end, ReplayEnd::Finished, "start yaw {yaw_deg}°: {pose:?}");
        assert!(
            pose.yaw_deg.abs() < 1.0,
            "start yaw {yaw_deg}°: ends at {pose:?}"
        );
        assert!(pose.x_m.abs() < 0.05, "start yaw {yaw_deg}°: {pose:?}");
        // It drove the whole taught path (3 m), not stopping at the start.
        assert!(pose.z_m > 2.9, "start yaw {yaw_deg}°: {pose:?}");
    }
}
