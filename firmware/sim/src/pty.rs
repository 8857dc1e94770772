//! The pseudo-terminal the simulated glove's link is exposed on.
//!
//! The simulator holds the master side and keeps the slave open itself, so a host that closes and reopens the
//! port (as the edge agent does on reconnect) never tears the link down. With a link path, a symlink points at
//! the slave so the host opens a stable path exactly as it opens `/dev/dexmouse-glove` on real hardware.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

use crate::SimError;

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
    pub fn open(link: Option<&Path>) -> Result<Self, SimError> {
        let (mut master, slave) = TTYPort::pair().map_err(|e| SimError::Pty(format!("opening: {e}")))?;
        master.set_timeout(Duration::ZERO).map_err(|e| SimError::Pty(format!("timeout: {e}")))?;
        let slave_path = PathBuf::from(slave.name().ok_or_else(|| SimError::Pty("the slave has no name".into()))?);
        if let Some(link) = link {
            match std::fs::symlink_metadata(link) {
                Ok(meta) if meta.file_type().is_symlink() => std::fs::remove_file(link)
                    .map_err(|e| SimError::Pty(format!("replacing the old link {}: {e}", link.display())))?,
                Ok(_) => {
                    return Err(SimError::Pty(format!(
                        "{} exists and is not a symlink; not replacing it",
                        link.display()
                    )));
                }
                Err(_) => {}
            }
            std::os::unix::fs::symlink(&slave_path, link)
                .map_err(|e| SimError::Pty(format!("linking {} to {}: {e}", link.display(), slave_path.display())))?;
        }
        Ok(Self { master, _slave: slave, slave_path, link: link.map(Path::to_path_buf) })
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
        if let Some(link) = &self.link {
            if std::fs::read_link(link).is_ok_and(|target| target == self.slave_path) {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}
