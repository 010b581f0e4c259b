//! hvs-control: whole-body hybrid visual servoing of a mobile manipulator (Li & Xiong 2020).
//!
//! Everything here runs on the real robot: no physics, no GPU.
//!
//! - [`kinematics`]: serial chains from URDF (Eq. 15), the differential base (Eqs. 10-12),
//!   the mobile manipulator and its 6x8 global Jacobian (Eqs. 1-16).
//! - [`pinv`]: robust pseudo-inverse (Eqs. 17-18).
//! - [`velocity_twist`]: the camera-to-gripper twist transform H (Eqs. 19-23).
//! - [`interaction`], [`ibvs`]: image points and IBVS (Eqs. 28-31).
//! - [`pbvs`]: pose error, L_p, L_w and PBVS (Eqs. 24-27).
//! - [`law`]: the hybrid law and the joint-space command (Eqs. 32-36).
//! - [`so3`]: θu and the paper's Eq. (53).
//! - [`frames`]: the frame chain of Eqs. (50)-(54).
//! - [`kalman`]: the gripper-pose Kalman filter (Eqs. 41-49).
//! - [`free_camera`]: a free-flying camera servoed on four points (as ViSP's vpSimulatorCamera).
//! - [`saturation`], [`gain`]: direction-keeping velocity limits and ViSP's adaptive gain.
//! - [`robot`]: the robot and camera traits the servo loop drives, a test double, a limiter.
//! - [`servo_loop`]: the loop of Fig. 3, generic over the robot and camera traits.
//! - [`vision`]: the marker, its detector (projected square centres and 16 corners) and the
//!   planar pose (P4P) with its two-fold ambiguity.
//!
//! Conventions: SI units, radians; URDF/REP-103 frames; OpenCV camera frame; transforms named
//! `a_from_b`; twists `(v, ω)`; commands `(θ̇1..θ̇6, ω, v)`. See `docs/conventions.md`.

pub use error::{DeviceFault, DeviceKind, Error, FaultKind, Result};

pub mod calibration;
pub mod camera;
pub mod camera_file;
pub mod distortion;
pub mod frames;
pub mod free_camera;
pub mod gain;
pub mod grasp;
pub mod ibvs;
pub mod interaction;
pub mod kalman;
pub mod kinematics;
pub mod law;
pub mod pbvs;
pub mod pinv;
pub mod robot;
pub mod saturation;
pub mod servo_loop;
pub mod so3;
pub mod velocity_twist;
pub mod vision;

mod error;
