//! The benchmark: the daemon's run (`daemon::run`: the configured device and the real control cycle) for N
//! seconds (SCHED_FIFO at the configured priority and CPU, auto-armed), its per-phase histograms printed,
//! then `cyclictest` (rt-tests) with the same period, priority, policy, CPU and duration, so the loop's
//! wake-up latency is read against the machine's own: the ratio of the two p99s. Both p99s are upper bucket
//! edges (1.6 % buckets here, 1 µs buckets in cyclictest's histogram).
//!
//! Not here: interpreting the numbers (docs/performance.md).

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use tau_loop::{Link, Phase, Summary};

use tau_setup::DaemonConfig;

use crate::daemon::{self, RunOptions, RunOutcome};

/// The loop's wake-up p99 may be at most this multiple of cyclictest's.
pub const WAKEUP_RATIO_GOAL: f64 = 1.2;
/// Goal for the whole cycle's p99 (ns).
pub const CYCLE_P99_GOAL_NS: u64 = 10_000;

/// The result of a cyclictest run.
#[derive(Clone, Debug, PartialEq)]
pub struct Cyclictest {
    /// The command line run.
    pub command: String,
    /// Quantiles (ns, from 1 µs buckets: upper edges); `p999`/`p99` are `u64::MAX` if beyond the histogram.
    pub summary: Summary,
}

/// The cyclictest arguments matching the loop's period, priority and CPU.
pub fn cyclictest_args(period_ns: u64, priority: u8, cpu: Option<usize>, seconds: u64, histfile: &Path) -> Vec<String> {
    let mut a = vec![
        "--mlockall".to_string(),
        "--default-system".to_string(),
        "--quiet".to_string(),
        "--policy=fifo".to_string(),
        format!("--priority={priority}"),
        format!("--interval={}", period_ns / 1000),
        "--threads=1".to_string(),
        format!("--duration={seconds}"),
        "--histogram=10000".to_string(),
        format!("--histfile={}", histfile.display()),
    ];
    if let Some(c) = cpu {
        a.push(format!("--affinity={c}"));
    }
    a
}

