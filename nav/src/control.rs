//! The qualitative control rule of §II-D: per feature, compare the x-coordinate in the
//! current image (`u_t`) with the one in the milestone image (`u_d`), both relative to
//! the image centre (the crude principal-point estimate of the paper), positive to the
//! right; each feature votes left, right or not at all; the majority decides; the base
//! gets a bang-bang command (constant forward speed, constant turn rate or none).
//!
//! A proportional variant (turn rate from how far the constraints of §II-A are
//! violated, the extension the paper mentions but did not need) is available through
//! [`Steering::Proportional`]; it is never the default.

use serde::{Deserialize, Serialize};

use crate::drive::Velocity;

/// One feature's vote (§II-D).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Vote {
    /// Turn left: the feature violates a constraint to the left.
    Left,
    /// Turn right: the feature violates a constraint to the right.
    Right,
    /// The feature satisfies both constraints, or lies in the dead zone: no evidence.
    None,
}

/// The decision of the vote (§II-D, the N_R vs N_L rule).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Turn {
    /// More features vote left (N_L > N_R).
    Left,
    /// More features vote right (N_R > N_L).
    Right,
    /// A tie, or no votes.
    Straight,
}

/// The rule of §II-D for one feature.
///
/// `u_current` (u_t) and `u_milestone` (u_d) are x-coordinates in pixels relative to the
/// image centre, positive to the right. A feature whose current coordinate lies within
/// `dead_zone_px` of the centre (`|u_t| < dead_zone_px`) casts no vote: the principal
/// point is only estimated as the image centre, so such evidence is unreliable (the
/// paper uses 5 px).
///
/// In order: `u_t > 0, u_d < 0` → Right (Constraint 2 violated, Observation 3);
/// `u_t < 0, u_d > 0` → Left; `u_t > 0, u_t > u_d` → Right (Constraint 1 violated,
/// Observation 2); `u_t < 0, u_t < u_d` → Left; otherwise None.
pub fn vote(u_current: f32, u_milestone: f32, dead_zone_px: f32) -> Vote {
    let (u_t, u_d) = (u_current, u_milestone);
    // NaN coordinates carry no evidence; `abs() < dz` is false for NaN, so check first.
    if u_t.is_nan() || u_d.is_nan() || u_t.abs() < dead_zone_px {
        return Vote::None;
    }
    if u_t > 0.0 && u_d < 0.0 {
        Vote::Right
    } else if u_t < 0.0 && u_d > 0.0 {
        Vote::Left
    } else if u_t > 0.0 && u_t > u_d {
        Vote::Right
    } else if u_t < 0.0 && u_t < u_d {
        Vote::Left
    } else {
        Vote::None
    }
}

/// The counts N_L and N_R of a set of votes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct VoteCount {
    /// N_L: features voting to turn left.
    pub n_left: usize,
    /// N_R: features voting to turn right.
    pub n_right: usize,
}

impl VoteCount {
    /// Counts votes; `Vote::None` is ignored, as in the paper.
    pub fn tally(votes: impl IntoIterator<Item = Vote>) -> Self {
        let mut count = Self::default();
        for v in votes {
            match v {
                Vote::Left => count.n_left += 1,
                Vote::Right => count.n_right += 1,
                Vote::None => {}
            }
        }
        count
    }

    /// `N_R − N_L > 0` → Right, `N_L − N_R > 0` → Left, else (ties included) Straight.
    pub fn turn(&self) -> Turn {
        match self.n_right.cmp(&self.n_left) {
            std::cmp::Ordering::Greater => Turn::Right,
            std::cmp::Ordering::Less => Turn::Left,
            std::cmp::Ordering::Equal => Turn::Straight,
        }
    }
}

/// The decision rule of §II-D: `N_R − N_L > 0` → Right, `N_L − N_R > 0` → Left, else
/// Straight (a tie, or no votes at all).
pub fn decide(votes: impl IntoIterator<Item = Vote>) -> Turn {
    VoteCount::tally(votes).turn()
}

