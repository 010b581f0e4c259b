//! The marker detector: four dark squares on a light board, found, ordered and located to a
//! fraction of a pixel.
//!
//! 1. Threshold (Otsu; then a local-mean threshold if that finds nothing, for uneven light) and
//!    trace the borders of dark regions (imageproc's Suzuki-Abe contours), on box-downsampled
//!    copies of large images (1/4, then 1/2 scale).
//! 2. Keep convex four-sided outlines (Douglas-Peucker) that do not touch the image border.
//! 3. Among sets of four, keep those whose 16 corners agree with one plane homography of the
//!    marker layout (sizes, spacing, order); this rejects clutter, a missing square, a blank board.
//! 4. Refine each square's corners from its edges (see [`super::edges`]) and take the projected
//!    centre as the intersection of the diagonals.

use image::GrayImage;
use imageproc::contours::{BorderType, find_contours};
use imageproc::geometry::{approximate_polygon_dp, arc_length, contour_area};
use nalgebra::Vector2;

use super::edges::{diagonal_intersection, refine_square};
use super::homography;
use super::marker::MarkerModel;

/// Detector settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Smallest area of a square's outline, in full-resolution pixels² (default: 64).
    pub min_square_area_px: f64,
    /// At most this many candidate squares (the largest) enter the layout search (default: 24).
    pub max_candidates: usize,
    /// Largest RMS distance (px) of the refined corners from the best-fitting marker homography,
    /// as a fraction of the mean square side in pixels; at least 0.6 px (default: 0.03).
    pub max_layout_rms_fraction: f64,
    /// Passes of edge refinement (default: 2).
    pub refine_iterations: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            min_square_area_px: 64.0,
            max_candidates: 24,
            max_layout_rms_fraction: 0.03,
            refine_iterations: 2,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn otsu_level_matches_imageproc() {
        let mut s = 7u64;
        for case in 0..20 {
            let (a, b) = (20 + case * 5, 200 - case * 3);
            let img = GrayImage::from_fn(97, 61, |x, y| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let noise = ((s >> 60) as i32) - 8;
                let base = if (x / 9 + y / 7) % 3 == 0 { a } else { b };
                image::Luma([(base + noise).clamp(0, 255) as u8])
            });
            assert_eq!(
                otsu_level(&img),
                imageproc::contrast::otsu_level(&img),
                "case {case}"
            );
        }
    }
}

#[derive(Debug, Clone)]
struct Quad {
    corners: [Vector2<f64>; 4],
    centre: Vector2<f64>,
    area: f64,
}

/// Sorts four points into top-left, top-right, bottom-right, bottom-left by their angle about
/// their mean (image y down): valid while the roll is within ±45°.
fn order_by_angle(points: [Vector2<f64>; 4]) -> [Vector2<f64>; 4] {
    let mean = points.iter().sum::<Vector2<f64>>() / 4.0;
    let mut p = points;
    p.sort_by(|a, b| {
        (a.y - mean.y)
            .atan2(a.x - mean.x)
            .total_cmp(&(b.y - mean.y).atan2(b.x - mean.x))
    });
    p
}

fn is_convex(p: &[Vector2<f64>; 4]) -> bool {
    let mut sign = 0.0;
    for k in 0..4 {
        let (a, b, c) = (p[k], p[(k + 1) % 4], p[(k + 2) % 4]);
        let cross = (b - a).x * (c - b).y - (b - a).y * (c - b).x;
        if cross.abs() < 1e-9 || (sign != 0.0 && cross.signum() != sign) {
            return false;
        }
        sign = cross.signum();
    }
    true
}

fn downsample2(img: &GrayImage) -> GrayImage {
    let (w, h) = (img.width() / 2, img.height() / 2);
    let raw = img.as_raw();
    let stride = img.width() as usize;
    let mut out = vec![0u8; (w * h) as usize];
    for y in 0..h as usize {
        let (r0, r1) = (&raw[2 * y * stride..], &raw[(2 * y + 1) * stride..]);
        for x in 0..w as usize {
            let s = u16::from(r0[2 * x])
                + u16::from(r0[2 * x + 1])
                + u16::from(r1[2 * x])
                + u16::from(r1[2 * x + 1]);
            out[y * w as usize + x] = ((s + 2) / 4) as u8;
        }
    }
    GrayImage::from_raw(w, h, out).expect("buffer has w*h bytes")
}

