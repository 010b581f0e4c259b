//! The marker's layout test: which four candidates are the marker's squares, and whether their
//! 16 corners are one plane's projection of the marker.
//!
//! The invariant is the plane homography: a true view of the marker, at any distance and angle,
//! maps the marker's 16 square corners (and its four centres) through one homography, up to the
//! corner noise. The test therefore fits that homography and compares what is left with the
//! noise the corners are known to have, never with a fixed number of pixels:
//!
//! - before refinement ([`search`]): candidates are ordered as the marker (by the angle of their
//!   centres, for a roll within ±45°), each square's corners matched to the homography of the
//!   four centres (the cyclic order that fits, so that squares seen as diamonds keep their
//!   corners), and sets kept whose 16-corner residual is within the candidates' own corner
//!   error (a fraction of a pixel of the searched scale);
//! - after refinement ([`verify`]): every corner has a variance propagated from its two edge
//!   lines' fit. Four more parameters than the homography's eight are fitted, an edge offset
//!   per square: a nonlinear camera response (gamma, a saturating highlight) or an ink spread
//!   moves every edge of a square in or out by the same amount under blur, which a homography
//!   cannot absorb (the square side is fixed in the model) and the known square size measures.
//!   A moved or foreign square is no size change and stays in the residual. The set passes when
//!   the residual's RMS is within [`VerifyLimits::sigmas`] of the noise (plus a model error: a
//!   fraction of the side, and what blur does near the corners), within a fraction of the side
//!   whatever the noise, and when the four squares agree: one ink (their contrasts) and one size
//!   (their edge offsets).

use nalgebra::{Matrix3, Vector2};

use super::candidates::{Quad, is_convex, order_by_angle};
use super::edges::{RefinedSquare, diagonal_intersection};
use super::homography;
use super::marker::MarkerModel;

/// A set of four candidates in the marker's order, each square's corners in the marker's order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LayoutMatch {
    pub squares: [usize; 4],
    pub corners: [[Vector2<f64>; 4]; 4],
    /// Residual RMS of the 16 unrefined corners over their expected error.
    pub score: f64,
}

fn marker_corners(marker: &MarkerModel) -> Vec<Vector2<f64>> {
    (0..4).flat_map(|i| marker.square_corners(i)).collect()
}

/// RMS distance of `image` points from the homography fitted to them from `model`.
fn homography_rms(model: &[Vector2<f64>], image: &[Vector2<f64>]) -> Option<(f64, Matrix3<f64>)> {
    let h = homography::fit(model, image)?;
    let ss: f64 = model
        .iter()
        .zip(image)
        .map(|(m, p)| (homography::apply(&h, m) - p).norm_squared())
        .sum();
    let rms = (ss / model.len() as f64).sqrt();
    rms.is_finite().then_some((rms, h))
}

/// Sets of four candidates that may be the marker, best first, at most `keep`.
pub(crate) fn search(marker: &MarkerModel, quads: &[Quad], keep: usize) -> Vec<LayoutMatch> {
    let n = quads.len();
    let ratio = marker.spacing_ratio();
    let model_corners = marker_corners(marker);
    let mut found: Vec<LayoutMatch> = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    if let Some(m) = try_set(marker, quads, [a, b, c, d], ratio, &model_corners) {
                        found.push(m);
                    }
                }
            }
        }
    }
    found.sort_by(|x, y| x.score.total_cmp(&y.score));
    found.truncate(keep);
    found
}

