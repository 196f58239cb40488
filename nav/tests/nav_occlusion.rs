//! Closed-loop replay through the drive seam (§III-B, §IV-B): a simulated unicycle body
//! renders the corridor from its pose and integrates the commanded velocity, so when the
//! navigator stops, the robot stops. An occluder blanks 60 % of the view.

mod support;

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::sync::OnceLock;

use qualnav::control::{Command, ControlConfig};
use qualnav::drive::{Base, BodyError, Camera, Frame, Velocity};
use qualnav::replay::{Decision, ReplayConfig, ReplayState, Replayer};
use qualnav::route::Route;
use qualnav::run::{DriveError, ReplayEnd, replay_loop, teach_loop};
use qualnav::teach::{TeachConfig, Teacher};
use support::*;

fn route() -> &'static Route {
    static ROUTE: OnceLock<Route> = OnceLock::new();
    ROUTE.get_or_init(|| {
        let scene = Scene::default();
        // Teach through the seam too: the recorded camera stands in for the body.
        let mut camera = Recorded::new(taught_frames(&scene));
        let teacher = Teacher::new(TeachConfig::default()).unwrap();
        let mut frames = 0;
        let route = teach_loop(&mut camera, teacher, |_, _| {
            frames += 1;
            ControlFlow::Continue(())
        })
        .unwrap();
        assert_eq!(frames, TAUGHT_FRAMES);
        route
    })
}

fn replay_config() -> ReplayConfig {
    ReplayConfig {
        control: ControlConfig {
            forward_speed_mps: SPEED_MPS,
            turn_rate_dps: 3.0,
            ..ControlConfig::default()
        },
        lost_timeout_s: 1.0,
        ..ReplayConfig::default()
    }
}

fn start_pose() -> Pose {
    Pose {
        x_m: 0.0,
        z_m: 0.0,
        yaw_deg: 0.0,
    }
}

