//! The Python reader (`examples/python/tau_state.py`, iceoryx2 0.10.0 from PyPI) against a publisher in this
//! process: its layout equals the documented table, and it reads the published states intact and in order.
//! The test installs the package itself; it is skipped, saying so, only if the package cannot be installed.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use tau_ipc::state::{PHASES, STATE_VERSION};
use tau_ipc::{PhaseSummary, PublisherSettings, ServiceNames, State, StateSource, publisher};

const PACKAGE: &str = "iceoryx2==0.10.0";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Makes `import iceoryx2` work (pip install if needed); `Err` says why it cannot.
fn ensure_package() -> Result<(), String> {
    let imports = || Command::new(python()).args(["-c", "import iceoryx2"]).status().is_ok_and(|s| s.success());
    if imports() {
        return Ok(());
    }
    let out = Command::new(python())
        .args(["-m", "pip", "install", "--quiet", PACKAGE])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python()))?;
    if out.status.success() && imports() {
        Ok(())
    } else {
        Err(format!("pip install {PACKAGE} failed: {}", String::from_utf8_lossy(&out.stderr).trim()))
    }
}

struct Paced {
    start: Instant,
    next: u64,
}

impl StateSource for Paced {
    fn pop(&mut self) -> Option<State> {
        if self.next > self.start.elapsed().as_millis() as u64 + 1 {
            return None;
        }
        let c = self.next;
        self.next += 1;
        let mut s =
            State { version: STATE_VERSION, cycle: c, t_ns: c * 1_000_000, mode: 3, flags: 2, ..Default::default() };
        s.q_rad = [c as f64 * 1e-3, -0.25, 0.5, 0.125, 1.0, 2.0];
        s.tcp_position_m = [0.01, -0.02, 0.15];
        s.torque_nm[5] = -1.5;
        s.penetration_m = 0.002;
        s.force_n = [0.0, 0.0, 4.0];
        s.phase_ns[7] = 55;
        Some(s)
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        [PhaseSummary::default(); PHASES]
    }
}

#[test]
fn the_python_reader_reads_the_published_state() {
    let script = root().join("examples/python/tau_state.py");
    let layout = Command::new(python())
        .arg(&script)
        .arg("--check-layout")
        .arg(root().join("docs/ipc.md"))
        .output()
        .expect("python3 runs");
    assert!(layout.status.success(), "layout differs: {}", String::from_utf8_lossy(&layout.stderr));

    if let Err(why) = ensure_package() {
        eprintln!("SKIPPED the_python_reader_reads_the_published_state: {why}");
        return;
    }
    let instance = format!("tau-test-{}-python", std::process::id());
    let names = ServiceNames::new(&instance).unwrap();
    let _daemon = publisher::spawn(Paced { start: Instant::now(), next: 1 }, PublisherSettings::new(names)).unwrap();
    let out = Command::new(python())
        .arg(&script)
        .args(["--instance", &instance, "--count", "50", "--timeout-s", "20"])
        .current_dir(iceoryx2_folder())
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "reader failed: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
    let states: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(states.len(), 50);
    let cycles: Vec<u64> = states.iter().map(|s| s["cycle"].as_u64().unwrap()).collect();
    assert!(cycles.windows(2).all(|w| w[1] == w[0] + 1), "consecutive: {cycles:?}");
    let s = &states[10];
    let c = s["cycle"].as_u64().unwrap();
    assert_eq!(s["t_ns"].as_u64(), Some(c * 1_000_000));
    assert_eq!(s["mode"], "contact");
    assert_eq!(s["contact"], true);
    // Within an ulp: Python prints the exact double, but serde_json's default float parser (no `float_roundtrip`)
    // may land one ulp off (seen: 0.11900000000000001 read back as 0.119).
    let q0 = s["q_rad"][0].as_f64().unwrap();
    assert!((q0 - c as f64 * 1e-3).abs() <= 2.0 * f64::EPSILON * q0.abs(), "q_rad[0] = {q0} for cycle {c}");
    assert_eq!(s["q_rad"][5].as_f64(), Some(2.0));
    assert_eq!(s["tcp_position_m"][2].as_f64(), Some(0.15));
    assert_eq!(s["torque_nm"][5].as_f64(), Some(-1.5));
    assert_eq!(s["penetration_m"].as_f64(), Some(0.002));
    assert_eq!(s["force_n"][2].as_f64(), Some(4.0));
    assert_eq!(s["phase_ns"]["wakeup"].as_u64(), Some(55));
}

/// A working folder whose `config/iceoryx2.toml` puts the Python bindings (which read iceoryx2's configuration
/// files, not tau's rule) on this process's IPC root, as docs/ipc.md tells a Python user to do.
fn iceoryx2_folder() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tau-python-cwd-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("config")).unwrap();
    std::fs::write(dir.join("config/iceoryx2.toml"), tau_ipc::IpcRoot::get().iceoryx2_toml()).unwrap();
    dir
}
