//! Hand-eye calibration against OpenCV's `calibrateHandEye` (Tsai, Park, Daniilidis) on the
//! cases of `control/tests/reference/hand_eye_opencv.json` (made by hand_eye_reference.py): the
//! same answer as OpenCV's for each method, exact data and noisy (Tsai: see the tolerance).

use hvs_control::calibration::{HandEyeMethod, HandEyeSample, solve_hand_eye};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use serde_json::Value;

fn iso(v: &Value) -> Isometry3<f64> {
    let m = Matrix4::from_fn(|r, c| v[r][c].as_f64().unwrap());
    let rot = Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&Matrix3::from(rot)));
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot)
}

#[test]
fn hand_eye_matches_opencv_for_every_method() {
    let text = include_str!("../reference/hand_eye_opencv.json");
    let data: Value = serde_json::from_str(text).unwrap();
    let mut worst = Vec::new();
    for case in data["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let samples: Vec<HandEyeSample> = case["base_from_gripper"]
            .as_array()
            .unwrap()
            .iter()
            .zip(case["camera_from_target"].as_array().unwrap())
            .map(|(g, v)| HandEyeSample {
                base_from_gripper: iso(g),
                camera_from_target: iso(v),
            })
            .collect();
        let truth = iso(&case["true_gripper_from_camera"]);
        for m in HandEyeMethod::ALL {
            let opencv = iso(&case["opencv_gripper_from_camera"][m.name()]);
            let ours = solve_hand_eye(&samples, m).unwrap();
            let dt = (ours.translation.vector - opencv.translation.vector).norm();
            let dr = ours.rotation.angle_to(&opencv.rotation);
            let et = (ours.translation.vector - truth.translation.vector).norm();
            eprintln!(
                "{name} {}: {:.2e} m, {:.2e} rad from OpenCV; {:.3} mm from the truth",
                m.name(),
                dt,
                dr,
                et * 1e3
            );
            worst.push((m, format!("{name} {}", m.name()), dt, dr));
        }
    }
    for (m, what, dt, dr) in worst {
        // Park and Daniilidis agree with OpenCV 5.1 to rounding. Tsai agrees exactly on exact
        // data; on noisy data OpenCV 5.1's Tsai answer differs by up to 3e-5 m and 3e-5 rad from
        // the textbook least squares (the same equations as its published source, solved with
        // numpy too give our answer), 40 times less than either's error to the truth.
        let (lt, lr) = match m {
            HandEyeMethod::Tsai => (1e-4, 1e-4),
            _ => (1e-9, 1e-9),
        };
        assert!(dt < lt && dr < lr, "{what}: {dt} m, {dr} rad from OpenCV");
    }
}
