//! Position-based visual servoing, Eqs. (24)-(27), in one world-frame convention.
//!
//! # Convention (derived here, checked by finite differences in the tests)
//! - Pose error `e_p = (t − t0, θu)`: `t`, `t0` the current and goal gripper positions in the
//!   world; `θu` the rotation vector of `δR = R R0ᵀ` (Eq. 52), R and R0 the current and goal
//!   gripper orientations in the world.
//! - The gripper twist `V_g = (v_g, ω_g)` is given in world axes at the gripper origin, the
//!   output of the global Jacobian.
//! - Then `ė_t = v_g` (no cross term: the error is a world-frame difference of positions; the
//!   printed `[−I, [t − t0]×]` belongs to camera-frame features; errata 3), and since
//!   `d(δR)/dt = [ω_g]× δR`, `d(θu)/dt = L_w ω_g` with L_w the inverse left Jacobian of SO(3):
//!   `L_w = I − (θ/2)[u]× + (1 − sinc θ / sinc²(θ/2)) [u]×²`, the printed Eq. (26), minus
//!   sign included (the plus sign of errata 2 is for ω in the current frame).
//! - So `L_p = blockdiag(I, L_w)` and Eq. (27) `V_g = −κ L_p⁻¹ e_p`. Because `L_w θu = θu`,
//!   this is `V_g = −κ (t − t0, θu)`: a straight line for the gripper and a rotation about a
//!   fixed axis.

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};

use crate::gain::Gain;
use crate::so3::{paper_rpy_angles, skew, theta_u};

/// How the orientation part of e_p is computed from δR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RotationError {
    /// The proper axis-angle θu (default).
    #[default]
    ThetaU,
    /// The paper's Eq. (53), roll-pitch-yaw of δR: equal to θu to first order only.
    PaperRpy,
}

/// e_p = (t − t0, θu(R R0ᵀ)) (Eqs. 24, 52).
pub fn pose_error(
    world_from_gripper: &Isometry3<f64>,
    world_from_goal: &Isometry3<f64>,
    rotation: RotationError,
) -> Vector6<f64> {
    let dt = world_from_gripper.translation.vector - world_from_goal.translation.vector;
    let delta =
        (world_from_gripper.rotation * world_from_goal.rotation.inverse()).to_rotation_matrix();
    let dr = match rotation {
        RotationError::ThetaU => theta_u(&delta),
        RotationError::PaperRpy => paper_rpy_angles(&delta),
    };
    Vector6::new(dt.x, dt.y, dt.z, dr.x, dr.y, dr.z)
}

/// `sinc θ / sinc²(θ/2)` = θ (1 + cos θ) / (2 sin θ), with its series near 0.
fn sinc_ratio(theta: f64) -> f64 {
    if theta.abs() < 1e-4 {
        1.0 - theta * theta / 12.0
    } else {
        theta * (1.0 + theta.cos()) / (2.0 * theta.sin())
    }
}

/// L_w of Eq. (26): `d(θu)/dt = L_w ω` for θu of `R R0ᵀ` and ω in the world.
pub fn l_w(theta_u: &Vector3<f64>) -> Matrix3<f64> {
    let theta = theta_u.norm();
    let sk = skew(theta_u);
    // In terms of φ = θu: I − ½[φ]× + (1 − ratio)/θ² [φ]×².
    let c = if theta < 1e-4 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        (1.0 - sinc_ratio(theta)) / (theta * theta)
    };
    Matrix3::identity() - sk * 0.5 + sk * sk * c
}

/// L_w⁻¹, the left Jacobian of SO(3): `I + (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×²`.
pub fn l_w_inverse(theta_u: &Vector3<f64>) -> Matrix3<f64> {
    let theta = theta_u.norm();
    let sk = skew(theta_u);
    let (a, b) = if theta < 1e-4 {
        (
            0.5 - theta * theta / 24.0,
            1.0 / 6.0 - theta * theta / 120.0,
        )
    } else {
        let t2 = theta * theta;
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    };
    Matrix3::identity() + sk * a + sk * sk * b
}

/// L_p = blockdiag(I, L_w): `ė_p = L_p V_g` (Eq. 25 in this crate's convention).
pub fn l_p(e_p: &Vector6<f64>) -> Matrix6<f64> {
    let mut l = Matrix6::identity();
    l.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&l_w(&e_p.fixed_rows::<3>(3).into_owned()));
    l
}

