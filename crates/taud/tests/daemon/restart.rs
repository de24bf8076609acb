//! Faults survive restarts, against the `taud` binary in sim mode with its own runtime directory
//! (`RUNTIME_DIRECTORY`, as systemd sets it) and IPC instance: a hand that shoves the armed tool out of the
//! workspace latches a fault, which is kept in `fault-<instance>.json`; the next start (another, harmless
//! configuration, the same runtime directory and instance) comes up in that fault with zero torque and stays there
//! until the IPC `clear-fault`; after the clear and the stillness check `auto_arm` arms, and the file is gone.
//!
//! Not here: the loop's own start-in-fault logic (`tau-loop`'s `tests/cycle.rs`), systemd's notify protocol
//! (`watchdog.rs`).

use std::fs::File;
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use tau_ipc::{CommandClient, CommandRequest, ServiceNames};

use crate::cli::wait;
use crate::ipc::{next_state, reader};

pub(crate) const TAUD: &str = env!("CARGO_BIN_EXE_taud");

/// A hand that shoves the tool along +y with 60 N from 0.1 s after the simulated user lets go of it (after the
/// 0.2 s soft start that follows the arming): far more than the 1.5 N·m drives hold, so the TCP leaves the
/// workspace (or goes too fast) and the loop faults within a few tens of ms.
pub(crate) const SHOVE: &str = "name = \"shove\"\ndescription = \"60 N along +y: out of the workspace\"\n\
    duration_s = 1.0\n[[hand.force]]\nkind = \"step\"\nforce_n = [0.0, 60.0, 0.0]\nat_s = 0.1\n\
    [analysis]\nevent_s = 0.1\n";

/// A private runtime directory for one test (0700, as taud would create it).
pub(crate) fn runtime_dir(name: &str) -> PathBuf {
    let d = crate::temp_dir(name).join("run");
    std::fs::DirBuilder::new().mode(0o700).create(&d).unwrap();
    d
}

/// A configuration of the repository's model with `daemon` tables and, if `shove`, the shoving hand; in its own
/// folder `name`.
pub(crate) fn config(name: &str, instance: &str, shove: bool) -> PathBuf {
    let device = if shove { "[device]\nkind = \"sim\"\n[device.sim]\nscenario = \"shove.toml\"\n" } else { "" };
    let path = crate::config_with(
        name,
        &format!(
            "[rt]\nrequired = false\n[safety]\nauto_arm = true\nstill_cycles = 100\nsoft_start_s = 0.2\noverruns_max = 64\n\
             overrun_window_cycles = 64\n{device}[ipc]\ninstance = {instance:?}\n"
        ),
    );
    std::fs::write(path.with_file_name("shove.toml"), SHOVE).unwrap();
    path
}

/// Starts taud with `config`, its log in `log`, and `env`.
pub(crate) fn spawn(config: &Path, args: &[&str], env: &[(&str, &Path)], log: &Path) -> Child {
    spawn_exe(Path::new(TAUD), config, args, env, log)
}

/// [`spawn`] of the binary `exe` (e.g. the release build).
pub(crate) fn spawn_exe(exe: &Path, config: &Path, args: &[&str], env: &[(&str, &Path)], log: &Path) -> Child {
    let mut c = Command::new(exe);
    c.args(["--config", config.to_str().unwrap()])
        .args(args)
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .env("RUST_LOG", "info")
        .stderr(Stdio::from(File::create(log).unwrap()));
    for (k, v) in env {
        c.env(k, v);
    }
    c.spawn().expect("spawn taud")
}

