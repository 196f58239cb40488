//! An emulated Pioneer 3-AT: the robot's side of the client protocol, for tests and for
//! trying the CLI without hardware (`qualnav robot emulate`).
//!
//! It behaves as ARCOS does (Pioneer 3 operations manual): it answers SYNC0/1/2 in order
//! (the SYNC2 echo carrying name, class, subclass), starts streaming standard SIPs every
//! 100 ms on OPEN, obeys ENABLE, SETV/SETRV/SETA/SETRA, VEL/RVEL/VEL2, STOP, E_STOP,
//! SETO, and CLOSE, and stops the robot when no command has arrived for its watchdog
//! time (2 s). Motion is integrated with the commanded accelerations and reported with
//! the P3-AT conversion factors, positions wrapping at 15 bits as the real encoders do.
//! Every command received is logged with its arrival time so tests can check what the
//! client did: whether it kept the watchdog fed, stopped, disabled and closed.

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

/// One command as the robot received it.
#[derive(Clone, Debug, PartialEq)]
pub struct ReceivedCommand {
    /// Seconds since the emulator started.
    pub at_s: f64,
    /// Which connection (1 for the first) it arrived on.
    pub session: u32,
    pub command: ClientCommand,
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

struct Shared {
    state: Mutex<EmulatorState>,
    changed: Condvar,
    stop: AtomicBool,
    /// Incremented to make the current session drop its link (a pulled cable).
    drop_link: AtomicU64,
    start: Instant,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, EmulatorState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A running emulated robot (a thread serving one link, or a TCP listener).
pub struct Emulator {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Emulator {
    /// Serves the robot side on an already open link (e.g. a pseudo-terminal master).
    /// The link's reads must time out (a few milliseconds) so the robot keeps ticking.
    pub fn on_link(link: Box<dyn Link>, config: EmulatorConfig) -> Emulator {
        let shared = new_shared(&config);
        let thread = {
            let shared = Arc::clone(&shared);
            std::thread::spawn(move || {
                let mut robot = Robot::new(config, Arc::clone(&shared));
                let _ = robot.session(link);
                robot.finish();
            })
        };
        Emulator {
            shared,
            thread: Some(thread),
        }
    }

    /// Listens on `addr` (use port 0 for any free port; 8101 is what MobileSim uses) and
    /// serves one client connection after another.
    pub fn listen_tcp(addr: &str, config: EmulatorConfig) -> io::Result<(Emulator, SocketAddr)> {
        let listener = TcpListener::bind(addr)?;
        let local = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let shared = new_shared(&config);
        let thread = {
            let shared = Arc::clone(&shared);
            std::thread::spawn(move || {
                let mut robot = Robot::new(config, Arc::clone(&shared));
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
                        Err(e) if is_timeout(&e) => {
                            robot.tick();
                            std::thread::sleep(Duration::from_millis(5));
                        }
                        Err(_) => break,
                    }
                }
                robot.finish();
            })
        };
        Ok((
            Emulator {
                shared,
                thread: Some(thread),
            },
            local,
        ))
    }

    /// A snapshot of the robot's state and command log.
    pub fn state(&self) -> EmulatorState {
        self.shared.lock().clone()
    }

