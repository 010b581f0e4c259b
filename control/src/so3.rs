//! Rotations: the skew matrix, θu (axis-angle) in both directions, and the paper's Eq. (53).
//!
//! θu is the rotation vector: axis u (unit) times angle θ in [0, π]. It is what ViSP calls
//! `vpThetaUVector` and scipy `Rotation.as_rotvec`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The cross-product matrix: `skew(a) * b == a.cross(&b)` (the paper's `[a]×`).
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// θu of a rotation matrix: the proper axis-angle vector, with θ in [0, π].
///
/// Goes through the unit quaternion (Shepperd's branch-free-of-cancellation construction in
/// nalgebra), so it is accurate near θ = 0 (no division by sin θ) and near θ = π (where the
/// trace-based formula loses the axis). At exactly θ = π the sign of u is arbitrary, as it
/// must be.
pub fn theta_u(rotation: &Rotation3<f64>) -> Vector3<f64> {
    theta_u_of_quaternion(&UnitQuaternion::from_rotation_matrix(rotation))
}

/// θu of a unit quaternion, θ in [0, π].
pub fn theta_u_of_quaternion(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    let theta = 2.0 * s.atan2(w);
    // θ / sin(θ/2) with sin(θ/2) = s: 2 atan(s/w) / s = (2/w)(1 - s²/(3w²) + ...) near zero.
    let scale = if s < 1e-8 {
        2.0 / w * (1.0 - s * s / (3.0 * w * w))
    } else {
        theta / s
    };
    v * scale
}

/// The rotation whose θu is `theta_u` (the exponential map of SO(3)).
pub fn rotation_from_theta_u(theta_u: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::new(*theta_u)
}

/// The paper's Eq. (53): roll-pitch-yaw angles of δR,
/// `(atan2(R32, R33), atan2(-R31, sqrt(R32² + R33²)), atan2(R21, R11))`.
///
/// It equals θu only to first order (about 0.016 rad apart at 15°, and far apart for large
/// rotations; errata 6), so the servo laws use [`theta_u`]; this is offered as an option for
/// reproducing the paper. `atan2` replaces the printed `atan` so the angles keep their quadrant.
pub fn paper_rpy_angles(delta: &Rotation3<f64>) -> Vector3<f64> {
    let r = delta.matrix();
    Vector3::new(
        r[(2, 1)].atan2(r[(2, 2)]),
        (-r[(2, 0)]).atan2(r[(2, 1)].hypot(r[(2, 2)])),
        r[(1, 0)].atan2(r[(0, 0)]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn rotation_strategy(max_angle: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, 0.0..max_angle)
            .prop_filter("axis must not be zero", |(x, y, z, _)| {
                x * x + y * y + z * z > 1e-6
            })
            .prop_map(|(x, y, z, angle)| Vector3::new(x, y, z).normalize() * angle)
    }

    proptest! {
        #[test]
        fn theta_u_round_trips(tu in rotation_strategy(std::f64::consts::PI - 1e-6)) {
            let back = theta_u(&rotation_from_theta_u(&tu));
            prop_assert!((back - tu).norm() < 1e-10, "{tu:?} -> {back:?}");
        }

        #[test]
        fn theta_u_of_inverse_is_negated(tu in rotation_strategy(3.0)) {
            let r = rotation_from_theta_u(&tu);
            prop_assert!((theta_u(&r.inverse()) + theta_u(&r)).norm() < 1e-10);
        }

        #[test]
        fn theta_u_angle_never_exceeds_pi(tu in rotation_strategy(6.0)) {
            let back = theta_u(&rotation_from_theta_u(&tu));
            prop_assert!(back.norm() <= std::f64::consts::PI + 1e-12);
            // Same rotation either way.
            // (Compared as matrices: an angle through acos is only good to ~1e-8 near zero.)
            let err = (rotation_from_theta_u(&back).matrix() - rotation_from_theta_u(&tu).matrix()).norm();
            prop_assert!(err < 1e-12, "{tu:?} -> {back:?}: {err}");
        }
    }

    #[test]
    fn theta_u_is_accurate_for_tiny_angles() {
        let tu = Vector3::new(1e-12, -2e-12, 3e-13);
        assert_relative_eq!(
            theta_u(&rotation_from_theta_u(&tu)),
            tu,
            max_relative = 1e-6
        );
        assert_eq!(theta_u(&Rotation3::identity()), Vector3::zeros());
    }

    #[test]
    fn theta_u_keeps_the_axis_near_pi() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for eps in [1e-3, 1e-6, 1e-9] {
            let tu = axis * (std::f64::consts::PI - eps);
            let back = theta_u(&rotation_from_theta_u(&tu));
            assert!((back - tu).norm() < 1e-8, "eps {eps}: {back:?} vs {tu:?}");
        }
    }

    #[test]
    fn paper_angles_agree_with_theta_u_to_first_order_only() {
        // About one axis the two coincide; for a combined 15° rotation they drift apart.
        let tu = Vector3::new(0.0, 0.0, 0.2);
        assert_relative_eq!(
            paper_rpy_angles(&rotation_from_theta_u(&tu)),
            tu,
            epsilon = 1e-12
        );
        let tu = Vector3::new(1.0, 1.0, 1.0).normalize() * 15f64.to_radians();
        let gap = (paper_rpy_angles(&rotation_from_theta_u(&tu)) - tu).norm();
        assert!(gap > 0.005 && gap < 0.03, "gap {gap}");
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = Vector3::new(0.1, -2.0, 3.0);
        let b = Vector3::new(-1.5, 0.4, 0.7);
        assert_relative_eq!(skew(&a) * b, a.cross(&b), epsilon = 1e-15);
    }
}
