//! The Pioneer 3-AT client: connection handshake, motion commands, SIP reception,
//! watchdog feeding, link-loss handling and a clean close.
//!
//! Protocol: Pioneer 3 operations manual (ARCOS), "Client-server communication":
//! SYNC0/SYNC1/SYNC2 each echoed by the robot (the SYNC2 echo carries the robot's name,
//! class and subclass), then OPEN, PULSE, the speed limits (SETV/SETRV/SETA), ENABLE 1;
//! motion by VEL (mm/s) and RVEL (°/s) or VEL2; CLOSE at the end. ARCOS stops the robot
//! when no command arrives for its watchdog time (about 2 s), so a worker thread re-sends
//! the current command every `command_period` (100 ms, well under the 500 ms this project
//! requires) whatever the caller is doing — a slow camera frame never starves it.
//!
//! Shutdown, whichever way it comes (an explicit [`P3at::close`], `Drop` during normal
//! exit or a panic's unwinding): velocity zero and STOP, wait briefly for the robot to
//! report itself stopped, ENABLE 0, CLOSE.
//!
//! This module holds the settings, the errors and the caller's handle, [`P3at`]. The
//! rest, one concern a file: `handshake` (open, SYNC, limits, ENABLE), `motion`
//! (velocities as protocol commands), `status` (what the robot reports, shared with the
//! link thread), `worker` (the link thread: watchdog feed, SIP reader, reconnection) and
//! `close` (the stop, disable, close sequence).

mod close;
mod handshake;
mod motion;
mod status;
mod worker;

use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use log::{info, warn};
use qualnav::drive::{Base, BodyError, Velocity};
use thiserror::Error;

pub use motion::motion_commands;
pub use status::{LinkState, RobotIdentity, RobotStatus};

use super::packet::PacketError;
use super::sip::{Odometry, RobotParams};
use crate::safety::SpeedCap;
use crate::transport::{PortSpec, TransportError};
use handshake::establish;
use status::{Shared, State};
use worker::Worker;

/// How motion is commanded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MotionMode {
    /// VEL (mm/s) and RVEL (°/s): the robot's own servo turns the pair into wheel speeds.
    #[default]
    VelRvel,
    /// VEL2: left and right wheel speeds in units of Vel2Divisor (coarser: 20 mm/s).
    Vel2,
}

/// What to do when the link drops (a read or write fails, or SIPs stop arriving).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkLossPolicy {
    /// Mark the base failed: every later command returns an error, so the loop stops.
    Stop,
    /// Try to reconnect this many times (one second apart) with the robot stopped;
    /// commands issued after a successful reconnect drive again. When every attempt
    /// fails, behave as `Stop`.
    Reconnect { attempts: u32 },
}

/// Driver settings. Defaults: the P3-AT, the protocol's timing, conservative speed caps.
#[derive(Clone, Debug)]
pub struct DriverConfig {
    /// The robot model's conversion factors.
    pub params: RobotParams,
    /// No command exceeds this: forward speed cap (m/s) and turn-rate cap (°/s). Also
    /// sent to the robot as SETV/SETRV so its own servo enforces them.
    pub cap: SpeedCap,
    /// Translational acceleration and deceleration sent with SETA, mm/s².
    pub accel_mmps2: i16,
    /// Rotational acceleration sent with SETRA, °/s².
    pub rot_accel_dps2: i16,
    /// VEL/RVEL or VEL2.
    pub motion: MotionMode,
    /// How often the current command is re-sent (the watchdog feed). Must stay under
    /// 500 ms.
    pub command_period: Duration,
    /// No SIP for this long means the link is lost.
    pub link_timeout: Duration,
    /// How long each SYNC step waits for its echo.
    pub sync_timeout: Duration,
    /// Full handshake attempts before giving up.
    pub sync_attempts: u32,
    /// Link-loss behaviour.
    pub on_link_loss: LinkLossPolicy,
    /// The close sequence waits for a SIP showing the wheels at rest before disabling
    /// the motors, for the time the commanded deceleration needs plus this margin.
    pub stop_wait: Duration,
}

impl Default for DriverConfig {
    fn default() -> Self {
        Self {
            params: RobotParams::P3AT,
            cap: SpeedCap::default(),
            accel_mmps2: 300,
            rot_accel_dps2: 100,
            motion: MotionMode::VelRvel,
            command_period: Duration::from_millis(100),
            link_timeout: Duration::from_millis(1000),
            sync_timeout: Duration::from_millis(500),
            sync_attempts: 4,
            on_link_loss: LinkLossPolicy::Stop,
            stop_wait: Duration::from_millis(600),
        }
    }
}

