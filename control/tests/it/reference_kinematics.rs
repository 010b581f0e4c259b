//! Kinematics against Pinocchio (which parses our URDF itself, the base as a planar joint)
//! and roboticstoolbox-python (the UR5 from the standard-DH table, not from the URDF).
//! Data: control/tests/reference/kinematics.json, made by kinematics_reference.py.

use hvs_control::kinematics::{ArmJoints, BasePose, LinkNames, MobileManipulator, default_robot};
use hvs_control::pinv::{PseudoInverseMethod, pseudo_inverse};

use crate::{json_rows, load, max_diff, num, rows_of};

/// Agreement required: both sides are double-precision evaluations of the same closed forms,
/// so 1e-9 leaves three orders of magnitude above what was seen (about 1e-15).
const TOL: f64 = 1e-9;

#[test]
fn kinematics_match_pinocchio_and_standard_dh() {
    let doc = load("kinematics.json");
    let mm = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 50);
    for (i, case) in cases.iter().enumerate() {
        let kind = case["kind"].as_str().unwrap();
        let q = ArmJoints::from_iterator(case["q"].as_array().unwrap().iter().map(num));
        let b = case["base"].as_array().unwrap();
        let base = BasePose::new(num(&b[0]), num(&b[1]), num(&b[2]));
        let k = mm.kinematics(&base, &q);
        let checks = [
            (
                "flange_in_arm_base",
                rows_of(&k.arm_base_from_flange.to_homogeneous()),
            ),
            (
                "dh_flange_in_arm_base",
                rows_of(&k.arm_base_from_flange.to_homogeneous()),
            ),
            ("arm_jacobian", rows_of(&k.arm_jacobian)),
            ("dh_jacob0", rows_of(&k.arm_jacobian)),
            (
                "gripper_in_world",
                rows_of(&k.world_from_gripper.to_homogeneous()),
            ),
            (
                "camera_in_world",
                rows_of(&k.world_from_camera.to_homogeneous()),
            ),
            ("global_jacobian", rows_of(&k.global_jacobian)),
        ];
        for (key, ours) in checks {
            let d = max_diff(ours, json_rows(&case[key]));
            assert!(d < TOL, "case {i} ({kind}): {key} differs by {d:e}");
        }
        let sv = pseudo_inverse(&k.global_jacobian, PseudoInverseMethod::default()).singular_values;
        let d = max_diff(
            sv,
            case["singular_values"].as_array().unwrap().iter().map(num),
        );
        assert!(
            d < TOL,
            "case {i} ({kind}): singular values differ by {d:e}"
        );
    }
}
