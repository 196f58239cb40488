//! The close sequence: zero velocity and STOP, wait (feeding the watchdog) for the
//! wheels to report rest, ENABLE 0, CLOSE.

use std::time::{Duration, Instant};

use log::{info, warn};
use qualnav::drive::Velocity;

use super::P3atError;
use super::handshake::send;
use super::worker::Worker;
use crate::p3at::packet::{ClientCommand, command};

impl Worker {
    /// The close sequence; best effort on a link that may already be gone.
    pub(super) fn close_robot(&mut self) -> Result<(), P3atError> {
        if self.link.is_none() {
            return Ok(());
        }
        let stop_sequence = [
            ClientCommand::int(command::VEL, 0),
            ClientCommand::int(command::RVEL, 0),
            ClientCommand::new(command::STOP),
        ];
        for cmd in &stop_sequence {
            send(self.link()?.as_mut(), cmd)?;
        }
        // Wait (feeding the watchdog) until the robot reports its wheels at rest, so
        // disabling the motors does not let a moving robot coast. Only SIPs the robot
        // sent after it had the stop count: the SIP in hand may predate the last command
        // (a robot just speeding up from rest still reads 0), and the first SIP received
        // after the stop may have been on its way already; the second was sent a SIP
        // interval later, when the stop had long arrived.
        let (sips_at_stop, speed_mmps) = {
            let mut state = self.shared.lock();
            let p = &self.config.params;
            let reported_mmps = state.status.sip.as_ref().map_or(0.0, |s| {
                f64::from(
                    s.left_vel_raw
                        .unsigned_abs()
                        .max(s.right_vel_raw.unsigned_abs()),
                ) * p.vel_conv
            });
            // The fastest wheel of the last command sent: the robot may be on its way to
            // it faster than the last SIP said.
            let last = state.status.commanded;
            let commanded_mmps = last.forward_mps.abs() * 1000.0
                + last.turn_rate_dps.to_radians().abs() / p.diff_conv;
            state.status.commanded = Velocity::STOP;
            (state.status.sips, reported_mmps.max(commanded_mmps))
        };
        let braking = Duration::from_secs_f64(
            (speed_mmps / f64::from(self.config.accel_mmps2.max(1))).min(5.0),
        );
        let deadline = Instant::now() + braking + self.config.stop_wait;
        loop {
            self.pump()?;
            let at_rest = {
                let state = self.shared.lock();
                state.status.sips >= sips_at_stop + 2
                    && state
                        .status
                        .sip
                        .as_ref()
                        .is_some_and(|s| s.left_vel_raw == 0 && s.right_vel_raw == 0)
            };
            if at_rest {
                break;
            }
            if Instant::now() >= deadline {
                warn!(
                    "the robot did not report its wheels at rest within {:?}; disabling the \
                     motors anyway",
                    braking + self.config.stop_wait
                );
                break;
            }
            send(self.link()?.as_mut(), &ClientCommand::new(command::PULSE))?;
        }
        send(
            self.link()?.as_mut(),
            &ClientCommand::int(command::ENABLE, 0),
        )?;
        send(self.link()?.as_mut(), &ClientCommand::new(command::CLOSE))?;
        info!("robot stopped, motors disabled, connection closed");
        self.link = None;
        Ok(())
    }
}
