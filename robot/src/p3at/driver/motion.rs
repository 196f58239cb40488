//! Velocities as protocol commands: VEL (mm/s) and RVEL (°/s), or VEL2 (wheel speeds in
//! units of Vel2Divisor), rounded and clamped to what the arguments can carry.

use qualnav::drive::Velocity;

use super::MotionMode;
use crate::p3at::packet::{ClientCommand, command};
use crate::p3at::sip::RobotParams;

pub(super) fn mmps(speed_mps: f64) -> i16 {
    (speed_mps * 1000.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

pub(super) fn dps(rate_dps: f64) -> i16 {
    rate_dps
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The packets that command `velocity` in the chosen mode.
pub fn motion_commands(
    velocity: Velocity,
    mode: MotionMode,
    params: &RobotParams,
) -> Vec<ClientCommand> {
    match mode {
        MotionMode::VelRvel => vec![
            ClientCommand::int(command::VEL, mmps(velocity.forward_mps)),
            ClientCommand::int(command::RVEL, dps(velocity.turn_rate_dps)),
        ],
        MotionMode::Vel2 => {
            // ω = (r − l)/2 · DiffConvFactor  ⇒  r − l = 2ω / DiffConvFactor.
            let half_diff_mmps = velocity.turn_rate_dps.to_radians() / params.diff_conv;
            let v_mmps = velocity.forward_mps * 1000.0;
            let wheel = |mmps: f64| (mmps / params.vel2_divisor).round().clamp(-127.0, 127.0) as i8;
            vec![ClientCommand::vel2(
                wheel(v_mmps - half_diff_mmps),
                wheel(v_mmps + half_diff_mmps),
            )]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vel_rvel_round_to_protocol_units() {
        let cmds = motion_commands(
            Velocity {
                forward_mps: -0.2,
                turn_rate_dps: 4.0,
            },
            MotionMode::VelRvel,
            &RobotParams::P3AT,
        );
        assert_eq!(
            cmds,
            vec![
                ClientCommand::int(command::VEL, -200),
                ClientCommand::int(command::RVEL, 4)
            ]
        );
    }

    #[test]
    fn vel2_splits_turn_into_wheel_speeds() {
        // 0.2 m/s straight: both wheels 200/20 = 10.
        let cmds = motion_commands(
            Velocity {
                forward_mps: 0.2,
                turn_rate_dps: 0.0,
            },
            MotionMode::Vel2,
            &RobotParams::P3AT,
        );
        assert_eq!(cmds, vec![ClientCommand::vel2(10, 10)]);
        // Turning left on the spot: right wheel forward, left backward.
        let cmds = motion_commands(
            Velocity {
                forward_mps: 0.0,
                turn_rate_dps: 20.0,
            },
            MotionMode::Vel2,
            &RobotParams::P3AT,
        );
        // 20°/s = 0.349 rad/s; /0.0034 = 102.7 mm/s per side → ±5 units.
        assert_eq!(cmds, vec![ClientCommand::vel2(-5, 5)]);
    }
}
