//! Square candidates: dark regions of a binary image whose outlines are convex quadrilaterals,
//! with approximate corners.
//!
//! The binary image is Otsu's split or a local-mean threshold (for uneven light), of the frame
//! or of a box-downsampled copy; borders of dark regions are traced with imageproc's Suzuki-Abe
//! contours. An outline is a quadrilateral when Douglas-Peucker reduces it to four vertices or,
//! for small and blurred squares whose corners round off, when the largest quadrilateral on its
//! convex hull covers it. Each corner is then the intersection of lines fitted to the outline's
//! sides (more robust than a vertex, which a cut corner moves along the edge).

use image::GrayImage;
use imageproc::contours::{BorderType, find_contours};
use imageproc::geometry::{approximate_polygon_dp, arc_length, contour_area, convex_hull};
use imageproc::point::Point;
use nalgebra::{Matrix2, Vector2};

use super::edges::diagonal_intersection;

/// A square candidate, in full-resolution pixels.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Quad {
    /// Corners in image-clockwise order, the first the one with the smallest angle about the
    /// centre (atan2 of y down).
    pub corners: [Vector2<f64>; 4],
    /// Intersection of the diagonals.
    pub centre: Vector2<f64>,
    /// Area of the quadrilateral (px²).
    pub area: f64,
    /// Shortest side (px).
    pub shortest_side: f64,
    /// About how far the corners may be from the true ones (px).
    pub corner_error_px: f64,
}

/// What one binary image holds.
#[derive(Debug, Default)]
pub(crate) struct Candidates {
    /// Whole square-like outlines at least the smallest size.
    pub quads: Vec<Quad>,
    /// Square-like outlines that touch the border of the searched image.
    pub at_border: usize,
    /// Square-like outlines below the smallest size (but at least 2.5 px of side), found at
    /// full resolution only.
    pub too_small: Vec<Quad>,
    /// At coarse scales, the bounding boxes (full-resolution x0, y0, x1, y1) of dark regions
    /// small enough (at most 12 pixels of this scale) that a finer scale should look at them:
    /// with the quads of fewer than 24 px of side, what decides a search at full resolution.
    pub small_regions: Vec<[f64; 4]>,
}

/// Halves an image by averaging 2x2 blocks.
pub(crate) fn downsample2(img: &GrayImage) -> Option<GrayImage> {
    let (w, h) = (img.width() as usize / 2, img.height() as usize / 2);
    let stride = img.width() as usize;
    let mut out = vec![0u8; w * h];
    if w > 0 {
        for (y, row) in out.chunks_exact_mut(w).enumerate() {
            let r0 = &img.as_raw()[2 * y * stride..2 * y * stride + 2 * w];
            let r1 = &img.as_raw()[(2 * y + 1) * stride..(2 * y + 1) * stride + 2 * w];
            for ((o, a), b) in row
                .iter_mut()
                .zip(r0.chunks_exact(2))
                .zip(r1.chunks_exact(2))
            {
                let s = u16::from(a[0]) + u16::from(a[1]) + u16::from(b[0]) + u16::from(b[1]);
                *o = ((s + 2) / 4) as u8;
            }
        }
    }
    GrayImage::from_raw(w as u32, h as u32, out)
}

