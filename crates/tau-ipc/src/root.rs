//! Where the daemon's inter-process interface lives, and who can reach it: the iceoryx2 root folder, the
//! *runtime folder* that holds it (its parent: the command socket, the instance lock and the latched fault are
//! there too), and the check that this folder is closed to other users.
//!
//! The rule, the same for the daemon and every client (so they meet without being told):
//!
//! - iceoryx2's configuration (`./config/iceoryx2.toml`, `~/.config/iceoryx2/iceoryx2.toml`,
//!   `/etc/iceoryx2/iceoryx2.toml`, the first found) names the root. The systemd layout installs
//!   `/etc/iceoryx2/iceoryx2.toml` with `/run/taud/iceoryx2/`, inside `/run/taud` (user `taud`, group `taud`,
//!   mode 0770).
//! - If it names iceoryx2's own default, `/tmp/iceoryx2/` (no file, or a file that keeps it), that folder is
//!   world-writable and shared by every user: the root becomes private instead, `$XDG_RUNTIME_DIR/tau/iceoryx2/`
//!   or, without `XDG_RUNTIME_DIR`, `$TMPDIR/tau-<uid>/iceoryx2/` (`/tmp/tau-<uid>/…`); the daemon creates the runtime folder with mode
//!   0700.
//!
//! The daemon refuses ([`IpcRoot::check_for_daemon`]) a runtime folder that is not a real folder of its own
//! user or that others (not the user, not the group) may enter: whoever can enter it can create iceoryx2 nodes,
//! pre-create the daemon's services, and reach the command socket.
//!
//! Not here: the command socket's own check of the peer (`server.rs`), the lock (`taud`).

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use iceoryx2::prelude::*;

/// iceoryx2 0.10's default root, which this crate never uses (world-writable, shared by all users).
pub const ICEORYX2_DEFAULT_ROOT: &str = "/tmp/iceoryx2/";

/// The resolved root of this process.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcRoot {
    /// The iceoryx2 root folder (ends without a slash).
    pub root: PathBuf,
    /// The runtime folder: the root's parent.
    pub dir: PathBuf,
    /// Whether iceoryx2's configuration named it (else: the private default of this user).
    pub configured: bool,
}

static RESOLVED: OnceLock<(IpcRoot, Config)> = OnceLock::new();

