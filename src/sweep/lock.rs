//! A run folder's lock, so two tasks never write the same run.

use std::io::Write;
use std::path::Path;

use super::{Result, SweepError, invalid};

/// A run folder's lock: an exclusive `flock` on `DIR/lock`, held while a task works on the
/// run and released by the kernel when the task ends, however it ends.
pub struct RunLock {
    _file: std::fs::File,
}

fn try_flock(file: &std::fs::File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock on a descriptor this process owns; no memory is shared with the call.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.kind() == std::io::ErrorKind::WouldBlock { Ok(false) } else { Err(e) }
}

impl RunLock {
    /// Takes the lock, or says who holds it.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        let path = dir.join("lock");
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|source| SweepError::io(&path, "cannot open", source))?;
        if !try_flock(&file).map_err(|source| SweepError::io(&path, "cannot lock", source))? {
            let holder = std::fs::read_to_string(&path).unwrap_or_default();
            return Err(invalid!("{}: another task is running this run ({})", dir.display(), holder.trim()));
        }
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        let _ = file.set_len(0);
        let _ = writeln!(file, "pid {} on {}", std::process::id(), host.trim());
        Ok(RunLock { _file: file })
    }

    /// Whether a task holds the lock now.
    pub fn is_held(dir: &Path) -> bool {
        let Ok(file) = std::fs::OpenOptions::new().read(true).write(true).open(dir.join("lock")) else { return false };
        // Taken and dropped at once when free (closing the descriptor releases it).
        matches!(try_flock(&file), Ok(false))
    }
}
