//! The marker detector: four dark squares on a light board, found, ordered and located to a
//! fraction of a pixel.
//!
//! 1. Candidates ([`super::candidates`]): Otsu's threshold, then a local-mean threshold (for
//!    uneven light), on box-downsampled copies of large images first (1/4, 1/2 scale: cheap,
//!    and enough for squares above about 16 px), then at full resolution (squares down to
//!    [`DetectorConfig::min_square_side_px`]) around the dark regions too small for the half
//!    scale, if it saw at least four; convex quadrilateral outlines not touching the border of
//!    the searched image.
//! 2. Layout ([`super::layout`]): sets of four whose 16 corners agree with one plane homography
//!    of the marker, within the corners' own error; this rejects clutter, a missing or moved
//!    square, a blank board.
//! 3. Refinement ([`super::edges`]), always on the full image: each square's corners from its
//!    edges, with the blur measured and modelled; then the layout test again, now against the
//!    noise of the refined corners, with each square's edge offset (what a nonlinear camera
//!    response leaves under blur) measured and removed, and the four squares' contrasts and
//!    offsets required to agree; the projected centres are the intersections of the diagonals.
//!
//! [`detect`] searches the whole frame; [`super::MarkerTracker`] looks where the previous
//! detection says first.

use std::borrow::Cow;

use image::GrayImage;
use nalgebra::Vector2;

use super::candidates::{self, Candidates, binarize_local, binarize_otsu, downsample2};
use super::edges::{RefinedSquare, polish_square, refine_square};
use super::layout::{self, VerifyLimits};
use super::marker::MarkerModel;

/// Detector settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Smallest side of a square the detector locates, in pixels; dark square-like regions
    /// below it are reported as too small (default: 5).
    pub min_square_side_px: f64,
    /// At most this many candidate squares (the largest) enter the layout search (default: 30).
    pub max_candidates: usize,
    /// Largest RMS residual of the refined corners from the marker homography, in standard
    /// deviations of the corner error expected from the edge fits (default: 5).
    pub max_layout_sigmas: f64,
    /// Largest RMS residual of the refined corners from the marker homography as a fraction of
    /// the mean square side, whatever the edge fits say: a disc or a blot is no square, and its
    /// scattered edges must not pass for noise (default: 0.06).
    pub max_layout_rms_fraction: f64,
    /// Model error allowed for beyond the corners' noise (a print's flatness, lens distortion),
    /// as a fraction of the mean square side, added in quadrature (default: 0.004).
    pub layout_model_fraction: f64,
    /// Most passes of edge refinement; passes stop earlier once the corners move less than
    /// 0.005 px (default: 10).
    pub refine_passes: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            min_square_side_px: 5.0,
            max_candidates: 30,
            max_layout_sigmas: 5.0,
            max_layout_rms_fraction: 0.06,
            layout_model_fraction: 0.004,
            refine_passes: 10,
        }
    }
}

/// A detected marker.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerDetection {
    /// Projected square centres (px), in the marker's order: top-left, top-right, bottom-right,
    /// bottom-left.
    pub points: [Vector2<f64>; 4],
    /// Each square's corners (px), squares in the marker's order, corners top-left, top-right,
    /// bottom-right, bottom-left.
    pub corners: [[Vector2<f64>; 4]; 4],
    /// RMS distance (px) of the 16 corners from the marker-plane homography fitted to them.
    pub layout_rms_px: f64,
    /// RMS error (px) of a corner expected from the scatter of its edges' points.
    pub corner_sigma_px: f64,
    /// The uniform edge offset (px) found and removed: positive when the squares' edges were
    /// found outside the marker's geometry, as a camera response with gamma > 1 does under blur.
    pub edge_offset_px: f64,
    /// Edge spread (px): the standard deviation of a Gaussian blur, pixel area included.
    pub blur_px: f64,
}

impl MarkerDetection {
    /// All 16 corners, square by square.
    pub fn all_corners(&self) -> impl Iterator<Item = &Vector2<f64>> {
        self.corners.iter().flatten()
    }
}

