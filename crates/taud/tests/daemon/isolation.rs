//! Nobody outside the loop can take it down or command it uninvited (issue 13; docs/ipc.md, "Trust boundary"):
//!
//! - another local user scribbles random bytes, round after round, into every shared-memory segment and file of
//!   the daemon's IPC it can open, while the daemon holds contact: the loop keeps running (no fault, torques within
//!   their limits, exit 0 on SIGTERM, zero torque last); the gateway process may die, and publishing resumes;
//! - the gateway killed with SIGKILL, again and again, under load: the same, and each time it comes back;
//! - a second daemon on the same instance is refused at once and names the first one's PID;
//! - commands: a member of `[ipc] command_group` may command, a user outside it cannot even reach the socket (in the
//!   private default layout nor in the systemd one), and with the folder opened by hand the daemon still refuses it
//!   by its user id.
//!
//! The daemon runs as its own user (`tau-iso-daemon`, primary group `tau-mu`) in the rig layout of
//! `multi_user.rs` (the iceoryx2 root under a 0770 folder of that user). Needs root, like `multi_user.rs`.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::multi_user::{GROUP, MEMBER, OTHER, as_user, ensure_accounts, is_root, lines, monitor, rig_for, run};

/// The daemon's user of each test: the scribbler writes to every file of its daemon's user, and the tests run in
/// parallel, so each has its own.
const ISO_DAEMON: &str = "tau-iso-daemon";
const KILL_DAEMON: &str = "tau-isk-daemon";
const CMD_DAEMON: &str = "tau-isc-daemon";
const DAMAGE_DAEMON: &str = "tau-isd-daemon";

fn root_or_skip(test: &str, daemon: &str) -> bool {
    if is_root() {
        ensure_accounts();
        let known = Command::new("getent").args(["passwd", daemon]).output().is_ok_and(|o| o.status.success());
        if !known {
            run(Command::new("useradd").args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                "--gid",
                GROUP,
                daemon,
            ]));
        }
        return true;
    }
    assert!(
        std::env::var_os("TAU_REQUIRE_ROOT_TESTS").is_none(),
        "TAU_REQUIRE_ROOT_TESTS is set but this test does not run as root"
    );
    eprintln!("{test}: skipped (needs root to create users; CI runs it as root)");
    false
}

struct Daemon {
    child: Child,
    dir: std::path::PathBuf,
    summary: std::path::PathBuf,
}

/// taud of the rig in `dir` as its user, for at most `seconds`.
fn start(dir: &Path, user: &str, seconds: u32) -> Daemon {
    let summary = dir.join("run/summary.json");
    let mut c = as_user(user, dir, &dir.join("bin/taud"));
    c.args(["--config", "tau.toml", "--run-seconds", &seconds.to_string(), "--summary-json"]).arg(&summary);
    // The log in a file: a failing assertion names it (the folder stays for a look).
    let log = std::fs::File::create(dir.join("taud.log")).unwrap();
    let child = c.env_remove("NOTIFY_SOCKET").stdout(Stdio::null()).stderr(log).spawn().unwrap();
    Daemon { child, dir: dir.to_path_buf(), summary }
}

impl Daemon {
    /// SIGTERM; asserts exit 0; the summary and the log.
    fn stop(self) -> (serde_json::Value, String) {
        run(Command::new("kill").args(["-TERM", &self.child.id().to_string()]));
        let status = self.child.wait_with_output().unwrap().status;
        let log = std::fs::read_to_string(self.dir.join("taud.log")).unwrap_or_default();
        assert_eq!(status.code(), Some(0), "taud exits 0 on SIGTERM: {log}");
        let s = serde_json::from_str(&std::fs::read_to_string(&self.summary).unwrap()).unwrap();
        let _ = std::fs::remove_dir_all(&self.dir);
        (s, log)
    }

