//! `hvs camera record`: a V4L2 camera's frames to a frame directory (`hvs replay` reads it).

use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use hvs_control::camera::Intrinsics;
use hvs_hardware::camera::decode::Crop;
use hvs_hardware::camera::v4l2::{PixelFormat, V4l2Camera, V4l2Config};

use crate::cli::CameraRecordArgs;
use crate::frames::FrameWriter;

/// `WIDTHxHEIGHT`.
fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
        .filter(|&(w, h): &(u32, u32)| (1..=16384).contains(&w) && (1..=16384).contains(&h));
    parsed.with_context(|| format!("--size `{text}`: expected WIDTHxHEIGHT, 1 to 16384 px each"))
}

/// Runs `hvs camera record`.
pub fn run(args: &CameraRecordArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let (width, height) = parse_size(&args.size)?;
    let format = PixelFormat::parse(&args.format).with_context(|| {
        format!(
            "--format `{}`: expected yuyv, uyvy, mjpeg or grey",
            args.format
        )
    })?;
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration must be a positive number of seconds, got {d}");
    }
    let crop = if args.left_eye {
        Crop::LeftHalf
    } else {
        Crop::Whole
    };
    if args.left_eye && width % 2 != 0 {
        bail!("--left-eye needs an even width, got {width}");
    }
    let config = V4l2Config {
        device: args.device.clone(),
        width,
        height,
        format,
        fps: args.fps,
        crop,
        buffers: 4,
    };
    // Recording needs no calibration: these only carry the frames' size.
    let out_width = crop.width(width);
    let size_only = Intrinsics::new(
        f64::from(out_width),
        f64::from(out_width),
        f64::from(out_width) / 2.0,
        f64::from(height) / 2.0,
        out_width,
        height,
    )?;
    let interrupt = hvs_runtime::interrupt_flag()?;
    let clock = Instant::now();
    let mut camera = V4l2Camera::open(&config, size_only, clock)?;
    let mut writer = FrameWriter::create(&args.frames, args.force)?;
    writeln!(
        out,
        "hvs camera record: {} at {width}x{height} {}{}, to {} (Ctrl-C stops)",
        args.device.display(),
        args.format,
        if args.left_eye { ", left eye" } else { "" },
        args.frames.display()
    )?;
    let (mut written, mut last_report) = (0usize, Instant::now());
    while !interrupt.load(Ordering::SeqCst)
        && args.count.is_none_or(|n| written < n)
        && args
            .duration
            .is_none_or(|d| clock.elapsed().as_secs_f64() < d)
    {
        // A camera that stops delivering is an error, not a hang.
        let Some(frame) = camera.read()? else {
            if clock.elapsed() > Duration::from_secs(5) && written == 0 {
                bail!("{}: no frame in 5 s", args.device.display());
            }
            std::thread::sleep(Duration::from_millis(2));
            continue;
        };
        writer.write_grey(written, frame.stamp_secs, &frame.image)?;
        written += 1;
        if last_report.elapsed() > Duration::from_secs(1) {
            writeln!(out, "  {written} frames, {} dropped", camera.dropped())?;
            last_report = Instant::now();
        }
    }
    writeln!(
        out,
        "  wrote {written} frames to {} ({} dropped by the reader); replay them with `hvs replay {}`",
        args.frames.display(),
        camera.dropped(),
        args.frames.display()
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_size;

    #[test]
    fn sizes_parse_and_bad_ones_are_named() {
        assert_eq!(parse_size("2560x720").ok(), Some((2560, 720)));
        assert_eq!(parse_size("640X480").ok(), Some((640, 480)));
        for bad in ["1280", "0x720", "1280x", "axb", "99999x10"] {
            let e = parse_size(bad).expect_err(bad).to_string();
            assert!(e.contains(bad) && e.contains("WIDTHxHEIGHT"), "{e}");
        }
    }
}
