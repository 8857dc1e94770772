//! A V4L2 camera (a UVC webcam such as the Logitech C270): MJPEG frames by memory-mapped streaming I/O.
//!
//! Each dequeued buffer's metadata becomes a [`Frame`] in [`frame_from_buffer`], a pure function: the driver's
//! timestamp is on `CLOCK_MONOTONIC` (`V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`; for UVC, `V4L2_BUF_FLAG_TSTAMP_SRC_SOE`:
//! when the driver began receiving the frame, which is after the exposure), and is brought to the Unix clock with
//! one reading of both clocks taken at the dequeue ([`ClockPair`]). A buffer the driver flags `V4L2_BUF_FLAG_ERROR`
//! is counted and skipped; one with a timestamp of another clock (`COPY`, `UNKNOWN`) is stamped with its receive
//! time, and said so once.

pub(crate) mod sys;

use std::fs::{File, OpenOptions};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use dexmouse_net::Shutdown;

use crate::{CameraError, CameraSource, Frame};

/// `V4L2_BUF_FLAG_ERROR`: the frame is corrupted.
pub const BUF_FLAG_ERROR: u32 = 0x0000_0040;
/// `V4L2_BUF_FLAG_TIMESTAMP_MASK`.
pub const BUF_FLAG_TIMESTAMP_MASK: u32 = 0x0000_e000;
/// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`: the timestamp is on `CLOCK_MONOTONIC`.
pub const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_MASK`.
pub const BUF_FLAG_TSTAMP_SRC_MASK: u32 = 0x0007_0000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_SOE`: the timestamp is the start of the frame (else its end).
pub const BUF_FLAG_TSTAMP_SRC_SOE: u32 = 0x0001_0000;

/// The metadata of one dequeued buffer (`struct v4l2_buffer`'s fields that matter here).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferMeta {
    /// Bytes of image data in the buffer.
    pub bytesused: u32,
    /// `V4L2_BUF_FLAG_*`.
    pub flags: u32,
    /// The driver's timestamp, seconds and microseconds.
    pub timestamp_s: i64,
    /// See `timestamp_s`.
    pub timestamp_us: i64,
    /// The driver's frame counter.
    pub sequence: u32,
}

/// One reading of both clocks, taken when the buffer was dequeued.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockPair {
    /// `CLOCK_MONOTONIC`, ns.
    pub monotonic_ns: u64,
    /// The Unix clock, ns.
    pub unix_ns: u64,
}

impl ClockPair {
    /// Both clocks now.
    pub fn now() -> Self {
        use nix::time::{ClockId, clock_gettime};
        let mono = clock_gettime(ClockId::CLOCK_MONOTONIC)
            .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
            .unwrap_or(0);
        Self { monotonic_ns: mono, unix_ns: dexmouse_net::unix_now_ns() }
    }
}

/// What became of a buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Converted {
    /// A frame; `stamped_on_receive` when the driver's timestamp was not on `CLOCK_MONOTONIC`.
    Frame {
        /// The frame.
        frame: Frame,
        /// Whether the capture time is the receive time.
        stamped_on_receive: bool,
    },
    /// The driver marked it as corrupted, or it holds no JPEG image.
    Corrupted(&'static str),
}

/// A dequeued buffer's metadata and bytes (`data`: the mapped buffer, of which `bytesused` are the image) as a
/// frame of `width` x `height`, with `clocks` read at the dequeue.
pub fn frame_from_buffer(meta: BufferMeta, data: &[u8], width: u32, height: u32, clocks: ClockPair) -> Converted {
    if meta.flags & BUF_FLAG_ERROR != 0 {
        return Converted::Corrupted("the driver flagged the buffer as corrupted");
    }
    let image = &data[..(meta.bytesused as usize).min(data.len())];
    // A JPEG begins with SOI (FF D8). UVC cameras may pad the buffer after the image's EOI: that is kept.
    if image.len() < 4 || image[..2] != [0xFF, 0xD8] {
        return Converted::Corrupted("the buffer holds no JPEG image");
    }
    let monotonic = meta.flags & BUF_FLAG_TIMESTAMP_MASK == BUF_FLAG_TIMESTAMP_MONOTONIC;
    let stamp_ns = (meta.timestamp_s.max(0) as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(meta.timestamp_us.clamp(0, 999_999) as u64 * 1000);
    let capture_ns = if monotonic {
        // How long before the dequeue the driver stamped it, taken off the Unix clock's reading. A stamp after the
        // dequeue's reading (it cannot be) counts as taken at the dequeue.
        clocks.unix_ns.saturating_sub(clocks.monotonic_ns.saturating_sub(stamp_ns))
    } else {
        clocks.unix_ns
    };
    Converted::Frame {
        frame: Frame {
            data: image.to_vec(),
            format: "jpeg",
            width,
            height,
            device_sequence: u64::from(meta.sequence),
            capture_ns,
            received_ns: clocks.unix_ns,
        },
        stamped_on_receive: !monotonic,
    }
}

/// What a V4L2 capture stamp means, given the buffer flags.
pub fn stamp_meaning(flags: u32) -> &'static str {
    let monotonic = flags & BUF_FLAG_TIMESTAMP_MASK == BUF_FLAG_TIMESTAMP_MONOTONIC;
    match (monotonic, flags & BUF_FLAG_TSTAMP_SRC_MASK == BUF_FLAG_TSTAMP_SRC_SOE) {
        (true, true) => {
            "v4l2: the driver's CLOCK_MONOTONIC stamp at the start of the frame (UVC: when it began \
                         receiving it, after the exposure), on the Unix clock; no latency correction applied"
        }
        (true, false) => {
            "v4l2: the driver's CLOCK_MONOTONIC stamp at the end of the frame, on the Unix clock; no \
                          latency correction applied"
        }
        (false, _) => "v4l2: the agent's receive time (the driver's stamp is not on CLOCK_MONOTONIC)",
    }
}

