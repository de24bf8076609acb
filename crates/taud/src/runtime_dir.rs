//! The daemon's runtime directory, private to its user: what must survive a restart of the daemon but not a
//! reboot (the latched fault, `fault.rs`) and, later, the IPC root and the instance lock. One function,
//! [`runtime_dir`], resolves it the same way for every user of it:
//!
//! 1. `$RUNTIME_DIRECTORY` (systemd's `RuntimeDirectory=taud`: `/run/taud`, created by systemd, mode
//!    `RuntimeDirectoryMode=`; the first path if several are listed): used as it is, after the checks below;
//! 2. else `$XDG_RUNTIME_DIR/taud` (the login session's `/run/user/<uid>`), created 0700 if missing;
//! 3. else `/tmp/taud-<uid>`, created 0700 if missing.
//!
//! Whichever it is, it must be a real folder (not a symbolic link) owned by the daemon's effective user, and nobody
//! but that user and its own group may write it (a world-writable folder is refused; a group-writable one only
//! if the group is the daemon's effective group, as systemd's `/run/taud`, 0770 `taud:taud`, is). A folder this
//! function creates is 0700. Errors say which folder, what is wrong and how to fix it.
//!
//! Not here: what is kept in it (`fault.rs`).

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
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
    let (dir, origin) = match var("XDG_RUNTIME_DIR") {
        Some(xdg) => (xdg.join("taud"), "$XDG_RUNTIME_DIR/taud"),
        None => (std::env::temp_dir().join(format!("taud-{uid}")), "the per-user folder under the temporary directory"),
    };
    create_private(&dir, origin)?;
    check(&dir, uid, origin).map(|()| dir)
}

/// Creates `dir` with mode 0700 unless it exists (its parent must exist).
fn create_private(dir: &Path, origin: &str) -> Result<(), String> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(format!(
            "runtime directory {} ({origin}): cannot create it: {e}; create it yourself (`install -d -m 0700 {}`) or \
             point $RUNTIME_DIRECTORY at a folder of this user's",
            dir.display(),
            dir.display()
        )),
    }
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
    fn a_created_folder_is_private_and_accepted_again() {
        let d = scratch("create");
        create_private(&d, "test").unwrap();
        let mode = std::fs::metadata(&d).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        check(&d, uid(), "test").unwrap();
        create_private(&d, "test").unwrap();
        check(&d, uid(), "test").unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_folder_others_can_write_a_link_or_another_owner_is_refused_with_the_fix() {
        let d = scratch("refuse");
        create_private(&d, "test").unwrap();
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
