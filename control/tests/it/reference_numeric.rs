//! θu, pixel IBVS with fx ≠ fy, the Kalman filter and the whole hybrid law against
//! numpy / scipy / filterpy / Pinocchio. Data: control/tests/reference/numeric.json, made by
//! numeric_reference.py.

use hvs_control::camera::Intrinsics;
use hvs_control::gain::Gain;
use hvs_control::ibvs::{Ibvs, ImagePoints};
use hvs_control::interaction::InteractionMatrixMode;
use hvs_control::kalman::{KalmanSettings, PoseKalmanFilter};
use hvs_control::kinematics::{ArmJoints, BasePose, LinkNames, MobileManipulator, default_robot};
use hvs_control::law::{ServoInputs, ServoLaw, joint_command};
use hvs_control::pinv::PseudoInverseMethod;
use hvs_control::so3::theta_u;
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector2, Vector3, Vector6};
use serde_json::Value;

use crate::{json_rows, load, matrix, max_diff, num, rotation, rows_of, vector};

fn points(pixels: &Value, depths: &Value) -> ImagePoints {
    let p = matrix(pixels);
    let z = vector(depths);
    ImagePoints {
        pixels: std::array::from_fn(|i| Vector2::new(p[(i, 0)], p[(i, 1)])),
        depths: std::array::from_fn(|i| z[i]),
    }
}

fn matrix6(v: &Value) -> Matrix6<f64> {
    let m = matrix(v);
    Matrix6::from_fn(|r, c| m[(r, c)])
}

fn vec3(v: &Value) -> Vector3<f64> {
    let x = vector(v);
    Vector3::new(x[0], x[1], x[2])
}

#[test]
fn theta_u_matches_scipy() {
    let doc = load("numeric.json");
    for (i, case) in doc["theta_u"].as_array().unwrap().iter().enumerate() {
        let expected = vec3(&case["theta_u"]);
        let ours = theta_u(&rotation(&case["rotation"]));
        let near_pi = expected.norm() > std::f64::consts::PI - 1e-6;
        let d = if near_pi {
            (ours - expected).norm().min((ours + expected).norm())
        } else {
            (ours - expected).norm()
        };
        assert!(d < 1e-9, "case {i}: θu {ours:?} vs scipy {expected:?}");
    }
}

#[test]
fn pixel_ibvs_matches_closed_form_with_unequal_focal_lengths() {
    let doc = load("numeric.json");
    let k = vector(&doc["intrinsics_fx_fy_cx_cy"]);
    let k = Intrinsics::new(k[0], k[1], k[2], k[3], 1280, 720).unwrap();
    for (i, case) in doc["ibvs_pixel"].as_array().unwrap().iter().enumerate() {
        let cur = points(&case["pixels"], &case["depths"]);
        let des = points(&case["desired_pixels"], &case["desired_depths"]);
        for (mode, key) in [
            (InteractionMatrixMode::Current, "v_current"),
            (InteractionMatrixMode::Desired, "v_desired"),
            (InteractionMatrixMode::Mean, "v_mean"),
        ] {
            let law = Ibvs {
                gain: Gain::Constant(num(&case["gain"])),
                interaction: mode,
                ..Ibvs::default()
            };
            let v = law.camera_twist(&cur, &des, &k).camera_twist;
            let d = max_diff(v.iter().copied(), vector(&case[key]).iter().copied());
            assert!(d < 1e-10, "case {i}: {key} differs by {d:e}");
        }
    }
}

#[test]
fn kalman_filter_matches_numpy_reference() {
    let doc = load("numeric.json");
    let kd = &doc["kalman"];
    let initial = Isometry3::from_parts(
        Translation3::from(vec3(&kd["initial_position"])),
        UnitQuaternion::from_rotation_matrix(&rotation(&kd["initial_rotation"])),
    );
    let settings = KalmanSettings {
        initial_covariance: matrix6(&kd["initial_covariance"]),
        process_noise_per_sec: matrix6(&kd["process_noise_per_sec"]),
        measurement_noise: matrix6(&kd["measurement_noise"]),
    };
    let dt = num(&kd["dt"]);
    let mut kf = PoseKalmanFilter::new(&initial, &settings).unwrap();
    for (i, step) in kd["steps"].as_array().unwrap().iter().enumerate() {
        let t = vector(&step["twist"]);
        kf.predict(&Vector6::from_iterator(t.iter().copied()), dt);
        let measured = Isometry3::from_parts(
            Translation3::from(vec3(&step["measured_position"])),
            UnitQuaternion::from_rotation_matrix(&rotation(&step["measured_rotation"])),
        );
        let c = kf.correct(&measured);
        let pose = kf.pose();
        let checks = [
            (
                "innovation",
                c.innovation.iter().copied().collect::<Vec<_>>(),
                vector(&step["innovation"])
                    .iter()
                    .copied()
                    .collect::<Vec<_>>(),
            ),
            (
                "position",
                pose.translation.vector.iter().copied().collect(),
                vector(&step["position"]).iter().copied().collect(),
            ),
            (
                "rotation",
                rows_of(pose.rotation.to_rotation_matrix().matrix()),
                json_rows(&step["rotation"]),
            ),
            (
                "covariance",
                rows_of(kf.covariance()),
                json_rows(&step["covariance"]),
            ),
        ];
        for (name, ours, theirs) in checks {
            let d = max_diff(ours, theirs);
            assert!(d < 1e-10, "step {i}: {name} differs by {d:e}");
        }
        let m = num(&step["mahalanobis_squared"]);
        assert!(
            (c.mahalanobis_squared - m).abs() < 1e-8 * m.max(1.0),
            "step {i}: Mahalanobis"
        );
    }
}

