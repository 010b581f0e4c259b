//! The marker detector and planar pose on images made by OpenCV (control/tests/vision/,
//! make_images.py), against OpenCV's solvePnP, and on inputs that must not break them.

use hvs_control::camera::Intrinsics;
use hvs_control::vision::{
    DetectorConfig, MarkerModel, NotFound, PoseSettings, detect, solve_planar_pose,
};
use image::GrayImage;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde_json::Value;

use crate::{isometry, matrix, num, rotation, vector};

fn vision_doc(name: &str) -> Value {
    let path = format!("{}/tests/vision/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn intrinsics(v: &Value, w: u32, h: u32) -> Intrinsics {
    let k = vector(v);
    Intrinsics::new(k[0], k[1], k[2], k[3], w, h).unwrap()
}

fn load_image(file: &str) -> GrayImage {
    let path = format!("{}/tests/vision/images/{file}", env!("CARGO_MANIFEST_DIR"));
    image::open(&path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .to_luma8()
}

fn points_of(v: &Value) -> Vec<Vector2<f64>> {
    let m = matrix(v);
    (0..m.nrows())
        .map(|r| Vector2::new(m[(r, 0)], m[(r, 1)]))
        .collect()
}

/// Accuracy of centres, corners and pose on every positive image; rejection of every negative.
#[test]
fn detector_and_pose_on_opencv_images() {
    let doc = vision_doc("ground_truth.json");
    let marker = MarkerModel::default();
    let config = DetectorConfig::default();
    let (mut clean_sq, mut clean_n, mut hard_sq, mut hard_n) = (0.0, 0, 0.0, 0);
    for case in doc["images"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let img = load_image(case["file"].as_str().unwrap());
        let result = detect(&img, &marker, &config);
        if !case["found"].as_bool().unwrap() {
            let reason = result.expect_err(&format!(
                "{name}: a marker was reported where none is whole"
            ));
            eprintln!("{name:32} rejected: {reason}");
            if name.contains("cut_by_border") {
                assert!(
                    matches!(reason, NotFound::TooFewSquares { at_border, .. } if at_border > 0),
                    "{name}: {reason}"
                );
            }
            continue;
        }
        let found = result.unwrap_or_else(|e| panic!("{name}: not found: {e}"));
        let truth = points_of(&case["points"]);
        let truth_corners = points_of(&case["corners"]);
        let errs: Vec<f64> = found
            .points
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).norm())
            .collect();
        let corner_errs: Vec<f64> = found
            .all_corners()
            .zip(&truth_corners)
            .map(|(a, b)| (a - b).norm())
            .collect();
        let sq: f64 = errs.iter().map(|e| e * e).sum();
        let k = intrinsics(&case["intrinsics_fx_fy_cx_cy"], img.width(), img.height());
        let pose = solve_planar_pose(
            &marker.centres,
            &found.points,
            &k,
            None,
            &PoseSettings::default(),
        )
        .unwrap();
        let gt = isometry(&case["camera_from_marker"]);
        let dp = (pose.camera_from_marker.translation.vector - gt.translation.vector).norm();
        let da = pose
            .camera_from_marker
            .rotation
            .angle_to(&gt.rotation)
            .to_degrees();
        let distance = num(&case["distance_m"]);
        eprintln!(
            "{name:32} centre max {:.3} px, corner max {:.3} px, layout rms {:.3} px, pose {:.2} mm {:.3} deg",
            errs.iter().fold(0.0f64, |a, &b| a.max(b)),
            corner_errs.iter().fold(0.0f64, |a, &b| a.max(b)),
            found.layout_rms_px,
            dp * 1e3,
            da
        );
        match case["kind"].as_str().unwrap() {
            "clean" => {
                (clean_sq, clean_n) = (clean_sq + sq, clean_n + 4);
                assert!(
                    errs.iter().all(|&e| e < 0.2),
                    "{name}: centre errors {errs:?}"
                );
                if distance <= 1.2 {
                    assert!(
                        dp < 2e-3 && da < 0.2,
                        "{name}: pose off by {dp} m, {da} deg"
                    );
                }
            }
            _ => {
                (hard_sq, hard_n) = (hard_sq + sq, hard_n + 4);
                assert!(
                    errs.iter().all(|&e| e < 0.6),
                    "{name}: centre errors {errs:?}"
                );
            }
        }
    }
    let (clean_rms, hard_rms) = (
        (clean_sq / f64::from(clean_n)).sqrt(),
        (hard_sq / f64::from(hard_n)).sqrt(),
    );
    eprintln!(
        "centre RMS: clean {clean_rms:.4} px over {clean_n} points, hard {hard_rms:.4} px over {hard_n} points"
    );
    assert!(clean_rms < 0.1, "clean centre RMS {clean_rms}");
    assert!(hard_rms < 0.3, "hard centre RMS {hard_rms}");
}

