//! The emulated controller's motion model: the watchdog, the acceleration limits and
//! the pose integration, advanced by the controller thread and by every command and SIP.

use std::f64::consts::PI;
use std::time::Instant;

use super::{EmulatorConfig, EmulatorState};
use crate::p3at::sip::RobotParams;

/// The controller: what it reports, plus the clocks of its motion model and watchdog.
pub(super) struct Controller {
    pub(super) state: EmulatorState,
    /// Up to when the motion has been integrated.
    pub(super) last_tick: Instant,
    /// When the last command arrived on an open connection (the watchdog's origin).
    pub(super) last_command: Option<Instant>,
}
impl Controller {
    /// Advances the motion to `now`: watchdog, acceleration limits, pose integration.
    /// Called by the controller thread every cycle and whenever a command or SIP needs
    /// the state as of its own moment; a call with `now` not later than the last is a
    /// no-op, so the callers need no ordering among themselves.
    pub(super) fn advance(&mut self, now: Instant, config: &EmulatorConfig) {
        let Some(elapsed) = now.checked_duration_since(self.last_tick) else {
            return;
        };
        let dt = elapsed.as_secs_f64();
        self.last_tick = now;
        let last_command = self.last_command;
        let s = &mut self.state;
        // The watchdog runs whether or not a client is connected: a pulled cable leaves
        // the robot on its last command until the watchdog time has passed.
        if (s.target_vel_mmps != 0.0 || s.target_rvel_dps != 0.0)
            && last_command.is_some_and(|t| now - t > config.watchdog)
        {
            s.target_vel_mmps = 0.0;
            s.target_rvel_dps = 0.0;
            s.watchdog_trips += 1;
        }
        let (target_v, target_w) = if s.motors_enabled {
            (
                s.target_vel_mmps.clamp(-s.max_vel_mmps, s.max_vel_mmps),
                s.target_rvel_dps.clamp(-s.max_rvel_dps, s.max_rvel_dps),
            )
        } else {
            (0.0, 0.0)
        };
        let step = |current: f64, target: f64, accel: f64, decel: f64| {
            let rate = if target.abs() > current.abs() {
                accel
            } else {
                decel
            };
            let max_change = rate.max(1.0) * dt;
            current + (target - current).clamp(-max_change, max_change)
        };
        s.vel_mmps = step(s.vel_mmps, target_v, s.accel_mmps2, s.decel_mmps2);
        s.rvel_dps = step(s.rvel_dps, target_w, s.rot_accel_dps2, s.rot_accel_dps2);
        let th_mid = s.th_rad + 0.5 * s.rvel_dps.to_radians() * dt;
        s.x_mm += s.vel_mmps * th_mid.cos() * dt;
        s.y_mm += s.vel_mmps * th_mid.sin() * dt;
        s.th_rad = (s.th_rad + s.rvel_dps.to_radians() * dt).rem_euclid(2.0 * PI);
    }
}
/// Left and right wheel speeds (mm/s) of a body moving at `vel_mmps` and `rvel_dps`.
pub(super) fn wheel_speeds_mmps(vel_mmps: f64, rvel_dps: f64, params: &RobotParams) -> (f64, f64) {
    let half_diff = rvel_dps.to_radians() / params.diff_conv;
    (vel_mmps - half_diff, vel_mmps + half_diff)
}
#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::os::unix::net::UnixStream;

    use std::time::Duration;

    use crate::p3at::emulator::{Emulator, EmulatorConfig};
    use crate::p3at::packet::{ClientCommand, command};

    /// Only a failing run waits this long.
    const PATIENCE: Duration = Duration::from_secs(20);

    fn send(client: &mut UnixStream, cmd: ClientCommand) {
        client.write_all(&cmd.encode().unwrap()).unwrap();
    }

    /// An emulator on one end of a socket pair and a bare client on the other that has
    /// opened the robot, enabled the motors and commanded 300 mm/s.
    fn driving(config: EmulatorConfig) -> (Emulator, UnixStream) {
        let (robot_end, mut client) = UnixStream::pair().unwrap();
        robot_end
            .set_read_timeout(Some(Duration::from_millis(5)))
            .unwrap();
        let emulator = Emulator::on_link(Box::new(robot_end), config);
        for cmd in [
            command::SYNC0,
            command::SYNC1,
            command::SYNC2,
            command::OPEN,
        ] {
            send(&mut client, ClientCommand::new(cmd));
        }
        send(&mut client, ClientCommand::int(command::ENABLE, 1));
        send(&mut client, ClientCommand::int(command::VEL, 300));
        let (state, commanded) = emulator.wait_for(PATIENCE, |s| s.target_vel_mmps == 300.0);
        assert!(commanded, "{state:?}");
        (emulator, client)
    }

    #[test]
    fn a_vanished_client_leaves_the_robot_to_its_watchdog() {
        let (emulator, client) = driving(EmulatorConfig {
            watchdog: Duration::from_millis(300),
            ..EmulatorConfig::default()
        });
        // The client disappears with the robot on its way to 300 mm/s: the link ends,
        // the robot does not. Whether the watchdog fires before or after the hang-up,
        // it is what stops the robot (nothing else can), and the motion runs on to rest.
        drop(client);
        let (state, rest) = emulator.wait_for(PATIENCE, |s| !s.open && s.stopped());
        assert!(rest, "{state:?}");
        assert_eq!(state.watchdog_trips, 1);
        assert_eq!(state.closes, 0);
        assert!(state.x_mm > 10.0, "drove until the watchdog: {state:?}");
    }

    #[test]
    fn a_robot_told_to_stop_comes_exactly_to_rest_after_the_link_closes() {
        // A watchdog far longer than the test: only the client's commands stop it.
        let (emulator, mut client) = driving(EmulatorConfig {
            watchdog: Duration::from_secs(3600),
            ..EmulatorConfig::default()
        });
        let (state, moving) = emulator.wait_for(PATIENCE, |s| s.vel_mmps > 100.0);
        assert!(moving, "{state:?}");
        let speed_mmps = state.vel_mmps;
        // Stop and close at once, while still moving, and hang up.
        send(&mut client, ClientCommand::int(command::VEL, 0));
        send(&mut client, ClientCommand::new(command::CLOSE));
        drop(client);
        let (state, rest) = emulator.wait_for(PATIENCE, |s| s.closes == 1 && s.stopped());
        assert!(rest, "{state:?}");
        // It decelerated to exactly zero on its commanded deceleration.
        assert_eq!((state.vel_mmps, state.rvel_dps), (0.0, 0.0));
        assert_eq!(state.watchdog_trips, 0);
        // The stop came while it was still speeding up: it was moving at least as fast
        // as when last seen driving.
        let n = state.commands.len();
        assert_eq!(
            state.commands[n - 1].command,
            ClientCommand::new(command::CLOSE)
        );
        let stop = &state.commands[n - 2];
        assert_eq!(stop.command, ClientCommand::int(command::VEL, 0));
        assert!(stop.wheels_mmps.0 >= speed_mmps, "{stop:?}");
    }
}
