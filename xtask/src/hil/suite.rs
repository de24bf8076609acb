//! `cargo xtask hil`: the HIL tests on a real vcan. One guest boot runs one script of every test (the guest is
//! emulated in software, so boots are few); each test leaves its logs in its own folder of the results share
//! (`target/hil/<test>/`: `candump.log`, `simdev.log`, `report.txt`), and the host checks them here.
//!
//! The daemon's side of the bus: `taud` itself, with `--time-dilation` ([`TAUD_WALL_DILATION`]: under TCG the
//! drives' plant runs far slower than real time, see docs/can-protocol.md, "Running on an emulated host"), in
//! `taud-wall`, `taud-wall-fd`, `watchdog`, `random-flood` and the fault tests but `fault-stuck`; `taud` at a
//! 10 ms period in `taud-stale`; the script's `drive_loop` function, `tau-hil-driver run` (a hold loop over
//! `tau-can` with the loop's own encoder fault detectors, waiting for each answer), in the loop tests and
//! `fault-stuck` (whose check needs the driver's drifting hold); `tau-hil-driver conformance` in the conformance
//! tests.
//!
//! | test | what is checked |
//! |---|---|
//! | `conformance-classic`, `conformance-fd` | the `Device` conformance suite over `tau-can` against `tau-simdev` |
//! | `loop-classic`, `loop-fd` | a clean run holds (no fault); frames per cycle and worst-case bits per cycle counted in the candump log equal the plan's computed bus load |
//! | `fault-drop`, `fault-delay`, `fault-repeat`, `fault-silent` | Fault (stale encoder) within `stale_cycles_max` + 1 cycles of the last answer; zero torques on the bus after it, then no torque frames |
//! | `fault-jump` | Fault (encoder jump) in the cycle that reads the jumped sample; zero torques after it |
//! | `fault-stuck` | the stuck counts are on the bus (counter advancing, counts frozen); a still device cannot tell, so the loop holds |
//! | `fault-flood` | 20 junk frames per cycle: the loop holds, junk counted |
//! | `taud-wall` | `taud` against the drives with the wall-push-10n hand: Contact, the true penetration within [`WALL_PENETRATION_MAX_M`] / [`WALL_PENETRATION_MEAN_M`] (max / mean) of `tau cosim`'s over the contact phase, torques within the limits, SIGTERM → exit 0 and zero torques last on the bus |
//! | `taud-wall-fd` | the same over the FD plan |
//! | `watchdog` | `taud` SIGKILLed with torque on: the drives zero it within their watchdog (+ one tick) |
//! | `random-flood` | `cangen` random ids, lengths and data while `taud` runs: it holds Free, torques within limits |
//! | `taud-stale` | `taud` itself (the full cycle, 10 ms period) over vcan, the drives silent from the first SYNC: Fault (stale) within `stale_cycles_max` + 1 cycles, only zero torques on the bus, then none, SYNCs going on |
//!
//! Not here: the guest itself (`guest`), timing (the guest is not real time: judge that on the host).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use tau_protocol::{CanSettings, Message, Plan};

use super::guest::{self, GuestJob, shell_quote};

/// The whole guest run, boot included.
const HIL_TIMEOUT: Duration = Duration::from_secs(1200);
/// The fault window starts at this SYNC.
const FAULT_CYCLE: u64 = 300;
/// Cycles of each fault run.
const FAULT_RUN_CYCLES: u64 = 600;
/// The driver's stale-encoder tolerance in the fault runs (cycles).
const STALE_CYCLES_MAX: u64 = 3;
/// The drives' watchdog in the guest (s): the emulated loop takes up to tens of milliseconds between torque
/// frames, so the shipped 20 ms would trip while it runs normally.
const GUEST_WATCHDOG_S: f64 = 0.5;
/// Slack on the watchdog in the guest: the drives check it between plant periods, and one period of the plant
/// takes up to about 20 ms of the emulated CPU (s). On time-true hardware the bound is one tick (`SimDrive` tests).
const WATCHDOG_SLACK_S: f64 = 0.025;

/// The loop period of `taud` in `taud-stale` (s): 10 ms, the longest the daemon's loop supports, without time
/// dilation: the drives are silent from the first SYNC, so the outcome does not depend on the guest's speed.
const TAUD_GUEST_PERIOD_S: f64 = 0.01;
/// How long `taud` runs in its test (s of wall time).
const TAUD_RUN_S: f64 = 3.0;

/// `taud --time-dilation` in `taud-wall`: the loop's wall-clock period is this many control periods (1 ms). The
/// drives in lockstep take one plant period per SYNC, measured in the guest at PLANT_STEP_MS (see
/// docs/can-protocol.md); the dilated period must hold one plant period plus the daemon's cycle with ≥ 2× margin.
const TAUD_WALL_DILATION: u32 = 200;
/// The scenario `taud-wall` runs (its hand drives the simulated device, its walls the daemon's config).
const WALL_SCENARIO: &str = "config/scenarios/wall-push-10n.toml";
/// Plant periods (1 ms each) `taud-wall` runs before SIGTERM: 1 s of the scenario (the 10 N push at 0.6 s and
/// 0.4 s of holding it; the co-simulation's steady window is 0.8..1.0 s), N × 1 s = 200 s of guest wall time.
const TAUD_WALL_PERIODS: u32 = 1000;
/// The longest `taud-wall` may wait for them (s of guest wall time): twice the nominal.
const TAUD_WALL_TIMEOUT_S: u32 = 400;
/// From this plant time on (s) the trace is compared with the co-simulation: after the approach (the hand's
/// target reaches the wall at 0.3 s), with the contact settled and the 10 N push at 0.6 s inside.
const WALL_COMPARE_FROM_S: f64 = 0.4;
/// Penetration `taud` over vcan vs the co-simulation (m): max and mean |difference| over the contact phase, the
/// bounds of the in-process daemon-vs-co-simulation test (crates/taud/tests/daemon/main_job.rs). The bus path in
/// lockstep has the same one period of transport delay the co-simulation models (the answer to SYNC k is read
/// in cycle k + 1, whose torque acts over the next plant period); what it adds is the CAN plan's torque
/// quantization and the daemon's start on the bus (a few cycles in Init and Ready before the first torque).
const WALL_PENETRATION_MAX_M: f64 = 50e-6;
/// See [`WALL_PENETRATION_MAX_M`].
const WALL_PENETRATION_MEAN_M: f64 = 10e-6;

/// Random frames per `cangen` in `random-flood`, and the gap between them (ms): 50 frames/s each, 20 per dilated
/// cycle of the two together, well inside the device's per-cycle read bound (`frames_per_read_max`, 64), as
/// the real-time rate (one per 2 ms each) is at 1 kHz.
const RANDOM_FLOOD_FRAMES: u32 = 1000;
/// See [`RANDOM_FLOOD_FRAMES`].
const RANDOM_FLOOD_GAP_MS: u32 = 20;
/// Random frames the log must show of the 2 × [`RANDOM_FLOOD_FRAMES`] sent (candump in the guest may lose some).
const RANDOM_FLOOD_LOGGED_MIN: usize = 1000;

/// SYNCs that must follow the zero torques of a fault in the log.
const AFTER_FAULT_SYNCS_MIN: usize = 20;

/// The fault window of the `taud` fault tests starts at this SYNC (10 s of guest time at the dilated period: the
/// daemon armed and holding the drives at rest long before).
const TAUD_FAULT_CYCLE: u64 = 50;
/// Simulated seconds of a `taud` fault run: the stale fault by cycle 54 and the SYNCs after it (at least
/// [`AFTER_FAULT_SYNCS_MIN`]) with margin; the flood's 100 cycles and 10 more.
const TAUD_FAULT_RUN_S: f64 = 0.09;
/// See [`TAUD_FAULT_RUN_S`].
const TAUD_FLOOD_RUN_S: f64 = 0.16;

/// One fault test: the drives' fault (`kind`, from the runner's fault cycle, for `cycles` SYNCs or to the end),
/// what the loop must do, and who drives the bus: `taud` with time dilation, or `tau-hil-driver` (the stuck
/// encoder, whose check needs a moving device: the driver drifts its hold, `taud` holds still).
struct FaultTest {
    name: &'static str,
    kind: &'static str,
    cycles: Option<u32>,
    expect: Expect,
    taud: bool,
}

impl FaultTest {
    /// The first SYNC of the fault window.
    fn start(&self) -> u64 {
        if self.taud { TAUD_FAULT_CYCLE } else { FAULT_CYCLE }
    }