#[derive(Debug, Error)]
pub enum P3atError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("link I/O failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("packet could not be built: {0}")]
    Packet(#[from] PacketError),
    #[error(
        "no answer to SYNC{step} after {attempts} attempts: is the robot powered, the cable \
         in the HOST port and the baud rate right?"
    )]
    SyncFailed { step: u8, attempts: u32 },
    #[error("connected but no SIP arrived within {0:?} after OPEN")]
    NoSip(Duration),
    #[error("link to the robot lost: {0}")]
    LinkLost(String),
    #[error("the robot connection is closed")]
    Closed,
    #[error("invalid velocity command {0:?}: speeds must be finite")]
    InvalidCommand(Velocity),
    #[error("driver worker failed: {0}")]
    Worker(String),
}

/// A connected Pioneer 3-AT. `command` is cheap (it hands the velocity to the worker);
/// dropping the value stops the robot, disables the motors and closes the connection.
pub struct P3at {
    shared: Arc<Shared>,
    worker: Option<JoinHandle<Result<(), P3atError>>>,
    identity: RobotIdentity,
    config: DriverConfig,
}

impl P3at {
    /// Connects (handshake, OPEN, limits, ENABLE 1) and starts the worker.
    pub fn connect(spec: &PortSpec, config: DriverConfig) -> Result<P3at, P3atError> {
        let (link, identity, first_sip) = establish(spec, &config)?;
        info!(
            "connected to {} ({}/{}) on {spec}",
            identity.name, identity.class, identity.subclass
        );
        if !identity.subclass.eq_ignore_ascii_case("p3at") {
            warn!(
                "robot reports subclass '{}', not 'p3at': the P3-AT conversion factors may \
                 not fit it",
                identity.subclass
            );
        }
        let mut status = RobotStatus::new();
        let mut odometry = Odometry::new();
        status.pose = odometry.update(&first_sip, &config.params);
        status.sip = Some(first_sip);
        status.sips = 1;
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                desired: Velocity::STOP,
                desired_seq: 0,
                status,
                shutdown: false,
            }),
            changed: Condvar::new(),
        });
        let worker = {
            let shared = Arc::clone(&shared);
            let config = config.clone();
            let spec = spec.clone();
            std::thread::Builder::new()
                .name("p3at-link".into())
                .spawn(move || Worker::new(link, shared, config, spec, odometry).run())
                .map_err(|e| P3atError::Worker(e.to_string()))?
        };
        Ok(P3at {
            shared,
            worker: Some(worker),
            identity,
            config,
        })
    }

    pub fn identity(&self) -> &RobotIdentity {
        &self.identity
    }

    pub fn config(&self) -> &DriverConfig {
        &self.config
    }

    /// Sets the velocity to hold (capped by [`DriverConfig::cap`]) until the next call.
    pub fn set_velocity(&self, velocity: Velocity) -> Result<(), P3atError> {
        if !velocity.forward_mps.is_finite() || !velocity.turn_rate_dps.is_finite() {
            return Err(P3atError::InvalidCommand(velocity));
        }
        let capped = self.config.cap.apply(velocity);
        let mut state = self.shared.lock();
        match &state.status.link {
            LinkState::Failed(reason) => return Err(P3atError::LinkLost(reason.clone())),
            LinkState::Closed => return Err(P3atError::Closed),
            LinkState::Connected | LinkState::Reconnecting { .. } => {}
        }
        state.desired = capped;
        state.desired_seq += 1;
        Ok(())
    }

    /// A snapshot of what the robot reports.
    pub fn status(&self) -> RobotStatus {
        self.shared.lock().status.clone()
    }

    /// Waits until `predicate` holds for the status or `timeout` passes; returns the last
    /// status seen and whether the predicate held.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut predicate: impl FnMut(&RobotStatus) -> bool,
    ) -> (RobotStatus, bool) {
        let deadline = Instant::now() + timeout;
        let mut state = self.shared.lock();
        loop {
            if predicate(&state.status) {
                return (state.status.clone(), true);
            }
            let now = Instant::now();
            if now >= deadline {
                return (state.status.clone(), false);
            }
            state = self
                .shared
                .changed
                .wait_timeout(state, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Stops the robot, disables the motors, sends CLOSE and ends the worker.
    pub fn close(mut self) -> Result<(), P3atError> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<(), P3atError> {
        let Some(worker) = self.worker.take() else {
            return Ok(());
        };
        {
            let mut state = self.shared.lock();
            state.desired = Velocity::STOP;
            state.shutdown = true;
        }
        self.shared.changed.notify_all();
        match worker.join() {
            Ok(result) => result,
            Err(_) => Err(P3atError::Worker("the link thread panicked".into())),
        }
    }
}

impl Drop for P3at {
    fn drop(&mut self) {
        if let Err(e) = self.shutdown() {
            warn!("closing the robot connection: {e}");
        }
    }
}

impl Base for P3at {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        Ok(self.set_velocity(velocity)?)
    }
}

/// A shared reference drives too: teleoperation commands from its own thread while the
/// camera loop runs on another.
impl Base for &P3at {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        Ok(self.set_velocity(velocity)?)
    }
}