/// Our planar pose against OpenCV's on the same points: ITERATIVE (LM on the same cost) must
/// agree closely; IPPE's analytic (unrefined) solutions must be near ours and its alternative.
#[test]
fn planar_pose_matches_opencv_solvepnp() {
    let doc = vision_doc("pnp_opencv.json");
    let marker = MarkerModel::default();
    for case in doc["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let k = intrinsics(&case["intrinsics_fx_fy_cx_cy"], 1280, 720);
        let image = points_of(&case["image_points"]);
        let ours =
            solve_planar_pose(&marker.centres, &image, &k, None, &PoseSettings::default()).unwrap();
        let it = &case["iterative"];
        let cv = Isometry3::from_parts(
            Translation3::from(Vector3::from_iterator(
                vector(&it["translation"]).iter().copied(),
            )),
            UnitQuaternion::from_rotation_matrix(&rotation(&it["rotation"])),
        );
        let dt = (ours.camera_from_marker.translation.vector - cv.translation.vector).norm();
        let da = ours.camera_from_marker.rotation.angle_to(&cv.rotation);
        let cv_rms = {
            let r = cv.rotation.to_rotation_matrix();
            let ss: f64 = marker
                .centres
                .iter()
                .zip(&image)
                .map(|(o, px)| {
                    let c = r * Vector3::new(o.x, o.y, 0.0) + cv.translation.vector;
                    (k.project(&c.into()) - px).norm_squared()
                })
                .sum();
            (ss / 4.0).sqrt()
        };
        let ippe = case["ippe"].as_array().unwrap();
        // OpenCV reports RMS per coordinate; ours is per point (a factor √2).
        let ippe_rms = |s: &Value| num(&s["rms_px"]) * std::f64::consts::SQRT_2;
        let ippe_best = ippe.iter().map(ippe_rms).fold(f64::INFINITY, f64::min);
        eprintln!(
            "{name:32} ours rms {:.4} px (alt {:?}), OpenCV ITERATIVE rms {cv_rms:.4} px, IPPE best {ippe_best:.4}, |dt| {dt:.2e} m, angle {da:.2e} rad",
            ours.reprojection_rms_px,
            ours.alternative.map(|(_, r)| r),
        );
        // Ours is never worse than OpenCV's refined answer. Where both found the same minimum
        // they differ only along directions the cost hardly constrains (a frontal view's tilt):
        // measured in our own covariance, the gap is a tiny fraction of one standard deviation.
        assert!(
            ours.reprojection_rms_px <= cv_rms + 1e-9,
            "{name}: ours {} vs OpenCV {cv_rms}",
            ours.reprojection_rms_px
        );
        if (ours.reprojection_rms_px - cv_rms).abs() < 1e-6 {
            let dth = (cv.rotation * ours.camera_from_marker.rotation.inverse()).scaled_axis();
            let dtv = cv.translation.vector - ours.camera_from_marker.translation.vector;
            let delta = nalgebra::Vector6::new(dtv.x, dtv.y, dtv.z, dth.x, dth.y, dth.z);
            let m2 = delta.dot(&(ours.covariance.try_inverse().unwrap() * delta));
            assert!(
                m2 < 1e-4,
                "{name}: same cost but poses {m2} (squared sigmas) apart: {dt} m, {da} rad"
            );
        }
        // Each competitive IPPE solution (error within 10x of ours) lies near one of our minima;
        // IPPE's solutions are analytic, not refined, and its mirror one can be far worse than
        // any local minimum (our mirror start then descends to the primary one).
        for s in ippe {
            let t = vector(&s["translation"]);
            if !t.iter().all(|x| x.is_finite()) {
                eprintln!("{name:32} OpenCV IPPE returned a non-finite pose");
                continue;
            }
            let r = UnitQuaternion::from_rotation_matrix(&rotation(&s["rotation"]));
            let angle = |p: &Isometry3<f64>| p.rotation.angle_to(&r);
            let to_best = angle(&ours.camera_from_marker);
            let to_alt = ours.alternative.map_or(f64::INFINITY, |(p, _)| angle(&p));
            eprintln!(
                "{name:32}   IPPE solution rms {:.4} px: {to_best:.4} rad from ours, {to_alt:.4} rad from our alternative",
                ippe_rms(s)
            );
            if ippe_rms(s) < 10.0 * ours.reprojection_rms_px.max(0.1) {
                assert!(
                    to_best.min(to_alt) < 0.05,
                    "{name}: an IPPE solution matches neither of ours"
                );
            }
        }
    }
}

