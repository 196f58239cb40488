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
//!
//! This module holds the settings, the shared controller and the [`Emulator`] handle
//! with its threads; `state` is what the robot reports and has seen, `protocol` the
//! robot's side of one link (sync, commands, SIPs), `physics` the motion model and
//! watchdog that the controller thread advances.

mod physics;
mod protocol;
mod state;

use std::io;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use state::{EmulatorState, ReceivedCommand};

use super::sip::RobotParams;
use crate::transport::{Link, is_timeout};
use physics::Controller;
use protocol::Robot;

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
