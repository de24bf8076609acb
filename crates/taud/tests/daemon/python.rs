//! The Python reader (`examples/python/tau_state.py`, iceoryx2's PyPI bindings of the Rust crate's version)
//! against a live `taud` in sim mode: installs `iceoryx2==0.10.0` with pip itself, checks the documented layout,
//! then reads 200 states with increasing cycle counters and the daemon's modes. `cargo xtask test` runs it with
//! the workspace's tests.

use std::process::{Command, Stdio};

fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".into())
}

#[test]
fn the_python_reader_reads_a_live_daemon() {
    let py = python();
    let pip = Command::new(&py)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "iceoryx2==0.10.0"])
        .status()
        .expect("python3 with pip");
    assert!(pip.success(), "pip install iceoryx2==0.10.0");
    let repo = crate::repo_config().parent().unwrap().parent().unwrap().to_path_buf();
    let script = repo.join("examples/python/tau_state.py");
    let layout = Command::new(&py)
        .arg(&script)
        .args(["--check-layout", repo.join("docs/ipc.md").to_str().unwrap()])
        .status()
        .unwrap();
    assert!(layout.success(), "tau_state.py's structure matches docs/ipc.md");

    let inst = format!("taud-t{}-py", std::process::id());
    let path = crate::config_with(
        "python",
        &format!(
            "[rt]\nrequired = false\n[safety]\nauto_arm = true\nsoft_start_s = 0.2\noverruns_max = 64\noverrun_window_cycles = 64\n[ipc]\ninstance = {inst:?}\n"
        ),
    );
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_taud"))
        .args(["--config", path.to_str().unwrap(), "--run-seconds", "30"])
        .env_remove("NOTIFY_SOCKET")
        .env("RUNTIME_DIRECTORY", crate::private_runtime_dir())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = Command::new(&py)
        .arg(&script)
        .args(["--instance", &inst, "--count", "200", "--timeout-s", "20"])
        .current_dir(iceoryx2_folder())
        .output()
        .unwrap();
    let _ = Command::new("kill").args(["-TERM", &daemon.id().to_string()]).status();
    assert_eq!(daemon.wait().unwrap().code(), Some(0));
    assert!(out.status.success(), "tau_state.py: {}", String::from_utf8_lossy(&out.stderr));
    let states: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l:?}: {e}")))
        .collect();
    assert_eq!(states.len(), 200);
    let cycles: Vec<u64> = states.iter().map(|s| s["cycle"].as_u64().expect("a cycle counter")).collect();
    assert!(cycles.windows(2).all(|w| w[1] > w[0]), "increasing counters: {cycles:?}");
    let modes: Vec<&str> = states.iter().map(|s| s["mode"].as_str().expect("a mode name")).collect();
    // Only names: on the shared CI machine the loop may fault (e.g. overruns), which is not the reader's business.
    assert!(
        modes.iter().all(|m| ["init", "ready", "free", "contact", "fault", "safe-stop"].contains(m)),
        "the daemon's modes by name: {modes:?}"
    );
}

/// A working folder whose `config/iceoryx2.toml` puts the Python bindings (which read iceoryx2's configuration
/// files, not tau's rule) on this process's IPC root, as docs/ipc.md tells a Python user to do.
fn iceoryx2_folder() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tau-python-cwd-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("config")).unwrap();
    std::fs::write(dir.join("config/iceoryx2.toml"), tau_ipc::IpcRoot::get().iceoryx2_toml()).unwrap();
    dir
}
