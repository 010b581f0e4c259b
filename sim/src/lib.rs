//! hvs-sim: the simulated robot behind hvs-control's robot and camera traits.
//!
//! - [`Scenario`]: where everything is (TOML; the paper's set-up is the default).
//! - [`SimWorld`]: Rapier physics of the differential base, the UR5, the gripper and the scene,
//!   with wheel odometry, joint encoders and ground truth kept apart; it implements
//!   [`hvs_control::robot::Robot`].
//! - [`render`]: the wgpu headless renderer of the eye-in-hand camera's view.
//! - [`Episode`]: one whole servo-and-grasp run, ground truth logged beside the loop's estimates.
//!
//! Rapier uses glam (f32) inside; conversions to hvs-control's nalgebra happen in `convert` only.

pub use camera::SimCamera;
pub use episode::{
    Episode, EpisodeLog, EpisodeOptions, EpisodeOutcome, EpisodeResult, FilterStats, Method,
    Sample, StageTimes, Table1, TaskSettings, grasp_task, marker_lost_message,
};
pub use error::{Error, Result};
pub use scenario::{Scenario, WheelJoints};
pub use world::SimWorld;

pub mod episode;
pub mod randomize;
pub mod render;
pub mod scenario;

mod camera;
mod convert;
mod error;
mod merge;
mod noise;
mod robot;
mod truth;
mod world;
