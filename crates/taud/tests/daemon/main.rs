//! taud's integration tests, one binary: the zero-allocation proof on the real-time thread (`alloc`), the
//! binary as a user and systemd run it (`cli`), and the unit file (`systemd`).
//!
//! Not here: unit tests of the modules (next to them), the loop's logic (`tau-loop`'s tests).

mod alloc;
mod bridge_alloc;
mod bridge_stream;
mod cli;
mod faults;
mod ipc;
mod isolation;
mod main_job;
mod multi_user;
mod python;
mod restart;
mod rig;
mod systemd;
mod watchdog;

use std::path::PathBuf;

/// The repository's configuration file.
pub fn repo_config() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml")
}

/// A temporary directory for one test, removed and re-created.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("taud-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A fresh private runtime directory (0700) for one run of the binary, given to it as `RUNTIME_DIRECTORY` (as
/// systemd does), so that a fault one test latches (kept across restarts: `taud::fault`) never reaches another
/// test or the user's own `taud`.
pub fn private_runtime_dir() -> PathBuf {
    use std::os::unix::fs::DirBuilderExt;
    static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("taud-test-{}-run{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::DirBuilder::new().mode(0o700).create(&d).expect("runtime dir");
    d
}

/// The repository configuration without its daemon tables (`[rt]`, `[safety]`, `[device]`, `[[wall]]`).
pub fn model_config_text() -> String {
    let text = std::fs::read_to_string(repo_config()).expect("config/tau.toml");
    let cut = text.find("\n[rt]").expect("config/tau.toml has an [rt] table");
    // The gain file stays the repository's wherever the copy is written.
    let gains = repo_config().parent().unwrap().join("gains.json");
    let text = text[..cut + 1].replacen(
        "gain_file = \"gains.json\"",
        &format!("gain_file = {:?}", gains.display().to_string()),
        1,
    );
    assert!(text.contains(&gains.display().to_string()), "the gain file edit applies");
    text
}

/// The repository configuration's model sections with the daemon tables `extra`, written to a temp file. Without
/// an `[ipc]` table in `extra`, the daemon gets an instance of its own (`t<pid>-<name>`): parallel tests must not
/// meet on the default instance, whose lock lets only one daemon run.
pub fn config_with(name: &str, extra: &str) -> PathBuf {
    let path = temp_dir(name).join("tau.toml");
    let ipc =
        if extra.contains("[ipc]") { String::new() } else { format!("\n[ipc]\ninstance = {:?}\n", instance(name)) };
    std::fs::write(&path, format!("{}\n{extra}{ipc}", model_config_text())).expect("write config");
    path
}

/// An IPC instance name for test `name` of this process (≤ 32 of the allowed characters).
pub fn instance(name: &str) -> String {
    let clean: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '-' }).collect();
    let mut s = format!("t{}-{clean}", std::process::id());
    s.truncate(tau_config::ipc::INSTANCE_CHARS_MAX);
    s
}
