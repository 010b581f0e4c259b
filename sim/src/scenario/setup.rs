//! The tables of a scenario file, one struct each, with the paper's set-up as their defaults.

use nalgebra::{Isometry3, Vector3};
use serde::Deserialize;

/// `[servo]`: the laws' gains (the paper's by default), the loop's limits and the grasp.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoSetup {
    /// Control period (s).
    pub period: f64,
    /// HVS gains `[kappa, lambda]` (Eq. 33) (1/s).
    pub hvs_gains: [f64; 2],
    /// IBVS gain λ (Eq. 31) (1/s).
    pub ibvs_gain: f64,
    /// PBVS gain κ (Eq. 27) (1/s).
    pub pbvs_gain: f64,
    /// Largest base speed (m/s).
    pub max_base_speed: f64,
    /// Largest base turn rate (rad/s).
    pub max_base_turn_rate: f64,
    /// Distance of the pre-grasp pose behind the grasp pose (m); 0 servos straight to the grasp.
    pub standoff: f64,
    /// Simulated time after which an episode gives up (s).
    pub timeout: f64,
    /// How long the loop servos on its filter's prediction without a camera measurement (s)
    /// (default: 0.3).
    pub coast: f64,
}

/// `[controller]`: the controller's calibration of the camera, off the truth the simulator
/// renders with (default: exact).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSetup {
    /// The controller's focal lengths are the true ones times these `[x, y]` (default: 1).
    pub focal_scale: [f64; 2],
    /// The controller's principal point is off the true one by these pixels `[x, y]`.
    pub principal_offset_px: [f64; 2],
    /// The controller's hand-eye transform (the camera's mount on the flange) is off the true one
    /// by `[x, y, z, rx, ry, rz]` (m, rad; a translation and a rotation vector in the camera
    /// frame): `flange_from_camera_believed = flange_from_camera · error`.
    pub hand_eye_error: [f64; 6],
}

impl Default for ControllerSetup {
    fn default() -> Self {
        Self {
            focal_scale: [1.0, 1.0],
            principal_offset_px: [0.0, 0.0],
            hand_eye_error: [0.0; 6],
        }
    }
}

/// A pose error `[x, y, z, rx, ry, rz]` (m, rad; a rotation vector) as an isometry.
pub fn pose_error(e: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::new(
        Vector3::new(e[0], e[1], e[2]),
        Vector3::new(e[3], e[4], e[5]),
    )
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSetup {
    /// Base pose `[x, y, alpha]` (m, m, rad).
    pub base: [f64; 3],
    /// Arm joint positions (rad), shoulder first.
    pub joints: [f64; 6],
}

/// `[goal]`: the grasp configuration (base pose and arm joints) the servo laws drive to.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalSetup {
    /// Base pose `[x, y, alpha]` (m, m, rad).
    pub base: [f64; 3],
    /// Arm joint positions (rad).
    pub joints: [f64; 6],
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSetup {
    /// `[fx, fy, cx, cy]` in pixels.
    pub intrinsics: [f64; 4],
    /// `[width, height]` in pixels.
    pub size: [u32; 2],
    /// Frame rate (Hz) (default: 10): frame k is exposed at k / rate_hz; any rate up to the
    /// physics rate.
    pub rate_hz: f64,
    /// Probability that a frame is lost between camera and loop (default: 0).
    pub drop_probability: f64,
    /// Control periods between a frame's exposure and its delivery to the loop (default: 0).
    pub latency_periods: u32,
    /// Grey levels added to every pixel before the sensor noise (default: 0).
    pub brightness: f64,
    /// Gain of the grey levels about mid-grey (128) before the sensor noise (default: 1).
    pub contrast: f64,
    /// Lens distortion, plumb-bob `[k1, k2, p1, p2, k3]` (default: none). The renderer draws
    /// through it and the camera reports it, so the loop undistorts what it detects.
    pub distortion: [f64; 5],
    /// Simulated time from which the camera delivers nothing more (s) (default: never).
    pub fails_at_s: Option<f64>,
}

/// `[physics]`: the rate and Rapier's solver settings. Each speed setting has a measured
/// accuracy cost (`docs/performance.md`); the defaults keep every accuracy test green.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsSetup {
    /// Physics steps per second (default: 1000); a whole multiple of the control rate.
    pub rate_hz: f64,
    /// Gravity (m/s²), along −z.
    pub gravity: f64,
    /// Rapier's solver substeps per step (`num_solver_iterations`) (default: 1; Rapier's own
    /// default is 4, each costing a multibody mass-matrix update).
    pub substeps: usize,
    /// Rapier's internal PGS iterations per substep (default: 8).
    pub pgs_iterations: usize,
    /// Natural frequency of contacts (Hz) (default: 100; Rapier's is 30), twice that against
    /// fixed bodies.
    pub contact_frequency_hz: f64,
    /// Make the arm's URDF position limits physics constraints (default: false: the UR5's are
    /// ±2π and each adds a constraint row; the controller guards joint limits).
    pub arm_joint_limits: bool,
    /// How the wheels are joined to the chassis (default: `impulse`).
    pub wheel_joints: WheelJoints,
    /// Largest change of the commanded base speed (m/s²).
    pub base_acceleration: f64,
    /// Largest change of the commanded base turn rate (rad/s²).
    pub base_angular_acceleration: f64,
}

