//! The HIL tests as data: each test's name and what runs it in the guest ([`Run`]), the fault tests' faults and
//! expected outcomes, the constants the guest's runs are made with, and the `TAU_HIL_ONLY` selection ([`select`]).
//!
//! Not here: the guest's shell (`guest/*.sh`, put together in `script`), the host's checks (`check_*`), the
//! configurations the tests run with (`config`).

use anyhow::{Result, bail};

use super::config::{TAUD_WALL_CONFIG, TAUD_WALL_FD_CONFIG};

/// The fault window of the driver's fault test starts at this SYNC.
pub(super) const FAULT_CYCLE: u64 = 300;
/// Cycles of the driver's fault run.
pub(super) const FAULT_RUN_CYCLES: u64 = 600;
/// The driver's stale-encoder tolerance in the fault runs (cycles).
pub(super) const STALE_CYCLES_MAX: u64 = 3;
/// The drives' watchdog in the guest (s): the emulated loop takes up to tens of milliseconds between torque
/// frames, so the shipped 20 ms would trip while it runs normally.
pub(super) const GUEST_WATCHDOG_S: f64 = 0.5;

/// The loop period of `taud` in `taud-stale` (s): 10 ms, the longest the daemon's loop supports, without time
/// dilation: the drives are silent from the first SYNC, so the outcome does not depend on the guest's speed.
pub(super) const TAUD_GUEST_PERIOD_S: f64 = 0.01;
/// How long `taud` runs in `taud-stale` (s of wall time).
pub(super) const TAUD_RUN_S: f64 = 3.0;

/// `taud --time-dilation` in `taud-wall`: the loop's wall-clock period is this many control periods (1 ms). The
/// drives in lockstep take one plant period per SYNC, measured in the guest at PLANT_STEP_MS (see
/// docs/can-protocol.md); the dilated period must hold one plant period plus the daemon's cycle with ≥ 2× margin.
pub(super) const TAUD_WALL_DILATION: u32 = 200;
/// The scenario `taud-wall` runs (its hand drives the simulated device, its walls the daemon's config).
pub(super) const WALL_SCENARIO: &str = "config/scenarios/wall-push-10n.toml";
/// Plant periods (1 ms each) `taud-wall` runs before SIGTERM: 1 s of the scenario (the 10 N push at 0.6 s and
/// 0.4 s of holding it; the co-simulation's steady window is 0.8..1.0 s), N × 1 s = 200 s of guest wall time.
pub(super) const TAUD_WALL_PERIODS: u32 = 1000;
/// The longest `taud-wall` may wait for them (s of guest wall time): twice the nominal.
pub(super) const TAUD_WALL_TIMEOUT_S: u32 = 400;

/// Random frames per `cangen` in `random-flood`, and the gap between them (ms): 50 frames/s each, 20 per dilated
/// cycle of the two together, well inside the device's per-cycle read bound (`frames_per_read_max`, 64), as
/// the real-time rate (one per 2 ms each) is at 1 kHz.
pub(super) const RANDOM_FLOOD_FRAMES: u32 = 1000;
/// See [`RANDOM_FLOOD_FRAMES`].
pub(super) const RANDOM_FLOOD_GAP_MS: u32 = 20;

/// The fault window of the `taud` fault tests starts at this SYNC (10 s of guest time at the dilated period: the
/// daemon armed and holding the drives at rest long before).
pub(super) const TAUD_FAULT_CYCLE: u64 = 50;
/// Simulated seconds of a `taud` fault run: the stale fault by cycle 54 and the SYNCs after it (at least
/// `AFTER_FAULT_SYNCS_MIN`, see `candump`) with margin; the flood's 100 cycles and 10 more.
pub(super) const TAUD_FAULT_RUN_S: f64 = 0.09;
/// See [`TAUD_FAULT_RUN_S`].
pub(super) const TAUD_FLOOD_RUN_S: f64 = 0.16;

/// One HIL test: its name (its results folder, `TAU_HIL_ONLY`'s word for it) and what runs it.
pub(super) struct HilTest {
    pub(super) name: &'static str,
    pub(super) run: Run,
}

