//! One daemon per IPC instance and per device: an exclusive `flock` on a file in the IPC runtime folder
//! (`<instance>.lock`; for SocketCAN also `can-<interface>.lock`), held for the whole run, with the holder's PID
//! inside. A second daemon fails at once and names the first one's PID. The kernel drops the lock when the
//! process ends however it ends (SIGKILL included), so a stale file never blocks a start.
//!
//! Not here: where the runtime folder is and who may enter it (`tau_ipc::root`).

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use nix::fcntl::{Flock, FlockArg};

/// A held lock; dropping it releases it.
#[derive(Debug)]
pub struct HeldLock {
    _lock: Flock<File>,
    path: PathBuf,
}

impl HeldLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Takes the lock on `path` for `what` (e.g. `IPC instance "taud"`), or says who holds it.
///
/// # Errors
/// Another process holds it (its PID named), or the file cannot be opened.
pub fn acquire(path: &Path, what: &str) -> Result<HeldLock, String> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .open(path)
        .map_err(|e| format!("{what}: cannot open the lock file {}: {e}", path.display()))?;
    let mut lock = match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
        Ok(l) => l,
        Err((mut file, nix::errno::Errno::EWOULDBLOCK)) => {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let pid = text.trim();
            let who = if pid.is_empty() { "another process".to_string() } else { format!("taud pid {pid}") };
            return Err(format!(
                "{what} is in use by {who} (lock {}): a second daemon would fight the first over the device and \
                 the services; stop that one first (`kill -TERM {}` or `systemctl stop taud`), or run this one on \
                 another instance (`--ipc-instance NAME`) and device",
                path.display(),
                if pid.is_empty() { "PID" } else { pid }
            ));
        }
        Err((_, e)) => return Err(format!("{what}: cannot lock {}: {e}", path.display())),
    };
    let _ = lock.set_len(0);
    let _ = lock.rewind();
    let _ = writeln!(lock, "{}", std::process::id());
    let _ = lock.flush();
    Ok(HeldLock { _lock: lock, path: path.to_path_buf() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_with_the_first_ones_pid_and_a_released_lock_is_taken_again() {
        let dir = std::env::temp_dir().join(format!("taud-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.lock");
        let first = acquire(&path, "IPC instance \"x\"").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), format!("{}\n", std::process::id()));
        let e = acquire(&path, "IPC instance \"x\"").unwrap_err();
        assert!(e.starts_with("IPC instance \"x\" is in use by taud pid "), "{e}");
        assert!(e.contains(&format!("kill -TERM {}", std::process::id())), "{e}");
        drop(first);
        let again = acquire(&path, "IPC instance \"x\"").unwrap();
        assert_eq!(again.path(), path);
        let e = acquire(&dir.join("no/such/x.lock"), "y").unwrap_err();
        assert!(e.contains("cannot open the lock file"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
