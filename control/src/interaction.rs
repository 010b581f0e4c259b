//! Interaction matrices of image points (Eq. 29, corrected; errata 1).
//!
//! For a point at normalized coordinates `(x, y)` and depth `Z` in the camera frame, its image
//! motion under the camera twist `V_co = (v, ω)` (camera frame) is `ṡ = L V_co` with
//! `L = [[-1/Z, 0, x/Z, xy, -(1+x²), y], [0, -1/Z, y/Z, 1+y², -xy, -x]]` (Chaumette &
//! Hutchinson 2006). In pixels, `L_pix = diag(fx, fy) · L`: with `ū = u − cx`, `v̄ = v − cy`
//! and `fx = fy = F` this is the paper's Eq. (29) with row 2, column 4 read `(F² + v̄²)/F`.

use nalgebra::{SMatrix, Vector2};

use crate::camera::Intrinsics;

/// Number of image points (the marker's four squares).
pub const POINTS: usize = 4;
/// Stacked interaction matrix of four points, 8x6.
pub type PointsInteraction = SMatrix<f64, { 2 * POINTS }, 6>;

/// Which interaction matrix the IBVS law inverts (as ViSP's `vpServo::vpServoIteractionMatrixType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InteractionMatrixMode {
    /// L at the current features and depths (default).
    #[default]
    Current,
    /// L at the desired features and depths: constant along the servo.
    Desired,
    /// ½ (L(s, Z) + L(s*, Z*)).
    Mean,
}

/// Interaction matrix of one point in normalized image coordinates.
pub fn point_interaction_normalized(x: f64, y: f64, z: f64) -> SMatrix<f64, 2, 6> {
    let iz = 1.0 / z;
    SMatrix::<f64, 2, 6>::new(
        -iz,
        0.0,
        x * iz,
        x * y,
        -(1.0 + x * x),
        y, //
        0.0,
        -iz,
        y * iz,
        1.0 + y * y,
        -x * y,
        -x,
    )
}

/// Interaction matrix of one point in pixels: `diag(fx, fy)` times the normalized one.
pub fn point_interaction_pixel(pixel: &Vector2<f64>, z: f64, k: &Intrinsics) -> SMatrix<f64, 2, 6> {
    let xy = k.normalize(pixel);
    let mut l = point_interaction_normalized(xy.x, xy.y, z);
    l.row_mut(0).scale_mut(k.fx);
    l.row_mut(1).scale_mut(k.fy);
    l
}

/// Four points stacked, in normalized coordinates: rows (x1, y1, ..., x4, y4).
pub fn points_interaction_normalized(
    points: &[Vector2<f64>; POINTS],
    depths: &[f64; POINTS],
) -> PointsInteraction {
    let mut l = PointsInteraction::zeros();
    for (i, (p, &z)) in points.iter().zip(depths).enumerate() {
        l.fixed_view_mut::<2, 6>(2 * i, 0)
            .copy_from(&point_interaction_normalized(p.x, p.y, z));
    }
    l
}

/// Four points stacked, in pixels: the corrected Eq. (29), rows (u1, v1, ..., u4, v4).
pub fn points_interaction_pixel(
    pixels: &[Vector2<f64>; POINTS],
    depths: &[f64; POINTS],
    k: &Intrinsics,
) -> PointsInteraction {
    let mut l = PointsInteraction::zeros();
    for (i, (p, &z)) in pixels.iter().zip(depths).enumerate() {
        l.fixed_view_mut::<2, 6>(2 * i, 0)
            .copy_from(&point_interaction_pixel(p, z, k));
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

    /// Pixel motion of fixed world points as the camera moves by its body twist, by central
    /// differences, against L_pix · V.
    #[test]
    fn pixel_interaction_matches_finite_differences() {
        let k = Intrinsics::new(650.0, 710.0, 600.5, 371.25, 1280, 720).expect("valid");
        let points = [
            Point3::new(-0.12, -0.08, 0.9),
            Point3::new(0.15, -0.1, 1.1),
            Point3::new(0.11, 0.14, 0.8),
            Point3::new(-0.2, 0.09, 1.3),
        ];
        let twist = Vector6::new(0.05, -0.03, 0.1, 0.2, -0.15, 0.3);
        let h = 1e-6;
        let moved = |s: f64| -> Vec<Vector2<f64>> {
            let step = Isometry3::from_parts(
                Translation3::from(twist.fixed_rows::<3>(0) * s),
                UnitQuaternion::from_scaled_axis(Vector3::from(twist.fixed_rows::<3>(3)) * s),
            );
            // camera_from_point after the camera moved by `step` (camera_from_camera').
            points
                .iter()
                .map(|p| k.project(&(step.inverse() * p)))
                .collect()
        };
        let (plus, minus) = (moved(h), moved(-h));
        let pixels: [Vector2<f64>; 4] = std::array::from_fn(|i| k.project(&points[i]));
        let depths: [f64; 4] = std::array::from_fn(|i| points[i].z);
        let l = points_interaction_pixel(&pixels, &depths, &k);
        let predicted = l * twist;
        for i in 0..4 {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            assert_relative_eq!(predicted[2 * i], fd.x, epsilon = 1e-5);
            assert_relative_eq!(predicted[2 * i + 1], fd.y, epsilon = 1e-5);
        }
    }

    #[test]
    fn eq29_corrected_with_equal_focal_lengths() {
        // The paper's closed form in centred pixels, with (F² + v²)/F in row 2, column 4.
        let f = 700.0;
        let k = Intrinsics::new(f, f, 640.0, 360.0, 1280, 720).expect("valid");
        let (u, v, z) = (812.0 - 640.0, 233.0 - 360.0, 0.7);
        let l = point_interaction_pixel(&Vector2::new(812.0, 233.0), z, &k);
        let printed = SMatrix::<f64, 2, 6>::new(
            -f / z,
            0.0,
            u / z,
            u * v / f,
            -(f * f + u * u) / f,
            v, //
            0.0,
            -f / z,
            v / z,
            (f * f + v * v) / f,
            -u * v / f,
            -u,
        );
        assert_relative_eq!(l, printed, epsilon = 1e-9);
    }
}
