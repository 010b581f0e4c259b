//! The differential-drive base: its planar pose and the nonholonomic Eqs. (10)-(12).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Pose of the robot base frame in the world: origin `(x, y, 0)` on the ground, yaw `alpha`
/// (rad) between the base's x axis and the world's.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BasePose {
    /// World x of the base origin (m).
    pub x: f64,
    /// World y of the base origin (m).
    pub y: f64,
    /// Yaw α (rad).
    pub alpha: f64,
}

impl BasePose {
    /// A base pose.
    pub const fn new(x: f64, y: f64, alpha: f64) -> Self {
        Self { x, y, alpha }
    }

    /// `self * other` for planar poses: `other` (a pose in frame `self`) in `self`'s parent
    /// frame.
    #[must_use]
    pub fn compose(&self, other: &Self) -> Self {
        let (s, c) = self.alpha.sin_cos();
        Self::new(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            self.alpha + other.alpha,
        )
    }

    /// The inverse planar pose.
    #[must_use]
    pub fn inverse(&self) -> Self {
        let (s, c) = self.alpha.sin_cos();
        Self::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.alpha,
        )
    }

    /// `world_from_base` (the paper's R of Eq. (14) and (x0, y0, 0)).
    pub fn world_from_base(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.alpha),
        )
    }

    /// The planar pose of a `world_from_base` transform: α by Eq. (54), `atan2(R21, R11)`
    /// (atan2 rather than the printed atan, to keep the quadrant), (x0, y0) its translation.
    pub fn from_world_from_base(world_from_base: &Isometry3<f64>) -> Self {
        let r = world_from_base.rotation.to_rotation_matrix();
        let m = r.matrix();
        Self {
            x: world_from_base.translation.x,
            y: world_from_base.translation.y,
            alpha: m[(1, 0)].atan2(m[(0, 0)]),
        }
    }

    /// Eqs. (10)-(12): `(ẋ0, ẏ0, α̇) = (v cos α, v sin α, ω)`.
    pub fn rates(&self, v: f64, omega: f64) -> (f64, f64, f64) {
        (v * self.alpha.cos(), v * self.alpha.sin(), omega)
    }

    /// The pose after driving at constant `(v, ω)` for `dt_secs`: Eqs. (10)-(12) integrated
    /// exactly (a circular arc, a straight line when ω = 0).
    pub fn integrate(&self, v: f64, omega: f64, dt_secs: f64) -> Self {
        let dtheta = omega * dt_secs;
        // sin(x)/x and (1 - cos x)/x, both taken by series near zero.
        let (s, c) = if dtheta.abs() < 1e-6 {
            (1.0 - dtheta * dtheta / 6.0, dtheta / 2.0)
        } else {
            (dtheta.sin() / dtheta, (1.0 - dtheta.cos()) / dtheta)
        };
        let ds = v * dt_secs;
        let (sa, ca) = self.alpha.sin_cos();
        // Displacement in the base frame: (ds·s, ds·c); rotate by α.
        let dx = ds * s;
        let dy = ds * c;
        Self {
            x: self.x + ca * dx - sa * dy,
            y: self.y + sa * dx + ca * dy,
            alpha: self.alpha + dtheta,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn planar_poses_compose_and_invert() {
        let a = BasePose::new(1.0, -2.0, 0.7);
        let b = BasePose::new(0.3, 0.4, -0.2);
        let back = a.inverse().compose(&a.compose(&b));
        assert_relative_eq!(back.x, b.x, epsilon = 1e-12);
        assert_relative_eq!(back.y, b.y, epsilon = 1e-12);
        assert_relative_eq!(back.alpha, b.alpha, epsilon = 1e-12);
        // A quarter turn maps x onto y.
        let q = BasePose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2).compose(&b);
        assert_relative_eq!(q.x, -0.4, epsilon = 1e-12);
        assert_relative_eq!(q.y, 0.3, epsilon = 1e-12);
    }

    #[test]
    fn integrate_matches_many_small_euler_steps() {
        let start = BasePose::new(0.3, -1.2, 0.7);
        for (v, w) in [(0.5, 0.0), (0.5, 0.8), (0.0, 1.2), (-0.3, -0.4)] {
            let exact = start.integrate(v, w, 2.0);
            let mut euler = start;
            let n = 200_000;
            for _ in 0..n {
                let (dx, dy, da) = euler.rates(v, w);
                let dt = 2.0 / f64::from(n);
                euler = BasePose::new(euler.x + dx * dt, euler.y + dy * dt, euler.alpha + da * dt);
            }
            assert_relative_eq!(exact.x, euler.x, epsilon = 1e-4);
            assert_relative_eq!(exact.y, euler.y, epsilon = 1e-4);
            assert_relative_eq!(exact.alpha, euler.alpha, epsilon = 1e-9);
        }
    }

    #[test]
    fn eq54_recovers_the_pose() {
        let p = BasePose::new(-2.0, 1.5, -2.9);
        let back = BasePose::from_world_from_base(&p.world_from_base());
        assert_relative_eq!(back.x, p.x, epsilon = 1e-12);
        assert_relative_eq!(back.y, p.y, epsilon = 1e-12);
        assert_relative_eq!(back.alpha, p.alpha, epsilon = 1e-12);
    }
}
