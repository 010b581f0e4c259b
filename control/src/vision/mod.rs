//! Vision: the marker, its detector, a tracker around it, and planar pose from its four points.
//!
//! Runs on any 8-bit grey image, simulated or from a real camera.

pub use detector::{DetectorConfig, MarkerDetection, NotFound, Region, detect};
pub use marker::MarkerModel;
pub use pose::{PlanarPose, PoseSettings, solve_planar_pose};
pub use tracker::{MarkerTracker, Search, TrackerConfig};

pub mod homography;
pub mod synthetic;

mod candidates;
mod detector;
mod edges;
mod layout;
mod marker;
mod pose;
mod tracker;
