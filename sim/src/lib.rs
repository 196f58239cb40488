//! The qualnav simulator.

pub mod base;
pub mod physics;
pub mod seam;
pub mod teacher;
pub mod camera;
pub mod render;
