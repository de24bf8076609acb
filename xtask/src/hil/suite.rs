//! `cargo xtask hil`: the HIL tests on a real vcan. One guest boot runs one script of every test (the guest is
//! emulated in software, so boots are few); each test leaves its logs in its own folder of the results share
//! (`target/hil/<test>/`: `candump.log`, `simdev.log`, `report.txt`, `exit`, and `timeouts.txt` when a wait of
//! the guest's harness gave up), and the host checks them here.
//!
//! Here: the orchestration (select, build, write the configs, boot, check, report). The parts: `table` (the tests
//! as data, `TAU_HIL_ONLY`), `script` (the guest's script: a header of parameters, then the committed
//! `guest/lib.sh` and `guest/tests.sh`, where all the guest's logic is), `config` (the guest's configurations),
//! `outputs` and `candump` (reading a test's folder and its bus log), and the host's checks per family:
//! `check_loop` (conformance, loop), `check_fault`, `check_wall` (with the co-simulation), `check_watchdog`
//! (watchdog, random flood), `check_stale`.
//!
//! The daemon's side of the bus: `taud` itself, with `--time-dilation` ([`table::TAUD_WALL_DILATION`]: under TCG the
//! drives' plant runs far slower than real time, see docs/can-protocol.md, "Running on an emulated host"), in
//! `taud-wall`, `taud-wall-fd`, `watchdog`, `random-flood` and the fault tests but `fault-stuck`; `taud` at a
//! 10 ms period in `taud-stale`; `guest/lib.sh`'s `drive_loop`, `tau-hil-driver run` (a hold loop over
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
//! | `taud-wall` | `taud` against the drives with the wall-push-10n hand: Contact, the true penetration within [`check_wall::WALL_PENETRATION_MAX_M`] / [`check_wall::WALL_PENETRATION_MEAN_M`] (max / mean) of `tau cosim`'s over the contact phase, torques within the limits, SIGTERM → exit 0 and zero torques last on the bus |
//! | `taud-wall-fd` | the same over the FD plan |
//! | `watchdog` | `taud` SIGKILLed with torque on: the drives zero it within their watchdog (+ one tick) |
//! | `random-flood` | `cangen` random ids, lengths and data while `taud` runs: it holds Free, torques within limits |
//! | `taud-stale` | `taud` itself (the full cycle, 10 ms period) over vcan, the drives silent from the first SYNC: Fault (stale) within `stale_cycles_max` + 1 cycles, only zero torques on the bus, then none, SYNCs going on |
//!
//! Not here: the guest itself (`guest`), timing (the guest is not real time: judge that on the host).

mod candump;
mod check_fault;
mod check_loop;
mod check_stale;
mod check_wall;
mod check_watchdog;
mod config;
mod outputs;
mod script;
mod table;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use tau_protocol::CanSettings;

use super::guest::{self, GuestJob};
use config::{TAUD_WALL_CONFIG, write_taud_config, write_taud_wall_config};
use table::{Bus, HilTest, Run};

/// The whole guest run, boot included.
const HIL_TIMEOUT: Duration = Duration::from_secs(1200);

/// Entry point of `cargo xtask hil`.
pub fn main(args: &[String]) -> Result<()> {
    if !args.is_empty() {
        bail!("usage: cargo xtask hil");
    }
    // `TAU_HIL_ONLY=name,name`: only those tests (a developer's shortcut; CI runs them all). First: a name that is
    // no test's fails here, not after the build and the boot.
    let tests = table::select(std::env::var("TAU_HIL_ONLY").ok().as_deref())?;
    let started = Instant::now();
    let root = workspace_root();
    let image = guest::prepare(&guest::default_cache_dir())?;
    let bins = build(&root)?;
    let inputs = Inputs::write(&root)?;
    let results_dir = root.join("target/hil");
    if results_dir.exists() {
        std::fs::remove_dir_all(&results_dir).with_context(|| format!("clearing {}", results_dir.display()))?;
    }
    let mut job = GuestJob::new(script::script(&bins, &tests), HIL_TIMEOUT, &results_dir);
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
    let cosim = tests
        .iter()
        .any(|t| matches!(t.run, Run::TaudWall(_)))
        .then(|| check_wall::run_cosim(&root, &outcome.results_dir.join("cosim")));
    let results: Vec<TestResult> = tests
        .iter()
        .map(|t| {
            let dir = outcome.results_dir.join(t.name);
            let verdict = check(t, &dir, &inputs, cosim.as_ref());
            TestResult { name: t.name.to_owned(), outcome: with_timeouts(&dir, verdict) }
        })
        .collect();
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
    let release = release_dir(root);
    Ok(Binaries {
        simdev: release.join("tau-simdev"),
        driver: release.join("tau-hil-driver"),
        taud: release.join("taud"),
    })
}

