//! How the controller sees a robot: small capability traits that the simulator and a real
//! robot's drivers both implement, so the servo loop cannot tell them apart (as arci's).
//!
//! - [`Arm`]: joint encoders and joint-velocity commands.
//! - [`MobileBase`]: wheel odometry and (v, ω) commands.
//! - [`Gripper`]: open / close and its state.
//! - [`Robot`]: all three, plus the whole-body command `(θ̇1..θ̇6, ω, v)` and a stop.
//! - [`Camera`]: frames with timestamps and the intrinsics they were taken with.
//!
//! Faults come back as [`crate::Error::Device`], structured (which device, what kind), so that
//! whoever runs the loop decides the stop from the fault itself. Each trait's optional methods
//! (with defaults) are what a real-time runtime asks of a driver: a stop that the controller
//! itself carries out, a handle that stops the arm from another thread (a panic hook), the
//! controller's acknowledgement of a command, a common time origin for the stamps.
//!
//! [`DummyRobot`] is a kinematic test double; [`VelocityLimiter`] wraps any robot and saturates
//! its commands (direction kept), and is a robot itself.

use std::sync::Arc;
use std::time::{Duration, Instant};

use image::{GrayImage, RgbImage};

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
    /// Whether the fingers stopped on an object, for a gripper that detects it (a Robotiq:
    /// `Some(true)` stopped on one while closing, `Some(false)` at the position asked for);
    /// `None` while they move, or for a gripper that does not say (then the opening tells).
    pub object_detected: Option<bool>,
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
    /// The same frame in colour, when the camera keeps it (for saving and recording; the
    /// loop reads `image`).
    pub colour: Option<RgbImage>,
}

impl Frame {
    /// A grey frame exposed at `stamp_secs`.
    pub fn grey(stamp_secs: f64, sequence: u64, image: GrayImage) -> Self {
        Self {
            stamp_secs,
            sequence,
            image,
            colour: None,
        }
    }
}

/// Stops the arm from any thread (a panic hook): returns whether the stop went out.
pub type StopHandle = Arc<dyn Fn() -> bool + Send + Sync>;

/// An arm command as the driver sent it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentCommand {
    /// The joint speeds after the driver's own limits (rad/s).
    pub velocities: ArmJoints,
    /// When it was handed to the connection.
    pub at: Instant,
    /// Its sequence number on the wire, when the protocol numbers commands.
    pub sequence: Option<i64>,
}

/// Joint encoders and joint-velocity commands.
pub trait Arm {
    /// The latest encoder reading; an error when the arm cannot be used (its controller's
    /// safety state, stale data, a lost connection).
    fn joint_state(&self) -> Result<JointState>;
    /// Commands joint velocities (rad/s), held until the next command.
    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()>;
    /// Stops the arm as its controller stops it after a fault (default: zero velocities).
    fn stop_arm(&mut self) -> Result<()> {
        self.command_joint_velocities(&ArmJoints::zeros())
    }
    /// A handle that stops the arm from any thread, for a panic hook (default: none).
    fn stop_handle(&self) -> Option<StopHandle> {
        None
    }
    /// The last command as the driver sent it (default: unknown).
    fn last_sent(&self) -> Option<SentCommand> {
        None
    }
    /// Waits up to `timeout` for the controller to report the last command taken; returns
    /// when it was seen (default: the protocol has no such report, `None`).
    fn confirm_command(&mut self, timeout: Duration) -> Result<Option<Instant>> {
        let _ = timeout;
        Ok(None)
    }
    /// Puts the time origin of [`JointState::stamp_secs`] at `epoch` (a run's start) (default:
    /// the device keeps its own clock).
    fn set_epoch(&mut self, epoch: Instant) {
        let _ = epoch;
    }
    /// The fraction of the commanded joint speeds the arm's controller applies now, in
    /// [0, 1] (a UR's speed slider times its reduced-mode scaling), where it scales them
    /// itself (default: none, the speeds are applied as sent). The base is scaled with it, so
    /// that arm and base stay one motion.
    fn speed_scaling(&self) -> Option<f64> {
        None
    }
}

/// Wheel odometry and (v, ω) commands of a differential base.
pub trait MobileBase {
    /// The latest odometry; an error when it is stale or the base cannot be used.
    fn odometry(&self) -> Result<BaseOdometry>;
    /// Commands forward speed `v` (m/s) and turn rate `omega` (rad/s).
    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()>;
    /// Stops the base (default: a zero command).
    fn stop_base(&mut self) -> Result<()> {
        self.command_base_velocity(0.0, 0.0)
    }
    /// Odometry messages received so far, for drivers that count them (default: none).
    fn messages_received(&self) -> Option<u64> {
        None
    }
}

