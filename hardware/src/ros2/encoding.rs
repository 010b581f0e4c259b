//! `sensor_msgs/Image` pixel encodings: their names, the message's layout rule (`step * height`
//! bytes) in front of [`crate::camera::decode`] (which turns the pixels to grey: BT.601 luma
//! for colour, the Y bytes of YUV 4:2:2), and the encoders from grey or RGB (for publishers
//! and tests). Encoding RGB to YUV writes [`decode::luma`] as Y (full range) and BT.601
//! chroma, so grey survives a round trip exactly.

use image::{GrayImage, RgbImage};

use super::msg::{Header, Image, ImageData};
use crate::camera::decode::{self, Crop, Rgb, Yuv422, luma};
use crate::error::ImageError;

/// The pixel encodings read and written here (the strings of ROS's `image_encodings.hpp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Encoding {
    /// `rgb8`: 3 bytes a pixel, R G B.
    Rgb8,
    /// `bgr8`: 3 bytes a pixel, B G R (OpenCV's order; many camera drivers').
    Bgr8,
    /// `mono8`: 1 byte a pixel.
    Mono8,
    /// `yuv422`: UYVY, 4 bytes for 2 pixels, U Y0 V Y1.
    Uyvy,
    /// `yuv422_yuy2`: YUYV, 4 bytes for 2 pixels, Y0 U Y1 V.
    Yuyv,
}

impl Encoding {
    /// Every encoding, in the order of the error message.
    pub const ALL: [Encoding; 5] = [
        Encoding::Rgb8,
        Encoding::Bgr8,
        Encoding::Mono8,
        Encoding::Uyvy,
        Encoding::Yuyv,
    ];

    /// The encoding named `name` (as in the message's `encoding` field).
    pub fn parse(name: &str) -> Result<Self, ImageError> {
        Self::ALL
            .into_iter()
            .find(|e| e.as_str() == name)
            .ok_or_else(|| ImageError::UnknownEncoding {
                encoding: name.chars().take(64).collect(),
            })
    }

    /// The name in the message.
    pub const fn as_str(self) -> &'static str {
        match self {
            Encoding::Rgb8 => "rgb8",
            Encoding::Bgr8 => "bgr8",
            Encoding::Mono8 => "mono8",
            Encoding::Uyvy => "yuv422",
            Encoding::Yuyv => "yuv422_yuy2",
        }
    }

    /// Bytes per pixel (2 for the 4:2:2 formats: 4 bytes per pixel pair).
    pub const fn bytes_per_pixel(self) -> u32 {
        match self {
            Encoding::Rgb8 | Encoding::Bgr8 => 3,
            Encoding::Mono8 => 1,
            Encoding::Uyvy | Encoding::Yuyv => 2,
        }
    }

    const fn is_422(self) -> bool {
        matches!(self, Encoding::Uyvy | Encoding::Yuyv)
    }
}

/// The grey image of a `sensor_msgs/Image`, decoded by [`crate::camera::decode`]. The data
/// must be `step * height` bytes, as the message's definition says; a mismatch, a step shorter
/// than a row, an odd width in a 4:2:2 format, an empty image or an unknown encoding is an
/// error, never a panic.
pub fn decode_gray(msg: &Image) -> Result<GrayImage, ImageError> {
    let encoding = Encoding::parse(&msg.encoding)?;
    let expected = u64::from(msg.step) * u64::from(msg.height);
    if u64::try_from(msg.data.0.len()) != Ok(expected) {
        return Err(ImageError::DataLength {
            expected,
            actual: msg.data.0.len(),
            step: msg.step,
            height: msg.height,
        });
    }
    let (data, width, height) = (&msg.data.0[..], msg.width, msg.height);
    // A u32 step fits a usize on every target hvs builds for (32 and 64 bits).
    let step = usize::try_from(msg.step).map_err(|_| ImageError::DataLength {
        expected,
        actual: msg.data.0.len(),
        step: msg.step,
        height,
    })?;
    let whole = Crop::Whole;
    Ok(match encoding {
        Encoding::Mono8 => decode::grey_from_mono8(data, width, height, step, whole),
        Encoding::Rgb8 => decode::grey_from_rgb(data, Rgb::Rgb, width, height, step, whole),
        Encoding::Bgr8 => decode::grey_from_rgb(data, Rgb::Bgr, width, height, step, whole),
        Encoding::Uyvy => decode::grey_from_yuv422(data, Yuv422::Uyvy, width, height, step, whole),
        Encoding::Yuyv => decode::grey_from_yuv422(data, Yuv422::Yuyv, width, height, step, whole),
    }?)
}

