//! Standard server information packets (SIPs, types 0x32 stopped / 0x33 moving) and the
//! Pioneer 3-AT's conversion factors that turn their raw units into metres, radians,
//! metres per second and volts.
//!
//! Field layout from the Pioneer 3 operations manual ("Standard SIP"): XPOS, YPOS (15-bit
//! wrapping encoder positions), THPOS (angle units), L VEL, R VEL, BATTERY (0.1 V),
//! STALL AND BUMPERS, CONTROL, FLAGS (bit 0: motors enabled), COMPASS, SONAR COUNT and
//! the sonar readings, then, on newer ARCOS, GRIP_STATE, ANPORT, ANALOG, DIGIN, DIGOUT,
//! BATTERYX10, CHARGESTATE, ROTVEL (0.1 °/s) and FAULTFLAGS. The p3at factors are ARIA's
//! (`ArRobotP3AT`): DistConvFactor 0.465, DiffConvFactor 0.0034, AngleConvFactor
//! 0.001534 rad (2π/4096), VelConvFactor 1.0, Vel2Divisor 20.

use std::f64::consts::PI;

use thiserror::Error;

use super::packet::server;

/// The 15-bit encoder positions wrap at this value.
pub const POSITION_MODULUS: i32 = 0x8000;

/// Conversion factors and limits of one robot model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotParams {
    /// Millimetres per raw position unit.
    pub dist_conv: f64,
    /// Radians per raw angle unit.
    pub angle_conv_rad: f64,
    /// Millimetres per second per raw velocity unit.
    pub vel_conv: f64,
    /// Rotational velocity per wheel-speed difference: rad/s per (mm/s), used when the
    /// SIP has no ROTVEL field.
    pub diff_conv: f64,
    /// VEL2 wheel speeds are sent in units of this many mm/s.
    pub vel2_divisor: f64,
    /// The model's absolute maximum translational speed, mm/s.
    pub max_vel_mmps: f64,
    /// The model's absolute maximum rotational speed, °/s.
    pub max_rvel_dps: f64,
}

impl RobotParams {
    /// The Pioneer 3-AT (ARIA `ArRobotP3AT`).
    pub const P3AT: RobotParams = RobotParams {
        dist_conv: 0.465,
        angle_conv_rad: 0.001534,
        vel_conv: 1.0,
        diff_conv: 0.0034,
        vel2_divisor: 20.0,
        max_vel_mmps: 1200.0,
        max_rvel_dps: 300.0,
    };
}

impl Default for RobotParams {
    fn default() -> Self {
        Self::P3AT
    }
}

/// Why a packet body is not a standard SIP.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum SipError {
    #[error("packet type {0:#04x} is not a standard SIP (0x32/0x33)")]
    NotSip(u8),
    #[error("SIP too short: {field} needs byte {needed}, packet has {got}")]
    Short {
        field: &'static str,
        needed: usize,
        got: usize,
    },
}

/// One standard SIP, in the robot's raw units.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Sip {
    /// Type 0x33: the robot reports itself moving.
    pub moving: bool,
    /// Encoder x position, 15 bits, wraps at 0x8000 (raw units).
    pub x_raw: u16,
    /// Encoder y position, 15 bits, wraps at 0x8000 (raw units).
    pub y_raw: u16,
    /// Heading in angle units (4096 per turn).
    pub th_raw: i16,
    /// Left wheel velocity (raw units).
    pub left_vel_raw: i16,
    /// Right wheel velocity (raw units).
    pub right_vel_raw: i16,
    /// Battery voltage in tenths of a volt (one byte; saturates at 25.5 V).
    pub battery_dv: u8,
    /// Bit 0 left wheels stalled, bit 8 right wheels stalled; bits 1–7 and 9–15 bumpers.
    pub stall_bumpers: u16,
    /// Heading servo set point (angle units).
    pub control: i16,
    /// Bit 0 motors enabled; others: sonar, e-stop, joystick ...
    pub flags: u16,
    /// Compass heading / 2 (255 when absent).
    pub compass: u8,
    /// Sonar readings updated in this cycle: (sonar number, range raw).
    pub sonars: Vec<(u8, u16)>,
    /// Battery voltage ×10 with more range (newer ARCOS).
    pub battery_x10: Option<u16>,
    /// Rotational velocity in 0.1 °/s (newer ARCOS).
    pub rot_vel_ddps: Option<i16>,
    /// Fault flags (newer ARCOS).
    pub fault_flags: Option<u16>,
}

