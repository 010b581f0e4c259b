//! The detector and the tracker must never panic on a frame that holds something like the
//! marker (so that refinement and the layout test run, which random bytes seldom reach), with
//! any prediction, across frames of changing size.
//! Run: cd control/fuzz && cargo fuzz run track
#![no_main]

use hvs_control::vision::{detect, DetectorConfig, MarkerModel, MarkerTracker};
use image::GrayImage;
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3, Vector2, Vector3};

/// A frame with the marker drawn through the homography that maps the board's corners to four
/// corners taken from the input, grey levels and noise from the input too.
fn frame(data: &[u8], width: u32, height: u32) -> GrayImage {
    let byte = |i: usize| f64::from(data.get(i).copied().unwrap_or(0));
    let (w, h) = (f64::from(width), f64::from(height));
    let corner = |i: usize, x: f64, y: f64| {
        Vector2::new(x * w + (byte(i) - 128.0) * w / 512.0, y * h + (byte(i + 1) - 128.0) * h / 512.0)
    };
    let to = [corner(0, 0.25, 0.25), corner(2, 0.75, 0.25), corner(4, 0.75, 0.75), corner(6, 0.25, 0.75)];
    let from = [
        Vector2::new(-0.2, 0.2),
        Vector2::new(0.2, 0.2),
        Vector2::new(0.2, -0.2),
        Vector2::new(-0.2, -0.2),
    ];
    let h_img = hvs_control::vision::homography::fit(&from, &to);
    let inverse = h_img.and_then(|m: Matrix3<f64>| m.try_inverse());
    let (board, ink, background) = (byte(8), byte(9), byte(10));
    let marker = MarkerModel::default();
    let noise = &data[data.len().min(16)..];
    GrayImage::from_fn(width, height, |x, y| {
        let mut v = background;
        if let Some(inv) = inverse {
            let p = inv * Vector3::new(f64::from(x), f64::from(y), 1.0);
            let (mx, my) = (p.x / p.z, p.y / p.z);
            if p.z.abs() > 1e-12 && mx.abs() <= 0.2 && my.abs() <= 0.2 {
                v = board;
                if marker.centres.iter().any(|c| (mx - c.x).abs() <= 0.03 && (my - c.y).abs() <= 0.03) {
                    v = ink;
                }
            }
        }
        let i = (y * width + x) as usize;
        let n = if noise.is_empty() { 0.0 } else { f64::from(noise[i % noise.len()]) / 16.0 - 8.0 };
        image::Luma([(v + n).clamp(0.0, 255.0) as u8])
    })
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 16 {
        return;
    }
    let width = 16 + u32::from(data[11]) * 2;
    let height = 16 + u32::from(data[12]) * 2;
    let img = frame(data, width, height);
    let marker = MarkerModel::default();
    let config = DetectorConfig::default();
    let _ = detect(&img, &marker, &config);
    let mut tracker = MarkerTracker::new(marker, config);
    let _ = tracker.track(&img);
    let _ = tracker.track(&img);
    // A prediction from the input's bytes, as any f64 (NaN, infinities, huge values).
    let f = |i: usize| {
        let b: [u8; 8] = std::array::from_fn(|k| data[(i + k) % data.len()]);
        f64::from_le_bytes(b)
    };
    tracker.set_prediction(&[
        Vector2::new(f(0), f(8)),
        Vector2::new(f(3), f(11)),
        Vector2::new(f(5), f(13)),
        Vector2::new(f(7), f(1)),
    ]);
    let _ = tracker.track(&img);
    // A frame of another size.
    let other = frame(&data[1..], height.max(16), width.max(16));
    let _ = tracker.track(&other);
});
