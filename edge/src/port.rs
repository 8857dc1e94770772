//! The glove's serial port, behind a small trait so the agent runs on real hardware, on the simulator's
//! pseudo-terminal, or on in-memory pipes in tests.

use std::io::{self, Read, Write};
use std::path::Path;
use std::time::Duration;

/// The two halves of an open glove link.
pub struct GloveLink {
    /// Reads with a short timeout: a read that times out returns an error of kind `TimedOut` or `WouldBlock`.
    pub reader: Box<dyn Read + Send>,
    /// Writes frames to the glove.
    pub writer: Box<dyn Write + Send>,
}

/// Opens the glove's link.
pub trait PortOpener: Send {
    /// Opens `path` at `baud`. The returned reader must time out within a few milliseconds.
    fn open(&mut self, path: &Path, baud: u32) -> io::Result<GloveLink>;
}

/// Opens real serial ports (and pseudo-terminals) with `serialport`.
#[derive(Debug, Default, Clone, Copy)]
pub struct SerialOpener;

/// The read timeout of the serial port: how long the agent's loop waits for bytes before checking its timers.
pub const READ_TIMEOUT: Duration = Duration::from_millis(2);

impl PortOpener for SerialOpener {
    fn open(&mut self, path: &Path, baud: u32) -> io::Result<GloveLink> {
        let path_str = path.to_str().ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "non-UTF-8 path"))?;
        let port = serialport::new(path_str, baud).timeout(READ_TIMEOUT).open().map_err(io::Error::from)?;
        // Bytes that arrived before we opened belong to an earlier session.
        let _ = port.clear(serialport::ClearBuffer::Input);
        let mut writer = port.try_clone().map_err(io::Error::from)?;
        writer.set_timeout(WRITE_TIMEOUT).map_err(io::Error::from)?;
        Ok(GloveLink { reader: Box::new(port), writer: Box::new(writer) })
    }
}

/// The write timeout of the serial port: the longest a write (from Zenoh's feedback callback) waits for room in
/// the port's buffer. A frame is 30 bytes, a few hundred microseconds of wire time at 1 Mbit/s; a port that stays
/// full for a millisecond is not being drained, and the frame is counted as a write error.
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(1);

/// True for the errors a read with a timeout returns when nothing arrived.
pub fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}
