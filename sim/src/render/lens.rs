//! A distorting lens for the renderer: the scene is drawn through a pinhole onto a canvas that
//! covers the distorted image's field of view, then every output pixel samples the canvas where
//! its ray falls (a remap table computed once, bilinear sampling), as a real lens images it.

use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use image::{GrayImage, RgbImage};
use nalgebra::Vector2;

/// The remap from a pinhole canvas to the distorted image.
#[derive(Debug, Clone)]
pub struct Lens {
    /// The intrinsics of the distorted image (what the camera reports).
    pub intrinsics: Intrinsics,
    /// The pinhole canvas the scene is drawn on: the same focal lengths, a principal point and a
    /// size that cover every output pixel's ray.
    pub canvas: Intrinsics,
    /// For every output pixel (row by row): the canvas pixel at the top left of its bilinear
    /// sample, and the weights of the right and lower neighbours in 1/256.
    map: Vec<(u32, u16, u16)>,
}

impl Lens {
    /// The lens of a camera with intrinsics `k` and distortion `d`; `None` when the distortion
    /// cannot be inverted over the image (too strong for its field of view).
    pub fn new(k: &Intrinsics, d: &Distortion) -> Option<Self> {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut ideal = Vec::with_capacity(w * h);
        let (mut lo, mut hi) = (
            Vector2::repeat(f64::INFINITY),
            Vector2::repeat(f64::NEG_INFINITY),
        );
        for v in 0..h {
            for u in 0..w {
                let p = d.undistort_pixel(k, &Vector2::new(u as f64, v as f64))?;
                lo = lo.inf(&p);
                hi = hi.sup(&p);
                ideal.push(p);
            }
        }
        // One pixel of margin for the bilinear samples; at most twice the image a side.
        let lo = lo.map(|x| (x - 1.0).floor());
        let hi = hi.map(|x| (x + 2.0).ceil());
        let (cw, ch) = (hi.x - lo.x, hi.y - lo.y);
        if !(cw.is_finite() && ch.is_finite()) || cw > 2.0 * w as f64 || ch > 2.0 * h as f64 {
            return None;
        }
        let canvas =
            Intrinsics::new(k.fx, k.fy, k.cx - lo.x, k.cy - lo.y, cw as u32, ch as u32).ok()?;
        let cw_px = cw as u32;
        let map = ideal
            .iter()
            .map(|p| {
                let (x, y) = (p.x - lo.x, p.y - lo.y);
                let (x0, y0) = (x.floor(), y.floor());
                let weight = |f: f64| ((f * 256.0).round() as u16).min(256);
                (
                    y0 as u32 * cw_px + x0 as u32,
                    weight(x - x0),
                    weight(y - y0),
                )
            })
            .collect();
        Some(Self {
            intrinsics: *k,
            canvas,
            map,
        })
    }

    fn sample<const C: usize>(&self, canvas: &[u8], out: &mut [u8]) {
        let stride = self.canvas.width as usize * C;
        for (px, &(i, wx, wy)) in out.chunks_exact_mut(C).zip(&self.map) {
            let i = i as usize * C;
            let (wx, wy) = (u32::from(wx), u32::from(wy));
            for (c, p) in px.iter_mut().enumerate() {
                let at = |o: usize| u32::from(canvas[i + o + c]);
                let top = at(0) * (256 - wx) + at(C) * wx;
                let bottom = at(stride) * (256 - wx) + at(stride + C) * wx;
                *p = ((top * (256 - wy) + bottom * wy + (1 << 15)) >> 16) as u8;
            }
        }
    }

    /// The distorted grey image of a canvas drawn with [`Lens::canvas`].
    pub fn remap_grey(&self, canvas: &GrayImage) -> GrayImage {
        let mut out = GrayImage::new(self.intrinsics.width, self.intrinsics.height);
        self.sample::<1>(canvas.as_raw(), &mut out);
        out
    }

    /// The distorted colour image of a canvas drawn with [`Lens::canvas`].
    pub fn remap_rgb(&self, canvas: &RgbImage) -> RgbImage {
        let mut out = RgbImage::new(self.intrinsics.width, self.intrinsics.height);
        self.sample::<3>(canvas.as_raw(), &mut out);
        out
    }
}
