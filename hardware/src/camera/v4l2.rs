//! V4L2 capture (UVC cameras on Linux): memory-mapped streaming of YUYV, UYVY, MJPEG or grey
//! frames, decoded to grey ([`super::decode`]), stamped with the driver's capture time on the
//! session clock. Implements [`Camera`].
//!
//! The device I/O is kept thin: `VIDIOC_QUERYCAP`, `VIDIOC_S_FMT`, `VIDIOC_S_PARM`,
//! `VIDIOC_REQBUFS`, `VIDIOC_QUERYBUF` + `mmap`, `VIDIOC_QBUF` / `VIDIOC_DQBUF` (non-blocking)
//! and `VIDIOC_STREAMON` / `VIDIOC_STREAMOFF`. The structures and request numbers below are
//! checked against the kernel's `linux/videodev2.h` (x86-64) by the tests, from
//! `hardware/tests/v4l2/reference.txt`, which `hardware/tests/v4l2/probe.c` printed.
//!
//! The paper's ZED in UVC mode sends both eyes side by side (2560x720 YUYV at HD720): open it
//! at that size with [`Crop::LeftHalf`] to get the left eye's 1280x720.
//!
//! The one module of hvs with `unsafe` code (the workspace denies it elsewhere): system calls
//! on the device's descriptor and its mapped buffers, each block with its reason.
#![allow(unsafe_code)]

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt as _;
use std::path::PathBuf;
use std::time::Instant;

use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use hvs_control::robot::{Camera, Frame};

use super::decode::{self, Crop, DecodeError, Yuv422};

mod sys;

/// The pixel formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// `YUYV` (most UVC cameras, the ZED).
    Yuyv,
    /// `UYVY`.
    Uyvy,
    /// `MJPG`: Motion-JPEG (UVC frames often lack Huffman tables: the standard ones are used).
    Mjpeg,
    /// `GREY`: 8-bit luma.
    Grey,
}

impl PixelFormat {
    /// The V4L2 four-character code.
    pub const fn fourcc(self) -> u32 {
        let c = match self {
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Uyvy => *b"UYVY",
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Grey => *b"GREY",
        };
        u32::from_le_bytes(c)
    }

    /// The format named `name` (`yuyv`, `uyvy`, `mjpeg`, `grey`).
    pub fn parse(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "yuyv" => Some(PixelFormat::Yuyv),
            "uyvy" => Some(PixelFormat::Uyvy),
            "mjpeg" | "mjpg" => Some(PixelFormat::Mjpeg),
            "grey" | "gray" | "mono8" => Some(PixelFormat::Grey),
            _ => None,
        }
    }
}

/// A four-character code as text (`YUYV`), for messages.
pub fn fourcc_name(code: u32) -> String {
    code.to_le_bytes()
        .iter()
        .map(|&b| if b.is_ascii_graphic() { b as char } else { '?' })
        .collect()
}

/// What to open.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Config {
    /// The device (`/dev/video0`).
    pub device: PathBuf,
    /// The frame size the device is asked for (px; both eyes for a side-by-side stereo camera).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// The pixel format asked for.
    pub format: PixelFormat,
    /// Frames per second asked for (`None`: the driver's current rate).
    pub fps: Option<u32>,
    /// The left half only (a side-by-side stereo camera's left eye).
    pub crop: Crop,
    /// Driver buffers (2 to 32).
    pub buffers: u32,
}

impl Default for V4l2Config {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/video0"),
            width: 1280,
            height: 720,
            format: PixelFormat::Yuyv,
            fps: None,
            crop: Crop::Whole,
            buffers: 4,
        }
    }
}