/// Reads little-endian fields from a SIP body, naming the field on a short packet.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn u8(&mut self, field: &'static str) -> Result<u8, SipError> {
        let v = *self.bytes.get(self.at).ok_or(SipError::Short {
            field,
            needed: self.at + 1,
            got: self.bytes.len(),
        })?;
        self.at += 1;
        Ok(v)
    }

    fn u16(&mut self, field: &'static str) -> Result<u16, SipError> {
        match self.bytes.get(self.at..self.at + 2) {
            Some(&[lo, hi]) => {
                self.at += 2;
                Ok(u16::from_le_bytes([lo, hi]))
            }
            _ => Err(SipError::Short {
                field,
                needed: self.at + 2,
                got: self.bytes.len(),
            }),
        }
    }

    fn i16(&mut self, field: &'static str) -> Result<i16, SipError> {
        self.u16(field).map(|v| v as i16)
    }

    fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.at)
    }
}

impl Sip {
    /// Parses a packet body (type byte first, as [`super::packet::parse`] returns it).
    pub fn parse(body: &[u8]) -> Result<Sip, SipError> {
        let ptype = *body.first().ok_or(SipError::Short {
            field: "type",
            needed: 1,
            got: 0,
        })?;
        let moving = match ptype {
            server::SIP_STOPPED => false,
            server::SIP_MOVING => true,
            other => return Err(SipError::NotSip(other)),
        };
        let mut c = Cursor { bytes: body, at: 1 };
        let x_raw = c.u16("XPOS")? & 0x7FFF;
        let y_raw = c.u16("YPOS")? & 0x7FFF;
        let th_raw = c.i16("THPOS")?;
        let left_vel_raw = c.i16("L VEL")?;
        let right_vel_raw = c.i16("R VEL")?;
        let battery_dv = c.u8("BATTERY")?;
        let stall_bumpers = c.u16("STALL AND BUMPERS")?;
        let control = c.i16("CONTROL")?;
        let flags = c.u16("FLAGS")?;
        let compass = c.u8("COMPASS")?;
        let count = c.u8("SONAR COUNT")?;
        let mut sonars = Vec::with_capacity(usize::from(count));
        for _ in 0..count {
            let number = c.u8("SONAR NUMBER")?;
            let range = c.u16("SONAR RANGE")?;
            sonars.push((number, range));
        }
        // The extended fields exist only on newer ARCOS: read each only when present.
        let mut battery_x10 = None;
        let mut rot_vel_ddps = None;
        let mut fault_flags = None;
        // GRIP_STATE, ANPORT, ANALOG, DIGIN, DIGOUT.
        if c.remaining() >= 5 {
            c.at += 5;
            if c.remaining() >= 2 {
                battery_x10 = Some(c.u16("BATTERYX10")?);
            }
            if c.remaining() >= 1 {
                c.u8("CHARGESTATE")?;
            }
            if c.remaining() >= 2 {
                rot_vel_ddps = Some(c.i16("ROTVEL")?);
            }
            if c.remaining() >= 2 {
                fault_flags = Some(c.u16("FAULTFLAGS")?);
            }
        }
        Ok(Sip {
            moving,
            x_raw,
            y_raw,
            th_raw,
            left_vel_raw,
            right_vel_raw,
            battery_dv,
            stall_bumpers,
            control,
            flags,
            compass,
            sonars,
            battery_x10,
            rot_vel_ddps,
            fault_flags,
        })
    }

