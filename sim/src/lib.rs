//! The qualnav simulator.