/// Why no marker was reported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NotFound {
    /// The image is too small to hold a marker.
    #[error("image of {width}x{height} pixels is too small")]
    ImageTooSmall {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// The image has no contrast at all.
    #[error("image has no contrast (all pixels within {range} grey levels)")]
    NoContrast {
        /// Max minus min grey level.
        range: u8,
    },
    /// No dark square-like region at all.
    #[error("no dark squares in the image")]
    NoSquares,
    /// Square-like regions form the marker's layout, but some are below the smallest side the
    /// detector locates.
    #[error(
        "marker layout seen, but {too_small} of its squares are too small to locate (largest side {side_px:.1} px, {min_side_px} px needed)"
    )]
    TooSmall {
        /// Squares of that layout large enough.
        found: usize,
        /// Squares of that layout below the smallest side.
        too_small: usize,
        /// The largest shortest side among those (px).
        side_px: f64,
        /// [`DetectorConfig::min_square_side_px`].
        min_side_px: f64,
    },
    /// Fewer than four squares are fully inside the image.
    #[error("{found} square(s) fully visible, 4 needed{}", if *at_border > 0 { format!(" ({at_border} cut by the image border)") } else { String::new() })]
    TooFewSquares {
        /// Squares seen whole.
        found: usize,
        /// Square-like regions cut by the image border.
        at_border: usize,
    },
    /// Square-like regions were found, but no four of them form the marker.
    #[error("{candidates} square-like regions, but no four of them form the marker layout")]
    NoConsistentLayout {
        /// Candidates examined.
        candidates: usize,
    },
    /// The layout matched, but a square's edges could not be located.
    #[error("square {square} of the marker: its edges could not be located precisely")]
    RefinementFailed {
        /// Which square (1..4).
        square: usize,
    },
}

/// A rectangle of the frame, in whole pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Region {
    /// The whole of an image.
    pub fn whole(img: &GrayImage) -> Self {
        Self {
            x: 0,
            y: 0,
            width: img.width(),
            height: img.height(),
        }
    }

    /// The pixels within `[x0, x1) x [y0, y1)` of an image of `width` x `height`, clipped to it.
    pub fn clipped(x0: f64, y0: f64, x1: f64, y1: f64, width: u32, height: u32) -> Self {
        let clip = |v: f64, hi: u32| {
            if v.is_nan() {
                0
            } else {
                v.clamp(0.0, f64::from(hi)) as u32
            }
        };
        let (x0, x1) = (clip(x0.floor(), width), clip(x1.ceil(), width));
        let (y0, y1) = (clip(y0.floor(), height), clip(y1.ceil(), height));
        Self {
            x: x0,
            y: y0,
            width: x1.saturating_sub(x0),
            height: y1.saturating_sub(y0),
        }
    }

    /// Number of pixels.
    pub fn area(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }
}

/// Finds the marker in a grey image. Never panics, whatever the image.
pub fn detect(
    img: &GrayImage,
    marker: &MarkerModel,
    config: &DetectorConfig,
) -> Result<MarkerDetection, NotFound> {
    check_image(img)?;
    search(img, Region::whole(img), marker, config, None)
}

fn check_image(img: &GrayImage) -> Result<(), NotFound> {
    let (width, height) = img.dimensions();
    if width < 16 || height < 16 {
        return Err(NotFound::ImageTooSmall { width, height });
    }
    let (lo, hi) = img
        .iter()
        .fold((255u8, 0u8), |(l, h), &p| (l.min(p), h.max(p)));
    if hi - lo < 16 {
        return Err(NotFound::NoContrast { range: hi - lo });
    }
    Ok(())
}

/// How far each failure got, to report the most informative one.
fn rank(e: &NotFound) -> (u8, usize) {
    match e {
        NotFound::NoSquares => (0, 0),
        NotFound::TooFewSquares { found, at_border } => (1, found + at_border),
        NotFound::NoConsistentLayout { candidates } => (2, *candidates),
        // A layout seen, with squares too small to locate.
        NotFound::TooSmall { .. } => (3, 0),
        _ => (4, 0),
    }
}

/// The scales (full-resolution pixels per searched pixel) to search, coarsest first. With
/// `expected_side_px` (a tracked marker), the coarsest where the squares keep 10 px of side.
fn scales(width: u32, height: u32, expected_side_px: Option<f64>) -> Vec<u32> {
    let (short, long) = (width.min(height), width.max(height));
    let coarsest = match expected_side_px {
        Some(side) => {
            if side >= 40.0 && short >= 64 {
                4
            } else if side >= 20.0 && short >= 32 {
                2
            } else {
                1
            }
        }
        None => {
            if short >= 960 || (short >= 480 && long >= 1280) {
                4
            } else if short >= 240 {
                2
            } else {
                1
            }
        }
    };
    [4, 2, 1].into_iter().filter(|&s| s <= coarsest).collect()
}

