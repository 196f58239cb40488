//! The simulated teacher: what "a person leads the robot along the path" (paper §IV-A)
//! becomes in simulation. A driver with a joystick follows the trial's waypoints at the
//! teach forward speed and turn rate, looking at where the robot is (ground truth):
//! constant speeds, a turn when the heading is off by more than a few degrees, a stop
//! and a turn in place at sharp corners, slowing down for bends too tight to take at
//! speed (and never turning back for a missed waypoint), and letting go of the stick early enough
//! that the robot coasts to a stop at the last waypoint. Deliberately not an optimal
//! controller: the navigator must learn the path a person would drive.

use qualnav::drive::Velocity;
use serde::{Deserialize, Serialize};

use crate::base::BaseConfig;
use crate::physics::GroundTruth;

/// How the simulated person drives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeacherConfig {
    /// Forward speed while driving, metres per second (paper's indoor trial: 0.1 m/s).
    pub forward_mps: f64,
    /// Turn rate while turning, degrees per second (paper's indoor trial: 4°/s).
    pub turn_rate_dps: f64,
    /// Start correcting the heading when it is this far off the next waypoint, degrees.
    pub start_turn_deg: f64,
    /// Stop correcting when the heading is this close again, degrees.
    pub stop_turn_deg: f64,
    /// Heading errors above this make the person stop and turn in place, degrees.
    pub turn_in_place_deg: f64,
    /// A waypoint counts as reached within this distance, metres (the last one: see
    /// the stopping rule in [`SimTeacher::drive`]).
    pub waypoint_radius_m: f64,
    /// How often the person looks and moves the stick, per second.
    pub rate_hz: f64,
}

impl Default for TeacherConfig {
    fn default() -> Self {
        Self {
            forward_mps: 0.1,
            turn_rate_dps: 4.0,
            start_turn_deg: 2.0,
            stop_turn_deg: 0.5,
            turn_in_place_deg: 25.0,
            waypoint_radius_m: 0.25,
            rate_hz: 20.0,
        }
    }
}

impl TeacherConfig {
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("forward_mps", self.forward_mps),
            ("turn_rate_dps", self.turn_rate_dps),
            ("start_turn_deg", self.start_turn_deg),
            ("turn_in_place_deg", self.turn_in_place_deg),
            ("waypoint_radius_m", self.waypoint_radius_m),
            ("rate_hz", self.rate_hz),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("teacher {name} must be a positive number, got {v}"));
            }
        }
        if !(self.stop_turn_deg >= 0.0 && self.stop_turn_deg < self.start_turn_deg) {
            return Err(format!(
                "teacher stop_turn_deg must be in [0, start_turn_deg = {}), got {}",
                self.start_turn_deg, self.stop_turn_deg
            ));
        }
        Ok(())
    }
}

/// What the person is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TeacherPhase {
    /// Driving towards waypoint `index`.
    Driving,
    /// Stopped, turning in place towards the next waypoint.
    TurningInPlace,
    /// Let go of the stick at the last waypoint; waiting for the robot to stand still.
    Stopping,
    /// The path is done and the robot stands still.
    Done,
}

/// The simulated person with the joystick.
#[derive(Clone, Debug)]
pub struct SimTeacher {
    config: TeacherConfig,
    path_m: Vec<[f64; 2]>,
    /// Next waypoint to reach (index into `path_m`; 0 is the start).
    next: usize,
    phase: TeacherPhase,
    turning: f64,
    /// What the driver knows of the robot: command latency, seconds, and deceleration,
    /// metres per second squared (to judge when to let go of the stick).
    latency_s: f64,
    decel_mps2: f64,
    /// The teach speed as the base delivers it (clamped to its maximum).
    forward_mps: f64,
}

/// Wraps an angle to (−π, π].
fn wrap(a: f64) -> f64 {
    let r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r - std::f64::consts::TAU
    } else {
        r
    }
}