    /// Waits until `predicate` holds or `timeout` passes.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut predicate: impl FnMut(&EmulatorState) -> bool,
    ) -> (EmulatorState, bool) {
        let deadline = Instant::now() + timeout;
        let mut state = self.shared.lock();
        loop {
            if predicate(&state) {
                return (state.clone(), true);
            }
            let now = Instant::now();
            if now >= deadline {
                return (state.clone(), false);
            }
            state = self
                .shared
                .changed
                .wait_timeout(state, (deadline - now).min(Duration::from_millis(50)))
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
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

fn new_shared(config: &EmulatorConfig) -> Arc<Shared> {
    let (x, y, th) = config.start_pose_mm_rad;
    Arc::new(Shared {
        state: Mutex::new(EmulatorState {
            max_vel_mmps: config.params.max_vel_mmps,
            max_rvel_dps: config.params.max_rvel_dps,
            accel_mmps2: 300.0,
            decel_mmps2: 300.0,
            rot_accel_dps2: 100.0,
            x_mm: x,
            y_mm: y,
            th_rad: th,
            ..EmulatorState::default()
        }),
        changed: Condvar::new(),
        stop: AtomicBool::new(false),
        drop_link: AtomicU64::new(0),
        start: Instant::now(),
    })
}

/// The robot's controller: sync state, motion integration, watchdog.
struct Robot {
    config: EmulatorConfig,
    shared: Arc<Shared>,
    last_tick: Instant,
    last_command: Option<Instant>,
}

impl Robot {
    fn new(config: EmulatorConfig, shared: Arc<Shared>) -> Self {
        Self {
            config,
            shared,
            last_tick: Instant::now(),
            last_command: None,
        }
    }

    /// Serves one connection until the client's link fails, a drop is requested, or
    /// the emulator stops.
    fn session(&mut self, mut link: Box<dyn Link>) -> io::Result<()> {
        let session = {
            let mut s = self.shared.lock();
            s.sessions += 1;
            s.sessions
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
                        self.shared.lock().rejected += 1;
                        continue;
                    }
                };
                let Ok(cmd) = ClientCommand::from_body(&body) else {
                    self.shared.lock().rejected += 1;
                    continue;
                };
                if let Err(e) = self.handle(&mut *link, cmd, session, &mut next_sync) {
                    return self.end_session(Err(e));
                }
            }
            self.tick();
            let open = self.shared.lock().open;
            if open && Instant::now() >= next_sip {
                next_sip += self.config.sip_period;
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
    fn end_session(&mut self, result: io::Result<()>) -> io::Result<()> {
        self.shared.lock().open = false;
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
        let open = self.shared.lock().open;
        if !open {
            // Before OPEN only the sync sequence, then OPEN, mean anything.
            match cmd.command {
                c if c < 3 && *next_sync < 3 => {
                    if c == *next_sync {
                        let mut body = vec![c];
                        if c == command::SYNC2 {
                            for field in
                                [&self.config.name, &self.config.class, &self.config.subclass]
                            {
                                body.extend_from_slice(field.as_bytes());
                                body.push(0);
                            }
                        }
                        write_packet(link, &body)?;
                        *next_sync += 1;
                    } else {
                        *next_sync = 0;
                    }
                }
                command::OPEN if *next_sync >= 3 => {
                    let mut s = self.shared.lock();
                    s.open = true;
                    s.motors_enabled = false;
                    self.last_command = Some(now);
                }
                _ => {}
            }
            let mut s = self.shared.lock();
            s.commands.push(ReceivedCommand {
                at_s,
                session,
                command: cmd,
            });
            drop(s);
            self.shared.changed.notify_all();
            return Ok(());
        }
        let mut s = self.shared.lock();
        if let Some(last) = self.last_command {
            s.max_command_gap = s.max_command_gap.max(now - last);
        }
        self.last_command = Some(now);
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
            (command::SETV, Some(a)) => {
                s.max_vel_mmps = a.abs().min(self.config.params.max_vel_mmps)
            }
            (command::SETRV, Some(a)) => {
                s.max_rvel_dps = a.abs().min(self.config.params.max_rvel_dps)
            }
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
                    let p = &self.config.params;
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
        s.commands.push(ReceivedCommand {
            at_s,
            session,
            command: cmd,
        });
        drop(s);
        self.shared.changed.notify_all();
        Ok(())
    }

    /// Advances motion to now: acceleration limits, watchdog, pose integration.
    fn tick(&mut self) {
        let now = Instant::now();
        let dt = (now - self.last_tick).as_secs_f64();
        self.last_tick = now;
        let mut s = self.shared.lock();
        // The watchdog runs whether or not a client is connected: a pulled cable leaves
        // the robot on its last command until the watchdog time has passed.
        if (s.target_vel_mmps != 0.0 || s.target_rvel_dps != 0.0)
            && self
                .last_command
                .is_some_and(|t| now - t > self.config.watchdog)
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

    fn send_sip(&mut self, link: &mut dyn Link) -> io::Result<()> {
        let p = self.config.params;
        let mut s = self.shared.lock();
        let half_diff = s.rvel_dps.to_radians() / p.diff_conv;
        let wrap = |mm: f64| ((mm / p.dist_conv).round() as i64).rem_euclid(0x8000) as u16;
        let sip = Sip {
            moving: s.vel_mmps != 0.0 || s.rvel_dps != 0.0,
            x_raw: wrap(s.x_mm),
            y_raw: wrap(s.y_mm),
            th_raw: ((s.th_rad / p.angle_conv_rad).round() as i64).rem_euclid(4096) as i16,
            left_vel_raw: ((s.vel_mmps - half_diff) / p.vel_conv).round() as i16,
            right_vel_raw: ((s.vel_mmps + half_diff) / p.vel_conv).round() as i16,
            battery_dv: self.config.battery_dv,
            stall_bumpers: 0,
            control: 0,
            flags: u16::from(s.motors_enabled),
            compass: 255,
            sonars: Vec::new(),
            battery_x10: Some(u16::from(self.config.battery_dv)),
            rot_vel_ddps: Some((s.rvel_dps * 10.0).round() as i16),
            fault_flags: Some(0),
        };
        s.sips_sent += 1;
        let corrupt = self
            .config
            .corrupt_every_nth_sip
            .is_some_and(|n| n > 0 && s.sips_sent.is_multiple_of(n));
        let noise = self
            .config
            .noise_every_nth_sip
            .is_some_and(|n| n > 0 && s.sips_sent.is_multiple_of(n));
        drop(s);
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

    fn finish(&mut self) {
        self.shared.changed.notify_all();
    }
}

fn write_packet(link: &mut dyn Link, body: &[u8]) -> io::Result<()> {
    let bytes = frame(body).map_err(io::Error::other)?;
    link.write_all(&bytes)?;
    link.flush()
}
