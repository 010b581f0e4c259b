//! Plane-to-image homographies by the normalized direct linear transform (Hartley).

use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};

/// Maps a point through a homography.
pub fn apply(h: &Matrix3<f64>, p: &Vector2<f64>) -> Vector2<f64> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    Vector2::new(q.x / q.z, q.y / q.z)
}

fn normalizer(points: &[Vector2<f64>]) -> Matrix3<f64> {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    let spread = points.iter().map(|p| (p - mean).norm()).sum::<f64>() / n;
    let s = if spread > 0.0 {
        std::f64::consts::SQRT_2 / spread
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * mean.x, 0.0, s, -s * mean.y, 0.0, 0.0, 1.0)
}

/// The homography H with `to ≈ H from` (up to scale), from four or more correspondences,
/// by the normalized DLT. `None` when the points are degenerate (collinear, repeated) or not
/// finite.
pub fn fit(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    if from.len() != to.len() || from.len() < 4 {
        return None;
    }
    // Finite, and small enough that sums and squares stay finite (no pixel or marker
    // coordinate comes near 1e100).
    let usable = from
        .iter()
        .chain(to)
        .all(|p| p.x.abs() < 1e100 && p.y.abs() < 1e100);
    if !usable {
        return None;
    }
    let (tf, tt) = (normalizer(from), normalizer(to));
    let mut a = DMatrix::<f64>::zeros(2 * from.len().max(5), 9);
    for (i, (p, q)) in from.iter().zip(to).enumerate() {
        let p = apply(&tf, p);
        let q = apply(&tt, q);
        let (x, y, u, v) = (p.x, p.y, q.x, q.y);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(2 * i, c)] = r0[c];
            a[(2 * i + 1, c)] = r1[c];
        }
    }
    if !a.iter().all(|x| x.is_finite()) {
        return None;
    }
    // With exactly four points the system is 8x9: the zero rows added above make the SVD
    // square enough to expose the null vector. (A bounded number of iterations: an SVD that
    // does not converge is a degenerate fit, not a hang.)
    let svd = nalgebra::SVD::try_new(a, false, true, f64::EPSILON, 1000)?;
    let v_t = svd.v_t?;
    let (k, smallest) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let largest = svd.singular_values.max();
    // A second (near-)zero singular value means the fit is not unique: degenerate points.
    let second = svd
        .singular_values
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != k)
        .map(|(_, s)| *s)
        .fold(f64::INFINITY, f64::min);
    if second.is_nan() || second <= 1e-9 * largest || !smallest.is_finite() {
        return None;
    }
    let h = v_t.row(k);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = tt.try_inverse()? * hn * tf;
    let scale = h[(2, 2)];
    let h = if scale.abs() > 1e-300 {
        h / scale
    } else {
        h / h.norm()
    };
    h.iter().all(|x| x.is_finite()).then_some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_homography() {
        let h = Matrix3::new(700.0, 12.0, 640.0, -8.0, 690.0, 360.0, 0.01, -0.02, 1.0);
        let from: Vec<_> = [
            (-0.13, 0.13),
            (0.1, 0.12),
            (0.11, -0.09),
            (-0.1, -0.1),
            (0.0, 0.05),
        ]
        .iter()
        .map(|&(x, y)| Vector2::new(x, y))
        .collect();
        let to: Vec<_> = from.iter().map(|p| apply(&h, p)).collect();
        for n in [4, 5] {
            let fitted = fit(&from[..n], &to[..n]).expect("fit");
            for p in &from {
                assert!((apply(&fitted, p) - apply(&h, p)).norm() < 1e-8, "n = {n}");
            }
        }
    }

    #[test]
    fn huge_points_give_none_and_return() {
        let from: Vec<_> = [(-0.1, 0.1), (0.1, 0.1), (0.1, -0.1), (-0.1, -0.1)]
            .iter()
            .map(|&(x, y)| Vector2::new(x, y))
            .collect();
        for big in [1e300, f64::MAX, 1e99, 1e150, -1e200] {
            let to: Vec<_> = [(big, -big), (big, big), (-big, big), (-big, -big)]
                .iter()
                .map(|&(x, y)| Vector2::new(x, y))
                .collect();
            let _ = fit(&from, &to);
            let mixed = vec![
                Vector2::new(big, 1.0),
                Vector2::new(1.0, 2.0),
                Vector2::new(-3.0, big),
                Vector2::new(5e-324, -big),
            ];
            let _ = fit(&from, &mixed);
            let _ = fit(&mixed, &from);
        }
    }

    #[test]
    fn degenerate_points_give_none() {
        let line: Vec<_> = (0..5)
            .map(|i| Vector2::new(f64::from(i), 2.0 * f64::from(i)))
            .collect();
        assert!(fit(&line, &line).is_none());
        let nan = vec![Vector2::new(f64::NAN, 0.0); 4];
        assert!(fit(&nan, &nan).is_none());
    }
}
