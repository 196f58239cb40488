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
