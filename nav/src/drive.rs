//! The hardware seam: what the navigator needs from a body.
//!
//! A [`Camera`] delivers timestamped gray frames, a [`Base`] takes velocity commands, a
//! [`Clock`] tells time. The simulator (`qualnav-sim`) and the real Pioneer 3-AT
//! (`qualnav-robot`) implement these traits; nothing else differs between them.

use crate::image::GrayImage;

/// Errors a body reports through the seam. Implementations box their own error types.
pub type BodyError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// One camera frame with the time it was exposed, in seconds on the body's [`Clock`].
#[derive(Clone, Debug)]
pub struct Frame {
    pub time_s: f64,
    pub image: GrayImage,
}

/// A velocity command for a mobile base, like the Pioneer's VEL/RVEL interface.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Velocity {
    /// Forward speed, metres per second (negative drives backwards).
    pub forward_mps: f64,
    /// Turn rate, degrees per second; positive turns left (counter-clockwise seen from
    /// above), as ARIA's RVEL does.
    pub turn_rate_dps: f64,
}

impl Velocity {
    pub const STOP: Velocity = Velocity {
        forward_mps: 0.0,
        turn_rate_dps: 0.0,
    };
}

/// A source of timestamped frames.
pub trait Camera {
    /// The next frame, blocking until it is available; `Ok(None)` when the stream ends
    /// (a recorded sequence ran out). A simulated camera advances the simulation to its
    /// next exposure time here.
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError>;
}

/// A mobile base that takes velocity commands.
pub trait Base {
    /// Commands a forward speed and turn rate, held until the next command.
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError>;
    /// Brings the base to a stop (zero velocity).
    fn stop(&mut self) -> Result<(), BodyError> {
        self.command(Velocity::STOP)
    }
}

/// The body's time, in seconds. The simulator's clock is simulated time; wall-clock time
/// never enters a simulation.
pub trait Clock {
    fn now_s(&self) -> f64;
}

// --- The loops: the one place where a body and the navigator meet. ---

use std::ops::ControlFlow;

use thiserror::Error;

use crate::replay::{Decision, ReplayError, ReplayState, Replayer};
use crate::route::Route;
use crate::teach::{TeachError, TeachStep, Teacher};

/// Why a teach or replay loop ended early.
#[derive(Debug, Error)]
pub enum DriveError {
    #[error("camera failed: {0}")]
    Camera(#[source] BodyError),
    #[error("base failed: {0}")]
    Base(#[source] BodyError),
    #[error(transparent)]
    Teach(#[from] TeachError),
    #[error(transparent)]
    Replay(#[from] ReplayError),
}

/// How a replay run ended (errors aside).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReplayEnd {
    /// The last milestone was reached.
    Finished,
    /// The replayer gave up (occluded or featureless for too long); the base is stopped.
    Lost,
    /// The camera ran out of frames before the route was finished.
    StreamEnded,
    /// The `on_decision` callback asked to stop.
    Aborted,
}

/// The result of [`replay_loop`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReplayOutcome {
    pub end: ReplayEnd,
    /// Frames processed.
    pub frames: u64,
    /// The segment being followed at the end.
    pub segment: usize,
    /// Segments in the route.
    pub segments: usize,
    /// Milestones reached.
    pub milestones: usize,
}

/// Teaching (§IV-A): feeds every camera frame to the teacher until the camera's stream
/// ends or `on_frame` breaks, then returns the route. The body is driven by someone else
/// (a person, or a scripted path in the simulator); this loop only watches.
pub fn teach_loop(
    camera: &mut dyn Camera,
    mut teacher: Teacher,
    mut on_frame: impl FnMut(&Frame, &TeachStep) -> ControlFlow<()>,
) -> Result<Route, DriveError> {
    while let Some(frame) = camera.next_frame().map_err(DriveError::Camera)? {
        let step = teacher.step(&frame)?;
        if on_frame(&frame, &step).is_break() {
            break;
        }
    }
    Ok(teacher.finish()?)
}

/// Replay (§IV-B): each frame goes to the replayer, its command to the base, then the
/// frame and decision to `on_decision` (logging, display; `Break` aborts). The base is
/// commanded to stop when the route is finished, when the replayer is lost, when the
/// stream ends, on abort, and on any error — a real robot never keeps its last command.
pub fn replay_loop(
    camera: &mut dyn Camera,
    base: &mut dyn Base,
    replayer: &mut Replayer,
    mut on_decision: impl FnMut(&Frame, &Decision) -> ControlFlow<()>,
) -> Result<ReplayOutcome, DriveError> {
    let mut frames = 0u64;
    let mut milestones = 0usize;
    let result = (|| -> Result<ReplayEnd, DriveError> {
        loop {
            let Some(frame) = camera.next_frame().map_err(DriveError::Camera)? else {
                return Ok(ReplayEnd::StreamEnded);
            };
            let decision = replayer.step(&frame)?;
            frames += 1;
            milestones += usize::from(decision.milestone.is_some());
            base.command(decision.velocity).map_err(DriveError::Base)?;
            let flow = on_decision(&frame, &decision);
            match decision.state {
                ReplayState::Finished => return Ok(ReplayEnd::Finished),
                ReplayState::Lost => return Ok(ReplayEnd::Lost),
                ReplayState::Driving | ReplayState::OccludedStopped => {}
            }
            if flow.is_break() {
                return Ok(ReplayEnd::Aborted);
            }
        }
    })();
    // Stop whatever happened; an error from the stop itself is reported only when the
    // run had not already failed (the first failure is the one to explain).
    let stopped = base.stop().map_err(DriveError::Base);
    let end = result?;
    stopped?;
    Ok(ReplayOutcome {
        end,
        frames,
        segment: replayer.segment(),
        segments: replayer.route().segments.len(),
        milestones,
    })
}
