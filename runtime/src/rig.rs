//! The robot as the loop sees it: its devices behind hvs-control's traits and, when some of
//! them are simulated or the robot has a simulated twin, the [`Plant`] that simulates them.

use std::any::Any;
use std::time::Instant;

use hvs_control::kinematics::{ArmJoints, BasePose, MobileManipulator};
use hvs_control::robot::{
    Arm, BaseOdometry, Camera, Gripper, GripperState, JointState, MobileBase, Robot,
};
use hvs_control::{DeviceFault, DeviceKind, FaultKind, Result};
use nalgebra::Isometry3;
use serde::Serialize;

/// Where a run's "true" poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TruthSource {
    /// The simulated world of an episode: ground truth.
    Simulator,
    /// The robot's simulated twin: its arm (and base) mirroring the measured ones, the rest
    /// simulated.
    Twin,
    /// The robot's own sensors: the joint encoders and the base's odometry, through the
    /// kinematic model.
    Proprioception,
}

impl TruthSource {
    /// What it is, for people (`summary.json`'s `truth`).
    pub fn describe(self) -> &'static str {
        match self {
            Self::Simulator => "the simulated world (ground truth)",
            Self::Twin => {
                "the robot's simulated twin: its arm (and a real base) mirroring the measured \
                 joints (and odometry), the rest simulated"
            }
            Self::Proprioception => {
                "the robot's joint encoders and base odometry through the kinematic model"
            }
        }
    }
}

/// The robot's "true" state at a moment, as far as the run can know it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// The base's planar pose in the world.
    pub base: BasePose,
    /// The base's forward speed (m/s).
    pub base_speed: f64,
    /// The gripper's pose in the world.
    pub world_from_gripper: Option<Isometry3<f64>>,
    /// The arm's joint positions (rad).
    pub joints: ArmJoints,
}

/// What a simulator knows of the object at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneTruth {
    /// Height of the object's bottom above the surface it stood on (m): above zero lifted,
    /// below zero fallen off.
    pub object_clearance_m: f64,
    /// Distance from the object's centre to the gripper's tool centre point (m).
    pub object_to_gripper_m: Option<f64>,
    /// The object's tilt from upright (rad).
    pub object_tilt_rad: f64,
}

/// What the devices measured in a real-time slice, for a twin to mirror.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// The arm's joints.
    pub joints: JointState,
    /// The base's odometry, its pose in the world frame.
    pub odometry: BaseOdometry,
}

/// How closely a twin mirrored the robot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MirrorStats {
    /// Slices mirrored.
    pub samples: usize,
    /// RMS over slices of the largest |twin − measured| joint position (rad).
    pub arm_error_rms: f64,
    /// Its largest value (rad).
    pub arm_error_max: f64,
    /// The largest distance between the twin's base and the odometry's pose it mirrors (m),
    /// when it mirrors a real base.
    pub base_error_max_m: f64,
}

/// The simulation behind a rig: the world of a simulated episode, or the twin of a real robot.
pub trait Plant: Send {
    /// At a period's start (`t_secs` on the run's clock, as the simulation's clock): exposes
    /// the camera frames due.
    fn begin_period(&mut self, t_secs: f64) -> Result<()>;
    /// Passes `dt_secs` of time: steps the physics (a twin first steers its arm, and its base,
    /// onto `measured`) and exposes the camera frames due on the way, except at the period's
    /// end (`period_end`: they are exposed at the next period's start).
    fn advance(
        &mut self,
        dt_secs: f64,
        measured: Option<&Measured>,
        period_end: bool,
    ) -> Result<()>;
    /// The physics step (s): a simulated clock advances by it.
    fn step_secs(&self) -> f64;
    /// The state now.
    fn truth(&self) -> Truth;
    /// The object, now.
    fn scene_truth(&self) -> Option<SceneTruth>;
    /// Which of the two it is.
    fn source(&self) -> TruthSource;
    /// Wall time spent stepping the physics and rendering frames so far (s).
    fn timing(&self) -> (f64, f64);
    /// How closely a twin mirrors the robot.
    fn mirror_stats(&self) -> Option<MirrorStats> {
        None
    }
    /// Calls `f` with the simulated world (as `Any`: hvs-sim's `SimWorld`), for recorders that
    /// draw it.
    fn with_scene(&self, f: &mut dyn FnMut(&dyn Any));
}

/// A gripper that is not there: every call is a [`FaultKind::Missing`] fault, so that the task
/// stops at the grasp and says why.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoGripper;

impl NoGripper {
    fn fault() -> hvs_control::Error {
        DeviceFault::new(
            DeviceKind::Gripper,
            FaultKind::Missing,
            "gripper",
            "the grasp pose was reached, but the robot has no gripper to grasp with (none is \
             configured)",
        )
        .into()
    }
}

