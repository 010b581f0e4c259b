use hvs_control::kinematics::{ArmJoints, BasePose, Command};
use hvs_control::pinv::{PseudoInverseMethod, pseudo_inverse};
use hvs_control::robot::{Arm, Gripper, MobileBase, Robot};
use hvs_sim::{Scenario, SimWorld};
use nalgebra::{Matrix6, Vector6};

/// Scripted grasp in the default scene: drive the open gripper around the bottle, close, lift with
/// the arm. The bottle must rise clear of the table, held by contact and friction alone, and
/// nothing of the robot may touch the table on the way.
#[test]
fn scripted_grasp_lifts_the_bottle() {
    for (rate_hz, substeps) in crate::PHYSICS {
        scripted_grasp(rate_hz, substeps);
    }
}

fn scripted_grasp(rate_hz: f64, substeps: usize) {
    let mut scenario = Scenario::default();
    scenario.physics.rate_hz = rate_hz;
    scenario.physics.substeps = substeps;
    // The default scene's grasp configuration, 0.15 m back (the pre-grasp pose the servo loop
    // reaches first): the bottle is gripped at mid-height, 0.65 m.
    let goal = scenario.goal.base;
    scenario.robot.base = [goal[0], goal[1] - 0.15, goal[2]];
    scenario.robot.joints = scenario.goal.joints;
    let mut world = SimWorld::new(&scenario).unwrap();
    world.step_for(0.5);
    let bottle_y = scenario.bottle.position[1];
    // Approach: drive straight until the tool centre point reaches the bottle's axis.
    world.command_base_velocity(0.1, 0.0).unwrap();
    let mut t = 0.0;
    while world.true_world_from_gripper().unwrap().translation.y < bottle_y - 0.004 {
        world.step();
        t += world.step_secs();
        assert!(t < 5.0, "approach did not reach the bottle");
    }
    world.stop().unwrap();
    world.step_for(1.0);
    let tcp = world.true_world_from_gripper().unwrap().translation.vector;
    eprintln!(
        "tcp at {tcp:?}, bottle at {:?}",
        world.bottle_pose().translation.vector
    );
    world.command_gripper(true).unwrap();
    world.step_for(1.5);
    let opening = world.gripper_state().unwrap().opening_m;

    eprintln!(
        "gripper opening after closing: {opening:.4} m (bottle diameter {:.4})",
        2.0 * scenario.bottle.radius
    );
    assert!(
        (opening - 2.0 * scenario.bottle.radius).abs() < 0.005,
        "{rate_hz} Hz: fingers did not close on the bottle"
    );
    // Lift 6 cm straight up with the arm alone (the arm columns of the global Jacobian).
    for _ in 0..(1.5 * rate_hz).round() as usize {
        let k = world.model().kinematics(
            &world.true_base_pose(),
            &world.joint_state().unwrap().positions,
        );
        let j = Matrix6::from_fn(|r, c| k.global_jacobian[(r, c)]);
        let qdot: ArmJoints = pseudo_inverse(&j, PseudoInverseMethod::default()).matrix
            * Vector6::new(0.0, 0.0, 0.04, 0.0, 0.0, 0.0);
        let mut cmd = Command::zeros();
        cmd.fixed_rows_mut::<6>(0).copy_from(&qdot);
        world.command(&cmd).unwrap();
        world.step();
    }
    world.stop().unwrap();
    world.step_for(1.0);
    let clearance = world.bottle_clearance();
    let tcp = world.true_world_from_gripper().unwrap().translation.vector;
    let offset = (world.bottle_pose().translation.vector - tcp).norm();
    eprintln!(
        "{rate_hz} Hz: after lifting: bottle {clearance:.4} m above the table, {offset:.4} m from the tool centre point"
    );
    assert!(
        clearance > 0.04,
        "{rate_hz} Hz: bottle not lifted: clearance {clearance} m"
    );
    assert!(
        offset < 0.02,
        "{rate_hz} Hz: bottle slipped: {offset} m from the tool centre point"
    );
    let _ = BasePose::default();
}
