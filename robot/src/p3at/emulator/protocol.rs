//! The robot's side of one link, as ARCOS speaks it: the SYNC0/1/2 state machine, the
//! commands after OPEN, and the SIP stream.

use std::io;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use super::physics::wheel_speeds_mmps;
use super::{EmulatorConfig, ReceivedCommand, Shared};
use crate::p3at::packet::{Arg, ClientCommand, PacketReader, ReadItem, command, frame};
use crate::p3at::sip::Sip;
use crate::transport::{Link, is_timeout};

/// The robot's side of one link: the sync state machine, command handling, SIPs. The
/// motion itself lives in the shared [`super::physics::Controller`].
pub(super) struct Robot {
    shared: Arc<Shared>,
}

impl Robot {
    pub(super) fn new(shared: Arc<Shared>) -> Self {
        Self { shared }
    }

    fn config(&self) -> &EmulatorConfig {
        &self.shared.config
    }

    /// Serves one connection until the client's link fails, a drop is requested, or
    /// the emulator stops.
    pub(super) fn session(&mut self, mut link: Box<dyn Link>) -> io::Result<()> {
        let session = {
            let mut c = self.shared.lock();
            c.state.sessions += 1;
            c.state.sessions
        };
        let drop_gen = self.shared.drop_link.load(Ordering::SeqCst);
        let mut reader = PacketReader::new();
        let mut next_sync = 0u8;
        let mut next_sip = Instant::now();
        let mut buf = [0u8; 512];
        let result = loop {
            if self.shared.stop.load(Ordering::Relaxed)
                || self.shared.drop_link.load(Ordering::SeqCst) != drop_gen
            {
                break Ok(());
            }
            match link.read(&mut buf) {
                Ok(0) => break Ok(()),
                Ok(n) => reader.push(&buf[..n]),
                Err(e) if is_timeout(&e) => {}
                Err(e) => break Err(e),
            }
            while let Some(item) = reader.next_item() {
                let body = match item {
                    ReadItem::Packet(body) => body,
                    ReadItem::Rejected(_) => {
                        self.shared.lock().state.rejected += 1;
                        continue;
                    }
                };
                let Ok(cmd) = ClientCommand::from_body(&body) else {
                    self.shared.lock().state.rejected += 1;
                    continue;
                };
                if let Err(e) = self.handle(&mut *link, cmd, session, &mut next_sync) {
                    return self.end_session(Err(e));
                }
            }
            let open = self.shared.lock().state.open;
            if open && Instant::now() >= next_sip {
                next_sip += self.config().sip_period;
                if let Err(e) = self.send_sip(&mut *link) {
                    break Err(e);
                }
            } else if !open {
                next_sip = Instant::now();
            }
        };
        self.end_session(result)
    }

    /// A lost connection leaves the robot running on its last command until the
    /// watchdog fires, exactly like the real controller; only the session flag resets.
    /// The controller thread goes on integrating the motion.
    fn end_session(&mut self, result: io::Result<()>) -> io::Result<()> {
        self.shared.lock().state.open = false;
        self.shared.changed.notify_all();
        result
    }

