//! The pseudo-inverse of Eqs. (17)-(18), done robustly.
//!
//! The printed J⁺ = Jᵀ(JJᵀ)⁻¹ breaks down when J loses rank (a stretched elbow, an aligned
//! wrist; errata 7). Here the inverse goes through the SVD, J = U Σ Vᵀ, J⁺ = V Σ⁺ Uᵀ, with the
//! small singular values either cut off or damped, and the singular values are returned so
//! that callers can watch the distance to a singularity.

use nalgebra::{DMatrix, SMatrix};

/// How small singular values are treated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PseudoInverseMethod {
    /// Singular values below `rcond · σ_max` are treated as zero (ViSP's and numpy's `pinv`).
    Truncated {
        /// Relative cut-off (default: 1e-6).
        rcond: f64,
    },
    /// Damped least squares everywhere: σ / (σ² + μ²).
    Damped {
        /// Damping μ, in the units of the matrix entries.
        damping: f64,
    },
    /// Damped least squares that switches on only near a singularity (Nakamura, Chiaverini):
    /// μ² = (1 − (σ_min/ε)²) μ_max² when σ_min < ε, else 0, so away from singularities this
    /// is the exact pseudo-inverse.
    SingularityDamped {
        /// ε: the smallest singular value at which damping starts.
        threshold: f64,
        /// μ_max: damping reached at σ_min = 0.
        max_damping: f64,
    },
}

impl Default for PseudoInverseMethod {
    fn default() -> Self {
        Self::Truncated { rcond: 1e-6 }
    }
}

/// A pseudo-inverse together with what the SVD revealed.
#[derive(Debug, Clone, PartialEq)]
pub struct PseudoInverse<const R: usize, const C: usize> {
    /// The C x R pseudo-inverse (damped if the method says so).
    pub matrix: SMatrix<f64, C, R>,
    /// Singular values, largest first (min(R, C) of them).
    pub singular_values: Vec<f64>,
    /// Number of singular values kept (above the cut-off; all of them when damping).
    pub rank: usize,
    /// Damping μ actually applied (0 when none).
    pub damping: f64,
}

impl<const R: usize, const C: usize> PseudoInverse<R, C> {
    /// The smallest singular value: how close the matrix is to losing rank.
    pub fn smallest_singular_value(&self) -> f64 {
        self.singular_values.last().copied().unwrap_or(0.0)
    }
}

