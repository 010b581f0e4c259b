//! hvs-hardware: real robot drivers for hvs.
//!
//! - [`rtde`]: UR's Real-Time Data Exchange protocol 2, codec and client.
//! - [`ur`]: the UR arm's mode numbers, control program and driver ([`ur::UrArm`]).
//! - [`emulator`]: a UR controller emulator (RTDE, the secondary interface, the watchdog)
//!   with a pluggable arm, for tests and for running the driver without a robot.

pub use error::{Error, ProtocolError, Result};

pub mod emulator;
pub mod rtde;
pub mod ur;

mod error;
