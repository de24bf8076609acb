//! The guest's script: a header of variable assignments written here (the binaries' host paths, the configs, the
//! runs' constants, and `TESTS`, the selected tests one a line as `NAME KIND [ARGS...]`), then the committed
//! `guest/lib.sh` (helpers, bounded waits) and `guest/tests.sh` (one function per kind of test, the runner).
//!
//! Not here: any shell logic (it is all in `guest/*.sh`), which tests there are (`table`), how the script gets
//! into the guest (`guest`).

use std::fmt::Write as _;

use super::Binaries;
use super::config::{TAUD_CONFIG, TAUD_WALL_CONFIG};
use super::table::{
    Bus, FAULT_RUN_CYCLES, GUEST_WATCHDOG_S, HilTest, RANDOM_FLOOD_FRAMES, RANDOM_FLOOD_GAP_MS, Run, STALE_CYCLES_MAX,
    TAUD_RUN_S, TAUD_WALL_DILATION, TAUD_WALL_PERIODS, TAUD_WALL_TIMEOUT_S, WALL_SCENARIO,
};
use crate::hil::guest::shell_quote;

/// The helpers.
const LIB_SH: &str = include_str!("guest/lib.sh");
/// The tests and the runner.
const TESTS_SH: &str = include_str!("guest/tests.sh");

/// The guest's script running `tests` in their order.
pub(super) fn script(bins: &Binaries, tests: &[&HilTest]) -> String {
    let path = |p: &std::path::Path| shell_quote(&p.to_string_lossy());
    let rows: String = tests.iter().map(|t| format!("{}\n", row(t))).collect();
    let vars = [
        ("SIMDEV", path(&bins.simdev)),
        ("DRIVER", path(&bins.driver)),
        ("TAUD", path(&bins.taud)),
        ("TAUD_CAN", shell_quote(TAUD_CONFIG)),
        ("TAUD_WALL", shell_quote(TAUD_WALL_CONFIG)),
        ("WATCHDOG_S", GUEST_WATCHDOG_S.to_string()),
        ("DILATION", TAUD_WALL_DILATION.to_string()),
        ("FAULT_RUN_CYCLES", FAULT_RUN_CYCLES.to_string()),
        ("STALE_CYCLES_MAX", STALE_CYCLES_MAX.to_string()),
        ("TAUD_RUN_S", TAUD_RUN_S.to_string()),
        ("RANDOM_FLOOD_FRAMES", RANDOM_FLOOD_FRAMES.to_string()),
        ("RANDOM_FLOOD_GAP_MS", RANDOM_FLOOD_GAP_MS.to_string()),
        ("WALL_SCENARIO", shell_quote(WALL_SCENARIO)),
        ("WALL_PERIODS", TAUD_WALL_PERIODS.to_string()),
        ("WALL_TIMEOUT_S", TAUD_WALL_TIMEOUT_S.to_string()),
        ("TESTS", shell_quote(&rows)),
    ];
    let mut s = String::from(
        "# The parameters of guest/lib.sh and guest/tests.sh (written by xtask/src/hil/suite/script.rs).\n",
    );
    for (name, value) in vars {
        let _ = writeln!(s, "{name}={value}");
    }
    s.push('\n');
    s.push_str(LIB_SH);
    s.push('\n');
    s.push_str(TESTS_SH);
    s
}

