//! The driver against an emulated P3-AT over a pseudo-terminal pair and over TCP
//! loopback: connect, enable, drive, odometry, watchdog feeding, link loss, bad packets,
//! the speed cap, and the robot left stopped, disabled and closed however the run ends.

mod common;

use std::f64::consts::PI;
use std::time::Duration;

use common::{PATIENCE, Rig, assert_left_safe, patient_driver, pty_rig, tcp_rig};
use qualnav::drive::{Base, Velocity};
use qualnav_robot::p3at::packet::{ClientCommand, command};
use qualnav_robot::p3at::{
    DriverConfig, EmulatorConfig, EmulatorState, LinkLossPolicy, LinkState, P3at, RobotStatus,
};
use qualnav_robot::safety::SpeedCap;

/// How many commands of exactly this kind the robot received on `session`.
fn received_on(state: &EmulatorState, session: u32, cmd: &ClientCommand) -> usize {
    state
        .commands
        .iter()
        .filter(|c| c.session == session && &c.command == cmd)
        .count()
}

/// Waits for the driver to receive a SIP sent after the emulator's state `truth` was
/// taken, showing the robot at rest. (One session: the driver's count of SIPs received
/// never exceeds the emulator's count of SIPs sent, so a count above the one in `truth`
/// means a later SIP.)
fn status_after(robot: &P3at, truth: &EmulatorState) -> RobotStatus {
    let (status, rest) = robot.wait_for(PATIENCE, |s| {
        s.sips > truth.sips_sent && s.sip.as_ref().is_some_and(|sip| !sip.moving)
    });
    assert!(rest, "no SIP at rest after {truth:?}: {status:?}");
    status
}

