//! Teaching and replaying on the real robot: the nav loops (`teach_loop`, `replay_loop`,
//! §IV-A/§IV-B) wired to the P3-AT, a camera behind the [`TimedCamera`] watchdog, a stop
//! signal, and the safety sequence at the end of every run.
//!
//! The CLI calls these with the keyboard as the teaching operator; the tests call them
//! with a scripted operator and the emulated robot, so both run the same code.

use std::ops::ControlFlow;

use log::{info, warn};
use qualnav::drive::{BodyError, Camera, Frame};
use qualnav::replay::{Decision, Replayer};
use qualnav::route::Route;
use qualnav::run::{DriveError, ReplayEnd, ReplayOutcome, replay_loop, teach_loop};
use qualnav::teach::{TeachStep, Teacher};
use thiserror::Error;

use crate::camera::{FrameSaver, RecordedError};
use crate::p3at::{P3at, P3atError, RobotStatus};
use crate::safety::StopSignal;

#[derive(Debug, Error)]
pub enum RunError {
    #[error(transparent)]
    Drive(#[from] DriveError),
    #[error("saving frames: {0}")]
    Save(#[from] RecordedError),
    #[error("the teaching operator failed: {0}")]
    Operator(String),
    #[error("closing the robot: {0}")]
    Close(#[from] P3atError),
}

/// How a replay on the robot went.
#[derive(Clone, Debug)]
pub struct ReplayReport {
    pub outcome: ReplayOutcome,
    /// What the robot reported just before the connection was closed.
    pub final_status: RobotStatus,
}

/// Follows `replayer`'s route: every frame's decision goes to the robot; `on_decision`
/// sees each (printing, recording) and may abort. Whatever ends the run — the last
/// milestone, the navigator lost, the camera's stream ending or failing or timing out,
/// Ctrl-C (`stop`), an error in the loop — the robot is commanded to stop by the loop,
/// then the motors are disabled and the connection closed here. A panic unwinding
/// through this function drops `robot`, which does the same.
pub fn replay(
    robot: P3at,
    camera: &mut dyn Camera,
    replayer: &mut Replayer,
    stop: &StopSignal,
    mut on_decision: impl FnMut(&Frame, &Decision, &P3at) -> ControlFlow<()>,
) -> Result<ReplayReport, RunError> {
    let mut base = &robot;
    let result = replay_loop(camera, &mut base, replayer, |frame, decision| {
        if on_decision(frame, decision, &robot).is_break() || stop.is_raised() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    let final_status = robot.status();
    let closed = robot.close();
    let outcome = match result {
        Ok(outcome) => outcome,
        Err(e) => {
            if let Err(c) = closed {
                warn!("closing the robot after the failed run: {c}");
            }
            return Err(e.into());
        }
    };
    closed?;
    let mut outcome = outcome;
    if outcome.end == ReplayEnd::StreamEnded && stop.is_raised() {
        // The camera ended its stream because of the stop request.
        outcome.end = ReplayEnd::Aborted;
    }
    match outcome.end {
        ReplayEnd::Finished => info!("route finished: {} milestones", outcome.milestones),
        ReplayEnd::Lost => warn!(
            "navigator lost at segment {}: robot stopped",
            outcome.segment
        ),
        ReplayEnd::StreamEnded => warn!("camera stream ended at segment {}", outcome.segment),
        ReplayEnd::Aborted => info!("replay aborted at segment {}", outcome.segment),
    }
    Ok(ReplayReport {
        outcome,
        final_status,
    })
}

/// Teaches a route while an operator drives. `operator` runs on its own thread with the
/// robot and the stop signal (the keyboard in the CLI, a script in tests) and should
/// return when `stop` is raised; when it returns, teaching ends. Frames are optionally
/// saved. At the end the robot is stopped, disabled and closed, and the route returned.
pub fn teach<O>(
    robot: P3at,
    camera: &mut dyn Camera,
    teacher: Teacher,
    stop: &StopSignal,
    mut saver: Option<&mut FrameSaver>,
    operator: O,
    mut on_frame: impl FnMut(&Frame, &TeachStep, &P3at),
) -> Result<Route, RunError>
where
    O: FnOnce(&P3at, &StopSignal) -> Result<(), String> + Send,
{
    let mut save_error = None;
    let (route, operator_result) = std::thread::scope(|scope| {
        let robot = &robot;
        let op = scope.spawn(move || {
            let r = operator(robot, stop);
            // The operator quitting ends the run.
            stop.raise();
            r
        });
        let route = teach_loop(camera, teacher, |frame, step| {
            if let Some(saver) = saver.as_deref_mut()
                && let Err(e) = saver.save(frame)
            {
                save_error = Some(e);
                return ControlFlow::Break(());
            }
            on_frame(frame, step, robot);
            if stop.is_raised() {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        // Camera failure or end of stream: make the operator let go.
        stop.raise();
        let _ = robot.set_velocity(qualnav::drive::Velocity::STOP);
        let operator_result = op
            .join()
            .unwrap_or_else(|_| Err("operator thread panicked".into()));
        (route, operator_result)
    });
    let closed = robot.close();
    let route = route?;
    if let Some(e) = save_error {
        return Err(e.into());
    }
    operator_result.map_err(RunError::Operator)?;
    closed?;
    Ok(route)
}

/// Adapts a closure into a camera (handy for wrapping or instrumenting a camera).
pub struct FnCamera<F>(pub F);

impl<F: FnMut() -> Result<Option<Frame>, BodyError>> Camera for FnCamera<F> {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        (self.0)()
    }
}
