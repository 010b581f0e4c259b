//! Velocity twists: the camera-to-gripper transform H of Eqs. (19)-(23), and the general
//! velocity twist matrix (ViSP's `vpVelocityTwistMatrix`).
//!
//! Twists are 6-vectors `(v, ω)`: linear velocity of the frame's origin, then angular velocity.

use nalgebra::{Isometry3, Matrix6, Vector3};

use crate::so3::skew;

/// H of Eq. (23), corrected (errata 4): maps the camera twist expressed in the camera frame,
/// `V_co`, to the gripper twist expressed in the world, `V_g = H · V_co`.
///
/// `H = [[R_c, −[R_c p_gc]× R_c], [0, R_c]]`, where `R_c` is the camera's rotation in the
/// world and `p_gc` the gripper origin in the camera frame, so that
/// `v_g = v_c + ω_c × (R_c p_gc)` (Eq. 21). The paper prints `p_g` in the skew term; the
/// derivation of Eq. (21) needs `R_c · p_gc`.
pub fn world_gripper_twist_from_camera_twist(
    world_from_camera: &Isometry3<f64>,
    camera_from_gripper: &Isometry3<f64>,
) -> Matrix6<f64> {
    let r = world_from_camera.rotation.to_rotation_matrix().into_inner();
    let offset: Vector3<f64> = r * camera_from_gripper.translation.vector;
    let mut h = Matrix6::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    h.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-skew(&offset) * r));
    h.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    h
}

/// The velocity twist matrix `a_twist_from_b` for `a_from_b = (R, t)`:
/// `[[R, [t]× R], [0, R]]`. It maps the twist of a rigid body given at frame b's origin in
/// b's axes to the same motion given at frame a's origin in a's axes (ViSP's `aVb`).
pub fn velocity_twist_matrix(a_from_b: &Isometry3<f64>) -> Matrix6<f64> {
    let r = a_from_b.rotation.to_rotation_matrix().into_inner();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(skew(&a_from_b.translation.vector) * r));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    m
}

/// Moves a rigid body by twist `(v, ω)` (world axes, at the body's origin) for `dt_secs`:
/// `p += v dt`, `R = exp([ω dt]×) R`. Exact for a constant twist of that kind (the origin moving
/// in a straight line while the body spins about it). Used by the Kalman prediction and tests.
pub fn integrate_world_twist(
    pose: &Isometry3<f64>,
    twist: &nalgebra::Vector6<f64>,
    dt_secs: f64,
) -> Isometry3<f64> {
    let v = twist.fixed_rows::<3>(0);
    let w = twist.fixed_rows::<3>(3);
    Isometry3::from_parts(
        (pose.translation.vector + v * dt_secs).into(),
        nalgebra::UnitQuaternion::from_scaled_axis(w * dt_secs) * pose.rotation,
    )
}

/// The SE(3) exponential of a body twist held for `dt_secs`: the motion `frame_from_moved`
/// (ViSP's `vpExponentialMap::direct(v, dt)`). Rotation `exp([ω dt]×)`, translation
/// `J_l(ω dt) v dt` with `J_l` the left Jacobian of SO(3).
pub fn exp_twist(twist: &nalgebra::Vector6<f64>, dt_secs: f64) -> Isometry3<f64> {
    let w: Vector3<f64> = twist.fixed_rows::<3>(3) * dt_secs;
    let v: Vector3<f64> = twist.fixed_rows::<3>(0) * dt_secs;
    Isometry3::from_parts(
        (crate::pbvs::l_w_inverse(&w) * v).into(),
        nalgebra::UnitQuaternion::from_scaled_axis(w),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Translation3, UnitQuaternion, Vector6};

    fn pose(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2])),
        )
    }

    /// Finite differences of the gripper pose when the camera moves by its body twist.
    #[test]
    fn h_matches_finite_differences_of_rigid_motion() {
        let world_from_camera = pose([0.4, -1.0, 0.9], [0.3, -1.1, 0.4]);
        let camera_from_gripper = pose([0.02, 0.09, 0.1], [0.1, 0.2, -0.3]);
        let h = world_gripper_twist_from_camera_twist(&world_from_camera, &camera_from_gripper);
        let v_co = Vector6::new(0.1, -0.2, 0.3, 0.5, -0.4, 0.2);
        let dt = 1e-6;
        // Body twist in the camera frame: camera_from_camera' = exp(V dt).
        let step = Isometry3::from_parts(
            (v_co.fixed_rows::<3>(0) * dt).into(),
            UnitQuaternion::from_scaled_axis(v_co.fixed_rows::<3>(3) * dt),
        );
        let g0 = world_from_camera * camera_from_gripper;
        let g1 = world_from_camera * step * camera_from_gripper;
        let lin = (g1.translation.vector - g0.translation.vector) / dt;
        let ang = (g1.rotation * g0.rotation.inverse()).scaled_axis() / dt;
        let fd = Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z);
        assert_relative_eq!(h * v_co, fd, epsilon = 1e-5);
    }

    #[test]
    fn twist_matrix_of_inverse_is_inverse() {
        let a_from_b = pose([0.3, 0.2, -0.5], [1.0, 0.5, -0.2]);
        let m = velocity_twist_matrix(&a_from_b) * velocity_twist_matrix(&a_from_b.inverse());
        assert_relative_eq!(m, Matrix6::identity(), epsilon = 1e-12);
    }
}
