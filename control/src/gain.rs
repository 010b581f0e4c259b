//! Servo gains: constant, or adaptive as ViSP's `vpAdaptiveGain`.

use crate::error::{Error, Result};

/// A servo gain λ (1/s), possibly depending on how far the task is from converging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gain {
    /// The same λ everywhere.
    Constant(f64),
    /// λ(x) = (λ0 − λ∞) exp(−λ'0 x / (λ0 − λ∞)) + λ∞.
    Adaptive(AdaptiveGain),
}

impl Gain {
    /// The gain for a task whose unscaled command `L⁺e` has infinity norm `x`
    /// (ViSP evaluates the adaptive gain on that norm, not on the error itself).
    pub fn value(&self, x: f64) -> f64 {
        match self {
            Self::Constant(l) => *l,
            Self::Adaptive(a) => a.value(x),
        }
    }

    /// A constant gain after checking it is finite and non-negative.
    pub fn constant(lambda: f64) -> Result<Self> {
        if lambda.is_finite() && lambda >= 0.0 {
            Ok(Self::Constant(lambda))
        } else {
            Err(Error::InvalidParameter {
                name: "gain",
                reason: format!("must be finite and >= 0, got {lambda}"),
            })
        }
    }
}

/// ViSP's adaptive gain: large near convergence (λ0 at x = 0), small far from it (λ∞ as
/// x → ∞), with slope λ'0 at zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveGain {
    a: f64,
    b: f64,
    c: f64,
}

impl AdaptiveGain {
    /// From the gain at zero `lambda_0`, at infinity `lambda_inf` and the slope at zero
    /// `slope_0` (ViSP's `vpAdaptiveGain::initStandard(gain_at_zero, gain_at_infinity, slope_at_zero)`).
    pub fn new(lambda_0: f64, lambda_inf: f64, slope_0: f64) -> Result<Self> {
        let ok = [lambda_0, lambda_inf, slope_0]
            .iter()
            .all(|x| x.is_finite())
            && lambda_0 >= lambda_inf
            && lambda_inf >= 0.0
            && slope_0 >= 0.0;
        if !ok {
            return Err(Error::InvalidParameter {
                name: "adaptive gain",
                reason: format!(
                    "need finite λ0 >= λ∞ >= 0 and λ'0 >= 0, got λ0={lambda_0}, λ∞={lambda_inf}, λ'0={slope_0}"
                ),
            });
        }
        let a = lambda_0 - lambda_inf;
        // A constant gain (a = 0) has no decay: b is then irrelevant.
        let b = if a > 0.0 { slope_0 / a } else { 0.0 };
        Ok(Self {
            a,
            b,
            c: lambda_inf,
        })
    }

    /// λ(x).
    pub fn value(&self, x: f64) -> f64 {
        self.a * (-self.b * x).exp() + self.c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn adaptive_gain_has_the_documented_shape() {
        let g = AdaptiveGain::new(4.0, 0.4, 30.0).expect("valid");
        assert_relative_eq!(g.value(0.0), 4.0, epsilon = 1e-15);
        assert_relative_eq!(g.value(1e9), 0.4, epsilon = 1e-15);
        let h = 1e-7;
        assert_relative_eq!((g.value(h) - g.value(0.0)) / h, -30.0, epsilon = 1e-4);
        // ViSP's value at x = 0.1: (4 - 0.4) exp(-30·0.1/3.6) + 0.4.
        assert_relative_eq!(
            g.value(0.1),
            3.6 * (-30.0 * 0.1 / 3.6f64).exp() + 0.4,
            epsilon = 1e-15
        );
    }

    #[test]
    fn bad_gains_are_rejected() {
        assert!(AdaptiveGain::new(0.1, 0.4, 1.0).is_err());
        assert!(AdaptiveGain::new(f64::NAN, 0.4, 1.0).is_err());
        assert!(Gain::constant(-1.0).is_err());
        assert_eq!(
            AdaptiveGain::new(0.5, 0.5, 3.0).expect("valid").value(7.0),
            0.5
        );
    }
}
