//! Refining a hand-eye transform on what the camera saw: Levenberg-Marquardt over the camera's
//! mount `X = gripper_from_camera` and the target's pose in the arm's base frame, minimizing
//! the reprojection error of the target's points in every view; the residuals per view, and an
//! uncertainty from the Gauss-Newton covariance.

use nalgebra::{DMatrix, DVector, Isometry3, Point3, UnitQuaternion, Vector2, Vector3, Vector6};

use crate::camera::Intrinsics;
use crate::error::{Error, Result};

/// What one calibration pose saw.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinementView {
    /// The gripper in the arm's base frame.
    pub base_from_gripper: Isometry3<f64>,
    /// Points of the target in its own frame (the marker's corners).
    pub target_points: Vec<Point3<f64>>,
    /// Where they were detected in the image (px), in the same order.
    pub image_points: Vec<Vector2<f64>>,
}

/// The refined transform and how well it explains the views.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedHandEye {
    /// `gripper_from_camera`.
    pub gripper_from_camera: Isometry3<f64>,
    /// The target's pose in the arm's base frame.
    pub base_from_target: Isometry3<f64>,
    /// RMS reprojection error of each view (px).
    pub view_rms_px: Vec<f64>,
    /// RMS reprojection error over all views (px).
    pub rms_px: f64,
    /// One standard deviation of the transform: translation (m, along the camera frame's axes)
    /// and rotation (rad, about them), from σ² (JᵀJ)⁻¹ with σ² the residual variance.
    pub std: Vector6<f64>,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
}

/// A pose moved by the twist-like vector `d = (translation, rotation vector)` on the right.
fn perturb(pose: &Isometry3<f64>, d: &[f64]) -> Isometry3<f64> {
    pose * Isometry3::new(
        Vector3::new(d[0], d[1], d[2]),
        Vector3::new(d[3], d[4], d[5]),
    )
}

fn residuals(
    views: &[RefinementView],
    k: &Intrinsics,
    x: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> DVector<f64> {
    let n: usize = views.iter().map(|v| v.image_points.len()).sum();
    let mut r = DVector::zeros(2 * n);
    let mut i = 0;
    for v in views {
        let camera_from_target = (v.base_from_gripper * x).inverse() * target;
        for (p, seen) in v.target_points.iter().zip(&v.image_points) {
            let c = camera_from_target * p;
            let e = if c.z > 1e-6 {
                k.project(&c) - seen
            } else {
                // Behind the camera: a large, smooth penalty rather than a projection.
                Vector2::repeat(1e4 * (1.0 - c.z))
            };
            r[i] = e.x;
            r[i + 1] = e.y;
            i += 2;
        }
    }
    r
}

fn jacobian(
    views: &[RefinementView],
    k: &Intrinsics,
    x: &Isometry3<f64>,
    target: &Isometry3<f64>,
    m: usize,
) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(m, 12);
    let h = 1e-6;
    for c in 0..12 {
        let mut d = [0.0; 12];
        d[c] = h;
        let plus = residuals(views, k, &perturb(x, &d[..6]), &perturb(target, &d[6..]));
        d[c] = -h;
        let minus = residuals(views, k, &perturb(x, &d[..6]), &perturb(target, &d[6..]));
        j.set_column(c, &((plus - minus) / (2.0 * h)));
    }
    j
}

