//! [`DryRun`]: a decorator that reads a device and sends it nothing that moves it.

use std::time::{Duration, Instant};

use hvs_control::kinematics::ArmJoints;
use hvs_control::robot::{
    Arm, BaseOdometry, Gripper, GripperState, JointState, MobileBase, SentCommand, StopHandle,
};
use hvs_control::{DeviceFault, DeviceKind, FaultKind, Result};

/// Wraps a device for a dry run: its readings pass through; an arm's commands are taken and
/// dropped (the run logs what would have been sent), its stop is not sent (a dry run sends
/// nothing: [`Arm::stop_arm`] is a [`FaultKind::Refused`] fault, so a stop reports it did not
/// go out); a base is commanded to rest whatever is asked; a gripper is left as it is.
#[derive(Debug)]
pub struct DryRun<D> {
    inner: D,
}

impl<D> DryRun<D> {
    /// Wraps `inner`.
    pub fn new(inner: D) -> Self {
        Self { inner }
    }

    /// The wrapped device.
    pub fn inner(&self) -> &D {
        &self.inner
    }
}

impl<A: Arm> Arm for DryRun<A> {
    fn joint_state(&self) -> Result<JointState> {
        self.inner.joint_state()
    }

    fn command_joint_velocities(&mut self, _velocities: &ArmJoints) -> Result<()> {
        Ok(())
    }

    fn stop_arm(&mut self) -> Result<()> {
        Err(DeviceFault::new(
            DeviceKind::Arm,
            FaultKind::Refused,
            "dry run",
            "nothing is sent to the arm",
        )
        .into())
    }

    fn stop_handle(&self) -> Option<StopHandle> {
        None
    }

    fn last_sent(&self) -> Option<SentCommand> {
        None
    }

    fn confirm_command(&mut self, _timeout: Duration) -> Result<Option<Instant>> {
        Ok(None)
    }

    fn set_epoch(&mut self, epoch: Instant) {
        self.inner.set_epoch(epoch);
    }

    fn speed_scaling(&self) -> Option<f64> {
        self.inner.speed_scaling()
    }
}

impl<B: MobileBase> MobileBase for DryRun<B> {
    fn odometry(&self) -> Result<BaseOdometry> {
        self.inner.odometry()
    }

    /// The base is told to rest, whatever the loop asks.
    fn command_base_velocity(&mut self, _v: f64, _omega: f64) -> Result<()> {
        self.inner.command_base_velocity(0.0, 0.0)
    }

    fn stop_base(&mut self) -> Result<()> {
        self.inner.stop_base()
    }

    fn messages_received(&self) -> Option<u64> {
        self.inner.messages_received()
    }
}

impl<G: Gripper> Gripper for DryRun<G> {
    fn command_gripper(&mut self, _close: bool) -> Result<()> {
        Ok(())
    }

    fn gripper_state(&self) -> Result<GripperState> {
        self.inner.gripper_state()
    }

    fn driver(&self) -> String {
        self.inner.driver()
    }

    fn detects_objects(&self) -> bool {
        self.inner.detects_objects()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hvs_control::kinematics::BasePose;
    use hvs_control::robot::DummyRobot;

    #[test]
    fn a_dry_run_sends_nothing_that_moves() {
        let mut d = DryRun::new(DummyRobot::new(BasePose::default(), ArmJoints::zeros()));
        let mut qd = ArmJoints::zeros();
        qd[0] = 0.3;
        d.command_joint_velocities(&qd).expect("taken");
        d.command_base_velocity(0.5, 0.1).expect("taken");
        d.command_gripper(true).expect("taken");
        assert_eq!(d.inner().command, hvs_control::kinematics::Command::zeros());
        assert!(!d.inner().gripper_closed);
        assert!(d.stop_arm().is_err(), "a dry run's stop is not sent");
        assert!(d.stop_handle().is_none());
    }
}