    /// `tau-simdev --fault`'s argument.
    fn spec(&self) -> String {
        match self.cycles {
            Some(n) => format!("{}@{}+{n}", self.kind, self.start()),
            None => format!("{}@{}", self.kind, self.start()),
        }
    }
}

const fn fault_test(name: &'static str, kind: &'static str, cycles: Option<u32>, expect: Expect) -> FaultTest {
    FaultTest { name, kind, cycles, expect, taud: true }
}

/// The faults injected, by test name, with what the loop must do. The delay (600 ms) is three dilated periods:
/// every delayed answer arrives after the read it was for.
const FAULTS: [FaultTest; 7] = [
    fault_test("fault-drop", "drop", Some(10), Expect::Fault("stale")),
    fault_test("fault-delay", "delay=600", Some(10), Expect::Fault("stale")),
    fault_test("fault-repeat", "repeat", Some(10), Expect::Fault("stale")),
    fault_test("fault-silent", "silent", None, Expect::Fault("stale")),
    fault_test("fault-jump", "jump=2000", None, Expect::Fault("jump")),
    FaultTest { taud: false, ..fault_test("fault-stuck", "stuck", Some(50), Expect::Holds) },
    fault_test("fault-flood", "flood=20", Some(100), Expect::Holds),
];

#[derive(Clone, Copy, Debug)]
enum Expect {
    /// Fault with a cause containing this word.
    Fault(&'static str),
    /// No fault.
    Holds,
}

/// Entry point of `cargo xtask hil`.
pub fn main(args: &[String]) -> Result<()> {
    if !args.is_empty() {
        bail!("usage: cargo xtask hil");
    }
    let started = Instant::now();
    let root = workspace_root();
    let image = guest::prepare(&guest::default_cache_dir())?;
    let bins = build(&root)?;
    let taud_config = write_taud_config(&root)?;
    let wall_config = write_taud_wall_config(&root, "config/can-classic.toml", TAUD_WALL_CONFIG)?;
    let wall_fd_config = write_taud_wall_config(&root, "config/can-fd.toml", TAUD_WALL_FD_CONFIG)?;
    let results_dir = root.join("target/hil");
    if results_dir.exists() {
        std::fs::remove_dir_all(&results_dir).with_context(|| format!("clearing {}", results_dir.display()))?;
    }
    // `TAU_HIL_ONLY=name,name`: only those tests (a developer's shortcut; CI runs them all).
    let only: Option<Vec<String>> =
        std::env::var("TAU_HIL_ONLY").ok().map(|v| v.split(',').map(|n| n.trim().to_owned()).collect());
    let mut job = GuestJob::new(select(&script(&bins), only.as_deref()), HIL_TIMEOUT, &results_dir);
    job.workdir = root.clone();
    job.vcan = vec!["vcan0".to_owned()];
    let outcome = guest::run(&image, job)?;
    if outcome.exit_code != 0 {
        bail!(
            "the HIL script exited with {}; see {}",
            outcome.exit_code,
            outcome.results_dir.join("console.log").display()
        );
    }
    let classic = tau_config::can::load_can(&root.join("config/can-classic.toml"))?;
    let fd = tau_config::can::load_can(&root.join("config/can-fd.toml"))?;
    let taud_can = tau_config::can::load_can(&taud_config)?;
    let mut results = check_all(&outcome.results_dir, &classic, &fd, &wall_config);
    results.push(TestResult {
        name: "taud-stale".into(),
        outcome: check_taud_stale(&outcome.results_dir.join("taud-stale"), &taud_can),
    });
    if only.as_ref().is_none_or(|o| o.iter().any(|n| n.starts_with("taud-wall"))) {
        let cosim = run_cosim(&root, &outcome.results_dir.join("cosim"));
        for (name, config) in [("taud-wall", &wall_config), ("taud-wall-fd", &wall_fd_config)] {
            let wall = cosim.clone().and_then(|c| check_taud_wall(&outcome.results_dir.join(name), config, &c));
            results.push(TestResult { name: name.into(), outcome: wall });
        }
    }
    if let Some(only) = &only {
        results.retain(|r| only.contains(&r.name));
    }
    report(&results, started.elapsed(), &outcome.results_dir);
    let failed: Vec<&str> = results.iter().filter(|r| r.outcome.is_err()).map(|r| r.name.as_str()).collect();
    if !failed.is_empty() {
        bail!("HIL tests failed: {}; logs in {}", failed.join(", "), outcome.results_dir.display());
    }
    Ok(())
}

struct Binaries {
    simdev: PathBuf,
    driver: PathBuf,
    taud: PathBuf,
}

/// Builds the guest's binaries (release: the plant runs in an emulated CPU).
fn build(root: &Path) -> Result<Binaries> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let args = ["build", "--release", "--locked", "-p", "tau-simdev", "-p", "taud", "-p", "tau", "--bins"];
    eprintln!("hil: $ cargo {}", args.join(" "));
    let status = Command::new(&cargo).args(args).current_dir(root).status().context("starting cargo")?;
    if !status.success() {
        bail!("building the HIL binaries failed with {status}");
    }
    let target = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target"));
    let target = if target.is_absolute() { target } else { root.join(target) };
    Ok(Binaries {
        simdev: target.join("release/tau-simdev"),
        driver: target.join("release/tau-hil-driver"),
        taud: target.join("release/taud"),
    })
}

fn workspace_root() -> PathBuf {
    let manifest_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest_dir.parent().unwrap_or(manifest_dir).to_path_buf()
}

