//! # qualnav — qualitative vision-based teach-and-replay navigation
//!
//! The navigation core of the method of Chen & Birchfield, "Qualitative Vision-Based
//! Mobile Robot Navigation" (ICRA 2006). This crate is pure computation: it never touches
//! files, cameras, the GPU or the simulator. The simulator (`qualnav-sim`) and the real
//! robot (`qualnav-robot`) both drive it through the traits of [`drive`].

pub mod control;
pub mod drive;
pub mod image;
pub mod klt;
pub mod replay;
pub mod route;
pub mod run;
pub mod teach;