/// Which CAN plan a test runs over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Bus {
    Classic,
    Fd,
}

impl Bus {
    /// The shipped CAN configuration of the plan, relative to the workspace root.
    pub(super) fn can_config(self) -> &'static str {
        match self {
            Bus::Classic => "config/can-classic.toml",
            Bus::Fd => "config/can-fd.toml",
        }
    }

    /// `taud-wall`'s configuration over the plan, relative to the workspace root (written by `config`).
    pub(super) fn wall_config(self) -> &'static str {
        match self {
            Bus::Classic => TAUD_WALL_CONFIG,
            Bus::Fd => TAUD_WALL_FD_CONFIG,
        }
    }
}

/// What runs a test in the guest (a `test_<kind>` function of `guest/tests.sh`), and so how the host checks it.
pub(super) enum Run {
    /// `tau-hil-driver conformance` against `tau-simdev`.
    Conformance(Bus),
    /// `tau-hil-driver run`, a clean hold loop.
    HoldLoop(Bus),
    /// A fault of the drives (see [`FaultTest`]).
    Fault(FaultTest),
    /// `taud` SIGKILLed with torque on.
    Watchdog,
    /// `cangen` floods the bus while `taud` runs.
    RandomFlood,
    /// `taud` at a 10 ms period, the drives silent from the first SYNC.
    TaudStale,
    /// `taud` against the drives with the wall scenario's hand.
    TaudWall(Bus),
}

/// One fault test: the drives' fault (`kind`, from the runner's fault cycle, for `cycles` SYNCs or to the end),
/// what the loop must do, and who drives the bus: `taud` with time dilation, or `tau-hil-driver` (the stuck
/// encoder, whose check needs a moving device: the driver drifts its hold, `taud` holds still).
pub(super) struct FaultTest {
    pub(super) kind: &'static str,
    pub(super) cycles: Option<u32>,
    pub(super) expect: Expect,
    pub(super) taud: bool,
}

impl FaultTest {
    /// The first SYNC of the fault window.
    pub(super) fn start(&self) -> u64 {
        if self.taud { TAUD_FAULT_CYCLE } else { FAULT_CYCLE }
    }

    /// `tau-simdev --fault`'s argument.
    pub(super) fn spec(&self) -> String {
        match self.cycles {
            Some(n) => format!("{}@{}+{n}", self.kind, self.start()),
            None => format!("{}@{}", self.kind, self.start()),
        }
    }

    /// Simulated seconds of a `taud` fault run.
    pub(super) fn taud_run_s(&self) -> f64 {
        if matches!(self.expect, Expect::Holds) { TAUD_FLOOD_RUN_S } else { TAUD_FAULT_RUN_S }
    }
}