    /// The packet body a robot sends for this SIP (the emulator uses this). Extended
    /// fields are written when `battery_x10`, `rot_vel_ddps` or `fault_flags` is set.
    pub fn to_body(&self) -> Vec<u8> {
        let mut b = vec![if self.moving {
            server::SIP_MOVING
        } else {
            server::SIP_STOPPED
        }];
        b.extend_from_slice(&(self.x_raw & 0x7FFF).to_le_bytes());
        b.extend_from_slice(&(self.y_raw & 0x7FFF).to_le_bytes());
        b.extend_from_slice(&self.th_raw.to_le_bytes());
        b.extend_from_slice(&self.left_vel_raw.to_le_bytes());
        b.extend_from_slice(&self.right_vel_raw.to_le_bytes());
        b.push(self.battery_dv);
        b.extend_from_slice(&self.stall_bumpers.to_le_bytes());
        b.extend_from_slice(&self.control.to_le_bytes());
        b.extend_from_slice(&self.flags.to_le_bytes());
        b.push(self.compass);
        b.push(self.sonars.len() as u8);
        for (number, range) in &self.sonars {
            b.push(*number);
            b.extend_from_slice(&range.to_le_bytes());
        }
        if self.battery_x10.is_some() || self.rot_vel_ddps.is_some() || self.fault_flags.is_some() {
            b.extend_from_slice(&[0, 0, 0, 0, 0]);
            b.extend_from_slice(&self.battery_x10.unwrap_or(0).to_le_bytes());
            b.push(0);
            b.extend_from_slice(&self.rot_vel_ddps.unwrap_or(0).to_le_bytes());
            b.extend_from_slice(&self.fault_flags.unwrap_or(0).to_le_bytes());
        }
        b
    }

    /// FLAGS bit 0.
    pub fn motors_enabled(&self) -> bool {
        self.flags & 0x0001 != 0
    }

    pub fn left_stalled(&self) -> bool {
        self.stall_bumpers & 0x0001 != 0
    }

    pub fn right_stalled(&self) -> bool {
        self.stall_bumpers & 0x0100 != 0
    }

    /// Battery voltage, preferring the wider BATTERYX10 field when present.
    pub fn battery_v(&self) -> f64 {
        match self.battery_x10 {
            Some(dv) => f64::from(dv) / 10.0,
            None => f64::from(self.battery_dv) / 10.0,
        }
    }

    /// Wheel velocities (left, right) in m/s.
    pub fn wheel_velocities_mps(&self, params: &RobotParams) -> (f64, f64) {
        (
            f64::from(self.left_vel_raw) * params.vel_conv / 1000.0,
            f64::from(self.right_vel_raw) * params.vel_conv / 1000.0,
        )
    }

    /// Forward speed (m/s) and turn rate (°/s, positive left) as ARIA derives them.
    pub fn body_velocity(&self, params: &RobotParams) -> (f64, f64) {
        let (left, right) = self.wheel_velocities_mps(params);
        let forward_mps = (left + right) / 2.0;
        let turn_rate_dps = match self.rot_vel_ddps {
            Some(ddps) => f64::from(ddps) / 10.0,
            None => ((right - left) * 1000.0 / 2.0 * params.diff_conv).to_degrees(),
        };
        (forward_mps, turn_rate_dps)
    }
}

/// The signed change between two 15-bit positions, taking the shorter way round the wrap.
pub fn wrapped_delta(previous: u16, current: u16) -> i32 {
    let mut d = (i32::from(current) - i32::from(previous)).rem_euclid(POSITION_MODULUS);
    if d >= POSITION_MODULUS / 2 {
        d -= POSITION_MODULUS;
    }
    d
}

/// The robot's odometric pose, unwrapped across the 15-bit encoder wrap-around.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OdometryPose {
    /// Position in the odometry frame (origin: where the controller was reset), metres.
    pub x_m: f64,
    pub y_m: f64,
    /// Heading, radians in (−π, π], counter-clockwise positive.
    pub theta_rad: f64,
}