/// Refines `gripper_from_camera` from an initial estimate (a closed form of
/// [`super::solve_hand_eye`]) and the target's initial pose in the base frame.
pub fn refine_hand_eye(
    views: &[RefinementView],
    k: &Intrinsics,
    initial_gripper_from_camera: &Isometry3<f64>,
    initial_base_from_target: &Isometry3<f64>,
) -> Result<RefinedHandEye> {
    if views
        .iter()
        .any(|v| v.target_points.len() != v.image_points.len())
    {
        return Err(Error::InvalidParameter {
            name: "refinement views",
            reason: "each view needs as many image points as target points".into(),
        });
    }
    let m = 2 * views.iter().map(|v| v.image_points.len()).sum::<usize>();
    if m <= 12 || views.len() < 3 {
        return Err(Error::InvalidParameter {
            name: "refinement views",
            reason: format!(
                "{} views with {} coordinates: too few to refine 12 parameters",
                views.len(),
                m
            ),
        });
    }
    let (mut x, mut target) = (*initial_gripper_from_camera, *initial_base_from_target);
    let mut r = residuals(views, k, &x, &target);
    let mut cost = r.norm_squared();
    let mut mu = 1e-3;
    let mut iterations = 0;
    let mut jac = jacobian(views, k, &x, &target, m);
    for _ in 0..100 {
        iterations += 1;
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj.clone();
            for i in 0..12 {
                a[(i, i)] += mu * jtj[(i, i)].max(1e-9);
            }
            let Some(step) = a.lu().solve(&(-&g)) else {
                mu *= 10.0;
                continue;
            };
            let (x2, t2) = (
                perturb(&x, &step.as_slice()[..6]),
                perturb(&target, &step.as_slice()[6..]),
            );
            let r2 = residuals(views, k, &x2, &t2);
            let c2 = r2.norm_squared();
            if c2.is_finite() && c2 < cost {
                let relative = (cost - c2) / cost.max(1e-300);
                (x, target, r, cost) = (x2, t2, r2, c2);
                mu = (mu / 3.0).max(1e-12);
                improved = relative > 1e-14;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
        jac = jacobian(views, k, &x, &target, m);
    }
    if !cost.is_finite() {
        return Err(Error::NonFinite {
            what: "hand-eye refinement",
        });
    }
    let jtj = jac.transpose() * &jac;
    let sigma2 = cost / (m - 12) as f64;
    let cov = jtj
        .try_inverse()
        .map(|inv| inv * sigma2)
        .ok_or_else(|| Error::InvalidParameter {
            name: "refinement views",
            reason: "the views do not determine the transform (singular normal equations)".into(),
        })?;
    let std = Vector6::from_fn(|i, _| cov[(i, i)].max(0.0).sqrt());
    let mut view_rms_px = Vec::with_capacity(views.len());
    let mut i = 0;
    for v in views {
        let n = v.image_points.len();
        let ss: f64 = (0..2 * n).map(|j| r[i + j] * r[i + j]).sum();
        view_rms_px.push((ss / n.max(1) as f64).sqrt());
        i += 2 * n;
    }
    Ok(RefinedHandEye {
        gripper_from_camera: x,
        base_from_target: target,
        view_rms_px,
        rms_px: (cost / (m / 2) as f64).sqrt(),
        std,
        iterations,
    })
}

/// The mean of poses (translations averaged, rotations by the normalized sum of aligned
/// quaternions): a starting point for the target's pose.
pub fn mean_pose(poses: &[Isometry3<f64>]) -> Option<Isometry3<f64>> {
    let first = poses.first()?;
    let t = poses
        .iter()
        .map(|p| p.translation.vector)
        .sum::<Vector3<f64>>()
        / poses.len() as f64;
    let q0 = first.rotation.into_inner();
    let sum = poses
        .iter()
        .fold(nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0), |acc, p| {
            let q = p.rotation.into_inner();
            if q.dot(&q0) < 0.0 { acc - q } else { acc + q }
        });
    Some(Isometry3::from_parts(
        t.into(),
        UnitQuaternion::from_quaternion(sum),
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn refinement_removes_an_initial_error_and_reports_the_noise() {
        let k = Intrinsics::new(700.0, 700.0, 640.0, 360.0, 1280, 720).unwrap();
        let x = Isometry3::new(Vector3::new(0.0, -0.15, 0.06), Vector3::new(0.0, 0.0, 0.1));
        let target = Isometry3::new(
            Vector3::new(1.0, 0.0, 0.5),
            Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0),
        );
        let points: Vec<Point3<f64>> = (0..16)
            .map(|i| {
                Point3::new(
                    0.1 * f64::from(i % 4) - 0.15,
                    0.1 * f64::from(i / 4) - 0.15,
                    0.0,
                )
            })
            .collect();
        let mut seed = 3u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.6
        };
        let views: Vec<RefinementView> = (0..10)
            .map(|i| {
                let f = f64::from(i);
                // The camera looks at the target from about 0.6 m, from different sides.
                let camera = target
                    * Isometry3::new(
                        Vector3::new(0.05 * (f - 5.0), 0.03 * f - 0.1, -0.6),
                        Vector3::zeros(),
                    )
                    * Isometry3::new(
                        Vector3::zeros(),
                        Vector3::new(0.15 * (f * 0.9).sin(), 0.15 * (f * 1.7).cos(), 0.2 * f),
                    );
                let base_from_gripper = camera * x.inverse();
                let camera_from_target = camera.inverse() * target;
                let image_points = points
                    .iter()
                    .map(|p| k.project(&(camera_from_target * p)) + Vector2::new(noise(), noise()))
                    .collect();
                RefinementView {
                    base_from_gripper,
                    target_points: points.clone(),
                    image_points,
                }
            })
            .collect();
        let start = x * Isometry3::new(
            Vector3::new(0.004, -0.003, 0.005),
            Vector3::new(0.01, -0.008, 0.006),
        );
        let r = refine_hand_eye(
            &views,
            &k,
            &start,
            &(target * Isometry3::new(Vector3::repeat(0.01), Vector3::zeros())),
        )
        .unwrap();
        let dt = (r.gripper_from_camera.translation.vector - x.translation.vector).norm();
        let dr = r.gripper_from_camera.rotation.angle_to(&x.rotation);
        assert!(
            dt < 1e-3 && dr < 1e-3,
            "{dt} m, {dr} rad after {} iterations",
            r.iterations
        );
        // Uniform noise of ±0.3 px: RMS 0.17 px per coordinate, 0.245 px per point.
        assert!((0.15..0.35).contains(&r.rms_px), "rms {}", r.rms_px);
        assert!(
            r.std.iter().all(|s| *s > 0.0 && *s < 2e-3),
            "std {:?}",
            r.std
        );
        assert_eq!(r.view_rms_px.len(), 10);
    }
}