/// The guest's script: every test, one after the other; a test's failure is left for the host to find.
fn script(bins: &Binaries) -> String {
    let mut s = format!(
        r#"set -u
R="$TAU_HIL_RESULTS"
SIMDEV={simdev}
DRIVER={driver}
TAUD={taud}
TAUD_CAN={taud_can}
TAUD_WALL={taud_wall}
TAUD_WALL_FD={taud_wall_fd}
CLASSIC=config/can-classic.toml
FD=config/can-fd.toml

# tau-hil-driver, the hold loop that waits for each answer (the fault tests): drive_loop CAN_CONFIG CYCLES REPORT
# [ARGS...] runs it in the foreground.
LOOP_ARGS="--interface vcan0 run --answer-timeout-ms 250"
drive_loop() {{
    can=$1; cycles=$2; report=$3; shift 3
    "$DRIVER" --can "$can" $LOOP_ARGS --cycles "$cycles" --report "$report" "$@"
}}

start_dump() {{
    candump -L vcan0 >"$1/candump.log" &
    DUMP=$!
    i=0
    until ls -l /proc/$DUMP/fd 2>/dev/null | grep -q socket; do
        i=$((i + 1)); if [ "$i" -ge 200 ]; then echo "candump never opened its socket"; return 1; fi; sleep 0.05
    done
}}
# candump in the emulated guest can lag the bus by seconds after a fast loop: wait until its log stops growing
# (0.3 s without a new byte, at most 30 s), then stop it (SIGTERM: it flushes).
stop_dump() {{
    n=-1; i=0
    while [ "$(wc -c <"$T/candump.log")" != "$n" ] && [ "$i" -lt 100 ]; do
        n=$(wc -c <"$T/candump.log"); i=$((i + 1)); sleep 0.3
    done
    kill $DUMP 2>/dev/null; wait $DUMP 2>/dev/null || true
}}

start_sim() {{
    d=$1; shift
    "$SIMDEV" --interface vcan0 --lockstep --watchdog-s {watchdog_s} "$@" >"$d/simdev.log" 2>&1 &
    SIM=$!
    i=0
    until grep -q "tau-simdev: start" "$d/simdev.log" 2>/dev/null; do
        i=$((i + 1)); if [ "$i" -ge 600 ]; then echo "tau-simdev did not start"; cat "$d/simdev.log"; return 1; fi
        sleep 0.05
    done
}}
stop_sim() {{ kill $SIM 2>/dev/null; wait $SIM 2>/dev/null || true; }}

# taud over vcan with the guest's time dilation, in the background (pid in $TD): start_taud DIR CONFIG [ARGS...].
# No IPC: not under test here, and iceoryx2's /tmp root is read-only in the guest when the repository is under /tmp.
start_taud() {{
    d=$1; c=$2; shift 2
    "$TAUD" --config "$c" --no-ipc --time-dilation {dilation} --summary-json "$d/summary.json" "$@" >"$d/taud.log" 2>&1 &
    TD=$!
}}
# wait_log FILE TEXT: until FILE has TEXT (at most 60 s).
wait_log() {{
    i=0
    until grep -q "$2" "$1" 2>/dev/null; do
        i=$((i + 1)); if [ "$i" -ge 1200 ]; then echo "never in $1: $2"; return 1; fi; sleep 0.05
    done
}}

begin() {{ T="$R/$1"; mkdir -p "$T"; echo "=== hil test $1"; }}
end() {{ echo "$1" >"$T/exit"; echo "=== hil test done, exit $1"; }}

"#,
        simdev = shell_quote(&bins.simdev.to_string_lossy()),
        watchdog_s = GUEST_WATCHDOG_S,
        driver = shell_quote(&bins.driver.to_string_lossy()),
        taud = shell_quote(&bins.taud.to_string_lossy()),
        taud_can = TAUD_CONFIG,
        taud_wall = TAUD_WALL_CONFIG,
        taud_wall_fd = TAUD_WALL_FD_CONFIG,
        dilation = TAUD_WALL_DILATION,
    );
    for (name, can) in [("conformance-classic", "$CLASSIC"), ("conformance-fd", "$FD")] {
        let _ = write!(
            s,
            r#"begin {name}
start_sim "$T" --can {can} && start_dump "$T"
"$DRIVER" --can {can} --interface vcan0 conformance --settle-ms 150 >"$T/driver.log" 2>&1
rc=$?; stop_dump; stop_sim; tail -n 3 "$T/driver.log"; end $rc

"#
        );
    }
    for (name, can) in [("loop-classic", "$CLASSIC"), ("loop-fd", "$FD")] {
        let _ = write!(
            s,
            r#"begin {name}
start_sim "$T" --can {can} && start_dump "$T"
drive_loop {can} 1000 "$T/report.txt" >"$T/driver.log" 2>&1
rc=$?; stop_dump; stop_sim; end $rc

"#
        );
    }
    for t in FAULTS.iter().filter(|t| !t.taud) {
        let _ = write!(
            s,
            r#"begin {name}
start_sim "$T" --can $CLASSIC --fault {fault} && start_dump "$T"
drive_loop $CLASSIC {FAULT_RUN_CYCLES} "$T/report.txt" --stale-cycles-max {STALE_CYCLES_MAX} --drift-rad-per-s 0.1 >"$T/driver.log" 2>&1
rc=$?; stop_dump; stop_sim; grep -E "^(mode|fault)" "$T/report.txt"; end $rc

"#,
            name = t.name,
            fault = t.spec(),
        );
    }
    for t in FAULTS.iter().filter(|t| t.taud) {
        let run_s = if matches!(t.expect, Expect::Holds) { TAUD_FLOOD_RUN_S } else { TAUD_FAULT_RUN_S };
        let _ = write!(
            s,
            r#"begin {name}
start_sim "$T" --can $TAUD_WALL --fault {fault} && start_dump "$T"
start_taud "$T" $TAUD_WALL --run-seconds {run_s}
wait $TD; rc=$?; stop_dump; stop_sim; grep "→ fault" "$T/taud.log"; end $rc

"#,
            name = t.name,
            fault = t.spec(),
        );
    }
    // `taud` with time dilation against the drives at rest (no scenario: it holds them at the operating point).
    let _ = write!(
        s,
        r#"begin watchdog
start_sim "$T" --can $TAUD_WALL && start_dump "$T"
start_taud "$T" $TAUD_WALL
wait_log "$T/taud.log" "ready → free" && sleep 3
kill -9 $TD; wait $TD 2>/dev/null
sleep 1.5
stop_dump; stop_sim; grep "event=watchdog" "$T/simdev.log"; end 0

begin random-flood
start_sim "$T" --can $TAUD_WALL && start_dump "$T"
start_taud "$T" $TAUD_WALL
wait_log "$T/taud.log" "ready → free"
# Random ids, lengths and data: extended classic frames, and standard-id CAN FD frames (the classic plan's ids are
# classic standard frames, so no random frame can forge one: see docs/can-protocol.md).
cangen vcan0 -e -g {RANDOM_FLOOD_GAP_MS} -I r -L r -D r -n {RANDOM_FLOOD_FRAMES} -i &
gen1=$!
cangen vcan0 -f -g {RANDOM_FLOOD_GAP_MS} -I r -L r -D r -n {RANDOM_FLOOD_FRAMES} -i &
gen2=$!
wait $gen1 $gen2
sleep 1
kill -TERM $TD; wait $TD; rc=$?
stop_dump; stop_sim; tail -n 3 "$T/taud.log"; end $rc

"#
    );
    let _ = write!(
        s,
        r#"begin taud-stale
start_sim "$T" --can $TAUD_CAN --fault silent@1 && start_dump "$T"
# No IPC (as start_taud): the guest's /tmp is the host's, read-only, when the repository lives under /tmp.
"$TAUD" --config $TAUD_CAN --no-ipc --run-seconds {TAUD_RUN_S} --summary-json "$T/summary.json" >"$T/taud.log" 2>&1
rc=$?; stop_dump; stop_sim; tail -n 4 "$T/taud.log"; end $rc

"#
    );
    for (name, config) in [("taud-wall", "$TAUD_WALL"), ("taud-wall-fd", "$TAUD_WALL_FD")] {
        let _ = write!(
            s,
            r#"begin {name}
start_sim "$T" --can {config} --scenario {WALL_SCENARIO} --trace "$T/trace.csv" && start_dump "$T"
start_taud "$T" {config}
i=0
# The plant's periods in the trace (its header line aside), until the scenario ran or taud ended by itself.
while [ "$(($(wc -l <"$T/trace.csv" 2>/dev/null || echo 1) - 1))" -lt {TAUD_WALL_PERIODS} ] && kill -0 $TD 2>/dev/null; do
    i=$((i + 1)); if [ "$i" -ge {wall_polls} ]; then echo "{name}: timed out"; break; fi; sleep 0.5
done
kill -TERM $TD 2>/dev/null; wait $TD; rc=$?
stop_dump; stop_sim; tail -n 4 "$T/taud.log"; grep "event=steps" "$T/simdev.log" | tail -n 1; end $rc

"#,
            wall_polls = TAUD_WALL_TIMEOUT_S * 2,
        );
    }
    s.push_str("exit 0\n");
    s
}

/// The script with only the tests named in `only` (`None`: all); the set-up before the first test stays.
fn select(script: &str, only: Option<&[String]>) -> String {
    let Some(only) = only else { return script.to_owned() };
    let mut blocks = script.split("\nbegin ");
    let mut out = blocks.next().unwrap_or_default().to_owned();
    for b in blocks {
        let name = b.split_whitespace().next().unwrap_or_default();
        if only.iter().any(|n| n == name) {
            out.push_str("\nbegin ");
            out.push_str(b.strip_suffix("exit 0\n").unwrap_or(b));
        }
    }
    out.push_str("exit 0\n");
    out
}

/// The daemon's configuration in the guest, relative to the workspace root (written by [`write_taud_config`]).
const TAUD_CONFIG: &str = "target/hil-config/taud-classic.toml";

