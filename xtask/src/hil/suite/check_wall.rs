//! The host's check of `taud-wall`/`-fd`: `taud` over vcan against the drives with the wall scenario's hand,
//! compared with the co-simulation of the same scenario (`tau cosim`, run here), its torques on the bus, and its
//! safe stop.
//!
//! Not here: the in-process daemon-vs-co-simulation test (crates/taud/tests/daemon/main_job.rs).

use std::path::Path;
use std::process::Command;

use super::candump::{Log, answer_latencies_s, bus_torque_max, last_torque_set, quantile};
use super::outputs::{exit_code, read, taud_summary};
use super::table::{TAUD_WALL_DILATION, TAUD_WALL_PERIODS, WALL_SCENARIO};
use super::tau_binary;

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

/// The co-simulation of [`WALL_SCENARIO`] on the host (`tau cosim`, every realism on): its time and penetration
/// columns.
pub(super) fn run_cosim(root: &Path, out: &Path) -> Result<Vec<(f64, f64)>, String> {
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

/// `taud` (shipped gains, the real cycle, time dilation) over vcan against the drives with the scenario's hand:
/// Contact reached, the true penetration within [`WALL_PENETRATION_MAX_M`] / [`WALL_PENETRATION_MEAN_M`] of the
/// co-simulation over the contact phase, every torque on the bus within the limits, SIGTERM → exit 0 with the
/// device disabled, zero torques the last on the bus.
pub(super) fn check_taud_wall(dir: &Path, config: &Path, cosim: &[(f64, f64)]) -> Result<String, String> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