/// Otsu's threshold: the level that maximizes the between-class variance of the histogram.
/// (imageproc's `otsu_level` gives the same level but builds its histogram pixel by pixel
/// through a generic accessor, at about 0.5 ms for 640x360; this loop takes a tenth of that.)
pub(crate) fn otsu_level(img: &GrayImage) -> u8 {
    // Four interleaved histograms (no store-to-load chain on runs of equal pixels), summed.
    let mut parts = [[0u32; 256]; 4];
    let raw = img.as_raw();
    for chunk in raw.chunks_exact(4) {
        for (part, &p) in parts.iter_mut().zip(chunk) {
            part[p as usize] += 1;
        }
    }
    for &p in raw.chunks_exact(4).remainder() {
        parts[0][p as usize] += 1;
    }
    let mut hist = [0u64; 256];
    for part in &parts {
        for (h, &n) in hist.iter_mut().zip(part) {
            *h += u64::from(n);
        }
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

/// Dark = 255 (the contour tracer's foreground), by Otsu's level.
pub(crate) fn binarize_otsu(img: &GrayImage) -> GrayImage {
    // Pixels at or below Otsu's level are dark. The level can be 0 on flat-shaded renders with
    // few grey levels, and the split is still right (black squares are exactly 0).
    let level = otsu_level(img);
    let out: Vec<u8> = img
        .as_raw()
        .iter()
        .map(|&p| if p <= level { 255 } else { 0 })
        .collect();
    GrayImage::from_raw(img.width(), img.height(), out).unwrap_or_default()
}

/// Dark = 255 where a pixel is more than 12 grey levels below the (integer) mean of the square window
/// of radius max(width, height) / 8 around it (an integral image; the window is clipped at the
/// image border).
pub(crate) fn binarize_local(img: &GrayImage) -> GrayImage {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let radius = (w.max(h) / 8).max(2);
    let raw = img.as_raw();
    let stride = w + 1;
    let mut integral = vec![0u32; stride * (h + 1)];
    for y in 0..h {
        let mut row = 0u32;
        for x in 0..w {
            row += u32::from(raw[y * w + x]);
            integral[(y + 1) * stride + x + 1] = integral[y * stride + x + 1] + row;
        }
    }
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(radius), (y + radius + 1).min(h));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(radius), (x + radius + 1).min(w));
            let sum = integral[y1 * stride + x1] + integral[y0 * stride + x0]
                - integral[y0 * stride + x1]
                - integral[y1 * stride + x0];
            let count = ((y1 - y0) * (x1 - x0)) as u32;
            // Dark where p < ⌊mean⌋ − 12 (as imageproc's adaptive_threshold), i.e.
            // p + 13 ≤ mean.
            if count * (u32::from(raw[y * w + x]) + 13) <= sum {
                out[y * w + x] = 255;
            }
        }
    }
    GrayImage::from_raw(img.width(), img.height(), out).unwrap_or_default()
}

/// Sorts four points into image-clockwise order by their angle about their mean (image y down),
/// from the smallest angle: for a marker within ±45° of upright, top-left, top-right,
/// bottom-right, bottom-left.
pub(crate) fn order_by_angle(points: [Vector2<f64>; 4]) -> [Vector2<f64>; 4] {
    let mean = points.iter().sum::<Vector2<f64>>() / 4.0;
    let mut p = points;
    p.sort_by(|a, b| {
        (a.y - mean.y)
            .atan2(a.x - mean.x)
            .total_cmp(&(b.y - mean.y).atan2(b.x - mean.x))
    });
    p
}

/// Whether four points in order make a strictly convex quadrilateral.
pub(crate) fn is_convex(p: &[Vector2<f64>; 4]) -> bool {
    let mut sign = 0.0;
    for k in 0..4 {
        let (a, b, c) = (p[k], p[(k + 1) % 4], p[(k + 2) % 4]);
        let cross = (b - a).x * (c - b).y - (b - a).y * (c - b).x;
        if cross.is_nan() || cross.abs() < 1e-9 || (sign != 0.0 && cross.signum() != sign) {
            return false;
        }
        sign = cross.signum();
    }
    true
}

