//! Camera frame formats to the grey image the detector reads: packed YUV 4:2:2 (YUYV as UVC
//! cameras send it, UYVY as `sensor_msgs/Image` `yuv422` is), Motion-JPEG (UVC MJPEG frames
//! usually lack Huffman tables: the standard ones are inserted), with an optional crop (the
//! left eye of a side-by-side stereo frame, as the ZED sends in UVC mode).

use image::GrayImage;

/// Where a decoded frame is cropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Crop {
    /// The whole frame.
    #[default]
    Whole,
    /// The left half (the left eye of a side-by-side stereo pair).
    LeftHalf,
}

impl Crop {
    /// The output width of a frame `width` wide.
    pub fn width(self, width: u32) -> u32 {
        match self {
            Self::Whole => width,
            Self::LeftHalf => width / 2,
        }
    }
}

/// A packed YUV 4:2:2 layout: which bytes carry the luma.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Yuv422 {
    /// Y0 U Y1 V (V4L2 `YUYV`, ROS `yuv422_yuy2`).
    Yuyv,
    /// U Y0 V Y1 (V4L2 `UYVY`, ROS `yuv422`).
    Uyvy,
}

/// Why a frame could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The frame's size does not fit its declared dimensions.
    #[error(
        "{format} frame of {width}x{height} with a row step of {step} bytes needs {needed} bytes, got {got}"
    )]
    Size {
        /// The format.
        format: &'static str,
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// Bytes per row.
        step: usize,
        /// Bytes needed.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// A row step shorter than a row of pixels.
    #[error("{format} frame {width} px wide needs a row step of at least {min} bytes, got {step}")]
    Step {
        /// The format.
        format: &'static str,
        /// Width (px).
        width: u32,
        /// The row step.
        step: usize,
        /// The least it can be.
        min: usize,
    },
    /// A dimension that is zero, or odd where 4:2:2 pairs pixels.
    #[error("{format} frame of {width}x{height}: {why}")]
    Dimensions {
        /// The format.
        format: &'static str,
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// What is wrong.
        why: &'static str,
    },
    /// Not a JPEG, or a broken one.
    #[error("MJPEG frame: {0}")]
    Jpeg(String),
}

fn check(
    format: &'static str,
    data: &[u8],
    width: u32,
    height: u32,
    bytes_per_pixel: usize,
    step: usize,
) -> Result<(), DecodeError> {
    if width == 0 || height == 0 {
        return Err(DecodeError::Dimensions {
            format,
            width,
            height,
            why: "empty",
        });
    }
    let min = width as usize * bytes_per_pixel;
    if step < min {
        return Err(DecodeError::Step {
            format,
            width,
            step,
            min,
        });
    }
    let needed = step * (height as usize - 1) + min;
    if data.len() < needed {
        return Err(DecodeError::Size {
            format,
            width,
            height,
            step,
            needed,
            got: data.len(),
        });
    }
    Ok(())
}

/// The luma of a packed 4:2:2 frame `width` x `height` with rows `step` bytes apart.
pub fn grey_from_yuv422(
    data: &[u8],
    layout: Yuv422,
    width: u32,
    height: u32,
    step: usize,
    crop: Crop,
) -> Result<GrayImage, DecodeError> {
    let format = match layout {
        Yuv422::Yuyv => "YUYV",
        Yuv422::Uyvy => "UYVY",
    };
    check(format, data, width, height, 2, step)?;
    if !width.is_multiple_of(2) {
        return Err(DecodeError::Dimensions {
            format,
            width,
            height,
            why: "4:2:2 needs an even width",
        });
    }
    let offset = match layout {
        Yuv422::Yuyv => 0,
        Yuv422::Uyvy => 1,
    };
    let out_width = crop.width(width);
    let mut out = Vec::with_capacity(out_width as usize * height as usize);
    for row in data.chunks(step).take(height as usize) {
        out.extend(
            row[offset..2 * out_width as usize]
                .iter()
                .step_by(2)
                .copied(),
        );
    }
    image_of(out_width, height, out)
}

