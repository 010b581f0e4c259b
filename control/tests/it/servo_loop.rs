//! The servo loop driving the kinematic test double through a synthetic camera: HVS, IBVS and
//! PBVS reach the grasp pose; the Lyapunov function of Eq. (36) falls; losing the marker makes
//! the loop coast on its filter for the coast time, then stops the robot.

use hvs_control::camera::Intrinsics;
use hvs_control::kinematics::{ArmJoints, BasePose, LinkNames, MobileManipulator, default_robot};
use hvs_control::law::ServoLaw;
use hvs_control::robot::{Camera, DummyRobot, Frame};
use hvs_control::saturation::VelocityLimits;
use hvs_control::servo_loop::{ServoConfig, ServoLoop, ServoTarget, StepStatus};
use hvs_control::vision::MarkerModel;
use image::GrayImage;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const GOAL_Q: [f64; 6] = hvs_assets::PAPER_GOAL_JOINTS;

/// The scenario's start configuration: the camera level, seeing the marker from afar.
const START_Q: [f64; 6] = hvs_assets::PAPER_START_JOINTS;

/// Draws the marker's four squares (4x4 supersampled coverage) on a white board filling the view.
struct SyntheticCamera {
    k: Intrinsics,
    marker: MarkerModel,
    camera_from_marker: Isometry3<f64>,
    visible: bool,
    sequence: u64,
    stamp: f64,
}

impl Camera for SyntheticCamera {
    fn intrinsics(&self) -> Intrinsics {
        self.k
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        let img = if self.visible {
            hvs_control::vision::synthetic::marker_view(
                &self.k,
                &self.marker,
                &self.camera_from_marker,
            )
        } else {
            GrayImage::from_pixel(self.k.width, self.k.height, image::Luma([225]))
        };
        self.sequence += 1;
        Ok(Some(Frame {
            stamp_secs: self.stamp,
            sequence: self.sequence,
            image: img,
            colour: None,
        }))
    }
}

fn setup(
    law: ServoLaw,
) -> (
    MobileManipulator,
    ServoLoop,
    SyntheticCamera,
    Isometry3<f64>,
) {
    let model = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let marker = MarkerModel::default();
    let world_from_marker = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 1.1),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    );
    let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
    let target = ServoTarget::from_configuration(
        &model,
        &marker,
        &world_from_marker,
        &BasePose::new(0.0, -1.15, std::f64::consts::FRAC_PI_2),
        &ArmJoints::from(GOAL_Q),
        &k,
    );
    let limits = VelocityLimits::from_arm(model.arm(), 1.0, 1.0).unwrap();
    let mut config = ServoConfig::paper(limits);
    config.law = law;
    let servo = ServoLoop::new(config, model.clone(), marker.clone(), target);
    let camera = SyntheticCamera {
        k,
        marker,
        camera_from_marker: Isometry3::identity(),
        visible: true,
        sequence: 0,
        stamp: 0.0,
    };
    (model, servo, camera, world_from_marker)
}

fn run(law: ServoLaw, max_iterations: usize) -> (usize, Vec<f64>, f64) {
    let (model, mut servo, mut camera, world_from_marker) = setup(law);
    let mut robot = DummyRobot::new(
        BasePose::new(0.25, -1.9, std::f64::consts::FRAC_PI_2 + 0.12),
        ArmJoints::from(GOAL_Q) + ArmJoints::repeat(0.04),
    );
    let mut lyapunov = Vec::new();
    for i in 0..max_iterations {
        let k = model.kinematics(&robot.base, &robot.q);
        camera.camera_from_marker = k.world_from_camera.inverse() * world_from_marker;
        camera.stamp = robot.time_secs;
        let report = servo.step(&mut robot, &mut camera).unwrap();
        match report.status {
            StepStatus::Converged => {
                let err = (k.world_from_gripper.translation.vector
                    - servo.target().world_from_goal.translation.vector)
                    .norm();
                return (i, lyapunov, err);
            }
            StepStatus::Servoing => lyapunov.push(report.law.unwrap().lyapunov()),
            StepStatus::Coasting { .. } => {}
            other => panic!("iteration {i}: {other:?}"),
        }
        for _ in 0..10 {
            robot.step(0.01);
        }
    }
    panic!("{law:?} did not converge in {max_iterations} iterations");
}

#[test]
fn hvs_ibvs_and_pbvs_reach_the_grasp_pose() {
    for (name, law) in [
        ("HVS", ServoLaw::paper_hybrid()),
        ("IBVS", ServoLaw::paper_ibvs()),
        ("PBVS", ServoLaw::paper_pbvs()),
    ] {
        let (iterations, lyapunov, err) = run(law, 1500);
        eprintln!(
            "{name}: grasp pose after {iterations} iterations ({:.1} s), true gripper error {:.1} mm",
            iterations as f64 * 0.1,
            err * 1e3
        );
        assert!(err < 0.015, "{name}: converged {err} m from the goal");
        if name == "HVS" {
            // Eq. (36): after the transient V decreases (allowing detector noise).
            let tail = &lyapunov[lyapunov.len() / 5..];
            let rises = tail
                .windows(2)
                .filter(|w| w[1] > w[0] * 1.001 + 1e-6)
                .count();
            assert!(
                rises * 20 < tail.len(),
                "V rose in {rises} of {} periods",
                tail.len()
            );
            assert!(tail.last().unwrap() < &(tail[0] * 0.05));
        }
    }
}

