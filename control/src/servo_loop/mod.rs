//! The servo loop of Fig. 3, generic over [`Robot`] and [`Camera`]: the simulator and a real
//! robot run the same code.
//!
//! Each control period: the newest frame → marker detection → planar pose → frame chain
//! (Eqs. 50-54) → Kalman filter (Eqs. 41-49) → errors e_p, e_i → the law (IBVS, PBVS or HVS)
//! → J⁺ (Eq. 34) → saturation → command. Ground truth never enters.
//!
//! The Kalman filter is predicted to the present every period from the measured joint and wheel
//! rates, and corrected with a frame at the time the frame was exposed (so a frame that arrives
//! late, or a camera slower than the loop, is used where it belongs). In a period without a
//! measurement (no new frame, a stale frame, the marker not found in it) the loop keeps servoing
//! on the prediction, the image term on the four points re-projected through it, for at most
//! [`ServoConfig::coast_secs`] and while the predicted position is certain enough.
//!
//! Safety: beyond that, or when any number is not finite, the robot is stopped that same period
//! and the step says why; servoing resumes when the marker is seen again, until
//! `marker_timeout_secs` have passed, then the loop fails. The grasp pose is reached when the
//! position error, the rotation error and the image error, measured in that period, are all below
//! [`GraspCriterion`].

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector2};

use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::frames;
use crate::ibvs::ImagePoints;
use crate::kalman::{KalmanSettings, PoseKalmanFilter};
use crate::kinematics::{Command, GlobalJacobianMatrix, MobileManipulator};
use crate::law::{LawOutput, ServoInputs, ServoLaw, joint_command};
use crate::pinv::PseudoInverseMethod;
use crate::robot::{Camera, Robot};
use crate::saturation::{VelocityLimits, saturate};
use crate::vision::{
    DetectorConfig, MarkerModel, MarkerTracker, PoseSettings, Search, solve_planar_pose,
};

pub use report::{StepReport, StepStatus, StepTiming};
pub use target::ServoTarget;

mod report;
mod target;

/// When the grasp pose counts as reached (the paper states no criterion; errata 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspCriterion {
    /// Largest gripper position error (m) (default: 0.01).
    pub position_m: f64,
    /// Largest gripper rotation error θ (rad) (default: 0.03, about 1.7°).
    pub rotation_rad: f64,
    /// Largest RMS image error of the four points (px) (default: 8).
    pub pixel_rms: f64,
    /// When a loop that stopped making progress near the target counts as there (default:
    /// [`StallCriterion::default`]; `None`: never).
    pub stall: Option<StallCriterion>,
}

impl Default for GraspCriterion {
    fn default() -> Self {
        Self {
            position_m: 0.01,
            rotation_rad: 0.03,
            pixel_rms: 8.0,
            stall: Some(StallCriterion::default()),
        }
    }
}

/// The target counts as reached when the servoing has stalled near it: for `window_secs` of
/// measured periods the position error stayed within `position_m` (rotation within
/// `rotation_rad`, image error within `pixel_rms`) and fell by less than `min_progress_m`.
///
/// An exponentially converging law never stalls in free space; it stalls when the target it
/// believes in cannot be reached: the fingers against the object when the calibration (camera
/// intrinsics, hand-eye, the marker's mounting) puts the believed goal a centimetre beyond the
/// true one, or when the image and pose targets of the hybrid law disagree by that much.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StallCriterion {
    /// How long the progress is watched (s) (default: 2).
    pub window_secs: f64,
    /// Least decrease of the position error over the window that counts as progress (m)
    /// (default: 0.001).
    pub min_progress_m: f64,
    /// Largest position error (m) (default: 0.03).
    pub position_m: f64,
    /// Largest rotation error θ (rad) (default: 0.06).
    pub rotation_rad: f64,
    /// Largest RMS image error (px) (default: 30).
    pub pixel_rms: f64,
}

