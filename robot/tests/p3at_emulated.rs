//! The driver against an emulated P3-AT over a pseudo-terminal pair and over TCP
//! loopback: connect, enable, drive, odometry, watchdog feeding, link loss, bad packets,
//! the speed cap, and the robot left stopped, disabled and closed however the run ends.

mod common;

use std::time::Duration;

use common::{Rig, pty_rig, tcp_rig};
use qualnav::drive::{Base, Velocity};
use qualnav_robot::p3at::packet::{ClientCommand, command};
use qualnav_robot::p3at::{
    DriverConfig, EmulatorConfig, EmulatorState, LinkLossPolicy, LinkState, P3at,
};
use qualnav_robot::safety::SpeedCap;

/// The robot is at rest with motors disabled, and the client's last words were the
/// close sequence: zero velocity, STOP, ENABLE 0, CLOSE.
fn assert_left_safe(state: &EmulatorState) {
    assert!(state.stopped(), "robot still moving: {state:?}");
    assert!(!state.motors_enabled, "motors left enabled");
    assert!(!state.open, "connection left open");
    assert!(state.closes >= 1, "no CLOSE received");
    let last: Vec<&ClientCommand> = state
        .commands
        .iter()
        .rev()
        .take(2)
        .map(|c| &c.command)
        .collect();
    assert_eq!(last[0], &ClientCommand::new(command::CLOSE));
    assert_eq!(last[1], &ClientCommand::int(command::ENABLE, 0));
    // Before disabling, the motion was commanded to zero.
    let stop_at = state
        .commands
        .iter()
        .rposition(|c| c.command == ClientCommand::new(command::STOP))
        .expect("STOP sent");
    let vel0_at = state
        .commands
        .iter()
        .rposition(|c| c.command == ClientCommand::int(command::VEL, 0))
        .expect("VEL 0 sent");
    let disable_at = state.commands.len() - 2;
    assert!(vel0_at < disable_at && stop_at < disable_at);
}

