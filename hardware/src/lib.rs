//! hvs-hardware: real robot drivers for hvs.
//!
//! - [`rtde`]: UR's Real-Time Data Exchange protocol 2, codec and client.
//! - [`ur`]: the UR arm's mode numbers, control program and driver.

pub use error::{Error, ProtocolError, Result};

pub mod rtde;
pub mod ur;

mod error;
