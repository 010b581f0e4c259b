//! Calibration: the camera's mount on the gripper (hand-eye), solved in closed form and refined
//! on the reprojection error of the marker's corners.

pub use hand_eye::{HandEyeMethod, HandEyeSample, solve_hand_eye};
pub use refine::{RefinedHandEye, RefinementView, mean_pose, refine_hand_eye};

mod hand_eye;
mod refine;
