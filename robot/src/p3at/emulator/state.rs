//! What the emulated robot reports and has seen: its motion, its limits, and every
//! command received, for tests to check the client against.

use std::time::Duration;

use crate::p3at::packet::ClientCommand;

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
