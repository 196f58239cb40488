//! # qualnav — qualitative vision-based teach-and-replay navigation
//!
//! The navigation core of the method of Chen & Birchfield, "Qualitative Vision-Based
//! Mobile Robot Navigation" (ICRA 2006). This crate is pure computation: it never touches
//! files, cameras, the GPU or the simulator. The simulator (`qualnav-sim`) and the real
//! robot (`qualnav-robot`) both implement the traits of [`drive`] (the seam), and
//! [`run`]'s loops drive the navigator through them.
//!
//! A [`Teacher`] turns the frames of a taught run into a [`Route`] (§IV-A); a
//! [`Replayer`] follows the route from the frames of a new run, one [`Decision`] per
//! frame (§IV-B). [`teach_loop`] and [`replay_loop`] do this with a body's camera and
//! base:
//!
//! ```
//! use std::ops::ControlFlow;
//!
//! use qualnav::drive::{Base, BodyError, Camera, Frame, Velocity};
//! use qualnav::image::GrayImage;
//! use qualnav::{ReplayConfig, ReplayEnd, ReplayState, Replayer, TeachConfig, Teacher};
//! use qualnav::{replay_loop, teach_loop};
//!
//! /// A camera sliding along a textured wall, one pixel a frame, at 10 frames a second.
//! struct Slide(u32);
//! impl Camera for Slide {
//!     fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
//!         if self.0 == 20 {
//!             return Ok(None);
//!         }
//!         let shift = self.0 as f32;
//!         let image = GrayImage::from_fn(96, 72, |x, y| {
//!             let (x, y) = (x as f32 + shift, y as f32);
//!             let v = (0.31 * x).sin() * (0.23 * y).cos() + 0.5 * (0.11 * (x + 2.0 * y)).sin();
//!             (128.0 + 80.0 * v) as u8
//!         });
//!         let time_s = f64::from(self.0) / 10.0;
//!         self.0 += 1;
//!         Ok(Some(Frame { time_s, image }))
//!     }
//! }
//!
//! /// A base that remembers its commands.
//! struct Wheels(Vec<Velocity>);
//! impl Base for Wheels {
//!     fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
//!         self.0.push(velocity);
//!         Ok(())
//!     }
//! }
//!
//! let teacher = Teacher::new(TeachConfig::default())?;
//! let route = teach_loop(&mut Slide(0), teacher, |_, _| ControlFlow::Continue(()))?;
//! assert!(route.segments.len() >= 2);
//!
//! let mut replayer = Replayer::new(route, ReplayConfig::default())?;
//! let mut wheels = Wheels(Vec::new());
//! let mut decisions = Vec::new();
//! let outcome = replay_loop(&mut Slide(0), &mut wheels, &mut replayer, |_, decision| {
//!     decisions.push(decision.clone());
//!     ControlFlow::Continue(())
//! })?;
//! // The first frame finds the first segment's stored features and drives on them.
//! assert!(decisions[0].acquired && decisions[0].tracked > 0);
//! assert_eq!(decisions[0].state, ReplayState::Driving);
//! // The base got every frame's command, then the stop at the end of the run.
//! assert_eq!(wheels.0.len() as u64, outcome.frames + 1);
//! assert_eq!(wheels.0.last(), Some(&Velocity::STOP));
//! assert!(matches!(outcome.end, ReplayEnd::Finished | ReplayEnd::StreamEnded));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod control;
pub mod drive;
pub mod image;
pub mod klt;
pub mod replay;
pub mod route;
pub mod run;
pub mod teach;

pub use drive::Frame;
pub use klt::KltConfig;
pub use replay::{Decision, ReplayConfig, ReplayState, Replayer};
pub use route::Route;
pub use run::{DriveError, ReplayEnd, ReplayOutcome, replay_loop, teach_loop};
pub use teach::{TeachConfig, Teacher};
