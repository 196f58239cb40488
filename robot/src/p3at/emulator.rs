//! An emulated Pioneer 3-AT: the robot's side of the client protocol, for tests and for
//! trying the CLI without hardware (`qualnav robot emulate`).
//!
//! It behaves as ARCOS does (Pioneer 3 operations manual): it answers SYNC0/1/2 in order
//! (the SYNC2 echo carrying name, class, subclass), starts streaming standard SIPs every
//! 100 ms on OPEN, obeys ENABLE, SETV/SETRV/SETA/SETRA, VEL/RVEL/VEL2, STOP, E_STOP,
//! SETO, and CLOSE, and stops the robot when no command has arrived for its watchdog
//! time (2 s). Motion is integrated with the commanded accelerations and reported with
//! the P3-AT conversion factors, positions wrapping at 15 bits as the real encoders do.
//! Every command received is logged with its arrival time, its session and the wheel
//! speeds at that moment, so tests can check what the client did: whether it kept the
//! watchdog fed, stopped, disabled and closed.
//!
//! The motion model runs on its own controller thread, every [`CONTROL_PERIOD`], from
//! start-up to shutdown, connected or not — as the real controller's servo loop does. A
//! robot whose client vanished mid-motion therefore keeps decelerating to its target
//! and is stopped by its watchdog, and a robot told to stop always ends exactly at rest:
//! nothing is frozen half-way when a link closes.

use std::f64::consts::PI;
use std::io;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::packet::{ClientCommand, PacketReader, ReadItem, command, frame};
use super::sip::{RobotParams, Sip};
use crate::transport::{Link, is_timeout};

/// The emulated robot's settings.
#[derive(Clone, Debug)]
pub struct EmulatorConfig {
    /// Name, class and subclass sent in the SYNC2 echo.
    pub name: String,
    pub class: String,
    pub subclass: String,
    /// The model's conversion factors, used to report SIPs.
    pub params: RobotParams,
    /// SIP interval (ARCOS default 100 ms).
    pub sip_period: Duration,
    /// Without a command for this long the robot stops (ARCOS default about 2 s).
    pub watchdog: Duration,
    /// Battery voltage reported, tenths of a volt.
    pub battery_dv: u8,
    /// Pose at power-up (mm, mm, rad); lets a test start next to the 15-bit wrap.
    pub start_pose_mm_rad: (f64, f64, f64),
    /// Corrupt the checksum of every n-th SIP (robustness tests); `None` for never.
    pub corrupt_every_nth_sip: Option<u64>,
    /// Before every n-th SIP, send line noise, a truncated SIP and a well-formed packet
    /// of an unknown type (robustness tests); `None` for never.
    pub noise_every_nth_sip: Option<u64>,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            name: "emulated".into(),
            class: "Pioneer".into(),
            subclass: "p3at".into(),
            params: RobotParams::P3AT,
            sip_period: Duration::from_millis(100),
            watchdog: Duration::from_secs(2),
            battery_dv: 128,
            start_pose_mm_rad: (0.0, 0.0, 0.0),
            corrupt_every_nth_sip: None,
            noise_every_nth_sip: None,
        }
    }
}

/// How often the controller thread advances the motion model. Commands and SIPs also
/// bring the model up to the moment they happen, so this only bounds how stale a
/// snapshot taken between them can be.
pub const CONTROL_PERIOD: Duration = Duration::from_millis(5);

/// One command as the robot received it.
#[derive(Clone, Debug, PartialEq)]
pub struct ReceivedCommand {
    /// Seconds since the emulator started.
    pub at_s: f64,
    /// Which connection (1 for the first) it arrived on.
    pub session: u32,
    pub command: ClientCommand,
    /// The left and right wheel speeds (mm/s) when it arrived, before it took effect.
    pub wheels_mmps: (f64, f64),
}

