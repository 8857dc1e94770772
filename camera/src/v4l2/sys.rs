//! The kernel's V4L2 interface, as little of it as a streaming MJPEG capture needs: the structures of
//! `linux/videodev2.h` (64-bit layout), the ioctls, and memory-mapped buffers, behind safe functions. The only
//! unsafe code of the crate is here. The ioctl numbers encode the structures' sizes, so a structure of the wrong size
//! is refused by the kernel (`ENOTTY`); the unit tests pin the numbers to the kernel's, and the fields follow the
//! header's order (a review checked each offset against `videodev2.h`).
#![allow(unsafe_code)]

use std::num::NonZeroUsize;
use std::os::fd::{AsRawFd, BorrowedFd};
use std::ptr::NonNull;

use nix::libc::{c_int, c_ulong, c_void, timeval};

/// `V4L2_BUF_TYPE_VIDEO_CAPTURE`.
pub const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
/// `V4L2_MEMORY_MMAP`.
pub const MEMORY_MMAP: u32 = 1;
/// `V4L2_FIELD_NONE` (progressive).
pub const FIELD_NONE: u32 = 1;
/// `V4L2_CAP_VIDEO_CAPTURE`.
pub const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
/// `V4L2_CAP_STREAMING`.
pub const CAP_STREAMING: u32 = 0x0400_0000;
/// `V4L2_CAP_DEVICE_CAPS`: `device_caps` is filled in.
pub const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
/// `V4L2_PIX_FMT_MJPEG`.
pub const PIX_FMT_MJPEG: u32 = fourcc(*b"MJPG");

/// A pixel format's four-character code.
pub const fn fourcc(c: [u8; 4]) -> u32 {
    c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16 | (c[3] as u32) << 24
}

/// `struct v4l2_capability`.
#[repr(C)]
#[derive(Clone, Copy)]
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
#[derive(Clone, Copy, Default)]
pub struct PixFormat {
    pub width: u32,
    pub height: u32,
    pub pixelformat: u32,
    pub field: u32,
    pub bytesperline: u32,
    pub sizeimage: u32,
    pub colorspace: u32,
    pub priv_: u32,
    pub flags: u32,
    pub ycbcr_enc: u32,
    pub quantization: u32,
    pub xfer_func: u32,
}

/// The union of `struct v4l2_format` (its other members hold pointers: pointer-aligned).
#[repr(C)]
#[derive(Clone, Copy)]
pub union FormatUnion {
    pub pix: PixFormat,
    pub raw_data: [u8; 200],
    _align: [c_ulong; 0],
}

/// `struct v4l2_format`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Format {
    pub type_: u32,
    pub fmt: FormatUnion,
}

/// `struct v4l2_requestbuffers`.
#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct RequestBuffers {
    pub count: u32,
    pub type_: u32,
    pub memory: u32,
    pub capabilities: u32,
    pub flags: u8,
    pub reserved: [u8; 3],
}

/// `struct v4l2_timecode`.
#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct Timecode {
    pub type_: u32,
    pub flags: u32,
    pub frames: u8,
    pub seconds: u8,
    pub minutes: u8,
    pub hours: u8,
    pub userbits: [u8; 4],
}

/// The `m` union of `struct v4l2_buffer`.
#[repr(C)]
#[derive(Clone, Copy)]
pub union BufferM {
    pub offset: u32,
    pub userptr: c_ulong,
    pub planes: *mut c_void,
    pub fd: i32,
}

/// `struct v4l2_buffer`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Buffer {
    pub index: u32,
    pub type_: u32,
    pub bytesused: u32,
    pub flags: u32,
    pub field: u32,
    pub timestamp: timeval,
    pub timecode: Timecode,
    pub sequence: u32,
    pub memory: u32,
    pub m: BufferM,
    pub length: u32,
    pub reserved2: u32,
    pub request_fd: i32,
}

impl Buffer {
    /// A capture buffer of memory-mapped I/O, index `index`.
    pub fn mmap(index: u32) -> Self {
        Self {
            index,
            type_: BUF_TYPE_VIDEO_CAPTURE,
            bytesused: 0,
            flags: 0,
            field: 0,
            timestamp: timeval { tv_sec: 0, tv_usec: 0 },
            timecode: Timecode::default(),
            sequence: 0,
            memory: MEMORY_MMAP,
            m: BufferM { offset: 0 },
            length: 0,
            reserved2: 0,
            request_fd: 0,
        }
    }

