//! The servo loop of Fig. 3, generic over [`Robot`] and [`Camera`]: the simulator and a real
//! robot run the same code.
//!
//! Each control period: the newest frame → marker detection → planar pose → frame chain
//! (Eqs. 50-54) → Kalman filter (Eqs. 41-49) → errors e_p, e_i → the law (IBVS, PBVS or HVS)
//! → J⁺ (Eq. 34) → saturation → command. Ground truth never enters.
//!
//! Safety: when the marker is not seen, or any number is not finite, the robot is stopped that
//! same period and the step says why; servoing resumes when the marker is seen again, until
//! `marker_timeout_secs` have passed, then the loop fails. The grasp pose is reached when the
//! position error, the rotation error and the image error are all below [`GraspCriterion`].

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, Vector2, Vector3};

use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::frames;
use crate::ibvs::ImagePoints;
use crate::kalman::{KalmanSettings, PoseKalmanFilter};
use crate::kinematics::{ArmJoints, BasePose, Command, GlobalJacobianMatrix, MobileManipulator};
use crate::law::{LawOutput, ServoInputs, ServoLaw, joint_command};
use crate::pinv::PseudoInverseMethod;
use crate::robot::{Camera, Robot};
use crate::saturation::{VelocityLimits, saturate};
use crate::vision::{DetectorConfig, MarkerModel, PoseSettings, detect, solve_planar_pose};

/// When the grasp pose counts as reached (the paper states no criterion; errata 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspCriterion {
    /// Largest gripper position error (m) (default: 0.01).
    pub position_m: f64,
    /// Largest gripper rotation error θ (rad) (default: 0.03, about 1.7°).
    pub rotation_rad: f64,
    /// Largest RMS image error of the four points (px) (default: 8).
    pub pixel_rms: f64,
}

impl Default for GraspCriterion {
    fn default() -> Self {
        Self {
            position_m: 0.01,
            rotation_rad: 0.03,
            pixel_rms: 8.0,
        }
    }
}

/// Settings of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoConfig {
    /// The law (default: the paper's HVS, κ = λ = 0.1).
    pub law: ServoLaw,
    /// Control period (s) (default: 0.1, as the paper).
    pub period_secs: f64,
    /// How J is inverted (default: damped near singularities).
    pub pinv: PseudoInverseMethod,
    /// Velocity limits of the whole-body command.
    pub limits: VelocityLimits,
    /// Filter the gripper pose (default: yes).
    pub kalman: Option<KalmanSettings>,
    /// How long the marker may stay unseen before the loop gives up (s) (default: 2).
    pub marker_timeout_secs: f64,
    /// When to stop and grasp.
    pub grasp: GraspCriterion,
}

impl ServoConfig {
    /// The paper's settings with the given velocity limits.
    pub fn paper(limits: VelocityLimits) -> Self {
        Self {
            law: ServoLaw::paper_hybrid(),
            period_secs: 0.1,
            pinv: PseudoInverseMethod::SingularityDamped {
                threshold: 0.05,
                max_damping: 0.05,
            },
            limits,
            kalman: Some(KalmanSettings::default()),
            marker_timeout_secs: 2.0,
            grasp: GraspCriterion::default(),
        }
    }
}

/// What the loop is aiming at.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoTarget {
    /// Where the marker is (known, as in the paper: T_w2m).
    pub world_from_marker: Isometry3<f64>,
    /// The grasp pose of the gripper.
    pub world_from_goal: Isometry3<f64>,
    /// The four points and their depths as the camera sees them at the grasp pose.
    pub desired: ImagePoints,
}

impl ServoTarget {
    /// The target for reaching the arm configuration `q` with the base at `base`, as seen by a
    /// camera with intrinsics `k`.
    pub fn from_configuration(
        model: &MobileManipulator,
        marker: &MarkerModel,
        world_from_marker: &Isometry3<f64>,
        base: &BasePose,
        q: &ArmJoints,
        k: &Intrinsics,
    ) -> Self {
        let goal = model.kinematics(base, q);
        Self::from_gripper_pose(
            &goal.world_from_gripper,
            &model.camera_from_gripper(),
            marker,
            world_from_marker,
            k,
        )
    }

