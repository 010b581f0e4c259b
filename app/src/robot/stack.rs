//! The robot the loop drives in `hvs robot`: the UR arm over RTDE, and the simulated base and
//! gripper of the local world (real ones come behind the same traits), with the joint-limit
//! guard and the dry run in between. Every fault is kept, structured, for the session to stop
//! on in the same period.

use std::time::{Duration, Instant};

use hvs_control::kinematics::{ARM_DOF, ArmJoints, BasePose};
use hvs_control::robot::{Arm, BaseOdometry, Gripper, GripperState, JointState, MobileBase, Robot};
use hvs_hardware::ros2::RosBase;
use hvs_hardware::ur::{ArmState, UrArm, UrArmConfig};
use hvs_sim::SimWorld;

use super::{RobotConfig, StopKind};

/// Stops the arm before a joint reaches its position limit: a command that would bring a joint
/// within `margin_rad` of a limit within `lookahead_s`, moving towards it, is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct JointGuard {
    /// `[lower, upper]` of each joint (rad).
    pub limits: [[f64; 2]; ARM_DOF],
    /// How close to a limit a joint may come (rad).
    pub margin_rad: f64,
    /// How far ahead the guard looks at the commanded speed (s).
    pub lookahead_s: f64,
}

impl JointGuard {
    /// Why `qd` (rad/s) from `q` (rad) is refused, if it is.
    pub fn check(&self, q: &[f64; ARM_DOF], qd: &[f64; ARM_DOF]) -> Option<String> {
        for (j, ([lo, hi], (&q, &qd))) in self.limits.iter().zip(q.iter().zip(qd)).enumerate() {
            let ahead = q + qd * self.lookahead_s;
            let (side, limit) = if qd > 0.0 && ahead > hi - self.margin_rad {
                ("upper", hi)
            } else if qd < 0.0 && ahead < lo + self.margin_rad {
                ("lower", lo)
            } else {
                continue;
            };
            return Some(format!(
                "joint {} at {q:.4} rad, commanded {qd:+.4} rad/s, would come within \
                 {:.3} rad of its {side} limit {limit:.4} rad in {:.2} s",
                j + 1,
                self.margin_rad,
                self.lookahead_s
            ));
        }
        None
    }
}

/// An arm command as it went out (or, in a dry run, would have).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentCommand {
    /// Joint speeds after the driver's limits (rad/s).
    pub qd: [f64; ARM_DOF],
    /// When it was handed to the RTDE connection.
    pub at: Instant,
    /// Its sequence number (`None` in a dry run: not sent).
    pub sequence: Option<i32>,
}

/// The classification of a driver error.
pub fn kind_of(e: &hvs_hardware::Error) -> StopKind {
    use hvs_hardware::Error as E;
    match e {
        E::ProtectiveStop => StopKind::ProtectiveStop,
        E::EmergencyStop { .. } => StopKind::EmergencyStop,
        E::SafetyStop { .. } | E::RobotNotRunning { .. } | E::ProgramNotRunning { .. } => {
            StopKind::ArmNotReady
        }
        E::StaleState { .. } => StopKind::StaleState,
        E::Stale { .. } | E::NoMessage { .. } => StopKind::StaleOdometry,
        E::NonFinite { .. } => StopKind::NonFinite,
        e if e.is_connection_lost() => StopKind::ConnectionLost,
        _ => StopKind::DeviceError,
    }
}

