//! [`JointLimitGuard`]: an arm decorator that keeps the joints off their position limits and
//! the numbers finite (as arci's `JointPositionLimiter` wraps any client and is one).

use std::time::{Duration, Instant};

use hvs_control::kinematics::{ArmJoints, SerialChain};
use hvs_control::robot::{Arm, JointState, SentCommand, StopHandle};
use hvs_control::{DeviceFault, DeviceKind, FaultKind, Result};

/// Wraps an arm: a reading with a non-finite number is a [`FaultKind::NonFinite`] fault; a
/// command with one, or one that would bring a joint within `margin_rad` of a limit within
/// `lookahead_secs` while moving towards it, is refused with the arm's own stop sent in its
/// place ([`FaultKind::NonFinite`], [`FaultKind::JointLimit`]).
#[derive(Debug)]
pub struct JointLimitGuard<A> {
    inner: A,
    limits: Vec<[f64; 2]>,
    margin_rad: f64,
    lookahead_secs: f64,
}

fn fault(kind: FaultKind, message: String) -> hvs_control::Error {
    DeviceFault::new(DeviceKind::Arm, kind, "joint-limit guard", message).into()
}

impl<A: Arm> JointLimitGuard<A> {
    /// Guards `inner` with `limits` (`[lower, upper]` per joint, rad).
    pub fn new(inner: A, limits: Vec<[f64; 2]>, margin_rad: f64, lookahead_secs: f64) -> Self {
        Self {
            inner,
            limits,
            margin_rad,
            lookahead_secs,
        }
    }

    /// The limits of `chain`'s joints (the robot description's).
    pub fn limits_of(chain: &SerialChain) -> Vec<[f64; 2]> {
        chain
            .joints()
            .iter()
            .map(|j| [j.limits.lower, j.limits.upper])
            .collect()
    }

    /// The guarded arm.
    pub fn inner(&self) -> &A {
        &self.inner
    }

    /// Why `qd` (rad/s) from `q` (rad) is refused, if it is.
    pub fn check(&self, q: &ArmJoints, qd: &ArmJoints) -> Option<String> {
        for (j, ([lo, hi], (&q, &qd))) in self.limits.iter().zip(q.iter().zip(qd)).enumerate() {
            let ahead = q + qd * self.lookahead_secs;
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
                self.lookahead_secs
            ));
        }
        None
    }

    /// Why the arm may not start at `q`: a joint outside its limits or within the margin of
    /// one.
    pub fn check_start(&self, q: &ArmJoints) -> Option<String> {
        let m = self.margin_rad;
        self.limits
            .iter()
            .zip(q.iter())
            .enumerate()
            .find_map(|(j, (&[lo, hi], &q))| {
                if q < lo || q > hi {
                    Some(format!(
                        "joint {} at {q:.4} rad is outside its limits [{lo:.4}, {hi:.4}] rad",
                        j + 1
                    ))
                } else if q < lo + m || q > hi - m {
                    Some(format!(
                        "joint {} at {q:.4} rad is within {m:.3} rad of its limits \
                         [{lo:.4}, {hi:.4}] rad: move it inside first",
                        j + 1
                    ))
                } else {
                    None
                }
            })
    }
}

/// The non-finite entry of a reading, if there is one.
fn non_finite(state: &JointState) -> Option<String> {
    let n = state.positions.len();
    let all = state.positions.iter().chain(state.velocities.iter());
    all.enumerate().find(|(_, x)| !x.is_finite()).map(|(i, x)| {
        let what = if i < n { "position" } else { "speed" };
        format!("joint {} {what} reported as {x}", i % n + 1)
    })
}

