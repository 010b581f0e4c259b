//! A synthetic view of the marker: its four squares drawn with 4x4 supersampled coverage on a
//! light board filling the view, for tests of the loop without a renderer.

use image::GrayImage;
use nalgebra::{Isometry3, Point3, Vector2};

use crate::camera::Intrinsics;
use crate::vision::MarkerModel;

/// The grey level of the board.
const BOARD: u8 = 225;
/// How much darker a fully covered pixel of a square is.
const SQUARE_DEPTH: u32 = 205;

/// The view of `marker` through the pinhole `k` from `camera_from_marker`: the board light
/// everywhere, each square's pixels darkened by the fraction of 16 sub-pixel samples inside it.
pub fn marker_view(
    k: &Intrinsics,
    marker: &MarkerModel,
    camera_from_marker: &Isometry3<f64>,
) -> GrayImage {
    let mut img = GrayImage::from_pixel(k.width, k.height, image::Luma([BOARD]));
    for s in 0..4 {
        let c = marker
            .square_corners(s)
            .map(|p| k.project(&(camera_from_marker * Point3::new(p.x, p.y, 0.0))));
        if c.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            continue;
        }
        let (lo, hi) = c
            .iter()
            .fold((c[0], c[0]), |(l, h), p| (l.inf(p), h.sup(p)));
        let inside = |p: Vector2<f64>| {
            (0..4).all(|i| {
                let (a, b) = (c[i], c[(i + 1) % 4]);
                (b - a).x * (p - a).y - (b - a).y * (p - a).x >= 0.0
            })
        };
        let (w, h) = (f64::from(k.width - 1), f64::from(k.height - 1));
        if hi.x < 0.0 || hi.y < 0.0 || lo.x > w || lo.y > h {
            continue;
        }
        for y in (lo.y.floor().max(0.0) as u32)..=(hi.y.ceil().min(h) as u32) {
            for x in (lo.x.floor().max(0.0) as u32)..=(hi.x.ceil().min(w) as u32) {
                let mut n = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let p = Vector2::new(
                            f64::from(x) - 0.375 + 0.25 * f64::from(sx),
                            f64::from(y) - 0.375 + 0.25 * f64::from(sy),
                        );
                        n += u32::from(inside(p));
                    }
                }
                let v = BOARD - (SQUARE_DEPTH * n / 16) as u8;
                img.put_pixel(x, y, image::Luma([v]));
            }
        }
    }
    img
}