fn try_set(
    marker: &MarkerModel,
    quads: &[Quad],
    set: [usize; 4],
    ratio: f64,
    model_corners: &[Vector2<f64>],
) -> Option<LayoutMatch> {
    let areas = set.map(|i| quads[i].area);
    let (lo, hi) = areas
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
    // Loose pre-filters (the homography decides): sizes within a factor 16 in area, centre
    // spacing within a factor 4 below and 2 above the marker's (spacing shrinks obliquely).
    if hi > 16.0 * lo {
        return None;
    }
    let ordered = order_by_angle(set.map(|i| quads[i].centre));
    let mut idx = [0usize; 4];
    for (k, p) in ordered.iter().enumerate() {
        idx[k] = *set.iter().find(|&&i| quads[i].centre == *p)?;
    }
    let centres = idx.map(|i| quads[i].centre);
    if !is_convex(&centres) {
        return None;
    }
    let side = (areas.iter().sum::<f64>() / 4.0).sqrt();
    let spacing = (0..4)
        .flat_map(|i| (i + 1..4).map(move |j| (i, j)))
        .map(|(i, j)| (centres[i] - centres[j]).norm())
        .fold(f64::INFINITY, f64::min);
    if !(ratio / 4.0..ratio * 2.0).contains(&(spacing / side)) {
        return None;
    }
    // The homography of the four centres predicts every corner: take each square's corners in
    // the cyclic order that matches the prediction.
    let h4 = homography::fit(&marker.centres, &centres)?;
    let mut corners = [[Vector2::zeros(); 4]; 4];
    let mut error_px = 0.0f64;
    for s in 0..4 {
        let quad = &quads[idx[s]];
        let predicted = marker.square_corners(s).map(|m| homography::apply(&h4, &m));
        let (worst, rot) = (0..4)
            .map(|r| {
                let worst = (0..4)
                    .map(|k| (quad.corners[(k + r) % 4] - predicted[k]).norm())
                    .fold(0.0f64, f64::max);
                (worst, r)
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))?;
        // A centre-only homography predicts a corner to a third of the square's side (the
        // four centres carry the corners' error, and strong perspective bends it).
        if worst.is_nan() || worst > 0.35 * quad.area.sqrt() + 2.0 * quad.corner_error_px {
            return None;
        }
        corners[s] = std::array::from_fn(|k| quad.corners[(k + rot) % 4]);
        error_px = error_px.max(quad.corner_error_px);
    }
    let image: Vec<Vector2<f64>> = corners.iter().flatten().copied().collect();
    let (rms, _) = homography_rms(model_corners, &image)?;
    // Unrefined corners are off by up to `corner_error_px` (a cut corner, the threshold's
    // level); a moved square is off by a large fraction of the side.
    let score = rms / (error_px + 0.03 * side);
    (score <= 1.5).then_some(LayoutMatch {
        squares: idx,
        corners,
        score,
    })
}

/// Corner model error under blur, in units of σ²/side (σ: the edge spread).
const BLUR_MODEL_ERROR: f64 = 0.5;

/// Smallest contrast `(light − dark) / light` of a square over the largest of the four (on
/// the broad sets: at least 0.96 for the marker, at most 0.35 for a grey patch over a square).
const MIN_CONTRAST_RATIO: f64 = 0.7;

/// Largest difference of a square's edge offset from the four's mean, in units of
/// 0.5 px + 0.05 side (on the broad sets: at most 0.14 for the marker, at least 0.71 for a
/// moved square and 1.7 for a disc over one).
const MAX_OFFSET_SPREAD: f64 = 0.5;

/// The verdict on four refined squares.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Verified {
    /// Corners after removing the uniform edge offset, squares and corners in marker order.
    pub corners: [[Vector2<f64>; 4]; 4],
    /// Diagonal intersections of those.
    pub centres: [Vector2<f64>; 4],
    /// RMS residual of the 16 corners from the marker homography (px).
    pub rms_px: f64,
    /// RMS corner error expected from the edge fits (px, per corner).
    pub corner_sigma_px: f64,
    /// The mean of the squares' edge offsets found in the refined edges and removed (px,
    /// positive when the squares were found too large).
    pub edge_offset_px: f64,
    /// Whether the residual is within the limits and the squares agree with each other.
    pub consistent: bool,
}

/// Acceptance limits of [`verify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct VerifyLimits {
    /// Largest residual RMS in expected corner standard deviations.
    pub sigmas: f64,
    /// Model error added in quadrature to the expected noise, as a fraction of the mean side.
    pub model_fraction: f64,
    /// Largest residual RMS as a fraction of the mean side, whatever the noise.
    pub max_fraction: f64,
}

