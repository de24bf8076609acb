//! The inter-process interface against the `taud` binary in sim mode (no hand, one wall below the TCP,
//! `rt.required = false`): a subscriber receives ≥ 99.9 % of the cycles over 10 s with consecutive counters
//! (the gaps are the daemon's own drop count); 20 `tau-monitor`s attaching and detaching leave the overrun
//! count where a run without monitors has it; a monitor killed with SIGKILL is followed by one that attaches;
//! every command is accepted and applied, every kind of bad request rejected with its message; that run is
//! recorded (`taud --record`) and its replay is bit-identical.
//!
//! Not here: the IPC crates' own tests (in-process, `tau-ipc`, `tau-monitor`), the Python reader
//! (`examples/python`, run by `cargo xtask test`).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use tau_ipc::{CommandClient, CommandRequest, CommandResponse, Reader, ServiceNames, State};

fn instance(test: &str) -> String {
    format!("taud-t{}-{test}", std::process::id())
}

fn config(name: &str, instance: &str) -> PathBuf {
    crate::config_with(
        name,
        &format!(
            "[rt]\nrequired = false\n[safety]\nauto_arm = true\nsoft_start_s = 0.2\noverruns_max = 64\noverrun_window_cycles = 64\n\
             [[wall]]\npoint_offset_m = [0.0, 0.0, -0.02]\nnormal = [0.0, 0.0, 1.0]\n\
             [ipc]\ninstance = {instance:?}\n"
        ),
    )
}

struct Daemon {
    child: Child,
    summary: PathBuf,
    config: PathBuf,
}

impl Daemon {
    fn start(name: &str, instance: &str, seconds: f64) -> Daemon {
        Daemon::start_with(name, instance, seconds, &[])
    }

    fn start_with(name: &str, instance: &str, seconds: f64, args: &[&str]) -> Daemon {
        Daemon::start_exe(Path::new(env!("CARGO_BIN_EXE_taud")), name, instance, seconds, args)
    }

    fn start_exe(exe: &Path, name: &str, instance: &str, seconds: f64, args: &[&str]) -> Daemon {
        let path = config(name, instance);
        let summary = path.with_file_name("summary.json");
        let child = Command::new(exe)
            .args(["--config", path.to_str().unwrap(), "--summary-json", summary.to_str().unwrap()])
            .args(["--run-seconds", &seconds.to_string()])
            .args(args)
            .env_remove("NOTIFY_SOCKET")
            .env("RUNTIME_DIRECTORY", crate::private_runtime_dir())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        Daemon { child, summary, config: path }
    }

    /// Waits for the exit (code 0) and returns the summary.
    fn finish(mut self) -> serde_json::Value {
        let status = self.child.wait().unwrap();
        assert_eq!(status.code(), Some(0));
        serde_json::from_str(&std::fs::read_to_string(&self.summary).unwrap()).unwrap()
    }
}

pub(crate) fn reader(instance: &str, node: &str) -> Reader<State> {
    let mut r = Reader::<State>::new(ServiceNames::new(instance).unwrap(), node, 256).unwrap();
    let t = Instant::now();
    while !r.connect().unwrap() {
        assert!(t.elapsed() < Duration::from_secs(30), "the daemon's state service appears");
        std::thread::sleep(Duration::from_millis(20));
    }
    r
}

/// The next state within 5 s.
pub(crate) fn next_state(r: &mut Reader<State>) -> State {
    let t = Instant::now();
    loop {
        if let Some(s) = r.receive().unwrap() {
            return s;
        }
        assert!(t.elapsed() < Duration::from_secs(5), "a state within 5 s");
        std::thread::sleep(Duration::from_micros(500));
    }
}