impl Default for StallCriterion {
    fn default() -> Self {
        Self {
            window_secs: 2.0,
            min_progress_m: 0.001,
            position_m: 0.03,
            rotation_rad: 0.06,
            pixel_rms: 30.0,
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
    /// Filter the gripper pose (default: yes). Without it the loop cannot coast.
    pub kalman: Option<KalmanSettings>,
    /// How long the marker may stay unseen before the loop gives up (s) (default: 2).
    pub marker_timeout_secs: f64,
    /// How long the loop servos on the filter's prediction after the last measurement (s)
    /// (default: 0.3; 0 stops in the first period without one).
    pub coast_secs: f64,
    /// Largest standard deviation of the predicted gripper position (m, the largest axis) that
    /// the loop coasts on (default: 0.05).
    pub coast_max_position_std_m: f64,
    /// Frames older than this are not used (s) (default: 0.2, two periods).
    pub max_frame_age_secs: f64,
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
            coast_secs: 0.3,
            coast_max_position_std_m: 0.05,
            max_frame_age_secs: 0.2,
            grasp: GraspCriterion::default(),
        }
    }
}

/// A camera measurement of the gripper pose.
#[derive(Debug, Clone)]
struct Measurement {
    /// When the frame was exposed (s, robot clock).
    stamp_secs: f64,
    /// Eq. (51): the camera-only gripper pose at that time.
    world_from_gripper: Isometry3<f64>,
    camera_from_marker: Isometry3<f64>,
    points: [Vector2<f64>; 4],
}

/// The loop's state between periods.
#[derive(Debug, Clone)]
pub struct ServoLoop {
    config: ServoConfig,
    model: MobileManipulator,
    marker: MarkerModel,
    target: ServoTarget,
    /// Finds the marker in each frame, looking where it was first.
    tracker: MarkerTracker,
    /// Where the tracker looked this period.
    search: Option<Search>,
    filter: Option<PoseKalmanFilter>,
    previous_pose: Option<Isometry3<f64>>,
    /// The first period of the current run without a measurement.
    lost_since: Option<f64>,
    /// When the last measured frame was exposed.
    last_measurement_secs: Option<f64>,
    /// The global Jacobian at the last period's configuration and the rates measured then
    /// (encoders and wheel odometry), for the filter's prediction.
    last_jacobian: Option<GlobalJacobianMatrix>,
    last_rates: Command,
    last_stamp: Option<f64>,
    /// The measured periods' (time, position error) within the stall window, and whether each
    /// was within the stall criterion's bounds.
    progress: std::collections::VecDeque<(f64, f64, bool)>,
}

impl ServoLoop {
    /// A loop for `model` servoing to `target` on `marker`.
    pub fn new(
        config: ServoConfig,
        model: MobileManipulator,
        marker: MarkerModel,
        target: ServoTarget,
    ) -> Self {
        let tracker = MarkerTracker::new(marker.clone(), DetectorConfig::default());
        Self {
            config,
            model,
            marker,
            target,
            tracker,
            search: None,
            filter: None,
            previous_pose: None,
            lost_since: None,
            last_measurement_secs: None,
            last_jacobian: None,
            last_rates: Command::zeros(),
            last_stamp: None,
            progress: std::collections::VecDeque::new(),
        }
    }

    /// The target.
    pub fn target(&self) -> &ServoTarget {
        &self.target
    }

    /// Aims at a new target from the next period on (the filter and pose tracking carry over).
    pub fn set_target(&mut self, target: ServoTarget) {
        self.target = target;
        self.progress.clear();
    }