/// Why a V4L2 camera cannot be opened or read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum V4l2Error {
    /// The device cannot be opened.
    #[error("cannot open {device}: {message}")]
    Open {
        /// The device.
        device: PathBuf,
        /// What the system said, and what to do.
        message: String,
    },
    /// The file is not a V4L2 video capture device.
    #[error("{device} is not a V4L2 video capture device: {message}")]
    NotACapture {
        /// The device.
        device: PathBuf,
        /// Why.
        message: String,
    },
    /// The device does not give the size or format asked for.
    #[error(
        "{device} gives {got_width}x{got_height} {got_format} when asked for {width}x{height} {format}: \
         choose a mode it has (`v4l2-ctl --list-formats-ext -d {device}`)"
    )]
    Mode {
        /// The device.
        device: PathBuf,
        /// Asked.
        width: u32,
        /// Asked.
        height: u32,
        /// Asked.
        format: String,
        /// Given.
        got_width: u32,
        /// Given.
        got_height: u32,
        /// Given.
        got_format: String,
    },
    /// A request the device refused.
    #[error("{device}: {request} failed: {message}")]
    Ioctl {
        /// The device.
        device: PathBuf,
        /// The request (`VIDIOC_DQBUF`, `mmap`, ...).
        request: &'static str,
        /// What the system said.
        message: String,
    },
    /// A frame that does not decode.
    #[error("{device}: frame {sequence}: {source}")]
    Decode {
        /// The device.
        device: PathBuf,
        /// The driver's frame counter.
        sequence: u32,
        /// Why.
        source: DecodeError,
    },
    /// A setting out of range.
    #[error("invalid V4L2 setting: {0}")]
    Config(String),
}

/// A V4L2 capture device, streaming; implements [`Camera`].
#[derive(Debug)]
pub struct V4l2Camera {
    device: PathBuf,
    fd: libc::c_int,
    buffers: Vec<Mapping>,
    format: PixelFormat,
    width: u32,
    height: u32,
    bytes_per_line: usize,
    crop: Crop,
    intrinsics: Intrinsics,
    distortion: Option<Distortion>,
    /// CLOCK_MONOTONIC (s) at the session clock's zero.
    monotonic_at_zero: f64,
    /// The capture time of the newest frame read (s, session clock).
    newest_stamp_secs: Option<f64>,
    /// Frames dequeued but older than a newer one in the same call.
    dropped: u64,
}

#[derive(Debug)]
struct Mapping {
    ptr: *mut libc::c_void,
    len: usize,
}

// SAFETY: a mapping of the device's buffer that only its camera reads, through `&mut self`;
// the memory has no thread affinity, so the camera may move to another thread.
unsafe impl Send for Mapping {}

impl V4l2Camera {
    /// Opens and starts `config.device`; frames are stamped on the session clock that started
    /// at `clock`. `intrinsics` are those of the decoded (cropped) frames.
    pub fn open(
        config: &V4l2Config,
        intrinsics: Intrinsics,
        clock: Instant,
    ) -> Result<Self, V4l2Error> {
        if !(2..=32).contains(&config.buffers) {
            return Err(V4l2Error::Config(format!(
                "buffers must be 2 to 32, got {}",
                config.buffers
            )));
        }
        let out_width = config.crop.width(config.width);
        if (intrinsics.width, intrinsics.height) != (out_width, config.height) {
            return Err(V4l2Error::Config(format!(
                "the intrinsics are for {}x{} images, the camera gives {out_width}x{}{}",
                intrinsics.width,
                intrinsics.height,
                config.height,
                if config.crop == Crop::LeftHalf {
                    " (the left half)"
                } else {
                    ""
                }
            )));
        }
        let device = config.device.clone();
        let path = CString::new(device.as_os_str().as_bytes()).map_err(|_| V4l2Error::Open {
            device: device.clone(),
            message: "the path has a NUL byte".into(),
        })?;
        // SAFETY: a valid NUL-terminated path; the descriptor is owned by the camera.
        let fd = unsafe { libc::open(path.as_ptr(), libc::O_RDWR | libc::O_NONBLOCK) };
        if fd < 0 {
            let e = std::io::Error::last_os_error();
            let hint = match e.raw_os_error() {
                Some(libc::ENOENT) => " (no such device: `ls /dev/video*` lists the cameras)",
                Some(libc::EACCES) => " (add the user to the `video` group)",
                Some(libc::EBUSY) => " (another program is using the camera)",
                _ => "",
            };
            return Err(V4l2Error::Open {
                device,
                message: format!("{e}{hint}"),
            });
        }
        // From here the descriptor (and later the mappings) are released by Drop.
        let mut camera = Self {
            device,
            fd,
            buffers: Vec::new(),
            format: config.format,
            width: config.width,
            height: config.height,
            bytes_per_line: 0,
            crop: config.crop,
            intrinsics,
            distortion: None,
            monotonic_at_zero: monotonic_now() - clock.elapsed().as_secs_f64(),
            newest_stamp_secs: None,
            dropped: 0,
        };
        camera.start(config)?;
        Ok(camera)
    }