impl<A: Arm> Arm for JointLimitGuard<A> {
    fn joint_state(&self) -> Result<JointState> {
        let state = self.inner.joint_state()?;
        match non_finite(&state) {
            Some(why) => Err(fault(FaultKind::NonFinite, why)),
            None => Ok(state),
        }
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()> {
        if let Some(j) = velocities.iter().position(|x| !x.is_finite()) {
            let _ = self.inner.stop_arm();
            return Err(fault(
                FaultKind::NonFinite,
                format!(
                    "the loop commanded joint {} at {} rad/s",
                    j + 1,
                    velocities[j]
                ),
            ));
        }
        let state = self.joint_state()?;
        if let Some(why) = self.check(&state.positions, velocities) {
            let _ = self.inner.stop_arm();
            return Err(fault(FaultKind::JointLimit, why));
        }
        self.inner.command_joint_velocities(velocities)
    }

    fn stop_arm(&mut self) -> Result<()> {
        self.inner.stop_arm()
    }

    fn stop_handle(&self) -> Option<StopHandle> {
        self.inner.stop_handle()
    }

    fn last_sent(&self) -> Option<SentCommand> {
        self.inner.last_sent()
    }

    fn confirm_command(&mut self, timeout: Duration) -> Result<Option<Instant>> {
        self.inner.confirm_command(timeout)
    }

    fn set_epoch(&mut self, epoch: Instant) {
        self.inner.set_epoch(epoch);
    }

    fn speed_scaling(&self) -> Option<f64> {
        self.inner.speed_scaling()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hvs_control::kinematics::BasePose;
    use hvs_control::robot::DummyRobot;

    fn guard(q: [f64; 6]) -> JointLimitGuard<DummyRobot> {
        JointLimitGuard::new(
            DummyRobot::new(BasePose::default(), ArmJoints::from(q)),
            vec![[-1.0, 1.0]; 6],
            0.05,
            0.2,
        )
    }

    #[test]
    fn the_guard_refuses_moving_towards_a_limit_only() {
        let g = guard([0.9, 0.0, 0.0, 0.0, 0.0, -0.9]);
        let q = g.inner().q;
        let qd = |j: usize, v: f64| ArmJoints::from_fn(|i, _| if i == j { v } else { 0.0 });
        // 0.9 + 0.2 * 0.2 = 0.94 < 0.95: allowed; 0.9 + 0.3 * 0.2 = 0.96: refused.
        assert_eq!(g.check(&q, &qd(0, 0.2)), None);
        let why = g.check(&q, &qd(0, 0.3));
        assert!(why.is_some_and(|w| w.starts_with("joint 1 ") && w.contains("upper limit")));
        // Moving away from a limit it is already close to is allowed.
        let near = ArmJoints::from([0.99, 0.0, 0.0, 0.0, 0.0, -0.99]);
        assert_eq!(g.check(&near, &(-qd(0, 1.0) + qd(5, 1.0))), None);
        let why = g.check(&near, &qd(5, -0.01));
        assert!(why.is_some_and(|w| w.starts_with("joint 6 ") && w.contains("lower limit")));
        assert!(
            g.check_start(&near)
                .is_some_and(|w| w.starts_with("joint 1 ") && w.contains("within 0.050 rad")),
            "within the margin"
        );
        assert_eq!(g.check_start(&q), None);
        assert!(
            g.check_start(&ArmJoints::from([1.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
                .is_some_and(|w| w.contains("outside its limits"))
        );
    }

    #[test]
    fn a_refused_command_is_a_structured_fault_and_the_arm_is_stopped() {
        let mut g = guard([0.9, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let mut qd = ArmJoints::zeros();
        qd[0] = 0.2;
        g.command_joint_velocities(&qd)
            .expect("0.94 rad in 0.2 s: short of the margin");
        assert_eq!(g.inner().command[0], 0.2);
        qd[0] = 0.3;
        let Err(hvs_control::Error::Device(f)) = g.command_joint_velocities(&qd) else {
            panic!("not refused");
        };
        assert_eq!((f.device, f.kind), (DeviceKind::Arm, FaultKind::JointLimit));
        assert_eq!(g.inner().command[0], 0.0, "the stop went out in its place");
        qd[2] = f64::NAN;
        let Err(hvs_control::Error::Device(f)) = g.command_joint_velocities(&qd) else {
            panic!("not refused");
        };
        assert_eq!(f.kind, FaultKind::NonFinite);
    }
}