/// How to open a V4L2 camera.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Config {
    /// The device, e.g. `/dev/video0`.
    pub device: PathBuf,
    /// The size asked for (the driver may choose another; the frames carry what it chose).
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Frames per second asked for.
    pub fps: u32,
    /// Driver buffers (frames that may wait in the driver while the agent is busy).
    pub buffers: u32,
}

impl V4l2Config {
    /// The paper's camera: 640x480 MJPEG at 30 Hz, four buffers.
    pub fn new(device: &Path) -> Self {
        Self { device: device.to_owned(), width: 640, height: 480, fps: 30, buffers: 4 }
    }
}

/// A V4L2 capture device streaming MJPEG.
pub struct V4l2Camera {
    file: File,
    device: String,
    buffers: Vec<sys::Mapped>,
    width: u32,
    height: u32,
    fps: f64,
    flags_seen: u32,
    corrupted: u64,
    odd_clock_logged: bool,
}

impl V4l2Camera {
    /// Opens the device, sets MJPEG at the size and rate asked for, maps its buffers and starts streaming.
    pub fn open(config: &V4l2Config) -> Result<Self, CameraError> {
        let device = config.device.display().to_string();
        if !(1..=240).contains(&config.fps) || config.width == 0 || config.height == 0 {
            return Err(CameraError::Config(format!("{device}: a size of at least 1x1 and 1..=240 fps")));
        }
        let fail =
            |what: &str, e: nix::Error| CameraError::Device { device: device.clone(), reason: format!("{what}: {e}") };
        let file =
            OpenOptions::new()
                .read(true)
                .write(true)
                .custom_flags(nix::libc::O_NONBLOCK)
                .open(&config.device)
                .map_err(|e| CameraError::Device { device: device.clone(), reason: format!("cannot open it: {e}") })?;
        let fd = file.as_fd();
        let cap = sys::query_capability(fd).map_err(|e| fail("not a V4L2 device (VIDIOC_QUERYCAP)", e))?;
        let caps = if cap.capabilities & sys::CAP_DEVICE_CAPS != 0 { cap.device_caps } else { cap.capabilities };
        if caps & sys::CAP_VIDEO_CAPTURE == 0 || caps & sys::CAP_STREAMING == 0 {
            return Err(CameraError::Device {
                device,
                reason: format!("not a streaming capture device (capabilities {caps:#010x})"),
            });
        }
        let asked = sys::PixFormat {
            width: config.width,
            height: config.height,
            pixelformat: sys::PIX_FMT_MJPEG,
            field: sys::FIELD_NONE,
            ..Default::default()
        };
        let got = sys::set_format(fd, asked).map_err(|e| fail("setting MJPEG (VIDIOC_S_FMT)", e))?;
        if got.pixelformat != sys::PIX_FMT_MJPEG {
            return Err(CameraError::Device { device, reason: "the camera offers no MJPEG format".into() });
        }
        if (got.width, got.height) != (config.width, config.height) {
            tracing::warn!(
                "{device}: asked for {}x{}, the driver chose {}x{}",
                config.width,
                config.height,
                got.width,
                got.height
            );
        }
        let fps = match sys::set_frame_rate(fd, config.fps) {
            Ok((n, d)) if n > 0 && d > 0 => f64::from(d) / f64::from(n),
            Ok(_) | Err(_) => {
                tracing::warn!("{device}: cannot set the frame rate (VIDIOC_S_PARM); the driver's default applies");
                f64::from(config.fps)
            }
        };
        let count = sys::request_buffers(fd, config.buffers.max(2)).map_err(|e| fail("VIDIOC_REQBUFS", e))?;
        let mut buffers = Vec::with_capacity(count as usize);
        // What the driver's stamps mean, as it says in each buffer's flags (timestamp type and source).
        let mut flags_seen = 0;
        for index in 0..count {
            let b = sys::query_buffer(fd, index).map_err(|e| fail("VIDIOC_QUERYBUF", e))?;
            flags_seen = b.flags & (BUF_FLAG_TIMESTAMP_MASK | BUF_FLAG_TSTAMP_SRC_MASK);
            buffers.push(sys::Mapped::new(fd, b.length as usize, b.offset()).map_err(|e| fail("mmap", e))?);
            sys::queue_buffer(fd, index).map_err(|e| fail("VIDIOC_QBUF", e))?;
        }
        sys::stream(fd, true).map_err(|e| fail("VIDIOC_STREAMON", e))?;
        Ok(Self {
            file,
            device,
            buffers,
            width: got.width,
            height: got.height,
            fps,
            flags_seen,
            corrupted: 0,
            odd_clock_logged: false,
        })
    }
}

