//! The Kalman filter of Section 3.4, Eqs. (41)-(49), for the gripper pose in the world.
//!
//! # Model
//! - State: gripper position `p` and orientation `R` in the world. The covariance `P` (6x6) is
//!   that of the error `(δp, δθ)` with `R_true = exp([δθ]×) R` (world-frame rotation error), so
//!   orientation lives on SO(3) and never wraps (errata 5).
//! - Prediction (Eqs. 41, 45-46): the twist `V = J u` (global Jacobian times the whole-body
//!   command) moves the estimate exactly: `p += v δt`, `R = exp([ω δt]×) R`. The paper's `B = J δt`
//!   is this for the position rows; for the angular rows J gives ω, not Euler-angle rates, so
//!   it is integrated on SO(3). The error transition is `A = blockdiag(I, exp([ω δt]×))`
//!   (the paper's A = I to first order); `P = A P Aᵀ + Q δt`.
//! - Correction (Eqs. 42, 47-49) with the camera-derived pose (H = I): innovation
//!   `y = (p_m − p, θu(R_m Rᵀ))`, `K = P (P + R_m)⁻¹`, `(δp, δθ) = K y`, `p += δp`,
//!   `R = exp([δθ]×) R`, `P = (I − K) P (I − K)ᵀ + K R_m Kᵀ` (Joseph form, equal to Eq. (49) for
//!   this K and symmetric by construction).

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::error::{Error, Result};
use crate::so3::theta_u_of_quaternion;

/// Kalman filter of the gripper pose in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseKalmanFilter {
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    covariance: Matrix6<f64>,
    process_noise_per_sec: Matrix6<f64>,
    measurement_noise: Matrix6<f64>,
}

/// Settings of a [`PoseKalmanFilter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanSettings {
    /// Covariance of the first estimate, (m², rad²) (default: diag(1e-2 ×3, 1e-2 ×3)).
    pub initial_covariance: Matrix6<f64>,
    /// Q: covariance the prediction adds per second of motion (default: diag(1e-3 ×3, 1e-3 ×3),
    /// chosen on the paper episode: with 1e-4 the filtered gripper position lagged, 1.4 mm RMS
    /// error against 0.7 mm camera-only; with 1e-3 it is 0.65 mm with half the jitter; with 1e-2
    /// the jitter is back to 0.7 of the camera's).
    pub process_noise_per_sec: Matrix6<f64>,
    /// R: covariance of a camera-derived pose (default: diag(4e-4 ×3, 1e-3 ×3)).
    pub measurement_noise: Matrix6<f64>,
}

impl Default for KalmanSettings {
    fn default() -> Self {
        Self {
            initial_covariance: Matrix6::from_diagonal(&Vector6::repeat(1e-2)),
            process_noise_per_sec: Matrix6::from_diagonal(&Vector6::repeat(1e-3)),
            measurement_noise: Matrix6::from_diagonal(&Vector6::new(
                4e-4, 4e-4, 4e-4, 1e-3, 1e-3, 1e-3,
            )),
        }
    }
}

/// The result of one correction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    /// The innovation `(p_m − p, θu(R_m Rᵀ))` before the correction.
    pub innovation: Vector6<f64>,
    /// Squared Mahalanobis distance `yᵀ S⁻¹ y` of the innovation (χ², 6 DOF): large values flag
    /// an outlier measurement.
    pub mahalanobis_squared: f64,
}

fn check_covariance(name: &'static str, m: &Matrix6<f64>) -> Result<()> {
    let symmetric = (m - m.transpose()).amax() <= 1e-12 * m.amax().max(1.0);
    let finite = m.iter().all(|x| x.is_finite());
    let pd = finite && symmetric && m.cholesky().is_some();
    if pd {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            reason: "must be a finite, symmetric, positive-definite 6x6 matrix".into(),
        })
    }
}

