//! `tau-monitor` as a process against a publisher in this test process: it waits for a daemon that is not up
//! yet, survives a daemon restart, and after a SIGKILL a new monitor attaches (the dead one's resources are
//! removed when the new one starts, `tau_ipc::services::remove_dead_nodes`). Also: the binary links `tau-ipc` and no control code.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use tau_ipc::state::{PHASES, STATE_VERSION};
use tau_ipc::{PhaseSummary, PublisherHandle, PublisherSettings, ServiceNames, State, StateSource, publisher};

/// States at about 1 kHz by the wall clock, counting from 1.
struct Paced {
    start: Instant,
    next: u64,
}

impl StateSource for Paced {
    fn pop(&mut self) -> Option<State> {
        let due = self.start.elapsed().as_micros() as u64 / 1000 + 1;
        if self.next > due {
            return None;
        }
        let s = State { version: STATE_VERSION, cycle: self.next, mode: 2, ..Default::default() };
        self.next += 1;
        Some(s)
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        [PhaseSummary::default(); PHASES]
    }
}

/// The tests that start monitors one at a time: each ends by killing its monitor (SIGKILL, a dead node), which the
/// node census of the SIGKILL test would count if it overlapped.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn instance(test: &str) -> String {
    format!("tau-test-{}-{test}", std::process::id())
}

fn daemon(instance: &str) -> PublisherHandle {
    let names = ServiceNames::new(instance).unwrap();
    publisher::spawn(Paced { start: Instant::now(), next: 1 }, PublisherSettings::new(names)).unwrap()
}

struct Monitor {
    child: Child,
    lines: Receiver<String>,
}

impl Monitor {
    fn start(instance: &str, extra: &[&str]) -> Monitor {
        let mut child = Command::new(env!("CARGO_BIN_EXE_tau-monitor"))
            .args(["--instance", instance, "--json"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Monitor { child, lines }
    }

    /// The cycle of the next JSON line.
    fn next_cycle(&self) -> u64 {
        let line = self.lines.recv_timeout(Duration::from_secs(20)).expect("a JSON line from the monitor");
        let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{line:?}: {e}"));
        assert_eq!(v["mode"], "free");
        v["cycle"].as_u64().unwrap()
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_monitor_waits_for_the_daemon_and_stops_after_count() {
    let _serial = serial();
    let inst = instance("wait");
    let mut m = Monitor::start(&inst, &["--count", "5"]);
    std::thread::sleep(Duration::from_millis(300));
    assert!(m.lines.try_recv().is_err(), "nothing before the daemon exists");
    assert_eq!(m.child.try_wait().unwrap(), None, "still waiting, not failed");
    let _daemon = daemon(&inst);
    let cycles: Vec<u64> = (0..5).map(|_| m.next_cycle()).collect();
    assert!(cycles.windows(2).all(|w| w[1] == w[0] + 1), "{cycles:?}");
    assert!(m.child.wait().unwrap().success());
}

#[test]
fn the_monitor_keeps_reading_across_a_daemon_restart() {
    let _serial = serial();
    let inst = instance("restart");
    let first = daemon(&inst);
    let m = Monitor::start(&inst, &[]);
    // Long enough that the restarted daemon's cycles, counting from 1 at 1 kHz, are still below the first's
    // when the monitor has moved over (the new daemon creates its services anew; the monitor gives up the old
    // one after 1 s without a publisher).
    while m.next_cycle() < 5000 {}
    first.stop().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let mut last_of_first = 5000;
    while let Ok(line) = m.lines.try_recv() {
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        last_of_first = last_of_first.max(v["cycle"].as_u64().unwrap());
    }
    let _second = daemon(&inst); // counts from 1 again
    let restart = Instant::now();
    let mut restarted = false;
    while !restarted {
        assert!(restart.elapsed() < Duration::from_secs(20), "no state from the restarted daemon");
        restarted = m.next_cycle() < last_of_first;
    }
    eprintln!("the monitor reads the restarted daemon {:?} after its start", restart.elapsed());
    let a = m.next_cycle();
    assert!(m.next_cycle() > a, "the new daemon's states keep coming");
}

#[test]
fn after_a_sigkill_a_new_monitor_attaches_and_the_dead_one_is_cleaned_up() {
    let _serial = serial();
    let inst = instance("kill");
    let _daemon = daemon(&inst);
    // More rounds than the state service has subscriber slots (16): each dead subscriber must be freed.
    for round in 0..18 {
        let mut m = Monitor::start(&inst, &[]);
        let c = m.next_cycle();
        assert!(c >= 1, "round {round}");
        m.child.kill().unwrap(); // SIGKILL
        m.child.wait().unwrap();
        let (_, dead) = tau_ipc::services::node_census().unwrap();
        assert!(dead >= 1, "round {round}: the killed monitor's node is seen as dead");
    }
    let m = Monitor::start(&inst, &[]);
    let a = m.next_cycle();
    assert!(m.next_cycle() > a);
    // The new monitor removed its dead predecessors at its start: none of this instance's is left (dead nodes of
    // other instances, in the same root, are left to those).
    let left = tau_ipc::services::remove_dead_nodes(&tau_ipc::ServiceNames::new(&inst).unwrap());
    assert_eq!((left.removed, left.failed), (0, 0), "the new monitor removed the dead nodes: {left:?}");
}

/// Project crates the monitor's binary links, from Cargo.lock (transitively): only tau-ipc.
#[test]
fn links_tau_ipc_only() {
    let lock = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock")).unwrap();
    let deps_of = |name: &str| -> Vec<String> {
        let block = lock
            .split("[[package]]")
            .find(|b| b.contains(&format!("\nname = \"{name}\"\n")))
            .unwrap_or_else(|| panic!("{name} not in Cargo.lock"));
        let Some(start) = block.find("dependencies = [") else { return Vec::new() };
        block[start..]
            .lines()
            .skip(1)
            .take_while(|l| !l.starts_with(']'))
            .map(|l| l.trim().trim_matches(|c| c == '"' || c == ',').split(' ').next().unwrap().to_string())
            .collect()
    };
    let mut seen = Vec::new();
    let mut todo = vec!["tau-monitor".to_string()];
    while let Some(p) = todo.pop() {
        for d in deps_of(&p) {
            if d.starts_with("tau") && !seen.contains(&d) {
                seen.push(d.clone());
                todo.push(d);
            }
        }
    }
    assert_eq!(seen, vec!["tau-ipc".to_string()]);
}

#[test]
fn csv_records_a_header_and_one_row_per_state() {
    let inst = instance("csv");
    let _daemon = daemon(&inst);
    let path = std::env::temp_dir().join(format!("{inst}.csv"));
    let status = Command::new(env!("CARGO_BIN_EXE_tau-monitor"))
        .args(["--instance", &inst, "--count", "20", "--csv"])
        .arg(&path)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 21);
    assert!(lines[0].starts_with("cycle,t_ns,mode,"));
    let width = lines[0].split(',').count();
    let cycles: Vec<u64> = lines[1..]
        .iter()
        .map(|l| {
            assert_eq!(l.split(',').count(), width, "{l}");
            l.split(',').next().unwrap().parse().unwrap()
        })
        .collect();
    assert!(cycles.windows(2).all(|w| w[1] == w[0] + 1), "{cycles:?}");
}