impl SimTeacher {
    /// A teacher for the path `path_m` (ground positions; the first is where the robot
    /// starts), who knows how the robot answers the stick (`base`: latency and
    /// deceleration), as a practised driver does.
    pub fn new(
        path_m: Vec<[f64; 2]>,
        config: TeacherConfig,
        base: &BaseConfig,
    ) -> Result<Self, String> {
        config.validate()?;
        if path_m.len() < 2 {
            return Err(format!(
                "teach path needs at least 2 waypoints, got {}",
                path_m.len()
            ));
        }
        if let Some(i) = path_m
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(format!("teach path waypoint {i} is not finite"));
        }
        let forward_mps = config.forward_mps;
        Ok(Self {
            config,
            path_m,
            next: 1,
            phase: TeacherPhase::Driving,
            turning: 0.0,
            latency_s: base.latency_s,
            decel_mps2: base.forward_accel_mps2,
            forward_mps: forward_mps.min(base.max_forward_mps),
        })
    }

    pub fn config(&self) -> &TeacherConfig {
        &self.config
    }

    pub fn phase(&self) -> TeacherPhase {
        self.phase
    }

    /// Index of the waypoint being driven to.
    pub fn next_waypoint(&self) -> usize {
        self.next
    }

    pub fn path_m(&self) -> &[[f64; 2]] {
        &self.path_m
    }

    /// Interval between two looks at the robot, seconds.
    pub fn period_s(&self) -> f64 {
        1.0 / self.config.rate_hz
    }

    /// One look and one stick position: the command for the robot now, or `None` once
    /// the path is done and the robot stands still.
    pub fn drive(&mut self, truth: &GroundTruth) -> Option<Velocity> {
        let pose = truth.world_from_robot;
        let [x, y, _] = pose.translation_m;
        let heading = pose.yaw_rad();
        let c = &self.config;
        let last = self.path_m.len() - 1;
        match self.phase {
            TeacherPhase::Done => return None,
            TeacherPhase::Stopping => {
                let speed = truth.velocity_mps[0].hypot(truth.velocity_mps[1]);
                let yaw_rate = truth.angular_velocity_radps[2].abs();
                if speed < 1e-3 && yaw_rate < 1e-3 {
                    self.phase = TeacherPhase::Done;
                    return None;
                }
                return Some(Velocity::STOP);
            }
            TeacherPhase::Driving | TeacherPhase::TurningInPlace => {}
        }
        // Advance past intermediate waypoints that are reached, or passed: a person who
        // drives a bend wide (the robot turns on a circle of forward / turn rate) carries
        // on to the next waypoint rather than turning back for a missed one. Passed
        // means beyond the line through the waypoint square to the leg leading to it.
        while self.next < last {
            let w = self.path_m[self.next];
            let from = self.path_m[self.next - 1];
            let near = (w[0] - x).hypot(w[1] - y) < c.waypoint_radius_m;
            let passed = (x - w[0]) * (w[0] - from[0]) + (y - w[1]) * (w[1] - from[1]) > 0.0;
            if near || passed {
                self.next += 1;
            } else {
                break;
            }
        }
        let target = self.path_m[self.next];
        let (dx, dy) = (target[0] - x, target[1] - y);
        let error = wrap(dy.atan2(dx) - heading);
        let error_deg = error.to_degrees();
        if self.next == last {
            // Distance still to go along the heading: let go of the stick when the
            // robot would coast the rest of the way.
            let along = dx * heading.cos() + dy * heading.sin();
            // Only when lined up: right after a corner the heading still points
            // elsewhere and "along" means nothing.
            let lined_up = error_deg.abs() < c.turn_in_place_deg;
            // The coasting distance at the speed the robot has now (after a corner
            // it may not have reached the teach speed yet), the way a practised
            // driver judges it.
            let v_now = truth.velocity_mps[0].hypot(truth.velocity_mps[1]);
            // It keeps accelerating through the latency.
            let v_coast =
                (v_now + self.decel_mps2 * self.latency_s).min(self.forward_mps.max(v_now));
            let coast_m = v_coast * self.latency_s
                + v_coast * v_coast / (2.0 * self.decel_mps2)
                + 0.5 * v_coast / c.rate_hz;
            if lined_up && along <= coast_m {
                self.phase = TeacherPhase::Stopping;
                return Some(Velocity::STOP);
            }
        }
        // Sharp corner: stop and turn in place until roughly lined up.
        if self.phase == TeacherPhase::TurningInPlace {
            if error_deg.abs() <= c.stop_turn_deg.max(c.start_turn_deg * 0.5) {
                self.phase = TeacherPhase::Driving;
                self.turning = 0.0;
            } else {
                return Some(Velocity {
                    forward_mps: 0.0,
                    turn_rate_dps: c.turn_rate_dps.copysign(error_deg),
                });
            }
        } else if error_deg.abs() > c.turn_in_place_deg {
            self.phase = TeacherPhase::TurningInPlace;
            return Some(Velocity {
                forward_mps: 0.0,
                turn_rate_dps: c.turn_rate_dps.copysign(error_deg),
            });
        }
        // Bang-bang heading with hysteresis, like a thumb on a stick.
        if self.turning == 0.0 && error_deg.abs() > c.start_turn_deg {
            self.turning = error_deg.signum();
        } else if self.turning != 0.0
            && (error_deg.abs() < c.stop_turn_deg || error_deg.signum() != self.turning)
        {
            self.turning = 0.0;
        }
        // Slow down for a bend too tight to take at speed, as a driver does: the arc
        // tangent to the heading through the waypoint has radius d / (2 sin |error|);
        // at the full turn rate the robot stays on it at speed ≤ rate × radius. Without
        // this the robot runs wide, the error grows past `turn_in_place_deg`, and it
        // stops to turn in place on every step of a rounded corner.
        let mut forward_mps = c.forward_mps;
        if self.turning != 0.0 {
            let distance_m = dx.hypot(dy);
            let arc_radius_m = distance_m / (2.0 * error.abs().sin().max(1e-6));
            forward_mps = forward_mps.min(c.turn_rate_dps.to_radians() * arc_radius_m);
        }
        Some(Velocity {
            forward_mps,
            turn_rate_dps: self.turning * c.turn_rate_dps,
        })
    }
}
