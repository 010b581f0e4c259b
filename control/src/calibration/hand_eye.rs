//! Eye-in-hand calibration: the camera's mount on the gripper, `X = gripper_from_camera` (the
//! inverse of the paper's T_c2e), from poses of the gripper in the arm's base frame and poses of
//! a fixed target (the marker) seen by the camera.
//!
//! For every pair of poses (i, j), `A = gripper_j_from_gripper_i` (from the arm's kinematics)
//! and `B = camera_j_from_camera_i` (from the views) satisfy `A X = X B`. Three classical closed
//! forms solve it over all pairs (i < j):
//! - [`HandEyeMethod::Tsai`] (Tsai & Lenz 1989): the rotation from the modified Rodrigues vectors
//!   `P = 2 sin(θ/2) u` of A and B, `[P_A + P_B]× P' = P_B − P_A` in least squares, then the
//!   translation from `(R_A − I) t = R_X t_B − t_A`;
//! - [`HandEyeMethod::Park`] (Park & Martin 1994): `R_X = (MᵀM)^{-1/2} Mᵀ` with
//!   `M = Σ β αᵀ`, α and β the rotation vectors of A and B; the translation as above;
//! - [`HandEyeMethod::Daniilidis`] (Daniilidis 1999): rotation and translation at once, as the
//!   unit dual quaternion in the null space of the stacked screw-motion equations.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Quaternion, Rotation3, SMatrix, Translation3,
    UnitQuaternion, Vector3,
};

use crate::error::{Error, Result};
use crate::so3::{skew, theta_u};

/// One calibration pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEyeSample {
    /// The gripper in the arm's base frame (forward kinematics of the measured joints).
    pub base_from_gripper: Isometry3<f64>,
    /// The target (marker) in the camera frame (its planar pose in the image).
    pub camera_from_target: Isometry3<f64>,
}

/// How `A X = X B` is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandEyeMethod {
    /// Tsai & Lenz (1989).
    Tsai,
    /// Park & Martin (1994).
    Park,
    /// Daniilidis (1999), dual quaternions.
    Daniilidis,
}

impl HandEyeMethod {
    /// All three.
    pub const ALL: [Self; 3] = [Self::Tsai, Self::Park, Self::Daniilidis];

    /// The lower-case name (`tsai`, `park`, `daniilidis`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Tsai => "tsai",
            Self::Park => "park",
            Self::Daniilidis => "daniilidis",
        }
    }
}

/// The relative motions (A, B) of every pair i < j.
fn motions(samples: &[HandEyeSample]) -> Vec<(Isometry3<f64>, Isometry3<f64>)> {
    let mut out = Vec::new();
    for i in 0..samples.len() {
        for j in i + 1..samples.len() {
            let (si, sj) = (&samples[i], &samples[j]);
            let a = sj.base_from_gripper.inverse() * si.base_from_gripper;
            let b = sj.camera_from_target * si.camera_from_target.inverse();
            out.push((a, b));
        }
    }
    out
}

/// Least squares `x = argmin |M x − y|` by SVD; `None` when M is rank-deficient (relative
/// singular-value threshold `rel`).
fn least_squares(m: DMatrix<f64>, y: &DVector<f64>, rel: f64) -> Option<DVector<f64>> {
    let svd = m.svd(true, true);
    let top = svd.singular_values.max();
    if top.is_nan() || top <= 0.0 || svd.singular_values.min() < rel * top {
        return None;
    }
    svd.solve(y, rel * top).ok()
}

/// The translation of X given its rotation: `(R_A − I) t = R_X t_B − t_A` over all pairs.
fn translation(
    pairs: &[(Isometry3<f64>, Isometry3<f64>)],
    r: &Rotation3<f64>,
) -> Result<Vector3<f64>> {
    let n = pairs.len();
    let mut m = DMatrix::zeros(3 * n, 3);
    let mut y = DVector::zeros(3 * n);
    for (k, (a, b)) in pairs.iter().enumerate() {
        let ra = a.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        m.fixed_view_mut::<3, 3>(3 * k, 0).copy_from(&ra);
        let rhs = r * b.translation.vector - a.translation.vector;
        y.fixed_rows_mut::<3>(3 * k).copy_from(&rhs);
    }
    let t = least_squares(m, &y, 1e-9).ok_or_else(degenerate)?;
    Ok(Vector3::new(t[0], t[1], t[2]))
}

fn degenerate() -> Error {
    Error::InvalidParameter {
        name: "hand-eye poses",
        reason: "the motions between them do not determine the transform (at least 3 poses, rotated about two different axes, are needed)".into(),
    }
}

