//! Every embedded Universal Robots arm against roboticstoolbox-python (its standard-DH table, as
//! Universal Robots publish it) and Pinocchio (which parses the embedded URDF itself): flange FK,
//! the arm Jacobian J0, the joint speed limits, torques and position limits.
//! Data: control/tests/reference/ur_models.json, made by ur_models_reference.py.

use hvs_control::kinematics::{SerialChain, ur_robot};

use crate::{json_rows, load, max_diff, num, rows_of};

/// Both sides evaluate the same closed forms in double precision (seen: about 1e-15).
const TOL: f64 = 1e-9;

#[test]
fn every_ur_model_matches_its_published_dh_table_and_limits() {
    let doc = load("ur_models.json");
    let models = doc["models"].as_object().unwrap();
    assert_eq!(models.len(), hvs_assets::UR_MODELS.len());
    for name in hvs_assets::UR_MODELS {
        let reference = &models[name];
        let robot = ur_robot(name).unwrap();
        let arm = SerialChain::from_urdf(&robot, "arm_base_link", "flange").unwrap();
        let cases = reference["cases"].as_array().unwrap();
        assert!(cases.len() >= 14, "{name}");
        for (i, case) in cases.iter().enumerate() {
            let q: Vec<f64> = case["q"].as_array().unwrap().iter().map(num).collect();
            let (pose, jacobian) = arm.forward_with_jacobian(&q).unwrap();
            let d = max_diff(
                rows_of(&pose.to_homogeneous()),
                json_rows(&case["arm_base_from_flange"]),
            );
            assert!(d < TOL, "{name} case {i}: FK differs by {d:e}");
            let d = max_diff(rows_of(&jacobian), json_rows(&case["jacobian"]));
            assert!(d < TOL, "{name} case {i}: J0 differs by {d:e}");
        }
        let speeds: Vec<f64> = arm.joints().iter().map(|j| j.limits.velocity).collect();
        let d = max_diff(
            speeds.iter().copied(),
            reference["velocity_limits"]
                .as_array()
                .unwrap()
                .iter()
                .map(num),
        );
        assert!(d < 1e-12, "{name}: speed limits {speeds:?}");
        if name != "ur5" {
            // The paper's UR5 keeps the 3.15 rad/s its results were made with; every other
            // model has Universal Robots' published speeds.
            let d = max_diff(
                speeds.iter().copied(),
                reference["velocity_limits_published"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(num),
            );
            assert!(d < 1e-12, "{name}: speed limits {speeds:?}");
        }
        for (j, (joint, limits)) in arm
            .joints()
            .iter()
            .zip(reference["position_limits"].as_array().unwrap())
            .enumerate()
        {
            let l = limits.as_array().unwrap();
            assert_eq!(
                (joint.limits.lower, joint.limits.upper),
                (num(&l[0]), num(&l[1])),
                "{name} joint {j}"
            );
            assert_eq!(
                joint.limits.effort,
                num(&reference["effort_limits"][j]),
                "{name} joint {j}"
            );
        }
    }
}
