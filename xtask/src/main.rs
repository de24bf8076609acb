//! `cargo xtask …`: the project's workflows as Rust instead of shell scripts.
//!
//! - `cargo xtask test`: everything CI checks (formatting, unused dependencies, lints, the whole test suite);
//!   installs what the tests need first.
//! - `cargo xtask demo`: the main job on a fresh machine.
//! - `cargo xtask bench [FILTER]`: runs the criterion benches and prints their medians as a table
//!   (the numbers in `docs/performance.md`).
//! - `cargo xtask explore [ROUNDS]`: the property tests with fresh random seeds, ROUNDS times (CI runs them with
//!   one fixed seed); a failing case is saved by proptest in the crate's `tests/proptest-regressions/`.
//! - `cargo xtask mutants [--min-score P] [CRATE…] [-- CARGO-MUTANTS-ARGS]`: mutation testing of the core crates
//!   (`cargo-mutants`, installed first) with the score per crate; `docs/testing.md` has the scores and times.
//! - `cargo xtask hil-smoke`: boots the HIL guest (qemu, Debian's kernel, `vcan0`) and proves that CAN and
//!   host-built binaries work in it (see `hil`).
//! - `cargo xtask hil`: the HIL tests in that guest (conformance over vcan, faults, watchdog, flood, bus load).
//!
//! Not here: anything the daemon or the tools do at run time.

// A command-line tool: printing to stdout is its job.
#![allow(clippy::print_stdout)]

mod hil;

use std::process::{Command, ExitCode};