/// `config/can-classic.toml` for the guest: `vcan0`, the guest period with gains designed for it (`tau design`;
/// the gain file's hash covers the period), armed by itself, degraded real time allowed, the guest's drive
/// watchdog.
fn write_taud_config(root: &Path) -> Result<PathBuf> {
    let path = root.join(TAUD_CONFIG);
    let gains = path.with_file_name("gains.json");
    let period = format!("period_s = {TAUD_GUEST_PERIOD_S} ");
    let text = guest_can_config(
        root,
        "config/can-classic.toml",
        &[
            ("period_s = 0.001 ", period.clone()),
            ("period_s = 0.001 ", period),
            ("gain_file = \"gains.json\"", format!("gain_file = {:?}", gains.display().to_string())),
        ],
    )?;
    write_file(&path, &text)?;
    // The gains for the guest period (the gain file's hash covers the period): `tau design`, well under a second.
    let o = Command::new(tau_binary(root))
        .args(["design", "--config"])
        .arg(&path)
        .arg("--out")
        .arg(&gains)
        .output()
        .context("running tau design")?;
    if !o.status.success() {
        bail!("tau design for the guest period failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    Ok(path)
}

/// `source` (a CAN configuration, relative to the root) with the edits every guest copy needs (`vcan0`, degraded
/// real time allowed, armed by itself, the guest's drive watchdog) and then `edits`, each `(text, replacement)`
/// replacing its first match.
fn guest_can_config(root: &Path, source: &str, edits: &[(&str, String)]) -> Result<String> {
    let mut text = std::fs::read_to_string(root.join(source)).with_context(|| source.to_owned())?;
    let common = [
        ("interface = \"can0\"", "interface = \"vcan0\"".to_owned()),
        ("\nrequired = true ", "\nrequired = false ".to_owned()),
        ("\nauto_arm = false ", "\nauto_arm = true ".to_owned()),
        ("drive_watchdog_s = 0.02 ", format!("drive_watchdog_s = {GUEST_WATCHDOG_S} ")),
    ];
    for (from, to) in common.iter().chain(edits) {
        if !text.contains(from) {
            bail!("{source}: `{from}` not found for the guest's copy");
        }
        text = text.replacen(from, to, 1);
    }
    Ok(text)
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::create_dir_all(path.parent().unwrap_or(Path::new(".")))?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// `taud-wall`'s configuration (classic plan), relative to the workspace root (written by
/// [`write_taud_wall_config`]); also that of the `taud` fault, watchdog and flood tests.
const TAUD_WALL_CONFIG: &str = "target/hil-config/taud-wall.toml";
/// `taud-wall-fd`'s configuration (the FD plan).
const TAUD_WALL_FD_CONFIG: &str = "target/hil-config/taud-wall-fd.toml";

/// `source` (`config/can-classic.toml` or `config/can-fd.toml`) for `taud-wall` at `dest`: the guest's edits, the
/// shipped period (1 ms) and gains (`config/gains.json`), and the walls of [`WALL_SCENARIO`] as `[[wall]]` tables
/// (the CAN device has no scenario: its hand is in the simulated drives).
fn write_taud_wall_config(root: &Path, source: &str, dest: &str) -> Result<PathBuf> {
    let gains = root.join("config/gains.json");
    let mut text = guest_can_config(
        root,
        source,
        &[("gain_file = \"gains.json\"", format!("gain_file = {:?}", gains.display().to_string()))],
    )?;
    text.push_str(&scenario_walls(root)?);
    let path = root.join(dest);
    write_file(&path, &text)?;
    Ok(path)
}

/// The `[[wall]]` tables of [`WALL_SCENARIO`], as the daemon's configuration spells them.
fn scenario_walls(root: &Path) -> Result<String> {
    let path = root.join(WALL_SCENARIO);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: toml::Table = text.parse().with_context(|| format!("{}: not TOML", path.display()))?;
    let walls = v.get("wall").and_then(|w| w.as_array()).filter(|w| !w.is_empty());
    let Some(walls) = walls else { bail!("{}: no [[wall]] table: taud-wall needs a wall", path.display()) };
    let mut out = format!("\n# The walls of {WALL_SCENARIO} (written by cargo xtask hil).\n");
    for (i, w) in walls.iter().enumerate() {
        let (Some(p), Some(n)) = (w.get("point_offset_m"), w.get("normal")) else {
            bail!("{}: [[wall]] {}: needs point_offset_m and normal", path.display(), i + 1);
        };
        let _ = write!(out, "[[wall]]\npoint_offset_m = {p}\nnormal = {n}\n");
    }
    Ok(out)
}

/// The co-simulation of [`WALL_SCENARIO`] on the host (`tau cosim`, every realism on): its time and penetration
/// columns.
fn run_cosim(root: &Path, out: &Path) -> Result<Vec<(f64, f64)>, String> {
    let o = Command::new(tau_binary(root))
        .arg("cosim")
        .arg(root.join(WALL_SCENARIO))
        .arg("--out")
        .arg(out)
        .output()
        .map_err(|e| format!("running tau cosim: {e}"))?;
    if !o.status.success() {
        return Err(format!("tau cosim {WALL_SCENARIO} failed: {}", String::from_utf8_lossy(&o.stderr)));
    }
    let name = Path::new(WALL_SCENARIO).file_stem().and_then(|s| s.to_str()).unwrap_or("wall-push-10n");
    penetration_series(&read(&out.join(format!("{name}.csv")))?)
}

/// `(t_s, penetration_m)` from a CSV with those two columns among others (the co-simulation's, `tau-simdev
/// --trace`'s).
fn penetration_series(csv: &str) -> Result<Vec<(f64, f64)>, String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().ok_or("an empty CSV")?.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).ok_or(format!("no `{name}` column in the CSV"));
    let (t, p) = (col("t_s")?, col("penetration_m")?);
    lines
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<&str> = l.split(',').collect();
            let num =
                |c: usize| f.get(c).and_then(|x| x.parse::<f64>().ok()).ok_or(format!("CSV line {}: `{l}`", i + 2));
            Ok((num(t)?, num(p)?))
        })
        .collect()
}

/// The largest and the mean |difference| (m) of two penetration series over their common samples from `from_s`
/// on (matched by time to the nearest period of `period_s`), and how many were compared.
fn penetration_difference(a: &[(f64, f64)], b: &[(f64, f64)], from_s: f64, period_s: f64) -> (f64, f64, usize) {
    let key = |t: f64| (t / period_s).round() as i64;
    let by_time: std::collections::HashMap<i64, f64> = b.iter().map(|&(t, p)| (key(t), p)).collect();
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0);
    for &(t, p) in a.iter().filter(|(t, _)| *t >= from_s - 1e-9) {
        if let Some(q) = by_time.get(&key(t)) {
            let d = (p - q).abs();
            max = max.max(d);
            sum += d;
            n += 1;
        }
    }
    (max, if n > 0 { sum / n as f64 } else { f64::INFINITY }, n)
}

/// `taud`'s `--summary-json` of a test and its mode transitions `(cycle, mode)`; an error names the log's tail.
fn taud_summary(dir: &Path) -> Result<(serde_json::Value, Vec<(u64, String)>), String> {
    let log = read(&dir.join("taud.log")).unwrap_or_default();
    let tail = log.lines().rev().take(4).collect::<Vec<_>>().join(" | ");
    let text = read(&dir.join("summary.json")).map_err(|e| format!("{e}; taud.log: {tail}"))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("summary.json: {e}"))?;
    let transitions = v["transitions"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|t| Some((t[0].as_u64()?, t[1].as_str()?.to_owned())))
        .collect();
    Ok((v, transitions))
}

/// The largest |torque| per joint (N·m) over every torque frame of the log, and how many frames there were.
fn bus_torque_max(log: &Log, plan: &Plan) -> ([f64; 6], usize) {
    let (mut max, mut n) = ([0.0f64; 6], 0);
    for f in &log.frames {
        if let Ok(Message::Torque(fields)) = plan.decode(f.id, f.extended, f.fd, &f.data) {
            let mut nm = [0.0; 6];
            torques_of(plan, &fields, &mut nm);
            n += 1;
            for (m, x) in max.iter_mut().zip(nm) {
                *m = m.max(x.abs());
            }
        }
    }
    (max, n)
}

/// For every SYNC answered in the log: the time (s) from the SYNC to its first encoder frame (the one carrying
/// its counter), in log order. A SYNC not answered before the next one counts as not answered.
fn answer_latencies_s(log: &Log, plan: &Plan) -> (Vec<f64>, usize) {
    let (mut out, mut unanswered) = (Vec::new(), 0);
    let mut pending: Option<(f64, u8)> = None;
    for f in &log.frames {
        match plan.decode(f.id, f.extended, f.fd, &f.data) {
            Ok(Message::Sync { counter }) => {
                unanswered += usize::from(pending.is_some());
                pending = Some((f.t_s, counter));
            }
            Ok(Message::Encoder(e)) if e.frame == 0 => {
                let mask = u8::try_from((1u16 << e.counter_bits) - 1).unwrap_or(u8::MAX);
                if let Some((t, c)) = pending
                    && c & mask == e.counter
                {
                    out.push(f.t_s - t);
                    pending = None;
                }
            }
            _ => {}
        }
    }
    (out, unanswered)
}

/// The `q` quantile of `v` (sorted in place; 0 when empty).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1] }
}

