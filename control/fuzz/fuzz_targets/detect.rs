//! The detector must never panic: any width, height and pixels.
//! Run: cd control/fuzz && cargo fuzz run detect
#![no_main]

use hvs_control::vision::{detect, DetectorConfig, MarkerModel};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let width = u32::from(u16::from_le_bytes([data[0], data[1]]) % 700);
    let height = u32::from(u16::from_le_bytes([data[2], data[3]]) % 500);
    let pixels = &data[4..];
    let n = (width * height) as usize;
    // Repeat the input to fill the frame, so short inputs still make whole images.
    let buf: Vec<u8> = if pixels.is_empty() { vec![0; n] } else { pixels.iter().copied().cycle().take(n).collect() };
    if let Some(img) = image::GrayImage::from_raw(width, height, buf) {
        let _ = detect(&img, &MarkerModel::default(), &DetectorConfig::default());
    }
});