/// Searches `region` of `img` (candidates in the region, refinement on the whole image).
pub(crate) fn search(
    img: &GrayImage,
    region: Region,
    marker: &MarkerModel,
    config: &DetectorConfig,
    expected_side_px: Option<f64>,
) -> Result<MarkerDetection, NotFound> {
    let region = Region::clipped(
        f64::from(region.x),
        f64::from(region.y),
        f64::from(region.x) + f64::from(region.width),
        f64::from(region.y) + f64::from(region.height),
        img.width(),
        img.height(),
    );
    if region.width < 16 || region.height < 16 {
        return Err(NotFound::ImageTooSmall {
            width: region.width,
            height: region.height,
        });
    }
    let crop: Cow<'_, GrayImage> = if region == Region::whole(img) {
        Cow::Borrowed(img)
    } else {
        Cow::Owned(
            image::imageops::crop_imm(img, region.x, region.y, region.width, region.height)
                .to_image(),
        )
    };
    let origin = Vector2::new(f64::from(region.x), f64::from(region.y));
    let mut failure = NotFound::NoSquares;
    let mut level: Cow<'_, GrayImage> = crop;
    let mut level_scale = 1u32;
    let wanted = scales(region.width, region.height, expected_side_px);
    // Build the pyramid down to the coarsest wanted scale, then search from there up.
    let mut pyramid: Vec<(u32, Cow<'_, GrayImage>)> = Vec::with_capacity(3);
    while let Some(&coarsest) = wanted.first() {
        if level_scale >= coarsest {
            break;
        }
        let Some(next) = downsample2(&level) else {
            break;
        };
        pyramid.push((level_scale, level));
        level = Cow::Owned(next);
        level_scale *= 2;
    }
    pyramid.push((level_scale, level));
    pyramid.reverse();
    // What the last coarse scale saw of squares too small for it: how many, and where.
    let mut small: Option<(usize, [f64; 4])> = None;
    for (scale, image) in &pyramid {
        if !wanted.contains(scale) {
            continue;
        }
        // Full resolution after a coarser scale: only around what that scale saw too small
        // (a blank frame or big squares gain nothing from it, and it costs 10 times as much).
        let (image, origin) = match (*scale, small) {
            (1, Some((count, _))) if count < 4 => break,
            (1, Some((_, [x0, y0, x1, y1]))) => {
                let margin = 16.0;
                let sub = Region::clipped(
                    x0 - margin - origin.x,
                    y0 - margin - origin.y,
                    x1 + margin + 1.0 - origin.x,
                    y1 + margin + 1.0 - origin.y,
                    image.width(),
                    image.height(),
                );
                if sub.width < 16 || sub.height < 16 {
                    break;
                }
                let cropped =
                    image::imageops::crop_imm(image.as_ref(), sub.x, sub.y, sub.width, sub.height)
                        .to_image();
                let at = origin + Vector2::new(f64::from(sub.x), f64::from(sub.y));
                (Cow::Owned(cropped), at)
            }
            _ => (Cow::Borrowed(image.as_ref()), origin),
        };
        if *scale > 1 {
            small = Some((
                0,
                [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ],
            ));
        }
        for binarize in [binarize_otsu as fn(&GrayImage) -> GrayImage, binarize_local] {
            let found = candidates::find_quads(
                &binarize(&image),
                f64::from(*scale),
                origin,
                config.min_square_side_px,
            );
            if let Some((count, bbox)) = small.as_mut().filter(|_| *scale > 1) {
                let quads = found
                    .quads
                    .iter()
                    .filter(|q| q.shortest_side < 24.0)
                    .map(|q| {
                        let (lo, hi) = q.corners.iter().fold(
                            (
                                Vector2::repeat(f64::INFINITY),
                                Vector2::repeat(f64::NEG_INFINITY),
                            ),
                            |(lo, hi), c| (lo.inf(c), hi.sup(c)),
                        );
                        [lo.x, lo.y, hi.x, hi.y]
                    });
                let mut seen = 0;
                for r in found.small_regions.iter().copied().chain(quads) {
                    seen += 1;
                    *bbox = [
                        bbox[0].min(r[0]),
                        bbox[1].min(r[1]),
                        bbox[2].max(r[2]),
                        bbox[3].max(r[3]),
                    ];
                }
                // The two thresholds see the same squares: the larger count, not the sum.
                *count = (*count).max(seen);
            }
            match attempt(img, marker, config, found) {
                Ok(detection) => return Ok(detection),
                // Keep the failure that got furthest; on a tie, the later (finer) one.
                Err(e) => {
                    if rank(&e) >= rank(&failure) {
                        failure = e;
                    }
                }
            }
        }
    }
    Err(failure)
}