/// `taud` (shipped gains, the real cycle, time dilation) over vcan against the drives with the scenario's hand:
/// Contact reached, the true penetration within [`WALL_PENETRATION_MAX_M`] / [`WALL_PENETRATION_MEAN_M`] of the
/// co-simulation over the contact phase, every torque on the bus within the limits, SIGTERM → exit 0 with the
/// device disabled, zero torques the last on the bus.
fn check_taud_wall(dir: &Path, config: &Path, cosim: &[(f64, f64)]) -> Result<String, String> {
    let log = read(&dir.join("taud.log")).unwrap_or_default();
    let tail = || log.lines().rev().take(4).collect::<Vec<_>>().join(" | ");
    let rc = exit_code(dir)?;
    let (v, transitions) = taud_summary(dir)?;
    let settings = tau_config::can::load_can(config).map_err(|e| e.to_string())?;
    let period_s = settings.plan.spec().period_s;
    let dump = Log::parse(&read(&dir.join("candump.log"))?);
    let (mut latencies, unanswered) = answer_latencies_s(&dump, &settings.plan);
    let answers = format!(
        "{} answers, p50 {:.1} / p99 {:.1} / max {:.1} ms after their SYNC ({unanswered} SYNCs unanswered before the \
         next) against a {} ms dilated period",
        latencies.len(),
        quantile(&mut latencies, 0.5) * 1e3,
        quantile(&mut latencies, 0.99) * 1e3,
        quantile(&mut latencies, 1.0) * 1e3,
        f64::from(TAUD_WALL_DILATION) * period_s * 1e3
    );
    let modes: Vec<&str> = transitions.iter().map(|(_, m)| m.as_str()).collect();
    let contact_at = transitions.iter().find(|(_, m)| m == "contact").map(|(c, _)| *c);
    let Some(contact_at) = contact_at else { return Err(format!("no Contact: transitions {modes:?}")) };
    if let Some(f) = modes.iter().find(|m| m.starts_with("fault")) {
        return Err(format!("taud faulted: {f} (transitions {modes:?}); {answers}; taud.log: {}", tail()));
    }
    if rc != 0 || v["mode"] != "safe-stop" || v["device_enabled"] != false {
        return Err(format!("after SIGTERM: exit {rc}, mode {}, device enabled {}", v["mode"], v["device_enabled"]));
    }
    let trace = penetration_series(&read(&dir.join("trace.csv"))?)?;
    let periods = trace.len();
    if periods < TAUD_WALL_PERIODS as usize {
        return Err(format!("only {periods} plant periods of {TAUD_WALL_PERIODS} in the trace; taud.log: {}", tail()));
    }
    let end_s = cosim.last().map_or(0.0, |x| x.0).min(trace.last().map_or(0.0, |x| x.0));
    let compared: Vec<(f64, f64)> = trace.iter().copied().filter(|(t, _)| *t <= end_s + 1e-9).collect();
    let (max_m, mean_m, n) = penetration_difference(&compared, cosim, WALL_COMPARE_FROM_S, period_s);
    let expected = ((end_s - WALL_COMPARE_FROM_S) / period_s).round() as usize;
    if n + 2 < expected {
        return Err(format!("only {n} samples compared with the co-simulation, {expected} expected"));
    }
    let peak = |s: &[(f64, f64)]| s.iter().filter(|x| x.0 <= end_s + 1e-9).map(|x| x.1).fold(f64::MIN, f64::max);
    let summary = format!(
        "Contact at cycle {contact_at}; penetration vs co-simulation over {WALL_COMPARE_FROM_S}..{end_s} s: max {:.1} µm, \
         mean {:.1} µm (bounds {:.0} / {:.0} µm); peak {:.1} µm vs {:.1} µm",
        max_m * 1e6,
        mean_m * 1e6,
        WALL_PENETRATION_MAX_M * 1e6,
        WALL_PENETRATION_MEAN_M * 1e6,
        peak(&trace) * 1e6,
        peak(cosim) * 1e6
    );
    if max_m > WALL_PENETRATION_MAX_M || mean_m > WALL_PENETRATION_MEAN_M {
        return Err(summary);
    }
    let limits = tau_config::Config::load(config).map_err(|e| e.to_string())?.torque_nm_max;
    let (wire_max, torque_sets) = bus_torque_max(&dump, &settings.plan);
    if wire_max.iter().zip(&limits).any(|(m, l)| m > l) {
        return Err(format!("torques on the bus {wire_max:?} N·m above the limits {limits:?}"));
    }
    let last = last_torque_set(&dump, &settings.plan).ok_or("no torque frames on the bus")?;
    if last.iter().any(|t| *t != 0.0) {
        return Err(format!("the last torques on the bus are {last:?} N·m, not zero"));
    }

    let steps = read(&dir.join("simdev.log"))?.lines().rev().find(|l| l.contains("event=steps")).map(str::to_owned);
    Ok(format!(
        "{summary}; {torque_sets} torque frames, largest {:.3} N·m (limits {:.2}..{:.2}), zero last; SIGTERM → exit 0; \
         {} cycles, {} overruns, time dilation {TAUD_WALL_DILATION}; {answers}; drives: {}",
        wire_max.iter().fold(0.0f64, |a, b| a.max(*b)),
        limits.iter().fold(f64::INFINITY, |a, b| a.min(*b)),
        limits.iter().fold(0.0f64, |a, b| a.max(*b)),
        v["cycles"],
        v["overruns"],
        steps.as_deref().and_then(|l| l.split_once("event=steps ")).map_or("?", |x| x.1)
    ))
}

fn tau_binary(root: &Path) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target"));
    let target = if target.is_absolute() { target } else { root.join(target) };
    target.join("release/tau")
}

/// `taud` itself over vcan with the drives silent from the first SYNC: Fault (stale encoder) within
/// `safety.stale_cycles_max` + 1 cycles; on the bus only zero torques (sent while enabled before the fault), then
/// none, and the SYNCs going on.
fn check_taud_stale(dir: &Path, settings: &CanSettings) -> Result<String, String> {
    let (v, transitions) = taud_summary(dir)?;
    let Some((cycle, mode)) = transitions.iter().find(|(_, m)| m.starts_with("fault")) else {
        return Err(format!("taud never faulted with the drives silent: {transitions:?}"));
    };
    let bound = STALE_CYCLES_MAX + 1;
    if !mode.contains("stale") || *cycle > bound {
        return Err(format!("`{mode}` at cycle {cycle}; expected a stale-encoder fault by cycle {bound}"));
    }
    let dump = Log::parse(&read(&dir.join("candump.log"))?);
    let plan = &settings.plan;
    let mut torque_frames = 0;
    for f in &dump.frames {
        if let Ok(Message::Torque(fields)) = plan.decode(f.id, f.extended, f.fd, &f.data) {
            torque_frames += 1;
            let mut t = [0.0; 6];
            torques_of(plan, &fields, &mut t);
            if t.iter().any(|x| *x != 0.0) {
                return Err(format!("a torque frame with {t:?} N·m on the bus"));
            }
        }
    }
    let syncs = torques_after_fault(&dump, plan)?;
    Ok(format!(
        "{mode} at cycle {cycle} (bound {bound}); {torque_frames} torque frames on the bus, all zero, then {syncs} \
         SYNCs and none; {} cycles in {TAUD_RUN_S} s at a {} ms period, {} overruns",
        v["cycles"],
        TAUD_GUEST_PERIOD_S * 1e3,
        v["overruns"],
    ))
}

/// One test's verdict: what was measured, or why it failed.
struct TestResult {
    name: String,
    outcome: Result<String, String>,
}

fn check_all(dir: &Path, classic: &CanSettings, fd: &CanSettings, taud_config: &Path) -> Vec<TestResult> {
    let mut out = Vec::new();
    let taud_settings = match tau_config::can::load_can(taud_config) {
        Ok(s) => s,
        Err(e) => return vec![TestResult { name: "taud-config".into(), outcome: Err(e.to_string()) }],
    };
    let mut add = |name: &str, r: Result<String, String>| out.push(TestResult { name: name.to_owned(), outcome: r });
    for name in ["conformance-classic", "conformance-fd"] {
        add(name, check_conformance(&dir.join(name)));
    }
    add("loop-classic", check_loop(&dir.join("loop-classic"), classic));
    add("loop-fd", check_loop(&dir.join("loop-fd"), fd));
    for t in &FAULTS {
        add(t.name, check_fault(&dir.join(t.name), t, if t.taud { &taud_settings } else { classic }));
    }
    add("watchdog", check_watchdog(&dir.join("watchdog"), classic));
    add("random-flood", check_random_flood(&dir.join("random-flood"), taud_config));
    out
}

#[allow(clippy::print_stdout, reason = "the table is this command's output")]
fn report(results: &[TestResult], elapsed: Duration, dir: &Path) {
    let passed = results.iter().filter(|r| r.outcome.is_ok()).count();
    println!("hil: {passed}/{} passed in {:.0} s (logs in {})", results.len(), elapsed.as_secs_f64(), dir.display());
    for r in results {
        match &r.outcome {
            Ok(m) => println!("  ok    {:<20} {m}", r.name),
            Err(e) => println!("  FAIL  {:<20} {e}", r.name),
        }
    }
}