/// At the servo goal (frontal, centred, symmetric) and around it: no NaN, and with tracking the
/// solution does not jump between the mirror poses from frame to frame.
#[test]
fn planar_pose_is_continuous_through_the_frontal_view() {
    let marker = MarkerModel::default();
    let k = Intrinsics::default();
    let mut previous: Option<Isometry3<f64>> = None;
    let mut noise = 0u64;
    for step in -40..=40 {
        // Sweep the viewing angle through frontal, 0.4 m away.
        let yaw = f64::from(step) * 0.1f64.to_radians();
        let truth = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.4),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw),
        );
        let pixels: Vec<Vector2<f64>> = marker
            .centres
            .iter()
            .map(|c| {
                noise = noise
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let n = ((noise >> 33) as f64 / f64::from(1u32 << 31) - 0.5) * 0.1;
                k.project(&(truth * nalgebra::Point3::new(c.x, c.y, 0.0))) + Vector2::new(n, -n)
            })
            .collect();
        let pose = solve_planar_pose(
            &marker.centres,
            &pixels,
            &k,
            previous.as_ref(),
            &PoseSettings::default(),
        )
        .unwrap();
        let p = pose.camera_from_marker;
        assert!(
            p.translation.vector.iter().all(|x| x.is_finite()),
            "step {step}: non-finite pose"
        );
        if let Some(prev) = previous {
            let jump = prev.rotation.angle_to(&p.rotation).to_degrees();
            assert!(jump < 1.0, "step {step}: the pose jumped by {jump} deg");
        }
        previous = Some(p);
    }
}

fn no_panic(img: &GrayImage) {
    let _ = detect(img, &MarkerModel::default(), &DetectorConfig::default());
}

#[test]
fn detector_never_panics_on_odd_images() {
    for (w, h) in [
        (0, 0),
        (1, 1),
        (0, 100),
        (15, 15),
        (16, 16),
        (17, 3),
        (3, 900),
    ] {
        no_panic(&GrayImage::new(w, h));
    }
    for v in [0u8, 255, 128] {
        let img = GrayImage::from_pixel(640, 480, image::Luma([v]));
        let e = detect(&img, &MarkerModel::default(), &DetectorConfig::default()).unwrap_err();
        assert!(matches!(e, NotFound::NoContrast { .. }), "{e}");
    }
    // Noise, stripes, checkerboards, a single dark square, random blobs.
    let mut s = 1u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
        (s >> 56) as u8
    };
    let noise = GrayImage::from_fn(641, 479, |_, _| image::Luma([rnd()]));
    no_panic(&noise);
    no_panic(&GrayImage::from_fn(1280, 720, |x, _| {
        image::Luma([if x % 2 == 0 { 0 } else { 255 }])
    }));
    no_panic(&GrayImage::from_fn(1280, 720, |x, y| {
        image::Luma([if (x / 7 + y / 7) % 2 == 0 { 0 } else { 255 }])
    }));
    no_panic(&GrayImage::from_fn(200, 200, |x, y| {
        image::Luma([if (50..120).contains(&x) && (60..130).contains(&y) {
            0
        } else {
            255
        }])
    }));
    let blobs = GrayImage::from_fn(800, 600, |x, y| {
        let (fx, fy) = (f64::from(x) / 37.0, f64::from(y) / 23.0);
        image::Luma([if (fx.sin() * fy.cos()) > 0.3 { 10 } else { 240 }])
    });
    no_panic(&blobs);
}

/// The pose solver rejects bad input with an error instead of a NaN pose.
#[test]
fn planar_pose_rejects_bad_input() {
    let k = Intrinsics::default();
    let m = MarkerModel::default();
    let px = [Vector2::new(500.0, 300.0); 4];
    assert!(solve_planar_pose(&m.centres, &px, &k, None, &PoseSettings::default()).is_err());
    assert!(
        solve_planar_pose(
            &m.centres[..3],
            &px[..3],
            &k,
            None,
            &PoseSettings::default()
        )
        .is_err()
    );
    let nan = [Vector2::new(f64::NAN, 1.0); 4];
    assert!(solve_planar_pose(&m.centres, &nan, &k, None, &PoseSettings::default()).is_err());
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    fn scene() -> impl Strategy<Value = GrayImage> {
        (
            16u32..160,
            16u32..120,
            proptest::collection::vec((0u32..160, 0u32..120, 1u32..60, 1u32..60, 0u8..=255), 0..12),
            0u8..=255,
            any::<u64>(),
        )
            .prop_map(|(w, h, rects, bg, seed)| {
                let mut s = seed;
                GrayImage::from_fn(w, h, |x, y| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let mut v = bg;
                    for &(rx, ry, rw, rh, c) in &rects {
                        if (rx..rx + rw).contains(&x) && (ry..ry + rh).contains(&y) {
                            v = c;
                        }
                    }
                    image::Luma([v.saturating_add((s >> 61) as u8)])
                })
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn detector_never_panics(img in scene()) {
            let _ = detect(&img, &MarkerModel::default(), &DetectorConfig::default());
        }

        #[test]
        fn planar_pose_is_finite_or_an_error(
            raw in proptest::collection::vec(prop_oneof![-2000.0..3000.0f64, Just(0.0), Just(1e300), Just(-1e-300), Just(f64::NAN)], 8)
        ) {
            let px: Vec<Vector2<f64>> = raw.chunks(2).map(|c| Vector2::new(c[0], c[1])).collect();
            if let Ok(p) = solve_planar_pose(&MarkerModel::default().centres, &px, &Intrinsics::default(), None, &PoseSettings::default()) {
                prop_assert!(p.camera_from_marker.translation.vector.iter().all(|x| x.is_finite()));
                prop_assert!(p.reprojection_rms_px.is_finite());
            }
        }
    }
}