impl IpcRoot {
    /// The root of this process (resolved once, by the rule above).
    pub fn get() -> &'static IpcRoot {
        &resolved().0
    }

    /// The private default of user `uid` under `xdg_runtime_dir` (if set and not empty).
    pub fn private_default(uid: u32, xdg_runtime_dir: Option<&str>) -> IpcRoot {
        let dir = match xdg_runtime_dir {
            Some(x) if !x.is_empty() && Path::new(x).is_absolute() => Path::new(x).join("tau"),
            _ => std::env::temp_dir().join(format!("tau-{uid}")),
        };
        IpcRoot { root: dir.join("iceoryx2"), dir, configured: false }
    }

    /// The root for the folder iceoryx2's configuration names (`configured`), or the private default when it is
    /// iceoryx2's own default.
    pub fn from_configured(configured: &str, uid: u32, xdg_runtime_dir: Option<&str>) -> IpcRoot {
        let trimmed = configured.trim_end_matches('/');
        if trimmed == ICEORYX2_DEFAULT_ROOT.trim_end_matches('/') || trimmed.is_empty() {
            return IpcRoot::private_default(uid, xdg_runtime_dir);
        }
        let root = PathBuf::from(trimmed);
        let dir = root.parent().map_or_else(|| PathBuf::from("/"), Path::to_path_buf);
        IpcRoot { root, dir, configured: true }
    }

    /// The command socket of `instance`.
    pub fn command_socket(&self, instance: &str) -> PathBuf {
        self.dir.join(format!("{instance}.commands"))
    }

    /// The lock file of `instance` (held by the running daemon; its PID inside).
    pub fn lock_file(&self, instance: &str) -> PathBuf {
        self.dir.join(format!("{instance}.lock"))
    }

    /// The lines of an iceoryx2 configuration file that put a client (e.g. the Python bindings, `iox2`) on
    /// this root: `config/iceoryx2.toml` in the client's working folder.
    pub fn iceoryx2_toml(&self) -> String {
        format!("[global]\nroot-path = \"{}/\"\n", self.root.display())
    }

    /// Makes sure the runtime folder exists (the private default is created with mode 0700) and that only the
    /// daemon's user — and the folder's group, if its mode grants the group — can enter it.
    ///
    /// # Errors
    /// What is wrong and how to fix it, in one message.
    pub fn check_for_daemon(&self) -> Result<(), String> {
        let euid = nix_geteuid();
        if !self.configured {
            match std::fs::DirBuilder::new().mode(0o700).create(&self.dir) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => {
                    return Err(format!(
                        "the private IPC folder {}: cannot create it: {e} (set XDG_RUNTIME_DIR to a folder of \
                         this user, or name a root in config/iceoryx2.toml, see docs/ipc.md, Permissions)",
                        self.dir.display()
                    ));
                }
            }
        }
        let how = if self.configured {
            format!(
                "the iceoryx2 root {}/ comes from iceoryx2's configuration (./config/iceoryx2.toml, \
                 ~/.config/iceoryx2/iceoryx2.toml or /etc/iceoryx2/iceoryx2.toml): point root-path at a folder \
                 inside one of the daemon's user that others cannot enter, e.g. `install -d -m 0770 -o taud -g \
                 taud /run/taud` with root-path = \"/run/taud/iceoryx2/\" (members of group taud may then watch; \
                 docs/ipc.md, Permissions), or remove that file to use the private default",
                self.root.display()
            )
        } else {
            format!("remove {} (it is recreated with mode 0700) or set XDG_RUNTIME_DIR", self.dir.display())
        };
        let meta = std::fs::symlink_metadata(&self.dir)
            .map_err(|e| format!("the IPC runtime folder {}: {e}; {how}", self.dir.display()))?;
        check_folder(&self.dir, &meta, euid).map_err(|p| format!("{p}; {how}"))
    }
}

/// The problem with runtime folder `dir` (metadata `meta`, not followed) for a daemon of user `euid`.
pub fn check_folder(dir: &Path, meta: &std::fs::Metadata, euid: u32) -> Result<(), String> {
    let d = dir.display();
    if meta.file_type().is_symlink() {
        return Err(format!("the IPC runtime folder {d} is a symbolic link (another user could have placed it)"));
    }
    if !meta.is_dir() {
        return Err(format!("the IPC runtime folder {d} is not a folder"));
    }
    if meta.uid() != euid {
        return Err(format!(
            "the IPC runtime folder {d} belongs to uid {}, not to the daemon's user (uid {euid}): its owner controls \
             who may enter",
            meta.uid()
        ));
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o007 != 0 {
        return Err(format!(
            "the IPC runtime folder {d} has mode {mode:04o}: every local user may enter it (and so create \
             iceoryx2 nodes there, pre-create the daemon's services and reach its command socket)"
        ));
    }
    Ok(())
}

/// The effective user id of this process.
pub fn nix_geteuid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

fn resolved() -> &'static (IpcRoot, Config) {
    RESOLVED.get_or_init(|| {
        let global = Config::global_config();
        let configured = global.global.root_path().to_string();
        let xdg = std::env::var("XDG_RUNTIME_DIR").ok();
        let root = IpcRoot::from_configured(&configured, nix_geteuid(), xdg.as_deref());
        if !root.configured {
            // Before iceoryx2 creates the root (and its parents, open to all): a monitor started before the
            // daemon must not leave a folder the daemon would refuse.
            let _ = std::fs::DirBuilder::new().mode(0o700).create(&root.dir);
        }
        let mut cfg = global.clone();
        let text = format!("{}/", root.root.display());
        match iceoryx2::prelude::Path::new(text.as_bytes()) {
            Ok(p) => cfg.global.set_root_path(&p),
            Err(e) => tracing::warn!("iceoryx2 root {text}: not a valid iceoryx2 path ({e:?}); using {configured}"),
        }
        (root, cfg)
    })
}

