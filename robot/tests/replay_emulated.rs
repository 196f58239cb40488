//! Teaching and replaying end to end on the emulated P3-AT: recorded frames as the
//! camera, the real `nav` Teacher and Replayer, the real driver over TCP loopback — and
//! the robot left stopped, disabled and closed whichever way a run ends (finished,
//! camera stream ended, camera failed, camera hung, navigator lost, Ctrl-C).

mod common;

use std::ops::ControlFlow;
use std::path::Path;
use std::time::Duration;

use common::{Rig, forward_frames, tcp_rig, write_frames};
use qualnav::drive::{Camera, DriveError, Frame, ReplayEnd, Velocity};
use qualnav::image::GrayImage;
use qualnav::replay::{ReplayConfig, Replayer};
use qualnav::route::Route;
use qualnav::teach::{TeachConfig, Teacher};
use qualnav_robot::WallClock;
use qualnav_robot::camera::{FrameSaver, Pacing, RecordedCamera};
use qualnav_robot::p3at::packet::{ClientCommand, command};
use qualnav_robot::p3at::{DriverConfig, EmulatorConfig, EmulatorState, P3at};
use qualnav_robot::run::{self, FnCamera, RunError};
use qualnav_robot::safety::{StopSignal, TimedCamera};

const FPS: f64 = 15.0;

fn assert_left_safe(rig: &Rig) -> EmulatorState {
    let (state, _) = rig
        .emulator
        .wait_for(Duration::from_secs(3), |s| s.closes >= 1 && s.stopped());
    assert!(state.stopped(), "still moving: {} mm/s", state.vel_mmps);
    assert!(!state.motors_enabled, "motors left enabled");
    assert!(!state.open, "connection left open");
    let last: Vec<&ClientCommand> = state
        .commands
        .iter()
        .rev()
        .take(2)
        .map(|c| &c.command)
        .collect();
    assert_eq!(
        last,
        vec![
            &ClientCommand::new(command::CLOSE),
            &ClientCommand::int(command::ENABLE, 0)
        ]
    );
    state
}

fn recorded(dir: &Path) -> Box<dyn Camera> {
    Box::new(RecordedCamera::open(dir, FPS, 320, 240, Pacing::RealTime(WallClock::new())).unwrap())
}

fn timed(dir: &Path) -> TimedCamera {
    timed_with(dir, StopSignal::new())
}

fn timed_with(dir: &Path, stop: StopSignal) -> TimedCamera {
    let dir = dir.to_path_buf();
    TimedCamera::spawn(
        move || Ok(recorded(&dir)),
        Duration::from_secs(2),
        Duration::from_secs(1),
        stop,
    )
    .unwrap()
}

/// Teaches on the emulated robot: a scripted operator drives forward at the teaching
/// speed while the recorded frames play; the frames are saved too.
fn teach_route(frames_dir: &Path, saved_dir: &Path) -> Route {
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let mut camera = timed(frames_dir);
    let mut saver = FrameSaver::create(saved_dir).unwrap();
    let stop = StopSignal::new();
    let mut frames = 0;
    let route = run::teach(
        robot,
        &mut camera,
        Teacher::new(TeachConfig::default()).unwrap(),
        &stop,
        Some(&mut saver),
        |robot, stop| {
            robot
                .set_velocity(Velocity {
                    forward_mps: 0.1,
                    turn_rate_dps: 0.0,
                })
                .map_err(|e| e.to_string())?;
            while !stop.is_raised() {
                std::thread::sleep(Duration::from_millis(20));
            }
            Ok(())
        },
        |_, _, _| frames += 1,
    )
    .unwrap();
    assert_eq!(frames, 36);
    assert_eq!(saver.count(), 36);
    let state = assert_left_safe(&rig);
    // 36 frames at 15 fps: the robot drove about 2.4 s at 100 mm/s.
    assert!(
        state.x_mm > 150.0 && state.x_mm < 300.0,
        "taught over {} mm",
        state.x_mm
    );
    assert!(state.max_command_gap < Duration::from_millis(500));
    route
}