#[test]
fn a_subscriber_receives_every_cycle_for_10_s_with_consecutive_counters() {
    let inst = instance("rx");
    let daemon = Daemon::start("ipc-rx", &inst, 14.0);
    let mut r = reader(&inst, "rx-test");
    let first = next_state(&mut r);
    let (mut last, mut received, mut gaps, mut missing) = (first.cycle, 1u64, 0u64, 0u64);
    let mut dropped_seen = first.ring_dropped;
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(10) {
        while let Some(s) = r.receive().unwrap() {
            assert!(s.cycle > last, "counters increase: {} after {last}", s.cycle);
            if s.cycle != last + 1 {
                gaps += 1;
                missing += s.cycle - last - 1;
            }
            (last, received) = (s.cycle, received + 1);
            dropped_seen = s.ring_dropped;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let span = last - first.cycle + 1;
    let pct = 100.0 * received as f64 / span as f64;
    let s = daemon.finish();
    eprintln!(
        "received {received} of {span} cycles ({pct:.3} %), {gaps} gaps ({missing} missing), daemon ring drops {dropped_seen} (at exit {}), published {}",
        s["ipc"]["ring_dropped"], s["ipc"]["published"]
    );
    assert!(span >= 9_000, "10 s at 1 kHz: {span} cycles");
    assert!(pct >= 99.9, "received {pct:.3} % of the cycles");
    let counted = dropped_seen.saturating_sub(first.ring_dropped)
        + s["ipc"]["publish_failed"].as_u64().unwrap()
        + s["ipc"]["gateway_dropped"].as_u64().unwrap();
    assert!(missing <= counted, "every missing cycle was counted by the daemon: {missing} missing, {counted} counted");
}

pub(crate) fn monitor_exe() -> PathBuf {
    // Built (or found up to date) by cargo once per test process: a binary left from an older checkout must not
    // stand in for this one.
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let dir = std::env::current_exe().unwrap().parent().unwrap().parent().unwrap().to_path_buf();
            let release = dir.file_name().is_some_and(|n| n == "release");
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut c = Command::new(cargo);
            c.args(["build", "--locked", "-p", "tau-monitor", "--bin", "tau-monitor"]);
            if release {
                c.arg("--release");
            }
            assert!(c.stderr(Stdio::null()).status().unwrap().success(), "building tau-monitor");
            dir.join("tau-monitor")
        })
        .clone()
}

/// `target/release/NAME` of package `package`, built (or found up to date) by cargo: timing comparisons run the
/// optimised binaries the rig runs, whatever profile the tests were built with (an unoptimised loop with the
/// in-process plant has no margin left in its 1 ms period, and its overruns measure the build, not the IPC).
pub(crate) fn release_exe(package: &str, name: &str) -> PathBuf {
    let target = std::env::current_exe().unwrap().parent().unwrap().parent().unwrap().parent().unwrap().to_path_buf();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let ok = Command::new(cargo)
        .args(["build", "--release", "--locked", "-p", package, "--bin", name])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success(), "building {name} (release)");
    target.join("release").join(name)
}

fn monitor_with(exe: &Path, instance: &str, count: Option<u32>) -> Child {
    let mut c = Command::new(exe);
    c.args(["--instance", instance, "--json"]);
    if let Some(n) = count {
        c.args(["--count", &n.to_string()]);
    }
    c.stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap()
}

fn first_line(child: &mut Child) -> serde_json::Value {
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    serde_json::from_str(&line).unwrap_or_else(|e| panic!("{line:?}: {e}"))
}

