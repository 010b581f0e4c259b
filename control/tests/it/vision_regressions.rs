//! Regression tests for the detector's failures on the broad set (control/tests/vision/broad/)
//! and on views rendered here like the ones reported, one per kind of failure.

use hvs_control::camera::Intrinsics;
use hvs_control::vision::{DetectorConfig, MarkerDetection, MarkerModel, NotFound, detect};
use image::GrayImage;
use nalgebra::{Point3, Rotation3, Vector2, Vector3};

use crate::vision_broad::{add_noise, broad_case, load_noisy, truth_points};

pub fn worst_centre_error(found: &MarkerDetection, truth: &[Vector2<f64>]) -> f64 {
    found
        .points
        .iter()
        .zip(truth)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
}

/// Detects the marker in broad-set image `name` (noise added) and returns the worst centre
/// error, failing with the reason when it is not found.
fn broad_centre_error(name: &str) -> f64 {
    let case = broad_case(name);
    let found = detect(
        &load_noisy(&case),
        &MarkerModel::default(),
        &DetectorConfig::default(),
    )
    .unwrap_or_else(|e| panic!("{name}: not found: {e}"));
    worst_centre_error(&found, &truth_points(&case["points"]))
}

/// A view of the default marker as make_broad_set.py draws it: the camera `distance` from the
/// board centre, at `yaw` and `pitch` (deg) seen from the board, rolled by `roll`, looking at
/// the centre. Returns `camera_from_marker` as (R, t).
pub fn look_at(distance: f64, yaw: f64, pitch: f64, roll: f64) -> (Rotation3<f64>, Vector3<f64>) {
    let (yaw, pitch, roll) = (yaw.to_radians(), pitch.to_radians(), roll.to_radians());
    let c = distance
        * Vector3::new(
            yaw.sin() * pitch.cos(),
            pitch.sin(),
            yaw.cos() * pitch.cos(),
        );
    let z = -c.normalize();
    let x = Vector3::new(0.0, -1.0, 0.0).cross(&z).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll)
        * Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
            x.transpose(),
            y.transpose(),
            z.transpose(),
        ]));
    (r, -(r * c))
}

/// Renders the default marker (board 235, squares 18, background 120) by 4x4 supersampling,
/// then a Gaussian blur of `blur` px, the response `255 (I/255)^gamma`, rounding. Returns the
/// image and the true square centres.
pub fn render(
    k: &Intrinsics,
    pose: (Rotation3<f64>, Vector3<f64>),
    blur: f64,
    gamma: f64,
) -> (GrayImage, Vec<Vector2<f64>>) {
    let marker = MarkerModel::default();
    let (r, t) = pose;
    let project = |x: f64, y: f64| k.project(&Point3::from(r * Vector3::new(x, y, 0.0) + t));
    // Pixel → marker plane: the inverse of the plane's homography.
    let h = nalgebra::Matrix3::new(k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0)
        * nalgebra::Matrix3::from_columns(&[
            r.matrix().column(0),
            r.matrix().column(1),
            t.column(0),
        ]);
    let inv = h.try_inverse().unwrap();
    let (w, hgt) = (k.width as usize, k.height as usize);
    let half = marker.board_size[0] / 2.0;
    let side = marker.square_side / 2.0;
    let mut img = vec![120.0f64; w * hgt];
    for y in 0..hgt {
        for x in 0..w {
            let mut sum = 0.0;
            for sy in 0..4 {
                for sx in 0..4 {
                    let p = inv
                        * Vector3::new(
                            x as f64 + (sx as f64 + 0.5) / 4.0 - 0.5,
                            y as f64 + (sy as f64 + 0.5) / 4.0 - 0.5,
                            1.0,
                        );
                    let (mx, my) = (p.x / p.z, p.y / p.z);
                    sum += if p.z <= 0.0 || mx.abs() > half || my.abs() > half {
                        120.0
                    } else if marker
                        .centres
                        .iter()
                        .any(|c| (mx - c.x).abs() <= side && (my - c.y).abs() <= side)
                    {
                        18.0
                    } else {
                        235.0
                    };
                }
            }
            img[y * w + x] = sum / 16.0;
        }
    }
    if blur > 0.0 {
        let radius = (3.5 * blur).ceil() as usize;
        let kernel: Vec<f64> = (0..=2 * radius)
            .map(|i| (-((i as f64 - radius as f64) / blur).powi(2) / 2.0).exp())
            .collect();
        let norm: f64 = kernel.iter().sum();
        let blur_1d = |src: &[f64], stride: usize, n: usize, count: usize, step: usize| {
            let mut out = src.to_vec();
            for line in 0..count {
                for i in 0..n {
                    let mut acc = 0.0;
                    for (j, kv) in kernel.iter().enumerate() {
                        let at = (i + j).saturating_sub(radius).min(n - 1);
                        acc += kv * src[line * step + at * stride];
                    }
                    out[line * step + i * stride] = acc / norm;
                }
            }
            out
        };
        img = blur_1d(&img, 1, w, hgt, w);
        img = blur_1d(&img, w, hgt, w, 1);
    }
    let out = GrayImage::from_fn(k.width, k.height, |x, y| {
        let v = img[y as usize * w + x as usize];
        image::Luma([(255.0 * (v / 255.0).powf(gamma)).round().clamp(0.0, 255.0) as u8])
    });
    let truth = marker.centres.iter().map(|c| project(c.x, c.y)).collect();
    (out, truth)
}

