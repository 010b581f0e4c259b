//! The kernel's V4L2 structures and request numbers (`linux/videodev2.h`, 64-bit Linux),
//! checked against the header by the tests of `camera::v4l2`.

pub const VIDIOC_QUERYCAP: u64 = ior(b'V', 0, size_of::<Capability>());
pub const VIDIOC_S_FMT: u64 = iowr(b'V', 5, size_of::<Format>());
pub const VIDIOC_REQBUFS: u64 = iowr(b'V', 8, size_of::<RequestBuffers>());
pub const VIDIOC_QUERYBUF: u64 = iowr(b'V', 9, size_of::<Buffer>());
pub const VIDIOC_QBUF: u64 = iowr(b'V', 15, size_of::<Buffer>());
pub const VIDIOC_DQBUF: u64 = iowr(b'V', 17, size_of::<Buffer>());
pub const VIDIOC_STREAMON: u64 = iow(b'V', 18, size_of::<u32>());
pub const VIDIOC_STREAMOFF: u64 = iow(b'V', 19, size_of::<u32>());
pub const VIDIOC_S_PARM: u64 = iowr(b'V', 22, size_of::<StreamParm>());

pub const CAP_VIDEO_CAPTURE: u32 = 0x1;
pub const CAP_STREAMING: u32 = 0x0400_0000;
pub const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
pub const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
pub const MEMORY_MMAP: u32 = 1;
pub const FIELD_NONE: u32 = 1;
pub const BUF_FLAG_TIMESTAMP_MASK: u32 = 0xe000;
pub const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x2000;

// The _IOC encoding: direction (2 bits) << 30 | size (14 bits) << 16 | type << 8 | nr.
const fn ioc(dir: u64, kind: u8, nr: u64, size: usize) -> u64 {
    (dir << 30) | ((size as u64) << 16) | ((kind as u64) << 8) | nr
}
const fn ior(kind: u8, nr: u64, size: usize) -> u64 {
    ioc(2, kind, nr, size)
}
const fn iow(kind: u8, nr: u64, size: usize) -> u64 {
    ioc(1, kind, nr, size)
}
const fn iowr(kind: u8, nr: u64, size: usize) -> u64 {
    ioc(3, kind, nr, size)
}

/// `struct v4l2_capability`.
#[repr(C)]
#[derive(Debug, Default)]
pub struct Capability {
    pub driver: [u8; 16],
    pub card: [u8; 32],
    pub bus_info: [u8; 32],
    pub version: u32,
    pub capabilities: u32,
    pub device_caps: u32,
    pub reserved: [u32; 3],
}

/// `struct v4l2_pix_format`.
#[repr(C)]
#[derive(Debug, Default, Clone, Copy)]
pub struct PixFormat {
    pub width: u32,
    pub height: u32,
    pub pixelformat: u32,
    pub field: u32,
    pub bytesperline: u32,
    pub sizeimage: u32,
    pub colorspace: u32,
    pub private: u32,
    pub flags: u32,
    pub ycbcr_enc: u32,
    pub quantization: u32,
    pub xfer_func: u32,
}

/// `struct v4l2_format` with the `pix` member of its 200-byte union (8-byte aligned: the
/// union holds pointers).
#[repr(C)]
#[derive(Debug, Default, Clone, Copy)]
pub struct Format {
    pub kind: u32,
    pub _pad: u32,
    pub pix: PixFormat,
    pub _rest: [u64; 19],
}

/// `struct v4l2_requestbuffers`.
#[repr(C)]
#[derive(Debug, Default)]
pub struct RequestBuffers {
    pub count: u32,
    pub kind: u32,
    pub memory: u32,
    pub capabilities: u32,
    pub flags_reserved: u32,
}

/// `struct v4l2_buffer` (64-bit `struct timeval`; `m` as the mmap offset, the union's
/// widest member being a pointer).
#[repr(C)]
#[derive(Debug, Default, Clone, Copy)]
pub struct Buffer {
    pub index: u32,
    pub kind: u32,
    pub bytesused: u32,
    pub flags: u32,
    pub field: u32,
    pub _pad: u32,
    /// `tv_sec`, `tv_usec`.
    pub timestamp: [i64; 2],
    pub timecode: [u32; 4],
    pub sequence: u32,
    pub memory: u32,
    pub m: u64,
    pub length: u32,
    pub reserved2: u32,
    pub request_fd: u32,
    pub _pad2: u32,
}

impl Buffer {
    pub fn capture(index: u32) -> Self {
        Self {
            index,
            kind: BUF_TYPE_VIDEO_CAPTURE,
            memory: MEMORY_MMAP,
            ..Self::default()
        }
    }
}

/// `struct v4l2_captureparm`.
#[repr(C)]
#[derive(Debug, Default, Clone, Copy)]
pub struct CaptureParm {
    pub capability: u32,
    pub capturemode: u32,
    /// `numerator`, `denominator` (s).
    pub timeperframe: [u32; 2],
    pub extendedmode: u32,
    pub readbuffers: u32,
    pub reserved: [u32; 4],
}

/// `struct v4l2_streamparm` with the `capture` member of its 200-byte union.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct StreamParm {
    pub kind: u32,
    pub capture: CaptureParm,
    pub _rest: [u8; 200 - size_of::<CaptureParm>()],
}

impl Default for StreamParm {
    fn default() -> Self {
        Self {
            kind: 0,
            capture: CaptureParm::default(),
            _rest: [0; 200 - size_of::<CaptureParm>()],
        }
    }
}