/// Otsu's threshold: the level that maximizes the between-class variance of the histogram.
/// (imageproc's `otsu_level` gives the same level but builds its histogram pixel by pixel
/// through a generic accessor, at about 0.5 ms for 640x360; this loop takes a tenth of that.)
fn otsu_level(img: &GrayImage) -> u8 {
    let mut hist = [0u64; 256];
    for &p in img.as_raw() {
        hist[p as usize] += 1;
    }
    let total: u64 = hist.iter().sum();
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &n)| i as f64 * n as f64)
        .sum();
    let (mut weight_below, mut sum_below) = (0u64, 0.0);
    let (mut best, mut best_level) = (-1.0, 0u8);
    for (level, &n) in hist.iter().enumerate() {
        weight_below += n;
        sum_below += level as f64 * n as f64;
        let weight_above = total - weight_below;
        if weight_below == 0 || weight_above == 0 {
            continue;
        }
        let mean_below = sum_below / weight_below as f64;
        let mean_above = (sum_all - sum_below) / weight_above as f64;
        let between = weight_below as f64 * weight_above as f64 * (mean_below - mean_above).powi(2);
        if between > best {
            (best, best_level) = (between, level as u8);
        }
    }
    best_level
}

/// Dark = 255 (the contour tracer's foreground).
fn binarize_otsu(img: &GrayImage) -> GrayImage {
    // Pixels at or below Otsu's level are dark. The level can be 0 on flat-shaded renders with
    // few grey levels, and the split is still right (black squares are exactly 0).
    let level = otsu_level(img);
    let mut out = img.clone();
    out.iter_mut()
        .for_each(|p| *p = if *p <= level { 255 } else { 0 });
    out
}

fn binarize_local(img: &GrayImage) -> GrayImage {
    let radius = (img.width().max(img.height()) / 8).max(2);
    let mut out = imageproc::contrast::adaptive_threshold(img, radius, 12);
    // adaptive_threshold marks bright pixels 255: invert so dark regions are the foreground.
    out.iter_mut().for_each(|p| *p = 255 - *p);
    out
}

/// Douglas-Peucker keeps a closed contour's start point as a vertex, even mid-edge, and small
/// blurred squares come out with a corner cut: remove vertices closer than `epsilon` to the
/// chord between their neighbours, and then, down to four, those closer than `3 epsilon`.
fn drop_collinear(
    mut poly: Vec<imageproc::point::Point<i32>>,
    epsilon: f64,
) -> Vec<imageproc::point::Point<i32>> {
    while poly.len() > 3 {
        let n = poly.len();
        let deviation = |k: usize| {
            let (a, b, c) = (poly[(k + n - 1) % n], poly[k], poly[(k + 1) % n]);
            let (ax, ay, bx, by, cx, cy) = (
                a.x as f64, a.y as f64, b.x as f64, b.y as f64, c.x as f64, c.y as f64,
            );
            let chord = ((cx - ax).powi(2) + (cy - ay).powi(2)).sqrt().max(1e-9);
            ((cx - ax) * (ay - by) - (ax - bx) * (cy - ay)).abs() / chord
        };
        let Some((k, d)) = (0..n)
            .map(|k| (k, deviation(k)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            break;
        };
        if d >= epsilon && (poly.len() <= 4 || d >= 3.0 * epsilon) {
            break;
        }
        poly.remove(k);
    }
    poly
}

/// Square-like dark outlines in `binary` (coordinates scaled by `scale` to full resolution).
fn candidates(binary: &GrayImage, scale: f64, min_area: f64) -> (Vec<Quad>, usize) {
    let (w, h) = (binary.width() as i32, binary.height() as i32);
    let mut quads = Vec::new();
    let mut at_border = 0;
    for contour in find_contours::<i32>(binary) {
        if contour.border_type != BorderType::Outer || contour.points.len() < 8 {
            continue;
        }
        let area = contour_area(&contour.points) * scale * scale;
        if area < min_area {
            continue;
        }
        let perimeter = arc_length(&contour.points, true);
        let epsilon = 0.04 * perimeter;
        let poly = drop_collinear(
            approximate_polygon_dp(&contour.points, epsilon, true),
            epsilon,
        );
        if poly.len() != 4 {
            continue;
        }
        // Pixel (i, j) of the coarse image covers full-resolution pixels 2i, 2i+1: its centre is
        // at 2i + 0.5.
        let to_full = |x: i32, y: i32| {
            Vector2::new(
                (f64::from(x) + 0.5) * scale - 0.5,
                (f64::from(y) + 0.5) * scale - 0.5,
            )
        };
        let corners = order_by_angle([0, 1, 2, 3].map(|k| to_full(poly[k].x, poly[k].y)));
        if !is_convex(&corners) {
            continue;
        }
        let sides: Vec<f64> = (0..4)
            .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
            .collect();
        let (lo, hi) = sides.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &s| {
            (lo.min(s), hi.max(s))
        });
        let poly_area = contour_area(&poly) * scale * scale;
        if hi > 6.0 * lo || !(0.6..1.6).contains(&(area / poly_area.max(1e-9))) {
            continue;
        }
        let touches = contour
            .points
            .iter()
            .any(|p| p.x <= 0 || p.y <= 0 || p.x >= w - 1 || p.y >= h - 1);
        if touches {
            at_border += 1;
            continue;
        }
        let Some(centre) = diagonal_intersection(&corners) else {
            continue;
        };
        quads.push(Quad {
            corners,
            centre,
            area,
        });
    }
    (quads, at_border)
}