/// Fits the marker homography and an edge offset per square to four refined squares (in marker
/// order, corners in marker order) and tests the residual against the corners' noise.
pub(crate) fn verify(
    marker: &MarkerModel,
    squares: &[RefinedSquare; 4],
    limits: VerifyLimits,
) -> Option<Verified> {
    let model = marker_corners(marker);
    let raw: Vec<Vector2<f64>> = squares.iter().flat_map(|s| s.corners).collect();
    let growth: Vec<Vector2<f64>> = squares
        .iter()
        .flat_map(|s| (0..4).map(|k| s.corner_growth(k)))
        .collect();
    // One offset per square: the offset a nonlinear response gives depends on the light level
    // (a saturating highlight, a gradient across the board), so squares differ a little.
    let mut offsets = [0.0f64; 4];
    let mut corners = raw.clone();
    let mut h = homography::fit(&model, &corners)?;
    for _ in 0..6 {
        // With the homography fixed, each square's offset is a linear least-squares fit:
        // min Σ |H(mᵢ) − (rawᵢ + b gᵢ)|² over its four corners.
        let mut largest_step = 0.0f64;
        for (s, offset) in offsets.iter_mut().enumerate() {
            let (mut num, mut den) = (0.0, 0.0);
            for i in 4 * s..4 * s + 4 {
                num += (homography::apply(&h, &model[i]) - corners[i]).dot(&growth[i]);
                den += growth[i].norm_squared();
            }
            let step = num / den.max(1e-12);
            *offset += step;
            largest_step = largest_step.max(step.abs());
        }
        corners = raw
            .iter()
            .zip(&growth)
            .enumerate()
            .map(|(i, (c, g))| c + g * offsets[i / 4])
            .collect();
        h = homography::fit(&model, &corners)?;
        if largest_step < 1e-4 {
            break;
        }
    }
    let ss: f64 = model
        .iter()
        .zip(&corners)
        .map(|(m, c)| (homography::apply(&h, m) - c).norm_squared())
        .sum();
    let rms_px = (ss / 16.0).sqrt();
    let variance: f64 = squares
        .iter()
        .flat_map(|s| (0..4).map(|k| s.corner_variance(k)))
        .sum::<f64>()
        / 16.0;
    let corner_sigma_px = variance.sqrt();
    let side = squares
        .iter()
        .map(|s| super::candidates::polygon_area(&s.corners).sqrt())
        .sum::<f64>()
        / 4.0;
    // 32 coordinates, 12 parameters: the residual keeps 20/32 of the variance. Beyond the
    // noise, a model error: a fraction of the side, and what a blur does near the corners,
    // where it couples adjacent edges over about σ²/side (the edge points stop short of the
    // corners, but not by much on small squares).
    let blur = squares.iter().map(|s| s.blur_px).sum::<f64>() / 4.0;
    let expected = ((20.0 / 32.0) * variance
        + (limits.model_fraction * side).powi(2)
        + (BLUR_MODEL_ERROR * blur * blur / side).powi(2))
    .sqrt();
    let mut out_corners = [[Vector2::zeros(); 4]; 4];
    let mut centres = [Vector2::zeros(); 4];
    for s in 0..4 {
        out_corners[s] = std::array::from_fn(|k| corners[4 * s + k]);
        centres[s] = diagonal_intersection(&out_corners[s])?;
    }
    // The squares are one ink on one board: their contrasts agree, and so do their edge
    // offsets (one blur, one response); a grey patch the size of a square, a disc, a square
    // of another size does not.
    let contrasts = squares.iter().map(RefinedSquare::contrast);
    let (lo, hi) = contrasts.fold((f64::INFINITY, 0.0f64), |(l, h), c| (l.min(c), h.max(c)));
    let mean_offset = offsets.iter().sum::<f64>() / 4.0;
    let offsets_agree = offsets.iter().zip(squares).all(|(b, s)| {
        let side = super::candidates::polygon_area(&s.corners).sqrt();
        (b - mean_offset).abs() <= MAX_OFFSET_SPREAD * (0.5 + 0.05 * side)
    });
    let consistent = rms_px.is_finite()
        && rms_px <= limits.sigmas * expected
        && rms_px <= limits.max_fraction * side
        && lo >= MIN_CONTRAST_RATIO * hi
        && offsets_agree;
    Some(Verified {
        corners: out_corners,
        centres,
        rms_px,
        corner_sigma_px,
        edge_offset_px: -offsets.iter().sum::<f64>() / 4.0,
        consistent,
    })
}
