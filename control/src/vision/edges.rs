//! Sub-pixel corners of a dark square on a light background: edge points found from intensity
//! profiles across each side, a total-least-squares line per side, and the corners as
//! intersections of adjacent lines.
//!
//! This is more accurate than corner detectors on L-shaped corners (which are pulled inwards,
//! about 0.27 px with OpenCV's `cornerSubPix`): a straight edge stays straight under
//! perspective, and a symmetric blur moves no edge located by its area (see `edge_points`).
//!
//! Blur is modelled, not assumed away: each pass measures the edge spread (the standard
//! deviation of a Gaussian blur, from the width of the profiles' transition) and sizes the next
//! pass's window by it (3.5 spreads each side, where the square allows). Passes first converge
//! from the candidates' corners with a window that reaches far onto the board, then polish with
//! a window symmetric about the edge, whose width then biases nothing (see [`Mode`]). What a
//! symmetric blur cannot do, a nonlinear camera response (gamma, saturation) then does: it
//! moves every edge of a square in or out by the same amount, which the layout test measures
//! and removes (see `super::layout`), because the marker's square size is known.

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

/// A fitted edge: the line through `point` along unit `dir`, `normal` pointing out of the
/// square, and what the fit says of its precision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct EdgeLine {
    pub point: Vector2<f64>,
    pub dir: Vector2<f64>,
    pub normal: Vector2<f64>,
    /// Edge points used.
    pub count: usize,
    /// RMS distance of those points from the line (px).
    pub residual_rms: f64,
    /// The points' noise (px): the smaller of the residual and the RMS of successive
    /// differences over √2.
    pub noise_rms: f64,
    /// Standard deviation of the points' positions along the line (px).
    pub spread: f64,
}

impl EdgeLine {
    /// Variance (px²) of the line's position across itself at `p`, from the noise of its
    /// points: the offset's variance σ²/n plus the direction's, σ²/(n spread²), times the lever
    /// arm from the points' mean. The noise is floored at 0.02 px (quantization).
    fn position_variance(&self, p: &Vector2<f64>) -> f64 {
        // Profiles closer than a pixel share pixels (bilinear samples): count at most one
        // independent point per pixel of the side they cover (√12 spreads for even spacing).
        let n = (self.count.max(1) as f64).min(12f64.sqrt() * self.spread + 1.0);
        let sigma2 = self.noise_rms.max(0.02).powi(2);
        let along = (p - self.point).dot(&self.dir);
        sigma2 / n * (1.0 + along * along / self.spread.max(0.5).powi(2))
    }
}

/// A refined square: corners (in the order given), the four edge lines (line k from corner k to
/// corner k+1) and the edge spread measured on its profiles.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RefinedSquare {
    pub corners: [Vector2<f64>; 4],
    pub lines: [EdgeLine; 4],
    /// Edge spread (px): the standard deviation of a Gaussian blur, pixel area included.
    pub blur_px: f64,
    /// Mean dark and light levels of the square's edge profiles (grey levels).
    pub levels: (f64, f64),
}

