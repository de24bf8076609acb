//! The permissions model of docs/ipc.md with real users: `taud` runs as its own user (primary group `tau-mu`, umask
//! 0007) with the iceoryx2 root inside a folder only that user and group may enter (as `RuntimeDirectory=taud`,
//! mode 0770, gives it under systemd); a `tau-monitor` of another user in the group attaches and receives
//! consecutive states; one killed with SIGKILL is followed by another that attaches; a user outside the group is
//! refused with a message that names the folder and the fix.
//!
//! Needs root (it creates the three system users and switches to them with `setpriv`); without root it says so
//! and passes, unless `TAU_REQUIRE_ROOT_TESTS` is set (`cargo xtask test` sets it: CI runs as root).
//!
//! Not here: the IPC functions themselves (`ipc.rs`, as root).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

pub(crate) const GROUP: &str = "tau-mu";
pub(crate) const DAEMON: &str = "tau-mu-daemon";
pub(crate) const MEMBER: &str = "tau-mu-member";
pub(crate) const OTHER: &str = "tau-mu-other";

pub(crate) fn is_root() -> bool {
    Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.trim_ascii() == b"0")
}

pub(crate) fn run(cmd: &mut Command) -> Output {
    let o = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(o.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&o.stderr));
    o
}

fn exists(user_or_group: &str, db: &str) -> bool {
    Command::new("getent").args([db, user_or_group]).output().is_ok_and(|o| o.status.success())
}

/// The group and the three users (system accounts without a home or a shell), created once per machine.
pub(crate) fn ensure_accounts() {
    if !exists(GROUP, "group") {
        run(Command::new("groupadd").args(["--system", GROUP]));
    }
    for (user, primary, extra) in [(DAEMON, Some(GROUP), None), (MEMBER, None, Some(GROUP)), (OTHER, None, None)] {
        if exists(user, "passwd") {
            continue;
        }
        let mut c = Command::new("useradd");
        c.args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin"]);
        match primary {
            Some(g) => c.args(["--gid", g]),
            None => c.arg("--user-group"),
        };
        if let Some(g) = extra {
            c.args(["--groups", g]);
        }
        run(c.arg(user));
    }
}

/// `program args…` as `user` (its groups included) in `dir`, where `./config/iceoryx2.toml` sets the root.
pub(crate) fn as_user(user: &str, dir: &Path, program: &Path) -> Command {
    let primary = if user.ends_with("-daemon") { GROUP } else { user };
    let mut c = Command::new("setpriv");
    c.args(["--reuid", user, "--regid", primary, "--init-groups", "--"]).arg(program).current_dir(dir);
    c
}