/// With the orientation fixed, the position block must be filterpy's linear Kalman filter.
#[test]
fn kalman_filter_position_block_matches_filterpy() {
    let doc = load("numeric.json");
    let fp = &doc["kalman_filterpy"];
    let dt = num(&fp["dt"]);
    let settings = KalmanSettings {
        initial_covariance: Matrix6::identity() * num(&fp["initial_variance"]),
        process_noise_per_sec: Matrix6::identity() * num(&fp["process_variance_per_sec"]),
        measurement_noise: Matrix6::identity() * num(&fp["measurement_variance"]),
    };
    let start = Isometry3::from_parts(
        Translation3::from(vec3(&fp["initial_position"])),
        UnitQuaternion::identity(),
    );
    let mut kf = PoseKalmanFilter::new(&start, &settings).unwrap();
    for (i, step) in fp["steps"].as_array().unwrap().iter().enumerate() {
        let u = vec3(&step["velocity"]);
        kf.predict(&Vector6::new(u.x, u.y, u.z, 0.0, 0.0, 0.0), dt);
        let z = Isometry3::from_parts(
            Translation3::from(vec3(&step["measured_position"])),
            UnitQuaternion::identity(),
        );
        kf.correct(&z);
        let d = max_diff(
            kf.pose().translation.vector.iter().copied(),
            vector(&step["position"]).iter().copied(),
        );
        assert!(d < 1e-12, "step {i}: position differs by {d:e}");
        let p = kf.covariance().fixed_view::<3, 3>(0, 0).into_owned();
        let d = max_diff(rows_of(&p), json_rows(&step["covariance"]));
        assert!(d < 1e-12, "step {i}: covariance differs by {d:e}");
    }
}

/// Eq. (33) and Eq. (34) on the embedded robot: Pinocchio's global Jacobian, numpy's
/// pseudo-inverse, scipy's θu.
#[test]
fn hybrid_law_and_joint_command_match_reference() {
    let doc = load("numeric.json");
    let mm = MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap();
    let k = Intrinsics::default();
    let law = ServoLaw::paper_hybrid();
    let base_of = |v: &Value| {
        let b = vector(v);
        BasePose::new(b[0], b[1], b[2])
    };
    let q_of = |v: &Value| ArmJoints::from_iterator(vector(v).iter().copied());
    for (i, case) in doc["hvs_law"].as_array().unwrap().iter().enumerate() {
        assert_eq!(num(&case["kappa"]), 0.1);
        assert_eq!(num(&case["lambda"]), 0.1);
        let now = mm.kinematics(&base_of(&case["base"]), &q_of(&case["q"]));
        let goal = mm.kinematics(&base_of(&case["goal_base"]), &q_of(&case["goal_q"]));
        let current = points(&case["pixels"], &case["depths"]);
        let desired = points(&case["desired_pixels"], &case["desired_depths"]);
        let inputs = ServoInputs {
            world_from_gripper: &now.world_from_gripper,
            world_from_goal: &goal.world_from_gripper,
            world_from_camera: &now.world_from_camera,
            camera_from_gripper: &mm.camera_from_gripper(),
            current: &current,
            desired: &desired,
            intrinsics: &k,
        };
        let out = law.gripper_twist(&inputs);
        let d = max_diff(
            out.pose_error.iter().copied(),
            vector(&case["pose_error"]).iter().copied(),
        );
        assert!(d < 1e-10, "case {i}: e_p differs by {d:e}");
        let d = max_diff(
            out.gripper_twist.iter().copied(),
            vector(&case["gripper_twist"]).iter().copied(),
        );
        assert!(d < 1e-9, "case {i}: V_g differs by {d:e}");
        let (cmd, _) = joint_command(
            &now.global_jacobian,
            &out.gripper_twist,
            PseudoInverseMethod::default(),
        );
        let d = max_diff(
            cmd.iter().copied(),
            vector(&case["command"]).iter().copied(),
        );
        assert!(d < 1e-9, "case {i}: command differs by {d:e}");
        let v = num(&case["lyapunov"]);
        assert!(
            (out.lyapunov() - v).abs() < 1e-9 * v,
            "case {i}: Lyapunov {} vs {v}",
            out.lyapunov()
        );
    }
}