    /// The frames' lens distortion (the servo loop undistorts the detected points).
    #[must_use]
    pub fn with_distortion(mut self, distortion: Option<Distortion>) -> Self {
        self.distortion = distortion;
        self
    }

    /// The device.
    pub fn device(&self) -> &std::path::Path {
        &self.device
    }

    /// Stamps the frames from now on on the session clock that started at `clock`.
    pub fn set_clock(&mut self, clock: Instant) {
        self.monotonic_at_zero = monotonic_now() - clock.elapsed().as_secs_f64();
        self.newest_stamp_secs = None;
    }

    /// Frames the driver delivered that were replaced by a newer one before the loop read them.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn start(&mut self, config: &V4l2Config) -> Result<(), V4l2Error> {
        let mut cap = sys::Capability::default();
        self.ioctl(sys::VIDIOC_QUERYCAP, "VIDIOC_QUERYCAP", &mut cap)
            .map_err(|e| V4l2Error::NotACapture {
                device: self.device.clone(),
                message: match e {
                    V4l2Error::Ioctl { message, .. } => message,
                    other => other.to_string(),
                },
            })?;
        let caps = if cap.capabilities & sys::CAP_DEVICE_CAPS != 0 {
            cap.device_caps
        } else {
            cap.capabilities
        };
        if caps & sys::CAP_VIDEO_CAPTURE == 0 || caps & sys::CAP_STREAMING == 0 {
            return Err(V4l2Error::NotACapture {
                device: self.device.clone(),
                message: format!(
                    "`{}` ({}) does not stream video capture (capabilities {caps:#x})",
                    cstr(&cap.card),
                    cstr(&cap.driver)
                ),
            });
        }
        let mut format = sys::Format {
            kind: sys::BUF_TYPE_VIDEO_CAPTURE,
            ..sys::Format::default()
        };
        format.pix.width = config.width;
        format.pix.height = config.height;
        format.pix.pixelformat = config.format.fourcc();
        format.pix.field = sys::FIELD_NONE;
        self.ioctl(sys::VIDIOC_S_FMT, "VIDIOC_S_FMT", &mut format)?;
        if (format.pix.width, format.pix.height, format.pix.pixelformat)
            != (config.width, config.height, config.format.fourcc())
        {
            return Err(V4l2Error::Mode {
                device: self.device.clone(),
                width: config.width,
                height: config.height,
                format: fourcc_name(config.format.fourcc()),
                got_width: format.pix.width,
                got_height: format.pix.height,
                got_format: fourcc_name(format.pix.pixelformat),
            });
        }
        self.bytes_per_line = format.pix.bytesperline as usize;
        if let Some(fps) = config.fps {
            let mut parm = sys::StreamParm {
                kind: sys::BUF_TYPE_VIDEO_CAPTURE,
                ..sys::StreamParm::default()
            };
            parm.capture.timeperframe = [1, fps.max(1)];
            self.ioctl(sys::VIDIOC_S_PARM, "VIDIOC_S_PARM", &mut parm)?;
        }
        let mut request = sys::RequestBuffers {
            count: config.buffers,
            kind: sys::BUF_TYPE_VIDEO_CAPTURE,
            memory: sys::MEMORY_MMAP,
            ..sys::RequestBuffers::default()
        };
        self.ioctl(sys::VIDIOC_REQBUFS, "VIDIOC_REQBUFS", &mut request)?;
        if request.count < 2 {
            return Err(V4l2Error::Ioctl {
                device: self.device.clone(),
                request: "VIDIOC_REQBUFS",
                message: format!("the driver gave {} buffers, 2 are needed", request.count),
            });
        }
        for index in 0..request.count {
            let mut buffer = sys::Buffer::capture(index);
            self.ioctl(sys::VIDIOC_QUERYBUF, "VIDIOC_QUERYBUF", &mut buffer)?;
            let len = buffer.length as usize;
            // SAFETY: maps the driver's buffer `index` at the offset it gave; unmapped in Drop.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    self.fd,
                    buffer.m as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(self.os_error("mmap"));
            }
            self.buffers.push(Mapping { ptr, len });
            self.ioctl(sys::VIDIOC_QBUF, "VIDIOC_QBUF", &mut buffer)?;
        }
        let mut kind = sys::BUF_TYPE_VIDEO_CAPTURE;
        self.ioctl(sys::VIDIOC_STREAMON, "VIDIOC_STREAMON", &mut kind)
    }

    /// The newest filled buffer (older ones given back), `None` when none is ready.
    fn newest_buffer(&mut self) -> Result<Option<sys::Buffer>, V4l2Error> {
        let mut newest: Option<sys::Buffer> = None;
        loop {
            let mut buffer = sys::Buffer::capture(0);
            // SAFETY: a valid descriptor and a buffer of the layout the request expects.
            let r = unsafe { libc::ioctl(self.fd, sys::VIDIOC_DQBUF as _, &mut buffer) };
            if r < 0 {
                let e = std::io::Error::last_os_error();
                match e.raw_os_error() {
                    Some(libc::EAGAIN) => return Ok(newest),
                    Some(libc::EINTR) => continue,
                    _ => return Err(self.os_error("VIDIOC_DQBUF")),
                }
            }
            if let Some(mut older) = newest.replace(buffer) {
                self.dropped += 1;
                self.ioctl(sys::VIDIOC_QBUF, "VIDIOC_QBUF", &mut older)?;
            }
        }
    }

    fn decode(&self, buffer: &sys::Buffer) -> Result<image::GrayImage, V4l2Error> {
        let mapping = self
            .buffers
            .get(buffer.index as usize)
            .ok_or_else(|| V4l2Error::Ioctl {
                device: self.device.clone(),
                request: "VIDIOC_DQBUF",
                message: format!("the driver returned buffer {}, unknown", buffer.index),
            })?;
        let used = (buffer.bytesused as usize).min(mapping.len);
        // SAFETY: the buffer is dequeued (the driver does not write it) and mapped for `len`.
        let data = unsafe { std::slice::from_raw_parts(mapping.ptr.cast::<u8>(), used) };
        let (w, h, step, crop) = (self.width, self.height, self.bytes_per_line, self.crop);
        match self.format {
            PixelFormat::Yuyv => decode::grey_from_yuv422(data, Yuv422::Yuyv, w, h, step, crop),
            PixelFormat::Uyvy => decode::grey_from_yuv422(data, Yuv422::Uyvy, w, h, step, crop),
            PixelFormat::Grey => decode::grey_from_mono8(data, w, h, step, crop),
            PixelFormat::Mjpeg => decode::grey_from_mjpeg(data, crop),
        }
        .map_err(|source| V4l2Error::Decode {
            device: self.device.clone(),
            sequence: buffer.sequence,
            source,
        })
    }

    /// The newest frame, `None` when no new one has come since the last call.
    pub fn read(&mut self) -> Result<Option<Frame>, V4l2Error> {
        let Some(mut buffer) = self.newest_buffer()? else {
            return Ok(None);
        };
        let decoded = self.decode(&buffer);
        // The buffer goes back to the driver whatever the decoding gave.
        self.ioctl(sys::VIDIOC_QBUF, "VIDIOC_QBUF", &mut buffer)?;
        let image = decoded?;
        let monotonic = buffer.timestamp[0] as f64 + buffer.timestamp[1] as f64 * 1e-6;
        let stamp_secs = session_stamp(
            buffer.flags,
            monotonic,
            self.monotonic_at_zero,
            monotonic_now(),
        );
        Ok(Some(Frame {
            stamp_secs,
            sequence: u64::from(buffer.sequence),
            image,
            colour: None,
        }))
    }

    fn ioctl<T>(&self, request: u64, name: &'static str, arg: &mut T) -> Result<(), V4l2Error> {
        loop {
            // SAFETY: `arg` has the layout of the request's argument (checked by the tests).
            let r = unsafe { libc::ioctl(self.fd, request as _, std::ptr::from_mut(arg)) };
            if r >= 0 {
                return Ok(());
            }
            if std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR) {
                return Err(self.os_error(name));
            }
        }
    }

    fn os_error(&self, request: &'static str) -> V4l2Error {
        let e = std::io::Error::last_os_error();
        let hint = if e.raw_os_error() == Some(libc::ENOTTY) {
            " (not a V4L2 device)"
        } else {
            ""
        };
        V4l2Error::Ioctl {
            device: self.device.clone(),
            request,
            message: format!("{e}{hint}"),
        }
    }
}

