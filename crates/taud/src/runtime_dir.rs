//! The daemon's runtime directory, private to its user: what must survive a restart of the daemon but not a
//! reboot (the latched fault, `fault.rs`) and, later, the IPC root and the instance lock. One function,
//! [`runtime_dir`], resolves it the same way for every user of it:
//!
//! 1. `$RUNTIME_DIRECTORY` (systemd's `RuntimeDirectory=taud`: `/run/taud`, created by systemd, mode
//!    `RuntimeDirectoryMode=`; the first path if several are listed): used as it is, after the checks below;
//! 2. else the IPC runtime folder of `tau_ipc::root` (the iceoryx2 root's parent: `$XDG_RUNTIME_DIR/tau` or
//!    `/tmp/tau-<uid>`, created 0700, by default), which also holds the command socket and the instance lock.
//!
//! Whichever it is, it must be a real folder (not a symbolic link) owned by the daemon's effective user, and nobody
//! but that user and its own group may write it (a world-writable folder is refused; a group-writable one only
//! if the group is the daemon's effective group, as systemd's `/run/taud`, 0770 `taud:taud`, is). A folder this
//! function creates is 0700. Errors say which folder, what is wrong and how to fix it.
//!
//! Not here: what is kept in it (`fault.rs`).

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The runtime directory, created or validated (see the module documentation).
pub fn runtime_dir() -> Result<PathBuf, String> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    let uid = nix::unistd::geteuid().as_raw();
    if let Some(systemd) = var("RUNTIME_DIRECTORY") {
        // systemd separates several RuntimeDirectory= entries with ':'.
        let first = systemd.to_string_lossy().split(':').next().unwrap_or_default().to_string();
        let dir = PathBuf::from(first);
        return check(&dir, uid, "$RUNTIME_DIRECTORY (systemd's RuntimeDirectory=)").map(|()| dir);
    }
    // Else the IPC runtime folder (tau_ipc::root: the iceoryx2 root's parent; private by default), so that one
    // folder holds the command socket, the instance lock and the latched fault.
    let root = tau_ipc::IpcRoot::get();
    root.check_for_daemon()?;
    let origin = "the IPC runtime folder (docs/ipc.md, \"Where it lives\")";
    check(&root.dir, uid, origin).map(|()| root.dir.clone())
}

/// A real folder, owned by `uid`, writable by nobody else (see the module documentation).
fn check(dir: &Path, uid: u32, origin: &str) -> Result<(), String> {
    let d = dir.display();
    let meta = std::fs::symlink_metadata(dir).map_err(|e| {
        format!("runtime directory {d} ({origin}): cannot read it: {e}; create it (`install -d -m 0700 {d}`)")
    })?;
    if meta.file_type().is_symlink() {
        return Err(format!(
            "runtime directory {d} ({origin}) is a symbolic link, refused (it could lead anywhere); remove it and \
             let taud create the folder, or point $RUNTIME_DIRECTORY at a real folder"
        ));
    }
    if !meta.is_dir() {
        return Err(format!(
            "runtime directory {d} ({origin}) is not a folder; remove it or point $RUNTIME_DIRECTORY elsewhere"
        ));
    }
    if meta.uid() != uid {
        return Err(format!(
            "runtime directory {d} ({origin}) belongs to uid {}, not to this daemon's user (uid {uid}): another user \
             could change what is kept there; remove it (it is re-created 0700) or run taud as its owner",
            meta.uid()
        ));
    }
    let mode = meta.permissions().mode() & 0o7777;
    let own_group = meta.gid() == nix::unistd::getegid().as_raw();
    if mode & 0o002 != 0 || (mode & 0o020 != 0 && !own_group) {
        return Err(format!(
            "runtime directory {d} ({origin}) has mode {mode:04o}: others can write it, refused; `chmod 0700 {d}` \
             (or 0770 to let the daemon's own group in on purpose)"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("taud-rtdir-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn uid() -> u32 {
        nix::unistd::geteuid().as_raw()
    }

    #[test]
    fn a_folder_others_can_write_a_link_or_another_owner_is_refused_with_the_fix() {
        let d = scratch("refuse");
        std::os::unix::fs::DirBuilderExt::mode(&mut std::fs::DirBuilder::new(), 0o700).create(&d).unwrap();
        check(&d, uid(), "test").unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check(&d, uid(), "test").unwrap_err();
        assert!(e.contains("mode 0777: others can write it, refused") && e.contains("chmod 0700"), "{e}");
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o770)).unwrap();
        check(&d, uid(), "test").expect("group-writable for the daemon's own group, as systemd's /run/taud");
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700)).unwrap();
        let e = check(&d, uid() + 1, "test").unwrap_err();
        assert!(e.contains(&format!("belongs to uid {}", uid())) && e.contains("remove it"), "{e}");
        let link = scratch("link");
        std::os::unix::fs::symlink(&d, &link).unwrap();
        let e = check(&link, uid(), "test").unwrap_err();
        assert!(e.contains("is a symbolic link, refused"), "{e}");
        std::fs::remove_file(&link).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }
}