    /// The gateway's PID (the daemon's one child), within 10 s.
    fn gateway(&self) -> u32 {
        let pid = self.child.id();
        let t = Instant::now();
        loop {
            // Children are listed per thread: the gateway is the `taud-gateway` thread's.
            let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten();
            let children: String =
                tasks.map(|t| std::fs::read_to_string(t.path().join("children")).unwrap_or_default()).collect();
            if let Some(c) = children.split_whitespace().next() {
                return c.parse().unwrap();
            }
            assert!(t.elapsed() < Duration::from_secs(10), "taud started no gateway");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// Kills the gateway with SIGKILL and waits until the daemon has started the next one.
fn kill_gateway(daemon: &Daemon) {
    let pid = daemon.gateway();
    // It may have died (and been reaped) by itself in between: then the kill fails, and the wait below holds.
    let _ = Command::new("kill").args(["-KILL", &pid.to_string()]).stderr(Stdio::null()).status();
    let t = Instant::now();
    while daemon.gateway() == pid {
        assert!(t.elapsed() < Duration::from_secs(15), "the gateway came back");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The rig of `test` (instance `taud-<tag><pid>`) with its daemon running as `user`, in contact; `None` without
/// root (skipped).
fn daemon_in_contact(test: &str, tag: &str, user: &str) -> Option<(Daemon, std::path::PathBuf, String)> {
    if !root_or_skip("isolation", user) {
        return None;
    }
    let instance = format!("taud-{tag}{}", std::process::id());
    let dir = rig_for(test, &instance, user);
    let daemon = start(&dir, user, 90);
    wait_for_contact(&dir, &instance);
    Some((daemon, dir, instance))
}

/// Waits until a member's monitor shows the loop in contact.
fn wait_for_contact(dir: &Path, instance: &str) {
    let mut m = monitor(dir, MEMBER, instance, Some(4000));
    let states = lines(&mut m, 4000, Duration::from_secs(40));
    let _ = m.kill();
    let mut err = String::new();
    let _ = m.stderr.take().map(|mut e| e.read_to_string(&mut err));
    let _ = m.wait();
    let log = std::fs::read_to_string(dir.join("taud.log")).unwrap_or_default();
    assert!(
        states.iter().any(|s| s["mode"] == "contact"),
        "contact before the attack: {} states; monitor: {err}; taud: {log}",
        states.len()
    );
}

/// Fresh monitors, one after another, until one receives `n` states or `within` has passed: the states, or what
/// each monitor ended with.
fn a_monitor_reads(
    dir: &Path,
    instance: &str,
    n: usize,
    within: Duration,
) -> Result<Vec<serde_json::Value>, Vec<String>> {
    let deadline = Instant::now() + within;
    let mut failures = Vec::new();
    loop {
        let mut m = monitor(dir, MEMBER, instance, Some(n));
        let got = lines(&mut m, n, deadline.saturating_duration_since(Instant::now()));
        let _ = m.kill();
        let mut err = String::new();
        let _ = m.stderr.take().map(|mut e| e.read_to_string(&mut err));
        let status = m.wait().map(|s| s.to_string()).unwrap_or_default();
        if got.len() == n {
            return Ok(got);
        }
        failures.push(format!(
            "{} states, {status}: {}",
            got.len(),
            err.lines().take(3).collect::<Vec<_>>().join(" | ")
        ));
        if Instant::now() >= deadline {
            return Err(failures);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Publishing is back after the attack: a fresh monitor receives `n` states within 30 s. A monitor may open a
/// segment whose iceoryx2 management data the attacker's bytes damaged and die inside iceoryx2 (a signal, or a
/// debug build's misaligned-pointer check) while the gateway, whose own view of that segment still works, keeps
/// publishing into it; monitors are then started again. If none reads within 30 s, the recovery left is the
/// gateway's replacement: it is killed, the daemon starts a new one, which replaces every damaged or foreign
/// service (`tau_ipc::publisher::create_anew`), and a monitor must read within 30 s more. The loop is never
/// part of this (`loop_held` checks it).
fn publishing_resumes(daemon: &Daemon, dir: &Path, instance: &str, n: usize) {
    let got = match a_monitor_reads(dir, instance, n, Duration::from_secs(30)) {
        Ok(got) => got,
        Err(first) => {
            kill_gateway(daemon);
            let got = a_monitor_reads(dir, instance, n, Duration::from_secs(30)).unwrap_or_else(|after| {
                let log = std::fs::read_to_string(dir.join("taud.log")).unwrap_or_default();
                let tail: Vec<&str> = log.lines().rev().take(60).collect::<Vec<_>>().into_iter().rev().collect();
                panic!(
                    "no monitor reads after the attack: {first:#?}; nor after the gateway was replaced: {after:#?}; \
                     the daemon's log ends: {tail:#?}"
                )
            });
            eprintln!(
                "scribble: monitors read again only after the gateway was replaced; before: {} monitors ended: {:?}",
                first.len(),
                first.iter().take(3).collect::<Vec<_>>()
            );
            got
        }
    };
    // Increasing cycle counters from one daemon (a state the gateway could not take in time is dropped and
    // counted, so not necessarily consecutive under the load of the test machine).
    let cycles: Vec<u64> = got.iter().filter_map(|s| s["cycle"].as_u64()).collect();
    assert!(cycles.len() == n && cycles.windows(2).all(|w| w[1] > w[0]), "increasing: {cycles:?}");
}

/// The loop held on: no fault at all, the torques never beyond the configured limits, zero torque and the
/// device disabled at the end.
fn loop_held(s: &serde_json::Value) {
    let transitions = s["transitions"].as_array().unwrap();
    assert!(transitions.iter().all(|t| !t[1].as_str().unwrap().starts_with("fault")), "no fault: {transitions:?}");
    assert!(transitions.iter().any(|t| t[1] == "contact"), "{transitions:?}");
    let limits = [1.5, 1.5, 1.5, 1.5, 1.5, 2.0];
    let max: Vec<f64> = s["torque_nm_abs_max"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(max.iter().zip(limits).all(|(m, l)| *m <= l + 1e-12), "torques within limits: {max:?}");
    assert!(s["final_torques_nm"].as_array().unwrap().iter().all(|v| v.as_f64() == Some(0.0)), "{s}");
    assert_eq!(s["device_enabled"], false);
    assert_eq!(s["end"], "Stopped", "through SafeStop on the signal, not forced: {}", s["end"]);
    assert_eq!(s["mode"], "safe-stop", "{}", s["mode"]);
}

/// As `user`, for `seconds`: every 0.2 s, random bytes (the whole file, or up to 64 bytes at a random offset)
/// into every file it can write that belongs to the daemon's user, in /dev/shm and under `root` (other tests'
/// segments, of other users, are spared). Prints how many writes went through.
fn scribble(dir: &Path, user: &str, root: &Path, seconds: u32) -> Child {
    let script = format!(
        r#"end=$((SECONDS+{seconds})); n=0
while [ $SECONDS -lt $end ]; do
  for f in $(find /dev/shm {root} -user {ISO_DAEMON} -type f 2>/dev/null); do
    [ -w "$f" ] || continue
    sz=$(stat -c %s "$f" 2>/dev/null) || continue
    [ "$sz" -gt 0 ] || continue
    if [ $((RANDOM % 2)) -eq 0 ]; then
      head -c "$sz" /dev/urandom | dd of="$f" conv=notrunc status=none 2>/dev/null && n=$((n+1))
    else
      off=$(( (RANDOM * 32768 + RANDOM) % sz ))
      head -c $(( RANDOM % 64 + 1 )) /dev/urandom | dd of="$f" bs=1 seek=$off conv=notrunc status=none 2>/dev/null && n=$((n+1))
    fi
  done
  sleep 0.2
done
echo $n"#,
        root = root.display()
    );
    as_user(user, dir, Path::new("/bin/bash")).args(["-c", &script]).stdout(Stdio::piped()).spawn().unwrap()
}

fn writes(c: Child) -> u64 {
    let out = c.wait_with_output().unwrap();
    String::from_utf8_lossy(&out.stdout).trim().parse().unwrap_or(0)
}

#[test]
fn scribbling_on_every_segment_and_file_another_user_can_open_never_reaches_the_loop() {
    let Some((daemon, dir, instance)) = daemon_in_contact("isolation-scribble", "iso", ISO_DAEMON) else { return };
    let first_gateway = daemon.gateway();
    // A user outside the group (the segments in /dev/shm only) and a member (the root's files too), together.
    let outsider = scribble(&dir, OTHER, &dir.join("run"), 10);
    let member = scribble(&dir, MEMBER, &dir.join("run"), 10);
    let (n_outsider, n_member) = (writes(outsider), writes(member));
    assert!(n_outsider > 0, "the outsider could write to the daemon's segments (else this tests nothing)");
    assert!(n_member > n_outsider / 2, "the member wrote too: {n_member}");
    publishing_resumes(&daemon, &dir, &instance, 200);
    let (s, log) = daemon.stop();
    loop_held(&s);
    let ipc = &s["ipc"];
    eprintln!(
        "scribble: {n_outsider} writes by {OTHER}, {n_member} by {MEMBER}; gateway {first_gateway} started {} times, \
         died {} times; states sent {}, dropped {}; overruns {}",
        ipc["gateway_starts"], ipc["gateway_deaths"], ipc["gateway_sent"], ipc["gateway_dropped"], s["overruns"]
    );
    // The gateway (its `taud-ipc-pub` thread) may panic on what it reads; no thread of the daemon's own did.
    for t in ["taud-rt", "taud-supervisor", "taud-gateway", "taud-ipc-cmd"] {
        assert!(!log.contains(&format!("thread '{t}' (")), "{t} panicked: {log}");
    }
}

/// The state the random scribbling above reaches only now and then (it failed a CI run): a monitor killed with
/// SIGKILL is still registered in the state service when another user overwrites that service's management
/// segments in `/dev/shm` (all but the version word, so iceoryx2 still opens them). Every node creation then
/// removes the dead monitor's registration by walking the damaged segment and aborts inside iceoryx2; the
/// gateway's own did too, so no gateway could ever replace the damaged service, and every monitor died, also
/// after the gateway was replaced. Now the gateway creates its node without that step, replaces the services
/// first and removes dead nodes after: the gateway that follows a killed one publishes, and a monitor reads.
#[test]
fn a_damaged_service_a_dead_monitor_is_registered_in_is_replaced_by_the_next_gateway() {
    let Some((daemon, dir, instance)) = daemon_in_contact("isolation-damage", "isd", DAMAGE_DAEMON) else { return };
    // A monitor that reads and is killed: a dead node registered in the state service.
    let mut m = monitor(&dir, MEMBER, &instance, None);
    assert_eq!(lines(&mut m, 50, Duration::from_secs(20)).len(), 50, "the monitor read");
    run(Command::new("kill").args(["-KILL", &m.id().to_string()]));
    let _ = m.wait();
    // The outsider overwrites every management segment of the daemon's user from byte 64 on.
    let script = format!(
        r#"n=0; for f in $(find /dev/shm -maxdepth 1 -user {DAMAGE_DAEMON} -name '*.dynamic' -type f); do
  sz=$(stat -c %s "$f"); head -c $((sz - 64)) /dev/urandom | dd of="$f" bs=1 seek=64 conv=notrunc status=none && n=$((n+1))
done; echo $n"#
    );
    let damaged = writes(
        as_user(OTHER, &dir, Path::new("/bin/bash")).args(["-c", &script]).stdout(Stdio::piped()).spawn().unwrap(),
    );
    assert!(damaged >= 3, "the outsider overwrote the state, stats and fault services' segments: {damaged}");
    // The gateway that served them is killed; the daemon starts the next one.
    kill_gateway(&daemon);
    let got = a_monitor_reads(&dir, &instance, 200, Duration::from_secs(30)).unwrap_or_else(|ended| {
        let log = std::fs::read_to_string(dir.join("taud.log")).unwrap_or_default();
        panic!("no monitor reads after the next gateway started: {ended:#?}; taud: {log}")
    });
    let cycles: Vec<u64> = got.iter().filter_map(|s| s["cycle"].as_u64()).collect();
    assert!(cycles.windows(2).all(|w| w[1] > w[0]), "increasing: {cycles:?}");
    let (s, log) = daemon.stop();
    loop_held(&s);
    // Who removes the dead nodes depends on timing: the monitors started while the next gateway was not up yet
    // try first (the dead gateway's segments are not theirs to unlink); `tests/dead_nodes.rs` in tau-ipc checks
    // the removal itself.
    let removal: Vec<&str> = log.lines().filter(|l| l.contains("dead nodes")).collect();
    eprintln!("damage: {damaged} segments overwritten; {}; {removal:?}", s["ipc"]);
}

#[test]
fn a_gateway_killed_with_sigkill_under_load_comes_back_and_the_loop_runs_on() {
    let Some((daemon, dir, instance)) = daemon_in_contact("isolation-kill", "isk", KILL_DAEMON) else { return };
    // Load: two monitors reading all along.
    let readers: Vec<Child> = (0..2).map(|_| monitor(&dir, MEMBER, &instance, None)).collect();
    let mut seen = Vec::new();
    for _ in 0..3 {
        let pid = daemon.gateway();
        assert!(!seen.contains(&pid), "a new gateway each time: {pid} in {seen:?}");
        seen.push(pid);
        kill_gateway(&daemon);
        publishing_resumes(&daemon, &dir, &instance, 100);
    }
    for mut r in readers {
        let _ = r.kill();
        let _ = r.wait();
    }
    let (s, _) = daemon.stop();
    loop_held(&s);
    let ipc = &s["ipc"];
    assert!(ipc["gateway_deaths"].as_u64().unwrap() >= 3, "{ipc}");
    assert!(ipc["gateway_starts"].as_u64().unwrap() >= 4, "{ipc}");
    eprintln!("sigkill: gateways {seen:?}; {ipc}");
}

#[test]
fn a_second_daemon_on_the_same_instance_is_refused_at_once_naming_the_first() {
    let inst = format!("taud-t{}-twice", std::process::id());
    let path = crate::config_with(
        "twice",
        &format!(
            "[rt]\nrequired = false\n[safety]\nauto_arm = true\noverruns_max = 64\noverrun_window_cycles = 64\n[ipc]\ninstance = {inst:?}\n"
        ),
    );
    let mut first = Command::new(env!("CARGO_BIN_EXE_taud"))
        .args(["--config", path.to_str().unwrap(), "--run-seconds", "60"])
        .env_remove("NOTIFY_SOCKET")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The first holds the lock once its command socket is there.
    let socket = tau_ipc::IpcRoot::get().command_socket(&inst);
    let t = Instant::now();
    while !socket.exists() {
        assert!(t.elapsed() < Duration::from_secs(20), "the first daemon started");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The private default layout (no iceoryx2 configuration: the runtime folder is this user's, 0700): another user
    // cannot reach the command socket at all.
    if root_or_skip("isolation", CMD_DAEMON) {
        let d = crate::temp_dir("twice-other");
        run(Command::new("chmod").arg("0755").arg(&d));
        assert_eq!(command_as(&d, OTHER, &socket, 0.5), "connect-error 13", "the private default keeps others out");
    }
    let t = Instant::now();
    let second = Command::new(env!("CARGO_BIN_EXE_taud"))
        .args(["--config", path.to_str().unwrap(), "--run-seconds", "60"])
        .env_remove("NOTIFY_SOCKET")
        .output()
        .unwrap();
    let took = t.elapsed();
    let err = String::from_utf8_lossy(&second.stderr);
    let _ = Command::new("kill").args(["-TERM", &first.id().to_string()]).status();
    assert_eq!(first.wait().unwrap().code(), Some(0));
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(err.contains(&format!("IPC instance {inst:?} is in use by taud pid {}", first.id())), "{err}");
    assert!(err.contains("--ipc-instance"), "says how to run a second one: {err}");
    assert!(took < Duration::from_secs(10), "at once: {took:?}");
}

/// A command over the socket as `user`, by a client that does not link tau (Python's standard library):
/// `connect-error ERRNO`, or `status S MESSAGE`.
fn command_as(dir: &Path, user: &str, socket: &Path, stiffness: f64) -> String {
    let script = r#"
import socket, struct, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
try:
    s.connect(sys.argv[1])
except OSError as e:
    print("connect-error", e.errno); sys.exit(0)
s.sendall(struct.pack('<IIII3d3dd', 1, 4, 0, 0, 0, 0, 0, 0, 0, 0, float(sys.argv[2])))
b = b''
while len(b) < 264:
    c = s.recv(264 - len(b))
    if not c: break
    b += c
v, st, acc, walls, n = struct.unpack_from('<IIQII', b)
print("status", st, b[24:24 + n].decode())
"#;
    let out = as_user(user, dir, Path::new("/usr/bin/env"))
        .args(["python3", "-c", script, socket.to_str().unwrap(), &stiffness.to_string()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn only_the_daemons_user_and_the_command_group_may_command() {
    if !root_or_skip("isolation", CMD_DAEMON) {
        return;
    }
    let instance = format!("taud-isc{}", std::process::id());
    let dir = rig_for("isolation-command", &instance, CMD_DAEMON);
    let mut text = std::fs::read_to_string(dir.join("tau.toml")).unwrap();
    text.push_str(&format!("command_group = {GROUP:?}\n"));
    std::fs::write(dir.join("tau.toml"), text).unwrap();
    let daemon = start(&dir, CMD_DAEMON, 90);
    let socket = dir.join("run").join(format!("{instance}.commands"));
    let t = Instant::now();
    while !socket.exists() {
        assert!(t.elapsed() < Duration::from_secs(20), "the daemon started");
        std::thread::sleep(Duration::from_millis(20));
    }
    // A member of the command group: accepted.
    assert_eq!(command_as(&dir, MEMBER, &socket, 0.5), "status 0");
    // Anybody else cannot reach the socket (the folder is 0770)…
    assert_eq!(command_as(&dir, OTHER, &socket, 0.2), "connect-error 13");
    // … and with the folder and the socket opened by hand, the daemon still refuses it by its user id.
    run(Command::new("chmod").arg("0771").arg(dir.join("run")));
    run(Command::new("chmod").arg("0666").arg(&socket));
    let refused = command_as(&dir, OTHER, &socket, 0.2);
    assert!(refused.starts_with(&format!("status 1 not allowed: {OTHER}")), "{refused}");
    assert!(refused.contains(&format!("nor in group {GROUP}")), "{refused}");
    run(Command::new("chmod").arg("0770").arg(dir.join("run")));
    let (s, log) = daemon.stop();
    assert_eq!(s["ipc"]["commands_accepted"], 1, "{}", s["ipc"]);
    assert_eq!(s["ipc"]["command_peers_refused"], 1, "{}", s["ipc"]);
    assert!(log.contains("command connection refused"), "logged: {log}");
}

/// The children of `pid` (any thread's).
fn children(pid: u32) -> Vec<u32> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten();
    tasks
        .flat_map(|t| {
            std::fs::read_to_string(t.path().join("children"))
                .unwrap_or_default()
                .split_whitespace()
                .map(str::to_owned)
                .collect::<Vec<_>>()
        })
        .filter_map(|c| c.parse().ok())
        .collect()
}

/// A gateway that is alive but stuck (SIGSTOP: no report, states piling up) is killed and replaced within the
/// hang bound (3 s) plus its back-off; the loop runs on.
#[test]
fn a_stuck_gateway_is_killed_and_replaced() {
    let inst = crate::instance("stuck-gateway");
    let path = crate::config_with(
        "stuck-gateway",
        &format!(
            "[rt]\nrequired = false\n[safety]\nauto_arm = true\noverruns_max = 64\noverrun_window_cycles = 64\n[ipc]\ninstance = {inst:?}\n"
        ),
    );
    let summary = path.with_file_name("summary.json");
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_taud"))
        .args(["--config", path.to_str().unwrap(), "--run-seconds", "60", "--summary-json", summary.to_str().unwrap()])
        .env_remove("NOTIFY_SOCKET")
        .env("RUNTIME_DIRECTORY", crate::private_runtime_dir())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let first = loop {
        if let Some(&c) = children(daemon.id()).first() {
            break c;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "a gateway started");
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(500));
    run(Command::new("kill").args(["-STOP", &first.to_string()]));
    let t = Instant::now();
    while children(daemon.id()).contains(&first) || children(daemon.id()).is_empty() {
        assert!(t.elapsed() < Duration::from_secs(15), "the stuck gateway {first} was not replaced");
        std::thread::sleep(Duration::from_millis(50));
    }
    let replaced_after = t.elapsed();
    let _ = Command::new("kill").args(["-TERM", &daemon.id().to_string()]).status();
    assert_eq!(daemon.wait().unwrap().code(), Some(0));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert!(s["ipc"]["gateway_deaths"].as_u64().unwrap() >= 1, "{}", s["ipc"]);
    assert!(replaced_after >= Duration::from_secs(2), "killed for being stuck, not at once: {replaced_after:?}");
    eprintln!("stuck gateway {first} replaced after {replaced_after:?}: {}", s["ipc"]);
}
