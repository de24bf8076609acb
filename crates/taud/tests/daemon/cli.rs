//! The `taud` binary as a user and as systemd run it: `--check` (valid, rejected with file:line:key, line
//! numbers kept across the daemon's own tables), a timed run, SIGTERM handling (finish, zero, disable, exit 0,
//! summary), the sd_notify protocol (READY, STATUS, WATCHDOG, STOPPING) over a fake `NOTIFY_SOCKET` with the
//! journal log format, `rt.required` refusing or degrading without real-time privileges, and every bad
//! argument (duration, CPU, IPC instance, summary path) refused before anything starts with exit 2.
//!
//! Not here: the loop's behaviour (tau-loop's tests), the unit file (`systemd.rs`).

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::{config_with, repo_config, temp_dir};

const TAUD: &str = env!("CARGO_BIN_EXE_taud");

/// Settings that run anywhere: degraded if not permitted, armed by itself.
const RUNNABLE: &str = "[rt]\nrequired = false\n[safety]\nauto_arm = true\n";

fn taud(args: &[&str]) -> Output {
    Command::new(TAUD)
        .args(args)
        .env_remove("NOTIFY_SOCKET")
        .env("RUST_LOG", "info")
        .env("RUNTIME_DIRECTORY", crate::private_runtime_dir())
        .output()
        .expect("run taud")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn check_accepts_the_repository_configuration() {
    let o = taud(&["--check", "--config", repo_config().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("is valid"), "{}", stderr(&o));
}

#[test]
fn check_rejects_with_file_line_and_key() {
    let lines = crate::model_config_text().lines().count();
    let path = config_with("reject-rt", "[rt]\npriority = 120\n");
    let o = taud(&["--check", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let expected = format!("{}:{}:1: `rt.priority`: 120 is out of range; allowed 1 ..= 98", path.display(), lines + 3);
    assert!(stderr(&o).contains(&expected), "{}\nexpected {expected}", stderr(&o));
}

#[test]
fn check_builds_the_cycle_and_names_a_missing_scenario() {
    let path = config_with("check-scenario", "[device]\nkind = \"sim\"\n[device.sim]\nscenario = \"missing.toml\"\n");
    let o = taud(&["--check", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let missing = path.with_file_name("missing.toml");
    assert!(
        stderr(&o).contains(&format!("[device.sim] scenario: {}: cannot read the file", missing.display())),
        "{}",
        stderr(&o)
    );
}

#[test]
fn kinematic_errors_keep_their_line_numbers_around_the_daemon_tables() {
    // The daemon's tables first, then the kinematic file with its workspace broken.
    let text = crate::model_config_text();
    let broken = text.replace("half_extent_m = [0.025, 0.025, 0.025]", "half_extent_m = [0.025, -0.025, 0.025]");
    assert_ne!(broken, text, "the fixture edit applies");
    let prefix = "[rt]\npriority = 70\n[safety]\nauto_arm = true\n";
    let line = prefix.lines().count() + 1 + broken.lines().position(|l| l.starts_with("half_extent_m")).unwrap();
    let path = temp_dir("reject-kin").join("tau.toml");
    std::fs::write(&path, format!("{prefix}{broken}")).unwrap();
    let o = taud(&["--check", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains(&format!("{}:{line}:", path.display())) && err.contains("workspace.half_extent_m"), "{err}");
}

#[test]
fn a_timed_run_stops_through_safe_stop_with_a_summary() {
    let path = config_with("timed", RUNNABLE);
    let o = taud(&["--config", path.to_str().unwrap(), "--run-seconds", "0.3"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("ready → free"), "{err}");
    assert!(err.contains("stopped (Stopped) in safe-stop after 301 cycles"), "{err}");
    for phase in ["read", "fk", "collide", "ik", "control", "write", "cycle", "wakeup"] {
        assert!(err.lines().any(|l| l.contains(&format!(" {phase} ")) && l.contains("p99.9")), "{phase}: {err}");
    }
    assert_eq!(err.matches("real-time").count(), 1, "the real-time report is given once: {err}");
}

#[test]
fn time_dilation_stretches_the_wall_clock_period_but_not_the_cycle_count() {
    // 0.2 s of simulated time at 1 kHz is 200 cycles whatever N; with N = 5 the loop's grid makes them take at
    // least 5 × 0.2 s of wall clock.
    let path = config_with("dilated", RUNNABLE);
    let started = Instant::now();
    let o = taud(&["--config", path.to_str().unwrap(), "--run-seconds", "0.2", "--time-dilation", "5"]);
    let wall = started.elapsed();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("stopped (Stopped) in safe-stop after 201 cycles"), "{err}");
    assert_eq!(err.matches("time dilation 5: the loop runs every 5.000 ms").count(), 1, "warned once: {err}");
    assert!(wall >= Duration::from_secs(1), "200 periods of 5 ms took only {wall:?}");
    assert!(wall < Duration::from_secs(20), "{wall:?}");
    // Without the option: no warning; N = 0 is refused by the parser (exit 2) with the option named.
    let plain = taud(&["--config", path.to_str().unwrap(), "--run-seconds", "0.05"]);
    assert!(plain.status.success() && !stderr(&plain).contains("time dilation"), "{}", stderr(&plain));
    let zero = taud(&["--config", path.to_str().unwrap(), "--time-dilation", "0"]);
    assert_eq!(zero.status.code(), Some(2));
    assert!(stderr(&zero).contains("--time-dilation"), "{}", stderr(&zero));
}

/// Starts taud and waits until it logs that the loop runs; returns the child and the stderr read so far.
fn start_running(config: &Path, envs: &[(&str, &str)]) -> (Child, String) {
    let mut cmd = Command::new(TAUD);
    cmd.args(["--config", config.to_str().unwrap()]).env("RUST_LOG", "info").stderr(Stdio::piped());
    cmd.env("RUNTIME_DIRECTORY", crate::private_runtime_dir());
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("spawn taud");
    let mut reader = BufReader::new(child.stderr.take().unwrap());
    let mut seen = String::new();
    let until = Instant::now() + Duration::from_secs(10);
    while Instant::now() < until {
        let mut line = String::new();
        if reader.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        seen.push_str(&line);
        if line.contains("loop running") {
            break;
        }
    }
    assert!(seen.contains("loop running"), "taud did not start: {seen}");
    // Keep draining stderr so the child never blocks on a full pipe.
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut reader, &mut rest);
        let _ = tx.send(rest);
    });
    STDERR_TAIL.with(|t| *t.borrow_mut() = Some(rx));
    (child, seen)
}

thread_local! {
    static STDERR_TAIL: std::cell::RefCell<Option<std::sync::mpsc::Receiver<String>>> = const { std::cell::RefCell::new(None) };
}

fn rest_of_stderr() -> String {
    STDERR_TAIL.with(|t| {
        t.borrow_mut().take().and_then(|rx| rx.recv_timeout(Duration::from_secs(10)).ok()).unwrap_or_default()
    })
}

pub(crate) fn kill(child: &Child, signal: &str) {
    let ok = Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap().success();
    assert!(ok, "kill -{signal}");
}

pub(crate) fn wait(child: &mut Child, bound: Duration) -> Option<i32> {
    let until = Instant::now() + bound;
    while Instant::now() < until {
        if let Some(s) = child.try_wait().unwrap() {
            return s.code();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    panic!("taud did not exit within {bound:?}");
}

#[test]
fn sigterm_finishes_the_cycle_zeroes_disables_and_exits_zero() {
    let path = config_with("sigterm", RUNNABLE);
    let (mut child, _) = start_running(&path, &[]);
    std::thread::sleep(Duration::from_millis(200));
    kill(&child, "TERM");
    assert_eq!(wait(&mut child, Duration::from_secs(5)), Some(0));
    let err = rest_of_stderr();
    assert!(err.contains("stop requested"), "{err}");
    assert!(err.contains("→ safe-stop") && err.contains("stopped (Stopped) in safe-stop"), "{err}");
    assert!(err.contains("wakeup"), "the statistics are flushed: {err}");
}

#[test]
fn systemd_notify_protocol_and_journal_format() {
    let dir = temp_dir("notify");
    let socket_path = dir.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let path = config_with("notify-config", RUNNABLE);
    let envs = [
        ("NOTIFY_SOCKET", socket_path.to_str().unwrap()),
        ("WATCHDOG_USEC", "100000"),
        ("JOURNAL_STREAM", "8:1234"),
        ("RUST_LOG", "debug"),
    ];
    let (mut child, head) = start_running(&path, &envs);
    let mut got = Vec::new();
    let until = Instant::now() + Duration::from_secs(3);
    let mut buf = [0u8; 4096];
    // Until the first per-second STATUS (after READY and some WATCHDOGs).
    while Instant::now() < until && !got.iter().any(|m: &String| m.starts_with("STATUS=")) {
        if let Ok(n) = socket.recv(&mut buf) {
            got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    kill(&child, "INT");
    assert_eq!(wait(&mut child, Duration::from_secs(5)), Some(0));
    while let Ok(n) = socket.recv(&mut buf) {
        got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
    }
    let all = got.join("|");
    assert!(got[0].starts_with("READY=1\nSTATUS="), "READY first: {all}");
    assert!(all.contains("WATCHDOG=1"), "{all}");
    assert!(all.contains("STOPPING=1"), "{all}");
    assert!(all.contains("STATUS=free, ") && all.contains(" Hz, cycle "), "{all}");
    let err = format!("{head}{}", rest_of_stderr());
    assert!(!err.contains('\u{1b}'), "no ANSI codes under systemd");
    assert!(err.lines().all(|l| !l.starts_with("20")), "no timestamps under systemd (journald adds them): {err}");
    assert!(err.contains("DEBUG loop: "), "per-second statistics at debug: {err}");
}

/// Runs taud without CAP_SYS_NICE and CAP_IPC_LOCK, with RLIMIT_RTPRIO 0 and a 64 KiB RLIMIT_MEMLOCK.
fn unprivileged(config: &Path) -> Option<Output> {
    let setpriv = ["/usr/bin/setpriv", "/bin/setpriv"].into_iter().find(|p| Path::new(p).exists())?;
    let prlimit = ["/usr/bin/prlimit", "/bin/prlimit"].into_iter().find(|p| Path::new(p).exists())?;
    let o = Command::new(prlimit)
        .args(["--rtprio=0", "--memlock=65536", "--"])
        .args([setpriv, "--inh-caps=-sys_nice,-ipc_lock", "--bounding-set=-sys_nice,-ipc_lock", "--"])
        .args([TAUD, "--config", config.to_str().unwrap(), "--run-seconds", "0.2"])
        .env("RUST_LOG", "info")
        .env("RUNTIME_DIRECTORY", crate::private_runtime_dir())
        .output()
        .ok()?;
    Some(o)
}

#[test]
fn without_real_time_privileges_it_refuses_or_degrades_as_configured() {
    let refuse = config_with("refuse", "[rt]\nrequired = true\n[safety]\nauto_arm = true\n");
    let Some(o) = unprivileged(&refuse) else {
        eprintln!("setpriv/prlimit not available: privileges not dropped, test not applicable");
        return;
    };
    let err = stderr(&o);
    if o.status.code() == Some(0) && err.contains("SCHED_FIFO priority") {
        eprintln!("privileges could not be dropped here (still real-time): {err}");
        return;
    }
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("refused (rt.required = true)") && err.contains("SCHED_FIFO 80 not permitted"), "{err}");

    let degrade = config_with("degrade", RUNNABLE);
    let o = unprivileged(&degrade).unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert_eq!(err.matches("running degraded").count(), 1, "said once: {err}");
    assert!(err.contains("stopped (Stopped) in safe-stop"), "{err}");
}

#[test]
fn check_prints_the_can_plans_bus_load_and_budget() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/can-classic.toml");
    let o = taud(&["--check", "--config", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .contains("5 frames per 1000 µs cycle, worst-case bus load 58.5 % (stuff bits included), budget 70 %"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_can_interface_that_cannot_be_opened_is_a_clear_error_before_any_cycle() {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/can-classic.toml"))
        .unwrap()
        .replacen("interface = \"can0\"", "interface = \"taunocan9\"", 1)
        .replacen("\nrequired = true ", "\nrequired = false ", 1)
        .replacen(
            "gain_file = \"gains.json\"",
            &format!("gain_file = {:?}", repo_config().parent().unwrap().join("gains.json").display().to_string()),
            1,
        );
    let path = temp_dir("can-missing").join("can.toml");
    std::fs::write(&path, text).unwrap();
    let inst = crate::instance("can-missing");
    let o = taud(&["--config", path.to_str().unwrap(), "--run-seconds", "0.1", "--ipc-instance", &inst]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("[device.can] interface `taunocan9`: cannot open it"), "{}", stderr(&o));
}

/// Runs taud with `args` after `--config <a runnable config>`; the run must be refused at once with exit 2 and
/// every one of `expected` in its stderr, before any loop started.
fn refused(config: &Path, args: &[&str], expected: &[&str]) {
    let mut all = vec!["--config", config.to_str().unwrap()];
    all.extend_from_slice(args);
    let started = Instant::now();
    let o = taud(&all);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for e in expected {
        assert!(err.contains(e), "{args:?}: expected {e:?} in: {err}");
    }
    assert!(!err.contains("loop running"), "{args:?}: refused only after the start: {err}");
    assert!(started.elapsed() < Duration::from_secs(10), "{args:?}");
}

#[test]
fn run_and_bench_seconds_must_be_positive_and_finite() {
    let path = config_with("bad-seconds", RUNNABLE);
    let allowed = "give a positive finite number of seconds";
    for v in ["nan", "NaN", "0", "-1", "inf", "-0", "1e400", "soon"] {
        refused(&path, &["--run-seconds", v], &["--run-seconds", allowed]);
    }
    refused(&path, &["--run-seconds=-1"], &["--run-seconds", allowed]);
    // Positive, but not one period of `[control] period_s`: it would stop before the first cycle.
    refused(&path, &["--run-seconds", "1e-9"], &["--run-seconds 0.000000001 is shorter than one control period"]);
    for v in ["0", "-1", "1.5"] {
        refused(&path, &["--bench-seconds", v], &["--bench-seconds", "give a whole number of seconds, at least 1"]);
    }
}

#[test]
fn ipc_instance_follows_the_rule_of_the_configuration() {
    let path = config_with("bad-instance", RUNNABLE);
    let long = "x".repeat(33);
    for v in ["", "a/b", "../../x", "a b", long.as_str(), "tä"] {
        refused(
            &path,
            &["--check", "--ipc-instance", v],
            &["--ipc-instance", &format!("{v:?} is not allowed; must be 1 ..= 32 of A-Z a-z 0-9 _ -")],
        );
    }
    // The same text as the file's rule gives for `[ipc] instance`.
    let file = config_with("bad-instance-file", &format!("{RUNNABLE}[ipc]\ninstance = \"a/b\"\n"));
    refused(&file, &["--check"], &["`ipc.instance`: \"a/b\" is not allowed; must be 1 ..= 32 of A-Z a-z 0-9 _ -"]);
    let ok = taud(&["--check", "--config", path.to_str().unwrap(), "--ipc-instance", "rig-2_b"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
}

#[test]
fn a_cpu_this_machine_does_not_have_is_refused_at_once() {
    let path = config_with("bad-cpu", RUNNABLE);
    refused(&path, &["--cpu", "9999", "--run-seconds", "1"], &["--cpu", "cpu 9999: this machine has CPUs 0"]);
    refused(&path, &["--check", "--cpu", "9999"], &["cpu 9999: this machine has CPUs 0"]);
    refused(&path, &["--cpu", "-1"], &["--cpu", "not a CPU number"]);
    let ok = taud(&["--check", "--config", path.to_str().unwrap(), "--cpu", "0"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    // `rt.cpu` in the file gets the same check, in --check and at the start; --cpu overrides it.
    let file = config_with("bad-rt-cpu", "[rt]\nrequired = false\ncpu = 1023\n[safety]\nauto_arm = true\n");
    for args in [&["--check"][..], &["--run-seconds", "0.05"]] {
        refused(&file, args, &["`rt.cpu`: cpu 1023: this machine has CPUs 0", "override it with --cpu"]);
    }
    let ok = taud(&["--check", "--config", file.to_str().unwrap(), "--cpu", "0"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
}

#[test]
fn a_summary_path_that_cannot_be_written_is_refused_before_the_run() {
    let path = config_with("bad-summary", RUNNABLE);
    let dir = temp_dir("bad-summary-out");
    let missing = dir.join("no-such-folder/summary.json");
    let m = missing.to_str().unwrap();
    refused(
        &path,
        &["--run-seconds", "5", "--summary-json", m],
        &[&format!("--summary-json {m}: cannot create the file: No such file or directory"), "existing folder"],
    );
    // A folder, not a file.
    refused(&path, &["--run-seconds", "5", "--summary-json", dir.to_str().unwrap()], &["cannot create the file"]);
    // A good path: created, then written with the summary at exit.
    let good = dir.join("summary.json");
    let o =
        taud(&["--config", path.to_str().unwrap(), "--run-seconds", "0.05", "--summary-json", good.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&good).unwrap()).unwrap();
    assert!(summary.is_object(), "{summary}");
}

/// `[ipc] command_group` must name a group of this machine: `--check` refuses what the run would refuse, with how
/// to create it; a malformed name is refused by the file's rule with its line.
#[test]
fn check_refuses_a_command_group_that_does_not_exist_or_is_not_a_name() {
    let path = config_with("no-group", "[ipc]\ninstance = \"x\"\ncommand_group = \"tau-no-such-group-q\"\n");
    let o = taud(&["--check", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("command_group \"tau-no-such-group-q\": no such group") && stderr(&o).contains("groupadd"),
        "{}",
        stderr(&o)
    );
    let path = config_with("bad-group", "[ipc]\ninstance = \"x\"\ncommand_group = \"9 bad\"\n");
    let o = taud(&["--check", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("ipc.command_group") && stderr(&o).contains("is not a group name"), "{}", stderr(&o));
}