/// A test's line of `TESTS`: its name, the kind of test (`test_<kind>` in `guest/tests.sh`), its arguments.
fn row(test: &HilTest) -> String {
    let (kind, args) = match &test.run {
        Run::Conformance(bus) => ("conformance", vec![bus.can_config().to_owned()]),
        Run::HoldLoop(bus) => ("hold_loop", vec![bus.can_config().to_owned()]),
        Run::Fault(f) if f.taud => ("fault_taud", vec![f.spec(), f.taud_run_s().to_string()]),
        Run::Fault(f) => ("fault_driver", vec![Bus::Classic.can_config().to_owned(), f.spec()]),
        Run::Watchdog => ("watchdog", vec![]),
        Run::RandomFlood => ("random_flood", vec![]),
        Run::TaudStale => ("taud_stale", vec![]),
        Run::TaudWall(bus) => ("taud_wall", vec![bus.wall_config().to_owned()]),
    };
    let mut line = format!("{} {kind}", test.name);
    for a in args {
        line.push(' ');
        line.push_str(&a);
    }
    line
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::process::Command;

    use super::super::table::{TESTS, select};
    use super::*;

    fn bins() -> Binaries {
        Binaries { simdev: "/w/t/tau-simdev".into(), driver: "/w/t/tau-hil-driver".into(), taud: "/w/t/taud".into() }
    }

    #[test]
    fn the_script_is_the_header_then_the_committed_files_and_runs_every_test() {
        let all: Vec<&HilTest> = TESTS.iter().collect();
        let text = script(&bins(), &all);
        let header = text.split("\n\n").next().unwrap();
        assert!(header.contains("\nSIMDEV=/w/t/tau-simdev\n") && header.contains("\nDILATION=200\n"), "{header}");
        // Only assignments: no logic is generated.
        for line in header.lines().skip(1).filter(|l| !l.contains('=')) {
            assert!(TESTS.iter().any(|t| line.starts_with(t.name)) || line == "'", "{line:?}");
        }
        assert!(text.ends_with(TESTS_SH) && text.contains(LIB_SH));
        let rows: Vec<String> = TESTS.iter().map(row).collect();
        assert_eq!(rows[0], "conformance-classic conformance config/can-classic.toml");
        assert!(rows.contains(&"fault-drop fault_taud drop@50+10 0.09".to_owned()), "{rows:?}");
        assert!(rows.contains(&"fault-flood fault_taud flood=20@50+100 0.16".to_owned()), "{rows:?}");
        assert!(rows.contains(&"fault-stuck fault_driver config/can-classic.toml stuck@300+50".to_owned()), "{rows:?}");
        assert!(rows.contains(&"taud-wall-fd taud_wall target/hil-config/taud-wall-fd.toml".to_owned()), "{rows:?}");
        // Every kind of test has its function in the committed script.
        for r in &rows {
            let kind = r.split(' ').nth(1).unwrap();
            assert!(TESTS_SH.contains(&format!("\ntest_{kind}() {{\n")), "{r}: no test_{kind} in guest/tests.sh");
        }
        // Every taud runs without IPC (the guest's /tmp, iceoryx2's root, is read-only when the repository is in
        // /tmp) and with a fresh runtime directory of its own (a fault one test latches must not reach the next).
        let tauds: Vec<&str> = text.lines().filter(|l| l.contains("\"$TAUD\" --config")).collect();
        assert!(tauds.len() >= 2 && tauds.iter().all(|l| l.contains(" --no-ipc ")), "{tauds:?}");
        assert!(tauds.iter().all(|l| l.trim_start().starts_with("RUNTIME_DIRECTORY=\"$(mktemp -d)\" ")), "{tauds:?}");
        assert!(LIB_SH.contains("--time-dilation \"$DILATION\" "));
        assert!(TESTS_SH.contains("--scenario \"$WALL_SCENARIO\" --trace "));
        let only = script(&bins(), &select(Some("taud-wall")).unwrap());
        assert!(only.contains("\nTESTS='taud-wall taud_wall target/hil-config/taud-wall.toml\n'\n"), "{only}");
    }

    /// The shells the script may meet: the host's `/bin/sh` (the guest runs it), and busybox's where there is one.
    fn shells() -> Vec<Vec<&'static str>> {
        let mut out = vec![vec!["/bin/sh"]];
        if Path::new("/bin/busybox").exists() {
            out.push(vec!["/bin/busybox", "sh"]);
        }
        out
    }

    fn sh(shell: &[&str], script: &str) -> std::process::Output {
        Command::new(shell[0]).args(&shell[1..]).arg("-c").arg(script).output().unwrap()
    }

    #[test]
    fn the_script_parses() {
        let all: Vec<&HilTest> = TESTS.iter().collect();
        for shell in shells() {
            let o = sh(&shell, &format!("set -n\n{}", script(&bins(), &all)));
            assert!(o.status.success(), "{shell:?}: {}", String::from_utf8_lossy(&o.stderr));
        }
    }

    #[test]
    fn wait_for_returns_the_status_or_kills_past_its_limit_and_notes_it() {
        let dir = std::env::temp_dir().join(format!("tau-hil-wait-for-{}", std::process::id()));
        for shell in shells() {
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            let body = format!(
                "TAU_HIL_RESULTS={d}\n{LIB_SH}\nT={d}\n\
                 sh -c 'exit 3' & wait_for $! 5 quick; echo \"quick $?\"\n\
                 sleep 30 & wait_for $! 1 sleeper; echo \"sleeper $?\"\n",
                d = shell_quote(&dir.to_string_lossy())
            );
            let started = std::time::Instant::now();
            let o = sh(&shell, &body);
            let out = String::from_utf8_lossy(&o.stdout);
            assert_eq!(out, "quick 3\nsleeper 137\n", "{shell:?}: {}", String::from_utf8_lossy(&o.stderr));
            assert!(started.elapsed().as_secs_f64() < 10.0, "{shell:?}");
            let notes = std::fs::read_to_string(dir.join("timeouts.txt")).unwrap();
            assert_eq!(notes, "sleeper: still running after 1 s, killed\n", "{shell:?}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
