//! A UR controller emulator: RTDE protocol 2 (version negotiation, a CB3 3.15 or e-Series 5.11
//! version and rate, output and input recipes with the real controller's types, `NOT_FOUND`
//! and `IN_USE`, start, pause, data at the rate, text messages), the secondary interface
//! receiving programs, the hvs control program interpreted register by register, and the
//! RTDE watchdog. The arm behind it is an [`EmulatedArm`]: the built-in [`KinematicArm`], or a
//! physics simulator.
//!
//! The differential base behind [`crate::ros2::BaseEmulator`] is an [`EmulatedBase`]: the
//! built-in [`UnicycleBase`], or a physics simulator (its module says who owns the clock).

pub use arm::{ArmReading, EmulatedArm, KinematicArm};
pub use base::{BaseReading, EmulatedBase, UnicycleBase};
pub use controller::{EmulatorEvent, SAFETY_STOP_DECELERATION};
pub use secondary_server::ScriptSplitter;
pub use server::{EmulatorConfig, UrEmulator};

mod arm;
mod base;
mod controller;
mod dashboard_server;
mod rtde_session;
mod secondary_server;
mod server;
mod shared;