#[test]
fn teach_then_replay_on_the_emulated_robot_follows_the_route() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = forward_frames(44, 0.01, 7);
    let teach_dir = tmp.path().join("teach");
    write_frames(&teach_dir, &frames[..36]);
    let route = teach_route(&teach_dir, &tmp.path().join("saved"));
    assert!(
        route.segments.len() >= 2,
        "{} segments",
        route.segments.len()
    );

    // Replay on the saved frames plus a few beyond the last milestone, so the final
    // milestone's MSE can rise.
    let replay_dir = tmp.path().join("replay");
    write_frames(&replay_dir, &frames);
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let mut camera = timed(&replay_dir);
    let segments = route.segments.len();
    let mut replayer = Replayer::new(route, ReplayConfig::default()).unwrap();
    let mut driving_frames = 0;
    let report = run::replay(
        robot,
        &mut camera,
        &mut replayer,
        &StopSignal::new(),
        |_, decision, _| {
            if decision.velocity.forward_mps > 0.0 {
                driving_frames += 1;
            }
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    assert_eq!(
        report.outcome.end,
        ReplayEnd::Finished,
        "{:?}",
        report.outcome
    );
    assert_eq!(report.outcome.milestones, segments);
    assert!(driving_frames > 20, "drove in only {driving_frames} frames");
    let state = assert_left_safe(&rig);
    // The replay speed (40 mm/s by default, §V-A) reached the robot, which moved.
    assert!(state.peak_vel_cmd_mmps >= 39.0 && state.peak_vel_cmd_mmps <= 41.0);
    assert!(state.x_mm > 40.0, "replayed over {} mm", state.x_mm);
    assert!(report.final_status.sips > 10);
}

/// A route taught from frames without a robot (the Teacher alone), for the failure runs.
fn offline_route(frames: &[GrayImage]) -> Route {
    let mut teacher = Teacher::new(TeachConfig::default()).unwrap();
    for (i, image) in frames.iter().enumerate() {
        teacher
            .step(&Frame {
                time_s: i as f64 / FPS,
                image: image.clone(),
            })
            .unwrap();
    }
    teacher.finish().unwrap()
}

#[test]
fn the_robot_is_left_safe_when_the_camera_stream_ends_early() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = forward_frames(36, 0.01, 7);
    let route = offline_route(&frames);
    write_frames(tmp.path(), &frames[..10]);
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let mut camera = timed(tmp.path());
    let mut replayer = Replayer::new(route, ReplayConfig::default()).unwrap();
    let report = run::replay(
        robot,
        &mut camera,
        &mut replayer,
        &StopSignal::new(),
        |_, _, _| ControlFlow::Continue(()),
    )
    .unwrap();
    assert_eq!(report.outcome.end, ReplayEnd::StreamEnded);
    assert_eq!(report.outcome.frames, 10);
    let state = assert_left_safe(&rig);
    assert!(state.peak_vel_cmd_mmps > 0.0, "it had been driving");
}

#[test]
fn the_robot_is_left_safe_when_the_camera_fails_or_hangs() {
    let frames = forward_frames(36, 0.01, 7);
    let route = offline_route(&frames);
    for hang in [false, true] {
        let rig = tcp_rig(EmulatorConfig::default());
        let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
        let clip: Vec<GrayImage> = frames[..8].to_vec();
        let mut camera = TimedCamera::spawn(
            move || {
                let clock = WallClock::new();
                let mut i = 0usize;
                Ok(Box::new(FnCamera(move || {
                    std::thread::sleep(Duration::from_millis(66));
                    i += 1;
                    match clip.get(i - 1) {
                        Some(image) => Ok(Some(Frame {
                            time_s: qualnav::drive::Clock::now_s(&clock),
                            image: image.clone(),
                        })),
                        None if hang => {
                            std::thread::sleep(Duration::from_secs(3));
                            Ok(None)
                        }
                        None => Err("USB camera unplugged".into()),
                    }
                })) as Box<dyn Camera>)
            },
            Duration::from_secs(1),
            Duration::from_millis(500),
            StopSignal::new(),
        )
        .unwrap();
        let mut replayer = Replayer::new(route.clone(), ReplayConfig::default()).unwrap();
        let err = run::replay(
            robot,
            &mut camera,
            &mut replayer,
            &StopSignal::new(),
            |_, _, _| ControlFlow::Continue(()),
        )
        .unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(err, RunError::Drive(DriveError::Camera(_))),
            "{text}"
        );
        if hang {
            assert!(text.contains("no frame"), "{text}");
        } else {
            assert!(text.contains("unplugged"), "{text}");
        }
        assert_left_safe(&rig);
    }
}