use anyhow::{Context, Result, bail};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("test") => test(),
        Some("demo") => demo(),
        Some("bench") => bench(args.get(1).map(String::as_str)),
        Some("explore") => explore(args.get(1).map(String::as_str)),
        Some("mutants") => mutants(&args[1..]),
        Some("hil-smoke") => hil::smoke::main(&args[1..]),
        Some("hil") => hil::suite::main(&args[1..]),
        _ => {
            eprintln!(
                "usage: cargo xtask <test|demo|bench [FILTER]|explore [ROUNDS]|mutants [--min-score P] [CRATE…] [-- ARGS]|hil-smoke|hil>"
            );
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Runs a command, echoing it, and fails if it fails.
fn run(program: &str, args: &[&str]) -> Result<()> {
    eprintln!("xtask: $ {program} {}", args.join(" "));
    let status = Command::new(program).args(args).status().with_context(|| format!("cannot start {program}"))?;
    if !status.success() {
        bail!("`{program} {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

fn cargo(args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    run(&cargo, args)
}

/// The property tests' seed in CI (`cargo xtask test`): fixed, so that every run of one commit draws the same cases.
const PROPTEST_CI_SEED: &str = "20261217";

/// Runs `cargo test …`, echoing its output, and adds up the `test result:` lines of every test binary.
fn cargo_test_counted(args: &[&str]) -> Result<(usize, usize)> {
    use std::io::{BufRead, BufReader};
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    eprintln!("xtask: $ {cargo} {}", args.join(" "));
    let mut child = Command::new(&cargo)
        .args(args)
        // Tests that need root (system accounts for the multi-user IPC test) must run here, not pass by skipping.
        .env("TAU_REQUIRE_ROOT_TESTS", "1")
        // Property tests draw from one fixed seed (plus the saved regression cases) so that a landing does not
        // depend on luck; exploring new seeds is a separate, deliberate run (`PROPTEST_RNG_SEED` unset).
        .env("PROPTEST_RNG_SEED", PROPTEST_CI_SEED)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {cargo}"))?;
    let (mut passed, mut failed) = (0, 0);
    if let Some(out) = child.stdout.take() {
        for line in BufReader::new(out).lines() {
            let line = line?;
            println!("{line}");
            if let Some(rest) = line.strip_prefix("test result: ") {
                let count = |word: &str| {
                    rest.split(';').find_map(|part| {
                        part.trim().strip_suffix(word).and_then(|n| n.trim().rsplit(' ').next()?.parse::<usize>().ok())
                    })
                };
                passed += count(" passed").unwrap_or(0);
                failed += count(" failed").unwrap_or(0);
            }
        }
    }
    let status = child.wait()?;
    if !status.success() && failed == 0 {
        bail!("`cargo {}` failed with {status}", args.join(" "));
    }
    Ok((passed, failed))
}

/// Installs the Debian packages the tests need (only those missing; `apt-get update` once if any is).
fn ensure_test_packages() -> Result<()> {
    let missing: Vec<&str> = [("systemd-analyze", "systemd"), ("setpriv", "util-linux"), ("useradd", "passwd")]
        .iter()
        .filter(|(tool, _)| Command::new(tool).arg("--version").output().is_err())
        .map(|(_, package)| *package)
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    run("apt-get", &["update", "-qq"])?;
    let mut args = vec!["install", "-y", "-qq", "--no-install-recommends"];
    args.extend(&missing);
    run("apt-get", &args)
}

/// cargo-machete's version: 0.10.1 uses `Path::is_empty`, unstable on the Rust 1.95 of the CI machine.
const MACHETE_VERSION: &str = "0.9.1";

/// Fails on any unused dependency in the workspace (`cargo machete`); installs cargo-machete first if it is missing.
/// A false positive is named in the crate's `[package.metadata.cargo-machete] ignored = [...]`, with why.
fn unused_dependencies() -> Result<()> {
    let cargo_bin = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let installed = Command::new(&cargo_bin)
        .args(["machete", "--version"])
        .env_remove("CARGO_PKG_NAME")
        .output()
        .is_ok_and(|o| o.status.success());
    if !installed {
        cargo(&["install", "cargo-machete", "--version", MACHETE_VERSION, "--locked"])?;
    }
    // cargo-machete knows it runs as `cargo machete` (and skips the `machete` argument) only when `CARGO` is set and
    // `CARGO_PKG_NAME` is not; under `cargo xtask` (a `cargo run`) both are, so it took `machete` for a path to scan
    // and failed ("IO error for operation on machete") on a clean clone: the variable is removed for it.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    eprintln!("xtask: $ (cd {}) {cargo_bin} machete", root.display());
    let status = Command::new(&cargo_bin)
        .arg("machete")
        .env_remove("CARGO_PKG_NAME")
        .current_dir(&root)
        .status()
        .with_context(|| format!("cannot start {cargo_bin} machete"))?;
    if !status.success() {
        bail!(
            "`cargo machete` found unused dependencies ({status}): remove them, or name a false positive in the crate's `[package.metadata.cargo-machete] ignored` with why"
        );
    }
    Ok(())
}

fn test() -> Result<()> {
    ensure_test_packages()?;
    cargo(&["fmt", "--all", "--", "--check"])?;
    unused_dependencies()?;
    cargo(&["build", "--workspace", "--all-targets", "--locked"])?;
    cargo(&["clippy", "--workspace", "--all-targets", "--locked", "--", "-D", "warnings"])?;
    // The HIL guest: installs qemu and Debian's kernel (cached), boots it, checks vcan and the job contract.
    hil::smoke::main(&[])?;
    // The HIL tests: one guest boot running every test against tau-simdev on vcan0.
    hil::suite::main(&[])?;
    // One test at a time: the daemon tests run real-time loops (several `taud` processes at once on the two cores
    // of the CI machine starve each other's loops and fault them on timing, not on the code).
    let (passed, failed) = cargo_test_counted(&["test", "--workspace", "--locked", "--", "--test-threads=1"])?;
    println!("{passed} passed, {failed} failed");
    if failed > 0 {
        bail!("{failed} tests failed");
    }
    // One small mutation pass, so that the tooling cannot rot: every viable mutant of the law's gain validation and
    // reference prefilter must be detected (≈ 2 min with the scratch build; the whole crates: docs/testing.md).
    mutants(&CI_MUTANTS.iter().map(|a| (*a).to_string()).collect::<Vec<_>>())
}

/// The mutation pass `cargo xtask test` runs.
const CI_MUTANTS: [&str; 8] = [
    "--min-score",
    "100",
    "tau-law",
    "--",
    "--file",
    "crates/tau-law/src/gains.rs",
    "--file",
    "crates/tau-law/src/prefilter.rs",
];

/// The crates whose tests hold property tests (`proptest!`).
const PROPTEST_CRATES: [&str; 6] =
    ["tau-kinematics", "tau-dynamics", "tau-control", "tau-law", "tau-haptics", "tau-protocol"];

/// `cargo xtask explore [ROUNDS]`: runs the property-testing crates' tests ROUNDS times (default 5), each time with
/// fresh random seeds (no `PROPTEST_RNG_SEED`), and stops at the first failure. proptest then has written the
/// shrunk case into the crate's `tests/proptest-regressions/*.txt`, which every later run (CI's fixed seed
/// included) replays first: commit it with the fix.
fn explore(rounds: Option<&str>) -> Result<()> {
    let rounds: u32 = match rounds {
        None => 5,
        Some(r) => match r.parse() {
            Ok(n) if (1..=1000).contains(&n) => n,
            _ => bail!("explore: ROUNDS must be a whole number in 1..=1000, got `{r}`"),
        },
    };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut args = vec!["test", "--release", "--locked"];
    for c in PROPTEST_CRATES {
        args.extend(["-p", c]);
    }
    for round in 1..=rounds {
        eprintln!("xtask: explore round {round}/{rounds}: property tests with fresh seeds");
        let status = Command::new(&cargo)
            .args(&args)
            .env_remove("PROPTEST_RNG_SEED")
            .status()
            .with_context(|| format!("cannot start {cargo}"))?;
        if !status.success() {
            bail!(
                "explore round {round}: a property test failed ({status}); proptest saved the case in the crate's \
                 tests/proptest-regressions/ (see `git status`): commit it with the fix"
            );
        }
    }
    eprintln!("xtask: explore: {rounds} rounds with fresh seeds, no failure");
    Ok(())
}

/// cargo-mutants' version (pinned: its output files are read below).
const MUTANTS_VERSION: &str = "27.1.0";

/// The core crates `cargo xtask mutants` tests by default (the tests issue's list).
const MUTANT_CRATES: [&str; 9] = [
    "tau-kinematics",
    "tau-control",
    "tau-design",
    "tau-law",
    "tau-haptics",
    "tau-loop",
    "tau-protocol",
    "tau-cosim",
    "tau-dynamics",
];

/// Mutation outcomes of one crate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct MutantCounts {
    caught: usize,
    missed: usize,
    timeout: usize,
    unviable: usize,
}

impl MutantCounts {
    /// Detected among the viable mutants, in %: caught by a failing test, or by the tests not finishing (a mutant
    /// that makes a bounded loop spin forever: the suite fails on its timeout); `None` without any.
    fn score_percent(&self) -> Option<f64> {
        let viable = self.caught + self.missed + self.timeout;
        (viable > 0).then(|| 100.0 * (self.caught + self.timeout) as f64 / viable as f64)
    }
}

/// Per crate (`crates/NAME/…` in each line of cargo-mutants' `caught.txt`, `missed.txt`, `timeout.txt`,
/// `unviable.txt`), the outcome counts.
fn mutant_counts(out: &std::path::Path) -> Result<std::collections::BTreeMap<String, MutantCounts>> {
    let mut counts = std::collections::BTreeMap::<String, MutantCounts>::new();
    for file in ["caught", "missed", "timeout", "unviable"] {
        let path = out.join(format!("{file}.txt"));
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let krate = line.strip_prefix("crates/").and_then(|l| l.split('/').next()).unwrap_or("(other)");
            let c = counts.entry(krate.to_string()).or_default();
            match file {
                "caught" => c.caught += 1,
                "missed" => c.missed += 1,
                "timeout" => c.timeout += 1,
                _ => c.unviable += 1,
            }
        }
    }
    Ok(counts)
}

/// The crates whose tests check `krate`'s behaviour besides its own (tau-design's designs are checked by
/// tau-control's tests and by tau-setup's, which design the shipped gains).
fn tested_also_by(krate: &str) -> &'static [&'static str] {
    match krate {
        "tau-design" => &["tau-control", "tau-setup"],
        _ => &[],
    }
}

/// `cargo xtask mutants [--min-score P] [CRATE…] [-- ARGS]`: runs cargo-mutants (installed first, pinned) on the
/// crates (default [`MUTANT_CRATES`]) in a scratch copy of the tree, prints caught / missed / timeout / unviable and
/// the score per crate and every missed mutant, and fails if a crate scores below `P` % (default: report only).
/// Mutants that are equivalent to the original are excluded in `.cargo/mutants.toml`, each with its reason. ARGS go
/// to cargo-mutants (e.g. `--file crates/tau-law/src/prefilter.rs`, `--shard 0/4`, `-j 2`).
fn mutants(args: &[String]) -> Result<()> {
    let (ours, passed) = match args.iter().position(|a| a == "--") {
        Some(i) => (&args[..i], &args[i + 1..]),
        None => (args, &args[args.len()..]),
    };
    let mut min_score = None;
    let mut crates = Vec::new();
    let mut it = ours.iter();
    while let Some(a) = it.next() {
        if a == "--min-score" {
            let v = it.next().context("--min-score needs a percentage")?;
            min_score = Some(
                v.parse::<f64>()
                    .ok()
                    .filter(|p| (0.0..=100.0).contains(p))
                    .with_context(|| format!("--min-score must be a percentage in 0..=100, got `{v}`"))?,
            );
        } else if a.starts_with('-') {
            bail!("mutants: unknown option `{a}`; give cargo-mutants' own options after `--`");
        } else {
            crates.push(a.as_str());
        }
    }
    if crates.is_empty() {
        crates.extend(MUTANT_CRATES);
    }
    let cargo_bin = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let installed = Command::new(&cargo_bin)
        .args(["mutants", "--version"])
        .output()
        .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains(MUTANTS_VERSION));
    if !installed {
        cargo(&["install", "cargo-mutants", "--version", MUTANTS_VERSION, "--locked"])?;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = root.join("target/mutants");
    let out_arg = out.display().to_string();
    // No fixed timeout: cargo-mutants sets it from the baseline's test time (at least 20 s), so a mutant that makes
    // a bounded loop spin is stopped soon.
    let mut all: Vec<&str> = vec!["mutants", "--no-shuffle", "-o", &out_arg];
    for c in &crates {
        all.extend(["-p", c]);
    }
    // A crate whose behaviour is tested from other crates as well: their tests run for every mutant too (else
    // cargo-mutants runs the mutated crate's own tests only, and tau-design scored 1 %).
    let mut tests_of: Vec<&str> = crates.clone();
    for c in crates.iter().flat_map(|c| tested_also_by(c)) {
        if !tests_of.contains(c) {
            tests_of.push(c);
        }
    }
    if tests_of.len() > crates.len() {
        for c in &tests_of {
            all.extend(["--test-package", c]);
        }
    }
    all.extend(passed.iter().map(String::as_str));
    let started = std::time::Instant::now();
    eprintln!("xtask: $ {cargo_bin} {}", all.join(" "));
    // Exit 2 (missed mutants) and 3 (timeouts) are results, read below; anything else is a failure to run.
    let status = Command::new(&cargo_bin)
        .args(&all)
        .current_dir(&root)
        .status()
        .with_context(|| format!("cannot start {cargo_bin} mutants"))?;
    if !matches!(status.code(), Some(0 | 2 | 3)) {
        bail!("`cargo mutants` could not run ({status}): see {}/mutants.out/debug.log", out.display());
    }
    let counts = mutant_counts(&out.join("mutants.out"))?;
    println!("| crate | caught | missed | timeout | unviable | score |");
    println!("|---|---|---|---|---|---|");
    let mut low = Vec::new();
    for (krate, c) in &counts {
        let score = c.score_percent();
        let shown = score.map_or("—".to_string(), |s| format!("{s:.1} %"));
        println!("| {krate} | {} | {} | {} | {} | {shown} |", c.caught, c.missed, c.timeout, c.unviable);
        if let (Some(min), Some(s)) = (min_score, score)
            && s < min
        {
            low.push(format!("{krate} {s:.1} %"));
        }
    }
    println!("{} s", started.elapsed().as_secs());
    let missed = std::fs::read_to_string(out.join("mutants.out/missed.txt")).unwrap_or_default();
    for line in missed.lines() {
        println!("missed: {line}");
    }
    if !low.is_empty() {
        bail!("mutation score below {} %: {}", min_score.unwrap_or_default(), low.join(", "));
    }
    Ok(())
}

/// `cargo run --release -p tau -- ARGS`.
fn tau(args: &[&str]) -> Result<()> {
    let mut all = vec!["run", "--release", "--locked", "-p", "tau", "--"];
    all.extend_from_slice(args);
    cargo(&all)
}

fn demo() -> Result<()> {
    // The operating point: Table 3's angles → the workspace centre.
    tau(&["kin", "fk", "--joints-deg", "-49.6425,0,49.6425,0,0,24"])?;
    // The daemon's own control cycle against the simulated device (nonlinear plant, quantizing encoders, one period
    // of delay, saturating drives): the hand brings the tool to a wall and pushes with 10 N.
    tau(&["cosim", "config/scenarios/wall-push-10n.toml", "--out", "target/demo/wall-push-10n"])?;
    eprintln!("xtask: the cycle-by-cycle CSV, metrics.json and plots are in target/demo/wall-push-10n");
    // The same push over the whole workspace: 27 places, every direction that starts inside, three tool
    // orientations, two hands (648 runs over the cores, ≈ 20 s); its summary in a few lines on stderr, the
    // table, JSON and heat maps in target/demo/matrix (the summary JSON on stdout is not shown here).
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["run", "--release", "--locked", "-p", "tau", "--", "cosim", "--matrix", "--out", "target/demo/matrix"])
        .stdout(std::process::Stdio::null())
        .status()
        .context("running tau cosim --matrix")?;
    if !status.success() {
        bail!("tau cosim --matrix failed: {status}");
    }
    eprintln!("xtask: the workspace matrix (matrix.md, matrix.json, matrix.svg) is in target/demo/matrix");
    // The daemon itself in real time against the in-process simulated device with the same scenario, and
    // tau-monitor attached to it over iceoryx2 for 3 s (every 250th state shown), then SIGTERM. Runs without root
    // (rt.required = false); terminates by itself.
    let config = std::fs::read_to_string("config/tau.toml")?
        .replacen("\nrequired = true ", "\nrequired = false", 1)
        .replacen("\nauto_arm = false ", "\nauto_arm = true  ", 1)
        .replacen("scenario = \"scenarios/", "scenario = \"../../config/scenarios/", 1)
        .replacen("gain_file = \"gains.json\"", "gain_file = \"../../config/gains.json\"", 1)
        .replacen("instance = \"taud\"", "instance = \"taud-demo\"", 1);
    std::fs::create_dir_all("target/demo")?;
    std::fs::write("target/demo/taud.toml", config)?;
    cargo(&["build", "--release", "--locked", "-p", "taud", "-p", "tau-monitor"])?;
    let mut taud = Command::new("target/release/taud")
        .args(["--config", "target/demo/taud.toml", "--run-seconds", "30"])
        .spawn()
        .context("starting target/release/taud")?;
    let monitor = Command::new("target/release/tau-monitor")
        .args(["--instance", "taud-demo", "--json", "--count", "3000"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting target/release/tau-monitor");
    let shown = monitor.and_then(|mut m| {
        use std::io::BufRead;
        let out = m.stdout.take().context("the monitor's stdout")?;
        let mut n = 0usize;
        for line in std::io::BufReader::new(out).lines() {
            let line = line?;
            if n.is_multiple_of(250) {
                println!("tau-monitor: {line}");
            }
            n += 1;
        }
        m.wait()?;
        Ok(n)
    });
    run("kill", &["-TERM", &taud.id().to_string()])?;
    let status = taud.wait()?;
    let shown = shown?;
    eprintln!("xtask: tau-monitor read {shown} states from taud; taud stopped on SIGTERM ({status})");
    if !status.success() || shown < 3000 {
        bail!("the demo did not run through: taud {status}, {shown} states");
    }
    Ok(())
}

/// Runs every criterion bench (`crates/<package>/benches/<name>.rs`, optionally filtered), then prints the median
/// of each from criterion's estimates.
fn bench(filter: Option<&str>) -> Result<()> {
    let crates = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates");
    let mut targets = Vec::new();
    for krate in std::fs::read_dir(&crates)?.flatten() {
        let Ok(benches) = std::fs::read_dir(krate.path().join("benches")) else { continue };
        for b in benches.flatten() {
            let path = b.path();
            if path.extension().is_some_and(|e| e == "rs") {
                let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                targets.push((krate.file_name().to_string_lossy().into_owned(), stem));
            }
        }
    }
    targets.sort();
    for (package, name) in &targets {
        let mut args = vec![
            "bench",
            "--locked",
            "-p",
            package,
            "--bench",
            name,
            "--",
            "--warm-up-time",
            "1",
            "--measurement-time",
            "5",
        ];
        if let Some(f) = filter {
            args.push(f);
        }
        cargo(&args)?;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/criterion");
    let mut rows = Vec::new();
    collect_medians(&root, &root, &mut rows)?;
    rows.sort_by(|a, b| a.0.cmp(&b.0));
    println!("| bench | median | 95 % interval of the median |");
    println!("|---|---|---|");
    for (name, median, lo, hi) in rows {
        println!("| {name} | {} | {} – {} |", human_ns(median), human_ns(lo), human_ns(hi));
    }
    Ok(())
}

fn human_ns(ns: f64) -> String {
    if ns < 1e3 {
        format!("{ns:.0} ns")
    } else if ns < 1e6 {
        format!("{:.2} µs", ns / 1e3)
    } else {
        format!("{:.2} ms", ns / 1e6)
    }
}

/// Finds `<bench>/new/estimates.json` below `dir` and reads the median's point estimate and interval (ns).
fn collect_medians(
    root: &std::path::Path,
    dir: &std::path::Path,
    rows: &mut Vec<(String, f64, f64, f64)>,
) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for entry in entries.flatten() {
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        let estimates = path.join("new/estimates.json");
        if estimates.is_file() {
            let text = std::fs::read_to_string(&estimates)?;
            let v: serde_json::Value =
                serde_json::from_str(&text).with_context(|| format!("{}", estimates.display()))?;
            let m = &v["median"];
            let get = |k: &serde_json::Value| k.as_f64().unwrap_or(f64::NAN);
            let name = path.strip_prefix(root).unwrap_or(&path).display().to_string();
            rows.push((
                name,
                get(&m["point_estimate"]),
                get(&m["confidence_interval"]["lower_bound"]),
                get(&m["confidence_interval"]["upper_bound"]),
            ));
        } else if path.file_name().is_some_and(|n| n != "report") {
            collect_medians(root, &path, rows)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutant_outcomes_are_counted_per_crate_and_scored_over_the_viable_ones() {
        let dir = std::env::temp_dir().join(format!("xtask-mutants-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, lines: &[&str]| std::fs::write(dir.join(name), lines.join("\n")).unwrap();
        write(
            "caught.txt",
            &[
                "crates/tau-law/src/law.rs:1:1: a",
                "crates/tau-law/src/law.rs:2:1: b",
                "crates/tau-loop/src/mode.rs:3:1: c",
            ],
        );
        write("missed.txt", &["crates/tau-law/src/gains.rs:137:45: replace > with >= in Gains::validate"]);
        write("timeout.txt", &["crates/tau-loop/src/mode.rs:9:1: d"]);
        write("unviable.txt", &["crates/tau-law/src/law.rs:5:1: e", ""]);
        let counts = mutant_counts(&dir).unwrap();
        let law = counts["tau-law"];
        assert_eq!(law, MutantCounts { caught: 2, missed: 1, timeout: 0, unviable: 1 });
        assert!((law.score_percent().unwrap() - 200.0 / 3.0).abs() < 1e-12);
        assert_eq!(counts["tau-loop"].score_percent(), Some(100.0), "a timeout is detected");
        assert_eq!(MutantCounts::default().score_percent(), None);
        std::fs::remove_file(dir.join("missed.txt")).unwrap();
        assert!(mutant_counts(&dir).is_err(), "a missing outcome file is an error, not zero");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
