//! hvs-sim: the simulated robot behind hvs-control's robot and camera traits.
//!
//! Not built yet: the Rapier world and the wgpu renderer come with their own issues. This crate
//! exists so that the dependency direction (control <- sim <- app) is fixed from the start.
