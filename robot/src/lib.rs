//! The real robot for qualnav.
