//! Interaction matrices, IBVS velocities, the θu feature and the adaptive gain against ViSP 3.5.
//! Data: control/tests/reference/visp.json, made by visp_reference.cpp.

use hvs_control::camera::Intrinsics;
use hvs_control::gain::{AdaptiveGain, Gain};
use hvs_control::ibvs::{FeatureSpace, Ibvs, ImagePoints};
use hvs_control::interaction::{InteractionMatrixMode, points_interaction_normalized};
use hvs_control::pbvs::l_w;
use hvs_control::so3::theta_u;
use nalgebra::{Matrix3, Vector2, Vector3};

use crate::{isometry, json_rows, load, matrix, max_diff, num, rotation, rows_of, vector};

/// ViSP prints 17 significant digits; its SVD and ours differ in rounding only.
const TOL: f64 = 1e-9;

/// Normalized-coordinate features as ImagePoints under unit intrinsics (pixel = x).
fn unit_intrinsics() -> Intrinsics {
    Intrinsics::new(1.0, 1.0, 0.0, 0.0, 1, 1).unwrap()
}

fn points(features: &nalgebra::DMatrix<f64>, desired: bool) -> ImagePoints {
    let o = if desired { 3 } else { 0 };
    ImagePoints {
        pixels: std::array::from_fn(|i| Vector2::new(features[(i, o)], features[(i, o + 1)])),
        depths: std::array::from_fn(|i| features[(i, o + 2)]),
    }
}

fn adaptive_gain(doc: &serde_json::Value) -> AdaptiveGain {
    let a = &doc["adaptive"];
    AdaptiveGain::new(
        num(&a["gain_at_zero"]),
        num(&a["gain_at_infinity"]),
        num(&a["slope_at_zero"]),
    )
    .unwrap()
}

#[test]
fn ibvs_matches_visp_in_all_three_interaction_modes() {
    let doc = load("visp.json");
    let lambda = num(&doc["lambda"]);
    let adaptive = adaptive_gain(&doc);
    let k = unit_intrinsics();
    for (i, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let f = matrix(&case["features_x_y_z_xd_yd_zd"]);
        let (cur, des) = (points(&f, false), points(&f, true));
        let l = points_interaction_normalized(&cur.pixels, &cur.depths);
        let d = max_diff(rows_of(&l), json_rows(&case["interaction_current"]));
        assert!(d < TOL, "case {i}: interaction matrix differs by {d:e}");
        for (mode, key) in [
            (InteractionMatrixMode::Current, "v_current"),
            (InteractionMatrixMode::Desired, "v_desired"),
            (InteractionMatrixMode::Mean, "v_mean"),
        ] {
            let law = Ibvs {
                gain: Gain::Constant(lambda),
                interaction: mode,
                space: FeatureSpace::Normalized,
                ..Ibvs::default()
            };
            let out = law.camera_twist(&cur, &des, &k);
            let d = max_diff(
                out.camera_twist.iter().copied(),
                vector(&case[key]).iter().copied(),
            );
            assert!(
                d < TOL,
                "case {i}: {key} differs by {d:e}: {:?}",
                out.camera_twist
            );
            if mode == InteractionMatrixMode::Mean {
                let d = max_diff(
                    rows_of(&out.interaction),
                    json_rows(&case["interaction_mean"]),
                );
                assert!(
                    d < TOL,
                    "case {i}: mean interaction matrix differs by {d:e}"
                );
            }
        }
        let law = Ibvs {
            gain: Gain::Adaptive(adaptive),
            space: FeatureSpace::Normalized,
            ..Ibvs::default()
        };
        let out = law.camera_twist(&cur, &des, &k);
        let d = max_diff(
            out.camera_twist.iter().copied(),
            vector(&case["v_current_adaptive"]).iter().copied(),
        );
        assert!(d < TOL, "case {i}: adaptive-gain velocity differs by {d:e}");
    }
}

#[test]
fn adaptive_gain_matches_visp() {
    let doc = load("visp.json");
    let g = adaptive_gain(&doc);
    for pair in doc["adaptive"]["values"].as_array().unwrap() {
        let (x, expected) = (num(&pair[0]), num(&pair[1]));
        assert!(
            (g.value(x) - expected).abs() < 1e-14,
            "λ({x}) = {} vs ViSP {expected}",
            g.value(x)
        );
    }
}

/// ViSP's θu feature of c*Rc has `d(θu)/dt = L_v ω_c` (ω in the current camera frame). Our L_w
/// is for θu of δR = R R0ᵀ with ω in the world. With R = wRc, R0 = wRc*, δR = R0 (c*Rc) R0ᵀ,
/// so θu(δR) = R0 θu(c*Rc) and ω = R ω_c: the two must satisfy L_w(R0 φ) = R0 L_v(φ) Rᵀ.
/// This pins the sign of the middle term of Eq. (26) (errata 2) against ViSP.
#[test]
fn l_w_agrees_with_visp_theta_u_feature() {
    let doc = load("visp.json");
    for (i, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let c_mo = isometry(&case["camera_from_object"]);
        let cd_mo = isometry(&case["camera_desired_from_object"]);
        // Pick the world = object frame: R = oRc, R0 = oRc*.
        let r = c_mo.rotation.inverse().to_rotation_matrix();
        let r0 = cd_mo.rotation.inverse().to_rotation_matrix();
        let phi = vector(&case["theta_u_cdRc"]);
        let phi = Vector3::new(phi[0], phi[1], phi[2]);
        let full = matrix(&case["interaction_theta_u_cdRc"]);
        let l_visp = Matrix3::from_fn(|r, c| full[(r, c + 3)]);
        let lhs = l_w(&(r0 * phi));
        let rhs = r0.matrix() * l_visp * r.matrix().transpose();
        let d = max_diff(rows_of(&lhs), rows_of(&rhs));
        assert!(d < TOL, "case {i}: L_w vs ViSP differs by {d:e}");
        // And ViSP's φ is θu of c*Rc as we compute it.
        let cd_rc = (cd_mo * c_mo.inverse()).rotation.to_rotation_matrix();
        assert!((theta_u(&cd_rc) - phi).norm() < TOL, "case {i}: θu differs");
    }
}

#[test]
fn theta_u_matches_visp_near_zero_and_pi() {
    let doc = load("visp.json");
    for (i, case) in doc["theta_u"].as_array().unwrap().iter().enumerate() {
        let r = rotation(&case["rotation"]);
        let expected = vector(&case["theta_u"]);
        let expected = Vector3::new(expected[0], expected[1], expected[2]);
        let ours = theta_u(&r);
        // Within 1e-6 of π, θu and −θu are the same rotation to that accuracy: accept either.
        let d = (ours - expected).norm().min((ours + expected).norm());
        let tol = if expected.norm() > std::f64::consts::PI - 1e-5 {
            1e-6
        } else {
            1e-9
        };
        assert!(d < tol, "case {i}: θu {ours:?} vs ViSP {expected:?}");
    }
}
