//! hvs-sim's integration tests: the physics against the kinematic model and the ideal unicycle,
//! tracking, grasping, determinism.
#![allow(missing_docs, clippy::unwrap_used)]

/// The physics rates (Hz) and solver substeps the accuracy tests run at: the default, and the
/// coarsest at which they all pass (`docs/performance.md`).
const PHYSICS: [(f64, usize); 2] = [(1000.0, 1), (500.0, 2)];

mod base;
mod grasp;
mod lens;
mod physics;
mod render;