fn workspace_root() -> PathBuf {
    let manifest_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest_dir.parent().unwrap_or(manifest_dir).to_path_buf()
}

/// The folder of the release binaries (`CARGO_TARGET_DIR`'s when set).
fn release_dir(root: &Path) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| root.join("target"));
    let target = if target.is_absolute() { target } else { root.join(target) };
    target.join("release")
}

/// The offline tool (`tau design`, `tau cosim`), built by [`build`].
fn tau_binary(root: &Path) -> PathBuf {
    release_dir(root).join("tau")
}

/// What the checks need besides a test's folder: the configurations the tests ran with, loaded.
struct Inputs {
    root: PathBuf,
    classic: CanSettings,
    fd: CanSettings,
    /// `taud-stale`'s.
    taud_stale: CanSettings,
    /// The classic `taud-wall` configuration's, which the `taud` fault tests run with.
    taud_wall: CanSettings,
}

impl Inputs {
    /// Writes the guest's configurations (see `config`) and loads what the checks need: before the boot, so that a
    /// broken one fails at once.
    fn write(root: &Path) -> Result<Inputs> {
        let taud_stale = write_taud_config(root)?;
        for bus in [Bus::Classic, Bus::Fd] {
            write_taud_wall_config(root, bus.can_config(), bus.wall_config())?;
        }
        let load = |path: &Path| tau_config::can::load_can(path);
        Ok(Inputs {
            root: root.to_path_buf(),
            classic: load(&root.join(Bus::Classic.can_config()))?,
            fd: load(&root.join(Bus::Fd.can_config()))?,
            taud_stale: load(&taud_stale)?,
            taud_wall: load(&root.join(TAUD_WALL_CONFIG))?,
        })
    }

    fn settings(&self, bus: Bus) -> &CanSettings {
        match bus {
            Bus::Classic => &self.classic,
            Bus::Fd => &self.fd,
        }
    }
}

/// The host's check of `test`, whose outputs are in `dir`; `cosim` is the co-simulation the wall tests compare
/// with (`None` when no wall test ran).
fn check(
    test: &HilTest,
    dir: &Path,
    inputs: &Inputs,
    cosim: Option<&Result<Vec<(f64, f64)>, String>>,
) -> Result<String, String> {
    match &test.run {
        Run::Conformance(_) => check_loop::check_conformance(dir),
        Run::HoldLoop(bus) => check_loop::check_loop(dir, inputs.settings(*bus)),
        Run::Fault(f) => check_fault::check_fault(dir, f, if f.taud { &inputs.taud_wall } else { &inputs.classic }),
        Run::Watchdog => check_watchdog::check_watchdog(dir, &inputs.classic),
        Run::RandomFlood => check_watchdog::check_random_flood(dir, &inputs.root.join(TAUD_WALL_CONFIG)),
        Run::TaudStale => check_stale::check_taud_stale(dir, &inputs.taud_stale),
        Run::TaudWall(bus) => {
            let cosim = cosim.ok_or("the co-simulation did not run")?.as_ref().map_err(Clone::clone)?;
            check_wall::check_taud_wall(dir, &inputs.root.join(bus.wall_config()), cosim)
        }
    }
}

/// A test's verdict with the waits that gave up in the guest (its `timeouts.txt`) in front when it failed (they
/// are likely why), and after it when it passed.
fn with_timeouts(dir: &Path, verdict: Result<String, String>) -> Result<String, String> {
    let Some(timeouts) = outputs::timeouts(dir) else { return verdict };
    match verdict {
        Ok(m) => Ok(format!("{m}; but in the guest: {timeouts}")),
        Err(e) => Err(format!("in the guest: {timeouts}; {e}")),
    }
}

/// One test's verdict: what was measured, or why it failed.
struct TestResult {
    name: String,
    outcome: Result<String, String>,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_guest_timeout_leads_a_failure_and_follows_a_pass() {
        let dir = std::env::temp_dir().join(format!("tau-hil-timeouts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(with_timeouts(&dir, Ok("fine".into())), Ok("fine".into()));
        std::fs::write(dir.join("timeouts.txt"), "candump never opened its socket\ntaud: still running\n").unwrap();
        assert_eq!(
            with_timeouts(&dir, Err("no candump.log".into())),
            Err("in the guest: candump never opened its socket | taud: still running; no candump.log".into())
        );
        assert_eq!(
            with_timeouts(&dir, Ok("fine".into())),
            Ok("fine; but in the guest: candump never opened its socket | taud: still running".into())
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