/// The arm's state with the safety checks of the run: all of them (a live run) or, in a dry
/// run, the connection and the state's age only (no program runs); its numbers must be finite.
pub fn checked_state(
    arm: &UrArm,
    dry_run: bool,
    stale_after: Duration,
) -> Result<ArmState, (StopKind, String)> {
    let fault = |e: hvs_hardware::Error| (kind_of(&e), format!("UR arm: {e}"));
    let state = if dry_run {
        let state = arm.state().map_err(fault)?;
        let age = state.received_at.elapsed();
        if age > stale_after {
            return Err(fault(hvs_hardware::Error::StaleState {
                age_ms: age.as_secs_f64() * 1e3,
                limit_ms: stale_after.as_secs_f64() * 1e3,
            }));
        }
        state
    } else {
        arm.check().map_err(fault)?
    };
    let all = state.actual_q.iter().chain(&state.actual_qd);
    if let Some(i) = all.clone().position(|x| !x.is_finite()) {
        let what = if i < ARM_DOF { "position" } else { "speed" };
        return Err((
            StopKind::NonFinite,
            format!(
                "UR arm: joint {} {what} reported as {}",
                i % ARM_DOF + 1,
                all.clone().nth(i).copied().unwrap_or(f64::NAN)
            ),
        ));
    }
    Ok(state)
}

/// A base over ROS 2 and the frame its odometry is in.
#[derive(Debug)]
pub struct DdsBase {
    /// The driver.
    pub base: RosBase,
    /// The odometry frame's pose in the local world: the base's first odometry put where the
    /// local world's base starts.
    pub world_from_odom: BasePose,
}

impl DdsBase {
    /// The odometry in the local world's frame, or why there is none (stale, none, unusable:
    /// the driver has sent a zero Twist).
    pub fn odometry(&self) -> Result<BaseOdometry, (StopKind, String)> {
        self.base
            .odometry()
            .map(|o| BaseOdometry {
                pose: compose(&self.world_from_odom, &o.pose),
                ..o
            })
            .map_err(|e| (kind_of(&e), format!("ROS 2 base: {e}")))
    }
}

/// `a * b` for planar poses: `b` (in frame `a`) in `a`'s parent frame.
pub fn compose(a: &BasePose, b: &BasePose) -> BasePose {
    let (s, c) = a.alpha.sin_cos();
    BasePose::new(
        a.x + c * b.x - s * b.y,
        a.y + s * b.x + c * b.y,
        a.alpha + b.alpha,
    )
}

/// The inverse of a planar pose.
pub fn inverse(a: &BasePose) -> BasePose {
    let (s, c) = a.alpha.sin_cos();
    BasePose::new(-c * a.x - s * a.y, s * a.x - c * a.y, -a.alpha)
}

/// The whole robot for one period of the loop.
pub struct Stack<'a> {
    /// The UR arm.
    pub arm: &'a mut UrArm,
    /// The local world: the simulated base and gripper (its arm mirrors the UR's, its base a
    /// ROS 2 base's odometry when there is one).
    pub world: &'a mut SimWorld,
    /// The base over ROS 2 (`None`: the local world's base).
    pub dds_base: Option<&'a DdsBase>,
    /// The session's clock: states are stamped in seconds since it.
    pub clock: Instant,
    /// Send nothing, log what would be sent.
    pub dry_run: bool,
    /// The joint-limit guard.
    pub guard: &'a JointGuard,
    /// Arm state older than this is a fault.
    pub stale_after: Duration,
    /// The arm command of this period.
    pub sent: Option<SentCommand>,
    /// The base command of this period `(v, ω)` (sent, or in a dry run, would be).
    pub base: Option<(f64, f64)>,
    /// The first fault met in this period (a cell: reads through `&self` find faults too).
    pub fault: std::cell::RefCell<Option<(StopKind, String)>>,
}

impl Stack<'_> {
    fn fail(&self, kind: StopKind, why: String) -> hvs_control::Error {
        let e = hvs_control::Error::Device {
            device: "robot".into(),
            message: why.clone(),
        };
        self.fault.borrow_mut().get_or_insert((kind, why));
        e
    }

    fn state(&self) -> hvs_control::Result<ArmState> {
        checked_state(self.arm, self.dry_run, self.stale_after).map_err(|(k, w)| self.fail(k, w))
    }
}

