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
    /// Exposure time, seconds on the body's clock.
    pub time_s: f64,
    /// The gray image.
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
    /// Standing still.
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
    /// The current time, seconds.
    fn now_s(&self) -> f64;
}

/// Why a frame cannot follow the frames before it (see [`check_frame`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum FrameError {
    /// The frame's size differs from the size of the run.
    Size {
        frame: u64,
        width: usize,
        height: usize,
        got_width: usize,
        got_height: usize,
    },
    /// The frame's time is not finite or not after the previous frame's.
    TimeNotIncreasing {
        frame: u64,
        time_s: f64,
        previous_s: f64,
    },
}

/// The checks every incoming frame passes, in this order, before the teacher or the
/// replayer uses it: it has the run's size `(width, height)`, and a finite time after
/// `previous_s` (the previous frame's; −∞ before the first). `frame_index` is its index in
/// the run, for the error.
pub(crate) fn check_frame(
    frame_index: u64,
    frame: &Frame,
    (width, height): (usize, usize),
    previous_s: f64,
) -> Result<(), FrameError> {
    let (w, h) = (frame.image.width(), frame.image.height());
    if (w, h) != (width, height) {
        return Err(FrameError::Size {
            frame: frame_index,
            width,
            height,
            got_width: w,
            got_height: h,
        });
    }
    if !frame.time_s.is_finite() || frame.time_s <= previous_s {
        return Err(FrameError::TimeNotIncreasing {
            frame: frame_index,
            time_s: frame.time_s,
            previous_s,
        });
    }
    Ok(())
}

/// `impl From<FrameError>` for an error enum with `FrameSize` and `TimeNotIncreasing`
/// variants of [`FrameError`]'s fields, so that the teacher and the replayer report the
/// frame checks each in its own words.
macro_rules! frame_error_into {
    ($error:ty) => {
        impl From<$crate::drive::FrameError> for $error {
            fn from(e: $crate::drive::FrameError) -> Self {
                match e {
                    $crate::drive::FrameError::Size {
                        frame,
                        width,
                        height,
                        got_width,
                        got_height,
                    } => Self::FrameSize {
                        frame,
                        width,
                        height,
                        got_width,
                        got_height,
                    },
                    $crate::drive::FrameError::TimeNotIncreasing {
                        frame,
                        time_s,
                        previous_s,
                    } => Self::TimeNotIncreasing {
                        frame,
                        time_s,
                        previous_s,
                    },
                }
            }
        }
    };
}
pub(crate) use frame_error_into;
