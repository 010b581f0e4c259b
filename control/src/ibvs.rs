//! Image-based visual servoing, Eqs. (28)-(31).

use nalgebra::{SVector, Vector2, Vector6};

use crate::camera::Intrinsics;
use crate::gain::Gain;
use crate::interaction::{
    InteractionMatrixMode, POINTS, PointsInteraction, points_interaction_normalized,
    points_interaction_pixel,
};
use crate::pinv::{PseudoInverseMethod, pseudo_inverse};

/// The stacked image error `e_i = s − s*`: (u1 − u1*, v1 − v1*, ..., u4 − u4*, v4 − v4*).
pub type ImageError = SVector<f64, { 2 * POINTS }>;

/// Four image points (pixels, in the marker's order) with their depths Z (m) in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImagePoints {
    /// Pixel positions (u, v).
    pub pixels: [Vector2<f64>; POINTS],
    /// Depths Z of the points in the camera frame.
    pub depths: [f64; POINTS],
}

/// Whether the image error and interaction matrix are taken in pixels (the paper) or in
/// normalized coordinates x = X/Z (ViSP's `vpFeaturePoint`).
///
/// With fx = fy the two give the same camera twist; with fx ≠ fy the pixel law weights the
/// least-squares fit by the focal lengths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FeatureSpace {
    /// Pixels (default), as in Eqs. (28)-(29).
    #[default]
    Pixel,
    /// Normalized image coordinates.
    Normalized,
}

/// The IBVS law `V_co = −λ L_i⁺ e_i` (Eq. 30).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ibvs {
    /// λ (1/s). The paper: 0.2 alone, 0.1 inside HVS.
    pub gain: Gain,
    /// Which L is inverted (default: current).
    pub interaction: InteractionMatrixMode,
    /// Pixels or normalized coordinates (default: pixels).
    pub space: FeatureSpace,
    /// How L_i is inverted.
    pub pinv: PseudoInverseMethod,
}

impl Default for Ibvs {
    fn default() -> Self {
        Self {
            gain: Gain::Constant(0.2),
            interaction: InteractionMatrixMode::Current,
            space: FeatureSpace::Pixel,
            pinv: PseudoInverseMethod::default(),
        }
    }
}

/// What one IBVS evaluation produced.
#[derive(Debug, Clone, PartialEq)]
pub struct IbvsOutput {
    /// e_i, in the law's feature space.
    pub error: ImageError,
    /// The interaction matrix that was inverted.
    pub interaction: PointsInteraction,
    /// The camera twist V_co (camera frame), Eq. (30).
    pub camera_twist: Vector6<f64>,
    /// The gain used (after adaptation).
    pub gain: f64,
    /// Smallest singular value of the interaction matrix.
    pub smallest_singular_value: f64,
}

impl Ibvs {
    fn features(&self, p: &ImagePoints, k: &Intrinsics) -> [Vector2<f64>; POINTS] {
        match self.space {
            FeatureSpace::Pixel => p.pixels,
            FeatureSpace::Normalized => p.pixels.map(|px| k.normalize(&px)),
        }
    }

    fn interaction_at(&self, p: &ImagePoints, k: &Intrinsics) -> PointsInteraction {
        match self.space {
            FeatureSpace::Pixel => points_interaction_pixel(&p.pixels, &p.depths, k),
            FeatureSpace::Normalized => {
                points_interaction_normalized(&self.features(p, k), &p.depths)
            }
        }
    }

    /// e_i = s − s* in this law's feature space (Eq. 28).
    pub fn image_error(
        &self,
        current: &ImagePoints,
        desired: &ImagePoints,
        k: &Intrinsics,
    ) -> ImageError {
        let (s, s_star) = (self.features(current, k), self.features(desired, k));
        ImageError::from_fn(|r, _| {
            let (i, axis) = (r / 2, r % 2);
            s[i][axis] - s_star[i][axis]
        })
    }

    /// Eq. (30): the camera twist that drives `current` towards `desired`.
    pub fn camera_twist(
        &self,
        current: &ImagePoints,
        desired: &ImagePoints,
        k: &Intrinsics,
    ) -> IbvsOutput {
        let error = self.image_error(current, desired, k);
        let interaction = match self.interaction {
            InteractionMatrixMode::Current => self.interaction_at(current, k),
            InteractionMatrixMode::Desired => self.interaction_at(desired, k),
            InteractionMatrixMode::Mean => {
                (self.interaction_at(current, k) + self.interaction_at(desired, k)) * 0.5
            }
        };
        let pinv = pseudo_inverse(&interaction, self.pinv);
        let unscaled = pinv.matrix * error;
        let gain = self.gain.value(unscaled.amax());
        IbvsOutput {
            error,
            interaction,
            camera_twist: -gain * unscaled,
            gain,
            smallest_singular_value: pinv.smallest_singular_value(),
        }
    }
}
