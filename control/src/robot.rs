//! How the controller sees a robot: small capability traits that the simulator and a real
//! robot's drivers both implement, so the servo loop cannot tell them apart (as arci's).
//!
//! - [`Arm`]: joint encoders and joint-velocity commands.
//! - [`MobileBase`]: wheel odometry and (v, ω) commands.
//! - [`Gripper`]: open / close and its state.
//! - [`Robot`]: all three, plus the whole-body command `(θ̇1..θ̇6, ω, v)` and a stop.
//! - [`Camera`]: frames with timestamps and the intrinsics they were taken with.
//!
//! [`DummyRobot`] is a kinematic test double; [`VelocityLimiter`] wraps any robot and saturates
//! its commands (direction kept), and is a robot itself.

use image::GrayImage;

use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::kinematics::{ARM_DOF, ArmJoints, BasePose, Command};
use crate::saturation::{VelocityLimits, saturate};

/// A joint encoder reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// When it was read (s, the robot's clock).
    pub stamp_secs: f64,
    /// Joint positions (rad).
    pub positions: ArmJoints,
    /// Joint velocities (rad/s).
    pub velocities: ArmJoints,
}

/// Wheel-odometry dead reckoning of the base: it drifts when the wheels slip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseOdometry {
    /// When it was read (s).
    pub stamp_secs: f64,
    /// Integrated pose in the odometry frame (which starts at the base's initial pose).
    pub pose: BasePose,
    /// Forward speed v (m/s) from the wheels.
    pub v: f64,
    /// Turn rate ω (rad/s) from the wheels.
    pub omega: f64,
}

/// The gripper's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperState {
    /// Distance between the finger pads (m).
    pub opening_m: f64,
    /// Whether the last command was to close.
    pub closing: bool,
}

/// One camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// When it was exposed (s).
    pub stamp_secs: f64,
    /// Frame counter.
    pub sequence: u64,
    /// The grey image.
    pub image: GrayImage,
}

/// Joint encoders and joint-velocity commands.
pub trait Arm {
    /// The latest encoder reading.
    fn joint_state(&self) -> Result<JointState>;
    /// Commands joint velocities (rad/s), held until the next command.
    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()>;
}

/// Wheel odometry and (v, ω) commands of a differential base.
pub trait MobileBase {
    /// The latest odometry.
    fn odometry(&self) -> Result<BaseOdometry>;
    /// Commands forward speed `v` (m/s) and turn rate `omega` (rad/s).
    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()>;
}

/// A parallel gripper with one actuated degree of freedom.
pub trait Gripper {
    /// Closes (`true`) or opens (`false`) the gripper.
    fn command_gripper(&mut self, close: bool) -> Result<()>;
    /// The gripper's state.
    fn gripper_state(&self) -> Result<GripperState>;
}

/// A mobile manipulator: arm, base and gripper.
pub trait Robot: Arm + MobileBase + Gripper {
    /// The whole-body command in the paper's order `(θ̇1..θ̇6, ω, v)`.
    fn command(&mut self, command: &Command) -> Result<()> {
        if !command.iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite {
                what: "whole-body command",
            });
        }
        self.command_joint_velocities(&command.fixed_rows::<ARM_DOF>(0).into_owned())?;
        self.command_base_velocity(command[ARM_DOF + 1], command[ARM_DOF])
    }

    /// Stops arm and base (zero velocity).
    fn stop(&mut self) -> Result<()> {
        self.command(&Command::zeros())
    }
}

/// A camera that delivers frames.
pub trait Camera {
    /// The intrinsics of the frames.
    fn intrinsics(&self) -> Intrinsics;
    /// The lens distortion of the frames, when they are not undistorted images (default: none).
    /// The servo loop undistorts the points it detects.
    fn distortion(&self) -> Option<crate::distortion::Distortion> {
        None
    }
    /// The newest frame, `None` when no new frame has come since the last call.
    fn latest_frame(&mut self) -> Result<Option<Frame>>;
}

/// A kinematic test double: commands are followed exactly, odometry is exact.
#[derive(Debug, Clone, PartialEq)]
pub struct DummyRobot {
    /// Time (s).
    pub time_secs: f64,
    /// Joint positions.
    pub q: ArmJoints,
    /// Base pose.
    pub base: BasePose,
    /// The last command.
    pub command: Command,
    /// The last gripper command.
    pub gripper_closed: bool,
}

impl DummyRobot {
    /// A robot at rest at `base` with joints `q`.
    pub fn new(base: BasePose, q: ArmJoints) -> Self {
        Self {
            time_secs: 0.0,
            q,
            base,
            command: Command::zeros(),
            gripper_closed: false,
        }
    }

    /// Moves by the last command for `dt_secs` (joints by Euler, the base along its exact arc).
    pub fn step(&mut self, dt_secs: f64) {
        self.q += self.command.fixed_rows::<ARM_DOF>(0) * dt_secs;
        self.base = self
            .base
            .integrate(self.command[ARM_DOF + 1], self.command[ARM_DOF], dt_secs);
        self.time_secs += dt_secs;
    }
}

