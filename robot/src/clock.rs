//! Wall-clock time for the real robot: seconds since the run started, on the monotonic
//! clock (the simulator uses simulated time instead; wall-clock time never enters it).

use std::time::Instant;

use qualnav::drive::Clock;

/// Seconds since creation, monotonic. Cheap to copy: copies share the origin.
#[derive(Clone, Copy, Debug)]
pub struct WallClock {
    start: Instant,
}

impl WallClock {
    pub fn new() -> Self {
        Self {
            start: Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}
