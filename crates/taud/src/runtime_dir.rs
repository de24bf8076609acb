//! The daemon's runtime directory, private to its user: what must survive a restart of the daemon but not a
//! reboot (the latched fault, `fault.rs`; without IPC, the instance lock). One function, [`runtime_dir`],
//! resolves it the same way for every user of it:
//!
//! 1. `$RUNTIME_DIRECTORY` (systemd's `RuntimeDirectory=taud`: `/run/taud`, created by systemd, mode
//!    `RuntimeDirectoryMode=`; the first path if several are listed; tests give each run its own);
//! 2. else the IPC runtime folder of `tau_ipc::root` (the iceoryx2 root's parent: `$XDG_RUNTIME_DIR/tau` or
//!    `$TMPDIR/tau-<uid>`, created 0700, by default), which also holds the command socket and the instance lock.
//!
//! Either way the folder passes the same check, `tau_ipc::root::check_folder`: a real folder (not a symbolic
//! link) of the daemon's effective user that others (not the user, not the folder's group) cannot enter, as
//! systemd's `/run/taud` (0770 `taud:taud`) is. Errors say which folder, what is wrong and how to fix it.
//!
//! Not here: what is kept in it (`fault.rs`), the rule itself (`tau_ipc::root`).

use std::path::PathBuf;

/// The runtime directory, created or validated (see the module documentation).
pub fn runtime_dir() -> Result<PathBuf, String> {
    from(std::env::var_os("RUNTIME_DIRECTORY"))
}

/// [`runtime_dir`] for the value `runtime_directory` of `$RUNTIME_DIRECTORY`.
fn from(runtime_directory: Option<std::ffi::OsString>) -> Result<PathBuf, String> {
    let Some(systemd) = runtime_directory.filter(|v| !v.is_empty()) else {
        // The IPC runtime folder: one folder holds the command socket, the instance lock and the latched fault.
        let root = tau_ipc::IpcRoot::get();
        root.check_for_daemon()?;
        return Ok(root.dir.clone());
    };
    // systemd separates several RuntimeDirectory= entries with ':'.
    let first = systemd.to_string_lossy().split(':').next().unwrap_or_default().to_string();
    let dir = PathBuf::from(first);
    let how = "point $RUNTIME_DIRECTORY (systemd's RuntimeDirectory=) at a folder of the daemon's user that others \
               cannot enter (mode 0700, or 0770 to let its group in on purpose)";
    let meta = std::fs::symlink_metadata(&dir)
        .map_err(|e| format!("runtime directory {}: cannot read it: {e}; {how}", dir.display()))?;
    tau_ipc::root::check_folder(&dir, &meta, tau_ipc::root::nix_geteuid())
        .map(|()| dir)
        .map_err(|e| format!("$RUNTIME_DIRECTORY: {e}; {how}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    /// `$RUNTIME_DIRECTORY` gets the IPC folder's rule: a folder others may enter (even only read) is refused, the
    /// group on purpose is accepted; a missing one is named.
    #[test]
    fn a_runtime_directory_others_may_enter_is_refused_with_the_fix() {
        let d = std::env::temp_dir().join(format!("taud-rtdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir(&d).unwrap();
        let check = |mode: u32| {
            std::fs::set_permissions(&d, std::fs::Permissions::from_mode(mode)).unwrap();
            from(Some(d.clone().into_os_string()))
        };
        assert_eq!(check(0o700), Ok(d.clone()));
        assert_eq!(check(0o770), Ok(d.clone()), "the group on purpose");
        let e = check(0o755).unwrap_err();
        assert!(e.contains("mode 0755") && e.contains("every local user") && e.contains("mode 0700"), "{e}");
        let mut two = d.clone().into_os_string();
        two.push(":/elsewhere");
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700)).unwrap();
        assert_eq!(from(Some(two)), Ok(d.clone()), "the first of several");
        let e = from(Some(d.join("missing").into_os_string())).unwrap_err();
        assert!(e.contains("cannot read it"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