/// What the emulated robot is doing and has seen.
#[derive(Clone, Debug, Default)]
pub struct EmulatorState {
    /// A client has completed SYNC and sent OPEN, and has not closed.
    pub open: bool,
    pub motors_enabled: bool,
    /// Commanded translational (mm/s) and rotational (°/s) velocity.
    pub target_vel_mmps: f64,
    pub target_rvel_dps: f64,
    /// Actual velocities after acceleration limits.
    pub vel_mmps: f64,
    pub rvel_dps: f64,
    /// Limits set by SETV / SETRV / SETA (accel, decel) / SETRA.
    pub max_vel_mmps: f64,
    pub max_rvel_dps: f64,
    pub accel_mmps2: f64,
    pub decel_mmps2: f64,
    pub rot_accel_dps2: f64,
    /// True pose: x, y in mm, heading in rad.
    pub x_mm: f64,
    pub y_mm: f64,
    pub th_rad: f64,
    /// Every command received, in order.
    pub commands: Vec<ReceivedCommand>,
    /// Connections accepted so far.
    pub sessions: u32,
    /// CLOSE commands obeyed.
    pub closes: u32,
    /// Times the watchdog stopped the robot.
    pub watchdog_trips: u32,
    /// The longest time between two commands while open.
    pub max_command_gap: Duration,
    /// SIPs sent.
    pub sips_sent: u64,
    /// Packets from the client rejected (bad checksum, malformed arguments).
    pub rejected: u64,
    /// The largest |VEL| (mm/s) and |RVEL| (°/s) ever commanded.
    pub peak_vel_cmd_mmps: f64,
    pub peak_rvel_cmd_dps: f64,
}

impl EmulatorState {
    /// The commands of one kind received, in order.
    pub fn count(&self, cmd: u8) -> usize {
        self.commands
            .iter()
            .filter(|c| c.command.command == cmd)
            .count()
    }

    /// Whether the robot is at rest (no velocity, none commanded).
    pub fn stopped(&self) -> bool {
        self.vel_mmps == 0.0
            && self.rvel_dps == 0.0
            && self.target_vel_mmps == 0.0
            && self.target_rvel_dps == 0.0
    }
}

/// The controller: what it reports, plus the clocks of its motion model and watchdog.
struct Controller {
    state: EmulatorState,
    /// Up to when the motion has been integrated.
    last_tick: Instant,
    /// When the last command arrived on an open connection (the watchdog's origin).
    last_command: Option<Instant>,
}

struct Shared {
    controller: Mutex<Controller>,
    changed: Condvar,
    stop: AtomicBool,
    /// Incremented to make the current session drop its link (a pulled cable).
    drop_link: AtomicU64,
    start: Instant,
    config: EmulatorConfig,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Controller> {
        self.controller.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Brings the motion model up to now and wakes whoever waits on the state.
    fn advance(&self) {
        self.lock().advance(Instant::now(), &self.config);
        self.changed.notify_all();
    }
}

/// A running emulated robot: its controller thread, and a thread serving one link or a
/// TCP listener.
pub struct Emulator {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

impl Emulator {
    /// Serves the robot side on an already open link (e.g. a pseudo-terminal master).
    /// The link's reads must time out (a few milliseconds) so the SIPs keep their pace
    /// and a shutdown is noticed.
    pub fn on_link(link: Box<dyn Link>, config: EmulatorConfig) -> Emulator {
        let shared = new_shared(config);
        let server = {
            let shared = Arc::clone(&shared);
            std::thread::spawn(move || {
                let _ = Robot::new(shared).session(link);
            })
        };
        Emulator::start(shared, server)
    }

    /// Starts the controller thread next to the link `server`.
    fn start(shared: Arc<Shared>, server: JoinHandle<()>) -> Emulator {
        let controller = {
            let shared = Arc::clone(&shared);
            std::thread::spawn(move || {
                while !shared.stop.load(Ordering::SeqCst) {
                    shared.advance();
                    std::thread::sleep(CONTROL_PERIOD);
                }
                shared.changed.notify_all();
            })
        };
        Emulator {
            shared,
            threads: vec![controller, server],
        }
    }

    /// Listens on `addr` (use port 0 for any free port; 8101 is what MobileSim uses) and
    /// serves one client connection after another.
    pub fn listen_tcp(addr: &str, config: EmulatorConfig) -> io::Result<(Emulator, SocketAddr)> {
        let listener = TcpListener::bind(addr)?;
        let local = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let shared = new_shared(config);
        let server = {
            let shared = Arc::clone(&shared);
            std::thread::spawn(move || {
                let mut robot = Robot::new(Arc::clone(&shared));
                while !shared.stop.load(Ordering::Relaxed) {
                    match listener.accept() {
                        Ok((stream, _)) => {
                            let ok = stream.set_nonblocking(false).is_ok()
                                && stream
                                    .set_read_timeout(Some(Duration::from_millis(5)))
                                    .is_ok()
                                && stream.set_nodelay(true).is_ok();
                            if ok {
                                let _ = robot.session(Box::new(stream));
                            }
                        }
                        // No client yet: poll again shortly (the controller thread
                        // keeps the robot's motion going meanwhile).
                        Err(e) if is_timeout(&e) => std::thread::sleep(CONTROL_PERIOD),
                        Err(_) => break,
                    }
                }
            })
        };
        Ok((Emulator::start(shared, server), local))
    }

