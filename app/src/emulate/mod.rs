//! `hvs emulate ...`: the robot's protocols served on this computer, for `hvs robot` and its
//! tests.
//!
//! - `hvs emulate ur` ([`ur`]): a UR controller on loopback (RTDE on 30004, the secondary
//!   interface on 30002), its arm the built-in kinematic one or, with `--sim`, the simulator's
//!   arm (the paper's UR5, or another of `--arm`; Rapier physics at the scenario's rate, the
//!   scenario's start joints).
//! - `hvs emulate base` ([`base`]): a ROS 2 differential base over DDS (`cmd_vel` in, `odom`
//!   out, domain 0 by default), the built-in kinematic unicycle or, with `--sim`, the
//!   simulator's base (Rapier physics, wheel odometry from the scenario's start pose).
//! - `hvs emulate robot --sim` ([`robot`]): the whole simulated robot as one world behind the
//!   protocols of the real one: the UR over RTDE, the base over ROS 2, and the eye-in-hand
//!   camera's renders as `sensor_msgs/Image` over ROS 2.

use std::time::{Duration, Instant};

pub use base::{SimBase, run_base};
pub use fingers::SimFingers;
pub use robot::{RobotEmulator, RobotEmulatorConfig, run_robot};
pub use ur::{SimArm, run};
pub use world::{ClockedWorld, SharedWorld};

mod base;
mod fingers;
mod robot;
mod ur;
mod world;

/// Returns after `seconds`, or never (the emulator serves until the process is stopped).
pub(crate) fn serve_for(seconds: Option<f64>) {
    let started = Instant::now();
    while seconds.is_none_or(|s| started.elapsed().as_secs_f64() < s) {
        std::thread::sleep(Duration::from_millis(50));
    }
}