/// Accumulates SIP positions into a continuous pose: the raw x/y wrap every
/// 0x8000 × 0.465 mm ≈ 15.2 m on a P3-AT, far inside a teaching run's length.
#[derive(Clone, Debug, Default)]
pub struct Odometry {
    last: Option<(u16, u16)>,
    x_units: i64,
    y_units: i64,
    pose: OdometryPose,
}

impl Odometry {
    pub fn new() -> Self {
        Self::default()
    }

    /// Folds in one SIP and returns the updated pose.
    pub fn update(&mut self, sip: &Sip, params: &RobotParams) -> OdometryPose {
        match self.last {
            None => {
                // The first reading is taken as it stands (its sign is unknowable: the
                // controller's positions start at 0 on OPEN and SETO).
                self.x_units = i64::from(sip.x_raw);
                self.y_units = i64::from(sip.y_raw);
            }
            Some((x, y)) => {
                self.x_units += i64::from(wrapped_delta(x, sip.x_raw));
                self.y_units += i64::from(wrapped_delta(y, sip.y_raw));
            }
        }
        self.last = Some((sip.x_raw, sip.y_raw));
        let theta = f64::from(sip.th_raw) * params.angle_conv_rad;
        self.pose = OdometryPose {
            x_m: self.x_units as f64 * params.dist_conv / 1000.0,
            y_m: self.y_units as f64 * params.dist_conv / 1000.0,
            theta_rad: normalize_angle(theta),
        };
        self.pose
    }

    pub fn pose(&self) -> OdometryPose {
        self.pose
    }
}

