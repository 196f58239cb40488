//! Replay slower than the teaching (§IV-B): the paper teaches at 100 mm/s and replays at
//! 40 mm/s indoors (750 → 350 mm/s outdoors), so per frame the view — and the MSE
//! against the milestone — changes 2–2.5× less than it did when taught, and sensor and
//! tracking noise weigh that much more. A closed-loop unicycle body (the corridor
//! generator of `support`) replays the route taught at `SPEED_MPS` at 0.4× and 0.5× that
//! speed, and with a small lateral/yaw start offset; it must follow every segment to the
//! end and detect each milestone near where it was taught.

mod support;

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::sync::OnceLock;

use qualnav::control::ControlConfig;
use qualnav::replay::{MilestoneEvent, ReplayConfig, Replayer};
use qualnav::route::Route;
use qualnav::run::{ReplayEnd, replay_loop};
use support::*;

fn route() -> &'static Route {
    static ROUTE: OnceLock<Route> = OnceLock::new();
    ROUTE.get_or_init(|| teach(&taught_frames(&Scene::default())))
}

/// Where milestone `k` was taught: distance along the corridor, metres (the taught run
/// moves at `SPEED_MPS` along the centre line from z = 0).
fn taught_milestone_z_m(route: &Route, k: usize) -> f64 {
    route.segments[k].milestone_frame as f64 / FPS * SPEED_MPS
}

struct Run {
    end: ReplayEnd,
    milestones: Vec<MilestoneEvent>,
    /// Body pose at every frame index.
    poses: Vec<Pose>,
}

fn replay(speed_mps: f64, start: Pose, seed: u64) -> Run {
    let scene = Scene::default();
    let route = route();
    let taught_length_m = taught_milestone_z_m(route, route.segments.len() - 1);
    // Enough frames to cover the route at this speed, and half again.
    let max_frames = (1.5 * taught_length_m / speed_mps * FPS).ceil() as u64;
    let body = RefCell::new(Body::new(
        &scene,
        start,
        max_frames,
        Noise {
            sigma: REPLAY_SIGMA,
            seed,
        },
    ));
    let config = ReplayConfig {
        control: ControlConfig {
            forward_speed_mps: speed_mps,
            ..ControlConfig::default()
        },
        ..ReplayConfig::default()
    };
    let mut replayer = Replayer::new(route.clone(), config).unwrap();
    let mut milestones = Vec::new();
    let mut poses = Vec::new();
    let outcome = replay_loop(
        &mut BodyCamera(&body),
        &mut BodyBase(&body),
        &mut replayer,
        |_, d| {
            // The frame of this decision was rendered at the body's current pose (the
            // command just sent takes effect from the next frame on).
            poses.push(body.borrow().pose);
            milestones.extend(d.milestone);
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    Run {
        end: outcome.end,
        milestones,
        poses,
    }
}

/// The run finished, reached every milestone in order, and each MSE minimum (where the
/// replayer took the milestone to be) lies within `tolerance_m` along the path of where
/// it was taught.
fn assert_follows(run: &Run, tolerance_m: f64, label: &str) {
    let route = route();
    let segments = route.segments.len();
    let detected: Vec<usize> = run.milestones.iter().map(|m| m.segment).collect();
    assert_eq!(
        detected,
        (0..segments).collect::<Vec<_>>(),
        "{label}: milestones reached {detected:?}, ended {:?}",
        run.end
    );
    assert_eq!(run.end, ReplayEnd::Finished, "{label}");
    for m in &run.milestones {
        eprintln!(
            "{label}: milestone {} min frame {} (z {:.3}) detected {} (z {:.3}), taught z {:.3}",
            m.segment,
            m.minimum_frame,
            run.poses[m.minimum_frame as usize].z_m,
            m.detected_frame,
            run.poses[m.detected_frame as usize].z_m,
            taught_milestone_z_m(route, m.segment)
        );
    }
    for m in &run.milestones {
        let at = run.poses[m.minimum_frame as usize];
        let taught = taught_milestone_z_m(route, m.segment);
        let error = at.z_m - taught;
        assert!(
            error.abs() <= tolerance_m,
            "{label}: milestone {} taken at z = {:.3} m, taught at {taught:.3} m \
             (error {error:+.3} m, tolerance {tolerance_m} m)",
            m.segment,
            at.z_m
        );
        assert!(
            m.detected_frame >= m.minimum_frame,
            "{label}: detected before the minimum"
        );
    }
}

/// Sensor noise of the replaying camera, gray levels.
const REPLAY_SIGMA: f64 = 4.0;

/// A segment is 0.6 m of the taught path (0.8 s at 0.75 m/s). The milestone must be
/// taken within a sixth of a segment of where it was taught.
const TOLERANCE_M: f64 = 0.1;

const ORIGIN: Pose = Pose {
    x_m: 0.0,
    z_m: 0.0,
    yaw_deg: 0.0,
};

#[test]
fn replay_at_four_tenths_of_the_teaching_speed_finishes() {
    let run = replay(0.4 * SPEED_MPS, ORIGIN, 21);
    assert_follows(&run, TOLERANCE_M, "0.4 v");
}

#[test]
fn replay_at_half_the_teaching_speed_finishes() {
    let run = replay(0.5 * SPEED_MPS, ORIGIN, 22);
    assert_follows(&run, TOLERANCE_M, "0.5 v");
}

#[test]
fn slow_replay_from_an_offset_start_finishes() {
    // 5 cm to the right, yawed 2° left: the robot converges while following.
    let start = Pose {
        x_m: 0.05,
        z_m: 0.0,
        yaw_deg: 2.0,
    };
    let run = replay(0.4 * SPEED_MPS, start, 23);
    assert_follows(&run, TOLERANCE_M, "0.4 v, offset start");
}