/// A camera that stops for good: the loop coasts on the filter's prediction for the coast time
/// (0.3 s), stops the robot in the first period after it, and gives up after the marker timeout.
#[test]
fn losing_the_marker_coasts_then_stops_the_robot_then_gives_up() {
    let (_, mut servo, mut camera, world_from_marker) = setup(ServoLaw::paper_hybrid());
    let model = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let mut robot = DummyRobot::new(
        BasePose::new(0.25, -1.9, std::f64::consts::FRAC_PI_2),
        ArmJoints::from(START_Q),
    );
    let coast = servo.config().coast_secs;
    let period = 0.1;
    let mut stopped_at = None;
    for i in 0..40 {
        let t = f64::from(i) * period;
        let k = model.kinematics(&robot.base, &robot.q);
        camera.camera_from_marker = k.world_from_camera.inverse() * world_from_marker;
        camera.stamp = t;
        // The camera delivers until 0.5 s, then nothing.
        camera.visible = t < 0.5 - 1e-9;
        let report = match servo.step(&mut robot, &mut camera) {
            Ok(r) => r,
            Err(e) => {
                assert!(
                    t - 0.5 > servo.config().marker_timeout_secs - 1e-9,
                    "gave up at {t} s: {e}"
                );
                assert!(robot.command.iter().all(|x| *x == 0.0));
                return;
            }
        };
        let moving = robot.command.iter().any(|x| *x != 0.0);
        match report.status {
            StepStatus::Servoing => assert!(t < 0.5, "{t} s: servoing without a frame"),
            StepStatus::Coasting { since_secs, .. } => {
                assert!(moving, "{t} s: coasting but stopped");
                assert!(t - since_secs <= coast + 1e-9, "{t} s: coasted too long");
            }
            StepStatus::MarkerLost { .. } => {
                assert!(!moving, "robot not stopped at {t} s: {}", robot.command);
                stopped_at.get_or_insert(t);
            }
            other => panic!("{t} s: {other:?}"),
        }
        robot.time_secs = t + period;
        for _ in 0..10 {
            robot.step(0.01);
        }
    }
    let stopped_at = stopped_at.expect("never stopped");
    // The last frame was exposed at 0.4 s: stopped within the coast time plus one period.
    assert!(
        stopped_at <= 0.4 + coast + period + 1e-9,
        "stopped at {stopped_at} s"
    );
    panic!("the loop never gave up");
}

/// The robot stops moving 2 cm before the goal (the fingers against the object): the loop
/// counts the target as reached once it has stalled there for about the stall window (2 s: the
/// last periods before the block made little progress already), and
/// without a stall criterion it never does.
#[test]
fn a_loop_stalled_near_the_goal_counts_as_there_after_the_stall_window() {
    use hvs_control::servo_loop::GraspCriterion;
    for stall in [true, false] {
        let (model, mut servo, mut camera, world_from_marker) = setup(ServoLaw::paper_hybrid());
        if !stall {
            servo.set_criterion(GraspCriterion {
                stall: None,
                ..GraspCriterion::default()
            });
        }
        let mut robot = DummyRobot::new(
            BasePose::new(0.25, -1.9, std::f64::consts::FRAC_PI_2 + 0.12),
            ArmJoints::from(GOAL_Q) + ArmJoints::repeat(0.04),
        );
        let mut blocked_at = None;
        let mut outcome = None;
        for i in 0..1500 {
            let k = model.kinematics(&robot.base, &robot.q);
            let distance = (k.world_from_gripper.translation.vector
                - servo.target().world_from_goal.translation.vector)
                .norm();
            if distance < 0.02 && blocked_at.is_none() {
                blocked_at = Some(robot.time_secs);
            }
            camera.camera_from_marker = k.world_from_camera.inverse() * world_from_marker;
            camera.stamp = robot.time_secs;
            let report = servo.step(&mut robot, &mut camera).unwrap();
            if report.status == StepStatus::Converged {
                outcome = Some((i, robot.time_secs, report.stalled, distance));
                break;
            }
            if blocked_at.is_none() {
                for _ in 0..10 {
                    robot.step(0.01);
                }
            } else {
                robot.time_secs += 0.1;
            }
        }
        let blocked = blocked_at.expect("the robot came within 2 cm");
        match (stall, outcome) {
            (true, Some((_, t, stalled, distance))) => {
                eprintln!(
                    "blocked at {blocked:.1} s, {distance:.4} m from the goal; stalled → reached \
                     at {t:.1} s"
                );
                assert!(stalled);
                assert!((1.5..2.6).contains(&(t - blocked)), "{blocked} → {t}");
            }
            (false, None) => {}
            (stall, outcome) => panic!("stall criterion {stall}: {outcome:?}"),
        }
    }
}