fn drive_session(rig: Rig) {
    let robot = P3at::connect(&rig.spec, patient_driver()).expect("connect");
    assert_eq!(robot.identity().name, "emulated");
    assert_eq!(robot.identity().subclass, "p3at");
    // Handshake as the protocol orders it. The driver's connect returns on the first
    // SIP, which the robot sends on OPEN, perhaps before it has read the limits and
    // ENABLE that followed: wait for those to arrive.
    let enable = ClientCommand::int(command::ENABLE, 1);
    let (s, handshake) = rig
        .emulator
        .wait_for(PATIENCE, |s| s.commands.iter().any(|c| c.command == enable));
    assert!(handshake, "{s:?}");
    let order: Vec<u8> = s
        .commands
        .iter()
        .map(|c| c.command.command)
        .take(4)
        .collect();
    assert_eq!(
        order,
        vec![
            command::SYNC0,
            command::SYNC1,
            command::SYNC2,
            command::OPEN
        ]
    );
    assert_eq!(s.count(command::SETV), 1);
    let (status, enabled) = robot.wait_for(PATIENCE, |s| s.motors_enabled());
    assert!(enabled, "motors never enabled: {status:?}");

    // One command, then silence from the caller: the driver alone must keep the robot's
    // watchdog fed. Wait until the robot has received the command 16 times — the
    // caller's one and 15 re-sends, at least 1.5 s at the 100 ms command period — and
    // has reached the commanded speed.
    robot
        .set_velocity(Velocity {
            forward_mps: 0.2,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    let vel200 = ClientCommand::int(command::VEL, 200);
    let (moving, fed) = rig.emulator.wait_for(PATIENCE, |s| {
        received_on(s, 1, &vel200) >= 16 && (s.vel_mmps - 200.0).abs() < 1e-6
    });
    assert!(fed, "not driving on re-sent commands: {moving:?}");
    assert_eq!(moving.watchdog_trips, 0, "watchdog starved");
    let (status, measured) =
        robot.wait_for(PATIENCE, |s| (s.measured.forward_mps - 0.2).abs() < 0.03);
    assert!(measured, "{:?}", status.measured);
    // The feed interval, measured where it is made: between the driver's sends. (The
    // emulator's arrival gaps also hold its own thread's scheduling delays; on a loaded
    // machine it can read two commands sent 100 ms apart in one go.)
    assert!(
        status.max_command_gap < Duration::from_millis(500),
        "watchdog feed gap {:?}",
        status.max_command_gap
    );

    // Turn left until the heading passes 0.2 rad, then stop, and compare odometry with
    // the emulator's true pose.
    robot
        .set_velocity(Velocity {
            forward_mps: 0.0,
            turn_rate_dps: 15.0,
        })
        .unwrap();
    let (turning, turned) = rig
        .emulator
        .wait_for(PATIENCE, |s| s.th_rad > 0.2 && s.th_rad < PI);
    assert!(turned, "{turning:?}");
    robot.set_velocity(Velocity::STOP).unwrap();
    let (truth, rest) = rig.emulator.wait_for(PATIENCE, |s| s.stopped());
    assert!(rest, "{truth:?}");
    let status = status_after(&robot, &truth);
    let pose = status.pose;
    assert!(truth.x_mm > 200.0, "drove only {} mm", truth.x_mm);
    assert!(
        (pose.x_m * 1000.0 - truth.x_mm).abs() < 2.0,
        "{pose:?} vs {truth:?}"
    );
    assert!((pose.y_m * 1000.0 - truth.y_mm).abs() < 2.0);
    assert!(pose.theta_rad > 0.2, "turned left: {pose:?}");
    assert!((pose.theta_rad - truth.th_rad).abs() < 0.01);
    assert!(status.battery_v().unwrap() > 12.0);
    assert_eq!(status.rejected, 0);

    robot.close().unwrap();
    assert_left_safe(&rig.emulator);
}

#[test]
fn drives_and_reads_odometry_over_a_pseudo_terminal() {
    drive_session(pty_rig(EmulatorConfig::default()));
}

#[test]
fn drives_and_reads_odometry_over_tcp_loopback() {
    drive_session(tcp_rig(EmulatorConfig::default()));
}

#[test]
fn odometry_is_continuous_across_the_15_bit_wrap() {
    // Start 20 mm short of the wrap (0x8000 × 0.465 mm ≈ 15237 mm) and drive until 60 mm
    // past it.
    let wrap_mm = 32768.0 * 0.465;
    let start_mm = wrap_mm - 20.0;
    let rig = tcp_rig(EmulatorConfig {
        start_pose_mm_rad: (start_mm, 0.0, 0.0),
        ..EmulatorConfig::default()
    });
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    let start = robot.status().pose.x_m;
    robot
        .set_velocity(Velocity {
            forward_mps: 0.3,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    let (state, crossed) = rig.emulator.wait_for(PATIENCE, |s| s.x_mm > wrap_mm + 60.0);
    assert!(crossed, "{state:?}");
    robot.set_velocity(Velocity::STOP).unwrap();
    let (truth, rest) = rig.emulator.wait_for(PATIENCE, |s| s.stopped());
    assert!(rest, "{truth:?}");
    let status = status_after(&robot, &truth);
    let travelled_mm = (status.pose.x_m - start) * 1000.0;
    let true_travel_mm = truth.x_mm - start_mm;
    assert!(true_travel_mm > 80.0, "crossed the wrap: {true_travel_mm}");
    assert!(
        (travelled_mm - true_travel_mm).abs() < 2.0,
        "odometry {travelled_mm} mm vs true {true_travel_mm} mm"
    );
    robot.close().unwrap();
    assert_left_safe(&rig.emulator);
}

#[test]
fn dropping_the_driver_stops_disables_and_closes() {
    let rig = pty_rig(EmulatorConfig::default());
    {
        let mut robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
        let (status, enabled) = robot.wait_for(PATIENCE, |s| s.motors_enabled());
        assert!(enabled, "{status:?}");
        robot
            .command(Velocity {
                forward_mps: 0.3,
                turn_rate_dps: 5.0,
            })
            .unwrap();
        let (state, driving) = rig.emulator.wait_for(PATIENCE, |s| s.vel_mmps > 100.0);
        assert!(driving, "{state:?}");
        // Dropped here while driving.
    }
    assert_left_safe(&rig.emulator);
}

#[test]
fn a_panic_in_the_loop_still_leaves_the_robot_safe() {
    let rig = tcp_rig(EmulatorConfig::default());
    let (spec, emulator) = (&rig.spec, &rig.emulator);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut robot = P3at::connect(spec, patient_driver()).unwrap();
        robot
            .command(Velocity {
                forward_mps: 0.25,
                turn_rate_dps: 0.0,
            })
            .unwrap();
        // The bug strikes while the robot is driving.
        if emulator.wait_for(PATIENCE, |s| s.vel_mmps > 100.0).1 {
            panic!("navigator bug");
        }
    }));
    let payload = outcome.expect_err("the loop panicked");
    assert_eq!(
        payload.downcast_ref::<&str>(),
        Some(&"navigator bug"),
        "it panicked while driving"
    );
    assert_left_safe(&rig.emulator);
}

#[test]
fn no_command_exceeds_the_speed_cap() {
    let rig = pty_rig(EmulatorConfig::default());
    let config = DriverConfig {
        cap: SpeedCap {
            max_forward_mps: 0.25,
            max_turn_dps: 8.0,
        },
        ..patient_driver()
    };
    let robot = P3at::connect(&rig.spec, config).unwrap();
    // Each command far beyond the cap reaches the robot clamped to it, sign kept.
    for (v, capped_mmps, capped_dps) in [
        (
            Velocity {
                forward_mps: 3.0,
                turn_rate_dps: 90.0,
            },
            250,
            8,
        ),
        (
            Velocity {
                forward_mps: -1.0,
                turn_rate_dps: -40.0,
            },
            -250,
            -8,
        ),
    ] {
        robot.set_velocity(v).unwrap();
        let vel = ClientCommand::int(command::VEL, capped_mmps);
        let rvel = ClientCommand::int(command::RVEL, capped_dps);
        let (state, arrived) = rig.emulator.wait_for(PATIENCE, |s| {
            received_on(s, 1, &vel) >= 1 && received_on(s, 1, &rvel) >= 1
        });
        assert!(arrived, "{v:?} never arrived capped: {state:?}");
    }
    assert!(
        robot
            .set_velocity(Velocity {
                forward_mps: f64::NAN,
                turn_rate_dps: 0.0
            })
            .is_err()
    );
    robot.close().unwrap();
    let state = assert_left_safe(&rig.emulator);
    assert_eq!(state.peak_vel_cmd_mmps, 250.0, "cap applied, not exceeded");
    assert_eq!(state.peak_rvel_cmd_dps, 8.0, "cap applied, not exceeded");
    assert!(
        state
            .commands
            .iter()
            .any(|c| c.command == ClientCommand::int(command::SETV, 250))
    );
    assert!(
        state
            .commands
            .iter()
            .any(|c| c.command == ClientCommand::int(command::SETRV, 8))
    );
}

#[test]
fn corrupt_sips_are_rejected_without_losing_the_link() {
    let rig = tcp_rig(EmulatorConfig {
        corrupt_every_nth_sip: Some(3),
        ..EmulatorConfig::default()
    });
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    let (status, ok) = robot.wait_for(PATIENCE, |s| s.sips >= 12);
    assert!(ok, "SIPs stopped: {status:?}");
    assert!(status.rejected >= 3, "{status:?}");
    assert_eq!(status.link, LinkState::Connected);
    robot.close().unwrap();
    assert_left_safe(&rig.emulator);
}

#[test]
fn noise_short_and_unknown_packets_are_rejected_without_losing_the_link() {
    let rig = pty_rig(EmulatorConfig {
        noise_every_nth_sip: Some(2),
        ..EmulatorConfig::default()
    });
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    robot
        .set_velocity(Velocity {
            forward_mps: 0.1,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    // Twelve SIPs through the noise, and the motion they report.
    let (status, ok) = robot.wait_for(PATIENCE, |s| s.sips >= 12 && s.measured.forward_mps > 0.05);
    assert!(ok, "SIPs stopped or show no motion: {status:?}");
    // Every second SIP came after a truncated SIP and an unknown packet type.
    assert!(status.rejected >= 4, "short SIPs rejected: {status:?}");
    assert!(status.ignored >= 4, "unknown types ignored: {status:?}");
    assert_eq!(status.link, LinkState::Connected);
    robot.close().unwrap();
    assert_left_safe(&rig.emulator);
}

#[test]
fn link_loss_stops_the_base_and_fails_later_commands() {
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    robot
        .set_velocity(Velocity {
            forward_mps: 0.2,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    // The cable is pulled while the robot drives.
    let (state, driving) = rig.emulator.wait_for(PATIENCE, |s| s.vel_mmps > 50.0);
    assert!(driving, "{state:?}");
    rig.emulator.drop_link();
    let (status, failed) = robot.wait_for(PATIENCE, |s| matches!(s.link, LinkState::Failed(_)));
    assert!(failed, "{status:?}");
    assert_eq!(status.commanded, Velocity::STOP);
    let err = robot.set_velocity(Velocity::STOP).unwrap_err();
    assert!(err.to_string().contains("lost"), "{err}");
    // Without a client the robot's own watchdog brings it to rest.
    let (state, rest) = rig.emulator.wait_for(PATIENCE, |s| s.stopped());
    assert!(rest, "{state:?}");
    assert!(state.watchdog_trips >= 1, "{state:?}");
    assert_eq!(state.closes, 0, "no client could have closed it");
    assert!(robot.close().is_err(), "close reports the lost link");
}

#[test]
fn link_loss_reconnects_when_asked_to() {
    let rig = tcp_rig(EmulatorConfig::default());
    let config = DriverConfig {
        on_link_loss: LinkLossPolicy::Reconnect { attempts: 3 },
        ..patient_driver()
    };
    let robot = P3at::connect(&rig.spec, config).unwrap();
    let forward = Velocity {
        forward_mps: 0.1,
        turn_rate_dps: 0.0,
    };
    let vel100 = ClientCommand::int(command::VEL, 100);
    robot.set_velocity(forward).unwrap();
    // The cable is pulled while the robot drives on session 1.
    let (state, driving) = rig.emulator.wait_for(PATIENCE, |s| s.vel_mmps > 50.0);
    assert!(driving, "{state:?}");
    assert!(received_on(&state, 1, &vel100) >= 1);
    rig.emulator.drop_link();
    let (status, back) = robot.wait_for(PATIENCE, |s| {
        s.reconnects == 1 && s.link == LinkState::Connected
    });
    assert!(back, "{status:?}");
    // The old command is not resumed by itself: on the new connection the driver
    // commands a stop, and the robot comes to rest on session 2.
    assert_eq!(status.commanded, Velocity::STOP);
    let (state, rest) = rig
        .emulator
        .wait_for(PATIENCE, |s| s.sessions == 2 && s.open && s.stopped());
    assert!(rest, "{state:?}");
    let session2_vels: Vec<&ClientCommand> = state
        .commands
        .iter()
        .filter(|c| c.session == 2 && c.command.command == command::VEL)
        .map(|c| &c.command)
        .collect();
    assert!(!session2_vels.is_empty(), "{state:?}");
    assert!(
        session2_vels
            .iter()
            .all(|c| **c == ClientCommand::int(command::VEL, 0)),
        "the old command was resumed: {session2_vels:?}"
    );

    // A fresh command drives again: wait for it to arrive on session 2 and move the
    // robot, which was at rest, so the motion is session 2's own.
    robot.set_velocity(forward).unwrap();
    let (state, driving) = rig.emulator.wait_for(PATIENCE, |s| {
        s.open && received_on(s, 2, &vel100) >= 1 && s.vel_mmps > 50.0
    });
    assert!(driving, "{state:?}");
    assert_eq!(state.sessions, 2);
    let resumed = state
        .commands
        .iter()
        .find(|c| c.session == 2 && c.command == vel100)
        .expect("session 2 commanded motion");
    assert_eq!(resumed.wheels_mmps, (0.0, 0.0), "started from rest");
    robot.close().unwrap();
    let state = assert_left_safe(&rig.emulator);
    assert_eq!(state.sessions, 2);
}

#[test]
fn closing_just_after_a_command_waits_for_the_robot_to_stop() {
    // SIPs 400 ms apart: when the close comes, the last SIP the driver holds still shows
    // the robot at rest from before the command, though it is now moving. The close
    // must wait for SIPs sent after the stop, not trust that one.
    let rig = tcp_rig(EmulatorConfig {
        sip_period: Duration::from_millis(400),
        ..EmulatorConfig::default()
    });
    let robot = P3at::connect(&rig.spec, patient_driver()).unwrap();
    robot
        .set_velocity(Velocity {
            forward_mps: 0.3,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    let (state, moving) = rig.emulator.wait_for(PATIENCE, |s| s.vel_mmps > 30.0);
    assert!(moving, "{state:?}");
    robot.close().unwrap();
    assert_left_safe(&rig.emulator);
}

#[test]
fn a_silent_port_fails_the_handshake_clearly() {
    // A pty with nobody on the other side: SYNC0 is never echoed.
    let (_master, path, _slave) = common::pty_pair();
    let spec = qualnav_robot::transport::PortSpec::parse(path.to_str().unwrap(), 9600).unwrap();
    let config = DriverConfig {
        sync_attempts: 2,
        sync_timeout: Duration::from_millis(150),
        ..DriverConfig::default()
    };
    let err = P3at::connect(&spec, config).err().unwrap();
    let text = err.to_string();
    assert!(text.contains("SYNC0"), "{text}");
}