impl CameraSource for V4l2Camera {
    fn next_frame(&mut self, shutdown: &Shutdown) -> Result<Option<Frame>, CameraError> {
        use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
        loop {
            if shutdown.is_triggered() {
                return Ok(None);
            }
            let fd = self.file.as_fd();
            let mut fds = [PollFd::new(fd, PollFlags::POLLIN)];
            match poll(&mut fds, PollTimeout::from(200u16)) {
                Ok(0) | Err(nix::errno::Errno::EINTR) => continue,
                Ok(_) => {}
                Err(e) => {
                    return Err(CameraError::Stream { device: self.device.clone(), reason: format!("poll: {e}") });
                }
            }
            let b = match sys::dequeue_buffer(fd) {
                Ok(b) => b,
                Err(nix::errno::Errno::EAGAIN | nix::errno::Errno::EINTR) => continue,
                Err(e) => {
                    return Err(CameraError::Stream {
                        device: self.device.clone(),
                        reason: format!("VIDIOC_DQBUF: {e}"),
                    });
                }
            };
            let clocks = ClockPair::now();
            let meta = BufferMeta {
                bytesused: b.bytesused,
                flags: b.flags,
                timestamp_s: b.timestamp.tv_sec,
                timestamp_us: b.timestamp.tv_usec,
                sequence: b.sequence,
            };
            self.flags_seen = b.flags & (BUF_FLAG_TIMESTAMP_MASK | BUF_FLAG_TSTAMP_SRC_MASK);
            let converted = match self.buffers.get(b.index as usize) {
                Some(mapped) => {
                    frame_from_buffer(meta, mapped.bytes(b.bytesused as usize), self.width, self.height, clocks)
                }
                None => Converted::Corrupted("the driver returned a buffer it was never given"),
            };
            // The buffer goes back to the driver at once: the frame's bytes were copied.
            if let Err(e) = sys::queue_buffer(fd, b.index) {
                return Err(CameraError::Stream { device: self.device.clone(), reason: format!("VIDIOC_QBUF: {e}") });
            }
            match converted {
                Converted::Frame { frame, stamped_on_receive } => {
                    if stamped_on_receive && !std::mem::replace(&mut self.odd_clock_logged, true) {
                        tracing::warn!("{}: {}", self.device, stamp_meaning(b.flags));
                    }
                    return Ok(Some(frame));
                }
                Converted::Corrupted(why) => {
                    self.corrupted += 1;
                    if self.corrupted == 1 {
                        tracing::warn!(
                            "{}: frame {} skipped: {why} (further ones are counted)",
                            self.device,
                            b.sequence
                        );
                    }
                }
            }
        }
    }

    fn source(&self) -> (&'static str, String) {
        ("v4l2", self.device.clone())
    }

    fn format(&self) -> (u32, u32, f64) {
        (self.width, self.height, self.fps)
    }

    fn stamp_meaning(&self) -> &'static str {
        stamp_meaning(self.flags_seen)
    }

    fn corrupted(&self) -> u64 {
        self.corrupted
    }
}

impl Drop for V4l2Camera {
    fn drop(&mut self) {
        let _ = sys::stream(self.file.as_fd(), false);
    }
}