/// A grey frame of one byte per pixel (`mono8`), rows `step` bytes apart.
pub fn grey_from_mono8(
    data: &[u8],
    width: u32,
    height: u32,
    step: usize,
    crop: Crop,
) -> Result<GrayImage, DecodeError> {
    check("mono8", data, width, height, 1, step)?;
    let out_width = crop.width(width) as usize;
    let mut out = Vec::with_capacity(out_width * height as usize);
    for row in data.chunks(step).take(height as usize) {
        out.extend_from_slice(&row[..out_width]);
    }
    image_of(out_width as u32, height, out)
}

/// The channel order of a 3-byte colour frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rgb {
    /// Red, green, blue (`rgb8`).
    Rgb,
    /// Blue, green, red (`bgr8`).
    Bgr,
}

/// The ITU-R BT.601 luma of a pixel as OpenCV's `cvtColor` to grey computes it (which
/// `cv_bridge` uses): 0.299 R + 0.587 G + 0.114 B in 14-bit fixed point, rounded.
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    let y = (u32::from(r) * 4899 + u32::from(g) * 9617 + u32::from(b) * 1868 + 8192) >> 14;
    // At most (16384 * 255 + 8192) >> 14 = 255.
    u8::try_from(y).unwrap_or(u8::MAX)
}

/// The luma ([`luma`]) of a 3-byte colour frame.
pub fn grey_from_rgb(
    data: &[u8],
    order: Rgb,
    width: u32,
    height: u32,
    step: usize,
    crop: Crop,
) -> Result<GrayImage, DecodeError> {
    let format = match order {
        Rgb::Rgb => "rgb8",
        Rgb::Bgr => "bgr8",
    };
    check(format, data, width, height, 3, step)?;
    let out_width = crop.width(width) as usize;
    let (r, b) = match order {
        Rgb::Rgb => (0, 2),
        Rgb::Bgr => (2, 0),
    };
    let mut out = Vec::with_capacity(out_width * height as usize);
    for row in data.chunks(step).take(height as usize) {
        out.extend(
            row[..3 * out_width]
                .chunks_exact(3)
                .map(|p| luma(p[r], p[1], p[b])),
        );
    }
    image_of(out_width as u32, height, out)
}

fn image_of(width: u32, height: u32, data: Vec<u8>) -> Result<GrayImage, DecodeError> {
    GrayImage::from_raw(width, height, data).ok_or(DecodeError::Dimensions {
        format: "grey",
        width,
        height,
        why: "buffer size mismatch",
    })
}

/// The JPEG standard's Huffman tables (ITU T.81 Annex K.3), as four DHT segments: what a
/// UVC camera's MJPEG frames leave out.
pub const STANDARD_HUFFMAN_TABLES: [u8; 432] = [
    0xff, 0xc4, 0x00, 0x1f, 0x00, 0x00, 0x01, 0x05, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a,
    0x0b, 0xff, 0xc4, 0x00, 0xb5, 0x10, 0x00, 0x02, 0x01, 0x03, 0x03, 0x02, 0x04, 0x03, 0x05, 0x05,
    0x04, 0x04, 0x00, 0x00, 0x01, 0x7d, 0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31,
    0x41, 0x06, 0x13, 0x51, 0x61, 0x07, 0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42,
    0xb1, 0xc1, 0x15, 0x52, 0xd1, 0xf0, 0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18,
    0x19, 0x1a, 0x25, 0x26, 0x27, 0x28, 0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43,
    0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63,
    0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83,
    0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a,
    0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8,
    0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6,
    0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf1, 0xf2,
    0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa, 0xff, 0xc4, 0x00, 0x1f, 0x01, 0x00, 0x03, 0x01,
    0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x02,
    0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a, 0x0b, 0xff, 0xc4, 0x00, 0xb5, 0x11, 0x00, 0x02,
    0x01, 0x02, 0x04, 0x04, 0x03, 0x04, 0x07, 0x05, 0x04, 0x04, 0x00, 0x01, 0x02, 0x77, 0x00, 0x01,
    0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71, 0x13, 0x22,
    0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33, 0x52, 0xf0, 0x15, 0x62,
    0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18, 0x19, 0x1a, 0x26, 0x27, 0x28,
    0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4a,
    0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a,
    0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89,
    0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7,
    0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5,
    0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe2, 0xe3,
    0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa,
];

