//! hvs-sim: the simulated robot behind hvs-control's robot and camera traits.
//!
//! - [`Scenario`]: where everything is (TOML; the paper's set-up is the default), and the task
//!   it sets ([`Scenario::task_spec`]).
//! - [`SimWorld`]: Rapier physics of the differential base, the UR5, the gripper and the scene,
//!   with wheel odometry, joint encoders and ground truth kept apart; it implements
//!   [`hvs_control::robot::Robot`].
//! - [`render`]: the wgpu headless renderer of the eye-in-hand camera's view ([`SimCamera`]).
//! - [`Simulation`]: the world and its camera as hvs-runtime's devices and plant: the world of
//!   an [`episode`], or the twin of a real robot.
//!
//! Rapier uses glam (f32) inside; conversions to hvs-control's nalgebra happen in `convert` only.

pub use camera::{FrameSnapshot, SimCamera};
pub use error::{Error, Result};
pub use scenario::{Scenario, WheelJoints, randomize};
pub use simulation::{
    EpisodeSetup, Mirror, SimHandle, Simulation, TaskSettings, episode, robot_model, run_episode,
};
pub use world::SimWorld;

pub mod render;
pub mod scenario;

mod camera;
mod convert;
mod error;
mod merge;
mod noise;
mod robot;
mod simulation;
mod truth;
mod world;
