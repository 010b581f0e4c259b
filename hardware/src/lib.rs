//! hvs-hardware: real robot drivers for hvs.
//!
//! - [`rtde`]: UR's Real-Time Data Exchange protocol 2, codec and client.
//! - [`ur`]: the UR arm's mode numbers, control program and driver ([`ur::UrArm`]).
//! - [`emulator`]: a UR controller emulator (RTDE, the secondary interface, the watchdog)
//!   with a pluggable arm, and the pluggable base behind [`ros2::BaseEmulator`], for tests and
//!   for running the drivers without a robot.
//! - [`camera`]: camera frame decoding (YUYV, UYVY, MJPEG, the ZED's left eye) and recorded
//!   frames played back at their rate ([`camera::FramesCamera`]).
//! - [`robotiq`]: a Robotiq gripper through the Robotiq URCap's socket, and its emulator.
//! - [`ros2`]: a differential base (`cmd_vel` / `odom`) and a camera (`sensor_msgs/Image`,
//!   decoded by [`camera::decode`]) over ROS 2's DDS, without a ROS installation; an image
//!   publisher and a base emulator.

pub use error::{Error, ImageError, ProtocolError, Result};

pub mod camera;
pub mod emulator;
pub mod robotiq;
pub mod ros2;
pub mod rtde;
pub mod ur;

mod error;