/// The normalized coordinate of the paper's eq. (1), used to plot the decision (Fig. 8):
/// `y = 1 + u_t/|u_d|` if `u_d < 0`, `y = u_t/|u_d|` if `u_d > 0`. Values in `[0, 1]`
/// mean "do not turn", `y > 1` "turn right", `y < 0` "turn left" (dead zone aside).
///
/// Eq. (1) is undefined for `u_d = 0`; there the limit is returned: +∞ for `u_t > 0`,
/// −∞ for `u_t < 0` and 0.5 (the middle of the no-turn band) for `u_t = 0`.
pub fn normalized(u_current: f32, u_milestone: f32) -> f32 {
    let (u_t, u_d) = (u_current, u_milestone);
    if u_d < 0.0 {
        1.0 + u_t / u_d.abs()
    } else if u_d > 0.0 {
        u_t / u_d
    } else if u_t > 0.0 {
        f32::INFINITY
    } else if u_t < 0.0 {
        f32::NEG_INFINITY
    } else {
        0.5
    }
}

/// How far a feature violates the constraints of §II-A in the direction it votes, in
/// pixels: for a Right vote the distance of `u_t` beyond `max(u_d, 0)`, for a Left vote
/// the distance below `min(u_d, 0)`; zero for no vote.
pub fn violation_px(u_current: f32, u_milestone: f32, vote: Vote) -> f32 {
    match vote {
        Vote::Right => (u_current - u_milestone.max(0.0)).max(0.0),
        Vote::Left => (u_milestone.min(0.0) - u_current).max(0.0),
        Vote::None => 0.0,
    }
}

/// How the turn decision becomes a turn rate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Steering {
    /// The paper's bang-bang control: a constant turn rate left or right, or none.
    BangBang,
    /// Turn rate proportional to the median violation (px) of the features voting for
    /// the winning side, capped at the configured turn rate. Not in the paper.
    Proportional {
        /// Turn rate per pixel of median violation, degrees per second per pixel.
        gain_dps_per_px: f64,
    },
}

/// The command configuration (§II-D, §V: replay speeds).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Votes from features with `|u_t|` below this many pixels are ignored (paper: 5 px).
    pub dead_zone_px: f32,
    /// Constant forward speed while driving, m/s (paper, indoor replay: 40 mm/s).
    pub forward_speed_mps: f64,
    /// Constant turn rate when turning, deg/s (paper, indoor replay: 3°/s); the cap
    /// of the proportional variant.
    pub turn_rate_dps: f64,
    /// Bang-bang (paper, default) or proportional.
    pub steering: Steering,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            dead_zone_px: 5.0,
            forward_speed_mps: 0.04,
            turn_rate_dps: 3.0,
            steering: Steering::BangBang,
        }
    }
}

/// What the navigator tells the base, qualitatively.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Command {
    /// Drive forward without turning.
    Straight,
    /// Drive forward turning left.
    Left,
    /// Drive forward turning right.
    Right,
    /// Stand still (occluded, finished, lost).
    Stop,
}

impl Command {
    /// The command for a turn decision while driving.
    pub fn from_turn(turn: Turn) -> Self {
        match turn {
            Turn::Left => Command::Left,
            Turn::Right => Command::Right,
            Turn::Straight => Command::Straight,
        }
    }

    /// Lower-case name, as written to decision logs.
    pub fn as_str(&self) -> &'static str {
        match self {
            Command::Straight => "straight",
            Command::Left => "left",
            Command::Right => "right",
            Command::Stop => "stop",
        }
    }
}