fn message(header: Header, width: u32, height: u32, encoding: Encoding, data: Vec<u8>) -> Image {
    Image {
        header,
        height,
        width,
        encoding: encoding.as_str().into(),
        is_bigendian: 0,
        step: width.saturating_mul(encoding.bytes_per_pixel()),
        data: ImageData(data),
    }
}

/// A `mono8` message of `image` (rows packed: `step = width`).
pub fn encode_gray(image: &GrayImage, header: Header) -> Image {
    message(
        header,
        image.width(),
        image.height(),
        Encoding::Mono8,
        image.as_raw().clone(),
    )
}

/// A message of `image` in `encoding`, rows packed. For the 4:2:2 formats an odd width is an
/// error (the pixel pairs would not close).
pub fn encode_rgb(
    image: &RgbImage,
    encoding: Encoding,
    header: Header,
) -> Result<Image, ImageError> {
    let (width, height) = image.dimensions();
    if encoding.is_422() && width % 2 != 0 {
        return Err(ImageError::OddWidth {
            encoding: encoding.as_str(),
            width,
        });
    }
    let raw = image.as_raw();
    let data = match encoding {
        Encoding::Rgb8 => raw.clone(),
        Encoding::Bgr8 => raw
            .chunks_exact(3)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect(),
        Encoding::Mono8 => raw
            .chunks_exact(3)
            .map(|p| luma(p[0], p[1], p[2]))
            .collect(),
        Encoding::Uyvy | Encoding::Yuyv => {
            let mut data = Vec::with_capacity(raw.len() / 3 * 2);
            for pair in raw.chunks_exact(6) {
                let (y0, y1) = (
                    luma(pair[0], pair[1], pair[2]),
                    luma(pair[3], pair[4], pair[5]),
                );
                let mean = |i: usize| (f64::from(pair[i]) + f64::from(pair[i + 3])) / 2.0;
                let (r, g, b) = (mean(0), mean(1), mean(2));
                let y = 0.299 * r + 0.587 * g + 0.114 * b;
                // BT.601 chroma, offset 128, saturated to a byte.
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let chroma = |c: f64| (c + 128.0).round().clamp(0.0, 255.0) as u8;
                let u = chroma(0.492 * (b - y));
                let v = chroma(0.877 * (r - y));
                if encoding == Encoding::Uyvy {
                    data.extend_from_slice(&[u, y0, v, y1]);
                } else {
                    data.extend_from_slice(&[y0, u, y1, v]);
                }
            }
            data
        }
    };
    Ok(message(header, width, height, encoding, data))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn test_rgb(width: u32, height: u32) -> RgbImage {
        RgbImage::from_fn(width, height, |x, y| {
            // Channels that differ, so a swapped R and B shows.
            image::Rgb([
                (x * 37 % 256) as u8,
                (y * 91 % 256) as u8,
                ((x + 3 * y) * 13 % 256) as u8,
            ])
        })
    }

    #[test]
    fn every_encoding_decodes_to_the_same_grey() {
        let rgb = test_rgb(8, 5);
        let grey = GrayImage::from_fn(8, 5, |x, y| {
            let p = rgb.get_pixel(x, y);
            image::Luma([luma(p[0], p[1], p[2])])
        });
        for encoding in Encoding::ALL {
            let msg = encode_rgb(&rgb, encoding, Header::default()).unwrap();
            assert_eq!(msg.encoding, encoding.as_str());
            assert_eq!(msg.step, 8 * encoding.bytes_per_pixel());
            let back = decode_gray(&msg).unwrap();
            assert_eq!(back, grey, "{encoding:?}");
        }
        assert_eq!(
            decode_gray(&encode_gray(&grey, Header::default())).unwrap(),
            grey
        );
    }

    #[test]
    fn known_bytes_decode_as_written() {
        // A 2x1 UYVY and YUYV with distinct Y bytes; a 2x2 bgr8 with a padded step.
        let uyvy = Image {
            width: 2,
            height: 1,
            encoding: "yuv422".into(),
            step: 4,
            data: ImageData(vec![10, 20, 30, 40]),
            ..Image::default()
        };
        assert_eq!(decode_gray(&uyvy).unwrap().as_raw(), &vec![20, 40]);
        let yuyv = Image {
            encoding: "yuv422_yuy2".into(),
            ..uyvy.clone()
        };
        assert_eq!(decode_gray(&yuyv).unwrap().as_raw(), &vec![10, 30]);
        let bgr = Image {
            width: 2,
            height: 2,
            encoding: "bgr8".into(),
            step: 8,
            data: ImageData(vec![
                255, 0, 0, 0, 0, 255, 9, 9, // blue, red, padding
                0, 255, 0, 255, 255, 255, 9, 9, // green, white, padding
            ]),
            ..Image::default()
        };
        assert_eq!(decode_gray(&bgr).unwrap().as_raw(), &vec![29, 76, 150, 255]);
    }

    #[test]
    fn malformed_messages_are_errors() {
        use crate::camera::decode::DecodeError;
        let good = encode_rgb(&test_rgb(4, 3), Encoding::Rgb8, Header::default()).unwrap();
        let with = |f: &dyn Fn(&mut Image)| {
            let mut m = good.clone();
            f(&mut m);
            decode_gray(&m).unwrap_err()
        };
        assert_eq!(
            with(&|m| m.encoding = "bayer_rggb8".into()),
            ImageError::UnknownEncoding {
                encoding: "bayer_rggb8".into()
            }
        );
        assert!(matches!(
            with(&|m| {
                m.width = 0;
            }),
            ImageError::Decode(DecodeError::Dimensions { .. })
        ));
        assert!(matches!(
            with(&|m| {
                m.step = 11;
                m.data.0.truncate(33);
            }),
            ImageError::Decode(DecodeError::Step { min: 12, .. })
        ));
        assert!(matches!(
            with(&|m| m.height = 4),
            ImageError::DataLength {
                expected: 48,
                actual: 36,
                ..
            }
        ));
        // More bytes than step x height is as wrong as fewer.
        assert!(matches!(
            with(&|m| m.data.0.push(0)),
            ImageError::DataLength { .. }
        ));
        assert!(matches!(
            with(&|m| {
                m.data.0.pop();
            }),
            ImageError::DataLength { .. }
        ));
        assert!(matches!(
            with(&|m| {
                m.encoding = "yuv422".into();
                m.width = 3;
                m.step = 6;
                m.data.0.truncate(18);
            }),
            ImageError::Decode(DecodeError::Dimensions { width: 3, .. })
        ));
        // Sizes whose product overflows 32 bits are compared in 64.
        assert!(matches!(
            with(&|m| {
                m.width = u32::MAX / 2;
                m.height = u32::MAX;
                m.step = u32::MAX;
            }),
            ImageError::DataLength { .. }
        ));
        assert!(matches!(
            with(&|m| {
                m.encoding = "mono8".into();
                m.width = 65536;
                m.height = 65536;
                m.step = 65536;
            }),
            ImageError::DataLength { .. }
        ));
        assert!(matches!(
            encode_rgb(&test_rgb(3, 2), Encoding::Yuyv, Header::default()),
            Err(ImageError::OddWidth { width: 3, .. })
        ));
        // A long encoding name is cut in the error.
        let long = with(&|m| m.encoding = "x".repeat(10_000));
        assert!(long.to_string().len() < 200, "{long}");
    }
}