fn read(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

fn exit_code(dir: &Path) -> Result<i32, String> {
    read(&dir.join("exit"))?.trim().parse().map_err(|e| format!("{}/exit: {e}", dir.display()))
}

fn check_conformance(dir: &Path) -> Result<String, String> {
    let log = read(&dir.join("driver.log"))?;
    let checks = log.lines().filter(|l| l.starts_with("conformance: ")).count();
    match exit_code(dir)? {
        0 if log.contains("conformance OK") => Ok(format!("{checks} checks passed over vcan0")),
        rc => Err(format!("exit {rc}: {}", log.lines().rev().take(4).collect::<Vec<_>>().join(" | "))),
    }
}

/// The driver's `key=value` report.
fn report_value<'a>(report: &'a str, key: &str) -> Option<&'a str> {
    report.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
}

fn check_loop(dir: &Path, settings: &CanSettings) -> Result<String, String> {
    let report = read(&dir.join("report.txt"))?;
    if report_value(&report, "mode") != Some("running") {
        return Err(format!("the clean run faulted: {}", report_value(&report, "fault_cause").unwrap_or("?")));
    }
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let load = bus_load_from_log(&log, &settings.plan)?;
    let computed = settings.plan.bus_load();
    if load.frames_per_cycle_mode != computed.frames_per_cycle() {
        return Err(format!(
            "{} frames per cycle on the bus, the plan has {}",
            load.frames_per_cycle_mode,
            computed.frames_per_cycle()
        ));
    }
    if (load.worst_case_cycle_s - computed.cycle_time_s).abs() > 1e-9 {
        return Err(format!(
            "worst-case {:.1} µs per cycle from the log, the plan computed {:.1} µs",
            load.worst_case_cycle_s * 1e6,
            computed.cycle_time_s * 1e6
        ));
    }
    Ok(format!(
        "{} cycles logged, {} frames/cycle ({} of {} cycles), worst case {:.1} µs/cycle = {:.1} % (budget {:.0} %), \
         logged rate {:.0} cycles/s",
        load.cycles,
        load.frames_per_cycle_mode,
        load.cycles_at_mode,
        load.cycles,
        load.worst_case_cycle_s * 1e6,
        computed.fraction() * 100.0,
        settings.bus_load_budget * 100.0,
        load.cycles_per_s
    ))
}

/// What a fault run ended in: (mode, cause, first fault cycle), from `tau-hil-driver`'s report or `taud`'s
/// summary (its first fault transition; "running" without one).
fn fault_outcome(dir: &Path, taud: bool) -> Result<(String, String, u64), String> {
    if !taud {
        let report = read(&dir.join("report.txt"))?;
        let value = |k: &str| report_value(&report, k).unwrap_or("?").to_owned();
        let cycle = report_value(&report, "fault_cycle").and_then(|v| v.parse().ok()).unwrap_or(0);
        return Ok((value("mode"), value("fault_cause"), cycle));
    }
    let rc = exit_code(dir)?;
    if rc != 0 {
        return Err(format!("taud exited with {rc}"));
    }
    let (_, transitions) = taud_summary(dir)?;
    Ok(match transitions.iter().find(|(_, m)| m.starts_with("fault")) {
        Some((c, m)) => {
            let cause = m.strip_prefix("fault (").and_then(|x| x.strip_suffix(')')).unwrap_or(m);
            ("fault".into(), cause.to_owned(), *c)
        }
        None => ("running".into(), "-".into(), 0),
    })
}

fn check_fault(dir: &Path, test: &FaultTest, settings: &CanSettings) -> Result<String, String> {
    let (mode, cause, fault_cycle) = fault_outcome(dir, test.taud)?;
    let (mode, cause, expect, fault, start) = (mode.as_str(), cause.as_str(), test.expect, test.spec(), test.start());
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let plan = &settings.plan;
    match expect {
        Expect::Holds => {
            if mode != "running" {
                return Err(format!("{fault}: the loop faulted ({cause}) at cycle {fault_cycle}"));
            }
            if test.kind == "stuck" {
                let (inside, outside) = frozen_runs(&log, plan);
                if !(45..=50).contains(&inside) || outside > 10 {
                    return Err(format!(
                        "{fault}: the longest run of frozen encoder counts is {inside} answers, the next {outside} \
                         (expected 45..=50 for the 50-cycle fault and ≤ 10 otherwise: the drifting device moves)"
                    ));
                }
                return Ok(format!(
                    "{fault}: counts frozen for {inside} answers while the counter advanced (next longest run {outside}); \
                     loop holds (no detector sees a frozen encoder, by design of the loop's checks)"
                ));
            }
            let junk = log.frames.iter().filter(|f| f.id == u32::from(tau_simdev_flood_id())).count();
            if junk < 1000 {
                return Err(format!("{fault}: only {junk} flood frames in the log"));
            }
            Ok(format!("{fault}: {junk} junk frames on the bus, loop holds{}", if test.taud { " (taud)" } else { "" }))
        }
        Expect::Fault(word) => {
            if mode != "fault" || !cause.contains(word) {
                return Err(format!("{fault}: expected a fault ({word}), got mode {mode}, cause {cause}"));
            }
            // The last answer before the fault window is read in cycle `start`; the stale detector fires
            // `stale_cycles_max` + 1 cycles later; a jumped sample is read in the cycle after its SYNC.
            let latest = match word {
                "stale" => start + STALE_CYCLES_MAX + 1,
                _ => start + 1,
            };
            if fault_cycle < start || fault_cycle > latest {
                return Err(format!("{fault}: fault at cycle {fault_cycle}, expected in {start}..={latest}"));
            }
            let after = torques_after_fault(&log, plan)?;
            Ok(format!(
                "{fault}: {} Fault ({cause}) at cycle {fault_cycle} (bound {latest}); then zero torques, {after} SYNCs \
                 without torque frames",
                if test.taud { "taud:" } else { "driver:" }
            ))
        }
    }
}

fn tau_simdev_flood_id() -> u16 {
    0x7FF
}

fn check_watchdog(dir: &Path, settings: &CanSettings) -> Result<String, String> {
    let sim = read(&dir.join("simdev.log"))?;
    let trips: Vec<&str> = sim.lines().filter(|l| l.contains("event=watchdog ")).collect();
    let line = *trips.last().ok_or("the drives never tripped their watchdog")?;
    if trips.len() > 1 {
        return Err(format!("{} watchdog trips: it also tripped while taud ran ({})", trips.len(), trips[0]));
    }
    let field = |key: &str| -> Option<f64> {
        line.split_whitespace().find_map(|w| w.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
    };
    let since_ms = field("since_torque_ms").ok_or("no since_torque_ms")?;
    let held = field("held_nm_max").ok_or("no held_nm_max")?;
    let limit_ms = (GUEST_WATCHDOG_S + WATCHDOG_SLACK_S) * 1e3;
    if held <= 0.0 {
        return Err(format!("the drives held no torque when the watchdog tripped ({line})"));
    }
    if since_ms > limit_ms {
        return Err(format!("tripped {since_ms:.1} ms after the last torque frame, limit {limit_ms:.1} ms"));
    }
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let last = last_torque_set(&log, &settings.plan).ok_or("no torque frames in the log")?;
    if last.iter().all(|t| *t == 0.0) {
        return Err("the killed daemon's last torques were zero: nothing to test".into());
    }
    Ok(format!(
        "taud SIGKILLed with {held:.3} N·m on (last torques on the bus non-zero); the drives zeroed it \
         {since_ms:.1} ms after the last torque frame (guest watchdog {:.0} ms + {:.0} ms slack)",
        GUEST_WATCHDOG_S * 1e3,
        WATCHDOG_SLACK_S * 1e3
    ))
}

/// `taud` over vcan while `cangen` floods the bus: it holds Free (no fault, no other mode until the SIGTERM at the
/// end, exit 0), every torque on the bus within the limits, the random frames in the log.
fn check_random_flood(dir: &Path, config: &Path) -> Result<String, String> {
    let rc = exit_code(dir)?;
    let (v, transitions) = taud_summary(dir)?;
    let modes: Vec<&str> = transitions.iter().map(|(_, m)| m.as_str()).collect();
    if modes != ["init", "ready", "free", "safe-stop"] || rc != 0 {
        return Err(format!("the loop did not hold Free through the flood: transitions {modes:?}, exit {rc}"));
    }
    let settings = tau_config::can::load_can(config).map_err(|e| e.to_string())?;
    let limits = tau_config::Config::load(config).map_err(|e| e.to_string())?.torque_nm_max;
    let log = Log::parse(&read(&dir.join("candump.log"))?);
    let foreign = log.frames.iter().filter(|f| f.extended || f.fd).count();
    if foreign < RANDOM_FLOOD_LOGGED_MIN {
        return Err(format!("only {foreign} random frames in the log (at least {RANDOM_FLOOD_LOGGED_MIN})"));
    }
    let (wire_max, torque_frames) = bus_torque_max(&log, &settings.plan);
    if wire_max.iter().zip(&limits).any(|(m, l)| m > l) {
        return Err(format!("torques on the bus {wire_max:?} N·m above the limits {limits:?}"));
    }
    let counters = read(&dir.join("taud.log"))?
        .lines()
        .rev()
        .find_map(|l| l.split_once("CAN device counters: ").map(|x| x.1.to_owned()))
        .unwrap_or_default();
    Ok(format!(
        "{foreign} random frames; taud held Free for {} cycles (time dilation {TAUD_WALL_DILATION}), {} overruns; \
         {torque_frames} torque frames, largest {:.3} N·m; {counters}",
        v["cycles"],
        v["overruns"],
        wire_max.iter().fold(0.0f64, |a, b| a.max(*b))
    ))
}

/// One frame of a `candump -L` log.
#[derive(Clone, Debug, PartialEq)]
struct Logged {
    t_s: f64,
    id: u32,
    extended: bool,
    fd: bool,
    data: Vec<u8>,
}

/// A parsed `candump -L` log (error frames and unparsable lines skipped).
struct Log {
    frames: Vec<Logged>,
}

impl Log {
    fn parse(text: &str) -> Log {
        Log { frames: text.lines().filter_map(parse_candump_line).collect() }
    }
}

/// `(1797175470.832850) vcan0 123#0102` or `… 123##5AABB` (FD: flags nibble, then data).
fn parse_candump_line(line: &str) -> Option<Logged> {
    let mut words = line.split_whitespace();
    let t_s = words.next()?.trim_start_matches('(').trim_end_matches(')').parse().ok()?;
    let _iface = words.next()?;
    let frame = words.next()?;
    let (id, fd, data) = if let Some((id, rest)) = frame.split_once("##") {
        (id, true, rest.get(1..)?)
    } else {
        let (id, data) = frame.split_once('#')?;
        (id, false, data)
    };
    let extended = id.len() == 8;
    let id = u32::from_str_radix(id, 16).ok()?;
    if id & 0x2000_0000 != 0 || data.starts_with('R') {
        return None; // error or remote frame
    }
    let data =
        (0..data.len() / 2).map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16)).collect::<Result<_, _>>().ok()?;
    Some(Logged { t_s, id: id & 0x1FFF_FFFF, extended, fd, data })
}

