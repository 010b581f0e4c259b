//! ROS 2 over DDS without a ROS installation (RustDDS and `ros2-client`): a differential base
//! ([`RosBase`], `cmd_vel` / `odom`) and a camera ([`RosCamera`], `sensor_msgs/Image`) that
//! implement hvs-control's robot traits, an [`ImagePublisher`], and a [`BaseEmulator`].
//!
//! One [`RosNode`] (a DDS participant) per process, shared by every driver:
//!
//! ```no_run
//! use hvs_hardware::ros2::{BaseConfig, CameraConfig, NodeConfig, RosBase, RosCamera, RosNode};
//!
//! let node = RosNode::new(&NodeConfig::default())?; // domain 0, every interface
//! let base = RosBase::new(&node, &BaseConfig::default())?; // cmd_vel, odom
//! let camera = RosCamera::new(&node, &CameraConfig::default())?; // image_raw
//! # Ok::<(), hvs_hardware::Error>(())
//! ```

pub use base::{BaseConfig, RosBase, planar_odometry};
pub use base_emulator::{BaseEmulator, BaseEmulatorConfig, ReceivedTwist};
pub use camera::{CameraConfig, ImagePublisher, ImagePublisherConfig, RosCamera};
pub use encoding::{Encoding, decode_gray, encode_gray, encode_rgb};
pub use node::{Delivery, Durability, Listener, NodeConfig, Publisher, Qos, Reliability, RosNode};

pub mod msg;

mod base;
mod base_emulator;
mod camera;
mod encoding;
mod node;