/// L_p⁻¹ = blockdiag(I, L_w⁻¹).
pub fn l_p_inverse(e_p: &Vector6<f64>) -> Matrix6<f64> {
    let mut l = Matrix6::identity();
    l.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&l_w_inverse(&e_p.fixed_rows::<3>(3).into_owned()));
    l
}

/// The PBVS law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pbvs {
    /// κ (1/s). The paper: 0.2 alone, 0.1 inside HVS.
    pub gain: Gain,
    /// How θu is taken from δR (default: proper axis-angle).
    pub rotation: RotationError,
}

impl Default for Pbvs {
    fn default() -> Self {
        Self {
            gain: Gain::Constant(0.2),
            rotation: RotationError::ThetaU,
        }
    }
}

impl Pbvs {
    /// Eq. (27): `V_g = −κ L_p⁻¹ e_p`, the gripper twist in the world.
    pub fn gripper_twist(&self, e_p: &Vector6<f64>) -> (Vector6<f64>, f64) {
        let unscaled = l_p_inverse(e_p) * e_p;
        let gain = self.gain.value(unscaled.amax());
        (-gain * unscaled, gain)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::UnitQuaternion;

    fn random_unit(seed: u64) -> Vector3<f64> {
        // Small LCG: deterministic directions without a dependency.
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        Vector3::new(next(), next(), next()).normalize()
    }

    /// d(θu)/dt along R(t) = exp([ω t]×) R, δR = R R0ᵀ, against L_w ω.
    #[test]
    fn l_w_matches_finite_differences() {
        for (i, angle) in [1e-6, 1e-3, 0.3, 1.0, 2.0, 2.9, 3.1]
            .into_iter()
            .enumerate()
        {
            let tu = random_unit(i as u64) * angle;
            let w = random_unit(100 + i as u64) * 0.7;
            let goal = UnitQuaternion::from_scaled_axis(random_unit(200 + i as u64) * 0.8);
            let r = UnitQuaternion::from_scaled_axis(tu) * goal;
            let h = 1e-6;
            let at = |s: f64| {
                let rs = UnitQuaternion::from_scaled_axis(w * s) * r;
                theta_u(&(rs * goal.inverse()).to_rotation_matrix())
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            assert_relative_eq!(l_w(&tu) * w, fd, epsilon = 1e-6);
        }
    }

    #[test]
    fn l_w_inverse_is_the_inverse_and_l_w_fixes_theta_u() {
        for (i, angle) in [0.0, 1e-5, 0.5, 1.7, 3.0].into_iter().enumerate() {
            let tu = random_unit(7 + i as u64) * angle;
            assert_relative_eq!(
                l_w(&tu) * l_w_inverse(&tu),
                Matrix3::identity(),
                epsilon = 1e-10
            );
            assert_relative_eq!(l_w(&tu) * tu, tu, epsilon = 1e-12);
        }
    }

    /// ė_p = L_p V_g for the whole pose error, the translation included.
    #[test]
    fn l_p_matches_finite_differences() {
        let goal = Isometry3::from_parts(
            Vector3::new(0.1, -0.3, 0.7).into(),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.2, 0.1, -1.2)),
        );
        let pose = Isometry3::from_parts(
            Vector3::new(1.4, -2.1, 0.5).into(),
            UnitQuaternion::from_scaled_axis(Vector3::new(-0.9, 0.4, 0.6)) * goal.rotation,
        );
        let twist = Vector6::new(0.3, -0.2, 0.1, 0.4, 0.5, -0.3);
        let h = 1e-6;
        let at = |s: f64| {
            let p = crate::velocity_twist::integrate_world_twist(&pose, &twist, s);
            pose_error(&p, &goal, RotationError::ThetaU)
        };
        let fd = (at(h) - at(-h)) / (2.0 * h);
        let e = pose_error(&pose, &goal, RotationError::ThetaU);
        assert_relative_eq!(l_p(&e) * twist, fd, epsilon = 1e-6);
    }

    #[test]
    fn pbvs_twist_is_minus_kappa_times_error() {
        let e = Vector6::new(0.4, -1.0, 0.2, 0.3, -0.2, 0.9);
        let (v, _) = Pbvs::default().gripper_twist(&e);
        assert_relative_eq!(v, -0.2 * e, epsilon = 1e-12);
    }
}