#[test]
fn occluded_for_a_few_frames_stops_then_resumes_and_finishes() {
    let scene = Scene::default();
    let body = RefCell::new(Body::new(
        &scene,
        start_pose(),
        400,
        Noise {
            sigma: SIGMA,
            seed: 11,
        },
    ));
    // 8 frames (0.27 s) with 60 % of the view blanked, in the middle of segment 1.
    body.borrow_mut().occluded = Box::new(|i| (36..44).contains(&i));
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let mut decisions: Vec<Decision> = Vec::new();
    let outcome = replay_loop(
        &mut BodyCamera(&body),
        &mut BodyBase(&body),
        &mut replayer,
        |_, d| {
            decisions.push(d.clone());
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(outcome.end, ReplayEnd::Finished, "{outcome:?}");
    assert_eq!(outcome.milestones, route().segments.len());
    let state = |i: usize| decisions[i].state;
    // Driving up to the occluder; stopped (and commanding a stop) while it is there.
    assert!((0..36).all(|i| state(i) == ReplayState::Driving));
    for d in &decisions[36..44] {
        assert_eq!(
            d.state,
            ReplayState::OccludedStopped,
            "frame {}",
            d.frame_index
        );
        assert_eq!(d.command, Command::Stop);
        assert_eq!(d.velocity, Velocity::STOP);
    }
    // Driving again on the first clear frame, in the same segment.
    assert_eq!(state(44), ReplayState::Driving);
    assert!(decisions[44].acquired);
    assert_eq!(decisions[44].segment, decisions[35].segment);
    let body = body.borrow();
    // The robot stood still while stopped: the base got exactly the stop commands.
    assert!(body.commands[36..44].iter().all(|v| *v == Velocity::STOP));
    // It ended near the end of the taught path (3 m), without blind driving.
    assert!((body.pose.z_m - 3.0).abs() < 0.3, "{:?}", body.pose);
    assert!(body.pose.x_m.abs() < 0.1, "{:?}", body.pose);
    assert!(body.stops >= 1, "the loop stops the base at the end");
}

#[test]
fn occluded_for_good_ends_lost_and_stopped() {
    let scene = Scene::default();
    let body = RefCell::new(Body::new(
        &scene,
        start_pose(),
        200,
        Noise {
            sigma: SIGMA,
            seed: 12,
        },
    ));
    body.borrow_mut().occluded = Box::new(|i| i >= 30);
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let mut decisions: Vec<Decision> = Vec::new();
    let outcome = replay_loop(
        &mut BodyCamera(&body),
        &mut BodyBase(&body),
        &mut replayer,
        |_, d| {
            decisions.push(d.clone());
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(outcome.end, ReplayEnd::Lost);
    let last = decisions.last().unwrap();
    assert_eq!(last.state, ReplayState::Lost);
    // Lost after the 1 s timeout (30 frames at 30 fps), and never drove after the loss.
    assert!(decisions[30..].iter().all(|d| d.command == Command::Stop));
    assert!(
        (59..=62).contains(&(decisions.len() - 1)),
        "{}",
        decisions.len()
    );
    let body = body.borrow();
    assert_eq!(body.velocity, Velocity::STOP);
    assert!(body.stops >= 1);
    // It stood still from the occlusion on.
    assert!(body.pose.z_m < SPEED_MPS * 31.0 / FPS + 1e-9);
}

#[test]
fn closed_loop_replay_corrects_a_yawed_start() {
    let scene = Scene::default();
    let body = RefCell::new(Body::new(
        &scene,
        Pose {
            x_m: 0.0,
            z_m: 0.0,
            yaw_deg: -3.0,
        },
        400,
        Noise {
            sigma: SIGMA,
            seed: 13,
        },
    ));
    // A faster turn than the paper's 3°/s: the taught path is only 4 s long.
    let config = ReplayConfig {
        control: ControlConfig {
            forward_speed_mps: SPEED_MPS,
            turn_rate_dps: 6.0,
            ..ControlConfig::default()
        },
        ..replay_config()
    };
    let mut replayer = Replayer::new(route().clone(), config).unwrap();
    let mut first_turn = None;
    let outcome = replay_loop(
        &mut BodyCamera(&body),
        &mut BodyBase(&body),
        &mut replayer,
        |_, d| {
            first_turn.get_or_insert(d.command);
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(first_turn, Some(Command::Left));
    assert_eq!(outcome.end, ReplayEnd::Finished);
    let pose = body.borrow().pose;
    // Started 3° right of the path heading; ends within 1.5° of it.
    assert!(pose.yaw_deg.abs() < 1.5, "{pose:?}");
}

struct FailingCamera {
    inner: Recorded,
    fail_at: usize,
    served: usize,
}

impl Camera for FailingCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        if self.served == self.fail_at {
            return Err("camera unplugged".into());
        }
        self.served += 1;
        self.inner.next_frame()
    }
}

#[derive(Default)]
struct RecordingBase {
    commands: Vec<Velocity>,
    stops: usize,
    fail_on_command: Option<usize>,
}

impl Base for RecordingBase {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        if self.fail_on_command == Some(self.commands.len()) {
            return Err("serial link down".into());
        }
        self.commands.push(velocity);
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BodyError> {
        self.stops += 1;
        Ok(())
    }
}

#[test]
fn replay_loop_stops_the_base_on_any_error_and_at_stream_end() {
    let scene = Scene::default();
    let frames = replay_frames(&scene, 0.0, 0.0, 21)[..20].to_vec();

    // Camera failure.
    let mut camera = FailingCamera {
        inner: Recorded::new(frames.clone()),
        fail_at: 10,
        served: 0,
    };
    let mut base = RecordingBase::default();
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let err = replay_loop(&mut camera, &mut base, &mut replayer, |_, _| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(matches!(err, DriveError::Camera(_)), "{err}");
    assert_eq!(base.commands.len(), 10);
    assert_eq!(base.stops, 1);

    // Base failure.
    let mut base = RecordingBase {
        fail_on_command: Some(5),
        ..RecordingBase::default()
    };
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let err = replay_loop(
        &mut Recorded::new(frames.clone()),
        &mut base,
        &mut replayer,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap_err();
    assert!(matches!(err, DriveError::Base(_)), "{err}");
    assert_eq!(base.stops, 1);

    // A frame the replayer rejects (wrong size).
    let mut bad = frames.clone();
    bad[7].image = qualnav::image::GrayImage::from_fn(64, 48, |_, _| 0);
    let mut base = RecordingBase::default();
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let err = replay_loop(&mut Recorded::new(bad), &mut base, &mut replayer, |_, _| {
        ControlFlow::Continue(())
    })
    .unwrap_err();
    assert!(matches!(err, DriveError::Replay(_)), "{err}");
    assert_eq!(base.stops, 1);

    // The stream ends mid-route; and a callback abort.
    let mut base = RecordingBase::default();
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let outcome = replay_loop(
        &mut Recorded::new(frames.clone()),
        &mut base,
        &mut replayer,
        |_, _| ControlFlow::Continue(()),
    )
    .unwrap();
    assert_eq!(outcome.end, ReplayEnd::StreamEnded);
    assert_eq!(outcome.frames, 20);
    assert_eq!(base.stops, 1);
    let mut base = RecordingBase::default();
    let mut replayer = Replayer::new(route().clone(), replay_config()).unwrap();
    let outcome = replay_loop(
        &mut Recorded::new(frames),
        &mut base,
        &mut replayer,
        |_, d| {
            if d.frame_index == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )
    .unwrap();
    assert_eq!(outcome.end, ReplayEnd::Aborted);
    assert_eq!(outcome.frames, 4);
    assert_eq!(base.stops, 1);
}
