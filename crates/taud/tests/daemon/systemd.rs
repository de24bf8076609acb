//! The unit file `systemd/taud.service`: `systemd-analyze verify` accepts it (with the built binary put in
//! place of `/usr/local/bin/taud`), `systemd-analyze security --offline=true` rates its exposure at or
//! below [`EXPOSURE_MAX`] (the value in docs/realtime.md), iceoryx2's shared memory works under it, and its
//! watchdog and restart settings keep a latched fault latched without a restart loop.
//!
//! Not here: installing the unit (README, docs/realtime.md).

use std::path::PathBuf;
use std::process::Command;

use crate::temp_dir;

/// The exposure reached with RT scheduling, CAN and iceoryx2's shared memory still working (docs/realtime.md).
const EXPOSURE_MAX: f64 = 1.6;

/// The last value of `key=` in the unit's `[section]` (`None`: not set there).
fn setting(unit: &str, section: &str, key: &str) -> Option<String> {
    let mut current = "";
    let mut found = None;
    for l in unit.lines().map(str::trim) {
        if let Some(s) = l.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = s;
        } else if current == section
            && let Some(v) = l.strip_prefix(key).and_then(|l| l.strip_prefix('='))
        {
            found = Some(v.trim().to_string());
        }
    }
    found
}

fn unit_text() -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../systemd/taud.service");
    std::fs::read_to_string(&path).expect("systemd/taud.service")
}

/// The unit with the built binary in place of the installed one, in a temp dir.
fn unit_for_test(name: &str) -> PathBuf {
    assert!(
        Command::new("systemd-analyze").arg("--version").output().is_ok(),
        "systemd-analyze is needed to check the unit file: install Debian's `systemd` (`cargo xtask test` does)"
    );
    let text = unit_text();
    assert!(text.contains("ExecStart=/usr/local/bin/taud "), "ExecStart points at the installed binary");
    let unit = temp_dir(name).join("taud.service");
    std::fs::write(&unit, text.replace("/usr/local/bin/taud", env!("CARGO_BIN_EXE_taud"))).unwrap();
    unit
}

#[test]
fn the_unit_verifies() {
    let unit = unit_for_test("verify");
    let o = Command::new("systemd-analyze").args(["verify", "--man=no"]).arg(&unit).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let complaints: Vec<&str> = err.lines().filter(|l| l.contains("taud.service")).collect();
    assert!(o.status.success() && complaints.is_empty(), "systemd-analyze verify: {err}");
}

#[test]
fn the_exposure_stays_at_or_below_the_documented_value() {
    let unit = unit_for_test("security");
    let o =
        Command::new("systemd-analyze").args(["security", "--offline=true", "--no-pager"]).arg(&unit).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let line =
        out.lines().find(|l| l.contains("Overall exposure level")).unwrap_or_else(|| panic!("no exposure in: {out}"));
    let value: f64 =
        line.split_whitespace().find_map(|w| w.parse().ok()).unwrap_or_else(|| panic!("no number in {line:?}"));
    assert!(value <= EXPOSURE_MAX, "exposure {value} > {EXPOSURE_MAX}: {line}");
    let docs =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/realtime.md")).unwrap();
    assert!(docs.contains(&format!("exposure {EXPOSURE_MAX:.1}")), "docs/realtime.md states the ceiling");
}

/// iceoryx2's shared memory works under the unit: `/dev/shm` is the host's (no private one), nothing removes the
/// segments on stop, the root folder of `systemd/iceoryx2.toml` is the unit's runtime directory (kept over a
/// restart, open to the group only), and the publisher's segments may be locked (docs/ipc.md, "Permissions
/// model").
#[test]
fn the_unit_keeps_iceoryx2_shared_memory_working() {
    let unit = unit_text();
    let value = |key: &str| setting(&unit, "Service", key);
    for (key, allowed) in [
        ("PrivateDevices", "no"),
        ("RemoveIPC", "no"),
        ("UMask", "0007"),
        ("LimitMEMLOCK", "infinity"),
        ("RuntimeDirectory", "taud"),
        ("RuntimeDirectoryMode", "0770"),
        ("RuntimeDirectoryPreserve", "yes"),
        ("User", "taud"),
        ("Group", "taud"),
    ] {
        assert_eq!(value(key).as_deref(), Some(allowed), "{key}= must be {allowed}");
    }
    assert!(value("DynamicUser").is_none_or(|v| v == "no"), "DynamicUser= removes the shared memory on stop");
    let iox = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../systemd/iceoryx2.toml"))
        .expect("systemd/iceoryx2.toml");
    let root: toml::Value = toml::from_str(&iox).expect("systemd/iceoryx2.toml is TOML");
    assert_eq!(
        root["global"]["root-path"].as_str(),
        Some("/run/taud/iceoryx2/"),
        "the root is in RuntimeDirectory=taud"
    );
}

/// The watchdog and the restart policy (docs/realtime.md, "systemd"): systemd passes `WatchdogSec=` as
/// `WATCHDOG_USEC` and the daemon feeds every quarter of it (in `Fault` too), a failing daemon is restarted at
/// most `StartLimitBurst=` times per `StartLimitIntervalSec=`, configuration errors (2) and a refused real-time
/// set-up (3) not at all, and the runtime directory (with the latched fault's file) outlives a restart.
#[test]
fn the_unit_keeps_a_latched_fault_without_a_restart_loop() {
    let unit = unit_text();
    for (section, key, expected) in [
        ("Service", "Type", "notify"),
        ("Service", "NotifyAccess", "main"),
        ("Service", "WatchdogSec", "2s"),
        ("Service", "Restart", "on-failure"),
        ("Service", "RestartSec", "2s"),
        ("Service", "RestartPreventExitStatus", "2 3"),
        ("Service", "RuntimeDirectory", "taud"),
        ("Service", "RuntimeDirectoryPreserve", "yes"),
        ("Unit", "StartLimitIntervalSec", "60s"),
        ("Unit", "StartLimitBurst", "5"),
    ] {
        assert_eq!(setting(&unit, section, key).as_deref(), Some(expected), "[{section}] {key}= must be {expected}");
    }
    // The exit codes the unit does not retry are the daemon's for configuration and refused real time.
    assert_eq!((taud::exit::CONFIG, taud::exit::RT_REFUSED), (2, 3));
    // Restarts within the window: at RestartSec=2s a crash at start uses up the burst in about 10 s, well inside 60 s.
    let docs =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/realtime.md")).unwrap();
    for said in ["StartLimitBurst=5", "StartLimitIntervalSec=60s", "RestartPreventExitStatus=2 3", "WatchdogSec/4"] {
        assert!(docs.contains(said), "docs/realtime.md explains {said}");
    }
}