pub(crate) fn polygon_area(p: &[Vector2<f64>]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|k| {
            let (a, b) = (p[k], p[(k + 1) % n]);
            a.x * b.y - a.y * b.x
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

/// Douglas-Peucker keeps a closed contour's start point as a vertex, even mid-edge, and small
/// blurred squares come out with a corner cut: remove vertices closer than `epsilon` to the
/// chord between their neighbours, and then, down to four, those closer than `3 epsilon`.
fn drop_collinear(mut poly: Vec<Point<i32>>, epsilon: f64) -> Vec<Point<i32>> {
    while poly.len() > 3 {
        let n = poly.len();
        let deviation = |k: usize| {
            let (a, b, c) = (poly[(k + n - 1) % n], poly[k], poly[(k + 1) % n]);
            let (ax, ay, bx, by, cx, cy) = (
                f64::from(a.x),
                f64::from(a.y),
                f64::from(b.x),
                f64::from(b.y),
                f64::from(c.x),
                f64::from(c.y),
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

fn to_f64(p: &Point<i32>) -> Vector2<f64> {
    Vector2::new(f64::from(p.x), f64::from(p.y))
}

/// The largest-area quadrilateral with vertices on a convex polygon (at most 24 vertices).
fn largest_inscribed_quad(hull: &[Point<i32>]) -> Option<[Point<i32>; 4]> {
    let n = hull.len();
    if !(4..=24).contains(&n) {
        return None;
    }
    let p: Vec<Vector2<f64>> = hull.iter().map(to_f64).collect();
    let tri = |a: usize, b: usize, c: usize| {
        ((p[b] - p[a]).x * (p[c] - p[a]).y - (p[b] - p[a]).y * (p[c] - p[a]).x).abs() / 2.0
    };
    let mut best = (0.0, [0usize; 4]);
    for i in 0..n {
        for k in i + 2..n {
            // The best third vertex on each side of the diagonal i-k, independently.
            let left = (i + 1..k)
                .map(|j| (tri(i, j, k), j))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            let right = (k + 1..n + i)
                .map(|l| l % n)
                .filter(|&l| l != i)
                .map(|l| (tri(i, k, l), l))
                .max_by(|a, b| a.0.total_cmp(&b.0));
            if let (Some((al, j)), Some((ar, l))) = (left, right)
                && al + ar > best.0
            {
                best = (al + ar, [i, j, k, l]);
            }
        }
    }
    (best.0 > 0.0).then(|| best.1.map(|i| hull[i]))
}

/// The corners of the quadrilateral whose vertices are the contour points at `idx` (ascending):
/// each side a line fitted to the middle of the contour run between two vertices, moved out to
/// where the threshold crossed (contour points are the centres of the outermost dark pixels).
fn fitted_corners(contour: &[Point<i32>], idx: [usize; 4]) -> Option<[Vector2<f64>; 4]> {
    let n = contour.len();
    let centre = idx
        .iter()
        .map(|&i| to_f64(&contour[i]))
        .sum::<Vector2<f64>>()
        / 4.0;
    let mut lines = [(Vector2::zeros(), Vector2::zeros()); 4];
    for k in 0..4 {
        let (start, end) = (idx[k], idx[(k + 1) % 4]);
        let len = (end + n - start) % n;
        let (a, b) = (to_f64(&contour[start]), to_f64(&contour[end]));
        let skip = (len as f64 * 0.15).ceil() as usize;
        let run: Vec<Vector2<f64>> = (skip..=len.saturating_sub(skip))
            .map(|j| to_f64(&contour[(start + j) % n]))
            .collect();
        let (mut point, mut dir) = ((a + b) / 2.0, (b - a).normalize());
        if run.len() >= 4 {
            let m = run.iter().sum::<Vector2<f64>>() / run.len() as f64;
            let mut cov = Matrix2::zeros();
            for p in &run {
                cov += (p - m) * (p - m).transpose();
            }
            let eig = cov.symmetric_eigen();
            let e = usize::from(eig.eigenvalues[0] <= eig.eigenvalues[1]);
            let d: Vector2<f64> = eig.eigenvectors.column(e).into_owned();
            if d.iter().all(|x| x.is_finite()) && d.norm() > 0.5 {
                (point, dir) = (m, d);
            }
        }
        let mut normal = Vector2::new(-dir.y, dir.x);
        if normal.dot(&(point - centre)) < 0.0 {
            normal = -normal;
        }
        point += normal * (0.5 * normal.x.abs().max(normal.y.abs()));
        lines[k] = (point, dir);
    }
    let mut corners = [Vector2::zeros(); 4];
    for k in 0..4 {
        let ((pa, da), (pb, db)) = (lines[(k + 3) % 4], lines[k]);
        let cross = da.x * db.y - da.y * db.x;
        if cross.abs() < 1e-6 {
            return None;
        }
        let s = ((pb - pa).x * db.y - (pb - pa).y * db.x) / cross;
        corners[k] = pa + da * s;
        // A fitted corner far from its vertex means the runs were not straight sides.
        let off = (corners[k] - to_f64(&contour[idx[k]])).norm();
        if off.is_nan() || off > 3.0 {
            return None;
        }
    }
    Some(corners)
}

/// Square-like dark outlines in `binary`, a copy of the frame at `scale` (full-resolution
/// pixels per pixel) whose pixel (0, 0) covers the frame from `origin` (full-resolution pixel
/// coordinates of its top-left corner).
pub(crate) fn find_quads(
    binary: &GrayImage,
    scale: f64,
    origin: Vector2<f64>,
    min_side_px: f64,
) -> Candidates {
    let (w, h) = (binary.width() as i32, binary.height() as i32);
    let mut out = Candidates::default();
    // Below this many pixels of side at this scale, a finer scale has to judge.
    let judge_side = if scale > 1.0 { 4.0 } else { 2.0 };
    let to_full =
        |p: Vector2<f64>| (p + Vector2::new(0.5, 0.5)) * scale - Vector2::new(0.5, 0.5) + origin;
    for contour in find_contours::<i32>(binary) {
        if contour.border_type != BorderType::Outer {
            continue;
        }
        let pts = &contour.points;
        let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for p in pts {
            (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
        }
        let (bw, bh) = (f64::from(x1 - x0), f64::from(y1 - y0));
        let touches = x0 <= 0 || y0 <= 0 || x1 >= w - 1 || y1 >= h - 1;
        if scale > 1.0 && bw.max(bh) <= 12.0 && !touches {
            let (lo, hi) = (
                to_full(Vector2::new(f64::from(x0), f64::from(y0))),
                to_full(Vector2::new(f64::from(x1), f64::from(y1))),
            );
            out.small_regions.push([lo.x, lo.y, hi.x, hi.y]);
        }
        if pts.len() < 4 || bw.min(bh) < judge_side - 1.0 {
            continue;
        }
        let perimeter = arc_length(pts, true);
        let epsilon = (0.04 * perimeter).max(0.7);
        let poly = drop_collinear(approximate_polygon_dp(pts, epsilon, true), epsilon);
        let vertices = if poly.len() == 4 {
            Some([poly[0], poly[1], poly[2], poly[3]])
        } else if (3..=10).contains(&poly.len()) {
            // Rounded corners: the largest quadrilateral on the hull, if it covers the region.
            let hull = convex_hull(pts.clone());
            let hull = if hull.len() > 24 {
                approximate_polygon_dp(&hull, 0.5, true)
            } else {
                hull
            };
            largest_inscribed_quad(&hull)
        } else {
            None
        };
        let Some(vertices) = vertices else {
            continue;
        };
        let quad_area = polygon_area(&vertices.map(|p| to_f64(&p)));
        let region_area = contour_area(pts).abs();
        // Loose: a blurred square's outline is rounded, and the vertices lie on it.
        if !(0.7..1.6).contains(&(region_area / quad_area.max(1e-9))) {
            continue;
        }
        let mut idx = vertices.map(|v| pts.iter().position(|p| *p == v).unwrap_or(0));
        idx.sort_unstable();
        if idx.windows(2).any(|w| w[0] == w[1]) {
            continue;
        }
        let level_corners =
            fitted_corners(pts, idx).unwrap_or_else(|| vertices.map(|p| to_f64(&p)));
        let corners = order_by_angle(level_corners.map(to_full));
        if !is_convex(&corners) {
            continue;
        }
        let sides = (0..4).map(|k| (corners[(k + 1) % 4] - corners[k]).norm());
        let (lo, hi) = sides.fold((f64::INFINITY, 0.0f64), |(lo, hi), s| {
            (lo.min(s), hi.max(s))
        });
        if hi.is_nan() || hi > 6.0 * lo {
            continue;
        }
        if touches {
            out.at_border += 1;
            continue;
        }
        if lo < min_side_px {
            // Only the full resolution judges a square too small; coarser scales leave it to it.
            if scale > 1.0 || lo < 2.5 {
                continue;
            }
        }
        let Some(centre) = diagonal_intersection(&corners) else {
            continue;
        };
        let quad = Quad {
            corners,
            centre,
            area: polygon_area(&corners),
            shortest_side: lo,
            corner_error_px: 0.75 * scale + 1.0,
        };
        if lo < min_side_px {
            out.too_small.push(quad);
        } else {
            out.quads.push(quad);
        }
    }
    out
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

    #[test]
    fn local_threshold_matches_imageproc() {
        let img = GrayImage::from_fn(83, 57, |x, y| {
            image::Luma([
                ((x * 7 + y * 13) % 256) as u8 / 2 + if (x / 5 + y / 4) % 2 == 0 { 0 } else { 90 }
            ])
        });
        let ours = binarize_local(&img);
        let mut theirs = imageproc::contrast::adaptive_threshold(&img, 83 / 8, 12);
        theirs.iter_mut().for_each(|p| *p = 255 - *p);
        assert_eq!(ours, theirs);
    }

    #[test]
    fn small_and_rounded_squares_are_quads() {
        // A 6 px square and a 9 px square with cut corners.
        let img = GrayImage::from_fn(40, 30, |x, y| {
            let a = (5..11).contains(&x) && (5..11).contains(&y);
            let corner_cut = (x == 20 || x == 28) && (y == 10 || y == 18);
            let b = (20..29).contains(&x) && (10..19).contains(&y) && !corner_cut;
            image::Luma([if a || b { 255 } else { 0 }])
        });
        let c = find_quads(&img, 1.0, Vector2::zeros(), 5.0);
        assert_eq!(c.quads.len(), 2, "{c:?}");
        let mut sides: Vec<f64> = c.quads.iter().map(|q| q.area.sqrt()).collect();
        sides.sort_by(f64::total_cmp);
        assert!(
            (sides[0] - 6.0).abs() < 0.5 && (sides[1] - 9.0).abs() < 0.7,
            "{sides:?}"
        );
        let c = find_quads(&img, 1.0, Vector2::zeros(), 7.0);
        assert_eq!((c.quads.len(), c.too_small.len()), (1, 1), "{c:?}");
    }
}