/// Maps an angle into (−π, π].
pub fn normalize_angle(theta: f64) -> f64 {
    let mut t = theta.rem_euclid(2.0 * PI);
    if t > PI {
        t -= 2.0 * PI;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A SIP body built byte by byte, independent of `to_body`.
    fn hand_built(x: u16, y: u16, th: i16, l: i16, r: i16) -> Vec<u8> {
        let mut b = vec![0x33];
        for v in [x, y, th as u16, l as u16, r as u16] {
            b.push((v & 0xFF) as u8);
            b.push((v >> 8) as u8);
        }
        b.push(124); // BATTERY 12.4 V
        b.extend_from_slice(&[0x01, 0x01]); // both sides stalled
        b.extend_from_slice(&[0x00, 0x00]); // CONTROL
        b.extend_from_slice(&[0x01, 0x00]); // FLAGS: motors enabled
        b.push(255); // COMPASS absent
        b.push(2); // two sonar readings
        b.extend_from_slice(&[3, 0xE8, 0x03, 4, 0x10, 0x27]);
        b
    }

    #[test]
    fn parses_hand_built_sip() {
        let body = hand_built(1000, 0x7FFF, 1024, -150, 250);
        let sip = Sip::parse(&body).unwrap();
        assert!(sip.moving);
        assert_eq!(sip.x_raw, 1000);
        assert_eq!(sip.y_raw, 0x7FFF);
        assert_eq!(sip.th_raw, 1024);
        assert_eq!((sip.left_vel_raw, sip.right_vel_raw), (-150, 250));
        assert!(sip.motors_enabled());
        assert!(sip.left_stalled() && sip.right_stalled());
        assert!((sip.battery_v() - 12.4).abs() < 1e-9);
        assert_eq!(sip.sonars, vec![(3, 1000), (4, 10000)]);
        assert_eq!(sip.battery_x10, None);
        let p = RobotParams::P3AT;
        let (l, r) = sip.wheel_velocities_mps(&p);
        assert!((l + 0.150).abs() < 1e-12 && (r - 0.250).abs() < 1e-12);
        let (v, w) = sip.body_velocity(&p);
        assert!((v - 0.05).abs() < 1e-12);
        // (250 − (−150)) / 2 × 0.0034 rad/s = 0.68 rad/s.
        assert!((w - 0.68f64.to_degrees()).abs() < 1e-9);
        let mut odo = Odometry::new();
        let pose = odo.update(&sip, &p);
        assert!((pose.x_m - 1000.0 * 0.465 / 1000.0).abs() < 1e-12);
        // 1024 units = a quarter turn.
        assert!((pose.theta_rad - 1024.0 * 0.001534).abs() < 1e-12);
    }

    #[test]
    fn position_high_bit_is_masked() {
        let body = hand_built(0xFFFF, 0x8001, 0, 0, 0);
        let sip = Sip::parse(&body).unwrap();
        assert_eq!(sip.x_raw, 0x7FFF);
        assert_eq!(sip.y_raw, 0x0001);
    }

    #[test]
    fn odometry_unwraps_15_bit_positions() {
        let p = RobotParams::P3AT;
        let mut odo = Odometry::new();
        // Driving forward through the wrap: 32760 → 5 is +13 units, not −32755.
        odo.update(&Sip::parse(&hand_built(32_760, 10, 0, 0, 0)).unwrap(), &p);
        let pose = odo
            .update(&Sip::parse(&hand_built(5, 10, 0, 0, 0)).unwrap(), &p)
            .x_m;
        assert!((pose - (32_773.0 * 0.465 / 1000.0)).abs() < 1e-9, "{pose}");
        // Backwards through zero on y: 10 → 32760 is −18 units.
        let pose = odo.update(&Sip::parse(&hand_built(5, 32_760, 0, 0, 0)).unwrap(), &p);
        assert!(
            (pose.y_m - (-8.0 * 0.465 / 1000.0)).abs() < 1e-9,
            "{}",
            pose.y_m
        );
        assert_eq!(wrapped_delta(0x7FFF, 0), 1);
        assert_eq!(wrapped_delta(0, 0x7FFF), -1);
        assert_eq!(wrapped_delta(100, 200), 100);
    }

    #[test]
    fn heading_is_normalised() {
        let p = RobotParams::P3AT;
        let mut odo = Odometry::new();
        // 3000 units ≈ 4.6 rad → ≈ −1.68 rad.
        let pose = odo.update(&Sip::parse(&hand_built(0, 0, 3000, 0, 0)).unwrap(), &p);
        assert!((pose.theta_rad - (3000.0 * 0.001534 - 2.0 * PI)).abs() < 1e-9);
    }

    #[test]
    fn extended_fields_round_trip() {
        let sip = Sip {
            moving: false,
            x_raw: 7,
            y_raw: 8,
            th_raw: -9,
            battery_dv: 130,
            battery_x10: Some(131),
            rot_vel_ddps: Some(-40),
            fault_flags: Some(0),
            sonars: vec![(1, 2)],
            ..Sip::default()
        };
        let body = sip.to_body();
        assert_eq!(Sip::parse(&body).unwrap(), sip);
        let (_, w) = Sip::parse(&body).unwrap().body_velocity(&RobotParams::P3AT);
        assert!((w + 4.0).abs() < 1e-12);
        assert!((Sip::parse(&body).unwrap().battery_v() - 13.1).abs() < 1e-9);
    }

    #[test]
    fn rejects_short_and_foreign_packets() {
        let body = hand_built(1, 2, 3, 4, 5);
        for cut in 0..body.len() - 6 {
            // Cutting inside the mandatory fields or the announced sonar readings fails.
            assert!(Sip::parse(&body[..cut]).is_err(), "cut {cut}");
        }
        assert!(matches!(
            Sip::parse(&body[..body.len() - 1]),
            Err(SipError::Short {
                field: "SONAR RANGE",
                ..
            })
        ));
        let mut config = body.clone();
        config[0] = 0x20;
        assert_eq!(Sip::parse(&config), Err(SipError::NotSip(0x20)));
        assert!(Sip::parse(&[]).is_err());
    }
}
