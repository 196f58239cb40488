//! The qualnav simulator: a Rapier skid-steer Pioneer 3-AT in the worlds of
//! `qualnav-scenes`, rendered off-screen by wgpu through a camera model, behind the
//! `qualnav::drive` seam.
//!
//! | module | owns |
//! |---|---|
//! | `physics` | the P3-AT body, terrain and occluder colliders, the fixed-step world |
//! | `base` | velocity commands → wheel speeds: latency, acceleration limits, odometry |
//! | `teacher` | the simulated person who drives the taught path |
//! | `camera` | the camera model: mount, lens distortion, exposure, noise, presets |
//! | `census` | what a pixel shows (ray casts into the scene): the feature census's truth |
//! | `render` | the off-screen wgpu renderer (shadows, lighting, sky, sensor pass) |
//! | `seam` | `Simulation` and its `Camera`/`Base`/`Clock` implementations |

pub mod base;
pub mod camera;
pub mod census;
pub mod physics;
pub mod render;
pub mod seam;
pub mod teacher;
pub mod timing;
