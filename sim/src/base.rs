//! The simulated robot's velocity interface and wheel odometry — what the P3-AT's
//! microcontroller (ARCOS) does between a VEL/RVEL command and the motors.
//!
//! A (forward speed, turn rate) command is delivered after a configurable latency
//! (camera + computation + motor response: the paper, §V, had to slow replay 1.5–2.5×
//! because of it), clamped to the robot's maximum speeds, ramped by acceleration limits,
//! and turned into left/right wheel speeds by the skid-steer kinematics with an
//! *effective* track width (the turning rate of a skid-steer robot is smaller than its
//! physical track predicts, because its wheels slide sideways).
//!
//! Odometry counts encoder ticks on the simulated wheels with configurable, seeded
//! noise and integrates them as the robot would. It is reported like the real robot's
//! and never used by the navigator.

use qualnav::drive::Velocity;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Velocity interface parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaseConfig {
    /// Delay from a command to its effect at the wheel servos, seconds.
    pub latency_s: f64,
    /// Maximum forward speed, metres per second (datasheet: 0.7 m/s).
    pub max_forward_mps: f64,
    /// Maximum turn rate, degrees per second (datasheet: 140°/s).
    pub max_turn_rate_dps: f64,
    /// Forward acceleration and deceleration limit, m/s² (ARCOS TransAccel ≈ 300 mm/s²).
    pub forward_accel_mps2: f64,
    /// Turn-rate acceleration limit, °/s² (ARCOS-like RotAccel ≈ 100 °/s²).
    pub turn_accel_dps2: f64,
    /// Effective skid-steer track width, metres: wheel speed difference / turn rate.
    /// ARIA's p3at.p DiffConvFactor 0.0034 (rad/s per mm/s of half the difference)
    /// gives 2 / 0.0034 mm = 0.588 m; the physical track is 0.394 m.
    pub effective_track_m: f64,
    /// Wheel radius used to turn wheel speeds into motor rates, metres.
    pub wheel_radius_m: f64,
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self {
            latency_s: 0.1,
            max_forward_mps: 0.7,
            max_turn_rate_dps: 140.0,
            forward_accel_mps2: 0.3,
            turn_accel_dps2: 100.0,
            effective_track_m: 0.588,
            wheel_radius_m: 0.11,
        }
    }
}

impl BaseConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.latency_s.is_finite() && self.latency_s >= 0.0) {
            return Err(format!("latency_s must be >= 0, got {}", self.latency_s));
        }
        for (name, v) in [
            ("max_forward_mps", self.max_forward_mps),
            ("max_turn_rate_dps", self.max_turn_rate_dps),
            ("forward_accel_mps2", self.forward_accel_mps2),
            ("turn_accel_dps2", self.turn_accel_dps2),
            ("effective_track_m", self.effective_track_m),
            ("wheel_radius_m", self.wheel_radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        Ok(())
    }
}

/// The velocity controller: latency queue, speed clamps, acceleration ramps, wheel
/// kinematics. Stepped once per physics step.
#[derive(Clone, Debug)]
pub struct BaseController {
    config: BaseConfig,
    /// Commands waiting to take effect: (time they take effect, command).
    pending: VecDeque<(f64, Velocity)>,
    /// The command in effect (after latency), clamped to the maximum speeds.
    target: Velocity,
    /// The ramped velocity the wheels are servoed to now.
    current: Velocity,
}

impl BaseController {
    pub fn new(config: BaseConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(Self {
            config,
            pending: VecDeque::new(),
            target: Velocity::STOP,
            current: Velocity::STOP,
        })
    }

    pub fn config(&self) -> &BaseConfig {
        &self.config
    }

    /// Accepts a command issued at `now_s`; it takes effect `latency_s` later.
    /// Non-finite values are rejected (a real base would reject the packet).
    pub fn command(&mut self, now_s: f64, velocity: Velocity) -> Result<(), String> {
        if !(velocity.forward_mps.is_finite() && velocity.turn_rate_dps.is_finite()) {
            return Err(format!("velocity must be finite, got {velocity:?}"));
        }
        self.pending
            .push_back((now_s + self.config.latency_s, velocity));
        Ok(())
    }

    /// The command that has reached the wheels (after latency, clamped).
    pub fn target(&self) -> Velocity {
        self.target
    }

    /// The ramped velocity being servoed now.
    pub fn current(&self) -> Velocity {
        self.current
    }

    /// Advances the controller to the step that ends at `time_s` (of length `dt_s`)
    /// and returns the (left, right) wheel servo targets, radians per second.
    pub fn step(&mut self, time_s: f64, dt_s: f64) -> (f64, f64) {
        // A tiny tolerance so a command due exactly at a step boundary is not held back
        // one step by rounding of `time_s`.
        while let Some(&(due_s, v)) = self.pending.front() {
            if due_s > time_s + 1e-9 {
                break;
            }
            self.target = Velocity {
                forward_mps: v
                    .forward_mps
                    .clamp(-self.config.max_forward_mps, self.config.max_forward_mps),
                turn_rate_dps: v.turn_rate_dps.clamp(
                    -self.config.max_turn_rate_dps,
                    self.config.max_turn_rate_dps,
                ),
            };
            self.pending.pop_front();
        }
        let ramp = |current: f64, target: f64, rate: f64| {
            let max_change = rate * dt_s;
            current + (target - current).clamp(-max_change, max_change)
        };
        self.current = Velocity {
            forward_mps: ramp(
                self.current.forward_mps,
                self.target.forward_mps,
                self.config.forward_accel_mps2,
            ),
            turn_rate_dps: ramp(
                self.current.turn_rate_dps,
                self.target.turn_rate_dps,
                self.config.turn_accel_dps2,
            ),
        };
        let (left_mps, right_mps) = wheel_speeds(self.current, self.config.effective_track_m);
        (
            left_mps / self.config.wheel_radius_m,
            right_mps / self.config.wheel_radius_m,
        )
    }
}