/// The pseudo-inverse of `m` by SVD (Eqs. 17-18).
///
/// A matrix with a non-finite entry yields a NaN pseudo-inverse (and NaN singular values),
/// which callers must check; see the servo loop's safety stop.
pub fn pseudo_inverse<const R: usize, const C: usize>(
    m: &SMatrix<f64, R, C>,
    method: PseudoInverseMethod,
) -> PseudoInverse<R, C> {
    if !m.iter().all(|x| x.is_finite()) {
        return PseudoInverse {
            matrix: SMatrix::from_element(f64::NAN),
            singular_values: vec![f64::NAN; R.min(C)],
            rank: 0,
            damping: 0.0,
        };
    }
    let svd = DMatrix::from_column_slice(R, C, m.as_slice()).svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        unreachable!("SVD was asked for U and Vᵀ");
    };
    let sigma = svd.singular_values;
    let sigma_max = sigma.max();
    let sigma_min = sigma.min();
    let (cutoff, damping) = match method {
        PseudoInverseMethod::Truncated { rcond } => (rcond * sigma_max, 0.0),
        PseudoInverseMethod::Damped { damping } => (0.0, damping),
        PseudoInverseMethod::SingularityDamped {
            threshold,
            max_damping,
        } => {
            let mu2 = if sigma_min < threshold {
                (1.0 - (sigma_min / threshold).powi(2)) * max_damping * max_damping
            } else {
                0.0
            };
            (0.0, mu2.sqrt())
        }
    };
    let mut pinv = SMatrix::<f64, C, R>::zeros();
    let mut rank = 0;
    for (k, &s) in sigma.iter().enumerate() {
        let inv = if damping > 0.0 {
            s / (s * s + damping * damping)
        } else if s > cutoff && s > 0.0 {
            1.0 / s
        } else {
            continue;
        };
        rank += 1;
        // pinv += v_k · inv · u_kᵀ
        for r in 0..C {
            let vr = v_t[(k, r)] * inv;
            for c in 0..R {
                pinv[(r, c)] += vr * u[(c, k)];
            }
        }
    }
    let mut singular_values: Vec<f64> = sigma.iter().copied().collect();
    singular_values.sort_by(|a, b| b.total_cmp(a));
    PseudoInverse {
        matrix: pinv,
        singular_values,
        rank,
        damping,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;
    use proptest::prelude::*;

    fn matrix_6x8() -> impl Strategy<Value = SMatrix<f64, 6, 8>> {
        proptest::collection::vec(-2.0..2.0f64, 48).prop_map(|v| SMatrix::from_column_slice(&v))
    }

    proptest! {
        #[test]
        fn moore_penrose_identities_hold(a in matrix_6x8()) {
            let p = pseudo_inverse(&a, PseudoInverseMethod::default()).matrix;
            let tol = 1e-9 * (1.0 + a.norm() * p.norm());
            prop_assert!((a * p * a - a).norm() < tol);
            prop_assert!((p * a * p - p).norm() < tol * p.norm().max(1.0));
            prop_assert!(((a * p).transpose() - a * p).norm() < tol);
            prop_assert!(((p * a).transpose() - p * a).norm() < tol);
        }

        #[test]
        fn full_rank_wide_matches_printed_formula(a in matrix_6x8()) {
            // Eq. (18), J⁺ = Jᵀ(JJᵀ)⁻¹, wherever JJᵀ is comfortably invertible.
            let pi = pseudo_inverse(&a, PseudoInverseMethod::default());
            prop_assume!(pi.smallest_singular_value() > 1e-2);
            let printed = a.transpose() * (a * a.transpose()).try_inverse().unwrap_or_default();
            prop_assert!((pi.matrix - printed).norm() < 1e-8 * printed.norm());
        }

        #[test]
        fn rank_deficient_matrix_is_handled(a in matrix_6x8()) {
            // Make row 5 a copy of row 4: rank 5.
            let mut a = a;
            let row = a.row(4).into_owned();
            a.set_row(5, &row);
            let pi = pseudo_inverse(&a, PseudoInverseMethod::default());
            prop_assert_eq!(pi.rank, 5);
            prop_assert!(pi.smallest_singular_value() < 1e-9);
            prop_assert!(pi.matrix.iter().all(|x| x.is_finite()));
            prop_assert!((a * pi.matrix * a - a).norm() < 1e-8 * (1.0 + a.norm()));
        }
    }

    #[test]
    fn damping_bounds_the_gain_near_a_singularity() {
        let a = SMatrix::<f64, 2, 2>::new(1.0, 0.0, 0.0, 1e-9);
        let exact = pseudo_inverse(&a, PseudoInverseMethod::Truncated { rcond: 1e-12 });
        assert!(exact.matrix[(1, 1)] > 1e8);
        let damped = pseudo_inverse(
            &a,
            PseudoInverseMethod::SingularityDamped {
                threshold: 0.05,
                max_damping: 0.1,
            },
        );
        assert!(damped.matrix[(1, 1)] < 1e-6, "{}", damped.matrix);
        assert!((damped.matrix[(0, 0)] - 1.0).abs() < 0.011);
        // Far from singular: no damping at all.
        let b = SMatrix::<f64, 2, 2>::new(1.0, 0.0, 0.0, 0.5);
        let d = pseudo_inverse(
            &b,
            PseudoInverseMethod::SingularityDamped {
                threshold: 0.05,
                max_damping: 0.1,
            },
        );
        assert_eq!(d.damping, 0.0);
        assert!((d.matrix[(1, 1)] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn non_finite_input_gives_nan_not_a_panic() {
        let mut a = SMatrix::<f64, 6, 8>::identity();
        a[(2, 3)] = f64::NAN;
        let p = pseudo_inverse(&a, PseudoInverseMethod::default());
        assert!(p.matrix.iter().all(|x| x.is_nan()));
        assert!(p.smallest_singular_value().is_nan());
    }
}
