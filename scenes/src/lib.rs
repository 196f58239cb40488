//! Scene descriptions for the qualnav simulator.