#[test]
fn the_robot_is_left_safe_when_the_navigator_is_lost() {
    let frames = forward_frames(36, 0.01, 7);
    let route = offline_route(&frames);
    // A camera that sees nothing the route knows: a blank wall.
    let tmp = tempfile::tempdir().unwrap();
    let blank: Vec<GrayImage> = (0..30)
        .map(|_| GrayImage::from_fn(320, 240, |_, _| 90))
        .collect();
    write_frames(tmp.path(), &blank);
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let mut camera = timed(tmp.path());
    let config = ReplayConfig {
        lost_timeout_s: 0.6,
        ..ReplayConfig::default()
    };
    let mut replayer = Replayer::new(route, config).unwrap();
    let report = run::replay(
        robot,
        &mut camera,
        &mut replayer,
        &StopSignal::new(),
        |_, _, _| ControlFlow::Continue(()),
    )
    .unwrap();
    assert_eq!(report.outcome.end, ReplayEnd::Lost);
    let state = assert_left_safe(&rig);
    assert_eq!(state.peak_vel_cmd_mmps, 0.0, "never drove blind");
}

#[test]
fn ctrl_c_during_replay_stops_and_closes() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = forward_frames(36, 0.01, 7);
    let route = offline_route(&frames);
    write_frames(tmp.path(), &frames);
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let mut camera = timed(tmp.path());
    let mut replayer = Replayer::new(route, ReplayConfig::default()).unwrap();
    let stop = StopSignal::new();
    let raiser = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(800));
            stop.raise();
        })
    };
    let report = run::replay(robot, &mut camera, &mut replayer, &stop, |_, _, _| {
        ControlFlow::Continue(())
    })
    .unwrap();
    raiser.join().unwrap();
    assert_eq!(report.outcome.end, ReplayEnd::Aborted);
    assert!(report.outcome.frames < 30);
    assert_left_safe(&rig);
}

#[test]
fn the_operator_quitting_ends_teaching_and_keeps_the_route() {
    let tmp = tempfile::tempdir().unwrap();
    write_frames(tmp.path(), &forward_frames(36, 0.01, 7));
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    // The camera shares the stop signal, as in the CLI: quitting must end the stream,
    // not fail it, so the route taught so far is kept.
    let stop = StopSignal::new();
    let mut camera = timed_with(tmp.path(), stop.clone());
    let mut frames = 0;
    let route = run::teach(
        robot,
        &mut camera,
        Teacher::new(TeachConfig::default()).unwrap(),
        &stop,
        None,
        |robot, _stop| {
            robot
                .set_velocity(Velocity {
                    forward_mps: 0.1,
                    turn_rate_dps: 4.0,
                })
                .map_err(|e| e.to_string())?;
            // The operator presses q after about 1.5 s (22 frames at 15 fps).
            std::thread::sleep(Duration::from_millis(1500));
            Ok(())
        },
        |_, _, _| frames += 1,
    )
    .unwrap();
    assert!((15..36).contains(&frames), "{frames} frames");
    assert!(!route.segments.is_empty());
    let state = assert_left_safe(&rig);
    assert!(state.th_rad > 0.0, "turned left while teaching");
}