/// The frame with the standard Huffman tables inserted before its first scan when it has none
/// (borrowed as it is otherwise).
pub fn with_huffman_tables(jpeg: &[u8]) -> Result<std::borrow::Cow<'_, [u8]>, DecodeError> {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return Err(DecodeError::Jpeg("no JPEG start-of-image marker".into()));
    }
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        if jpeg[i] != 0xFF {
            return Err(DecodeError::Jpeg(format!("no marker at byte {i}")));
        }
        let marker = jpeg[i + 1];
        match marker {
            // Fill bytes.
            0xFF => {
                i += 1;
                continue;
            }
            0xC4 => return Ok(std::borrow::Cow::Borrowed(jpeg)),
            0xDA => {
                let mut out = Vec::with_capacity(jpeg.len() + STANDARD_HUFFMAN_TABLES.len());
                out.extend_from_slice(&jpeg[..i]);
                out.extend_from_slice(&STANDARD_HUFFMAN_TABLES);
                out.extend_from_slice(&jpeg[i..]);
                return Ok(std::borrow::Cow::Owned(out));
            }
            _ => {}
        }
        let len = usize::from(jpeg[i + 2]) << 8 | usize::from(jpeg[i + 3]);
        if len < 2 {
            return Err(DecodeError::Jpeg(format!(
                "segment 0xFF{marker:02X} at byte {i} has length {len}"
            )));
        }
        i += 2 + len;
    }
    Err(DecodeError::Jpeg(
        "no scan (start-of-scan marker) in the frame".into(),
    ))
}

