//! The Pioneer 3-AT over the ARIA/ARCOS client protocol: packets, SIPs, the driver, and
//! an emulated robot for tests.

pub mod driver;
pub mod emulator;
pub mod packet;
pub mod sip;

pub use driver::{
    DriverConfig, LinkLossPolicy, LinkState, MotionMode, P3at, P3atError, RobotIdentity,
    RobotStatus,
};
pub use emulator::{Emulator, EmulatorConfig, EmulatorState};
pub use sip::{Odometry, OdometryPose, RobotParams, Sip};