impl Gripper for NoGripper {
    fn command_gripper(&mut self, _close: bool) -> Result<()> {
        Err(Self::fault())
    }

    fn gripper_state(&self) -> Result<GripperState> {
        Err(Self::fault())
    }
}

/// The robot the loop drives: one driver per device, and the plant that simulates some of them.
pub struct Rig {
    /// The arm.
    pub arm: Box<dyn Arm + Send>,
    /// The base.
    pub base: Box<dyn MobileBase + Send>,
    /// The gripper, if the robot has one.
    pub gripper: Option<Box<dyn Gripper + Send>>,
    /// The eye-in-hand camera.
    pub camera: Box<dyn Camera + Send>,
    /// The simulation behind the simulated devices, or the real robot's twin.
    pub plant: Option<Box<dyn Plant>>,
    /// The kinematic model, for the truth of a robot without a plant (the encoders and
    /// odometry through it).
    pub model: MobileManipulator,
    /// Where the base starts in the world (the scene's start pose): the odometry frame is put
    /// there.
    pub start_base: BasePose,
}

impl std::fmt::Debug for Rig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rig")
            .field("gripper", &self.gripper.is_some())
            .field("plant", &self.plant.as_ref().map(|p| p.source()))
            .finish_non_exhaustive()
    }
}

/// The rig's devices as one [`Robot`] for one period, noting what it read and sent.
pub(crate) struct RigRobot<'a> {
    pub(crate) arm: &'a mut (dyn Arm + Send),
    pub(crate) base: &'a mut (dyn MobileBase + Send),
    pub(crate) gripper: Option<&'a mut (dyn Gripper + Send)>,
    /// The last joint state read (interior: `joint_state` takes `&self`).
    pub(crate) joints: std::cell::Cell<Option<JointState>>,
    pub(crate) odometry: std::cell::Cell<Option<BaseOdometry>>,
    /// The arm command of this period and when it went out.
    pub(crate) sent: Option<(ArmJoints, Instant)>,
    /// The base command of this period `(v, ω)`.
    pub(crate) base_command: Option<(f64, f64)>,
}

impl Arm for RigRobot<'_> {
    fn joint_state(&self) -> Result<JointState> {
        let s = self.arm.joint_state()?;
        self.joints.set(Some(s));
        Ok(s)
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()> {
        self.arm.command_joint_velocities(velocities)?;
        self.sent = Some((*velocities, Instant::now()));
        Ok(())
    }

    fn speed_scaling(&self) -> Option<f64> {
        self.arm.speed_scaling()
    }
}

impl MobileBase for RigRobot<'_> {
    fn odometry(&self) -> Result<BaseOdometry> {
        let o = self.base.odometry()?;
        self.odometry.set(Some(o));
        Ok(o)
    }

    /// The base command times the arm's [`Arm::speed_scaling`]: the arm's controller scales
    /// the arm's part of the command (a UR's speed slider), and the base follows, so the
    /// whole-body command keeps its direction.
    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()> {
        let s = self
            .arm
            .speed_scaling()
            .filter(|s| s.is_finite())
            .map_or(1.0, |s| s.clamp(0.0, 1.0));
        let (v, omega) = (v * s, omega * s);
        self.base.command_base_velocity(v, omega)?;
        self.base_command = Some((v, omega));
        Ok(())
    }
}

impl Gripper for RigRobot<'_> {
    fn command_gripper(&mut self, close: bool) -> Result<()> {
        match self.gripper.as_deref_mut() {
            Some(g) => g.command_gripper(close),
            None => NoGripper.command_gripper(close),
        }
    }

    fn gripper_state(&self) -> Result<GripperState> {
        match self.gripper.as_deref() {
            Some(g) => g.gripper_state(),
            None => NoGripper.gripper_state(),
        }
    }

    fn detects_objects(&self) -> bool {
        self.gripper
            .as_deref()
            .is_some_and(Gripper::detects_objects)
    }
}

impl Robot for RigRobot<'_> {}

/// A camera that hands the loop the one frame the runtime took from the real camera this
/// period.
pub(crate) struct TakenFrame<'a> {
    pub(crate) camera: &'a (dyn Camera + Send),
    pub(crate) frame: Option<hvs_control::robot::Frame>,
}

impl Camera for TakenFrame<'_> {
    fn intrinsics(&self) -> hvs_control::camera::Intrinsics {
        self.camera.intrinsics()
    }

    fn distortion(&self) -> Option<hvs_control::distortion::Distortion> {
        self.camera.distortion()
    }

    fn latest_frame(&mut self) -> Result<Option<hvs_control::robot::Frame>> {
        Ok(self.frame.take())
    }
}
