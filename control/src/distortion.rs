//! Lens distortion, the plumb-bob (Brown-Conrady) model of OpenCV and ROS: radial k1, k2, k3 and
//! tangential p1, p2 on normalized image coordinates,
//!
//! ```text
//! r² = x² + y²,   s = 1 + k1 r² + k2 r⁴ + k3 r⁶
//! x_d = x s + 2 p1 x y + p2 (r² + 2 x²),   y_d = y s + p1 (r² + 2 y²) + 2 p2 x y
//! ```
//!
//! and its inverse for points: the detector's corners are undistorted before the pose and the
//! interaction matrix (cheaper than undistorting whole images).

use nalgebra::{Matrix2, Vector2};

use crate::camera::Intrinsics;
use crate::error::{Error, Result};

/// Plumb-bob distortion coefficients, OpenCV's order `[k1, k2, p1, p2, k3]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distortion {
    /// Radial, r².
    pub k1: f64,
    /// Radial, r⁴.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial, r⁶.
    pub k3: f64,
}

impl Distortion {
    /// From OpenCV's order `[k1, k2, p1, p2, k3]` (4 values: k3 = 0); errors for other lengths
    /// or non-finite values.
    pub fn from_coefficients(c: &[f64]) -> Result<Self> {
        if !(c.len() == 4 || c.len() == 5) || !c.iter().all(|x| x.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "distortion coefficients",
                reason: format!(
                    "need 4 or 5 finite plumb-bob values [k1, k2, p1, p2, (k3)], got {c:?}"
                ),
            });
        }
        Ok(Self {
            k1: c[0],
            k2: c[1],
            p1: c[2],
            p2: c[3],
            k3: c.get(4).copied().unwrap_or(0.0),
        })
    }

    /// The coefficients in OpenCV's order.
    pub fn coefficients(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Whether all coefficients are zero.
    pub fn is_zero(&self) -> bool {
        self.coefficients().iter().all(|c| *c == 0.0)
    }

    /// Distorts normalized coordinates.
    pub fn distort(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let s = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * s + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * s + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The Jacobian of [`Distortion::distort`].
    fn jacobian(&self, p: &Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let s = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // ds/dr² times dr²/dx = 2x.
        let ds = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let (dsx, dsy) = (2.0 * x * ds, 2.0 * y * ds);
        Matrix2::new(
            s + x * dsx + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            x * dsy + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            y * dsx + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            s + y * dsy + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }

    /// Undistorts normalized coordinates: the point that [`Distortion::distort`] maps to `d`, by
    /// Gauss-Newton from `d` (converges in a few steps for real lenses; OpenCV's
    /// `undistortPoints` iterates a fixed point instead). `None` where it does not converge
    /// (far outside the region the model describes).
    pub fn undistort(&self, d: &Vector2<f64>) -> Option<Vector2<f64>> {
        let mut p = *d;
        for _ in 0..30 {
            let e = self.distort(&p) - d;
            if e.norm() < 1e-13 {
                return Some(p);
            }
            let step = self.jacobian(&p).try_inverse()? * e;
            p -= step;
            if !p.x.is_finite() || !p.y.is_finite() {
                return None;
            }
        }
        ((self.distort(&p) - d).norm() < 1e-9).then_some(p)
    }

    /// The ideal pinhole pixel (same intrinsics) of a distorted pixel.
    pub fn undistort_pixel(&self, k: &Intrinsics, pixel: &Vector2<f64>) -> Option<Vector2<f64>> {
        self.undistort(&k.normalize(pixel))
            .map(|p| k.denormalize(&p))
    }

    /// The ideal pinhole pixels of distorted pixels; `None` when one lies where the lens model
    /// does not invert.
    pub fn undistort_pixels<const N: usize>(
        &self,
        k: &Intrinsics,
        pixels: &[Vector2<f64>; N],
    ) -> Option<[Vector2<f64>; N]> {
        let ideal = pixels.map(|p| self.undistort_pixel(k, &p));
        ideal
            .iter()
            .all(Option::is_some)
            .then(|| ideal.map(|p| p.unwrap_or_default()))
    }

    /// The distorted pixel of an ideal pinhole pixel.
    pub fn distort_pixel(&self, k: &Intrinsics, pixel: &Vector2<f64>) -> Vector2<f64> {
        k.denormalize(&self.distort(&k.normalize(pixel)))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn undistort_inverts_distort_and_the_jacobian_is_right() {
        let d = Distortion::from_coefficients(&[-0.17, 0.025, 3e-4, -2e-4, 0.001]).unwrap();
        for i in 0..200 {
            let a = f64::from(i) * 0.7;
            let r = 0.9 * f64::from(i) / 200.0;
            let p = Vector2::new(r * a.cos(), 0.6 * r * a.sin());
            let back = d.undistort(&d.distort(&p)).unwrap();
            assert!((back - p).norm() < 1e-12, "{p:?} -> {back:?}");
            let h = 1e-7;
            let num = Matrix2::from_columns(&[
                (d.distort(&(p + Vector2::new(h, 0.0))) - d.distort(&(p - Vector2::new(h, 0.0))))
                    / (2.0 * h),
                (d.distort(&(p + Vector2::new(0.0, h))) - d.distort(&(p - Vector2::new(0.0, h))))
                    / (2.0 * h),
            ]);
            assert!((num - d.jacobian(&p)).amax() < 1e-7, "{p:?}");
        }
        assert!(Distortion::from_coefficients(&[0.1, 0.2, 0.3]).is_err());
        assert!(Distortion::from_coefficients(&[0.1, f64::NAN, 0.0, 0.0]).is_err());
    }
}
