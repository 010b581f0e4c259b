//! The simulation's devices: hvs-control's traits over the shared world and camera.

use hvs_control::kinematics::ArmJoints;
use hvs_control::robot::{
    Arm, BaseOdometry, Camera, Frame, Gripper, GripperState, JointState, MobileBase,
};

use super::SimHandle;

/// One simulated device (the arm, the base or the gripper of the world).
pub(super) struct SimDevice(pub(super) SimHandle);

impl Arm for SimDevice {
    fn joint_state(&self) -> hvs_control::Result<JointState> {
        self.0.lock().world.joint_state()
    }

    fn command_joint_velocities(&mut self, velocities: &ArmJoints) -> hvs_control::Result<()> {
        self.0.lock().world.command_joint_velocities(velocities)
    }
}

impl MobileBase for SimDevice {
    fn odometry(&self) -> hvs_control::Result<BaseOdometry> {
        self.0.lock().world.odometry()
    }

    fn command_base_velocity(&mut self, v: f64, omega: f64) -> hvs_control::Result<()> {
        self.0.lock().world.command_base_velocity(v, omega)
    }
}

impl Gripper for SimDevice {
    fn command_gripper(&mut self, close: bool) -> hvs_control::Result<()> {
        self.0.lock().world.command_gripper(close)
    }

    fn gripper_state(&self) -> hvs_control::Result<GripperState> {
        self.0.lock().world.gripper_state()
    }

    fn driver(&self) -> String {
        "simulated fingers".into()
    }
}

/// The simulated camera.
pub(super) struct SimCameraDevice {
    pub(super) sim: SimHandle,
    pub(super) intrinsics: hvs_control::camera::Intrinsics,
    pub(super) distortion: Option<hvs_control::distortion::Distortion>,
}

impl Camera for SimCameraDevice {
    fn intrinsics(&self) -> hvs_control::camera::Intrinsics {
        self.intrinsics
    }

    fn distortion(&self) -> Option<hvs_control::distortion::Distortion> {
        self.distortion
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        match self.sim.lock().camera.as_mut() {
            Some(c) => c.latest_frame(),
            None => Ok(None),
        }
    }

    fn newest_frame_age_secs(&self, now_secs: f64) -> Option<f64> {
        let sim = self.sim.lock();
        sim.camera
            .as_ref()?
            .newest_delivered_stamp()
            .map(|t| now_secs - t)
    }

    fn keep_colour(&mut self, keep: bool) {
        if let Some(c) = self.sim.lock().camera.as_mut() {
            c.keep_colour(keep);
        }
    }

    fn driver(&self) -> String {
        "simulated camera".into()
    }
}