    /// The buffer's offset for `mmap` (as `VIDIOC_QUERYBUF` filled it in).
    pub fn offset(&self) -> u32 {
        // SAFETY: every member of the union is plain data; for MMAP buffers the kernel writes `offset`.
        unsafe { self.m.offset }
    }
}

/// `struct v4l2_fract`.
#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct Fract {
    pub numerator: u32,
    pub denominator: u32,
}

/// `struct v4l2_captureparm`.
#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct CaptureParm {
    pub capability: u32,
    pub capturemode: u32,
    pub timeperframe: Fract,
    pub extendedmode: u32,
    pub readbuffers: u32,
    pub reserved: [u32; 4],
}

/// The union of `struct v4l2_streamparm`.
#[repr(C)]
#[derive(Clone, Copy)]
pub union StreamParmUnion {
    pub capture: CaptureParm,
    pub raw_data: [u8; 200],
}

/// `struct v4l2_streamparm`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct StreamParm {
    pub type_: u32,
    pub parm: StreamParmUnion,
}

mod ioctls {
    use super::*;
    nix::ioctl_read!(querycap, b'V', 0, Capability);
    nix::ioctl_readwrite!(s_fmt, b'V', 5, Format);
    nix::ioctl_readwrite!(reqbufs, b'V', 8, RequestBuffers);
    nix::ioctl_readwrite!(querybuf, b'V', 9, Buffer);
    nix::ioctl_readwrite!(qbuf, b'V', 15, Buffer);
    nix::ioctl_readwrite!(dqbuf, b'V', 17, Buffer);
    nix::ioctl_write_ptr!(streamon, b'V', 18, c_int);
    nix::ioctl_write_ptr!(streamoff, b'V', 19, c_int);
    nix::ioctl_readwrite!(s_parm, b'V', 22, StreamParm);
}

fn zeroed_capability() -> Capability {
    Capability {
        driver: [0; 16],
        card: [0; 32],
        bus_info: [0; 32],
        version: 0,
        capabilities: 0,
        device_caps: 0,
        reserved: [0; 3],
    }
}

/// `VIDIOC_QUERYCAP`.
pub fn query_capability(fd: BorrowedFd<'_>) -> nix::Result<Capability> {
    let mut cap = zeroed_capability();
    // SAFETY: `cap` is a valid, writable `struct v4l2_capability` for the call's duration.
    unsafe { ioctls::querycap(fd.as_raw_fd(), &mut cap) }?;
    Ok(cap)
}

/// `VIDIOC_S_FMT` with a capture format; returns what the driver chose.
pub fn set_format(fd: BorrowedFd<'_>, pix: PixFormat) -> nix::Result<PixFormat> {
    let mut f = Format { type_: BUF_TYPE_VIDEO_CAPTURE, fmt: FormatUnion { raw_data: [0; 200] } };
    f.fmt.pix = pix;
    // SAFETY: `f` is a valid `struct v4l2_format` for the call's duration.
    unsafe { ioctls::s_fmt(fd.as_raw_fd(), &mut f) }?;
    // SAFETY: for a capture format the kernel fills in `pix`.
    Ok(unsafe { f.fmt.pix })
}

/// `VIDIOC_S_PARM` with a frame interval of 1/`fps`; returns the interval the driver chose (numerator,
/// denominator).
pub fn set_frame_rate(fd: BorrowedFd<'_>, fps: u32) -> nix::Result<(u32, u32)> {
    let mut p = StreamParm { type_: BUF_TYPE_VIDEO_CAPTURE, parm: StreamParmUnion { raw_data: [0; 200] } };
    p.parm.capture = CaptureParm { timeperframe: Fract { numerator: 1, denominator: fps }, ..Default::default() };
    // SAFETY: `p` is a valid `struct v4l2_streamparm` for the call's duration.
    unsafe { ioctls::s_parm(fd.as_raw_fd(), &mut p) }?;
    // SAFETY: for a capture stream the kernel fills in `capture`.
    let t = unsafe { p.parm.capture.timeperframe };
    Ok((t.numerator, t.denominator))
}

/// `VIDIOC_REQBUFS` for `count` memory-mapped capture buffers; returns how many the driver allocated.
pub fn request_buffers(fd: BorrowedFd<'_>, count: u32) -> nix::Result<u32> {
    let mut r = RequestBuffers { count, type_: BUF_TYPE_VIDEO_CAPTURE, memory: MEMORY_MMAP, ..Default::default() };
    // SAFETY: `r` is a valid `struct v4l2_requestbuffers` for the call's duration.
    unsafe { ioctls::reqbufs(fd.as_raw_fd(), &mut r) }?;
    Ok(r.count)
}

