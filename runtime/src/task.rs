//! What a run does: the servo-and-grasp task, described as data ([`TaskSpec`]) by whoever knows
//! the scene (a scenario, robot.toml), and built into hvs-control's [`GraspTask`] here.

use hvs_control::camera::Intrinsics;
use hvs_control::grasp::{GraspSettings, GraspTask};
use hvs_control::kinematics::{ArmJoints, BasePose, MobileManipulator};
use hvs_control::law::{Law, ServoLaw};
use hvs_control::saturation::VelocityLimits;
use hvs_control::servo_loop::{ServoConfig, ServoLoop, ServoTarget};
use hvs_control::vision::MarkerModel;
use nalgebra::Isometry3;

/// How to run an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOptions {
    /// The law.
    pub law: Law,
    /// Filter the gripper pose with the Kalman filter (the paper does).
    pub kalman: bool,
}

impl EpisodeOptions {
    /// The paper's set-up for `law`.
    pub fn new(law: Law) -> Self {
        Self { law, kalman: true }
    }
}

/// The servo-and-grasp task as the controller believes the scene to be.
#[derive(Debug, Clone)]
pub struct TaskSpec {
    /// The robot as the controller models it (its camera mount as calibrated or believed).
    pub model: MobileManipulator,
    /// The marker.
    pub marker: MarkerModel,
    /// Where the marker is (as the controller believes).
    pub world_from_marker: Isometry3<f64>,
    /// The grasp configuration: the base pose and the joints at the grasp.
    pub goal_base: BasePose,
    /// The joints at the grasp.
    pub goal_joints: ArmJoints,
    /// The camera's intrinsics as the controller believes them.
    pub intrinsics: Intrinsics,
    /// The law with its gains.
    pub law: ServoLaw,
    /// Its name.
    pub law_name: Law,
    /// Velocity limits of the command.
    pub limits: VelocityLimits,
    /// The control period (s).
    pub period_secs: f64,
    /// How long the loop may servo on its filter's prediction without a measurement (s).
    pub coast_secs: f64,
    /// The pre-grasp standoff (m; 0 servos straight to the grasp pose).
    pub standoff_m: f64,
    /// Filter the gripper pose with the Kalman filter.
    pub kalman: bool,
}

impl TaskSpec {
    /// The task: the servo loop aimed at the grasp pose of the goal configuration (through a
    /// pre-grasp way point when `standoff_m` > 0), then the grasp.
    pub fn grasp_task(&self) -> GraspTask {
        let target = ServoTarget::from_configuration(
            &self.model,
            &self.marker,
            &self.world_from_marker,
            &self.goal_base,
            &self.goal_joints,
            &self.intrinsics,
        );
        let mut config = ServoConfig::paper(self.limits);
        config.law = self.law;
        config.period_secs = self.period_secs;
        config.coast_secs = self.coast_secs;
        config.max_frame_age_secs = 2.0 * self.period_secs;
        if !self.kalman {
            config.kalman = None;
        }
        let servo = ServoLoop::new(config, self.model.clone(), self.marker.clone(), target);
        let grasp = GraspSettings {
            standoff_m: self.standoff_m,
            ..GraspSettings::default()
        };
        GraspTask::new(servo, grasp, &self.intrinsics)
    }
}