impl Arm for Stack<'_> {
    fn joint_state(&self) -> hvs_control::Result<JointState> {
        let state = checked_state(self.arm, self.dry_run, self.stale_after)
            .map_err(|(k, w)| self.fail(k, w))?;
        Ok(JointState {
            stamp_secs: state
                .received_at
                .saturating_duration_since(self.clock)
                .as_secs_f64(),
            positions: ArmJoints::from(state.actual_q),
            velocities: ArmJoints::from(state.actual_qd),
        })
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> hvs_control::Result<()> {
        let mut qd = [0.0; ARM_DOF];
        qd.copy_from_slice(velocities.as_slice());
        if let Some(j) = qd.iter().position(|x| !x.is_finite()) {
            let _ = self.arm.stop();
            return Err(self.fail(
                StopKind::NonFinite,
                format!("the loop commanded joint {} at {} rad/s", j + 1, qd[j]),
            ));
        }
        let state = self.state()?;
        if let Some(why) = self.guard.check(&state.actual_q, &qd) {
            if !self.dry_run {
                let _ = self.arm.stop();
            }
            return Err(self.fail(StopKind::JointLimit, why));
        }
        if self.dry_run {
            self.sent = Some(SentCommand {
                qd,
                at: Instant::now(),
                sequence: None,
            });
            return Ok(());
        }
        match self.arm.command_speeds(&qd) {
            Ok(report) => {
                self.sent = Some(SentCommand {
                    qd: report.sent,
                    at: Instant::now(),
                    sequence: Some(self.arm.sequence()),
                });
                Ok(())
            }
            Err(e) => Err(self.fail(kind_of(&e), format!("UR arm: {e}"))),
        }
    }
}

impl MobileBase for Stack<'_> {
    fn odometry(&self) -> hvs_control::Result<BaseOdometry> {
        match self.dds_base {
            None => self.world.odometry(),
            Some(b) => b.odometry().map_err(|(k, w)| self.fail(k, w)),
        }
    }

    fn command_base_velocity(&mut self, v: f64, omega: f64) -> hvs_control::Result<()> {
        if !(v.is_finite() && omega.is_finite()) {
            let _ = self.world.command_base_velocity(0.0, 0.0);
            if let Some(b) = self.dds_base {
                let _ = b.base.stop();
            }
            return Err(self.fail(
                StopKind::NonFinite,
                format!("the loop commanded the base at v = {v} m/s, ω = {omega} rad/s"),
            ));
        }
        self.base = Some((v, omega));
        match self.dds_base {
            // The local base mirrors the odometry (the session's slices), nothing else.
            Some(b) => {
                let (v, omega) = if self.dry_run { (0.0, 0.0) } else { (v, omega) };
                b.base
                    .command(v, omega)
                    .map_err(|e| self.fail(kind_of(&e), format!("ROS 2 base: {e}")))
            }
            None if self.dry_run => self.world.command_base_velocity(0.0, 0.0),
            None => self.world.command_base_velocity(v, omega),
        }
    }
}

impl Gripper for Stack<'_> {
    fn command_gripper(&mut self, close: bool) -> hvs_control::Result<()> {
        if self.dry_run {
            return Ok(());
        }
        self.world.command_gripper(close)
    }

    fn gripper_state(&self) -> hvs_control::Result<GripperState> {
        self.world.gripper_state()
    }
}

impl Robot for Stack<'_> {}

/// Connects to the UR of `c` (read-only in a dry run: no program is uploaded), every joint
/// speed limit times `speed_scale`; returns the arm, its first state and its address.
pub(super) fn connect_arm(
    c: &RobotConfig,
    model: &hvs_control::kinematics::MobileManipulator,
    dry_run: bool,
    speed_scale: f64,
) -> anyhow::Result<(UrArm, ArmState, String)> {
    let mut arm_config = UrArmConfig::new(c.arm.ur.clone()).with_limits_from(model.arm())?;
    arm_config.rtde_port = c.arm.rtde_port;
    arm_config.secondary_port = c.arm.secondary_port;
    arm_config.watchdog_hz = c.arm.watchdog_hz;
    arm_config.stale_after = Duration::from_secs_f64(c.safety.stale_state_s);
    arm_config.read_only = dry_run;
    for limit in &mut arm_config.joint_speed_limits {
        *limit *= speed_scale;
    }
    arm_config.validate()?;
    let addr = format!("{}:{}", c.arm.ur, c.arm.rtde_port);
    let arm = UrArm::connect(arm_config).map_err(|e| anyhow::anyhow!("UR arm at {addr}: {e}"))?;
    let state = arm
        .state()
        .map_err(|e| anyhow::anyhow!("UR arm at {addr}: {e}"))?;
    if let Some(j) = state.actual_q.iter().position(|x| !x.is_finite()) {
        anyhow::bail!(
            "UR arm at {addr}: joint {} reported at {}",
            j + 1,
            state.actual_q[j]
        );
    }
    Ok((arm, state, addr))
}

