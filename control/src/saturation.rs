//! Velocity saturation that keeps the direction of the command.

use crate::error::{Error, Result};
use crate::kinematics::{ARM_DOF, Command, DOF, SerialChain};

/// Largest magnitudes of each command entry: six joint rates (rad/s), ω (rad/s), v (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityLimits {
    limits: Command,
}

impl VelocityLimits {
    /// Limits in the paper's order `(θ̇1..θ̇6, ω, v)`; each must be finite and positive.
    pub fn new(joints: [f64; ARM_DOF], omega: f64, v: f64) -> Result<Self> {
        let mut limits = Command::zeros();
        limits.fixed_rows_mut::<ARM_DOF>(0).copy_from_slice(&joints);
        limits[ARM_DOF] = omega;
        limits[ARM_DOF + 1] = v;
        if let Some((i, x)) = limits
            .iter()
            .enumerate()
            .find(|(_, x)| !(x.is_finite() && **x > 0.0))
        {
            return Err(Error::InvalidParameter {
                name: "velocity limit",
                reason: format!("entry {i} of (θ̇1..θ̇6, ω, v) must be finite and > 0, got {x}"),
            });
        }
        Ok(Self { limits })
    }

    /// Joint limits from the URDF (`<limit velocity=...>`) and the base's ω and v limits.
    pub fn from_arm(arm: &SerialChain, omega: f64, v: f64) -> Result<Self> {
        if arm.dof() != ARM_DOF {
            return Err(Error::LengthMismatch {
                what: "arm joints",
                expected: ARM_DOF,
                actual: arm.dof(),
            });
        }
        let joints: [f64; ARM_DOF] = std::array::from_fn(|i| arm.joints()[i].limits.velocity);
        Self::new(joints, omega, v)
    }

    /// Every limit times `scale` (in (0, 1]: a first run on a real robot goes slower).
    pub fn scaled(&self, scale: f64) -> Result<Self> {
        if !(scale.is_finite() && scale > 0.0 && scale <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "velocity limit scale",
                reason: format!("must be in (0, 1], got {scale}"),
            });
        }
        Ok(Self {
            limits: self.limits * scale,
        })
    }

    /// The limits as a command vector.
    pub fn as_command(&self) -> &Command {
        &self.limits
    }
}

/// The command scaled by one factor `s ∈ (0, 1]` so that no entry exceeds its limit:
/// `s = min(1, min_i limit_i / |u_i|)`. Every entry keeps its sign and the ratios between
/// entries are unchanged, so the gripper still moves along the commanded direction.
///
/// Returns the scaled command and `s`. A non-finite entry is an error (the servo loop then
/// commands zero).
pub fn saturate(command: &Command, limits: &VelocityLimits) -> Result<(Command, f64)> {
    if !command.iter().all(|x| x.is_finite()) {
        return Err(Error::NonFinite {
            what: "velocity command",
        });
    }
    let mut scale: f64 = 1.0;
    for i in 0..DOF {
        let mag = command[i].abs();
        if mag > limits.limits[i] {
            scale = scale.min(limits.limits[i] / mag);
        }
    }
    Ok((command * scale, scale))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn scaled_limits_are_each_limit_times_the_scale() {
        let limits = VelocityLimits::new([1.0, 2.0, 3.0, 3.0, 3.0, 3.0], 0.6, 0.5).expect("valid");
        let quarter = limits.scaled(0.25).expect("in range");
        let expected = [0.25, 0.5, 0.75, 0.75, 0.75, 0.75, 0.15, 0.125];
        assert_eq!(quarter.as_command().as_slice(), &expected);
        for bad in [0.0, -0.5, 1.5, f64::NAN] {
            assert!(limits.scaled(bad).is_err(), "{bad}");
        }
    }

    proptest! {
        #[test]
        fn saturation_keeps_direction_and_limits(
            cmd in proptest::collection::vec(-10.0..10.0f64, DOF),
            lim in proptest::collection::vec(0.01..5.0f64, DOF),
        ) {
            let cmd = Command::from_column_slice(&cmd);
            let limits = VelocityLimits::new(std::array::from_fn(|i| lim[i]), lim[6], lim[7]).expect("valid");
            let (out, s) = saturate(&cmd, &limits).expect("finite");
            prop_assert!(s > 0.0 && s <= 1.0);
            for i in 0..DOF {
                prop_assert!(out[i].abs() <= lim[i] * (1.0 + 1e-12));
            }
            // Parallel: out = s · cmd exactly.
            prop_assert!((out - cmd * s).norm() <= 1e-15 * cmd.norm());
            // Binding: unless nothing needed scaling, some entry sits at its limit.
            if s < 1.0 {
                prop_assert!((0..DOF).any(|i| (out[i].abs() - lim[i]).abs() < 1e-9 * lim[i]));
            }
        }
    }

    #[test]
    fn non_finite_and_invalid_limits_are_errors() {
        let limits = VelocityLimits::new([3.15; 6], 1.0, 1.0).expect("valid");
        let mut cmd = Command::zeros();
        cmd[3] = f64::INFINITY;
        assert!(saturate(&cmd, &limits).is_err());
        assert!(VelocityLimits::new([3.15; 6], 0.0, 1.0).is_err());
        assert!(VelocityLimits::new([f64::NAN; 6], 1.0, 1.0).is_err());
    }
}
