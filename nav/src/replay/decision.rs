//! What a replay step decided, and why: the [`Decision`] and its parts, and how the
//! replayer's state makes one (the voting of §II-D over the tracked features).

use serde::{Deserialize, Serialize};

use super::{Replayer, median};
use crate::control::{self, Command, Turn, Vote, VoteCount, normalized, violation_px};
use crate::drive::Velocity;
use crate::klt::Point;

/// The replayer's state after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ReplayState {
    /// Following the route.
    Driving,
    /// Too many features lost (an occluder, §III-B): stopped, re-acquiring.
    OccludedStopped,
    /// The last milestone was reached.
    Finished,
    /// Stopped too long without re-acquiring: lost for good; the robot stays stopped.
    Lost,
}

impl ReplayState {
    /// A short lower-case name (`driving`, ...), as written to decision logs.
    pub const fn as_str(&self) -> &'static str {
        match self {
            ReplayState::Driving => "driving",
            ReplayState::OccludedStopped => "occluded_stopped",
            ReplayState::Finished => "finished",
            ReplayState::Lost => "lost",
        }
    }

    /// Finished or lost: further frames change nothing.
    pub fn is_terminal(&self) -> bool {
        matches!(self, ReplayState::Finished | ReplayState::Lost)
    }
}

/// One feature's part in a decision.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureDecision {
    /// Index of the feature among the segment's stored features.
    pub index: usize,
    /// Position in the current frame, pixels.
    pub current: Point,
    /// Position in the milestone image, pixels.
    pub milestone: Point,
    /// u_t: current x relative to the image centre, pixels, positive right.
    pub u_current: f32,
    /// u_d: milestone x relative to the image centre.
    pub u_milestone: f32,
    /// The feature's vote (§II-D).
    pub vote: Vote,
    /// The normalized coordinate y of eq. (1).
    pub normalized: f32,
}

/// A milestone reached in this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MilestoneEvent {
    /// The segment whose milestone was reached.
    pub segment: usize,
    /// Frame index at which the rise was confirmed (this step).
    pub detected_frame: u64,
    /// Frame index of the MSE minimum: where the milestone was.
    pub minimum_frame: u64,
}

/// Everything one replay step decided, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Index of the frame in the replay run (0 = first).
    pub frame_index: u64,
    /// The frame's time, seconds.
    pub time_s: f64,
    /// The segment being followed after this step.
    pub segment: usize,
    /// The replayer's state after this step.
    pub state: ReplayState,
    /// The qualitative command (§II-D), `Stop` unless driving.
    pub command: Command,
    /// The velocity to send to the base.
    pub velocity: Velocity,
    /// The vote's outcome (Straight when nothing voted or when stopped).
    pub turn: Turn,
    /// N_L and N_R.
    pub votes: VoteCount,
    /// Each tracked feature: coordinates, vote, normalized y.
    pub features: Vec<FeatureDecision>,
    /// Mean squared error of the x-coordinates against the milestone, px²; `None` with
    /// no tracked features.
    pub mse_px2: Option<f32>,
    /// Features of the current segment tracked in this frame.
    pub tracked: usize,
    /// Features stored for the current segment.
    pub stored: usize,
    /// The stored features were (re-)acquired from their patches in this frame.
    pub acquired: bool,
    /// A milestone reached in this step (the segment index then already moved on).
    pub milestone: Option<MilestoneEvent>,
    /// The segment's heading-free error level (see the module docs), px²; `None` before
    /// its first tracked frame.
    pub level_px2: Option<f64>,
    /// The level's running minimum in this segment, px².
    pub level_min_px2: Option<f64>,
    /// How far the level must rise above its minimum to mark the milestone, px².
    pub rise_margin_px2: Option<f64>,
}

impl Replayer {
    /// The decision of the step on frame `frame_index` at `time_s`, from the state the
    /// step left.
    pub(super) fn decision(
        &self,
        frame_index: u64,
        time_s: f64,
        acquired: bool,
        milestone: Option<MilestoneEvent>,
    ) -> Decision {
        let seg = &self.route.segments[self.segment];
        let (level_px2, level_min_px2, rise_margin_px2) = self.milestone.report();
        let dz = self.config.control.dead_zone_px;
        let features: Vec<FeatureDecision> = self
            .active
            .iter()
            .map(|a| {
                let m = seg.features[a.index].milestone;
                let u_t = a.current.x - self.center_x;
                let u_d = m.x - self.center_x;
                FeatureDecision {
                    index: a.index,
                    current: a.current,
                    milestone: m,
                    u_current: u_t,
                    u_milestone: u_d,
                    vote: control::vote(u_t, u_d, dz),
                    normalized: normalized(u_t, u_d),
                }
            })
            .collect();
        let mse_px2 = (!features.is_empty()).then(|| {
            let sum: f64 = features
                .iter()
                .map(|f| f64::from(f.u_current - f.u_milestone).powi(2))
                .sum();
            (sum / features.len() as f64) as f32
        });
        let state = self.phase.public();
        let driving = state == ReplayState::Driving;
        let votes = if driving {
            VoteCount::tally(features.iter().map(|f| f.vote))
        } else {
            VoteCount::default()
        };
        let turn = votes.turn();
        let command = if driving {
            Command::from_turn(turn)
        } else {
            Command::Stop
        };
        let winning = match turn {
            Turn::Left => Vote::Left,
            Turn::Right => Vote::Right,
            Turn::Straight => Vote::None,
        };
        let mut violations: Vec<f32> = features
            .iter()
            .filter(|f| f.vote == winning && winning != Vote::None)
            .map(|f| violation_px(f.u_current, f.u_milestone, f.vote))
            .collect();
        let mut velocity = self
            .config
            .control
            .velocity(command, median(&mut violations));
        if self.segment >= self.approach_from {
            velocity.forward_mps *= self.config.final_approach_speed_fraction;
        }
        Decision {
            frame_index,
            time_s,
            segment: self.segment,
            state,
            command,
            velocity,
            turn,
            votes,
            features,
            mse_px2,
            tracked: self.active.len(),
            stored: seg.features.len(),
            acquired,
            milestone,
            level_px2,
            level_min_px2,
            rise_margin_px2,
        }
    }
}