    /// A snapshot of the robot's state and command log.
    pub fn state(&self) -> EmulatorState {
        self.shared.lock().state.clone()
    }

    /// Waits until `predicate` holds or `timeout` passes; returns the last state seen and
    /// whether the predicate held. The predicate is checked after every change: every
    /// command, SIP and controller cycle notifies.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut predicate: impl FnMut(&EmulatorState) -> bool,
    ) -> (EmulatorState, bool) {
        let deadline = Instant::now() + timeout;
        let mut controller = self.shared.lock();
        loop {
            if predicate(&controller.state) {
                return (controller.state.clone(), true);
            }
            let now = Instant::now();
            if now >= deadline {
                return (controller.state.clone(), false);
            }
            controller = self
                .shared
                .changed
                .wait_timeout(controller, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Drops the current connection, as a pulled cable would (TCP: the listener then
    /// accepts the next one).
    pub fn drop_link(&self) {
        self.shared.drop_link.fetch_add(1, Ordering::SeqCst);
    }

    /// Stops the emulator and returns its final state.
    pub fn shutdown(mut self) -> EmulatorState {
        self.stop_thread();
        self.state()
    }

    fn stop_thread(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

fn new_shared(config: EmulatorConfig) -> Arc<Shared> {
    let (x, y, th) = config.start_pose_mm_rad;
    let start = Instant::now();
    Arc::new(Shared {
        controller: Mutex::new(Controller {
            state: EmulatorState {
                max_vel_mmps: config.params.max_vel_mmps,
                max_rvel_dps: config.params.max_rvel_dps,
                accel_mmps2: 300.0,
                decel_mmps2: 300.0,
                rot_accel_dps2: 100.0,
                x_mm: x,
                y_mm: y,
                th_rad: th,
                ..EmulatorState::default()
            },
            last_tick: start,
            last_command: None,
        }),
        changed: Condvar::new(),
        stop: AtomicBool::new(false),
        drop_link: AtomicU64::new(0),
        start,
        config,
    })
}

/// Left and right wheel speeds (mm/s) of a body moving at `vel_mmps` and `rvel_dps`.
fn wheel_speeds_mmps(vel_mmps: f64, rvel_dps: f64, params: &RobotParams) -> (f64, f64) {
    let half_diff = rvel_dps.to_radians() / params.diff_conv;
    (vel_mmps - half_diff, vel_mmps + half_diff)
}

/// The robot's side of one link: the sync state machine, command handling, SIPs. The
/// motion itself lives in the shared [`Controller`].
struct Robot {
    shared: Arc<Shared>,
}

impl Robot {
    fn new(shared: Arc<Shared>) -> Self {
        Self { shared }
    }

    fn config(&self) -> &EmulatorConfig {
        &self.shared.config
    }

    /// Serves one connection until the client's link fails, a drop is requested, or
    /// the emulator stops.
    fn session(&mut self, mut link: Box<dyn Link>) -> io::Result<()> {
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
                if let super::packet::Arg::TwoBytes { low, high } = cmd.arg {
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

impl Controller {
    /// Advances the motion to `now`: watchdog, acceleration limits, pose integration.
    /// Called by the controller thread every cycle and whenever a command or SIP needs
    /// the state as of its own moment; a call with `now` not later than the last is a
    /// no-op, so the callers need no ordering among themselves.
    fn advance(&mut self, now: Instant, config: &EmulatorConfig) {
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

fn write_packet(link: &mut dyn Link, body: &[u8]) -> io::Result<()> {
    let bytes = frame(body).map_err(io::Error::other)?;
    link.write_all(&bytes)?;
    link.flush()
}

#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::os::unix::net::UnixStream;

    use super::*;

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
