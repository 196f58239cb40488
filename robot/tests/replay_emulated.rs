//! Teaching and replaying end to end on the emulated P3-AT: recorded frames as the
//! camera, the real `nav` Teacher and Replayer, the real driver over TCP loopback — and
//! the robot left stopped, disabled and closed whichever way a run ends (finished,
//! camera stream ended, camera failed, camera hung, navigator lost, Ctrl-C).

mod common;

use std::ops::ControlFlow;
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::{PATIENCE, assert_left_safe, forward_frames, patient_driver, tcp_rig, write_frames};
use qualnav::drive::{Camera, Frame, Velocity};
use qualnav::image::GrayImage;
use qualnav::replay::{ReplayConfig, Replayer};
use qualnav::route::Route;
use qualnav::run::{DriveError, ReplayEnd};
use qualnav::teach::{TeachConfig, Teacher};
use qualnav_robot::WallClock;
use qualnav_robot::camera::{FrameSaver, Pacing, RecordedCamera};
use qualnav_robot::p3at::packet::{ClientCommand, command};
use qualnav_robot::p3at::{EmulatorConfig, P3at};
use qualnav_robot::run::{self, FnCamera, RunError};
use qualnav_robot::safety::{StopSignal, TimedCamera};

const FPS: f64 = 15.0;

fn recorded(dir: &Path) -> Box<dyn Camera> {
    Box::new(RecordedCamera::open(dir, FPS, 320, 240, Pacing::RealTime(WallClock::new())).unwrap())
}

fn timed(dir: &Path) -> TimedCamera {
    timed_with(dir, StopSignal::new())
}

/// The recorded frames behind the camera watchdog. Its time limits (for opening, and
/// between frames) are [`PATIENCE`]: these runs are not about a stalled camera, and a
/// loaded machine may decode a frame late.
fn timed_with(dir: &Path, stop: StopSignal) -> TimedCamera {
    let dir = dir.to_path_buf();
    TimedCamera::spawn(move || Ok(recorded(&dir)), PATIENCE, PATIENCE, stop).unwrap()
}

/// Teaches on the emulated robot: a scripted operator drives forward at the teaching
/// speed while the recorded frames play; the frames are saved too.
fn teach_route(frames_dir: &Path, saved_dir: &Path) -> Route {
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    let mut camera = timed(frames_dir);
    let mut saver = FrameSaver::create(saved_dir).unwrap();
    let stop = StopSignal::new();
    let mut frames = 0;
    let mut feed_gap = Duration::ZERO;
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
        |_, _, robot| {
            frames += 1;
            feed_gap = robot.status().max_command_gap;
        },
    )
    .unwrap();
    assert_eq!(frames, 36);
    assert_eq!(saver.count(), 36);
    let state = assert_left_safe(&rig.emulator);
    // The robot drove at the teaching speed, 100 mm/s, from the operator's command to
    // the close: never faster (the distance fits the time between the two, as the
    // emulator logged them), and for at least the 33 frame intervals the real-time
    // camera still had to play after the operator's command (at most two frames wait
    // in the camera's queue): 2.2 s, less 17 mm for the acceleration.
    assert_eq!(state.peak_vel_cmd_mmps, 100.0);
    let vel100 = ClientCommand::int(command::VEL, 100);
    let first_s = state
        .commands
        .iter()
        .find(|c| c.command == vel100)
        .expect("the operator's command arrived")
        .at_s;
    let disabled_s = state.commands[state.commands.len() - 2].at_s;
    let most_mm = 100.0 * (disabled_s - first_s);
    assert!(
        state.x_mm > 150.0 && state.x_mm <= most_mm + 1e-6,
        "taught over {} mm in {} s",
        state.x_mm,
        disabled_s - first_s
    );
    // The watchdog was fed: the driver's sends came well within 500 ms of each other.
    assert_eq!(state.watchdog_trips, 0);
    assert!(
        feed_gap < Duration::from_millis(500),
        "feed gap {feed_gap:?}"
    );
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
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    let mut camera = timed(&replay_dir);
    let segments = route.segments.len();
    let mut replayer = Replayer::new(route, ReplayConfig::default().for_recorded_frames()).unwrap();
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
    let state = assert_left_safe(&rig.emulator);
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
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    let mut camera = timed(tmp.path());
    let mut replayer = Replayer::new(route, ReplayConfig::default().for_recorded_frames()).unwrap();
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
    let state = assert_left_safe(&rig.emulator);
    assert!(state.peak_vel_cmd_mmps > 0.0, "it had been driving");
}

