//! Pseudo-terminals for the device simulators: the simulated glove's link, the virtual servo buses.
//!
//! The simulator holds the master side and keeps the slave open itself, so a host that closes and reopens the
//! port (as the edge agent does on reconnect) never tears the link down. With a link path, a symlink points at
//! the slave so the host opens a stable path exactly as it opens `/dev/dexmouse-glove` on real hardware.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

/// The pseudo-terminal could not be created or linked.
#[derive(Debug, thiserror::Error)]
#[error("pseudo-terminal: {0}")]
pub struct PtyError(String);

/// A pseudo-terminal pair and the optional symlink to its slave.
pub struct Pty {
    /// The simulator's side.
    pub master: TTYPort,
    _slave: TTYPort,
    slave_path: PathBuf,
    link: Option<PathBuf>,
}

impl Pty {
    /// Opens a pseudo-terminal and, with `link`, points a symlink at its slave. An existing symlink at `link` is
    /// replaced (a glove restarted after a crash); any other file there is an error.
    pub fn open(link: Option<&Path>) -> Result<Self, PtyError> {
        let (mut master, slave) = TTYPort::pair().map_err(|e| PtyError(format!("opening: {e}")))?;
        master.set_timeout(Duration::ZERO).map_err(|e| PtyError(format!("timeout: {e}")))?;
        let slave_path = PathBuf::from(slave.name().ok_or_else(|| PtyError("the slave has no name".into()))?);
        if let Some(link) = link {
            match std::fs::symlink_metadata(link) {
                Ok(meta) if meta.file_type().is_symlink() => std::fs::remove_file(link)
                    .map_err(|e| PtyError(format!("replacing the old link {}: {e}", link.display())))?,
                Ok(_) => {
                    return Err(PtyError(format!("{} exists and is not a symlink; not replacing it", link.display())));
                }
                Err(_) => {}
            }
            std::os::unix::fs::symlink(&slave_path, link)
                .map_err(|e| PtyError(format!("linking {} to {}: {e}", link.display(), slave_path.display())))?;
        }
        Ok(Self { master, _slave: slave, slave_path, link: link.map(Path::to_path_buf) })
    }

    /// Sets how long a read of the master side waits for bytes (zero: never blocks).
    pub fn set_timeout(&mut self, timeout: Duration) -> Result<(), PtyError> {
        self.master.set_timeout(timeout).map_err(|e| PtyError(format!("timeout: {e}")))
    }

    /// The slave's device path (e.g. `/dev/pts/7`).
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// The path a host should open: the link if there is one, else the slave.
    pub fn host_path(&self) -> &Path {
        self.link.as_deref().unwrap_or(&self.slave_path)
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        if let Some(link) = &self.link
            && std::fs::read_link(link).is_ok_and(|target| target == self.slave_path)
        {
            let _ = std::fs::remove_file(link);
        }
    }
}
