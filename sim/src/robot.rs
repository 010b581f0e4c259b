//! hvs-control's robot traits for the simulated robot: the servo loop drives [`SimWorld`]
//! exactly as it would drive the real one.

use hvs_control::Result;
use hvs_control::kinematics::{ARM_DOF, ArmJoints};
use hvs_control::robot::{Arm, BaseOdometry, Gripper, GripperState, JointState, MobileBase, Robot};

use crate::world::SimWorld;

impl Arm for SimWorld {
    /// Encoder readings with the scenario's noise (positions only; velocities as measured).
    fn joint_state(&self) -> Result<JointState> {
        let mut noise = self.noise.clone();
        let std = self.scenario.noise.encoder_std_rad;
        let readings: [(f64, f64); ARM_DOF] =
            std::array::from_fn(|i| self.joint_reading(self.arm[i]));
        Ok(JointState {
            stamp_secs: self.time_secs(),
            positions: ArmJoints::from_fn(|i, _| readings[i].0 + noise.gaussian(std)),
            velocities: ArmJoints::from_fn(|i, _| readings[i].1),
        })
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> Result<()> {
        if !velocities.iter().all(|x| x.is_finite()) {
            return Err(hvs_control::Error::NonFinite {
                what: "joint velocity command",
            });
        }
        self.command
            .fixed_rows_mut::<ARM_DOF>(0)
            .copy_from(velocities);
        Ok(())
    }
}

impl MobileBase for SimWorld {
    fn odometry(&self) -> Result<BaseOdometry> {
        Ok(self.odometry)
    }

    fn command_base_velocity(&mut self, v: f64, omega: f64) -> Result<()> {
        if !(v.is_finite() && omega.is_finite()) {
            return Err(hvs_control::Error::NonFinite {
                what: "base velocity command",
            });
        }
        self.command[ARM_DOF] = omega;
        self.command[ARM_DOF + 1] = v;
        Ok(())
    }
}

impl Gripper for SimWorld {
    fn command_gripper(&mut self, close: bool) -> Result<()> {
        self.gripper_closed = close;
        self.finger_target = None;
        self.apply_gripper();
        Ok(())
    }

    fn gripper_state(&self) -> Result<GripperState> {
        // Each finger's joint position is how far its pad moved in from fully open (85 mm).
        let (l, _) = self.joint_reading(self.fingers[0]);
        let (r, _) = self.joint_reading(self.fingers[1]);
        Ok(GripperState {
            opening_m: (0.085 - l - r).max(0.0),
            closing: self.gripper_closed,
            object_detected: None,
        })
    }
}

impl Robot for SimWorld {}