#[test]
fn monitors_attaching_and_detaching_leave_the_overrun_count_and_a_killed_monitor_is_replaced() {
    const SECONDS: f64 = 10.0;
    // Attach/detach cycles: enough that a loop which waits on a monitor at each (≥ 1 overrun per attach) is
    // separated from the host's own overrun noise (0–10 per run on this shared VM) by the bound below.
    const ATTACHES: usize = 50;
    let inst = instance("mon");
    let (taud, tau_monitor) = (release_exe("taud", "taud"), release_exe("tau-monitor", "tau-monitor"));
    let baseline = Daemon::start_exe(&taud, "ipc-mon-base", &format!("{inst}b"), SECONDS, &[]).finish();
    let daemon = Daemon::start_exe(&taud, "ipc-mon", &inst, SECONDS, &[]);
    let _ = reader(&inst, "mon-test-wait"); // the services exist
    let started = Instant::now();
    for k in 0..ATTACHES {
        let mut m = monitor_with(&tau_monitor, &inst, Some(20));
        let v = first_line(&mut m);
        assert!(v["cycle"].as_u64().unwrap() > 0, "monitor {k} reads states");
        assert!(m.wait().unwrap().success());
    }
    // SIGKILL: its node dies without cleaning up; the next monitor's node creation removes it and attaches.
    let mut killed = monitor_with(&tau_monitor, &inst, None);
    first_line(&mut killed);
    killed.kill().unwrap();
    killed.wait().unwrap();
    let mut next = monitor_with(&tau_monitor, &inst, Some(5));
    assert!(first_line(&mut next)["cycle"].as_u64().unwrap() > 0, "a new monitor attaches after a SIGKILL");
    assert!(next.wait().unwrap().success());
    assert!(started.elapsed().as_secs_f64() < SECONDS, "the monitors ran while the loop did");
    let with = daemon.finish();
    let (base, mon) = (baseline["overruns"].as_u64().unwrap(), with["overruns"].as_u64().unwrap());
    eprintln!(
        "overruns over {SECONDS} s: {base} without monitors, {mon} with {} attach/detach + 1 SIGKILL; cycle max {} / {} ns, wake-up max {} / {} ns",
        ATTACHES + 1,
        baseline["timing"]["cycle"]["max_ns"],
        with["timing"]["cycle"]["max_ns"],
        baseline["timing"]["wakeup"]["max_ns"],
        with["timing"]["wakeup"]["max_ns"]
    );
    // Counts, not timings. On this shared 2-core VM a run's own overruns vary (measured 0 and 10 in two runs of
    // 8 s without monitors, 6 and 3 with them); a loop that waited on a monitor (a send opening connections on the
    // loop thread) would overrun at every one of the 52 attaches: at least base + 52 against at most base + ~10.
    // The bound sits between, half-way: it passes the noise and fails the defect whatever the baseline.
    let bound = base + ATTACHES as u64 / 2;
    assert!(mon <= bound, "overruns {mon} with monitors vs {base} without (bound {bound})");
}

fn send(c: &mut CommandClient, req: CommandRequest) -> CommandResponse {
    c.send(req, Duration::from_secs(5)).expect("a response")
}

/// The next state whose mode is `mode` (within 5 s).
fn wait_mode(r: &mut Reader<State>, mode: u8) -> State {
    let t = Instant::now();
    loop {
        let s = next_state(r);
        if s.mode == mode {
            return s;
        }
        assert!(t.elapsed() < Duration::from_secs(5), "mode {mode} within 5 s (now {})", s.mode);
    }
}