/// What the loop must do under a fault.
#[derive(Clone, Copy, Debug)]
pub(super) enum Expect {
    /// Fault with a cause containing this word.
    Fault(&'static str),
    /// No fault.
    Holds,
}

const fn test(name: &'static str, run: Run) -> HilTest {
    HilTest { name, run }
}

/// A `taud` fault test.
const fn fault(name: &'static str, kind: &'static str, cycles: Option<u32>, expect: Expect) -> HilTest {
    test(name, Run::Fault(FaultTest { kind, cycles, expect, taud: true }))
}

/// Every test, in the order the guest runs them and the report lists them. The delay (600 ms) is three dilated
/// periods: every delayed answer arrives after the read it was for.
pub(super) const TESTS: [HilTest; 16] = [
    test("conformance-classic", Run::Conformance(Bus::Classic)),
    test("conformance-fd", Run::Conformance(Bus::Fd)),
    test("loop-classic", Run::HoldLoop(Bus::Classic)),
    test("loop-fd", Run::HoldLoop(Bus::Fd)),
    test("fault-stuck", Run::Fault(FaultTest { kind: "stuck", cycles: Some(50), expect: Expect::Holds, taud: false })),
    fault("fault-drop", "drop", Some(10), Expect::Fault("stale")),
    fault("fault-delay", "delay=600", Some(10), Expect::Fault("stale")),
    fault("fault-repeat", "repeat", Some(10), Expect::Fault("stale")),
    fault("fault-silent", "silent", None, Expect::Fault("stale")),
    fault("fault-jump", "jump=2000", None, Expect::Fault("jump")),
    fault("fault-flood", "flood=20", Some(100), Expect::Holds),
    test("watchdog", Run::Watchdog),
    test("random-flood", Run::RandomFlood),
    test("taud-stale", Run::TaudStale),
    test("taud-wall", Run::TaudWall(Bus::Classic)),
    test("taud-wall-fd", Run::TaudWall(Bus::Fd)),
];

/// The tests `TAU_HIL_ONLY` (comma-separated names) selects, in [`TESTS`]' order: all of them when it is not set.
/// A name that is no test's is an error naming it and listing the tests, and so is a value that names none.
pub(super) fn select(only: Option<&str>) -> Result<Vec<&'static HilTest>> {
    let Some(only) = only else { return Ok(TESTS.iter().collect()) };
    let names: Vec<&str> = only.split(',').map(str::trim).filter(|n| !n.is_empty()).collect();
    let known = || TESTS.iter().map(|t| t.name).collect::<Vec<_>>().join(", ");
    let unknown: Vec<&str> = names.iter().copied().filter(|n| !TESTS.iter().any(|t| t.name == *n)).collect();
    if !unknown.is_empty() {
        bail!("TAU_HIL_ONLY: no test named {}; the tests are: {}", unknown.join(", "), known());
    }
    if names.is_empty() {
        bail!("TAU_HIL_ONLY is set but names no test; unset it to run all, or name some of: {}", known());
    }
    Ok(TESTS.iter().filter(|t| names.contains(&t.name)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(only: Option<&str>, expected: Result<&[&str], &str>) {
        let got = select(only).map(|s| s.iter().map(|t| t.name).collect::<Vec<_>>()).map_err(|e| e.to_string());
        match (got, expected) {
            (Ok(got), Ok(expected)) => assert_eq!(got, expected, "{only:?}"),
            (Err(got), Err(needle)) => assert!(got.contains(needle), "{only:?}: {got}"),
            (got, expected) => panic!("{only:?}: got {got:?}, expected {expected:?}"),
        }
    }

    #[test]
    fn tau_hil_only_selects_by_name_and_rejects_unknown_names() {
        assert_eq!(select(None).unwrap().len(), TESTS.len());
        // In the table's order, whatever the order given; spaces and a trailing comma are fine.
        check(Some("taud-stale,loop-classic"), Ok(&["loop-classic", "taud-stale"]));
        check(Some(" taud-wall , taud-wall,"), Ok(&["taud-wall"]));
        check(Some("bogus"), Err("TAU_HIL_ONLY: no test named bogus; the tests are: conformance-classic, "));
        check(Some("taud-wall,tuad-stale,x"), Err("no test named tuad-stale, x;"));
        // Prefixes are not names.
        check(Some("taud"), Err("no test named taud;"));
        check(Some(""), Err("names no test"));
        check(Some(" , "), Err("names no test"));
        let e = select(Some("bogus")).err().unwrap().to_string();
        assert!(TESTS.iter().all(|t| e.contains(t.name)), "{e}");
    }

    #[test]
    fn test_names_are_unique_and_fault_specs_as_simdev_takes_them() {
        for (i, t) in TESTS.iter().enumerate() {
            assert!(TESTS[..i].iter().all(|u| u.name != t.name), "{} twice", t.name);
        }
        let spec = |name: &str| match TESTS.iter().find(|t| t.name == name).map(|t| &t.run) {
            Some(Run::Fault(f)) => f.spec(),
            _ => panic!("{name} is no fault test"),
        };
        assert_eq!(spec("fault-drop"), "drop@50+10");
        assert_eq!(spec("fault-silent"), "silent@50");
        assert_eq!(spec("fault-stuck"), "stuck@300+50");
    }
}
