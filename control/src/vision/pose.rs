//! Planar pose from four (or more) points: `camera_from_marker` from points on the marker
//! plane (z = 0) and their pixels.
//!
//! 1. Homography from the plane to normalized image coordinates (normalized DLT), decomposed into
//!    R = [r1 r2 r1×r2], t (Zhang), projected onto SO(3), with the board in front of the camera.
//! 2. The planar two-fold ambiguity: a flat target seen from a distance looks (to first order) the
//!    same after its normal is mirrored about the line of sight. The mirror pose is
//!    `R2 = Rot_π(v̂) R1 Rot_z(π)` with v̂ the viewing ray of the marker origin: both share the
//!    projection Jacobian at the origin, as IPPE's two solutions do (Collins & Bartoli 2014).
//! 3. Both are refined by Levenberg-Marquardt on the pixel reprojection error; the better one
//!    is the answer, the other is reported with its error (`ambiguity_ratio`).
//! 4. When tracking, the previous frame's pose is refined too and kept if it is as good as the
//!    best: near a frontal view the two solutions have nearly equal errors and swap from frame to
//!    frame, so continuity decides (an OpenCV IPPE pitfall at the servo goal).

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3, Vector6,
};

use super::homography;
use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::so3::skew;

/// Settings of [`solve_planar_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSettings {
    /// Largest number of Levenberg-Marquardt iterations per start (default: 50).
    pub max_iterations: usize,
    /// Standard deviation of a detected point (px), for the covariance (default: 0.2).
    pub pixel_sigma: f64,
    /// When tracking, the previous solution is kept while its RMS error is within this factor
    /// of the best one's (plus 0.01 px) (default: 1.5).
    pub tracking_tolerance: f64,
}

impl Default for PoseSettings {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            pixel_sigma: 0.2,
            tracking_tolerance: 1.5,
        }
    }
}

/// A planar pose with what is known of its quality.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarPose {
    /// The pose of the marker in the camera frame.
    pub camera_from_marker: Isometry3<f64>,
    /// RMS reprojection error (px).
    pub reprojection_rms_px: f64,
    /// The other local minimum (the mirrored solution) and its RMS error, when distinct.
    pub alternative: Option<(Isometry3<f64>, f64)>,
    /// Covariance of the pose, `σ² (JᵀJ)⁻¹`, for the perturbation `(δt, δθ)` with
    /// `R ← exp([δθ]×) R`, `t ← t + δt` (camera frame; m², rad²).
    pub covariance: Matrix6<f64>,
}

impl PlanarPose {
    /// Second-best over best RMS error (≥ 1); `None` when there is no distinct second solution.
    /// Values near 1 mean the two mirror poses explain the image equally well.
    pub fn ambiguity_ratio(&self) -> Option<f64> {
        self.alternative
            .map(|(_, rms)| rms / self.reprojection_rms_px.max(1e-12))
    }
}

struct Refined {
    pose: Isometry3<f64>,
    rms: f64,
    jtj: Matrix6<f64>,
}

fn residuals_and_jacobian(
    pose: &Isometry3<f64>,
    object: &[Vector2<f64>],
    image: &[Vector2<f64>],
    k: &Intrinsics,
) -> Option<(f64, Matrix6<f64>, Vector6<f64>)> {
    let r = pose.rotation.to_rotation_matrix();
    let mut cost = 0.0;
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    for (o, p) in object.iter().zip(image) {
        let rx = r * Vector3::new(o.x, o.y, 0.0);
        let pc = rx + pose.translation.vector;
        if pc.z.is_nan() || pc.z <= 1e-9 {
            return None;
        }
        let iz = 1.0 / pc.z;
        let res = Vector2::new(k.fx * pc.x * iz + k.cx - p.x, k.fy * pc.y * iz + k.cy - p.y);
        let jp = nalgebra::Matrix2x3::new(
            k.fx * iz,
            0.0,
            -k.fx * pc.x * iz * iz,
            0.0,
            k.fy * iz,
            -k.fy * pc.y * iz * iz,
        );
        let mut j = nalgebra::Matrix2x6::zeros();
        j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jp);
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&(jp * -skew(&rx)));
        cost += res.norm_squared();
        jtj += j.transpose() * j;
        jtr += j.transpose() * res;
    }
    Some((cost, jtj, jtr))
}

fn apply_step(pose: &Isometry3<f64>, d: &Vector6<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + d.fixed_rows::<3>(0)),
        UnitQuaternion::from_scaled_axis(d.fixed_rows::<3>(3).into_owned()) * pose.rotation,
    )
}