/// The joint-limit guard of `c` (its `[arm] joint_limits`, or the URDF's).
pub(super) fn joint_guard(
    c: &RobotConfig,
    model: &hvs_control::kinematics::MobileManipulator,
) -> JointGuard {
    JointGuard {
        limits: c.arm.joint_limits.unwrap_or_else(|| {
            std::array::from_fn(|j| {
                let l = model.arm().joints()[j].limits;
                [l.lower, l.upper]
            })
        }),
        margin_rad: c.safety.joint_limit_margin_rad,
        lookahead_s: c.safety.lookahead_s,
    }
}

/// Refuses to start with a joint outside its limits or within the guard's margin of one.
pub(super) fn check_start(
    guard: &JointGuard,
    q: &[f64; ARM_DOF],
    addr: &str,
) -> anyhow::Result<()> {
    if let Some(why) = guard.check(q, &[0.0; ARM_DOF]).or_else(|| {
        guard
            .limits
            .iter()
            .zip(q)
            .position(|([lo, hi], q)| q < lo || q > hi)
            .map(|j| {
                format!(
                    "joint {} at {:.4} rad is outside its limits {:?}",
                    j + 1,
                    q[j],
                    guard.limits[j]
                )
            })
    }) {
        anyhow::bail!("UR arm at {addr}: {why}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_poses_compose_and_invert() {
        let a = BasePose::new(1.0, -2.0, 0.7);
        let b = BasePose::new(0.3, 0.4, -0.2);
        let ab = compose(&a, &b);
        let back = compose(&inverse(&a), &ab);
        assert!(
            (back.x - b.x).abs() < 1e-12
                && (back.y - b.y).abs() < 1e-12
                && (back.alpha - b.alpha).abs() < 1e-12,
            "{back:?}"
        );
        // A quarter turn maps x onto y.
        let q = compose(&BasePose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2), &b);
        assert!(
            (q.x + 0.4).abs() < 1e-12 && (q.y - 0.3).abs() < 1e-12,
            "{q:?}"
        );
    }

    #[test]
    fn the_guard_refuses_moving_towards_a_limit_only() {
        let guard = JointGuard {
            limits: [[-1.0, 1.0]; ARM_DOF],
            margin_rad: 0.05,
            lookahead_s: 0.2,
        };
        let q = [0.9, 0.0, 0.0, 0.0, 0.0, -0.9];
        // 0.9 + 0.2 * 0.2 = 0.94 < 0.95: allowed; 0.9 + 0.3 * 0.2 = 0.96: refused.
        assert_eq!(guard.check(&q, &[0.2, 0.0, 0.0, 0.0, 0.0, 0.0]), None);
        let why = guard.check(&q, &[0.3, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(why.is_some_and(|w| w.starts_with("joint 1 ") && w.contains("upper limit")));
        // Moving away from a limit it is already close to is allowed.
        let near = [0.99, 0.0, 0.0, 0.0, 0.0, -0.99];
        assert_eq!(guard.check(&near, &[-1.0, 0.0, 0.0, 0.0, 0.0, 1.0]), None);
        let why = guard.check(&near, &[0.0, 0.0, 0.0, 0.0, 0.0, -0.01]);
        assert!(why.is_some_and(|w| w.starts_with("joint 6 ") && w.contains("lower limit")));
    }
}