/// Parses cyclictest's histogram file (one `µs count` line per bucket, `#` comments with the maximum).
pub fn parse_histogram(text: &str) -> Result<Summary, String> {
    let mut buckets: Vec<(u64, u64)> = Vec::new();
    let (mut overflow, mut max_us) = (0u64, None::<u64>);
    for line in text.lines() {
        let line = line.trim();
        if let Some(c) = line.strip_prefix('#') {
            let c = c.trim();
            let value = |prefix: &str| c.strip_prefix(prefix).and_then(|v| v.split_whitespace().next()?.parse().ok());
            if let Some(v) = value("Max Latencies:") {
                max_us = Some(v);
            }
            if let Some(v) = value("Histogram Overflows:") {
                overflow = v;
            }
            continue;
        }
        let mut f = line.split_whitespace();
        if let (Some(b), Some(n)) = (f.next(), f.next()) {
            let b: u64 = b.parse().map_err(|_| format!("bad histogram line {line:?}"))?;
            let n: u64 = n.parse().map_err(|_| format!("bad histogram line {line:?}"))?;
            buckets.push((b, n));
        }
    }
    let max_us = max_us.ok_or("no `# Max Latencies:` line in the histogram")?;
    let count = buckets.iter().map(|b| b.1).sum::<u64>() + overflow;
    if count == 0 {
        return Err("an empty histogram".into());
    }
    let quantile = |q: f64| {
        let rank = ((q * count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for &(b, n) in &buckets {
            seen += n;
            if seen >= rank {
                return ((b + 1) * 1000).min(max_us * 1000 + 999);
            }
        }
        u64::MAX
    };
    Ok(Summary {
        count,
        p50_ns: quantile(0.5),
        p99_ns: quantile(0.99),
        p999_ns: quantile(0.999),
        max_ns: max_us * 1000,
    })
}

/// Runs cyclictest with the loop's parameters.
pub fn run_cyclictest(period_ns: u64, priority: u8, cpu: Option<usize>, seconds: u64) -> Result<Cyclictest, String> {
    let histfile = std::env::temp_dir().join(format!("taud-cyclictest-{}.hist", std::process::id()));
    let args = cyclictest_args(period_ns, priority, cpu, seconds, &histfile);
    let command = format!("cyclictest {}", args.join(" "));
    let out = Command::new("cyclictest")
        .args(&args)
        .output()
        .map_err(|e| format!("cannot run cyclictest ({e}); install it with `apt-get install rt-tests`"))?;
    if !out.status.success() {
        return Err(format!("`{command}` failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim()));
    }
    let text = std::fs::read_to_string(&histfile).map_err(|e| format!("cannot read {}: {e}", histfile.display()))?;
    let _ = std::fs::remove_file(&histfile);
    Ok(Cyclictest { command, summary: parse_histogram(&text)? })
}

fn row(name: &str, s: &Summary) -> String {
    let us = |ns: u64| if ns == u64::MAX { ">10000".to_string() } else { format!("{:.2}", ns as f64 / 1e3) };
    format!(
        "{name:<18} {:>9} {:>10} {:>10} {:>10} {:>10}",
        s.count,
        us(s.p50_ns),
        us(s.p99_ns),
        us(s.p999_ns),
        us(s.max_ns)
    )
}

/// Runs the benchmark and prints its table on stdout; returns the outcome.
#[allow(clippy::print_stdout)]
pub fn bench(cfg: &DaemonConfig, seconds: u64, with_cyclictest: bool, link: Arc<Link>) -> Result<RunOutcome, String> {
    // The benchmark measures timing, not the safety chain: only persistent overruns (64 in a row) end it, so
    // a noisy host's isolated stalls are counted rather than turning the run into a fault after seconds.
    let mut cfg = cfg.clone();
    cfg.tau.daemon.safety.overruns_max = tau_loop::detect::OVERRUNS_MAX_LIMIT;
    cfg.tau.daemon.safety.overrun_window_cycles = u64::from(tau_loop::detect::OVERRUNS_MAX_LIMIT);
    let rt = &cfg.tau.daemon.rt;
    let opts = RunOptions { run_seconds: Some(seconds as f64), auto_arm: Some(true), ..RunOptions::default() };
    let outcome = daemon::run(&cfg, &opts, link).map_err(|e| e.to_string())?;
    let cyclictest =
        if with_cyclictest { Some(run_cyclictest(cfg.period_ns, rt.priority, rt.cpu, seconds)) } else { None };

    println!(
        "taud --bench-seconds {seconds}: period {} µs, SCHED_FIFO {}, CPU {}, real-time: {}",
        cfg.period_ns / 1000,
        rt.priority,
        rt.cpu.map_or("any".to_string(), |c| c.to_string()),
        outcome.report
    );
    println!(
        "{} cycles, final mode {}, {} overruns ({} periods skipped), {} records dropped",
        outcome.cycles, outcome.mode, outcome.overruns, outcome.skipped, outcome.supervisor.dropped
    );
    println!("{:<18} {:>9} {:>10} {:>10} {:>10} {:>10}", "phase (µs)", "count", "p50", "p99", "p99.9", "max");
    for p in Phase::ALL {
        println!("{}", row(p.name(), &outcome.timing.phase(p).summary()));
    }
    // The goal is on the cycle's compute: the whole cycle less the device's write and sync (with the in-process
    // simulated device, `write` integrates the plant: the simulated hardware's time, not the daemon's).
    println!("{}", row("compute", &outcome.supervisor.compute.summary()));
    let compute_p99 = outcome.supervisor.compute.summary().p99_ns;
    println!(
        "goal cycle compute p99 <= {:.1} µs: {:.2} µs, {}",
        CYCLE_P99_GOAL_NS as f64 / 1e3,
        compute_p99 as f64 / 1e3,
        if compute_p99 <= CYCLE_P99_GOAL_NS { "met" } else { "NOT met" }
    );
    match cyclictest {
        None => println!("cyclictest: skipped (--no-cyclictest)"),
        Some(Err(e)) => println!("cyclictest: {e}"),
        Some(Ok(c)) => {
            println!("$ {}", c.command);
            println!("{}", row("cyclictest wakeup", &c.summary));
            let ours = outcome.timing.phase(Phase::Wakeup).summary().p99_ns;
            let ratio = ours as f64 / c.summary.p99_ns as f64;
            println!(
                "wake-up p99 ratio taud / cyclictest: {:.2} / {:.2} µs = {ratio:.2} (goal <= {WAKEUP_RATIO_GOAL}: {})",
                ours as f64 / 1e3,
                c.summary.p99_ns as f64 / 1e3,
                if ratio <= WAKEUP_RATIO_GOAL { "met" } else { "NOT met" }
            );
        }
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cyclictest_histograms() {
        let text = "# Histogram\n000000 000000\n000001 000090\n000002 000009\n000003 000001\n# Total: 000000100\n\
                    # Min Latencies: 00001\n# Avg Latencies: 00001\n# Max Latencies: 00003\n# Histogram Overflows: 00000\n";
        let s = parse_histogram(text).unwrap();
        assert_eq!(s, Summary { count: 100, p50_ns: 2000, p99_ns: 3000, p999_ns: 3999, max_ns: 3000 });
        assert!(parse_histogram("000001 000001\n").is_err(), "no max");
        let over = "000001 000001\n# Max Latencies: 20000\n# Histogram Overflows: 00009\n";
        assert_eq!(parse_histogram(over).unwrap().p99_ns, u64::MAX);
    }

    #[test]
    fn cyclictest_matches_the_loop() {
        let a = cyclictest_args(1_000_000, 80, Some(1), 60, Path::new("/tmp/h"));
        for want in ["--priority=80", "--policy=fifo", "--interval=1000", "--duration=60", "--affinity=1", "--mlockall"]
        {
            assert!(a.iter().any(|x| x == want), "{want} in {a:?}");
        }
    }
}