/// A parallel gripper with one actuated degree of freedom.
pub trait Gripper {
    /// Closes (`true`) or opens (`false`) the gripper.
    fn command_gripper(&mut self, close: bool) -> Result<()>;
    /// The gripper's state.
    fn gripper_state(&self) -> Result<GripperState>;
    /// The driver, for people (`"Robotiq 2F-85 at 10.0.0.2:63352"`) (default: `"gripper"`).
    fn driver(&self) -> String {
        "gripper".into()
    }
    /// Whether the gripper detects objects ([`GripperState::object_detected`] is `Some` once
    /// its fingers have stopped), so that a verdict is worth waiting for (default: no; the
    /// fingers' opening is all it reports).
    fn detects_objects(&self) -> bool {
        false
    }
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
    /// How old the newest frame the camera has delivered is at `now_secs` (s, the clock of
    /// [`Camera::set_epoch`]), taken or not: since it arrived for a driver, since its exposure
    /// for a simulated camera; `None` when none has come (default: the camera does not say).
    fn newest_frame_age_secs(&self, now_secs: f64) -> Option<f64> {
        let _ = now_secs;
        None
    }
    /// Puts the time origin of the frames' stamps at `epoch` (a run's start) (default: the
    /// camera keeps its own clock).
    fn set_epoch(&mut self, epoch: Instant) {
        let _ = epoch;
    }
    /// Keep each frame in colour too ([`Frame::colour`]), when the camera can (default: it
    /// cannot).
    fn keep_colour(&mut self, keep: bool) {
        let _ = keep;
    }
    /// The driver, for people (`"ROS 2 camera zed/image"`) (default: `"camera"`).
    fn driver(&self) -> String {
        "camera".into()
    }
}

// Boxed devices are devices (a robot assembled from configuration holds them boxed).
impl<A: Arm + ?Sized> Arm for Box<A> {
    fn joint_state(&self) -> Result<JointState> {
        (**self).joint_state()
    }
    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()> {
        (**self).command_joint_velocities(velocities)
    }
    fn stop_arm(&mut self) -> Result<()> {
        (**self).stop_arm()
    }
    fn stop_handle(&self) -> Option<StopHandle> {
        (**self).stop_handle()
    }
    fn last_sent(&self) -> Option<SentCommand> {
        (**self).last_sent()
    }
    fn confirm_command(&mut self, timeout: Duration) -> Result<Option<Instant>> {
        (**self).confirm_command(timeout)
    }
    fn set_epoch(&mut self, epoch: Instant) {
        (**self).set_epoch(epoch);
    }
    fn speed_scaling(&self) -> Option<f64> {
        (**self).speed_scaling()
    }
}

impl<B: MobileBase + ?Sized> MobileBase for Box<B> {
    fn odometry(&self) -> Result<BaseOdometry> {
        (**self).odometry()
    }
    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()> {
        (**self).command_base_velocity(v, omega)
    }
    fn stop_base(&mut self) -> Result<()> {
        (**self).stop_base()
    }
    fn messages_received(&self) -> Option<u64> {
        (**self).messages_received()
    }
}

impl<G: Gripper + ?Sized> Gripper for Box<G> {
    fn command_gripper(&mut self, close: bool) -> Result<()> {
        (**self).command_gripper(close)
    }
    fn gripper_state(&self) -> Result<GripperState> {
        (**self).gripper_state()
    }
    fn driver(&self) -> String {
        (**self).driver()
    }
    fn detects_objects(&self) -> bool {
        (**self).detects_objects()
    }
}

impl<C: Camera + ?Sized> Camera for Box<C> {
    fn intrinsics(&self) -> Intrinsics {
        (**self).intrinsics()
    }
    fn distortion(&self) -> Option<crate::distortion::Distortion> {
        (**self).distortion()
    }
    fn latest_frame(&mut self) -> Result<Option<Frame>> {
        (**self).latest_frame()
    }
    fn newest_frame_age_secs(&self, now_secs: f64) -> Option<f64> {
        (**self).newest_frame_age_secs(now_secs)
    }
    fn set_epoch(&mut self, epoch: Instant) {
        (**self).set_epoch(epoch);
    }
    fn keep_colour(&mut self, keep: bool) {
        (**self).keep_colour(keep);
    }
    fn driver(&self) -> String {
        (**self).driver()
    }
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
            object_detected: None,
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
    fn speed_scaling(&self) -> Option<f64> {
        self.inner.speed_scaling()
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