impl PoseKalmanFilter {
    /// A filter starting at `initial` (for example the first camera-derived pose).
    pub fn new(initial: &Isometry3<f64>, settings: &KalmanSettings) -> Result<Self> {
        check_covariance("initial covariance", &settings.initial_covariance)?;
        check_covariance("measurement noise", &settings.measurement_noise)?;
        let q = &settings.process_noise_per_sec;
        let q_ok = q.iter().all(|x| x.is_finite())
            && (q - q.transpose()).amax() <= 1e-12 * q.amax().max(1.0)
            && q.symmetric_eigenvalues().iter().all(|&e| e >= -1e-15);
        if !q_ok {
            return Err(Error::InvalidParameter {
                name: "process noise",
                reason: "must be a finite, symmetric, positive-semidefinite 6x6 matrix".into(),
            });
        }
        Ok(Self {
            position: initial.translation.vector,
            rotation: initial.rotation,
            covariance: settings.initial_covariance,
            process_noise_per_sec: *q,
            measurement_noise: settings.measurement_noise,
        })
    }

    /// The estimated gripper pose.
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position), self.rotation)
    }

    /// The error covariance P.
    pub fn covariance(&self) -> &Matrix6<f64> {
        &self.covariance
    }

    /// Eqs. (41), (45)-(46): predict with the gripper twist `V = J u` (world, at the gripper) held
    /// for `dt_secs`.
    pub fn predict(&mut self, gripper_twist: &Vector6<f64>, dt_secs: f64) {
        let v = gripper_twist.fixed_rows::<3>(0);
        let w = gripper_twist.fixed_rows::<3>(3);
        let step = UnitQuaternion::from_scaled_axis(w * dt_secs);
        self.position += v * dt_secs;
        self.rotation = step * self.rotation;
        let mut a = Matrix6::identity();
        a.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(step.to_rotation_matrix().matrix());
        self.covariance =
            a * self.covariance * a.transpose() + self.process_noise_per_sec * dt_secs;
    }

    /// Eqs. (42), (47)-(49) with the filter's measurement noise.
    pub fn correct(&mut self, measured: &Isometry3<f64>) -> Correction {
        let r = self.measurement_noise;
        self.correct_with_noise(measured, &r)
    }

    /// Eqs. (42), (47)-(49) with a measurement noise for this measurement only (for example a
    /// pose covariance from the pose solver).
    pub fn correct_with_noise(
        &mut self,
        measured: &Isometry3<f64>,
        noise: &Matrix6<f64>,
    ) -> Correction {
        let dp = measured.translation.vector - self.position;
        let dth = theta_u_of_quaternion(&(measured.rotation * self.rotation.inverse()));
        let y = Vector6::new(dp.x, dp.y, dp.z, dth.x, dth.y, dth.z);
        let s = self.covariance + noise;
        let Some(chol) = s.cholesky() else {
            // S not positive definite: the measurement noise was invalid. Skip the correction.
            return Correction {
                innovation: y,
                mahalanobis_squared: f64::NAN,
            };
        };
        let s_inv_y = chol.solve(&y);
        // K = P S⁻¹ (S, P symmetric): Kᵀ = S⁻¹ P.
        let k = chol.solve(&self.covariance).transpose();
        let dx = k * y;
        self.position += dx.fixed_rows::<3>(0);
        self.rotation =
            UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(3).into_owned()) * self.rotation;
        let i_k = Matrix6::identity() - k;
        self.covariance = i_k * self.covariance * i_k.transpose() + k * noise * k.transpose();
        Correction {
            innovation: y,
            mahalanobis_squared: y.dot(&s_inv_y),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn angle_wrap_around_is_handled() {
        // Estimate at yaw +179°, measurement at yaw −179°: the innovation is +2°, not −358°.
        let at_yaw = |deg: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians()),
            )
        };
        let mut kf =
            PoseKalmanFilter::new(&at_yaw(179.0), &KalmanSettings::default()).expect("valid");
        let c = kf.correct(&at_yaw(-179.0));
        assert_relative_eq!(c.innovation[5], 2f64.to_radians(), epsilon = 1e-9);
        let (_, _, yaw) = kf.pose().rotation.euler_angles();
        assert!(
            yaw.abs() > 179f64.to_radians(),
            "yaw {yaw} went the long way round"
        );
    }

    #[test]
    fn invalid_noise_is_rejected() {
        let bad = KalmanSettings {
            measurement_noise: Matrix6::zeros(),
            ..KalmanSettings::default()
        };
        assert!(PoseKalmanFilter::new(&Isometry3::identity(), &bad).is_err());
        let bad = KalmanSettings {
            process_noise_per_sec: -Matrix6::identity(),
            ..KalmanSettings::default()
        };
        assert!(PoseKalmanFilter::new(&Isometry3::identity(), &bad).is_err());
    }
}
