//! The pinhole camera model (OpenCV convention, no distortion).

use nalgebra::{Point3, Vector2};

use crate::error::{Error, Result};

/// Pinhole intrinsics: `u = fx·X/Z + cx`, `v = fy·Y/Z + cy` in the OpenCV camera frame
/// (x right, y down, z forward); pixel (0, 0) is the centre of the top-left pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along u, in pixels.
    pub fx: f64,
    /// Focal length along v, in pixels.
    pub fy: f64,
    /// Principal point u, in pixels.
    pub cx: f64,
    /// Principal point v, in pixels.
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Default for Intrinsics {
    /// The ZED-like default: 1280x720, fx = fy = 700, (cx, cy) = (640, 360).
    fn default() -> Self {
        Self {
            fx: 700.0,
            fy: 700.0,
            cx: 640.0,
            cy: 360.0,
            width: 1280,
            height: 720,
        }
    }
}

impl Intrinsics {
    /// Intrinsics after checking that focal lengths are positive and everything finite.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Result<Self> {
        let all_finite = [fx, fy, cx, cy].iter().all(|x| x.is_finite());
        if !all_finite || fx <= 0.0 || fy <= 0.0 {
            return Err(Error::InvalidParameter {
                name: "camera intrinsics",
                reason: format!(
                    "need finite fx, fy > 0 and finite cx, cy; got fx={fx}, fy={fy}, cx={cx}, cy={cy}"
                ),
            });
        }
        if width == 0 || height == 0 {
            return Err(Error::InvalidParameter {
                name: "camera intrinsics",
                reason: format!("image size must be positive, got {width}x{height}"),
            });
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    /// Pixel of a point in the camera frame (no check that Z > 0).
    pub fn project(&self, p: &Point3<f64>) -> Vector2<f64> {
        Vector2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
    }

    /// Normalized image coordinates `(x, y) = (X/Z, Y/Z)` of a pixel.
    pub fn normalize(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy)
    }

    /// Pixel of normalized image coordinates.
    pub fn denormalize(&self, xy: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.fx * xy.x + self.cx, self.fy * xy.y + self.cy)
    }
}