fn refine(
    start: &Isometry3<f64>,
    object: &[Vector2<f64>],
    image: &[Vector2<f64>],
    k: &Intrinsics,
    max_iterations: usize,
) -> Option<Refined> {
    let mut pose = *start;
    let (mut cost, mut jtj, mut jtr) = residuals_and_jacobian(&pose, object, image, k)?;
    let mut mu = 1e-3;
    for _ in 0..max_iterations {
        let mut a = jtj;
        for i in 0..6 {
            a[(i, i)] += mu * jtj[(i, i)].max(1e-12);
        }
        let Some(step) = a.cholesky().map(|c| c.solve(&-jtr)) else {
            mu *= 10.0;
            continue;
        };
        let candidate = apply_step(&pose, &step);
        match residuals_and_jacobian(&candidate, object, image, k) {
            Some((c, j, r)) if c < cost => {
                let converged = cost - c <= 1e-10 * cost.max(1e-30) || step.norm() < 1e-10;
                (pose, cost, jtj, jtr) = (candidate, c, j, r);
                mu = (mu / 3.0).max(1e-12);
                if converged {
                    break;
                }
            }
            _ => {
                mu *= 4.0;
                if mu > 1e12 {
                    break;
                }
            }
        }
    }
    Some(Refined {
        pose,
        rms: (cost / object.len() as f64).sqrt(),
        jtj,
    })
}

/// The pose from a plane-to-normalized-image homography (Zhang), board in front of the camera.
fn decompose(h: &Matrix3<f64>) -> Option<Isometry3<f64>> {
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let mut lambda = 2.0 / (h1.norm() + h2.norm());
    if h3.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let (r1, r2) = (h1 * lambda, h2 * lambda);
    let m = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut r = u * v_t;
    if r.determinant() < 0.0 {
        let mut u = u;
        u.column_mut(2).neg_mut();
        r = u * v_t;
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let pose = Isometry3::from_parts(Translation3::from(h3 * lambda), rot);
    pose.translation
        .vector
        .iter()
        .all(|x| x.is_finite())
        .then_some(pose)
}

/// The mirror solution of the planar ambiguity (see the module docs).
fn mirror(pose: &Isometry3<f64>) -> Isometry3<f64> {
    let v = pose.translation.vector.normalize();
    let flip_about_ray =
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(v), std::f64::consts::PI);
    let flip_in_plane = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    Isometry3::from_parts(
        pose.translation,
        flip_about_ray * pose.rotation * flip_in_plane,
    )
}

/// `camera_from_marker` from points `object` on the marker plane (m, z = 0) and their pixels
/// `image`, optionally tracking from the previous frame's pose.
///
/// Errors: fewer than four points, unequal lengths, non-finite input, degenerate geometry.
pub fn solve_planar_pose(
    object: &[Vector2<f64>],
    image: &[Vector2<f64>],
    k: &Intrinsics,
    previous: Option<&Isometry3<f64>>,
    settings: &PoseSettings,
) -> Result<PlanarPose> {
    if object.len() != image.len() || object.len() < 4 {
        return Err(Error::LengthMismatch {
            what: "planar pose correspondences (at least 4, as many pixels as points)",
            expected: object.len().max(4),
            actual: image.len(),
        });
    }
    let finite = object
        .iter()
        .chain(image)
        .all(|p| p.x.is_finite() && p.y.is_finite());
    if !finite {
        return Err(Error::NonFinite {
            what: "planar pose input",
        });
    }
    let normalized: Vec<Vector2<f64>> = image.iter().map(|p| k.normalize(p)).collect();
    let failed = |reason: &str| Error::PoseFailed {
        reason: reason.to_owned(),
    };
    let h = homography::fit(object, &normalized)
        .ok_or_else(|| failed("the points are degenerate (collinear or repeated)"))?;
    let first =
        decompose(&h).ok_or_else(|| failed("the homography does not decompose into a pose"))?;
    let mut solutions: Vec<Refined> = [first, mirror(&first)]
        .iter()
        .filter_map(|start| refine(start, object, image, k, settings.max_iterations))
        .collect();
    solutions.sort_by(|a, b| a.rms.total_cmp(&b.rms));
    let tracked = previous.and_then(|p| refine(p, object, image, k, settings.max_iterations));
    let best_rms = solutions
        .first()
        .map(|s| s.rms)
        .ok_or_else(|| failed("no start converged with the board in front of the camera"))?;
    let chosen = match tracked {
        Some(t) if t.rms <= settings.tracking_tolerance * best_rms + 0.01 => t,
        _ => solutions.remove(0),
    };
    let distinct = |p: &Isometry3<f64>| p.rotation.angle_to(&chosen.pose.rotation) > 1e-4;
    let alternative = solutions
        .iter()
        .filter(|s| distinct(&s.pose))
        .min_by(|a, b| a.rms.total_cmp(&b.rms))
        .map(|s| (s.pose, s.rms));
    let covariance = chosen
        .jtj
        .try_inverse()
        .map(|inv| inv * settings.pixel_sigma.powi(2))
        .unwrap_or_else(|| Matrix6::from_element(f64::INFINITY));
    Ok(PlanarPose {
        camera_from_marker: chosen.pose,
        reprojection_rms_px: chosen.rms,
        alternative,
        covariance,
    })
}