/// RMS distance of the 16 corners of `set` (squares in marker order) from the homography fitted
/// to them, or `None` when no homography fits.
fn layout_rms(marker: &MarkerModel, corners: &[[Vector2<f64>; 4]; 4]) -> Option<f64> {
    let model: Vec<Vector2<f64>> = (0..4).flat_map(|i| marker.square_corners(i)).collect();
    let image: Vec<Vector2<f64>> = corners.iter().flatten().copied().collect();
    let h = homography::fit(&model, &image)?;
    let ss: f64 = model
        .iter()
        .zip(&image)
        .map(|(m, p)| (homography::apply(&h, m) - p).norm_squared())
        .sum();
    Some((ss / 16.0).sqrt())
}

/// The best set of four candidates forming the marker, squares in marker order.
fn find_layout(marker: &MarkerModel, quads: &[Quad]) -> Option<[usize; 4]> {
    let n = quads.len();
    let ratio = marker.spacing_ratio();
    let model_centres = marker.centres;
    let mut best: Option<(f64, [usize; 4])> = None;
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    let set = [a, b, c, d];
                    let areas = set.map(|i| quads[i].area);
                    let (lo, hi) = areas
                        .iter()
                        .fold((f64::INFINITY, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
                    if hi > 8.0 * lo {
                        continue;
                    }
                    // Order the four squares as the marker's by the angle of their centres.
                    let ordered = order_by_angle(set.map(|i| quads[i].centre));
                    let idx = ordered
                        .map(|p| set[set.iter().position(|&i| quads[i].centre == p).unwrap_or(0)]);
                    let centres = idx.map(|i| quads[i].centre);
                    if !is_convex(&centres) {
                        continue;
                    }
                    let side = (areas.iter().sum::<f64>() / 4.0).sqrt();
                    let spacing = (0..4)
                        .flat_map(|i| (i + 1..4).map(move |j| (i, j)))
                        .map(|(i, j)| (centres[i] - centres[j]).norm())
                        .fold(f64::INFINITY, f64::min);
                    if !(ratio / 4.0..ratio * 4.0).contains(&(spacing / side)) {
                        continue;
                    }
                    // Cheap check first: the homography of the four centres must predict the corners.
                    let Some(h) = homography::fit(&model_centres, &centres) else {
                        continue;
                    };
                    let predicted_err = (0..4)
                        .flat_map(|s| {
                            let model = marker.square_corners(s);
                            let image = quads[idx[s]].corners;
                            (0..4)
                                .map(move |k| (homography::apply(&h, &model[k]) - image[k]).norm())
                        })
                        .fold(0.0, f64::max);
                    if predicted_err > (0.35 * side).max(3.0) {
                        continue;
                    }
                    let corners = idx.map(|i| quads[i].corners);
                    let Some(rms) = layout_rms(marker, &corners) else {
                        continue;
                    };
                    let score = rms / side;
                    if best.is_none_or(|(s, _)| score < s) {
                        best = Some((score, idx));
                    }
                }
            }
        }
    }
    best.map(|(_, idx)| idx)
}