/// The iceoryx2 configuration of this process: iceoryx2's own with the root resolved by the rule above.
pub fn config() -> &'static Config {
    &resolved().1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iceoryx2s_default_root_becomes_the_users_private_folder() {
        let r = IpcRoot::from_configured("/tmp/iceoryx2/", 1000, Some("/run/user/1000"));
        assert_eq!(r.root, PathBuf::from("/run/user/1000/tau/iceoryx2"));
        assert_eq!(r.dir, PathBuf::from("/run/user/1000/tau"));
        assert!(!r.configured);
        let tmp7 = std::env::temp_dir().join("tau-7");
        assert_eq!(IpcRoot::from_configured("/tmp/iceoryx2", 7, None).dir, tmp7);
        assert_eq!(IpcRoot::from_configured("/tmp/iceoryx2/", 7, Some("")).dir, tmp7);
        assert_eq!(IpcRoot::from_configured("/tmp/iceoryx2/", 7, Some("rel")).dir, tmp7);
        let s = IpcRoot::from_configured("/run/taud/iceoryx2/", 999, None);
        assert_eq!(
            (s.root.as_path(), s.dir.as_path(), s.configured),
            (Path::new("/run/taud/iceoryx2"), Path::new("/run/taud"), true)
        );
        assert_eq!(s.command_socket("taud"), PathBuf::from("/run/taud/taud.commands"));
        assert_eq!(s.lock_file("x"), PathBuf::from("/run/taud/x.lock"));
        assert_eq!(s.iceoryx2_toml(), "[global]\nroot-path = \"/run/taud/iceoryx2/\"\n");
    }

    #[test]
    fn a_folder_others_may_enter_or_of_another_user_is_refused_and_a_private_one_passes() {
        let base = std::env::temp_dir().join(format!("tau-ipc-root-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        let euid = nix_geteuid();
        let dir = base.join("rt");
        std::fs::create_dir(&dir).unwrap();
        let check = |mode: u32| {
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(mode)).unwrap();
            check_folder(&dir, &std::fs::symlink_metadata(&dir).unwrap(), euid)
        };
        assert_eq!(check(0o700), Ok(()));
        assert_eq!(check(0o770), Ok(()), "a group granted on purpose");
        let e = check(0o777).unwrap_err();
        assert!(e.contains("mode 0777") && e.contains("every local user"), "{e}");
        assert!(check(0o701).is_err(), "search permission for others is entering");
        let e = check_folder(&dir, &std::fs::symlink_metadata(&dir).unwrap(), euid + 1).unwrap_err();
        assert!(e.contains("belongs to uid"), "{e}");
        std::os::unix::fs::symlink(&dir, base.join("link")).unwrap();
        let e =
            check_folder(&base.join("link"), &std::fs::symlink_metadata(base.join("link")).unwrap(), euid).unwrap_err();
        assert!(e.contains("symbolic link"), "{e}");
        std::fs::write(base.join("file"), b"").unwrap();
        let e =
            check_folder(&base.join("file"), &std::fs::symlink_metadata(base.join("file")).unwrap(), euid).unwrap_err();
        assert!(e.contains("not a folder"), "{e}");
        // The private default is created 0700 and passes; a configured one that is missing is named.
        let private = IpcRoot { root: base.join("p/iceoryx2"), dir: base.join("p"), configured: false };
        private.check_for_daemon().unwrap();
        assert_eq!(std::fs::metadata(base.join("p")).unwrap().permissions().mode() & 0o777, 0o700);
        let missing = IpcRoot { root: base.join("m/iceoryx2"), dir: base.join("m"), configured: true };
        let e = missing.check_for_daemon().unwrap_err();
        assert!(e.contains("m:") && e.contains("root-path"), "{e}");
        let _ = std::fs::remove_dir_all(&base);
    }
}