/// What the log says about the bus load.
struct LoggedLoad {
    cycles: usize,
    frames_per_cycle_mode: usize,
    cycles_at_mode: usize,
    worst_case_cycle_s: f64,
    cycles_per_s: f64,
}

/// Groups the plan's frames into cycles (each starting at a SYNC) and evaluates the most common cycle with the
/// plan's worst-case frame times.
fn bus_load_from_log(log: &Log, plan: &Plan) -> Result<LoggedLoad, String> {
    let mut cycles: Vec<Vec<&Logged>> = Vec::new();
    for f in &log.frames {
        match plan.decode(f.id, f.extended, f.fd, &f.data) {
            Ok(Message::Sync { .. }) => cycles.push(vec![f]),
            Ok(_) => {
                if let Some(c) = cycles.last_mut() {
                    c.push(f);
                }
            }
            Err(_) => {}
        }
    }
    // The SYNC starts the drives' answer; the daemon's torque frames of the next cycle precede the next SYNC, so a
    // cycle in the log is SYNC, encoder answers, next torques: the same frames as the plan's cycle.
    let full: Vec<&Vec<&Logged>> = cycles.iter().skip(1).collect();
    if full.len() < 10 {
        return Err(format!("only {} cycles in the log", full.len()));
    }
    let mut counts = std::collections::BTreeMap::new();
    for c in &full {
        *counts.entry(c.len()).or_insert(0usize) += 1;
    }
    let (&mode, &at_mode) = counts.iter().max_by_key(|(_, n)| **n).ok_or("no cycles")?;
    let typical = full.iter().find(|c| c.len() == mode).ok_or("no cycle")?;
    let worst: f64 = typical.iter().map(|f| plan.frame_time_s(f.data.len() as u8, f.fd)).sum();
    let span_s = full.last().and_then(|c| c.first()).map(|l| l.t_s).unwrap_or(0.0)
        - full.first().and_then(|c| c.first()).map(|l| l.t_s).unwrap_or(0.0);
    Ok(LoggedLoad {
        cycles: full.len(),
        frames_per_cycle_mode: mode,
        cycles_at_mode: at_mode,
        worst_case_cycle_s: worst,
        cycles_per_s: if span_s > 0.0 { (full.len() - 1) as f64 / span_s } else { 0.0 },
    })
}

/// Writes the torques (N·m) a torque frame carries into their joints' slots.
fn torques_of(plan: &Plan, fields: &tau_protocol::Fields, out: &mut [f64; 6]) {
    for (j, (slot, axis)) in out.iter_mut().zip(plan.axes()).enumerate() {
        if fields.axis_mask & (1 << j) != 0 {
            *slot = axis.units_to_nm(fields.raw[j]);
        }
    }
}

/// The torques of the last torque frame set on the bus.
fn last_torque_set(log: &Log, plan: &Plan) -> Option<[f64; 6]> {
    let mut last = None;
    let mut t = [0.0; 6];
    for f in &log.frames {
        if let Ok(Message::Torque(fields)) = plan.decode(f.id, f.extended, f.fd, &f.data) {
            torques_of(plan, &fields, &mut t);
            last = Some(t);
        }
    }
    last
}

/// After a fault: the last torque frames on the bus are zero, none follow them, and SYNCs go on. Returns the
/// SYNCs after the last torque frame.
fn torques_after_fault(log: &Log, plan: &Plan) -> Result<usize, String> {
    let last = last_torque_set(log, plan).ok_or("no torque frames in the log")?;
    if last.iter().any(|t| *t != 0.0) {
        return Err(format!("the last torques on the bus are {last:?}, not zero"));
    }
    let last_torque_index = log
        .frames
        .iter()
        .rposition(|f| matches!(plan.decode(f.id, f.extended, f.fd, &f.data), Ok(Message::Torque(_))))
        .unwrap_or(0);
    let syncs = log.frames[last_torque_index..]
        .iter()
        .filter(|f| matches!(plan.decode(f.id, f.extended, f.fd, &f.data), Ok(Message::Sync { .. })))
        .count();
    // candump in the emulated guest drops frames when the loop runs unthrottled after a fault, so only the order
    // is checked strictly: zero torques last, then SYNCs (the loop went on), no torque frame after them.
    if syncs < AFTER_FAULT_SYNCS_MIN {
        return Err(format!("only {syncs} SYNCs after the zero torques: the loop did not go on"));
    }
    Ok(syncs)
}