    /// The target for bringing the gripper to `world_from_goal`, with the camera mounted at
    /// `camera_from_gripper`.
    pub fn from_gripper_pose(
        world_from_goal: &Isometry3<f64>,
        camera_from_gripper: &Isometry3<f64>,
        marker: &MarkerModel,
        world_from_marker: &Isometry3<f64>,
        k: &Intrinsics,
    ) -> Self {
        let world_from_camera = world_from_goal * camera_from_gripper.inverse();
        let camera_from_marker = world_from_camera.inverse() * world_from_marker;
        Self {
            world_from_marker: *world_from_marker,
            world_from_goal: *world_from_goal,
            desired: view(&camera_from_marker, marker, k),
        }
    }

    /// The pre-grasp target: the same gripper orientation, `standoff` metres back along the
    /// horizontal direction of the gripper's approach axis (its z), so that the last part of the
    /// approach is a straight, level move that brings the open fingers around the object
    /// without the palm sweeping over the table. A vertical approach axis has no horizontal
    /// direction: the target is then `standoff` above the goal.
    pub fn pre_grasp(
        &self,
        standoff: f64,
        camera_from_gripper: &Isometry3<f64>,
        marker: &MarkerModel,
        k: &Intrinsics,
    ) -> Self {
        let approach = self.world_from_goal.rotation * Vector3::z();
        let horizontal = Vector3::new(approach.x, approach.y, 0.0);
        let back = if horizontal.norm() > 1e-6 {
            -horizontal.normalize() * standoff
        } else {
            Vector3::z() * standoff
        };
        let pre = Translation3::from(back) * self.world_from_goal;
        Self::from_gripper_pose(
            &pre,
            camera_from_gripper,
            marker,
            &self.world_from_marker,
            k,
        )
    }
}

fn view(camera_from_marker: &Isometry3<f64>, marker: &MarkerModel, k: &Intrinsics) -> ImagePoints {
    let p = marker
        .centres
        .map(|c| camera_from_marker * Point3::new(c.x, c.y, 0.0));
    ImagePoints {
        pixels: p.map(|q| k.project(&q)),
        depths: p.map(|q| q.z),
    }
}

/// How a step ended.
#[derive(Debug, Clone, PartialEq)]
pub enum StepStatus {
    /// Servoing: a command was sent.
    Servoing,
    /// The marker was not seen this period: the robot was stopped.
    MarkerLost {
        /// Why the detector found nothing.
        reason: String,
        /// Since when (s, robot clock).
        since_secs: f64,
    },
    /// A non-finite number appeared: the robot was stopped.
    NonFinite,
    /// The grasp pose is reached: the robot was stopped.
    Converged,
}

/// What one period did (for logs and plots).
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// How the step ended.
    pub status: StepStatus,
    /// The command sent (zero when stopped).
    pub command: Command,
    /// Camera-only gripper pose (Eq. 51), when the marker was seen.
    pub raw_gripper: Option<Isometry3<f64>>,
    /// Filtered gripper pose.
    pub estimated_gripper: Option<Isometry3<f64>>,
    /// Base pose from the frame chain (Eqs. 50, 54).
    pub base: Option<BasePose>,
    /// Detected points (px).
    pub points: Option<[Vector2<f64>; 4]>,
    /// The law's errors and twist.
    pub law: Option<LawOutput>,
    /// Smallest singular value of the global Jacobian.
    pub jacobian_sigma_min: f64,
    /// Wall-clock time spent in each stage of this period.
    pub timing: StepTiming,
}

/// Wall-clock seconds one period spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTiming {
    /// Marker detection.
    pub detect_secs: f64,
    /// Planar pose.
    pub pose_secs: f64,
    /// Frame chain, Kalman filter, law, J⁺, saturation and the command.
    pub control_secs: f64,
}

impl std::ops::AddAssign for StepTiming {
    fn add_assign(&mut self, rhs: Self) {
        self.detect_secs += rhs.detect_secs;
        self.pose_secs += rhs.pose_secs;
        self.control_secs += rhs.control_secs;
    }
}