/// Skid-steer kinematics: (left, right) tread speeds, metres per second, for a body
/// velocity, with the effective track width.
pub fn wheel_speeds(v: Velocity, effective_track_m: f64) -> (f64, f64) {
    let half_difference = 0.5 * effective_track_m * v.turn_rate_dps.to_radians();
    (
        v.forward_mps - half_difference,
        v.forward_mps + half_difference,
    )
}

/// Encoder noise and resolution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// Travel per encoder tick, metres (ARIA p3at.p DistConvFactor: 0.465 mm).
    pub metres_per_tick: f64,
    /// Standard deviation of each side's wheel scale error (tyre wear, pressure),
    /// fraction of distance; drawn once per run.
    pub scale_error_sd: f64,
    /// Standard deviation of random slip noise per metre of wheel travel, metres per
    /// √metre (random walk in the travelled distance).
    pub slip_noise_sd_per_sqrt_m: f64,
    /// Seed of the noise (same seed → same readings).
    pub seed: u64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            metres_per_tick: 0.000_465,
            scale_error_sd: 0.005,
            slip_noise_sd_per_sqrt_m: 0.002,
            seed: 0,
        }
    }
}

/// A small deterministic PRNG (SplitMix64) with Gaussian draws: the simulator's noise
/// must be reproducible from a seed and identical across runs.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn gaussian(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Odometry as the robot reports it: encoder counts and the integrated pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OdometryReading {
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Left and right encoder counts (averaged over each side's two wheels).
    pub ticks: [i64; 2],
    /// Integrated pose in the odometry frame: x, y metres, heading radians.
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
}

/// Wheel encoders with noise, integrated by differential-drive dead reckoning with the
/// effective track width (as the P3-AT firmware does).
#[derive(Clone, Debug)]
pub struct Odometry {
    config: OdometryConfig,
    effective_track_m: f64,
    wheel_radius_m: f64,
    rng: SplitMix64,
    scale: [f64; 2],
    /// Noisy travelled distance per side, metres (before quantisation).
    distance_m: [f64; 2],
    last_side_angle_rad: Option<[f64; 2]>,
    reading: OdometryReading,
}

impl Odometry {
    pub fn new(
        config: OdometryConfig,
        effective_track_m: f64,
        wheel_radius_m: f64,
    ) -> Result<Self, String> {
        if !(config.metres_per_tick.is_finite() && config.metres_per_tick > 0.0) {
            return Err(format!(
                "metres_per_tick must be > 0, got {}",
                config.metres_per_tick
            ));
        }
        if !(config.scale_error_sd >= 0.0 && config.slip_noise_sd_per_sqrt_m >= 0.0) {
            return Err("odometry noise levels must be >= 0".into());
        }
        let mut rng = SplitMix64::new(config.seed);
        let scale = [
            1.0 + config.scale_error_sd * rng.gaussian(),
            1.0 + config.scale_error_sd * rng.gaussian(),
        ];
        Ok(Self {
            config,
            effective_track_m,
            wheel_radius_m,
            rng,
            scale,
            distance_m: [0.0; 2],
            last_side_angle_rad: None,
            reading: OdometryReading::default(),
        })
    }

    /// Takes the wheels' accumulated angles ([`crate::physics::p3at::WHEEL_NAMES`]
    /// order) at `time_s` and updates the counts and the pose.
    pub fn update(&mut self, time_s: f64, wheel_angles_rad: [f64; 4]) {
        let side = [
            0.5 * (wheel_angles_rad[0] + wheel_angles_rad[1]),
            0.5 * (wheel_angles_rad[2] + wheel_angles_rad[3]),
        ];
        let last = self.last_side_angle_rad.replace(side).unwrap_or(side);
        let old_ticks = self.reading.ticks;
        for s in 0..2 {
            let d = (side[s] - last[s]) * self.wheel_radius_m * self.scale[s];
            let noise = self.config.slip_noise_sd_per_sqrt_m * d.abs().sqrt() * self.rng.gaussian();
            self.distance_m[s] += d + noise;
            self.reading.ticks[s] =
                (self.distance_m[s] / self.config.metres_per_tick).round() as i64;
        }
        let dl = (self.reading.ticks[0] - old_ticks[0]) as f64 * self.config.metres_per_tick;
        let dr = (self.reading.ticks[1] - old_ticks[1]) as f64 * self.config.metres_per_tick;
        let ds = 0.5 * (dl + dr);
        let dth = (dr - dl) / self.effective_track_m;
        let mid = self.reading.heading_rad + 0.5 * dth;
        self.reading.x_m += ds * mid.cos();
        self.reading.y_m += ds * mid.sin();
        self.reading.heading_rad += dth;
        self.reading.time_s = time_s;
    }

    pub fn reading(&self) -> OdometryReading {
        self.reading
    }
}
