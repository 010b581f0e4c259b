//! A Robotiq gripper (2F-85, 2F-140, Hand-E) through the Robotiq URCap's ASCII socket on the UR
//! controller (port 63352): the protocol ([`protocol`]), the driver ([`RobotiqGripper`], an
//! [`hvs_control::robot::Gripper`]) and an emulator of the socket for tests
//! ([`RobotiqEmulator`]).

pub use emulator::{
    EmulatedFingers, FingerReading, KinematicFingers, RobotiqEmulator, RobotiqEmulatorConfig,
};
pub use gripper::{ROBOTIQ_PORT, RobotiqConfig, RobotiqGripper, RobotiqModel, RobotiqReading};
pub use protocol::{ObjectStatus, Status, Var};

pub mod protocol;

mod emulator;
mod gripper;