    /// Changes when the target counts as reached, from the next period on.
    pub fn set_criterion(&mut self, criterion: GraspCriterion) {
        self.config.grasp = criterion;
        self.progress.clear();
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

    /// The newest frame's measurement of the gripper pose, or why there is none.
    fn measure(
        &mut self,
        camera: &mut dyn Camera,
        k: &Intrinsics,
        now: f64,
        timing: &mut StepTiming,
    ) -> Result<std::result::Result<Measurement, String>> {
        let Some(frame) = camera.latest_frame()? else {
            return Ok(Err("no new camera frame".into()));
        };
        let age = now - frame.stamp_secs;
        if age > self.config.max_frame_age_secs {
            return Ok(Err(format!(
                "the newest frame is {age:.3} s old (more than {:.3} s: stale)",
                self.config.max_frame_age_secs
            )));
        }
        let clock = Instant::now();
        let found = self.tracker.track(&frame.image);
        timing.detect_secs = clock.elapsed().as_secs_f64();
        self.search = self.tracker.last_search();
        let mut found = match found {
            Ok(found) => found,
            Err(reason) => return Ok(Err(reason.to_string())),
        };
        // A distorting lens: the ideal pinhole pixels of what was detected, for the pose and the
        // interaction matrix.
        if let Some(d) = camera.distortion() {
            let Some(ideal) = d.undistort_pixels(k, &found.points) else {
                return Ok(Err(
                    "a detected point lies where the lens model does not invert".into(),
                ));
            };
            found.points = ideal;
        }
        let clock = Instant::now();
        let pose = solve_planar_pose(
            &self.marker.centres,
            &found.points,
            k,
            self.previous_pose.as_ref(),
            &PoseSettings::default(),
        );
        timing.pose_secs = clock.elapsed().as_secs_f64();
        let pose = match pose {
            Ok(p) => p,
            Err(e) => return Ok(Err(e.to_string())),
        };
        self.previous_pose = Some(pose.camera_from_marker);
        Ok(Ok(Measurement {
            stamp_secs: frame.stamp_secs.min(now),
            world_from_gripper: frames::world_from_gripper(
                &self.target.world_from_marker,
                &pose.camera_from_marker,
                &self.model.camera_from_gripper(),
            ),
            camera_from_marker: pose.camera_from_marker,
            points: found.points,
        }))
    }

    /// Eqs. (41)-(49): the filter predicted from the last period to `now` with the measured rates
    /// (trapezoid, through the last period's Jacobian of Eq. 17), and corrected with the
    /// measurement at the time its frame was exposed.
    fn filter(
        &mut self,
        measurement: Option<&Measurement>,
        rates: &Command,
        now: f64,
    ) -> Result<()> {
        let Some(settings) = &self.config.kalman else {
            return Ok(());
        };
        let Some(filter) = self.filter.as_mut() else {
            if let Some(m) = measurement {
                self.filter = Some(PoseKalmanFilter::new(&m.world_from_gripper, settings)?);
            }
            return Ok(());
        };
        // The commanded rates would do on an ideal robot; a real base lags its command.
        let twist = self
            .last_jacobian
            .as_ref()
            .map(|j| j * (0.5 * (self.last_rates + rates)));
        let start = self.last_stamp.unwrap_or(now);
        match (measurement, twist) {
            (Some(m), Some(twist)) => {
                let at = m.stamp_secs.clamp(start, now);
                filter.predict(&twist, at - start);
                filter.correct(&m.world_from_gripper);
                filter.predict(&twist, now - at);
            }
            (Some(m), None) => {
                filter.correct(&m.world_from_gripper);
            }
            (None, Some(twist)) => filter.predict(&twist, (now - start).max(0.0)),
            (None, None) => {}
        }
        Ok(())
    }

    /// Logs this period's errors and says whether the servoing has stalled (see
    /// [`StallCriterion`]).
    fn stalled(&mut self, stall: &StallCriterion, now: f64, out: &LawOutput) -> bool {
        let near = out.position_error() < stall.position_m
            && out.rotation_error() < stall.rotation_rad
            && out.pixel_rms() < stall.pixel_rms;
        self.progress.push_back((now, out.position_error(), near));
        while self
            .progress
            .front()
            .is_some_and(|(t, _, _)| now - t > stall.window_secs + 1e-9)
        {
            self.progress.pop_front();
        }
        let Some(&(first, first_error, _)) = self.progress.front() else {
            return false;
        };
        // A full window (to within a period), near the target throughout, without progress.
        now - first >= stall.window_secs - 0.5 * self.config.period_secs
            && self.progress.iter().all(|(_, _, near)| *near)
            && first_error - out.position_error() < stall.min_progress_m
    }

    /// One control period. Errors are the robot's or camera's own (a driver failure), or the
    /// marker unseen beyond `marker_timeout_secs`; everything else the loop meets ends in a
    /// [`StepStatus`].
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
        let measurement = self.measure(camera, &k, now, &mut timing)?;
        let clock = Instant::now();
        self.filter(measurement.as_ref().ok(), &measured, now)?;
        self.last_stamp = Some(now);
        self.last_rates = measured;

        let estimate = match (&self.filter, &measurement) {
            (Some(f), _) => Some(f.pose()),
            (None, Ok(m)) => Some(m.world_from_gripper),
            (None, Err(_)) => None,
        };
        // Eqs. (50), (54): the base pose from the view and the arm's kinematics.
        let kin = estimate.map(|estimate| {
            let base = frames::base_pose_from_view(
                &estimate,
                &self.model.arm_base_from_gripper(&joints.positions),
                self.model.base_from_arm_base(),
            );
            (base, self.model.kinematics(&base, &joints.positions))
        });
        self.last_jacobian = kin.as_ref().map(|(_, kin)| kin.global_jacobian);

        let status = match &measurement {
            Ok(m) => {
                self.lost_since = None;
                self.last_measurement_secs = Some(m.stamp_secs);
                StepStatus::Servoing
            }
            Err(reason) => {
                let since = *self.lost_since.get_or_insert(now);
                let last = self.last_measurement_secs.unwrap_or(f64::NEG_INFINITY);
                let certain = self.filter.as_ref().is_some_and(|f| {
                    let c = f.covariance();
                    (0..3).map(|i| c[(i, i)]).fold(0.0, f64::max).sqrt()
                        <= self.config.coast_max_position_std_m
                });
                if certain && now - last <= self.config.coast_secs + 1e-9 {
                    StepStatus::Coasting {
                        reason: reason.clone(),
                        since_secs: last,
                    }
                } else {
                    if now - since > self.config.marker_timeout_secs {
                        robot.stop()?;
                        return Err(Error::MarkerLost {
                            reason: reason.clone(),
                            secs: now - since,
                        });
                    }
                    StepStatus::MarkerLost {
                        reason: reason.clone(),
                        since_secs: since,
                    }
                }
            }
        };
        let (raw, points, frame_age) = match &measurement {
            Ok(m) => (
                Some(m.world_from_gripper),
                Some(m.points),
                Some(now - m.stamp_secs),
            ),
            Err(_) => (None, None, None),
        };
        let mut report = StepReport {
            status,
            command: Command::zeros(),
            raw_gripper: raw,
            estimated_gripper: estimate,
            base: kin.as_ref().map(|(base, _)| *base),
            points,
            law: None,
            jacobian_sigma_min: f64::NAN,
            frame_age_secs: frame_age,
            search: self.search.take(),
            stalled: false,
            timing,
        };
        let (Some(estimate), Some((_, kin)), true) = (estimate, kin, report.status.is_moving())
        else {
            robot.stop()?;
            report.timing.control_secs = clock.elapsed().as_secs_f64();
            return Ok(report);
        };

        let camera_from_gripper = self.model.camera_from_gripper();
        let world_from_camera = estimate * camera_from_gripper.inverse();
        // The image features: as detected when the frame shows the present; else the four
        // points re-projected through the estimate (the frame is older, or there is none).
        let current = match &measurement {
            Ok(m) if frame_age.is_some_and(|a| a <= 1e-6) || self.filter.is_none() => ImagePoints {
                pixels: m.points,
                depths: self
                    .marker
                    .centres
                    .map(|c| (m.camera_from_marker * Point3::new(c.x, c.y, 0.0)).z),
            },
            _ => target::view(
                &(world_from_camera.inverse() * self.target.world_from_marker),
                &self.marker,
                &k,
            ),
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
        report.jacobian_sigma_min = sigma;
        let g = self.config.grasp;
        let measured = report.status == StepStatus::Servoing;
        let mut reached = measured
            && out.position_error() < g.position_m
            && out.rotation_error() < g.rotation_rad
            && out.pixel_rms() < g.pixel_rms;
        if let (Some(stall), true, false) = (g.stall, measured, reached) {
            report.stalled = self.stalled(&stall, now, &out);
            reached = report.stalled;
        }
        report.law = Some(out);
        if reached {
            robot.stop()?;
            report.status = StepStatus::Converged;
        } else {
            match saturate(&command, &self.config.limits) {
                Ok((c, _)) => {
                    robot.command(&c)?;
                    report.command = c;
                }
                Err(Error::NonFinite { .. }) => {
                    robot.stop()?;
                    report.status = StepStatus::NonFinite;
                }
                Err(e) => return Err(e),
            }
        }
        report.timing.control_secs = clock.elapsed().as_secs_f64();
        Ok(report)
    }
}
