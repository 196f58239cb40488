//! The teach and replay loops: the one place where a body (the traits of [`drive`]) and
//! the navigator ([`Teacher`], [`Replayer`]) meet. They live apart from the seam so that
//! the seam's types depend on nothing of the navigator (ARCHITECTURE.md, "The seam").
//!
//! [`drive`]: crate::drive

use std::ops::ControlFlow;

use thiserror::Error;

use crate::drive::{Base, BodyError, Camera, Frame};
use crate::replay::{Decision, ReplayError, ReplayState, Replayer};
use crate::route::Route;
use crate::teach::{TeachError, TeachStep, Teacher};

/// Why a teach or replay loop ended early.
#[derive(Debug, Error)]
pub enum DriveError {
    /// The camera reported an error.
    #[error("camera failed: {0}")]
    Camera(#[source] BodyError),
    /// The base reported an error.
    #[error("base failed: {0}")]
    Base(#[source] BodyError),
    /// The teacher refused a frame or could not make a route.
    #[error(transparent)]
    Teach(#[from] TeachError),
    /// The replayer refused a frame.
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
    /// Why it ended.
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
