//! Sub-pixel corners of a dark square on a light background: edge points found from intensity
//! profiles across each side, a total-least-squares line per side, and the corners as
//! intersections of adjacent lines.
//!
//! This is more accurate than corner detectors on L-shaped corners (which are pulled inwards,
//! about 0.27 px with OpenCV's `cornerSubPix`): a straight edge stays straight under
//! perspective, and a symmetric blur moves no edge located by its area (see `edge_points`).

use image::GrayImage;
use nalgebra::{Matrix2, Vector2};

/// Bilinear intensity at `p`, pixel (0, 0) being the centre of the top-left pixel.
pub(crate) fn sample(img: &GrayImage, p: &Vector2<f64>) -> Option<f64> {
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x <= w - 1.0 && p.y <= h - 1.0) {
        return None;
    }
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let (x0, y0) = (x0 as usize, y0 as usize);
    let (w, h) = (img.width() as usize, img.height() as usize);
    let x1 = (x0 + 1).min(w - 1);
    let y1 = (y0 + 1).min(h - 1);
    let raw = img.as_raw();
    let at = |x: usize, y: usize| f64::from(raw[y * w + x]);
    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// A line through `point` along unit `dir`.
#[derive(Debug, Clone, Copy)]
struct Line {
    point: Vector2<f64>,
    dir: Vector2<f64>,
}

fn fit_line(points: &[Vector2<f64>]) -> Option<Line> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    let mut cov = Matrix2::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let k = if eig.eigenvalues[0] > eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let dir: Vector2<f64> = eig.eigenvectors.column(k).into_owned();
    (dir.norm() > 0.5).then_some(Line { point: mean, dir })
}

fn intersect(a: &Line, b: &Line) -> Option<Vector2<f64>> {
    let cross = a.dir.x * b.dir.y - a.dir.y * b.dir.x;
    if cross.abs() < 1e-6 {
        return None;
    }
    let d = b.point - a.point;
    let s = (d.x * b.dir.y - d.y * b.dir.x) / cross;
    Some(a.point + a.dir * s)
}

/// Edge points along the side from `a` to `b` of a dark square centred at `centre`.
///
/// Each point comes from an intensity profile across the side, from inside (dark) to outside
/// (light), sampled every `step` px over ±`reach`. The edge's offset is the area under the
/// normalized darkness `(light − I)/(light − dark)` minus `reach`: exact for a step edge under
/// any symmetric blur, and for box-integrated pixels (a pixel sum is the exact integral), where
/// a 50 % crossing by linear interpolation is biased by up to 0.1 px depending on the edge's
/// sub-pixel phase. The plateau levels are fitted along the side over all its profiles, so that
/// noise in them is not multiplied by the profile length.
fn edge_points(
    img: &GrayImage,
    a: &Vector2<f64>,
    b: &Vector2<f64>,
    centre: &Vector2<f64>,
    reach: f64,
    step: f64,
) -> Vec<Vector2<f64>> {
    let along = b - a;
    let len = along.norm();
    let dir = along / len;
    let mut normal = Vector2::new(-dir.y, dir.x);
    if normal.dot(&((a + b) * 0.5 - centre)) < 0.0 {
        normal = -normal;
    }
    let samples = ((len * 0.6) as usize).clamp(5, 32);
    let steps = (2.0 * reach / step).ceil() as usize;
    let step = 2.0 * reach / steps as f64;
    let ends = (steps / 8).max(2); // the outermost reach/4 on each side
    let mut profiles: Vec<(f64, Vector2<f64>, Vec<f64>)> = Vec::with_capacity(samples);
    for s in 0..samples {
        // Stay clear of the corners, which blur and thresholding round off.
        let t = 0.2 + 0.6 * (s as f64 + 0.5) / samples as f64;
        let base = a + along * t;
        let profile: Option<Vec<f64>> = (0..=steps)
            .map(|j| sample(img, &(base + normal * (-reach + j as f64 * step))))
            .collect();
        if let Some(p) = profile {
            profiles.push((t, base, p));
        }
    }
    if profiles.len() < 3 {
        return Vec::new();
    }
    // Plateau levels as straight lines along the side: uneven light changes them from one end
    // to the other, and a fit over all profiles still averages the noise away.
    let level_fit = |range: std::ops::Range<usize>| {
        let pts: Vec<(f64, f64)> = profiles
            .iter()
            .map(|(t, _, p)| {
                (
                    *t,
                    p[range.clone()].iter().sum::<f64>() / range.len() as f64,
                )
            })
            .collect();
        let n = pts.len() as f64;
        let (mt, mv) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let stt: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
        let slope = if stt > 0.0 {
            pts.iter().map(|p| (p.0 - mt) * (p.1 - mv)).sum::<f64>() / stt
        } else {
            0.0
        };
        move |t: f64| mv + slope * (t - mt)
    };
    let dark = level_fit(0..ends);
    let light = level_fit(steps + 1 - ends..steps + 1);
    let mut out = Vec::with_capacity(profiles.len());
    for (t, base, p) in &profiles {
        let (dk, lt) = (dark(*t), light(*t));
        if lt - dk < 8.0 {
            continue;
        }
        let d = |v: f64| ((lt - v) / (lt - dk)).clamp(-0.5, 1.5);
        // Trapezoid rule over the profile.
        let area = (0..steps)
            .map(|j| 0.5 * (d(p[j]) + d(p[j + 1])) * step)
            .sum::<f64>();
        let o = area - reach;
        if o.abs() < reach - 0.5 {
            out.push(base + normal * o);
        }
    }
    out
}