/// The loop's state between periods.
#[derive(Debug, Clone)]
pub struct ServoLoop {
    config: ServoConfig,
    model: MobileManipulator,
    marker: MarkerModel,
    target: ServoTarget,
    detector: DetectorConfig,
    filter: Option<PoseKalmanFilter>,
    previous_pose: Option<Isometry3<f64>>,
    lost_since: Option<f64>,
    /// The global Jacobian at the last period's configuration and the rates measured then
    /// (encoders and wheel odometry), for the filter's prediction.
    last_jacobian: Option<GlobalJacobianMatrix>,
    last_rates: Command,
    last_stamp: Option<f64>,
}

impl ServoLoop {
    /// A loop for `model` servoing to `target` on `marker`.
    pub fn new(
        config: ServoConfig,
        model: MobileManipulator,
        marker: MarkerModel,
        target: ServoTarget,
    ) -> Self {
        Self {
            config,
            model,
            marker,
            target,
            detector: DetectorConfig::default(),
            filter: None,
            previous_pose: None,
            lost_since: None,
            last_jacobian: None,
            last_rates: Command::zeros(),
            last_stamp: None,
        }
    }

    /// The target.
    pub fn target(&self) -> &ServoTarget {
        &self.target
    }

    /// Aims at a new target from the next period on (the filter and pose tracking carry over).
    pub fn set_target(&mut self, target: ServoTarget) {
        self.target = target;
    }

    /// Changes when the target counts as reached, from the next period on.
    pub fn set_criterion(&mut self, criterion: GraspCriterion) {
        self.config.grasp = criterion;
    }

    /// The settings.
    pub fn config(&self) -> &ServoConfig {
        &self.config
    }

    /// The robot model.
    pub fn model(&self) -> &MobileManipulator {
        &self.model
    }

    /// The marker.
    pub fn marker(&self) -> &MarkerModel {
        &self.marker
    }

    fn stop(
        &mut self,
        robot: &mut dyn Robot,
        status: StepStatus,
        sigma: f64,
        timing: StepTiming,
    ) -> Result<StepReport> {
        robot.stop()?;
        Ok(StepReport {
            status,
            command: Command::zeros(),
            raw_gripper: None,
            estimated_gripper: self.filter.as_ref().map(PoseKalmanFilter::pose),
            base: None,
            points: None,
            law: None,
            jacobian_sigma_min: sigma,
            timing,
        })
    }

