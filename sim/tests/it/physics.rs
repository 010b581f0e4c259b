use hvs_control::kinematics::{ArmJoints, Command};
use hvs_control::robot::{Arm, Robot};
use hvs_sim::{Scenario, SimWorld};

/// The URDF kinematics of hvs-control and Rapier's link poses describe the same robot: from the
/// simulated chassis pose and joint angles, the model predicts Rapier's gripper and camera.
#[test]
fn urdf_kinematics_agree_with_rapier_link_poses() {
    let mut world = SimWorld::new(&Scenario::default()).unwrap();
    let mut cmd = Command::zeros();
    cmd[0] = 0.3;
    cmd[1] = -0.2;
    cmd[4] = 0.4;
    world.command(&cmd).unwrap();
    let mut worst = 0.0f64;
    for _ in 0..10 {
        world.step_for(0.2);
        let q = world.true_joint_positions();
        let model = world.model();
        let arm_base_from_flange = model.arm().forward(q.as_slice()).unwrap();
        let world_from_flange =
            world.true_world_from_base() * model.base_from_arm_base() * arm_base_from_flange;
        let predicted_gripper = world_from_flange * model.flange_from_gripper();
        let predicted_camera = world_from_flange * model.flange_from_camera();
        let g = (predicted_gripper.translation.vector
            - world.true_world_from_gripper().unwrap().translation.vector)
            .norm();
        let c = (predicted_camera.translation.vector
            - world.true_world_from_camera().unwrap().translation.vector)
            .norm();
        worst = worst.max(g).max(c);
    }
    eprintln!("worst gripper/camera disagreement {worst:.2e} m");
    assert!(
        worst < 1e-4,
        "URDF kinematics and Rapier differ by {worst} m"
    );
}

/// Joint velocity commands are tracked under gravity, at 1 kHz and at the coarsest rate.
#[test]
fn arm_tracks_joint_velocity_commands_under_gravity() {
    for (rate_hz, substeps) in crate::PHYSICS {
        arm_tracks(rate_hz, substeps);
    }
}

fn arm_tracks(rate_hz: f64, substeps: usize) {
    let mut scenario = Scenario::default();
    scenario.physics.rate_hz = rate_hz;
    scenario.physics.substeps = substeps;
    let mut world = SimWorld::new(&scenario).unwrap();
    let target = ArmJoints::from([0.2, -0.15, 0.25, -0.3, 0.2, 0.5]);
    world.command_joint_velocities(&target).unwrap();
    world.step_for(0.3);
    let mut worst = 0.0f64;
    for _ in 0..(0.5 * rate_hz).round() as usize {
        world.step();
        let v = world.joint_state().unwrap().velocities;
        worst = worst.max((v - target).amax());
    }
    eprintln!("{rate_hz} Hz: worst joint velocity error in steady state {worst:.2e} rad/s");
    assert!(
        worst < 1e-3,
        "{rate_hz} Hz: joint velocity error {worst} rad/s"
    );
    // Zero command holds the arm against gravity.
    world.command_joint_velocities(&ArmJoints::zeros()).unwrap();
    world.step_for(0.2);
    let q0 = world.true_joint_positions();
    world.step_for(2.0);
    let drift = (world.true_joint_positions() - q0).amax();
    eprintln!("{rate_hz} Hz: joint drift holding still for 2 s: {drift:.2e} rad");
    assert!(drift < 2e-3, "{rate_hz} Hz: arm sags by {drift} rad");
}

/// The state after 10 s of the run below, on x86-64 with this Rapier version. A change of the
/// world, the robot model or Rapier changes it: check the other tests, then update it.
const GOLDEN_CHECKSUM: u64 = 0xeb09_ba39_1722_9aa4;

/// Same scenario, same seed: bit-identical state after 10 s, equal to the golden checksum.
#[test]
fn simulation_is_deterministic() {
    let run = || {
        let mut world = SimWorld::new(&Scenario::default()).unwrap();
        let mut cmd = Command::zeros();
        cmd[0] = 0.2;
        cmd[6] = 0.2;
        cmd[7] = 0.3;
        world.command(&cmd).unwrap();
        world.step_for(10.0);
        world.state_checksum()
    };
    let (a, b) = (run(), run());
    eprintln!("checksum after 10 s: {a:#018x}");
    assert_eq!(a, b, "two runs differ");
    if cfg!(target_arch = "x86_64") {
        assert_eq!(
            a, GOLDEN_CHECKSUM,
            "state differs from the golden run: {a:#018x}"
        );
    }
}

/// In the default (paper) scenario the camera sees the whole marker from the start, about 3 m
/// away, as the paper's set-up requires.
#[test]
fn default_scenario_starts_with_the_marker_in_view() {
    let scenario = Scenario::default();
    let mut world = SimWorld::new(&scenario).unwrap();
    world.step_for(0.2);
    let camera_from_marker =
        world.true_world_from_camera().unwrap().inverse() * scenario.world_from_marker();
    let k = scenario.intrinsics();
    let marker = hvs_control::vision::MarkerModel::default();
    for i in 0..4 {
        for c in marker.square_corners(i) {
            let p = camera_from_marker * nalgebra::Point3::new(c.x, c.y, 0.0);
            let px = k.project(&p);
            assert!(p.z > 0.0, "marker behind the camera");
            assert!(
                px.x > 10.0
                    && px.x < f64::from(k.width) - 10.0
                    && px.y > 10.0
                    && px.y < f64::from(k.height) - 10.0,
                "corner at {px:?} is out of view"
            );
        }
    }
    let d = camera_from_marker.translation.vector.norm();
    eprintln!("marker {d:.2} m from the camera at the start");
    assert!((2.0..4.0).contains(&d));
}