#[test]
fn a_fault_survives_a_restart_and_only_a_still_clear_arms_again() {
    let instance = format!("taud-t{}-restart", std::process::id());
    let run = runtime_dir("restart-run");
    let fault_file = run.join(format!("fault-{instance}.json"));
    let env = [("RUNTIME_DIRECTORY", run.as_path())];

    // 1. The shove: armed after the stillness check, then pushed out; the fault is kept.
    let shove = config("restart-shove", &instance, true);
    let summary = shove.with_file_name("summary.json");
    let log1 = shove.with_file_name("taud.log");
    let mut first = spawn(&shove, &["--run-seconds", "1.5", "--summary-json", summary.to_str().unwrap()], &env, &log1);
    assert_eq!(wait(&mut first, Duration::from_secs(30)), Some(0), "{}", std::fs::read_to_string(&log1).unwrap());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let transitions = s["transitions"].as_array().unwrap();
    let (fault_cycle, fault_mode) = transitions
        .iter()
        .find(|t| t[1].as_str().unwrap().starts_with("fault"))
        .map(|t| (t[0].as_u64().unwrap(), t[1].as_str().unwrap().to_string()))
        .unwrap_or_else(|| panic!("the shove faults: {s}"));
    let armed = transitions.iter().find(|t| t[1] == "free").map(|t| t[0].as_u64().unwrap());
    assert!(armed.is_some_and(|c| c > 100), "auto_arm waited for 100 still cycles: {transitions:?}");
    eprintln!("first run: armed at cycle {armed:?}, {fault_mode} at cycle {fault_cycle}");
    let kept: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&fault_file).unwrap()).unwrap();
    assert_eq!(kept["cycle"].as_u64(), Some(fault_cycle), "{kept}");
    assert_eq!(format!("fault ({})", kept["cause"].as_str().unwrap()), fault_mode, "{kept}");
    assert!(kept["text"].as_str().unwrap().contains("clear-fault"), "{kept}");

    // 2. A restart with a harmless configuration: latched in the same fault, zero torque, until a clear.
    let calm = config("restart-calm", &instance, false);
    let log2 = calm.with_file_name("taud.log");
    let mut second = spawn(&calm, &["--run-seconds", "60"], &env, &log2);
    let mut r = reader(&instance, "restart-test-rx");
    let (cause, detail) = (kept["cause_code"].as_u64().unwrap() as u8, kept["cause_detail"].as_u64().unwrap() as u8);
    let mut seen = 0;
    let mut last = next_state(&mut r);
    while last.cycle < 1000 {
        assert_eq!((last.mode, last.fault_cause, last.fault_detail), (4, cause, detail), "cycle {}", last.cycle);
        assert_eq!(last.torque_nm, [0.0; 6], "no torque in the kept fault (cycle {})", last.cycle);
        seen += 1;
        last = next_state(&mut r);
    }
    assert!(seen > 100, "states seen: {seen}");
    assert!(fault_file.exists(), "the file stays while the fault is latched");
    // The clear (the device is still: the simulated user holds it): Fault → Init → Ready → armed by auto_arm.
    let mut c = CommandClient::new(ServiceNames::new(&instance).unwrap(), "restart-test").unwrap();
    let resp = c.send(CommandRequest::clear_fault(), Duration::from_secs(5)).expect("a response");
    assert_eq!(resp.status, tau_ipc::command::status::ACCEPTED, "{}", resp.message());
    let t = Instant::now();
    let free = loop {
        let s = next_state(&mut r);
        if s.mode == 2 {
            break s;
        }
        assert!(s.mode != 4 || s.torque_nm == [0.0; 6]);
        assert!(t.elapsed() < Duration::from_secs(5), "armed within 5 s of the clear (mode {})", s.mode);
    };
    eprintln!("second run: in the kept fault until the clear; armed at cycle {}", free.cycle);
    let t = Instant::now();
    while fault_file.exists() {
        assert!(t.elapsed() < Duration::from_secs(2), "the clear removes {}", fault_file.display());
        std::thread::sleep(Duration::from_millis(10));
    }
    crate::cli::kill(&second, "TERM");
    assert_eq!(wait(&mut second, Duration::from_secs(10)), Some(0));
    let log = std::fs::read_to_string(&log2).unwrap();
    assert_eq!(log.matches("starting latched, from an earlier run").count(), 1, "logged once: {log}");
    assert!(log.contains(&format!("fault cleared: {} removed", fault_file.display())), "{log}");
}
