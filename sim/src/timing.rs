//! Wall-time meters for a simulated run's report (how long rendering and the camera
//! took): wrappers that add the time spent inside a frame source or a camera to a shared
//! total. Measurement only: wall time never enters the simulation (ARCHITECTURE.md,
//! "Determinism").

use std::cell::Cell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use qualnav::drive::{BodyError, Camera, Frame};
use qualnav::image::GrayImage;

use crate::physics::RigidPose;
use crate::seam::FrameSource;

/// A running total of wall time, shared between a meter and whoever reads it.
pub type WallTotal = Rc<Cell<Duration>>;

fn timed<T>(total: &WallTotal, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = f();
    total.set(total.get() + start.elapsed());
    out
}

/// A frame source (the renderer) whose time per frame is added to `.1`.
pub struct TimedRenderer<R>(pub R, pub WallTotal);

impl<R: FrameSource> FrameSource for TimedRenderer<R> {
    fn render(
        &mut self,
        world_from_robot: &RigidPose,
        time_s: f64,
    ) -> Result<GrayImage, BodyError> {
        timed(&self.1, || self.0.render(world_from_robot, time_s))
    }
}

/// A camera (physics up to the exposure, then rendering) whose time per frame is added
/// to `.1`.
pub struct TimedCamera<C>(pub C, pub WallTotal);

impl<C: Camera> Camera for TimedCamera<C> {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        timed(&self.1, || self.0.next_frame())
    }
}