    /// One control period. Errors are the robot's or camera's own (a driver failure); everything
    /// the loop itself can meet ends in a [`StepStatus`].
    pub fn step(&mut self, robot: &mut dyn Robot, camera: &mut dyn Camera) -> Result<StepReport> {
        let joints = robot.joint_state()?;
        let odometry = robot.odometry()?;
        let measured = {
            let mut m = Command::zeros();
            m.fixed_rows_mut::<6>(0).copy_from(&joints.velocities);
            m[6] = odometry.omega;
            m[7] = odometry.v;
            m
        };
        let now = joints.stamp_secs;
        let k = camera.intrinsics();
        let mut timing = StepTiming::default();
        let Some(frame) = camera.latest_frame()? else {
            return self.lost(robot, now, "no new camera frame".into(), timing);
        };
        let clock = Instant::now();
        let found = detect(&frame.image, &self.marker, &self.detector);
        timing.detect_secs = clock.elapsed().as_secs_f64();
        let found = match found {
            Ok(found) => found,
            Err(reason) => return self.lost(robot, now, reason.to_string(), timing),
        };
        let clock = Instant::now();
        let pose = match solve_planar_pose(
            &self.marker.centres,
            &found.points,
            &k,
            self.previous_pose.as_ref(),
            &PoseSettings::default(),
        ) {
            Ok(p) => p,
            Err(e) => return self.lost(robot, now, e.to_string(), timing),
        };
        timing.pose_secs = clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        self.lost_since = None;
        self.previous_pose = Some(pose.camera_from_marker);
        let camera_from_gripper = self.model.camera_from_gripper();
        // Eq. (51): the camera-only gripper pose.
        let raw = frames::world_from_gripper(
            &self.target.world_from_marker,
            &pose.camera_from_marker,
            &camera_from_gripper,
        );
        // Eqs. (41)-(49): predict with the last command, correct with the camera.
        let dt = self
            .last_stamp
            .map_or(self.config.period_secs, |t| (now - t).max(0.0));
        self.last_stamp = Some(now);
        let estimate = match &self.config.kalman {
            None => raw,
            Some(settings) => {
                let filter = match self.filter.as_mut() {
                    Some(f) => f,
                    None => self.filter.insert(PoseKalmanFilter::new(&raw, settings)?),
                };
                // The odometry prediction: the rates measured by the encoders and the wheels at
                // both ends of the interval (trapezoid), through the Jacobian of Eq. (17). The
                // commanded rates would do on an ideal robot; a real base lags its command.
                if let Some(j) = &self.last_jacobian {
                    let rates = 0.5 * (self.last_rates + measured);
                    filter.predict(&(j * rates), dt);
                }
                filter.correct(&raw);
                filter.pose()
            }
        };
        // Eqs. (50), (54): the base pose from the view and the arm's kinematics.
        let arm_base_from_gripper = self.model.arm_base_from_gripper(&joints.positions);
        let base = frames::base_pose_from_view(
            &estimate,
            &arm_base_from_gripper,
            self.model.base_from_arm_base(),
        );
        let kin = self.model.kinematics(&base, &joints.positions);
        let world_from_camera = estimate * camera_from_gripper.inverse();
        let current = {
            let depths = self
                .marker
                .centres
                .map(|c| (pose.camera_from_marker * Point3::new(c.x, c.y, 0.0)).z);
            ImagePoints {
                pixels: found.points,
                depths,
            }
        };
        let out = self.config.law.gripper_twist(&ServoInputs {
            world_from_gripper: &estimate,
            world_from_goal: &self.target.world_from_goal,
            world_from_camera: &world_from_camera,
            camera_from_gripper: &camera_from_gripper,
            current: &current,
            desired: &self.target.desired,
            intrinsics: &k,
        });
        let (command, sigma) =
            joint_command(&kin.global_jacobian, &out.gripper_twist, self.config.pinv);
        let g = &self.config.grasp;
        let reached = out.position_error() < g.position_m
            && out.rotation_error() < g.rotation_rad
            && out.pixel_rms() < g.pixel_rms;
        let report = |status, command, timing| StepReport {
            status,
            command,
            raw_gripper: Some(raw),
            estimated_gripper: Some(estimate),
            base: Some(base),
            points: Some(found.points),
            law: Some(out.clone()),
            jacobian_sigma_min: sigma,
            timing,
        };
        if reached {
            robot.stop()?;
            timing.control_secs = clock.elapsed().as_secs_f64();
            return Ok(report(StepStatus::Converged, Command::zeros(), timing));
        }
        let command = match saturate(&command, &self.config.limits) {
            Ok((c, _)) => c,
            Err(Error::NonFinite { .. }) => {
                return self.stop(robot, StepStatus::NonFinite, sigma, timing);
            }
            Err(e) => return Err(e),
        };
        robot.command(&command)?;
        self.last_jacobian = Some(kin.global_jacobian);
        self.last_rates = measured;
        timing.control_secs = clock.elapsed().as_secs_f64();
        Ok(report(StepStatus::Servoing, command, timing))
    }

    fn lost(
        &mut self,
        robot: &mut dyn Robot,
        now: f64,
        reason: String,
        timing: StepTiming,
    ) -> Result<StepReport> {
        let since = *self.lost_since.get_or_insert(now);
        if now - since > self.config.marker_timeout_secs {
            robot.stop()?;
            return Err(Error::MarkerLost {
                reason,
                secs: now - since,
            });
        }
        self.last_stamp = Some(now);
        self.stop(
            robot,
            StepStatus::MarkerLost {
                reason,
                since_secs: since,
            },
            f64::NAN,
            timing,
        )
    }
}
