//! hvs-sim's integration tests: the physics against the kinematic model and the ideal unicycle,
//! tracking, grasping, determinism.
#![allow(missing_docs, clippy::unwrap_used)]

mod base;
mod grasp;
mod physics;
mod render;