    fn handle(
        &mut self,
        link: &mut dyn Link,
        cmd: ClientCommand,
        session: u32,
        next_sync: &mut u8,
    ) -> io::Result<()> {
        let now = Instant::now();
        let at_s = (now - self.shared.start).as_secs_f64();
        let config = &self.shared.config;
        let mut ctl = self.shared.lock();
        // The command takes effect from its arrival: integrate the motion up to now.
        ctl.advance(now, config);
        let (vel, rvel) = (ctl.state.vel_mmps, ctl.state.rvel_dps);
        let received = ReceivedCommand {
            at_s,
            session,
            command: cmd.clone(),
            wheels_mmps: wheel_speeds_mmps(vel, rvel, &config.params),
        };
        if !ctl.state.open {
            // Before OPEN only the sync sequence, then OPEN, mean anything.
            match cmd.command {
                c if c < 3 && *next_sync < 3 => {
                    if c == *next_sync {
                        let mut body = vec![c];
                        if c == command::SYNC2 {
                            for field in [&config.name, &config.class, &config.subclass] {
                                body.extend_from_slice(field.as_bytes());
                                body.push(0);
                            }
                        }
                        ctl.state.commands.push(received);
                        drop(ctl);
                        self.shared.changed.notify_all();
                        write_packet(link, &body)?;
                        *next_sync += 1;
                        return Ok(());
                    }
                    *next_sync = 0;
                }
                command::OPEN if *next_sync >= 3 => {
                    ctl.state.open = true;
                    ctl.state.motors_enabled = false;
                    ctl.last_command = Some(now);
                }
                _ => {}
            }
            ctl.state.commands.push(received);
            drop(ctl);
            self.shared.changed.notify_all();
            return Ok(());
        }
        if let Some(last) = ctl.last_command {
            ctl.state.max_command_gap = ctl.state.max_command_gap.max(now - last);
        }
        ctl.last_command = Some(now);
        let s = &mut ctl.state;
        let arg = cmd.int_arg().map(f64::from);
        match (cmd.command, arg) {
            (command::PULSE, _) => {}
            (command::CLOSE, _) => {
                s.open = false;
                s.motors_enabled = false;
                s.target_vel_mmps = 0.0;
                s.target_rvel_dps = 0.0;
                s.closes += 1;
                *next_sync = 0;
            }
            (command::ENABLE, Some(a)) => s.motors_enabled = a != 0.0,
            (command::SETV, Some(a)) => s.max_vel_mmps = a.abs().min(config.params.max_vel_mmps),
            (command::SETRV, Some(a)) => s.max_rvel_dps = a.abs().min(config.params.max_rvel_dps),
            (command::SETA, Some(a)) if a >= 0.0 => s.accel_mmps2 = a,
            (command::SETA, Some(a)) => s.decel_mmps2 = -a,
            (command::SETRA, Some(a)) => s.rot_accel_dps2 = a.abs(),
            (command::SETO, _) => {
                s.x_mm = 0.0;
                s.y_mm = 0.0;
                s.th_rad = 0.0;
            }
            (command::VEL, Some(a)) => {
                s.peak_vel_cmd_mmps = s.peak_vel_cmd_mmps.max(a.abs());
                s.target_vel_mmps = a;
            }
            (command::RVEL, Some(a)) => {
                s.peak_rvel_cmd_dps = s.peak_rvel_cmd_dps.max(a.abs());
                s.target_rvel_dps = a;
            }
            (command::VEL2, _) => {
                if let Arg::TwoBytes { low, high } = cmd.arg {
                    let p = &config.params;
                    let left = f64::from(low) * p.vel2_divisor;
                    let right = f64::from(high) * p.vel2_divisor;
                    s.target_vel_mmps = (left + right) / 2.0;
                    s.target_rvel_dps = ((right - left) / 2.0 * p.diff_conv).to_degrees();
                    s.peak_vel_cmd_mmps = s.peak_vel_cmd_mmps.max(s.target_vel_mmps.abs());
                    s.peak_rvel_cmd_dps = s.peak_rvel_cmd_dps.max(s.target_rvel_dps.abs());
                }
            }
            (command::STOP, _) => {
                s.target_vel_mmps = 0.0;
                s.target_rvel_dps = 0.0;
            }
            (command::E_STOP, _) => {
                s.target_vel_mmps = 0.0;
                s.target_rvel_dps = 0.0;
                s.vel_mmps = 0.0;
                s.rvel_dps = 0.0;
            }
            _ => {}
        }
        s.commands.push(received);
        drop(ctl);
        self.shared.changed.notify_all();
        Ok(())
    }

    fn send_sip(&mut self, link: &mut dyn Link) -> io::Result<()> {
        let config = &self.shared.config;
        let p = config.params;
        let mut ctl = self.shared.lock();
        // Report the motion as it is at this moment, not as of the last controller cycle.
        ctl.advance(Instant::now(), config);
        let s = &mut ctl.state;
        let (left_mmps, right_mmps) = wheel_speeds_mmps(s.vel_mmps, s.rvel_dps, &p);
        let wrap = |mm: f64| ((mm / p.dist_conv).round() as i64).rem_euclid(0x8000) as u16;
        let sip = Sip {
            moving: s.vel_mmps != 0.0 || s.rvel_dps != 0.0,
            x_raw: wrap(s.x_mm),
            y_raw: wrap(s.y_mm),
            th_raw: ((s.th_rad / p.angle_conv_rad).round() as i64).rem_euclid(4096) as i16,
            left_vel_raw: (left_mmps / p.vel_conv).round() as i16,
            right_vel_raw: (right_mmps / p.vel_conv).round() as i16,
            battery_dv: config.battery_dv,
            stall_bumpers: 0,
            control: 0,
            flags: u16::from(s.motors_enabled),
            compass: 255,
            sonars: Vec::new(),
            battery_x10: Some(u16::from(config.battery_dv)),
            rot_vel_ddps: Some((s.rvel_dps * 10.0).round() as i16),
            fault_flags: Some(0),
        };
        s.sips_sent += 1;
        let corrupt = config
            .corrupt_every_nth_sip
            .is_some_and(|n| n > 0 && s.sips_sent.is_multiple_of(n));
        let noise = config
            .noise_every_nth_sip
            .is_some_and(|n| n > 0 && s.sips_sent.is_multiple_of(n));
        drop(ctl);
        let body = sip.to_body();
        let mut bytes = Vec::new();
        if noise {
            bytes.extend_from_slice(&[0x00, 0xFA, 0x13, 0xFB, 0xFA]);
            // A SIP whose count says 6 bytes: too short for the mandatory fields.
            bytes.extend(frame(&body[..4]).map_err(io::Error::other)?);
            bytes.extend(frame(&[0x99, 1, 2, 3]).map_err(io::Error::other)?);
        }
        bytes.extend(frame(&body).map_err(io::Error::other)?);
        if corrupt {
            let last = bytes.len() - 1;
            bytes[last] ^= 0x5A;
        }
        link.write_all(&bytes)?;
        link.flush()?;
        self.shared.changed.notify_all();
        Ok(())
    }
}
fn write_packet(link: &mut dyn Link, body: &[u8]) -> io::Result<()> {
    let bytes = frame(body).map_err(io::Error::other)?;
    link.write_all(&bytes)?;
    link.flush()
}