/// Up to `n` JSON state lines of a monitor, within `timeout`.
pub(crate) fn lines(child: &mut Child, n: usize, timeout: Duration) -> Vec<serde_json::Value> {
    let out = child.stdout.take().expect("piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let t = Instant::now();
    let mut got = Vec::new();
    while got.len() < n {
        let left = timeout.saturating_sub(t.elapsed());
        match rx.recv_timeout(left) {
            Ok(l) => got.push(serde_json::from_str(&l).unwrap_or_else(|e| panic!("{l:?}: {e}"))),
            Err(_) => break,
        }
    }
    got
}

pub(crate) fn monitor(dir: &Path, user: &str, instance: &str, count: Option<usize>) -> Child {
    let mut c = as_user(user, dir, &dir.join("bin/tau-monitor"));
    c.args(["--instance", instance, "--json"]);
    if let Some(n) = count {
        c.args(["--count", &n.to_string()]);
    }
    c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

pub(crate) fn consecutive(states: &[serde_json::Value]) -> bool {
    let cycles: Vec<u64> = states.iter().filter_map(|s| s["cycle"].as_u64()).collect();
    cycles.len() == states.len() && cycles.windows(2).all(|w| w[1] == w[0] + 1)
}

/// A folder laid out like the rig: binaries, configuration, and the iceoryx2 root under a 0770 folder of the
/// daemon's user and group.
pub(crate) fn rig(name: &str, instance: &str) -> PathBuf {
    rig_for(name, instance, DAEMON)
}

/// [`rig`] for the daemon user `daemon` (primary group [`GROUP`]).
pub(crate) fn rig_for(name: &str, instance: &str, daemon: &str) -> PathBuf {
    let dir = crate::temp_dir(name);
    let repo_config = crate::repo_config().parent().unwrap().to_path_buf();
    for d in ["bin", "config", "scenarios"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    std::fs::copy(env!("CARGO_BIN_EXE_taud"), dir.join("bin/taud")).unwrap();
    std::fs::copy(crate::ipc::monitor_exe(), dir.join("bin/tau-monitor")).unwrap();
    std::fs::copy(repo_config.join("gains.json"), dir.join("gains.json")).unwrap();
    std::fs::copy(repo_config.join("scenarios/wall-push-10n.toml"), dir.join("scenarios/wall-push-10n.toml")).unwrap();
    let text = crate::model_config_text().replacen(
        &format!("gain_file = {:?}", repo_config.join("gains.json").display().to_string()),
        "gain_file = \"gains.json\"",
        1,
    );
    let daemon_tables = format!(
        "[rt]\nrequired = false\n[safety]\nauto_arm = true\nsoft_start_s = 0.2\noverruns_max = 64\n\
         overrun_window_cycles = 64\n[device]\nkind = \"sim\"\n[device.sim]\nscenario = \"scenarios/wall-push-10n.toml\"\n\
         [ipc]\ninstance = {instance:?}\n"
    );
    std::fs::write(dir.join("tau.toml"), text + &daemon_tables).unwrap();
    std::fs::write(
        dir.join("config/iceoryx2.toml"),
        format!("[global]\nroot-path = \"{}/\"\n", dir.join("run/iceoryx2").display()),
    )
    .unwrap();
    std::fs::create_dir_all(dir.join("run")).unwrap();
    run(Command::new("chown").arg(format!("{daemon}:{GROUP}")).arg(dir.join("run")));
    run(Command::new("chmod").args(["0770"]).arg(dir.join("run")));
    run(Command::new("chmod").args(["-R", "a+rX"]).arg(&dir));
    run(Command::new("chmod").args(["0770"]).arg(dir.join("run")));
    dir
}

#[test]
fn a_group_member_s_monitor_attaches_a_killed_one_is_replaced_and_others_are_refused() {
    if !is_root() {
        assert!(
            std::env::var_os("TAU_REQUIRE_ROOT_TESTS").is_none(),
            "TAU_REQUIRE_ROOT_TESTS is set but this test does not run as root"
        );
        eprintln!("multi_user: skipped (needs root to create users; CI runs it as root)");
        return;
    }
    ensure_accounts();
    let instance = format!("taud-mu{}", std::process::id());
    let dir = rig("multi-user", &instance);
    let summary = dir.join("run/summary.json");
    let mut c = as_user(DAEMON, &dir, &dir.join("bin/taud"));
    c.args(["--config", "tau.toml", "--run-seconds", "60", "--summary-json"]).arg(&summary);
    // The runtime directory as systemd's RuntimeDirectory= makes it: the daemon's, 0770 with its group.
    c.env("RUNTIME_DIRECTORY", dir.join("run"));
    let daemon =
        c.env_remove("NOTIFY_SOCKET").stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("taud as its user");

    // A member of the group: attaches (waiting for the daemon's services) and receives consecutive states.
    let mut m1 = monitor(&dir, MEMBER, &instance, Some(200));
    let states = lines(&mut m1, 200, Duration::from_secs(30));
    assert_eq!(states.len(), 200, "the member's monitor received 200 states");
    assert!(consecutive(&states), "consecutive cycles: {:?}", states.iter().map(|s| &s["cycle"]).collect::<Vec<_>>());
    assert!(m1.wait().unwrap().success());

    // Killed with SIGKILL (its node is left dead), then another attaches.
    let mut m2 = monitor(&dir, MEMBER, &instance, None);
    assert_eq!(lines(&mut m2, 5, Duration::from_secs(20)).len(), 5, "the second monitor attached");
    m2.kill().unwrap();
    let _ = m2.wait();
    let mut m3 = monitor(&dir, MEMBER, &instance, Some(50));
    let after = lines(&mut m3, 50, Duration::from_secs(20));
    assert_eq!(after.len(), 50, "a monitor attaches after one was killed");
    assert!(consecutive(&after));
    assert!(m3.wait().unwrap().success());

    // A user outside the group cannot reach the services, and is told why.
    let other = as_user(OTHER, &dir, &dir.join("bin/tau-monitor"))
        .args(["--instance", &instance, "--json", "--count", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && other.stdout.is_empty(), "refused: {err}");
    assert!(err.contains("Permission denied") && err.contains("docs/ipc.md"), "{err}");
    assert!(err.contains(&dir.join("run").display().to_string()), "names the folder: {err}");

    // The daemon ran on undisturbed and stops cleanly.
    run(Command::new("kill").args(["-TERM", &daemon.id().to_string()]));
    let out = daemon.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["device_enabled"], false);
    assert!(s["ipc"]["published"].as_u64().unwrap() > 250, "{}", s["ipc"]);
    let _ = std::fs::remove_dir_all(&dir);
}