impl Drop for V4l2Camera {
    fn drop(&mut self) {
        if !self.buffers.is_empty() {
            let mut kind = sys::BUF_TYPE_VIDEO_CAPTURE;
            let _ = self.ioctl(sys::VIDIOC_STREAMOFF, "VIDIOC_STREAMOFF", &mut kind);
        }
        for m in self.buffers.drain(..) {
            // SAFETY: mapped in `start` with this length, not used after this.
            unsafe { libc::munmap(m.ptr, m.len) };
        }
        // SAFETY: the descriptor opened in `open`, closed once.
        unsafe { libc::close(self.fd) };
    }
}

impl Camera for V4l2Camera {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn distortion(&self) -> Option<Distortion> {
        self.distortion
    }

    /// The newest frame the driver has (read from it now), `None` when none is new.
    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        let frame = self.read().map_err(|e| {
            hvs_control::DeviceFault::new(
                hvs_control::DeviceKind::Camera,
                hvs_control::FaultKind::Other,
                "V4L2 camera",
                e.to_string(),
            )
        })?;
        if let Some(f) = &frame {
            self.newest_stamp_secs = Some(f.stamp_secs);
        }
        Ok(frame)
    }

    /// Since the newest frame read was captured.
    fn newest_frame_age_secs(&self, now_secs: f64) -> Option<f64> {
        self.newest_stamp_secs.map(|t| now_secs - t)
    }

    fn set_epoch(&mut self, epoch: Instant) {
        self.set_clock(epoch);
    }

    fn driver(&self) -> String {
        format!("V4L2 camera {}", self.device.display())
    }
}