impl RefinedSquare {
    /// `(light − dark) / light`: the same for every square of the marker (one ink, one
    /// board) under any multiplicative lighting and power-law response; a grey patch has less.
    pub fn contrast(&self) -> f64 {
        let (dark, light) = self.levels;
        if light > 0.0 {
            ((light - dark) / light).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// Variance (px², summed over x and y) of corner `k`, propagated from its two lines.
    pub fn corner_variance(&self, k: usize) -> f64 {
        let (a, b) = (&self.lines[(k + 3) % 4], &self.lines[k]);
        let c = self.corners[k];
        // c solves [na; nb] c = [da; db]: cov = N⁻¹ diag(va, vb) N⁻ᵀ.
        let n = Matrix2::new(a.normal.x, a.normal.y, b.normal.x, b.normal.y);
        let Some(inv) = n.try_inverse() else {
            return f64::INFINITY;
        };
        let d = Matrix2::new(a.position_variance(&c), 0.0, 0.0, b.position_variance(&c));
        (inv * d * inv.transpose()).trace()
    }

    /// How far corner `k` moves when every edge moves outwards by one pixel.
    pub fn corner_growth(&self, k: usize) -> Vector2<f64> {
        let (a, b) = (&self.lines[(k + 3) % 4], &self.lines[k]);
        let n = Matrix2::new(a.normal.x, a.normal.y, b.normal.x, b.normal.y);
        n.try_inverse()
            .map_or(Vector2::zeros(), |inv| inv * Vector2::new(1.0, 1.0))
    }
}

fn fit_line(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, Vector2<f64>)> {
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
    let k = usize::from(eig.eigenvalues[0] <= eig.eigenvalues[1]);
    let dir: Vector2<f64> = eig.eigenvectors.column(k).into_owned();
    (dir.norm() > 0.5 && dir.iter().all(|x| x.is_finite())).then_some((mean, dir))
}

fn intersect(
    pa: &Vector2<f64>,
    da: &Vector2<f64>,
    pb: &Vector2<f64>,
    db: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    let cross = da.x * db.y - da.y * db.x;
    if cross.abs() < 1e-6 {
        return None;
    }
    let d = pb - pa;
    let s = (d.x * db.y - d.y * db.x) / cross;
    let p = pa + da * s;
    p.iter().all(|x| x.is_finite()).then_some(p)
}

/// What the profiles of one pass cover, and how finely they are sampled.
#[derive(Debug, Clone, Copy)]
struct Reach {
    /// The integration window, from `inside` within the square to `outside` beyond the edge
    /// (px).
    inside: f64,
    outside: f64,
    /// Whether points at the window's inner end count (the first pass, from approximate
    /// corners).
    first: bool,
    /// The light plateau window: from, to (px outside the edge).
    light: (f64, f64),
    /// Sample spacing (px).
    step: f64,
    /// How much of an edge's offset from the window's centre the area shows, 2Φ(r/σ) − 1.
    gain: f64,
    /// The dark level, where the window is too short for a dark plateau at its inner end (a
    /// small, blurred square): the square's interior. `None`: from the window's inner ends.
    dark_level: Option<f64>,
}

/// Edge points along the side from `a` to `b`, with `normal` pointing out of the square, and
/// the profiles' edge spreads.
///
/// Each point comes from an intensity profile across the side, from inside (dark) to outside
/// (light). The edge's offset is the area under the normalized darkness
/// `(light − I)/(light − dark)` over a window symmetric about the current edge, minus its half
/// width: exact for a straight step edge under any symmetric blur, whatever the window's width
/// (what the window cuts off on one side it cuts off on the other), and for box-integrated
/// pixels (a pixel sum is the exact integral), where a 50 % crossing by linear interpolation is
/// biased by up to 0.1 px depending on the edge's sub-pixel phase. The light level comes from
/// beyond the window, where the board is flat; the dark level from the window's inner end, or
/// from the square's interior when the window is too short for a plateau. Both are fitted
/// along the side over all its profiles (a quadratic, for uneven light and for the darkening
/// that a blur brings near the corners), so that noise in them is not multiplied by the
/// profile length. The spread of a profile is `√π ∫ d (1 − d)`, the standard deviation for a
/// Gaussian edge.
fn edge_points(
    img: &GrayImage,
    a: &Vector2<f64>,
    b: &Vector2<f64>,
    normal: &Vector2<f64>,
    reach: Reach,
    scratch: &mut Scratch,
) {
    let Scratch {
        points,
        spreads,
        values,
        bases,
        levels,
    } = scratch;
    points.clear();
    values.clear();
    bases.clear();
    let along = b - a;
    let len = along.norm();
    let samples = ((len * 1.2) as usize).clamp(6, 40);
    let (r, span) = (reach.inside, reach.inside + reach.outside);
    let window = ((span / reach.step).ceil().max(4.0)) as usize;
    let step = span / window as f64;
    let total = (((reach.light.1 + r) / step).ceil() as usize).max(window);
    // The innermost quarter of the inner reach; the light window.
    let dark_end = ((r / 4.0 / step) as usize).max(1);
    let light_start = (((reach.light.0 + r) / step) as usize).min(total - 1);
    let stride = total + 1;
    for s in 0..samples {
        // Stay clear of the corners, which blur and thresholding round off.
        let t = 0.2 + 0.6 * (s as f64 + 0.5) / samples as f64;
        let base = a + along * t;
        let start = base - normal * r;
        if sample_line(img, &start, &(normal * step), stride, values) {
            bases.push((t - 0.5, base));
        }
    }
    if bases.len() < 3 {
        return;
    }
    let profiles: Vec<(f64, Vector2<f64>, &[f64])> = bases
        .iter()
        .zip(values.chunks_exact(stride))
        .map(|(&(t, base), p)| (t, base, p))
        .collect();
    let dark_profiles = level_fit(profiles.iter().map(|(t, _, p)| (*t, mean(&p[..dark_end]))));
    let dark = |t: f64| reach.dark_level.unwrap_or_else(|| dark_profiles(t));
    let light = level_fit(
        profiles
            .iter()
            .map(|(t, _, p)| (*t, mean(&p[light_start..]))),
    );
    for (t, base, p) in &profiles {
        let (dk, lt) = (dark(*t), light(*t));
        if lt - dk < 8.0 {
            continue;
        }
        levels.0 += dk;
        levels.1 += lt;
        levels.2 += 1;
        let d = |v: f64| (lt - v) / (lt - dk);
        // Trapezoid rule over the window.
        let (mut area, mut width) = (0.0, 0.0);
        for j in 0..window {
            let (d0, d1) = (d(p[j]), d(p[j + 1]));
            area += 0.5 * (d0.clamp(-0.5, 1.5) + d1.clamp(-0.5, 1.5)) * step;
            let (c0, c1) = (d0.clamp(0.0, 1.0), d1.clamp(0.0, 1.0));
            width += 0.5 * (c0 * (1.0 - c0) + c1 * (1.0 - c1)) * step;
        }
        // Within a window narrower than the blur, an edge off its centre by u yields only
        // u (2Φ(r/σ) − 1): divide that out (the fixed point, u = 0, is unchanged) so that
        // passes converge as fast as with a wide window.
        let o = (area - r) / reach.gain;
        // A point at the window's inner end says the edge is at least that far in: the first
        // pass, which may start outside a small square, takes it to move the line that way.
        let innermost = if reach.first { -r - 1.0 } else { 0.5 - r };
        if o > innermost && o < reach.outside - 0.5 {
            points.push(base + normal * o);
            spreads.push(width * std::f64::consts::PI.sqrt());
        }
    }
}

/// Buffers reused across sides and passes.
#[derive(Debug, Default)]
struct Scratch {
    /// Edge points of the current side.
    points: Vec<Vector2<f64>>,
    /// Edge spreads of the current pass.
    spreads: Vec<f64>,
    /// Profile samples, one profile after the other.
    values: Vec<f64>,
    /// Each profile's position along the side (t − 0.5) and base point.
    bases: Vec<(f64, Vector2<f64>)>,
    /// Sums of the dark and light levels of the profiles used this pass, and their count.
    levels: (f64, f64, usize),
}

/// Appends `count` bilinear samples at `start + j step` to `out`; `false` (and nothing
/// appended) when the segment leaves the image.
fn sample_line(
    img: &GrayImage,
    start: &Vector2<f64>,
    step: &Vector2<f64>,
    count: usize,
    out: &mut Vec<f64>,
) -> bool {
    let end = start + step * (count.saturating_sub(1)) as f64;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (wf, hf) = (w as f64 - 1.0, h as f64 - 1.0);
    let inside = |p: &Vector2<f64>| p.x >= 0.0 && p.y >= 0.0 && p.x <= wf && p.y <= hf;
    if !(inside(start) && inside(&end)) || w < 2 || h < 2 {
        return false;
    }
    let raw = img.as_raw();
    for j in 0..count {
        let p = start + step * j as f64;
        // The segment is inside the image (both ends are), so the coordinates are >= 0:
        // truncation is the floor. The last row and column clamp to stay in range.
        let (x0, y0) = ((p.x as usize).min(w - 2), (p.y as usize).min(h - 2));
        let (fx, fy) = (p.x - x0 as f64, p.y - y0 as f64);
        let i = y0 * w + x0;
        let (a, b, c, d) = (
            f64::from(raw[i]),
            f64::from(raw[i + 1]),
            f64::from(raw[i + w]),
            f64::from(raw[i + w + 1]),
        );
        let top = a + (b - a) * fx;
        let bottom = c + (d - c) * fx;
        out.push(top + (bottom - top) * fy);
    }
    true
}

/// Mean intensity over the middle of a quadrilateral (bilinear parameters 0.3-0.7).
fn interior_level(img: &GrayImage, c: &[Vector2<f64>; 4]) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0);
    for i in 0..7 {
        for j in 0..7 {
            let (u, v) = (
                0.3 + 0.4 * f64::from(i) / 6.0,
                0.3 + 0.4 * f64::from(j) / 6.0,
            );
            let p = (c[0] * (1.0 - u) + c[1] * u) * (1.0 - v) + (c[3] * (1.0 - u) + c[2] * u) * v;
            if let Some(x) = sample(img, &p) {
                sum += x;
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / f64::from(n))
}

/// The standard normal distribution function (Abramowitz and Stegun 7.1.26, error < 1.5e-7).
fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-z * z).exp();
    if x >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// A plateau level along the side: least-squares quadratic in t (t in [−0.3, 0.3]), or a
/// straight line when there are fewer than eight profiles.
fn level_fit(samples: impl Iterator<Item = (f64, f64)>) -> impl Fn(f64) -> f64 {
    let pts: Vec<(f64, f64)> = samples.collect();
    let n = pts.len() as f64;
    let quadratic = pts.len() >= 8;
    // Normal equations in the basis 1, t, t² (t is centred, so they are well conditioned).
    let mut m = nalgebra::Matrix3::zeros();
    let mut r = nalgebra::Vector3::zeros();
    for &(t, v) in &pts {
        let basis = nalgebra::Vector3::new(1.0, t, if quadratic { t * t } else { 0.0 });
        m += basis * basis.transpose();
        r += basis * v;
    }
    if !quadratic {
        m[(2, 2)] = 1.0;
    }
    let mean_v = pts.iter().map(|p| p.1).sum::<f64>() / n.max(1.0);
    let coef = m
        .try_inverse()
        .map_or(nalgebra::Vector3::new(mean_v, 0.0, 0.0), |inv| inv * r);
    move |t: f64| coef[0] + coef[1] * t + coef[2] * t * t
}

/// One side's line from its edge points: a fit, one pass of outlier rejection (specks, a
/// neighbouring edge), a refit.
fn side_line(pts: &[Vector2<f64>], outward: &Vector2<f64>) -> Option<EdgeLine> {
    let (point, dir) = fit_line(pts)?;
    let normal = Vector2::new(-dir.y, dir.x);
    let residuals: Vec<f64> = pts.iter().map(|p| (p - point).dot(&normal).abs()).collect();
    let mut sorted = residuals.clone();
    let mid = sorted.len() / 2;
    let mad = *sorted.select_nth_unstable_by(mid, f64::total_cmp).1;
    let keep: Vec<Vector2<f64>> = pts
        .iter()
        .zip(&residuals)
        .filter(|(_, r)| **r <= (4.5 * mad).max(0.35))
        .map(|(p, _)| *p)
        .collect();
    let (point, dir) = fit_line(&keep).unwrap_or((point, dir));
    let used: &[Vector2<f64>] = if keep.len() >= 3 { &keep } else { pts };
    let mut normal = Vector2::new(-dir.y, dir.x);
    if normal.dot(outward) < 0.0 {
        normal = -normal;
    }
    let n = used.len() as f64;
    let residual_rms = (used
        .iter()
        .map(|p| (p - point).dot(&normal).powi(2))
        .sum::<f64>()
        / (n - 2.0).max(1.0))
    .sqrt();
    let spread = (used
        .iter()
        .map(|p| (p - point).dot(&dir).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    // The noise alone, from successive differences of the points' offsets (they come in order
    // along the side): a curved outline (a disc is no square) has a large residual about its
    // line but small successive differences, and its curvature must not pass for noise.
    let offsets: Vec<f64> = used.iter().map(|p| (p - point).dot(&normal)).collect();
    let successive = (offsets
        .windows(2)
        .map(|w| (w[1] - w[0]).powi(2))
        .sum::<f64>()
        / (2.0 * (n - 1.0)).max(1.0))
    .sqrt();
    Some(EdgeLine {
        point,
        dir,
        normal,
        count: used.len(),
        residual_rms,
        noise_rms: successive.min(residual_rms),
        spread,
    })
}

fn median(v: &mut Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// How a pass places its profiles.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// From approximate corners: the window reaches far out onto the board (where there is
    /// room) and holds the light plateau at its outer end; robust, slightly biased (a window
    /// cut short inside leaves out part of the blurred transition there).
    Converge { first: bool },
    /// From converged corners: a window symmetric about the edge, with the light plateau
    /// beyond it; what it cuts off inside it cuts off outside, so no bias from its width.
    Polish,
}

/// What one pass found.
struct Pass {
    corners: [Vector2<f64>; 4],
    lines: [EdgeLine; 4],
    /// The median edge spread of its profiles.
    spread: Option<f64>,
    /// Mean dark and light levels of its profiles.
    levels: (f64, f64),
}

/// One pass: the four edge lines from `corners`, their intersections and the edge spread.
fn refine_pass(
    img: &GrayImage,
    corners: &[Vector2<f64>; 4],
    blur: f64,
    initial_error_px: f64,
    mode: Mode,
    scratch: &mut Scratch,
) -> Option<Pass> {
    let centre = corners.iter().sum::<Vector2<f64>>() / 4.0;
    let shortest = (0..4)
        .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
        .fold(f64::INFINITY, f64::min);
    if shortest.is_nan() || shortest < 2.5 {
        return None;
    }
    let normals: [Vector2<f64>; 4] = std::array::from_fn(|k| {
        let (a, b) = (corners[k], corners[(k + 1) % 4]);
        let dir = (b - a) / (b - a).norm().max(1e-12);
        let normal = Vector2::new(-dir.y, dir.x);
        if normal.dot(&((a + b) * 0.5 - centre)) < 0.0 {
            -normal
        } else {
            normal
        }
    });
    // Wide enough to hold the edge's whole transition (3.5 spreads) and, on the first pass, the
    // initial error. Inside, never beyond the middle of the square, and near an acute corner
    // only so deep that the outermost profiles stay 1.5 spreads from the adjacent side; one
    // depth for all four sides, so that what a nonlinear response makes of the cut-off tails
    // is the same on all of them (the layout test removes it). Outside, up to 0.9 side.
    let wanted = match mode {
        Mode::Converge { first: true } => initial_error_px + 3.5 * blur + 0.5,
        _ => 3.5 * blur + 1.0,
    };
    let mut inside = wanted.min(0.45 * shortest);
    for k in 0..4 {
        let (a, b) = (corners[k], corners[(k + 1) % 4]);
        for (base, q, m) in [
            (a + (b - a) * 0.2, a, -normals[(k + 3) % 4]),
            (a + (b - a) * 0.8, b, -normals[(k + 1) % 4]),
        ] {
            let (depth, rate) = ((base - q).dot(&m), (-normals[k]).dot(&m));
            if rate < 0.0 {
                inside = inside.min((depth - 1.5 * blur) / -rate);
            }
        }
    }
    let inside = inside.max(1.5);
    let reach = match mode {
        Mode::Converge { first } => {
            let outside = wanted.clamp(2.0, (0.9 * shortest).max(2.0));
            Reach {
                inside,
                outside,
                first,
                light: (0.75 * outside, outside),
                step: 0.5,
                gain: 1.0,
                dark_level: None,
            }
        }
        Mode::Polish => {
            // The light plateau from 2.5 spreads beyond the edge (or the window's end) over one
            // spread, at least a pixel, no further than 0.9 side onto the board.
            let from = inside.max(2.5 * blur).min(0.9 * shortest - 1.0).max(inside);
            Reach {
                inside,
                outside: inside,
                first: false,
                light: (from, from + blur.max(1.0)),
                step: 0.5,
                // Within a window narrower than the blur, an edge off its centre by u yields
                // only u (2Φ(r/σ) − 1): divided out (the fixed point, u = 0, is unchanged) so
                // that passes converge as fast as with a wide window.
                gain: (2.0 * normal_cdf(inside / blur) - 1.0).clamp(0.3, 1.0),
                dark_level: None,
            }
        }
    };
    // Without room for a dark plateau (2 spreads past the edge), the interior gives it.
    let reach = Reach {
        dark_level: if inside < 2.0 * blur + 0.5 {
            interior_level(img, corners)
        } else {
            None
        },
        ..reach
    };
    scratch.spreads.clear();
    scratch.levels = (0.0, 0.0, 0);
    let mut fitted = Vec::with_capacity(4);
    for (k, normal) in normals.iter().enumerate() {
        let (a, b) = (corners[k], corners[(k + 1) % 4]);
        edge_points(img, &a, &b, normal, reach, scratch);
        fitted.push(side_line(&scratch.points, normal)?);
    }
    let fitted: [EdgeLine; 4] = [fitted[0], fitted[1], fitted[2], fitted[3]];
    let mut refined = *corners;
    for (k, corner) in refined.iter_mut().enumerate() {
        let (prev, next) = (&fitted[(k + 3) % 4], &fitted[k]);
        *corner = intersect(&prev.point, &prev.dir, &next.point, &next.dir)?;
    }
    Some(Pass {
        corners: refined,
        lines: fitted,
        spread: median(&mut scratch.spreads),
        levels: {
            let (dark, light, n) = scratch.levels;
            let n = n.max(1) as f64;
            (dark / n, light / n)
        },
    })
}

/// Refines the corners (in image-clockwise order) of one dark square from approximate ones,
/// `initial_error_px` being about how far those may be off: passes in [`Mode::Converge`] until
/// the corners move less than 0.02 px, then in [`Mode::Polish`] until they move less than
/// 0.005 px, at most `max_passes` in all (the polish passes are skipped if they fail). `None`
/// when a side has too few usable edge points or the corners wander implausibly far.
pub(crate) fn refine_square(
    img: &GrayImage,
    approx: &[Vector2<f64>; 4],
    initial_error_px: f64,
    max_passes: usize,
) -> Option<RefinedSquare> {
    refine(img, approx, initial_error_px, max_passes, None)
}

/// Refines corners already within about 3 px of the edges (a tracked square, the last
/// frame's edge spread `blur_px`): polish passes only, at most `max_passes`, until the corners
/// move less than 0.005 px.
pub(crate) fn polish_square(
    img: &GrayImage,
    approx: &[Vector2<f64>; 4],
    blur_px: f64,
    max_passes: usize,
) -> Option<RefinedSquare> {
    let blur = if blur_px.is_finite() {
        blur_px.clamp(0.3, 4.0)
    } else {
        1.0
    };
    refine(img, approx, 1.5, max_passes, Some(blur))
}

/// Converge (unless `polish_from`, the edge spread to start polishing with), then polish.
fn refine(
    img: &GrayImage,
    approx: &[Vector2<f64>; 4],
    initial_error_px: f64,
    max_passes: usize,
    polish_from: Option<f64>,
) -> Option<RefinedSquare> {
    let mut corners = *approx;
    let mut blur = polish_from.unwrap_or(1.0);
    let mut lines: Option<[EdgeLine; 4]> = None;
    let mut last_levels = (0.0, 0.0);
    let mut scratch = Scratch::default();
    let limit = 3.0 * initial_error_px + 3.0;
    let max_passes = max_passes.max(3);
    let (mut converged, mut polished): (Option<RefinedSquare>, Option<RefinedSquare>) =
        (None, None);
    for pass in 0..max_passes {
        let mode = match (&converged, polish_from) {
            (None, None) => Mode::Converge { first: pass == 0 },
            _ => Mode::Polish,
        };
        let Some(Pass {
            corners: refined,
            lines: fitted,
            spread,
            levels,
        }) = refine_pass(img, &corners, blur, initial_error_px, mode, &mut scratch)
        else {
            // A polish that fails leaves the converged corners.
            return polished.or(converged);
        };
        let shortest = (0..4)
            .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
            .fold(f64::INFINITY, f64::min);
        let from_start = refined
            .iter()
            .zip(approx)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        if from_start.is_nan() || from_start > limit.max(0.7 * shortest) {
            return polished.or(converged);
        }
        let moved = refined
            .iter()
            .zip(&corners)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        if let Some(b) = spread {
            blur = b.clamp(0.3, 4.0);
        }
        corners = refined;
        lines = Some(fitted);
        let done = RefinedSquare {
            corners,
            lines: fitted,
            blur_px: blur,
            levels,
        };
        last_levels = levels;
        match mode {
            Mode::Converge { .. } if (pass >= 1 && moved < 0.02) || pass + 2 >= max_passes => {
                converged = Some(done);
            }
            Mode::Converge { .. } => {}
            Mode::Polish if moved < 0.005 => return Some(done),
            Mode::Polish => polished = Some(done),
        }
    }
    polished.or(converged).or_else(|| {
        Some(RefinedSquare {
            corners,
            lines: lines?,
            blur_px: blur,
            levels: last_levels,
        })
    })
}

/// The intersection of the diagonals of a quadrilateral (corners in order): the projection of
/// a square's centre, which a blob centroid is not.
pub(crate) fn diagonal_intersection(c: &[Vector2<f64>; 4]) -> Option<Vector2<f64>> {
    let (d1, d2) = (c[2] - c[0], c[3] - c[1]);
    let (n1, n2) = (d1.norm(), d2.norm());
    if !(n1 > 0.0 && n2 > 0.0) {
        return None;
    }
    intersect(&c[0], &(d1 / n1), &c[1], &(d2 / n2))
}