/// [`NotFound::TooSmall`] when some of `small` and `quads` form the marker's layout.
fn too_small(
    marker: &MarkerModel,
    config: &DetectorConfig,
    quads: &[candidates::Quad],
    small: &[candidates::Quad],
) -> Option<NotFound> {
    if small.is_empty() || quads.len() + small.len() < 4 {
        return None;
    }
    let mut all: Vec<candidates::Quad> = quads.iter().chain(small).cloned().collect();
    all.sort_by(|a, b| b.area.total_cmp(&a.area));
    all.truncate(config.max_candidates);
    let best = layout::search(marker, &all, 1).into_iter().next()?;
    let sides = best.squares.map(|i| all[i].shortest_side);
    let below = sides.iter().filter(|&&s| s < config.min_square_side_px);
    let count = below.clone().count();
    (count > 0).then(|| NotFound::TooSmall {
        found: 4 - count,
        too_small: count,
        side_px: below.fold(0.0, |a: f64, &b| a.max(b)),
        min_side_px: config.min_square_side_px,
    })
}

fn attempt(
    img: &GrayImage,
    marker: &MarkerModel,
    config: &DetectorConfig,
    mut found: Candidates,
) -> Result<MarkerDetection, NotFound> {
    let quads = &mut found.quads;
    quads.sort_by(|a, b| b.area.total_cmp(&a.area));
    quads.truncate(config.max_candidates);
    let matches = if quads.len() >= 4 {
        layout::search(marker, quads, 4)
    } else {
        Vec::new()
    };
    if matches.is_empty() {
        // Too small only where squares below the size limit would complete the layout.
        if let Some(e) = too_small(marker, config, quads, &found.too_small) {
            return Err(e);
        }
        return Err(if quads.len() >= 4 {
            NotFound::NoConsistentLayout {
                candidates: quads.len(),
            }
        } else if quads.is_empty() && found.at_border == 0 {
            NotFound::NoSquares
        } else {
            NotFound::TooFewSquares {
                found: quads.len(),
                at_border: found.at_border,
            }
        });
    }
    let mut failure = NotFound::NoConsistentLayout {
        candidates: quads.len(),
    };
    for m in &matches {
        let mut refined: Vec<RefinedSquare> = Vec::with_capacity(4);
        for (s, corners) in m.corners.iter().enumerate() {
            let error = quads[m.squares[s]].corner_error_px;
            match refine_square(img, corners, error, config.refine_passes) {
                Some(r) => refined.push(r),
                None => {
                    failure = NotFound::RefinementFailed { square: s + 1 };
                    break;
                }
            }
        }
        let Ok(refined) = <[RefinedSquare; 4]>::try_from(refined) else {
            continue;
        };
        if let Some(found) = verified(marker, config, &refined) {
            return Ok(found);
        }
    }
    Err(failure)
}

/// The detection from four refined squares, if they pass the layout test.
fn verified(
    marker: &MarkerModel,
    config: &DetectorConfig,
    refined: &[RefinedSquare; 4],
) -> Option<MarkerDetection> {
    let limits = VerifyLimits {
        sigmas: config.max_layout_sigmas,
        model_fraction: config.layout_model_fraction,
        max_fraction: config.max_layout_rms_fraction,
    };
    let v = layout::verify(marker, refined, limits)?;
    v.consistent.then(|| MarkerDetection {
        points: v.centres,
        corners: v.corners,
        layout_rms_px: v.rms_px,
        corner_sigma_px: v.corner_sigma_px,
        edge_offset_px: v.edge_offset_px,
        blur_px: refined.iter().map(|r| r.blur_px).sum::<f64>() / 4.0,
    })
}

/// Refines squares whose corners are predicted (marker order, corners in marker order), as a
/// tracker does from the last frame, without a candidate search: from a prediction within a
/// few pixels, the refinement reaches the fixed point a whole-frame detection reaches.
pub(crate) fn refine_prediction(
    img: &GrayImage,
    marker: &MarkerModel,
    config: &DetectorConfig,
    corners: &[[Vector2<f64>; 4]; 4],
    blur_px: f64,
) -> Option<MarkerDetection> {
    let mut refined = Vec::with_capacity(4);
    for c in corners {
        refined.push(polish_square(img, c, blur_px, config.refine_passes)?);
    }
    verified(
        marker,
        config,
        &<[RefinedSquare; 4]>::try_from(refined).ok()?,
    )
}