/// A frame's capture time on the session clock: the driver's monotonic timestamp when the
/// buffer flags say it is one, else the time it was dequeued (`now`).
fn session_stamp(flags: u32, monotonic: f64, monotonic_at_zero: f64, now: f64) -> f64 {
    let clock = if flags & sys::BUF_FLAG_TIMESTAMP_MASK == sys::BUF_FLAG_TIMESTAMP_MONOTONIC
        && monotonic > 0.0
    {
        monotonic
    } else {
        now
    };
    clock - monotonic_at_zero
}

fn monotonic_now() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn cstr(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// `hardware/tests/v4l2/reference.txt`: what `probe.c` printed from the kernel's header.
    fn reference(key: &str) -> u64 {
        let text = include_str!("../../tests/v4l2/reference.txt");
        let value = text
            .split(|c: char| c.is_whitespace())
            .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
            .unwrap_or_else(|| panic!("{key} is not in reference.txt"));
        match value.strip_prefix("0x") {
            Some(hex) => u64::from_str_radix(hex, 16).unwrap(),
            None => value.parse().unwrap(),
        }
    }

    #[test]
    fn structures_and_requests_match_the_kernel_header() {
        use std::mem::offset_of;
        let sizes = [
            ("capability", size_of::<sys::Capability>()),
            ("format", size_of::<sys::Format>()),
            ("buffer", size_of::<sys::Buffer>()),
            ("requestbuffers", size_of::<sys::RequestBuffers>()),
            ("pix_format", size_of::<sys::PixFormat>()),
            ("streamparm", size_of::<sys::StreamParm>()),
        ];
        for (name, size) in sizes {
            assert_eq!(size as u64, reference(&format!("sizeof_{name}")), "{name}");
        }
        let offsets = [
            ("format.fmt", offset_of!(sys::Format, pix)),
            ("buffer.timestamp", offset_of!(sys::Buffer, timestamp)),
            ("buffer.sequence", offset_of!(sys::Buffer, sequence)),
            ("buffer.memory", offset_of!(sys::Buffer, memory)),
            ("buffer.m", offset_of!(sys::Buffer, m)),
            ("buffer.length", offset_of!(sys::Buffer, length)),
            ("buffer.request_fd", offset_of!(sys::Buffer, request_fd)),
            ("pix.bytesperline", offset_of!(sys::PixFormat, bytesperline)),
            ("cap.device_caps", offset_of!(sys::Capability, device_caps)),
            (
                "captureparm.timeperframe",
                offset_of!(sys::CaptureParm, timeperframe),
            ),
        ];
        for (name, offset) in offsets {
            assert_eq!(
                offset as u64,
                reference(&format!("offset_{name}")),
                "{name}"
            );
        }
        let requests = [
            ("VIDIOC_QUERYCAP", sys::VIDIOC_QUERYCAP),
            ("VIDIOC_S_FMT", sys::VIDIOC_S_FMT),
            ("VIDIOC_REQBUFS", sys::VIDIOC_REQBUFS),
            ("VIDIOC_QUERYBUF", sys::VIDIOC_QUERYBUF),
            ("VIDIOC_QBUF", sys::VIDIOC_QBUF),
            ("VIDIOC_DQBUF", sys::VIDIOC_DQBUF),
            ("VIDIOC_STREAMON", sys::VIDIOC_STREAMON),
            ("VIDIOC_STREAMOFF", sys::VIDIOC_STREAMOFF),
            ("VIDIOC_S_PARM", sys::VIDIOC_S_PARM),
        ];
        for (name, value) in requests {
            assert_eq!(value, reference(name), "{name}");
        }
        for (name, format) in [
            ("YUYV", PixelFormat::Yuyv),
            ("UYVY", PixelFormat::Uyvy),
            ("MJPG", PixelFormat::Mjpeg),
            ("GREY", PixelFormat::Grey),
        ] {
            assert_eq!(u64::from(format.fourcc()), reference(name), "{name}");
            assert_eq!(fourcc_name(format.fourcc()), name);
        }
        assert_eq!(u64::from(sys::CAP_STREAMING), reference("CAP_STREAMING"));
        assert_eq!(
            u64::from(sys::CAP_DEVICE_CAPS),
            reference("CAP_DEVICE_CAPS")
        );
        assert_eq!(
            u64::from(sys::BUF_FLAG_TIMESTAMP_MONOTONIC),
            reference("BUF_FLAG_TIMESTAMP_MONOTONIC")
        );
    }

    fn intrinsics(width: u32, height: u32) -> Intrinsics {
        Intrinsics {
            width,
            height,
            ..Intrinsics::default()
        }
    }

    #[test]
    fn missing_devices_and_files_that_are_not_cameras_are_named() {
        let missing = V4l2Config {
            device: "/dev/video-hvs-none".into(),
            ..V4l2Config::default()
        };
        let e = V4l2Camera::open(&missing, intrinsics(1280, 720), Instant::now()).unwrap_err();
        assert!(
            e.to_string().contains("/dev/video-hvs-none")
                && e.to_string().contains("ls /dev/video*"),
            "{e}"
        );
        // /dev/null opens but answers VIDIOC_QUERYCAP with ENOTTY.
        let null = V4l2Config {
            device: "/dev/null".into(),
            ..V4l2Config::default()
        };
        let e = V4l2Camera::open(&null, intrinsics(1280, 720), Instant::now()).unwrap_err();
        assert!(matches!(e, V4l2Error::NotACapture { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("/dev/null is not a V4L2 video capture device"),
            "{e}"
        );
        // Settings are checked before the device is touched.
        let zed = V4l2Config {
            width: 2560,
            crop: Crop::LeftHalf,
            ..missing.clone()
        };
        let e = V4l2Camera::open(&zed, intrinsics(2560, 720), Instant::now()).unwrap_err();
        assert!(
            e.to_string()
                .contains("the camera gives 1280x720 (the left half)"),
            "{e}"
        );
        let few = V4l2Config {
            buffers: 1,
            ..missing
        };
        let e = V4l2Camera::open(&few, intrinsics(1280, 720), Instant::now()).unwrap_err();
        assert!(e.to_string().contains("buffers must be 2 to 32"), "{e}");
    }

    #[test]
    fn stamps_are_the_drivers_monotonic_time_on_the_session_clock() {
        let mono = sys::BUF_FLAG_TIMESTAMP_MONOTONIC;
        // Exposed at monotonic 1000.25 s, the session began at 1000.0 s, read at 1000.30 s.
        assert!((session_stamp(mono, 1000.25, 1000.0, 1000.30) - 0.25).abs() < 1e-9);
        // An unknown clock (flags 0) or no stamp: the time it was read.
        assert!((session_stamp(0, 1000.25, 1000.0, 1000.30) - 0.30).abs() < 1e-9);
        assert!((session_stamp(mono, 0.0, 1000.0, 1000.30) - 0.30).abs() < 1e-9);
    }

    #[test]
    fn formats_parse_by_name() {
        assert_eq!(PixelFormat::parse("YUYV"), Some(PixelFormat::Yuyv));
        assert_eq!(PixelFormat::parse("mjpg"), Some(PixelFormat::Mjpeg));
        assert_eq!(PixelFormat::parse("gray"), Some(PixelFormat::Grey));
        assert_eq!(PixelFormat::parse("h264"), None);
    }
}