impl Arm for DummyRobot {
    fn joint_state(&self) -> Result<JointState> {
        Ok(JointState {
            stamp_secs: self.time_secs,
            positions: self.q,
            velocities: self.command.fixed_rows::<ARM_DOF>(0).into_owned(),
        })
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()> {
        self.command
            .fixed_rows_mut::<ARM_DOF>(0)
            .copy_from(velocities);
        Ok(())
    }
}

impl MobileBase for DummyRobot {
    fn odometry(&self) -> Result<BaseOdometry> {
        Ok(BaseOdometry {
            stamp_secs: self.time_secs,
            pose: self.base,
            v: self.command[ARM_DOF + 1],
            omega: self.command[ARM_DOF],
        })
    }

    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()> {
        self.command[ARM_DOF] = omega;
        self.command[ARM_DOF + 1] = v;
        Ok(())
    }
}

impl Gripper for DummyRobot {
    fn command_gripper(&mut self, close: bool) -> Result<()> {
        self.gripper_closed = close;
        Ok(())
    }

    fn gripper_state(&self) -> Result<GripperState> {
        Ok(GripperState {
            opening_m: if self.gripper_closed { 0.0 } else { 0.085 },
            closing: self.gripper_closed,
        })
    }
}

impl Robot for DummyRobot {}

/// A safety decorator: saturates every whole-body command to `limits` (keeping its direction)
/// before passing it on. Direct joint or base commands are saturated on their own.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityLimiter<R> {
    inner: R,
    limits: VelocityLimits,
}

impl<R> VelocityLimiter<R> {
    /// Wraps `inner`.
    pub fn new(inner: R, limits: VelocityLimits) -> Self {
        Self { inner, limits }
    }

    /// The wrapped robot.
    pub fn inner(&self) -> &R {
        &self.inner
    }

    /// The wrapped robot, mutably.
    pub fn inner_mut(&mut self) -> &mut R {
        &mut self.inner
    }
}

impl<R: Robot> Arm for VelocityLimiter<R> {
    fn joint_state(&self) -> Result<JointState> {
        self.inner.joint_state()
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()> {
        let mut c = Command::zeros();
        c.fixed_rows_mut::<ARM_DOF>(0).copy_from(velocities);
        let (c, _) = saturate(&c, &self.limits)?;
        self.inner
            .command_joint_velocities(&c.fixed_rows::<ARM_DOF>(0).into_owned())
    }
}

impl<R: Robot> MobileBase for VelocityLimiter<R> {
    fn odometry(&self) -> Result<BaseOdometry> {
        self.inner.odometry()
    }

    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()> {
        let mut c = Command::zeros();
        c[ARM_DOF] = omega;
        c[ARM_DOF + 1] = v;
        let (c, _) = saturate(&c, &self.limits)?;
        self.inner.command_base_velocity(c[ARM_DOF + 1], c[ARM_DOF])
    }
}

impl<R: Robot> Gripper for VelocityLimiter<R> {
    fn command_gripper(&mut self, close: bool) -> Result<()> {
        self.inner.command_gripper(close)
    }

    fn gripper_state(&self) -> Result<GripperState> {
        self.inner.gripper_state()
    }
}

impl<R: Robot> Robot for VelocityLimiter<R> {
    fn command(&mut self, command: &Command) -> Result<()> {
        let (c, _) = saturate(command, &self.limits)?;
        self.inner.command(&c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traits_are_object_safe_and_the_dummy_follows_commands() {
        let mut robot = DummyRobot::new(BasePose::new(0.0, 0.0, 0.0), ArmJoints::zeros());
        let r: &mut dyn Robot = &mut robot;
        let mut cmd = Command::zeros();
        cmd[0] = 0.5;
        cmd[7] = 1.0;
        r.command(&cmd).expect("finite");
        robot.step(0.1);
        assert!((robot.q[0] - 0.05).abs() < 1e-12);
        assert!((robot.base.x - 0.1).abs() < 1e-12);
        let r: &mut dyn Robot = &mut robot;
        r.stop().expect("stop");
        assert_eq!(r.odometry().expect("odometry").v, 0.0);
        cmd[3] = f64::NAN;
        assert!(r.command(&cmd).is_err());
    }

    #[test]
    fn limiter_scales_the_whole_command() {
        let limits = VelocityLimits::new([1.0; 6], 0.5, 0.5).expect("valid");
        let mut robot = VelocityLimiter::new(
            DummyRobot::new(BasePose::default(), ArmJoints::zeros()),
            limits,
        );
        let mut cmd = Command::zeros();
        cmd[0] = 4.0; // 4x over its limit
        cmd[7] = 1.0; // 2x over
        robot.command(&cmd).expect("finite");
        let sent = robot.inner().command;
        assert!(
            (sent[0] - 1.0).abs() < 1e-12 && (sent[7] - 0.25).abs() < 1e-12,
            "{sent}"
        );
    }
}