impl std::fmt::Display for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl ControlConfig {
    /// The velocity for a command. `median_violation_px` (of the features voting for the
    /// winning side) is used only by [`Steering::Proportional`].
    pub fn velocity(&self, command: Command, median_violation_px: f32) -> Velocity {
        let rate = match self.steering {
            Steering::BangBang => self.turn_rate_dps,
            Steering::Proportional { gain_dps_per_px } => {
                (gain_dps_per_px * f64::from(median_violation_px)).clamp(0.0, self.turn_rate_dps)
            }
        };
        // Positive turn rate turns left (counter-clockwise), as ARIA's RVEL.
        match command {
            Command::Stop => Velocity::STOP,
            Command::Straight => Velocity {
                forward_mps: self.forward_speed_mps,
                turn_rate_dps: 0.0,
            },
            Command::Left => Velocity {
                forward_mps: self.forward_speed_mps,
                turn_rate_dps: rate,
            },
            Command::Right => Velocity {
                forward_mps: self.forward_speed_mps,
                turn_rate_dps: -rate,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DZ: f32 = 5.0;

    #[test]
    fn every_branch_of_the_rule() {
        // u_t > 0, u_d < 0: switched sides to the right → Right.
        assert_eq!(vote(10.0, -20.0, DZ), Vote::Right);
        // u_t < 0, u_d > 0 → Left.
        assert_eq!(vote(-10.0, 20.0, DZ), Vote::Left);
        // u_t > 0 beyond u_d > 0 → Right.
        assert_eq!(vote(30.0, 20.0, DZ), Vote::Right);
        // u_t < 0 beyond u_d < 0 → Left.
        assert_eq!(vote(-30.0, -20.0, DZ), Vote::Left);
        // Between the centre and the milestone coordinate: both constraints hold.
        assert_eq!(vote(10.0, 20.0, DZ), Vote::None);
        assert_eq!(vote(-10.0, -20.0, DZ), Vote::None);
        // Exactly at the milestone coordinate: Constraint 1 is strict, no vote.
        assert_eq!(vote(20.0, 20.0, DZ), Vote::None);
        assert_eq!(vote(-20.0, -20.0, DZ), Vote::None);
        // Milestone on the centre line: any side is a violation of Constraint 1.
        assert_eq!(vote(10.0, 0.0, DZ), Vote::Right);
        assert_eq!(vote(-10.0, 0.0, DZ), Vote::Left);
    }

    #[test]
    fn dead_zone_silences_features_near_the_centre() {
        // Would be Right (crossed over) but |u_t| < 5 px.
        assert_eq!(vote(4.9, -20.0, DZ), Vote::None);
        assert_eq!(vote(-4.9, 20.0, DZ), Vote::None);
        // At the edge of the dead zone it votes.
        assert_eq!(vote(5.0, -20.0, DZ), Vote::Right);
        assert_eq!(vote(-5.0, 20.0, DZ), Vote::Left);
        // Without a dead zone even tiny coordinates vote.
        assert_eq!(vote(0.5, -20.0, 0.0), Vote::Right);
        assert_eq!(vote(0.0, -20.0, 0.0), Vote::None);
        assert_eq!(vote(f32::NAN, 20.0, DZ), Vote::None);
    }

    #[test]
    fn decision_majority_and_ties() {
        use Vote::*;
        assert_eq!(decide([Right, Right, Left, None]), Turn::Right);
        assert_eq!(decide([Left, Left, Right, None, None]), Turn::Left);
        assert_eq!(decide([Left, Right]), Turn::Straight);
        assert_eq!(decide([None, None]), Turn::Straight);
        assert_eq!(decide(std::iter::empty()), Turn::Straight);
        let count = VoteCount::tally([Left, Right, Right, None]);
        assert_eq!((count.n_left, count.n_right), (1, 2));
    }

    #[test]
    fn normalized_coordinate_of_eq_1() {
        // u_d > 0: y = u_t/|u_d|; 0 at the centre, 1 at the milestone.
        assert_eq!(normalized(0.0, 20.0), 0.0);
        assert_eq!(normalized(20.0, 20.0), 1.0);
        assert_eq!(normalized(10.0, 20.0), 0.5);
        assert!(normalized(30.0, 20.0) > 1.0);
        assert!(normalized(-10.0, 20.0) < 0.0);
        // u_d < 0: y = 1 + u_t/|u_d|; 0 at the milestone, 1 at the centre.
        assert_eq!(normalized(-20.0, -20.0), 0.0);
        assert_eq!(normalized(0.0, -20.0), 1.0);
        assert!(normalized(10.0, -20.0) > 1.0);
        assert!(normalized(-30.0, -20.0) < 0.0);
        // Undefined at u_d = 0: the limits.
        assert_eq!(normalized(1.0, 0.0), f32::INFINITY);
        assert_eq!(normalized(-1.0, 0.0), f32::NEG_INFINITY);
        assert_eq!(normalized(0.0, 0.0), 0.5);
    }

    #[test]
    fn normalized_agrees_with_the_vote_outside_the_dead_zone() {
        let us = [-150.0, -60.0, -20.0, -6.0, 6.0, 20.0, 60.0, 150.0];
        for &u_t in &us {
            for &u_d in &us {
                let y = normalized(u_t, u_d);
                let expected = if y > 1.0 {
                    Vote::Right
                } else if y < 0.0 {
                    Vote::Left
                } else {
                    Vote::None
                };
                assert_eq!(vote(u_t, u_d, DZ), expected, "u_t={u_t} u_d={u_d} y={y}");
            }
        }
    }

    /// §II-B, Fig. 2: correct heading, deviated laterally to the left of the path (the
    /// milestone B is ahead and to the right). A pinhole camera (focal length f) at the
    /// lateral offset sees every point shifted to the right in the image, more so for
    /// near points; the features that violate a constraint all say "turn right".
    #[test]
    fn worked_case_lateral_deviation() {
        let f = 277.0_f32;
        // Scene points (x lateral, z forward) in the path frame; milestone at (0, 0).
        let points = [
            (-2.0, 3.0),
            (-0.4, 5.0),
            (0.3, 4.0),
            (1.5, 2.5),
            (-1.0, 8.0),
        ];
        let project = |(x, z): (f32, f32), cam_x: f32, cam_z: f32| f * (x - cam_x) / (z - cam_z);
        // Current camera: 1 m before the milestone, 0.3 m to its left (x < 0).
        let votes: Vec<Vote> = points
            .iter()
            .map(|&p| vote(project(p, -0.3, -1.0), project(p, 0.0, 0.0), DZ))
            .collect();
        assert!(votes.contains(&Vote::Right));
        assert!(!votes.contains(&Vote::Left), "{votes:?}");
        assert_eq!(decide(votes), Turn::Right);
    }

    /// §II-C, Fig. 3: on the path but the heading rotated to the left by α: every point
    /// appears further right in the image; again the verdict is "turn right", consistent
    /// with the lateral case.
    #[test]
    fn worked_case_angular_deviation() {
        let f = 277.0_f32;
        let points = [
            (-2.0, 3.0),
            (-0.4, 5.0),
            (0.3, 4.0),
            (1.5, 2.5),
            (-1.0, 8.0),
        ];
        let alpha = 5.0_f32.to_radians(); // heading rotated counter-clockwise (left)
        let milestone_u = |(x, z): (f32, f32)| f * x / z;
        let current_u = |(x, z): (f32, f32)| {
            // Camera 1 m before the milestone, yawed left by alpha: rotate the point
            // into the camera frame (x right, z forward).
            let (xr, zr) = (x, z + 1.0);
            let xc = xr * alpha.cos() + zr * alpha.sin();
            let zc = -xr * alpha.sin() + zr * alpha.cos();
            f * xc / zc
        };
        let votes: Vec<Vote> = points
            .iter()
            .map(|&p| vote(current_u(p), milestone_u(p), DZ))
            .collect();
        assert!(votes.contains(&Vote::Right));
        assert!(!votes.contains(&Vote::Left), "{votes:?}");
        assert_eq!(decide(votes), Turn::Right);
    }

    #[test]
    fn bang_bang_velocities_follow_the_configuration() {
        let config = ControlConfig::default();
        assert_eq!(config.steering, Steering::BangBang);
        assert_eq!(config.velocity(Command::Stop, 0.0), Velocity::STOP);
        let straight = config.velocity(Command::Straight, 0.0);
        assert_eq!((straight.forward_mps, straight.turn_rate_dps), (0.04, 0.0));
        // The violation does not matter for bang-bang.
        assert_eq!(config.velocity(Command::Left, 0.1).turn_rate_dps, 3.0);
        assert_eq!(config.velocity(Command::Left, 40.0).turn_rate_dps, 3.0);
        assert_eq!(config.velocity(Command::Right, 40.0).turn_rate_dps, -3.0);
        let fast = ControlConfig {
            forward_speed_mps: 0.35,
            turn_rate_dps: 4.0,
            ..ControlConfig::default()
        };
        let v = fast.velocity(Command::Right, 1.0);
        assert_eq!((v.forward_mps, v.turn_rate_dps), (0.35, -4.0));
    }

    #[test]
    fn proportional_variant_scales_and_caps() {
        let config = ControlConfig {
            steering: Steering::Proportional {
                gain_dps_per_px: 0.5,
            },
            ..ControlConfig::default()
        };
        assert_eq!(config.velocity(Command::Left, 2.0).turn_rate_dps, 1.0);
        assert_eq!(config.velocity(Command::Right, 2.0).turn_rate_dps, -1.0);
        // Capped at the configured rate.
        assert_eq!(config.velocity(Command::Left, 100.0).turn_rate_dps, 3.0);
        assert_eq!(violation_px(30.0, 20.0, Vote::Right), 10.0);
        assert_eq!(violation_px(10.0, -20.0, Vote::Right), 10.0);
        assert_eq!(violation_px(-30.0, -20.0, Vote::Left), 10.0);
        assert_eq!(violation_px(-10.0, 20.0, Vote::Left), 10.0);
        assert_eq!(violation_px(-10.0, 20.0, Vote::None), 0.0);
    }
}