#[test]
fn the_robot_is_left_safe_when_the_camera_fails_or_hangs() {
    let frames = forward_frames(36, 0.01, 7);
    let route = offline_route(&frames);
    for hang in [false, true] {
        let rig = tcp_rig(EmulatorConfig::default());
        let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
        let clip: Vec<GrayImage> = frames[..8].to_vec();
        // A hung camera blocks in its read until the test lets go of `release`, long
        // after the watchdog must have given up on it.
        let (release, hung) = mpsc::channel::<()>();
        let mut camera = TimedCamera::spawn(
            move || {
                let clock = WallClock::new();
                let mut i = 0usize;
                Ok(Box::new(FnCamera(move || {
                    // 15 fps.
                    std::thread::sleep(Duration::from_millis(66));
                    i += 1;
                    match clip.get(i - 1) {
                        Some(image) => Ok(Some(Frame {
                            time_s: qualnav::drive::Clock::now_s(&clock),
                            image: image.clone(),
                        })),
                        None if hang => {
                            let _ = hung.recv();
                            Ok(None)
                        }
                        None => Err("USB camera unplugged".into()),
                    }
                })) as Box<dyn Camera>)
            },
            PATIENCE,
            // The hang is what the watchdog must catch; a failing camera must be seen
            // failing, not mistaken for a late frame.
            if hang {
                Duration::from_millis(500)
            } else {
                PATIENCE
            },
            StopSignal::new(),
        )
        .unwrap();
        let mut replayer =
            Replayer::new(route.clone(), ReplayConfig::default().for_recorded_frames()).unwrap();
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
        assert_left_safe(&rig.emulator);
        drop(release);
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
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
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
    let state = assert_left_safe(&rig.emulator);
    assert_eq!(state.peak_vel_cmd_mmps, 0.0, "never drove blind");
}

#[test]
fn ctrl_c_during_replay_stops_and_closes() {
    let tmp = tempfile::tempdir().unwrap();
    let frames = forward_frames(36, 0.01, 7);
    let route = offline_route(&frames);
    write_frames(tmp.path(), &frames);
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    let mut camera = timed(tmp.path());
    let mut replayer = Replayer::new(route, ReplayConfig::default().for_recorded_frames()).unwrap();
    let stop = StopSignal::new();
    // Ctrl-C comes from another thread (the signal handler's) while the robot drives:
    // here at the 10th frame, which waits until the stop is raised, so the run must
    // end right after it.
    let (at_frame, ctrl_c) = mpsc::channel::<()>();
    let (raised, handled) = mpsc::channel::<()>();
    let raiser = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            if ctrl_c.recv().is_ok() {
                stop.raise();
                let _ = raised.send(());
            }
        })
    };
    let mut frames = 0;
    let mut driving_at_ctrl_c = None;
    let report = run::replay(
        robot,
        &mut camera,
        &mut replayer,
        &stop,
        |_, decision, _| {
            frames += 1;
            if frames == 10 {
                driving_at_ctrl_c = Some(decision.velocity.forward_mps);
                at_frame.send(()).unwrap();
                handled.recv_timeout(PATIENCE).unwrap();
            }
            ControlFlow::Continue(())
        },
    )
    .unwrap();
    raiser.join().unwrap();
    assert_eq!(report.outcome.end, ReplayEnd::Aborted);
    assert_eq!(report.outcome.frames, 10);
    assert!(
        driving_at_ctrl_c.is_some_and(|v| v > 0.0),
        "{driving_at_ctrl_c:?}"
    );
    let state = assert_left_safe(&rig.emulator);
    assert!(state.peak_vel_cmd_mmps > 0.0, "it had been driving");
}

#[test]
fn the_operator_quitting_ends_teaching_and_keeps_the_route() {
    let tmp = tempfile::tempdir().unwrap();
    write_frames(tmp.path(), &forward_frames(36, 0.01, 7));
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    // The camera shares the stop signal, as in the CLI: quitting must end the stream,
    // not fail it, so the route taught so far is kept.
    let stop = StopSignal::new();
    let mut camera = timed_with(tmp.path(), stop.clone());
    // The operator presses q after 22 frames (about 1.5 s at 15 fps); the 22nd frame
    // waits until the quit has raised the stop, so teaching ends right after it.
    const QUIT_AT: usize = 22;
    let (frame_tx, frame_rx) = mpsc::channel::<usize>();
    let mut frames = 0;
    let route = run::teach(
        robot,
        &mut camera,
        Teacher::new(TeachConfig::default()).unwrap(),
        &stop,
        None,
        move |robot, _stop| {
            robot
                .set_velocity(Velocity {
                    forward_mps: 0.1,
                    turn_rate_dps: 4.0,
                })
                .map_err(|e| e.to_string())?;
            loop {
                match frame_rx.recv_timeout(PATIENCE) {
                    Ok(n) if n >= QUIT_AT => return Ok(()),
                    Ok(_) => {}
                    Err(e) => return Err(format!("frames stopped: {e}")),
                }
            }
        },
        |_, _, _| {
            frames += 1;
            let _ = frame_tx.send(frames);
            if frames == QUIT_AT {
                let deadline = Instant::now() + PATIENCE;
                while !stop.is_raised() && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        },
    )
    .unwrap();
    assert_eq!(frames, QUIT_AT, "teaching ended at the quit");
    assert!(!route.segments.is_empty());
    let state = assert_left_safe(&rig.emulator);
    assert!(state.th_rad > 0.0, "turned left while teaching");
}
