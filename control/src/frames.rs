//! The frame chain of Section 4.1, Eqs. (50)-(54): from the camera's view of the marker to the
//! gripper and base poses in the world.
//!
//! The paper's `T_a2b` ("from a to b", right-multiplied) is the pose of frame b in frame a,
//! which this crate names `a_from_b`: `T_w2m = world_from_marker`, `T_m2c = marker_from_camera`,
//! `T_c2e = camera_from_gripper`, `T_e2b = gripper_from_arm_base`, `T_b2r = arm_base_from_base`.

use nalgebra::Isometry3;

use crate::kinematics::BasePose;

/// Eq. (51): `world_from_gripper = world_from_marker · marker_from_camera · camera_from_gripper`.
pub fn world_from_gripper(
    world_from_marker: &Isometry3<f64>,
    camera_from_marker: &Isometry3<f64>,
    camera_from_gripper: &Isometry3<f64>,
) -> Isometry3<f64> {
    world_from_marker * camera_from_marker.inverse() * camera_from_gripper
}

/// Eq. (50): the robot base pose in the world from the camera's view and the arm kinematics,
/// `world_from_base = world_from_gripper · gripper_from_arm_base · arm_base_from_base`.
pub fn world_from_base(
    world_from_gripper: &Isometry3<f64>,
    arm_base_from_gripper: &Isometry3<f64>,
    base_from_arm_base: &Isometry3<f64>,
) -> Isometry3<f64> {
    world_from_gripper * arm_base_from_gripper.inverse() * base_from_arm_base.inverse()
}

/// The base's planar pose (x0, y0, α) from the camera's view: Eq. (50), then α by Eq. (54).
///
/// The measured `world_from_base` is not exactly planar (noise tilts it); Eq. (54) keeps
/// the yaw of its x axis and the translation's (x, y).
pub fn base_pose_from_view(
    world_from_gripper: &Isometry3<f64>,
    arm_base_from_gripper: &Isometry3<f64>,
    base_from_arm_base: &Isometry3<f64>,
) -> BasePose {
    BasePose::from_world_from_base(&world_from_base(
        world_from_gripper,
        arm_base_from_gripper,
        base_from_arm_base,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{ArmJoints, LinkNames, MobileManipulator, default_robot};
    use approx::assert_relative_eq;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn chain_recovers_the_true_poses() {
        let mm = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default())
            .expect("default URDF");
        let base = BasePose::new(1.2, -2.8, 1.1);
        let q = ArmJoints::from([0.3, -1.2, 1.5, -0.6, 1.4, -0.2]);
        let k = mm.kinematics(&base, &q);
        let world_from_marker = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.8),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        );
        // What a perfect P4P would measure.
        let camera_from_marker = k.world_from_camera.inverse() * world_from_marker;
        let g = world_from_gripper(
            &world_from_marker,
            &camera_from_marker,
            &mm.camera_from_gripper(),
        );
        assert_relative_eq!(
            g.to_homogeneous(),
            k.world_from_gripper.to_homogeneous(),
            epsilon = 1e-12
        );
        let b = base_pose_from_view(&g, &k.arm_base_from_gripper, mm.base_from_arm_base());
        assert_relative_eq!(b.x, base.x, epsilon = 1e-12);
        assert_relative_eq!(b.y, base.y, epsilon = 1e-12);
        assert_relative_eq!(b.alpha, base.alpha, epsilon = 1e-12);
    }
}