/// The luma of a Motion-JPEG frame (tables inserted where missing).
pub fn grey_from_mjpeg(jpeg: &[u8], crop: Crop) -> Result<GrayImage, DecodeError> {
    let jpeg = with_huffman_tables(jpeg)?;
    let decoded = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
        .map_err(|e| DecodeError::Jpeg(e.to_string()))?
        .into_luma8();
    match crop {
        Crop::Whole => Ok(decoded),
        Crop::LeftHalf => {
            let (w, h) = decoded.dimensions();
            Ok(image::imageops::crop_imm(&decoded, 0, 0, w / 2, h).to_image())
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A test pattern: luma from position, chroma varying independently.
    fn luma(x: u32, y: u32) -> u8 {
        ((x * 7 + y * 13) % 251) as u8
    }

    fn yuv_frame(layout: Yuv422, width: u32, height: u32, pad: usize) -> (Vec<u8>, usize) {
        let step = 2 * width as usize + pad;
        let mut data = vec![0xEE; step * height as usize];
        for y in 0..height {
            for x in 0..width {
                let i = y as usize * step + 2 * x as usize;
                let chroma = (128 + x as i32 - y as i32).clamp(0, 255) as u8;
                match layout {
                    Yuv422::Yuyv => {
                        data[i] = luma(x, y);
                        data[i + 1] = chroma;
                    }
                    Yuv422::Uyvy => {
                        data[i] = chroma;
                        data[i + 1] = luma(x, y);
                    }
                }
            }
        }
        (data, step)
    }

    #[test]
    fn yuv422_frames_give_their_luma_with_padding_and_the_left_eye() {
        for layout in [Yuv422::Yuyv, Yuv422::Uyvy] {
            let (data, step) = yuv_frame(layout, 64, 6, 10);
            let grey = grey_from_yuv422(&data, layout, 64, 6, step, Crop::Whole).unwrap();
            assert_eq!(grey.dimensions(), (64, 6));
            assert!(
                grey.enumerate_pixels()
                    .all(|(x, y, p)| p.0[0] == luma(x, y))
            );
            let left = grey_from_yuv422(&data, layout, 64, 6, step, Crop::LeftHalf).unwrap();
            assert_eq!(left.dimensions(), (32, 6));
            assert!(
                left.enumerate_pixels()
                    .all(|(x, y, p)| p.0[0] == luma(x, y))
            );
        }
    }

    #[test]
    fn a_zed_side_by_side_hd720_frame_gives_the_left_eye() {
        // 2560x720 YUYV, as the ZED sends at HD720: the left eye bright, the right dark.
        let (w, h) = (2560u32, 720u32);
        let mut data = vec![0u8; 2 * (w * h) as usize];
        for (i, px) in data.chunks_exact_mut(2).enumerate() {
            let x = i as u32 % w;
            px[0] = if x < w / 2 { 200 } else { 20 };
            px[1] = 128;
        }
        let left =
            grey_from_yuv422(&data, Yuv422::Yuyv, w, h, 2 * w as usize, Crop::LeftHalf).unwrap();
        assert_eq!(left.dimensions(), (1280, 720));
        assert!(left.pixels().all(|p| p.0[0] == 200));
    }

    #[test]
    fn colour_frames_give_opencv_luma() {
        // cv2.cvtColor(..., COLOR_RGB2GRAY) of these pixels: 76, 150, 29, 255, 0, 128.
        let pixels: [[u8; 3]; 6] = [
            [255, 0, 0],
            [0, 255, 0],
            [0, 0, 255],
            [255, 255, 255],
            [0, 0, 0],
            [128, 128, 128],
        ];
        let rgb: Vec<u8> = pixels.iter().flatten().copied().collect();
        let bgr: Vec<u8> = pixels.iter().flat_map(|p| [p[2], p[1], p[0]]).collect();
        let expected = [76, 150, 29, 255, 0, 128];
        let a = grey_from_rgb(&rgb, Rgb::Rgb, 6, 1, 18, Crop::Whole).unwrap();
        let b = grey_from_rgb(&bgr, Rgb::Bgr, 6, 1, 18, Crop::Whole).unwrap();
        assert_eq!(a.as_raw(), &expected);
        assert_eq!(b.as_raw(), &expected);
    }

    #[test]
    fn malformed_frames_are_errors() {
        let (data, step) = yuv_frame(Yuv422::Yuyv, 64, 6, 0);
        let short = &data[..data.len() - 1];
        assert!(matches!(
            grey_from_yuv422(short, Yuv422::Yuyv, 64, 6, step, Crop::Whole),
            Err(DecodeError::Size {
                needed: 768,
                got: 767,
                ..
            })
        ));
        assert!(matches!(
            grey_from_yuv422(&data, Yuv422::Yuyv, 64, 6, 100, Crop::Whole),
            Err(DecodeError::Step { min: 128, .. })
        ));
        assert!(matches!(
            grey_from_yuv422(&data, Yuv422::Yuyv, 63, 6, 128, Crop::Whole),
            Err(DecodeError::Dimensions { .. })
        ));
        assert!(grey_from_mono8(&[], 0, 0, 0, Crop::Whole).is_err());
        assert!(grey_from_rgb(&[0; 8], Rgb::Rgb, 3, 1, 9, Crop::Whole).is_err());
        for bad in [
            &b""[..],
            b"not a jpeg",
            b"\xff\xd8\xff\xe0\x00\x01",
            b"\xff\xd8\xff\xe0\x00\x10",
        ] {
            assert!(grey_from_mjpeg(bad, Crop::Whole).is_err(), "{bad:?}");
        }
    }

    /// A JPEG as a UVC camera sends it: its Huffman tables stripped. The encoder writes the
    /// standard tables, so with them put back it decodes to the same pixels.
    #[test]
    fn mjpeg_without_huffman_tables_decodes_as_with_them() {
        let rgb = image::RgbImage::from_fn(96, 48, |x, y| {
            image::Rgb([luma(x, y), (x * 3) as u8, (y * 5) as u8])
        });
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85)
            .encode_image(&rgb)
            .unwrap();
        let mut stripped = Vec::new();
        let mut i = 2;
        stripped.extend_from_slice(&jpeg[..2]);
        let mut tables = 0;
        while jpeg[i + 1] != 0xDA {
            let len = usize::from(jpeg[i + 2]) << 8 | usize::from(jpeg[i + 3]);
            if jpeg[i + 1] == 0xC4 {
                tables += 1;
            } else {
                stripped.extend_from_slice(&jpeg[i..i + 2 + len]);
            }
            i += 2 + len;
        }
        stripped.extend_from_slice(&jpeg[i..]);
        assert!(tables > 0, "the encoder wrote Huffman tables");
        assert!(
            image::load_from_memory(&stripped).is_err(),
            "no decoder guesses them"
        );
        let full = grey_from_mjpeg(&jpeg, Crop::Whole).unwrap();
        let restored = grey_from_mjpeg(&stripped, Crop::Whole).unwrap();
        assert_eq!(full.as_raw(), restored.as_raw());
        let left = grey_from_mjpeg(&stripped, Crop::LeftHalf).unwrap();
        assert_eq!(left.dimensions(), (48, 48));
    }
}
