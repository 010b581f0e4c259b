//! Camera sources behind `hvs_control::robot::Camera`: frame decoding ([`decode`]: YUV 4:2:2,
//! Motion-JPEG, mono and RGB to grey, the left eye of a side-by-side stereo frame) and a
//! directory of recorded frames played back at its recorded rate ([`FramesCamera`]), and V4L2
//! capture from UVC cameras on Linux ([`v4l2::V4l2Camera`]).

pub use frames::{FRAMES_INDEX, FramesCamera, FramesError};

pub mod decode;
#[cfg(target_os = "linux")]
pub mod v4l2;

mod frames;
