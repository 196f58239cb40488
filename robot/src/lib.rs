//! # qualnav-robot — the real robot behind qualnav's drive seam
//!
//! A Pioneer 3-AT spoken to over the ARIA/ARCOS client protocol ([`p3at`]) on a serial
//! port or TCP ([`transport`]), a V4L2 webcam or a directory of recorded frames
//! ([`camera`]), keyboard teaching ([`teleop`]) and the safety measures that make sure
//! the robot stops ([`safety`]). Each implements the `qualnav::drive` traits, so the
//! navigator (Chen & Birchfield, ICRA 2006, §IV) runs on the robot exactly as it runs in
//! the simulator. Only built with the `qualnav-cli` feature `robot`.

pub mod camera;
pub mod clock;
pub mod p3at;
pub mod run;
pub mod safety;
pub mod teleop;
pub mod transport;

pub use clock::WallClock;
