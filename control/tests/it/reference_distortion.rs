//! The plumb-bob model against OpenCV (`undistort_opencv.json`, made by
//! undistort_reference.py): distorting an ideal pixel gives OpenCV's `projectPoints`, and
//! undistorting gives OpenCV's `undistortPoints` iterated to convergence.

use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use nalgebra::Vector2;
use serde_json::Value;

fn px(v: &Value) -> Vector2<f64> {
    Vector2::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
}

#[test]
fn distortion_matches_opencv_both_ways() {
    let data: Value =
        serde_json::from_str(include_str!("../reference/undistort_opencv.json")).unwrap();
    for case in data["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let m = &case["camera_matrix"];
        let f = |r: usize, c: usize| m[r][c].as_f64().unwrap();
        let k = Intrinsics::new(f(0, 0), f(1, 1), f(0, 2), f(1, 2), 1280, 720).unwrap();
        let coefficients: Vec<f64> = case["distortion"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let d = Distortion::from_coefficients(&coefficients).unwrap();
        let (mut worst_fwd, mut worst_inv, mut worst_default) = (0.0f64, 0.0f64, 0.0f64);
        let list = |key: &str| case[key].as_array().unwrap().clone();
        for (((ideal, distorted), ocv), ocv_default) in list("ideal_px")
            .iter()
            .zip(list("distorted_px").iter())
            .zip(list("opencv_undistorted_px").iter())
            .zip(list("opencv_undistorted_default_px").iter())
        {
            worst_fwd = worst_fwd.max((d.distort_pixel(&k, &px(ideal)) - px(distorted)).norm());
            let ours = d.undistort_pixel(&k, &px(distorted)).unwrap();
            worst_inv = worst_inv.max((ours - px(ocv)).norm());
            worst_default = worst_default.max((ours - px(ocv_default)).norm());
        }
        eprintln!(
            "{name}: distort {worst_fwd:.2e} px from projectPoints, undistort {worst_inv:.2e} px from converged undistortPoints ({worst_default:.2e} px from its 5 default iterations)"
        );
        assert!(worst_fwd < 1e-6, "{name}: {worst_fwd} px");
        assert!(worst_inv < 1e-6, "{name}: {worst_inv} px");
    }
}