#[test]
fn every_command_is_accepted_and_applied_and_every_bad_request_rejected_with_its_message() {
    let inst = instance("cmd");
    let recording = std::env::temp_dir().join(format!("taud-ipc-cmd-{}.taurec", std::process::id()));
    let daemon = Daemon::start_with("ipc-cmd", &inst, 8.0, &["--record", recording.to_str().unwrap()]);
    let config = daemon.config.clone();
    let mut r = reader(&inst, "cmd-test-rx");
    let mut c = CommandClient::new(ServiceNames::new(&inst).unwrap(), "cmd-test").unwrap();
    let s = wait_mode(&mut r, 2); // free
    let p = s.tcp_position_m;
    let below = [p[0], p[1], p[2] - 0.005]; // the workspace box is ±25 mm in z
    let accepted = [
        ("add", CommandRequest::add_wall(below, [0.0, 0.0, 1.0])),
        ("move", CommandRequest::move_wall(1, [p[0], p[1], p[2] - 0.006], [0.0, 0.0, 2.0])),
        ("remove", CommandRequest::remove_wall(1)),
        ("stiffness", CommandRequest::set_stiffness(0.5)),
        ("clear", CommandRequest::clear_fault()),
    ];
    for (what, req) in accepted {
        let resp = send(&mut c, req);
        assert_eq!(resp.status, tau_ipc::command::status::ACCEPTED, "{what}: {}", resp.message());
    }
    // Output off: Free → Ready, torque zero, and it stays off although auto_arm is on; on again: Free. (Quickly:
    // without torque the simulated device falls, and the safety chain faults after a few hundred ms.)
    assert_eq!(send(&mut c, CommandRequest::set_output(false)).status, 0);
    let off = wait_mode(&mut r, 1);
    assert_eq!(off.torque_nm, [0.0; 6]);
    for _ in 0..5 {
        let s = next_state(&mut r);
        assert_eq!((s.mode, s.torque_nm), (1, [0.0; 6]), "stays off (cycle {})", s.cycle);
    }
    assert_eq!(send(&mut c, CommandRequest::set_output(true)).status, 0);
    wait_mode(&mut r, 2);

    let walls = send(&mut c, CommandRequest::clear_fault()).walls;
    assert_eq!(walls, 1);
    let bad = [
        (CommandRequest::set_stiffness(1.5), "value (stiffness scale): 1.5 is out of range (allowed: 0.1 ..= 1)"),
        (CommandRequest::remove_wall(4), "index: 4 is not a wall (allowed: 0 ..= 0)"),
        (
            CommandRequest::move_wall(0, [p[0], p[1], 0.9], [0.0, 0.0, 1.0]),
            "point_m[2]: 0.9 m is outside the workspace",
        ),
        (
            CommandRequest::add_wall(below, [0.0; 3]),
            "normal: length 0 has no direction (allowed: length 1e-9 ..= 1e150; it is normalised)",
        ),
        (
            CommandRequest { enabled: 2, ..CommandRequest::set_output(true) },
            "enabled: 2 is not a flag (allowed: 0 disable, 1 enable)",
        ),
        (CommandRequest { kind: 9, ..CommandRequest::clear_fault() }, "kind: 9 is not a command (allowed: 1 move-wall"),
        (CommandRequest { version: 2, ..CommandRequest::clear_fault() }, "version: 2 is not supported (allowed: 1)"),
    ];
    for (req, message) in bad {
        let resp = send(&mut c, req);
        assert_eq!(resp.status, tau_ipc::command::status::REJECTED, "{message}");
        assert!(resp.message().contains(message), "expected {message:?}, got {:?}", resp.message());
    }
    // Full: 15 more walls are accepted, the 17th is refused.
    for k in 0..15 {
        let resp =
            send(&mut c, CommandRequest::add_wall([p[0], p[1], p[2] - 0.007 - 0.0005 * k as f64], [0.0, 0.0, 1.0]));
        assert_eq!(resp.status, 0, "wall {}: {}", k + 2, resp.message());
    }
    let resp = send(&mut c, CommandRequest::add_wall(below, [0.0, 0.0, 1.0]));
    assert!(resp.message().contains("walls: already 16 walls (allowed: at most 16"), "{:?}", resp.message());
    let s = daemon.finish();
    eprintln!(
        "summary: ipc {}, applied {}, refused at the boundary {}",
        s["ipc"], s["commands_applied"], s["commands_refused_at_boundary"]
    );
    assert_eq!(
        s["commands_applied"],
        4 + 15,
        "move, add, remove, stiffness and the 15 walls reached the renderer / law"
    );
    assert_eq!(s["commands_refused_at_boundary"], 0);
    assert_eq!(s["walls_at_end"], 16);
    assert_eq!(s["ipc"]["commands_rejected"], 8);

    // The run was recorded (`--record`): every cycle, and its replay — the commands applied at the same cycle
    // boundaries — is bit-identical.
    assert_eq!(s["record"]["frames"], s["cycles"], "{}", s["record"]);
    assert_eq!((s["record"]["dropped"].as_u64(), s["record"]["error"].is_null()), (Some(0), true));
    let cfg = tau_setup::DaemonConfig::load(&config).unwrap();
    let replayed = tau_setup::replay::replay(&cfg, &recording).expect("the recording replays");
    let _ = std::fs::remove_file(&recording);
    eprintln!("replay: {replayed:?}");
    assert_eq!(replayed.difference, None, "bit-identical");
    assert_eq!(Some(replayed.cycles), s["cycles"].as_u64());
    // Torque flows from arming until the output goes off (the device then falls and faults, as designed).
    assert!(replayed.torque_cycles > 100, "torque was applied in {} cycles", replayed.torque_cycles);
}
