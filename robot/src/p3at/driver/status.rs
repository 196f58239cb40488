//! What the robot reports, and the state the caller's handle shares with the link
//! thread.

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Duration;

use qualnav::drive::Velocity;

use crate::p3at::sip::{OdometryPose, Sip};

/// Who the robot said it is in its SYNC2 echo.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RobotIdentity {
    pub name: String,
    pub class: String,
    pub subclass: String,
}

/// Where the connection stands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkState {
    Connected,
    Reconnecting {
        attempt: u32,
    },
    /// Lost and not recovered; the reason.
    Failed(String),
    /// Closed by us.
    Closed,
}

/// What the robot last reported, and link statistics.
#[derive(Clone, Debug)]
pub struct RobotStatus {
    pub link: LinkState,
    /// The latest SIP, raw.
    pub sip: Option<Sip>,
    /// Odometric pose (continuous across the encoder wrap).
    pub pose: OdometryPose,
    /// Measured forward speed (m/s) and turn rate (°/s).
    pub measured: Velocity,
    /// The command currently being sent (after capping).
    pub commanded: Velocity,
    /// SIPs received since connecting.
    pub sips: u64,
    /// Packets rejected (bad checksum, bad count, malformed SIP).
    pub rejected: u64,
    /// Well-formed packets of a type this driver does not use.
    pub ignored: u64,
    /// Motion or pulse commands sent (the watchdog feed).
    pub commands_sent: u64,
    /// The longest gap between two successive commands sent, so far.
    pub max_command_gap: Duration,
    /// Reconnections performed.
    pub reconnects: u32,
}

impl RobotStatus {
    pub(super) fn new() -> Self {
        Self {
            link: LinkState::Connected,
            sip: None,
            pose: OdometryPose::default(),
            measured: Velocity::STOP,
            commanded: Velocity::STOP,
            sips: 0,
            rejected: 0,
            ignored: 0,
            commands_sent: 0,
            max_command_gap: Duration::ZERO,
            reconnects: 0,
        }
    }

    pub fn motors_enabled(&self) -> bool {
        self.sip.as_ref().is_some_and(Sip::motors_enabled)
    }

    pub fn battery_v(&self) -> Option<f64> {
        self.sip.as_ref().map(Sip::battery_v)
    }

    pub fn stalled(&self) -> bool {
        self.sip
            .as_ref()
            .is_some_and(|s| s.left_stalled() || s.right_stalled())
    }
}

pub(super) struct State {
    pub(super) desired: Velocity,
    /// Bumped on every new command so the worker sends it at once.
    pub(super) desired_seq: u64,
    pub(super) status: RobotStatus,
    pub(super) shutdown: bool,
}

pub(super) struct Shared {
    pub(super) state: Mutex<State>,
    pub(super) changed: Condvar,
}

impl Shared {
    pub(super) fn lock(&self) -> MutexGuard<'_, State> {
        // A poisoned lock means the worker panicked mid-update; the data is still the
        // best knowledge there is, and the caller must be able to shut down.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}