fn drive_session(rig: Rig) {
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).expect("connect");
    assert_eq!(robot.identity().name, "emulated");
    assert_eq!(robot.identity().subclass, "p3at");
    // Handshake as the protocol orders it.
    let s = rig.emulator.state();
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
    let (status, enabled) = robot.wait_for(Duration::from_secs(2), |s| s.motors_enabled());
    assert!(enabled, "motors never enabled: {status:?}");

    // One command, then silence from the caller for 1.5 s: the driver must keep the
    // robot's watchdog fed on its own.
    robot
        .set_velocity(Velocity {
            forward_mps: 0.2,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let moving = rig.emulator.state();
    assert!(
        moving.vel_mmps > 150.0,
        "not driving: {} mm/s",
        moving.vel_mmps
    );
    assert_eq!(moving.watchdog_trips, 0);
    assert!(
        moving.max_command_gap < Duration::from_millis(500),
        "watchdog starved: gap {:?}",
        moving.max_command_gap
    );
    let status = robot.status();
    assert!(status.max_command_gap < Duration::from_millis(500));
    assert!(
        (status.measured.forward_mps - 0.2).abs() < 0.03,
        "{:?}",
        status.measured
    );

    // Turn left, then stop, and compare odometry with the emulator's true pose.
    robot
        .set_velocity(Velocity {
            forward_mps: 0.0,
            turn_rate_dps: 15.0,
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    robot.set_velocity(Velocity::STOP).unwrap();
    let (_, rest) = rig
        .emulator
        .wait_for(Duration::from_secs(3), |s| s.stopped());
    assert!(rest);
    let truth = rig.emulator.state();
    let (status, _) = robot.wait_for(Duration::from_secs(1), |s| {
        s.sip.as_ref().is_some_and(|sip| !sip.moving)
    });
    let pose = status.pose;
    assert!(truth.x_mm > 200.0, "drove only {} mm", truth.x_mm);
    assert!(
        (pose.x_m * 1000.0 - truth.x_mm).abs() < 2.0,
        "{pose:?} vs {truth:?}"
    );
    assert!((pose.y_m * 1000.0 - truth.y_mm).abs() < 2.0);
    assert!(pose.theta_rad > 0.1, "turned left: {pose:?}");
    assert!((pose.theta_rad - truth.th_rad).abs() < 0.01);
    assert!(status.battery_v().unwrap() > 12.0);
    assert_eq!(status.rejected, 0);

    robot.close().unwrap();
    let (state, _) = rig
        .emulator
        .wait_for(Duration::from_secs(2), |s| s.closes >= 1);
    assert_left_safe(&state);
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
    // Start 20 mm short of the wrap (0x8000 × 0.465 mm ≈ 15237 mm) and drive across it.
    let wrap_mm = 32768.0 * 0.465;
    let rig = tcp_rig(EmulatorConfig {
        start_pose_mm_rad: (wrap_mm - 20.0, 0.0, 0.0),
        ..EmulatorConfig::default()
    });
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let start = robot.status().pose.x_m;
    robot
        .set_velocity(Velocity {
            forward_mps: 0.3,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(900));
    robot.set_velocity(Velocity::STOP).unwrap();
    rig.emulator
        .wait_for(Duration::from_secs(3), |s| s.stopped());
    let truth = rig.emulator.state();
    let (status, _) = robot.wait_for(Duration::from_secs(1), |s| {
        s.sip.as_ref().is_some_and(|sip| !sip.moving)
    });
    let travelled_mm = (status.pose.x_m - start) * 1000.0;
    let true_travel_mm = truth.x_mm - (wrap_mm - 20.0);
    assert!(true_travel_mm > 60.0, "crossed the wrap: {true_travel_mm}");
    assert!(
        (travelled_mm - true_travel_mm).abs() < 2.0,
        "odometry {travelled_mm} mm vs true {true_travel_mm} mm"
    );
}

#[test]
fn dropping_the_driver_stops_disables_and_closes() {
    let rig = pty_rig(EmulatorConfig::default());
    {
        let mut robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
        robot.wait_for(Duration::from_secs(2), |s| s.motors_enabled());
        robot
            .command(Velocity {
                forward_mps: 0.3,
                turn_rate_dps: 5.0,
            })
            .unwrap();
        rig.emulator
            .wait_for(Duration::from_secs(2), |s| s.vel_mmps > 100.0);
        // Dropped here while driving.
    }
    let (state, _) = rig
        .emulator
        .wait_for(Duration::from_secs(2), |s| s.closes >= 1);
    assert_left_safe(&state);
}

#[test]
fn a_panic_in_the_loop_still_leaves_the_robot_safe() {
    let rig = tcp_rig(EmulatorConfig::default());
    let spec = rig.spec.clone();
    let outcome = std::panic::catch_unwind(move || {
        let mut robot = P3at::connect(&spec, DriverConfig::default()).unwrap();
        robot
            .command(Velocity {
                forward_mps: 0.25,
                turn_rate_dps: 0.0,
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(500));
        panic!("navigator bug");
    });
    assert!(outcome.is_err());
    let (state, _) = rig
        .emulator
        .wait_for(Duration::from_secs(2), |s| s.closes >= 1);
    assert_left_safe(&state);
}

#[test]
fn no_command_exceeds_the_speed_cap() {
    let rig = pty_rig(EmulatorConfig::default());
    let config = DriverConfig {
        cap: SpeedCap {
            max_forward_mps: 0.25,
            max_turn_dps: 8.0,
        },
        ..DriverConfig::default()
    };
    let robot = P3at::connect(&rig.spec, config).unwrap();
    for v in [
        Velocity {
            forward_mps: 3.0,
            turn_rate_dps: 90.0,
        },
        Velocity {
            forward_mps: -1.0,
            turn_rate_dps: -40.0,
        },
    ] {
        robot.set_velocity(v).unwrap();
        std::thread::sleep(Duration::from_millis(250));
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
    let state = rig.emulator.state();
    assert!(
        state.peak_vel_cmd_mmps <= 250.0,
        "{}",
        state.peak_vel_cmd_mmps
    );
    assert!(
        state.peak_rvel_cmd_dps <= 8.0,
        "{}",
        state.peak_rvel_cmd_dps
    );
    assert!(state.peak_vel_cmd_mmps >= 240.0, "cap applied, not zeroed");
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
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    let (status, ok) = robot.wait_for(Duration::from_secs(3), |s| s.sips >= 12);
    assert!(ok, "SIPs stopped: {status:?}");
    assert!(status.rejected >= 3, "{status:?}");
    assert_eq!(status.link, LinkState::Connected);
    robot.close().unwrap();
}

#[test]
fn noise_short_and_unknown_packets_are_rejected_without_losing_the_link() {
    let rig = pty_rig(EmulatorConfig {
        noise_every_nth_sip: Some(2),
        ..EmulatorConfig::default()
    });
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    robot
        .set_velocity(Velocity {
            forward_mps: 0.1,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    let (status, ok) = robot.wait_for(Duration::from_secs(3), |s| s.sips >= 12);
    assert!(ok, "SIPs stopped: {status:?}");
    // Every second SIP came after a truncated SIP and an unknown packet type.
    assert!(status.rejected >= 4, "short SIPs rejected: {status:?}");
    assert!(status.ignored >= 4, "unknown types ignored: {status:?}");
    assert_eq!(status.link, LinkState::Connected);
    assert!(
        status.measured.forward_mps > 0.05,
        "still driving: {status:?}"
    );
    robot.close().unwrap();
    let (state, _) = rig
        .emulator
        .wait_for(Duration::from_secs(2), |s| s.closes >= 1);
    assert_left_safe(&state);
}

#[test]
fn link_loss_stops_the_base_and_fails_later_commands() {
    let rig = tcp_rig(EmulatorConfig::default());
    let robot = P3at::connect(&rig.spec, DriverConfig::default()).unwrap();
    robot
        .set_velocity(Velocity {
            forward_mps: 0.2,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    rig.emulator.drop_link();
    let (status, failed) = robot.wait_for(Duration::from_secs(3), |s| {
        matches!(s.link, LinkState::Failed(_))
    });
    assert!(failed, "{status:?}");
    assert_eq!(status.commanded, Velocity::STOP);
    let err = robot.set_velocity(Velocity::STOP).unwrap_err();
    assert!(err.to_string().contains("lost"), "{err}");
    // Without a client the robot's own watchdog brings it to rest.
    let (state, rest) = rig
        .emulator
        .wait_for(Duration::from_secs(4), |s| s.stopped());
    assert!(rest, "{state:?}");
    assert!(state.watchdog_trips >= 1);
    assert!(robot.close().is_err(), "close reports the lost link");
}

#[test]
fn link_loss_reconnects_when_asked_to() {
    let rig = tcp_rig(EmulatorConfig::default());
    let config = DriverConfig {
        on_link_loss: LinkLossPolicy::Reconnect { attempts: 3 },
        ..DriverConfig::default()
    };
    let robot = P3at::connect(&rig.spec, config).unwrap();
    robot
        .set_velocity(Velocity {
            forward_mps: 0.1,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    rig.emulator.drop_link();
    let (status, back) = robot.wait_for(Duration::from_secs(6), |s| {
        s.reconnects == 1 && s.link == LinkState::Connected
    });
    assert!(back, "{status:?}");
    // The old command is not resumed by itself.
    assert_eq!(status.commanded, Velocity::STOP);
    robot
        .set_velocity(Velocity {
            forward_mps: 0.1,
            turn_rate_dps: 0.0,
        })
        .unwrap();
    let (state, driving) = rig
        .emulator
        .wait_for(Duration::from_secs(3), |s| s.open && s.vel_mmps > 50.0);
    assert!(driving, "{state:?}");
    assert_eq!(state.sessions, 2);
    robot.close().unwrap();
    let (state, _) = rig
        .emulator
        .wait_for(Duration::from_secs(2), |s| s.closes >= 1);
    assert_left_safe(&state);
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
