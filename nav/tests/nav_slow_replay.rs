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
    /// Where the body comes to rest along the corridor after the run, metres.
    rest_z_m: f64,
    milestones: Vec<MilestoneEvent>,
    /// Body pose at every frame index.
    poses: Vec<Pose>,
}

fn replay(speed_mps: f64, start: Pose, seed: u64) -> Run {
    replay_with(speed_mps, start, seed, f64::INFINITY, |_| {})
}

/// As [`replay`], for a body that speeds up and brakes at `forward_accel_mps2`, with
/// `adjust` applied to the replay configuration.
fn replay_with(
    speed_mps: f64,
    start: Pose,
    seed: u64,
    forward_accel_mps2: f64,
    adjust: impl FnOnce(&mut ReplayConfig),
) -> Run {
    let scene = Scene::default();
    let route = route();
    let mut config = ReplayConfig {
        control: ControlConfig {
            forward_speed_mps: speed_mps,
            ..ControlConfig::default()
        },
        ..ReplayConfig::default()
    };
    adjust(&mut config);
    let taught_length_m = taught_milestone_z_m(route, route.segments.len() - 1);
    // Enough frames to cover the route at this speed, and half again, plus the final
    // approach at its reduced speed.
    let approach_s = config.final_approach_s / config.final_approach_speed_fraction;
    let max_frames = ((1.5 * taught_length_m / speed_mps + approach_s) * FPS).ceil() as u64;
    let body = RefCell::new(Body::new(
        &scene,
        start,
        max_frames,
        Noise {
            sigma: REPLAY_SIGMA,
            seed,
        },
    ));
    body.borrow_mut().forward_accel_mps2 = forward_accel_mps2;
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
    let body = body.into_inner();
    let braking_m = if forward_accel_mps2.is_finite() {
        body.forward_mps_now.powi(2) / (2.0 * forward_accel_mps2)
    } else {
        0.0
    };
    Run {
        end: outcome.end,
        rest_z_m: body.pose.z_m + braking_m,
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

#[test]
fn the_final_approach_brings_the_robot_to_rest_near_the_end_of_the_path() {
    // The last milestone is seen only after the robot passed it (its error level must
    // rise), and a base that brakes at the P3-AT's 0.3 m/s² then needs v²/2a to stop:
    // 0.15 m at the paper's outdoor replay speed. Slowing down for the final approach
    // cuts the braking distance by the square of the speed ratio.
    let route = route();
    let end_m = taught_milestone_z_m(route, route.segments.len() - 1);
    let overshoot_m = |fraction: f64| {
        let run = replay_with(0.4 * SPEED_MPS, ORIGIN, 24, 0.3, |c| {
            c.taught_speed_mps = Some(SPEED_MPS);
            c.final_approach_speed_fraction = fraction;
        });
        assert_follows(&run, TOLERANCE_M, &format!("final approach at {fraction}"));
        run.rest_z_m - end_m
    };
    let full = overshoot_m(1.0);
    let slowed = overshoot_m(0.25);
    eprintln!("stopped past the end: {full:.3} m at full speed, {slowed:.3} m slowed");
    assert!(
        slowed.abs() < 0.5 * full.abs(),
        "slowed {slowed:.3} m, full speed {full:.3} m"
    );
    assert!(slowed.abs() < 0.08, "stopped {slowed:.3} m past the end");
}