/// Finds the marker in a grey image. Never panics, whatever the image.
pub fn detect(
    img: &GrayImage,
    marker: &MarkerModel,
    config: &DetectorConfig,
) -> Result<MarkerDetection, NotFound> {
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
    // Candidates are searched on box-downsampled copies, coarsest first (cheap, and enough for
    // squares above about 24 px); refinement always runs on the full image.
    let half = if width.min(height) >= 240 {
        Some(downsample2(img))
    } else {
        None
    };
    let quarter = match &half {
        Some(h) if width.min(height) >= 960 || (width.min(height) >= 480 && width >= 1280) => {
            Some(downsample2(h))
        }
        _ => None,
    };
    let mut pyramid: Vec<(&GrayImage, f64)> = Vec::with_capacity(3);
    if let Some(q) = &quarter {
        pyramid.push((q, 4.0));
    }
    match &half {
        Some(h) => pyramid.push((h, 2.0)),
        None => pyramid.push((img, 1.0)),
    }
    let mut failure = NotFound::NoSquares;
    for binarize in [binarize_otsu as fn(&GrayImage) -> GrayImage, binarize_local] {
        for &(coarse, scale) in &pyramid {
            let (mut quads, at_border) =
                candidates(&binarize(coarse), scale, config.min_square_area_px);
            quads.sort_by(|a, b| b.area.total_cmp(&a.area));
            quads.truncate(config.max_candidates);
            let attempt = if quads.len() < 4 {
                if quads.is_empty() && at_border == 0 {
                    Err(NotFound::NoSquares)
                } else {
                    Err(NotFound::TooFewSquares {
                        found: quads.len(),
                        at_border,
                    })
                }
            } else {
                match find_layout(marker, &quads) {
                    None => Err(NotFound::NoConsistentLayout {
                        candidates: quads.len(),
                    }),
                    Some(idx) => refine(img, marker, config, idx.map(|i| &quads[i])),
                }
            };
            match attempt {
                Ok(found) => return Ok(found),
                // Keep the most informative failure: the one that got furthest, at the finest scale.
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

fn rank(e: &NotFound) -> u8 {
    match e {
        NotFound::NoSquares => 0,
        NotFound::TooFewSquares { .. } => 1,
        NotFound::NoConsistentLayout { .. } => 2,
        _ => 3,
    }
}

fn refine(
    img: &GrayImage,
    marker: &MarkerModel,
    config: &DetectorConfig,
    squares: [&Quad; 4],
) -> Result<MarkerDetection, NotFound> {
    let mut corners = [[Vector2::zeros(); 4]; 4];
    let mut points = [Vector2::zeros(); 4];
    for (s, quad) in squares.iter().enumerate() {
        let refined = refine_square(img, &quad.corners, config.refine_iterations)
            .ok_or(NotFound::RefinementFailed { square: s + 1 })?;
        points[s] =
            diagonal_intersection(&refined).ok_or(NotFound::RefinementFailed { square: s + 1 })?;
        corners[s] = refined;
    }
    let rms = layout_rms(marker, &corners).ok_or(NotFound::NoConsistentLayout { candidates: 4 })?;
    let side = squares.iter().map(|q| q.area.sqrt()).sum::<f64>() / 4.0;
    if rms.is_nan() || rms > (config.max_layout_rms_fraction * side).max(0.6) {
        return Err(NotFound::NoConsistentLayout { candidates: 4 });
    }
    Ok(MarkerDetection {
        points,
        corners,
        layout_rms_px: rms,
    })
}
