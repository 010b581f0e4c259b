//! End to end on the simulator: rendered frames, the detector, the planar pose, the Kalman
//! filter and the paper's HVS law drive the Rapier robot from the paper's start (about 3 m from
//! the marker) to the pre-grasp pose, 0.15 m behind the grasp configuration.
#![allow(missing_docs, clippy::unwrap_used)]

use hvs_control::kinematics::BasePose;
use hvs_control::saturation::VelocityLimits;
use hvs_control::servo_loop::{ServoConfig, ServoLoop, ServoTarget, StepStatus};
use hvs_control::vision::MarkerModel;
use hvs_sim::{Scenario, SimCamera, SimWorld};

#[test]
fn hvs_servos_the_simulated_robot_to_the_pre_grasp_pose() {
    let scenario = Scenario::default();
    let mut world = SimWorld::new(&scenario).unwrap();
    let mut camera = SimCamera::new(&world).unwrap();
    let model = world.model().clone();
    let g = scenario.goal_base();
    let pre_grasp = BasePose::new(g.x, g.y - 0.15, g.alpha);
    let target = ServoTarget::from_configuration(
        &model,
        &MarkerModel::default(),
        &scenario.world_from_marker(),
        &pre_grasp,
        &scenario.goal_joints(),
        &scenario.intrinsics(),
    );
    let limits = VelocityLimits::from_arm(model.arm(), 1.0, 1.0).unwrap();
    let mut servo = ServoLoop::new(
        ServoConfig::paper(limits),
        model,
        MarkerModel::default(),
        target.clone(),
    );
    world.step_for(0.2);
    let (mut converged_at, mut lost, mut max_v) = (None, 0, 0.0f64);
    for i in 0..450 {
        camera.capture(&world).unwrap();
        let report = servo.step(&mut world, &mut camera).unwrap();
        max_v = max_v.max(report.command[7].abs());
        match report.status {
            StepStatus::Converged => {
                converged_at = Some(i);
                break;
            }
            StepStatus::MarkerLost { .. } => lost += 1,
            _ => {}
        }
        world.step_for(0.1);
    }
    let iterations = converged_at.unwrap_or_else(|| {
        panic!("HVS did not reach the pre-grasp pose in 45 s (marker lost {lost} times)")
    });
    let err = (world.true_world_from_gripper().unwrap().translation.vector
        - target.world_from_goal.translation.vector)
        .norm();
    eprintln!(
        "HVS reached the pre-grasp pose after {iterations} periods ({:.1} s): true gripper error {:.1} mm, peak base speed {max_v:.2} m/s, marker lost {lost} times",
        iterations as f64 * 0.1,
        err * 1e3
    );
    assert!(err < 0.02, "true gripper error {err} m");
    assert_eq!(lost, 0, "the marker left the view");
}