/// The two longest runs of encoder answers (frame 1) whose counts equal the previous answer's while the counter
/// advanced. Runs, not cycle numbers: candump in the slow guest drops frames, so positions in the log shift.
fn frozen_runs(log: &Log, plan: &Plan) -> (usize, usize) {
    let (mut longest, mut second, mut run) = (0, 0, 0);
    let mut previous: Option<(u8, [i64; 6])> = None;
    let mut close = |run: usize| {
        if run > longest {
            second = longest;
            longest = run;
        } else if run > second {
            second = run;
        }
    };
    for f in &log.frames {
        if let Ok(Message::Encoder(e)) = plan.decode(f.id, f.extended, f.fd, &f.data)
            && e.frame == 0
        {
            if previous.is_some_and(|(c, raw)| c != e.counter && raw == e.raw) {
                run += 1;
            } else {
                close(run);
                run = 0;
            }
            previous = Some((e.counter, e.raw));
        }
    }
    close(run);
    (longest, second)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn classic() -> CanSettings {
        tau_config::can::load_can(&workspace_root().join("config/can-classic.toml")).unwrap()
    }

    /// A synthetic log of `n` cycles as the kernel logs them: SYNC, two encoder answers, two torque frames.
    fn log_of(plan: &Plan, n: usize, torque_nm: f64) -> String {
        let mut s = String::new();
        let mut frames = [tau_protocol::Frame::empty(0, 0, false); 6];
        for i in 0..n {
            let c = i as u8;
            let t = i as f64 * 1e-3;
            let line = |s: &mut String, f: &tau_protocol::Frame, dt: f64| {
                let _ = writeln!(s, "({:.6}) vcan0 {f:?}", t + dt);
            };
            line(&mut s, &plan.sync_frame(c), 0.0);
            plan.encode_encoders(&[0.1 * i as f64; 6], c, &mut frames);
            line(&mut s, &frames[0], 1e-4);
            line(&mut s, &frames[1], 1e-4);
            plan.encode_torques(&[torque_nm; 6], c.wrapping_add(1), &mut frames);
            line(&mut s, &frames[0], 5e-4);
            line(&mut s, &frames[1], 5e-4);
        }
        s
    }

    #[test]
    fn candump_lines_parse_classic_fd_and_extended() {
        let l = parse_candump_line("(1797175470.832850) vcan0 123#0102").unwrap();
        assert_eq!((l.id, l.extended, l.fd, l.data.clone()), (0x123, false, false, vec![1, 2]));
        let l = parse_candump_line("(1.5) vcan0 1ABCDE00##5AABB").unwrap();
        assert_eq!((l.id, l.extended, l.fd, l.data), (0x1ABCDE00, true, true, vec![0xAA, 0xBB]));
        assert!(parse_candump_line("(1.5) vcan0 20000080#0000000000000000").is_none(), "error frame");
        assert!(parse_candump_line("(1.5) vcan0 123#R").is_none(), "remote frame");
        assert!(parse_candump_line("garbage").is_none());
    }

    #[test]
    fn the_bus_load_of_a_log_matches_the_plan_and_a_missing_frame_shows() {
        let s = classic();
        let log = Log::parse(&log_of(&s.plan, 50, 0.1));
        let load = bus_load_from_log(&log, &s.plan).unwrap();
        assert_eq!((load.frames_per_cycle_mode, load.cycles), (5, 49));
        assert!((load.worst_case_cycle_s - 585e-6).abs() < 1e-12);
        assert!((load.cycles_per_s - 1000.0).abs() < 1e-6);
        // Every torque frame 2 missing: 4 frames per cycle, not the plan's 5.
        let text: String =
            log_of(&s.plan, 50, 0.1).lines().filter(|l| !l.contains(" 202#")).map(|l| format!("{l}\n")).collect();
        assert_eq!(bus_load_from_log(&Log::parse(&text), &s.plan).unwrap().frames_per_cycle_mode, 4);
    }

    #[test]
    fn zero_torques_after_a_fault_are_found_and_nonzero_ones_fail() {
        let s = classic();
        let mut text = log_of(&s.plan, 50, 0.2);
        text.push_str(&log_of(&s.plan, 1, 0.0));
        for i in 0..150 {
            let _ = writeln!(text, "(9.{i:06}) vcan0 {:?}", s.plan.sync_frame(i as u8));
        }
        assert_eq!(torques_after_fault(&Log::parse(&text), &s.plan), Ok(150));
        let short: String = text.lines().take(50 * 5 + 5 + 10).map(|l| format!("{l}\n")).collect();
        assert!(torques_after_fault(&Log::parse(&short), &s.plan).unwrap_err().contains("did not go on"));
        let still_on = log_of(&s.plan, 50, 0.2);
        assert!(torques_after_fault(&Log::parse(&still_on), &s.plan).unwrap_err().contains("not zero"));
    }

    #[test]
    fn a_frozen_encoder_is_one_long_run() {
        let s = classic();
        let mut frames = [tau_protocol::Frame::empty(0, 0, false); 6];
        let mut text = String::new();
        for i in 0..200u32 {
            let q = if (100..150).contains(&i) { 0.1 } else { 1e-3 * f64::from(i) };
            s.plan.encode_encoders(&[q; 6], i as u8, &mut frames);
            let _ = writeln!(text, "(1.{i:06}) vcan0 {:?}", frames[0]);
        }
        assert_eq!(frozen_runs(&Log::parse(&text), &s.plan), (49, 0));
    }

    #[test]
    fn the_script_runs_every_test_with_the_host_binaries() {
        let script = script(&Binaries {
            simdev: "/w/t/tau-simdev".into(),
            driver: "/w/t/tau-hil-driver".into(),
            taud: "/w/t/taud".into(),
        });
        assert!(script.contains("SIMDEV=/w/t/tau-simdev\n"));
        // Every taud runs without IPC: the guest's /tmp (iceoryx2's root) is read-only when the repository is in /tmp.
        let tauds: Vec<&str> = script.lines().filter(|l| l.trim_start().starts_with("\"$TAUD\"")).collect();
        assert!(tauds.len() >= 2 && tauds.iter().all(|l| l.contains(" --no-ipc ")), "{tauds:?}");
        for t in &FAULTS {
            let (name, fault) = (t.name, t.spec());
            assert!(
                script.contains(&format!("begin {name}\n")) && script.contains(&format!("--fault {fault} ")),
                "{name}"
            );
            let block = script.split(&format!("begin {name}\n")).nth(1).and_then(|b| b.split("\nbegin ").next());
            let runner = if t.taud { "start_taud " } else { "drive_loop " };
            assert!(block.is_some_and(|b| b.contains(runner)), "{name} runs {runner}");
        }
        assert_eq!(FAULTS[0].spec(), "drop@50+10");
        assert_eq!(FAULTS[5].spec(), "stuck@300+50");
        for name in [
            "conformance-classic",
            "conformance-fd",
            "loop-classic",
            "loop-fd",
            "watchdog",
            "random-flood",
            "taud-stale",
            "taud-wall",
            "taud-wall-fd",
        ] {
            assert!(script.contains(&format!("begin {name}\n")), "{name}");
        }
        assert!(script.contains(&format!("--time-dilation {TAUD_WALL_DILATION} ")));
        assert!(script.contains(&format!("--scenario {WALL_SCENARIO} --trace ")));
        let only = select(&script, Some(&["taud-wall".to_owned()]));
        assert!(
            only.contains("begin taud-wall\n") && !only.contains("begin taud-stale\n") && only.ends_with("exit 0\n")
        );
    }

    #[test]
    fn the_wall_config_is_the_guests_with_the_scenarios_wall_and_the_shipped_gains() {
        let root = workspace_root();
        let walls = scenario_walls(&root).unwrap();
        assert!(walls.contains("[[wall]]\npoint_offset_m = [-0.01, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n"), "{walls}");
        let text = guest_can_config(&root, "config/can-fd.toml", &[]).unwrap();
        assert!(text.contains("interface = \"vcan0\"") && text.contains("\nauto_arm = true "));
        assert!(text.contains(&format!("drive_watchdog_s = {GUEST_WATCHDOG_S} ")));
        let e = guest_can_config(&root, "config/can-classic.toml", &[("no such line", String::new())])
            .unwrap_err()
            .to_string();
        assert!(e.contains("config/can-classic.toml: `no such line` not found"), "{e}");
        // The drives' watchdog must outlast the dilated period, or they would zero the torque between frames.
        assert!(GUEST_WATCHDOG_S > 2.0 * f64::from(TAUD_WALL_DILATION) * 1e-3);
    }

    #[test]
    fn penetration_series_compare_by_time_from_the_window_start() {
        let csv = "t_s,x,penetration_m\n0,9,1e-6\n0.001,9,2e-6\n0.002,9,4e-6\n";
        let a = penetration_series(csv).unwrap();
        assert_eq!(a, vec![(0.0, 1e-6), (0.001, 2e-6), (0.002, 4e-6)]);
        let b = vec![(0.0, 0.0), (0.001, 1e-6), (0.002, 1e-6), (0.003, 1.0)];
        let (max, mean, n) = penetration_difference(&a, &b, 0.001, 1e-3);
        assert_eq!(n, 2);
        assert!((max - 3e-6).abs() < 1e-12 && (mean - 2e-6).abs() < 1e-12, "{max} {mean}");
        assert!(penetration_series("t_s,x\n0,1\n").unwrap_err().contains("no `penetration_m` column"));
        assert!(penetration_series("t_s,penetration_m\n0,oops\n").unwrap_err().contains("CSV line 2"));
    }

    #[test]
    fn answer_latencies_pair_each_sync_with_its_counter() {
        let s = classic();
        // 50 cycles: answers 0.1 ms after their SYNC.
        let log = Log::parse(&log_of(&s.plan, 50, 0.1));
        let (mut lat, unanswered) = answer_latencies_s(&log, &s.plan);
        assert_eq!((lat.len(), unanswered), (50, 0));
        assert!((quantile(&mut lat, 1.0) - 1e-4).abs() < 1e-9);
        // Without the encoder frames of cycle 10 (counter 10): that SYNC is unanswered.
        let text: String = log_of(&s.plan, 50, 0.1)
            .lines()
            .enumerate()
            .filter(|(i, _)| !(i / 5 == 10 && (1..=2).contains(&(i % 5))))
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        let (lat, unanswered) = answer_latencies_s(&Log::parse(&text), &s.plan);
        assert_eq!((lat.len(), unanswered), (49, 1));
    }
}