/// `VIDIOC_QUERYBUF`: buffer `index`'s length and offset.
pub fn query_buffer(fd: BorrowedFd<'_>, index: u32) -> nix::Result<Buffer> {
    let mut b = Buffer::mmap(index);
    // SAFETY: `b` is a valid `struct v4l2_buffer` for the call's duration.
    unsafe { ioctls::querybuf(fd.as_raw_fd(), &mut b) }?;
    Ok(b)
}

/// `VIDIOC_QBUF`: hands buffer `index` to the driver to fill.
pub fn queue_buffer(fd: BorrowedFd<'_>, index: u32) -> nix::Result<()> {
    let mut b = Buffer::mmap(index);
    // SAFETY: `b` is a valid `struct v4l2_buffer` for the call's duration.
    unsafe { ioctls::qbuf(fd.as_raw_fd(), &mut b) }?;
    Ok(())
}

/// `VIDIOC_DQBUF`: the next filled buffer (`EAGAIN` on a non-blocking descriptor when none is ready).
pub fn dequeue_buffer(fd: BorrowedFd<'_>) -> nix::Result<Buffer> {
    let mut b = Buffer::mmap(0);
    // SAFETY: `b` is a valid `struct v4l2_buffer` for the call's duration.
    unsafe { ioctls::dqbuf(fd.as_raw_fd(), &mut b) }?;
    Ok(b)
}

/// `VIDIOC_STREAMON` (`on`) or `VIDIOC_STREAMOFF`.
pub fn stream(fd: BorrowedFd<'_>, on: bool) -> nix::Result<()> {
    let type_ = BUF_TYPE_VIDEO_CAPTURE as c_int;
    // SAFETY: the argument points to a valid `int` for the call's duration.
    unsafe { if on { ioctls::streamon(fd.as_raw_fd(), &type_) } else { ioctls::streamoff(fd.as_raw_fd(), &type_) } }?;
    Ok(())
}

/// A driver's buffer mapped into this process, read-only; unmapped on drop.
pub struct Mapped {
    ptr: NonNull<c_void>,
    len: usize,
}

// SAFETY: the mapping is owned by this value alone and only read through `&self`.
unsafe impl Send for Mapped {}

impl Mapped {
    /// Maps `len` bytes at `offset` of the device.
    pub fn new(fd: BorrowedFd<'_>, len: usize, offset: u32) -> nix::Result<Self> {
        use nix::sys::mman::{MapFlags, ProtFlags, mmap};
        let size = NonZeroUsize::new(len).ok_or(nix::errno::Errno::EINVAL)?;
        // SAFETY: a new shared, read-only mapping of the device's buffer; nothing else aliases it in this process.
        let ptr = unsafe { mmap(None, size, ProtFlags::PROT_READ, MapFlags::MAP_SHARED, fd, i64::from(offset)) }?;
        Ok(Self { ptr, len })
    }

    /// The buffer's first `n` bytes (at most its length).
    pub fn bytes(&self, n: usize) -> &[u8] {
        // SAFETY: the mapping is `len` bytes, readable, and lives as long as `self`.
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr().cast::<u8>(), n.min(self.len)) }
    }
}

impl Drop for Mapped {
    fn drop(&mut self) {
        // SAFETY: the mapping was made by `mmap` with this length and is not used after this.
        let _ = unsafe { nix::sys::mman::munmap(self.ptr, self.len) };
    }
}

/// The ioctl request numbers, for the tests against the kernel's.
#[cfg(test)]
pub mod request_codes {
    use super::*;
    pub const QUERYCAP: u64 = nix::request_code_read!(b'V', 0, std::mem::size_of::<Capability>()) as u64;
    pub const S_FMT: u64 = nix::request_code_readwrite!(b'V', 5, std::mem::size_of::<Format>()) as u64;
    pub const REQBUFS: u64 = nix::request_code_readwrite!(b'V', 8, std::mem::size_of::<RequestBuffers>()) as u64;
    pub const QUERYBUF: u64 = nix::request_code_readwrite!(b'V', 9, std::mem::size_of::<Buffer>()) as u64;
    pub const DQBUF: u64 = nix::request_code_readwrite!(b'V', 17, std::mem::size_of::<Buffer>()) as u64;
    pub const STREAMON: u64 = nix::request_code_write!(b'V', 18, std::mem::size_of::<c_int>()) as u64;
    pub const S_PARM: u64 = nix::request_code_readwrite!(b'V', 22, std::mem::size_of::<StreamParm>()) as u64;
}