fn tsai(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<Rotation3<f64>> {
    let n = pairs.len();
    let mut m = DMatrix::zeros(3 * n, 3);
    let mut y = DVector::zeros(3 * n);
    // The modified Rodrigues vector 2 sin(θ/2) u is twice the quaternion's vector part.
    let p = |q: &UnitQuaternion<f64>| {
        let v = if q.w < 0.0 { -q.imag() } else { q.imag() };
        2.0 * v
    };
    for (k, (a, b)) in pairs.iter().enumerate() {
        let (pa, pb) = (p(&a.rotation), p(&b.rotation));
        m.fixed_view_mut::<3, 3>(3 * k, 0)
            .copy_from(&skew(&(pa + pb)));
        y.fixed_rows_mut::<3>(3 * k).copy_from(&(pb - pa));
    }
    let s = least_squares(m, &y, 1e-9).ok_or_else(degenerate)?;
    let s = Vector3::new(s[0], s[1], s[2]);
    // P = 2 P' / sqrt(1 + |P'|²), and P/2 is the quaternion's vector part.
    let v = s / (1.0 + s.norm_squared()).sqrt();
    let w = (1.0 - v.norm_squared()).max(0.0).sqrt();
    Ok(UnitQuaternion::from_quaternion(Quaternion::new(w, v.x, v.y, v.z)).to_rotation_matrix())
}

fn park(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<Rotation3<f64>> {
    let mut m = Matrix3::zeros();
    for (a, b) in pairs {
        let alpha = theta_u(&a.rotation.to_rotation_matrix());
        let beta = theta_u(&b.rotation.to_rotation_matrix());
        m += beta * alpha.transpose();
    }
    let mtm = (m.transpose() * m).symmetric_eigen();
    if mtm.eigenvalues.min() <= 1e-12 * mtm.eigenvalues.max().max(1e-300) {
        return Err(degenerate());
    }
    let inv_sqrt = Matrix3::from_diagonal(&mtm.eigenvalues.map(|e| 1.0 / e.sqrt()));
    let r = mtm.eigenvectors * inv_sqrt * mtm.eigenvectors.transpose() * m.transpose();
    Ok(Rotation3::from_matrix_unchecked(r))
}

/// The dual quaternion `(q, q')` of a rigid motion, `q' = ½ (0, t) q`.
fn dual_quaternion(h: &Isometry3<f64>) -> (Quaternion<f64>, Quaternion<f64>) {
    let q = h.rotation.into_inner();
    let t = h.translation.vector;
    let qt = Quaternion::new(0.0, t.x, t.y, t.z);
    (q, qt * q * 0.5)
}

fn daniilidis(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<Isometry3<f64>> {
    let n = pairs.len();
    let mut t = DMatrix::zeros(6 * n, 8);
    for (k, (a, b)) in pairs.iter().enumerate() {
        let (qa, qa_d) = dual_quaternion(a);
        let (qb, qb_d) = dual_quaternion(b);
        // The screw axes of A and B: vector parts of q and q'. The sign of a quaternion is free;
        // make the rotation parts agree in the direction the equations assume (same half-space).
        let (qb, qb_d) = if qa.w * qb.w < 0.0 {
            (-qb, -qb_d)
        } else {
            (qb, qb_d)
        };
        let (a, b) = (qa.imag(), qb.imag());
        let (ad, bd) = (qa_d.imag(), qb_d.imag());
        let mut block = SMatrix::<f64, 6, 8>::zeros();
        block.fixed_view_mut::<3, 1>(0, 0).copy_from(&(a - b));
        block
            .fixed_view_mut::<3, 3>(0, 1)
            .copy_from(&skew(&(a + b)));
        block.fixed_view_mut::<3, 1>(3, 0).copy_from(&(ad - bd));
        block
            .fixed_view_mut::<3, 3>(3, 1)
            .copy_from(&skew(&(ad + bd)));
        block.fixed_view_mut::<3, 1>(3, 4).copy_from(&(a - b));
        block
            .fixed_view_mut::<3, 3>(3, 5)
            .copy_from(&skew(&(a + b)));
        t.view_mut((6 * k, 0), (6, 8)).copy_from(&block);
    }
    // The solution lies in the span of the right singular vectors of the two smallest singular
    // values: x = λ1 v7 + λ2 v8 with |q| = 1 and q·q' = 0.
    let svd = (t.transpose() * &t).symmetric_eigen();
    let mut order: Vec<usize> = (0..8).collect();
    order.sort_by(|&i, &j| svd.eigenvalues[i].total_cmp(&svd.eigenvalues[j]));
    let v1 = svd.eigenvectors.column(order[0]).into_owned();
    let v2 = svd.eigenvectors.column(order[1]).into_owned();
    if svd.eigenvalues[order[2]] < 1e-12 * svd.eigenvalues.max().max(1e-300) {
        return Err(degenerate());
    }
    let (u1, w1) = (v1.rows(0, 4), v1.rows(4, 4));
    let (u2, w2) = (v2.rows(0, 4), v2.rows(4, 4));
    // q·q' = 0: (s u1 + u2)·(s w1 + w2) = 0 with s = λ1/λ2.
    let (qa, qb, qc) = (u1.dot(&w1), u1.dot(&w2) + u2.dot(&w1), u2.dot(&w2));
    let roots: Vec<f64> = if qa.abs() < 1e-15 {
        vec![-qc / qb]
    } else {
        let disc = (qb * qb - 4.0 * qa * qc).max(0.0).sqrt();
        vec![(-qb + disc) / (2.0 * qa), (-qb - disc) / (2.0 * qa)]
    };
    // Of the roots, the one that makes |s u1 + u2| largest (|q| = 1 fixes λ2).
    let (s, norm2) = roots
        .into_iter()
        .map(|s| (s, (s * u1 + u2).norm_squared()))
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .ok_or_else(degenerate)?;
    if !(norm2 > 0.0 && s.is_finite()) {
        return Err(degenerate());
    }
    let l2 = 1.0 / norm2.sqrt();
    let x = (s * l2) * v1 + l2 * v2;
    let q = Quaternion::new(x[0], x[1], x[2], x[3]);
    let qd = Quaternion::new(x[4], x[5], x[6], x[7]);
    let rotation = UnitQuaternion::from_quaternion(q);
    // t = 2 q' q*.
    let tq = qd * q.conjugate() * 2.0;
    Ok(Isometry3::from_parts(
        Translation3::new(tq.i, tq.j, tq.k),
        rotation,
    ))
}

/// `gripper_from_camera` from at least three poses.
pub fn solve_hand_eye(samples: &[HandEyeSample], method: HandEyeMethod) -> Result<Isometry3<f64>> {
    if samples.len() < 3 {
        return Err(Error::LengthMismatch {
            what: "hand-eye poses (at least 3)",
            expected: 3,
            actual: samples.len(),
        });
    }
    let finite = samples.iter().all(|s| {
        s.base_from_gripper
            .to_homogeneous()
            .iter()
            .all(|x| x.is_finite())
            && s.camera_from_target
                .to_homogeneous()
                .iter()
                .all(|x| x.is_finite())
    });
    if !finite {
        return Err(Error::NonFinite {
            what: "a hand-eye pose",
        });
    }
    let pairs = motions(samples);
    let rotation = match method {
        HandEyeMethod::Tsai => tsai(&pairs)?,
        HandEyeMethod::Park => park(&pairs)?,
        HandEyeMethod::Daniilidis => return daniilidis(&pairs),
    };
    let rotation = UnitQuaternion::from_rotation_matrix(&rotation);
    let t = translation(&pairs, &rotation.to_rotation_matrix())?;
    Ok(Isometry3::from_parts(Translation3::from(t), rotation))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn truth() -> Isometry3<f64> {
        Isometry3::new(
            Vector3::new(0.01, -0.15, 0.06),
            Vector3::new(0.2, -0.1, 1.4),
        )
    }

    /// Exact samples: every method recovers X.
    #[test]
    fn noise_free_poses_give_the_transform_back() {
        let x = truth();
        let base_from_target =
            Isometry3::new(Vector3::new(1.2, 0.3, 0.9), Vector3::new(1.5, 0.2, -0.4));
        let samples: Vec<HandEyeSample> = (0..8)
            .map(|i| {
                let f = f64::from(i);
                let base_from_gripper = Isometry3::new(
                    Vector3::new(0.5 + 0.05 * f, -0.2 + 0.03 * f, 0.6 - 0.02 * f),
                    Vector3::new(0.3 * (f * 0.7).sin(), 0.4 * (f * 1.3).cos(), 0.2 * f),
                );
                HandEyeSample {
                    base_from_gripper,
                    camera_from_target: (base_from_gripper * x).inverse() * base_from_target,
                }
            })
            .collect();
        for m in HandEyeMethod::ALL {
            let got = solve_hand_eye(&samples, m).unwrap();
            let dt = (got.translation.vector - x.translation.vector).norm();
            let dr = got.rotation.angle_to(&x.rotation);
            assert!(dt < 1e-9 && dr < 1e-9, "{}: {dt} m, {dr} rad", m.name());
        }
        // Two poses, or poses that only translate, cannot determine it.
        assert!(solve_hand_eye(&samples[..2], HandEyeMethod::Tsai).is_err());
        let still: Vec<HandEyeSample> = samples
            .iter()
            .map(|s| {
                let base_from_gripper = Isometry3::from_parts(
                    s.base_from_gripper.translation,
                    samples[0].base_from_gripper.rotation,
                );
                HandEyeSample {
                    base_from_gripper,
                    camera_from_target: (base_from_gripper * x).inverse() * base_from_target,
                }
            })
            .collect();
        for m in HandEyeMethod::ALL {
            assert!(solve_hand_eye(&still, m).is_err(), "{}", m.name());
        }
    }
}