/// How the wheels are joined to the chassis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WheelJoints {
    /// Impulse joints: each wheel its own body, outside the robot's multibody (cheaper: the
    /// multibody's mass matrix grows with links x DOF²).
    Impulse,
    /// Joints of the robot's multibody (reduced coordinates: exact joint axes).
    Multibody,
}

/// `[noise]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSetup {
    /// Seed of the noise generator.
    pub seed: u64,
    /// Standard deviation of joint encoder readings (rad).
    pub encoder_std_rad: f64,
    /// Relative standard deviation of each wheel-speed reading used by odometry.
    pub wheel_speed_std: f64,
    /// Standard deviation of the camera's grey levels (0-255): sensor noise, added to every
    /// pixel of every frame.
    pub image_std: f64,
}

/// `[marker]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkerSetup {
    /// Board centre in the world (m).
    pub centre: [f64; 3],
    /// Direction of the board's normal (towards the viewer) about the world z axis (rad).
    pub yaw: f64,
    /// How the board actually stands off the pose above, `[x, y, z, rx, ry, rz]` (m, rad; in the
    /// marker frame): the controller is told the nominal pose only (default: 0).
    pub placement_error: [f64; 6],
}

/// `[table]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableSetup {
    /// Centre of the table top in the world, `[x, y]` (m).
    pub centre: [f64; 2],
    /// `[x size, y size, height]` (m).
    pub size: [f64; 3],
}

/// `[bottle]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BottleSetup {
    /// Where it stands on the table, `[x, y]` (m).
    pub position: [f64; 2],
    /// Radius (m).
    pub radius: f64,
    /// Height (m).
    pub height: f64,
    /// Mass (kg).
    pub mass: f64,
}

impl Default for ServoSetup {
    fn default() -> Self {
        Self {
            period: 0.1,
            hvs_gains: [0.1, 0.1],
            ibvs_gain: 0.2,
            pbvs_gain: 0.2,
            max_base_speed: 1.0,
            max_base_turn_rate: 1.0,
            standoff: 0.15,
            timeout: 120.0,
            coast: 0.3,
        }
    }
}

impl Default for RobotSetup {
    fn default() -> Self {
        Self {
            base: [1.5, -2.6, 2.0944],
            joints: hvs_assets::PAPER_START_JOINTS,
        }
    }
}

impl Default for GoalSetup {
    fn default() -> Self {
        Self {
            base: [0.0, -1.15, std::f64::consts::FRAC_PI_2],
            joints: hvs_assets::PAPER_GOAL_JOINTS,
        }
    }
}

impl Default for CameraSetup {
    fn default() -> Self {
        Self {
            intrinsics: [700.0, 700.0, 640.0, 360.0],
            size: [1280, 720],
            rate_hz: 10.0,
            drop_probability: 0.0,
            latency_periods: 0,
            brightness: 0.0,
            contrast: 1.0,
            distortion: [0.0; 5],
            fails_at_s: None,
        }
    }
}

impl Default for PhysicsSetup {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            gravity: 9.81,
            substeps: 1,
            pgs_iterations: 8,
            contact_frequency_hz: 100.0,
            arm_joint_limits: false,
            wheel_joints: WheelJoints::Impulse,
            base_acceleration: 1.5,
            base_angular_acceleration: 3.0,
        }
    }
}

impl Default for NoiseSetup {
    fn default() -> Self {
        Self {
            seed: 1,
            encoder_std_rad: 0.0,
            wheel_speed_std: 0.0,
            image_std: 2.0,
        }
    }
}

impl Default for MarkerSetup {
    fn default() -> Self {
        Self {
            centre: [0.0, 0.0, 1.1],
            yaw: -std::f64::consts::FRAC_PI_2,
            placement_error: [0.0; 6],
        }
    }
}

impl Default for TableSetup {
    fn default() -> Self {
        Self {
            centre: [0.0, -0.20],
            size: [0.8, 0.34, 0.55],
        }
    }
}

impl Default for BottleSetup {
    fn default() -> Self {
        Self {
            position: [0.0, -0.30],
            radius: 0.0325,
            height: 0.2,
            mass: 0.5,
        }
    }
}