/// Oblique views (yaw and pitch 40-50 deg): the layout test took each square's corners in the
/// order of their angle about the square, which is not the marker's order once a square is seen
/// as a diamond, and rejected true projections ("4 square-like regions, but no four of them
/// form the marker layout").
#[test]
fn oblique_views_pass_the_layout_test() {
    for name in ["b0007_pos", "b0009_pos", "b0239_pos"] {
        let err = broad_centre_error(name);
        assert!(err < 0.25, "{name}: centre error {err:.3} px");
    }
}

/// Squares of 7-9 px: the candidates came from half- and quarter-scale images only (with a
/// 64 px² floor), where such squares vanish, and the reason given was untrue ("1 square(s)
/// fully visible, 4 needed", "no dark squares in the image") though all four were in view.
#[test]
fn small_squares_are_found_at_full_resolution() {
    for name in ["b0061_pos", "b0069_pos", "b0113_pos"] {
        let err = broad_centre_error(name);
        assert!(err < 0.2, "{name}: centre error {err:.3} px");
    }
}

/// A marker whose squares are below the smallest side the detector locates is reported as
/// such, not as missing squares; one just above it is found.
#[test]
fn too_small_squares_say_so() {
    let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
    let marker = MarkerModel::default();
    let config = DetectorConfig::default();
    // Squares of 0.06 m at 500 px focal length: 4.3 px at 7 m, 6 px at 5 m.
    let (img, _) = render(&k, look_at(7.0, 10.0, -5.0, 3.0), 0.0, 1.0);
    match detect(&img, &marker, &config) {
        Err(NotFound::TooSmall {
            too_small, side_px, ..
        }) => assert!(too_small > 0 && side_px < 5.0, "{too_small} {side_px}"),
        other => panic!("at 7 m: expected TooSmall, got {other:?}"),
    }
    let (img, truth) = render(&k, look_at(5.0, 10.0, -5.0, 3.0), 0.0, 1.0);
    let found = detect(&img, &marker, &config).unwrap_or_else(|e| panic!("at 5 m: {e}"));
    let err = worst_centre_error(&found, &truth);
    assert!(err < 0.1, "at 5 m: centre error {err:.3} px");
}

/// Strong perspective with blur and gamma: "square 2 of the marker: its edges could not be
/// located precisely" was reported at 0.9 m, yaw 44 deg, pitch -40 deg, blur 2 px, noise 3,
/// gamma 0.6. Rendered here, such views failed the old layout test instead (all 20 at
/// 640x480 below); b0020_pos failed refinement, and b0110_pos and b0232_pos did while the
/// profiles near an acute corner still left the square through the adjacent side.
#[test]
fn oblique_blurred_views_with_gamma_are_refined() {
    let cameras = [
        (
            Intrinsics::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap(),
            &[-20.0, -10.0, 0.0, 10.0, 20.0][..],
        ),
        (Intrinsics::default(), &[0.0][..]),
    ];
    for (k, rolls) in cameras {
        for &roll in rolls {
            for (yaw, pitch) in [(44.0, -40.0), (-44.0, -40.0), (44.0, 40.0), (-44.0, 40.0)] {
                let (mut img, truth) = render(&k, look_at(0.9, yaw, pitch, roll), 2.0, 0.6);
                add_noise(&mut img, 3.0, 7);
                let view = format!(
                    "{}x{} yaw {yaw} pitch {pitch} roll {roll}",
                    k.width, k.height
                );
                let found = detect(&img, &MarkerModel::default(), &DetectorConfig::default())
                    .unwrap_or_else(|e| panic!("{view}: not found: {e}"));
                let err = worst_centre_error(&found, &truth);
                assert!(err < 0.3, "{view}: centre error {err:.3} px");
            }
        }
    }
    for name in ["b0020_pos", "b0110_pos", "b0232_pos"] {
        let err = broad_centre_error(name);
        assert!(err < 0.4, "{name}: centre error {err:.3} px");
    }
}

/// Close, strongly blurred views with gamma: the edge model (the area under a step) is exact
/// for any symmetric blur, but a nonlinear response shifts every edge, and truncated profiles
/// and unconverged passes left centres 0.6-1.2 px off (b0084: no blur, refinement stopped
/// after two passes from a corner 9 px off).
#[test]
fn centres_hold_under_blur_and_perspective() {
    for name in ["b0084_pos", "b0162_pos", "b0228_pos"] {
        let err = broad_centre_error(name);
        assert!(err < 0.3, "{name}: centre error {err:.3} px");
    }
}