/// Refines the corners (top-left, top-right, bottom-right, bottom-left) of one dark square.
/// `None` when a side has too few usable edge points or the result moved implausibly far.
pub(crate) fn refine_square(
    img: &GrayImage,
    approx: &[Vector2<f64>; 4],
    iterations: usize,
) -> Option<[Vector2<f64>; 4]> {
    let mut corners = *approx;
    for it in 0..iterations.max(1) {
        let centre = corners.iter().sum::<Vector2<f64>>() / 4.0;
        let shortest = (0..4)
            .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
            .fold(f64::INFINITY, f64::min);
        if shortest < 3.0 {
            return None;
        }
        // A coarse first pass (the outline's corners are within a pixel or two), then a fine one.
        let (reach, step) = if it == 0 {
            ((0.3 * shortest).clamp(2.0, 6.0), 0.5)
        } else {
            ((0.25 * shortest).clamp(2.0, 5.0), 0.25)
        };
        let mut lines = [None; 4];
        for (k, line) in lines.iter_mut().enumerate() {
            let pts = edge_points(
                img,
                &corners[k],
                &corners[(k + 1) % 4],
                &centre,
                reach,
                step,
            );
            let first = fit_line(&pts)?;
            // One pass of outlier rejection (specks, a neighbouring edge), then refit.
            let normal = Vector2::new(-first.dir.y, first.dir.x);
            let residuals: Vec<f64> = pts
                .iter()
                .map(|p| (p - first.point).dot(&normal).abs())
                .collect();
            let mut sorted = residuals.clone();
            sorted.sort_by(f64::total_cmp);
            let mad = sorted[sorted.len() / 2];
            let keep: Vec<Vector2<f64>> = pts
                .iter()
                .zip(&residuals)
                .filter(|(_, r)| **r <= (4.5 * mad).max(0.35))
                .map(|(p, _)| *p)
                .collect();
            *line = Some(fit_line(&keep).unwrap_or(first));
        }
        let mut refined = corners;
        for (k, corner) in refined.iter_mut().enumerate() {
            let (prev, next) = (lines[(k + 3) % 4]?, lines[k]?);
            *corner = intersect(&prev, &next)?;
        }
        let moved = refined
            .iter()
            .zip(&corners)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        if moved.is_nan() || moved > reach * 1.5 + 1.0 {
            return None;
        }
        corners = refined;
    }
    Some(corners)
}

/// The intersection of the diagonals of a quadrilateral (corners in order): the projection of
/// a square's centre, which a blob centroid is not.
pub(crate) fn diagonal_intersection(c: &[Vector2<f64>; 4]) -> Option<Vector2<f64>> {
    let d1 = Line {
        point: c[0],
        dir: (c[2] - c[0]).normalize(),
    };
    let d2 = Line {
        point: c[1],
        dir: (c[3] - c[1]).normalize(),
    };
    intersect(&d1, &d2)
}
