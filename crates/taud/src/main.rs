//! The `taud` binary: parses arguments, loads and validates the configuration (`--check` then builds everything the
//! run builds through `tau_setup::build`, all but opening a CAN interface, and stops there), installs
//! the signal handler, then runs the daemon (or the benchmark) and maps the outcome to an exit code
//! (`taud::exit`). Every argument is checked before anything starts (exit 2 with what is allowed): durations
//! positive and finite, the CPU one of this machine's, the IPC instance by the rule of `[ipc] instance`, the
//! summary file created.
//!
//! Not here: anything the daemon does (the `taud` library).

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use tau_setup::{DaemonConfig, DevicePlan, TimeDilation};
use taud::daemon::{RunError, RunOptions};
use taud::{exit, logging, notify, shutdown};

/// The TAU's real-time 1 kHz daemon (against the in-process simulated device, `[device] kind = "sim"`).
#[derive(Debug, Parser)]
#[command(name = "taud", version)]
struct Args {
    /// Configuration file (every section, the daemon's [rt], [safety], [device] and [[wall]] included).
    #[arg(long, default_value = tau_config::DEFAULT_PATH)]
    config: PathBuf,
    /// Validate the configuration and exit (0 valid, 2 rejected).
    #[arg(long)]
    check: bool,
    /// Stop by itself after this many seconds, a positive finite number, at least one control period (default:
    /// run until SIGINT/SIGTERM).
    #[arg(long, value_name = "S", value_parser = run_seconds, allow_negative_numbers = true)]
    run_seconds: Option<f64>,
    /// For an emulated host only (a VM without KVM, whose simulated device runs slower than real time): run the
    /// loop every N × `[control] period_s` of wall clock while the control and the safety chain keep counting
    /// control periods; `--run-seconds` and `soft_start_s` then count simulated time. Not a configuration key,
    /// so that no production file can turn it on. See docs/can-protocol.md, "Running on an emulated host".
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    time_dilation: u32,
    /// Pin the loop thread to this CPU (one of this machine's online CPUs), overriding `rt.cpu`.
    #[arg(long, value_name = "N", value_parser = cpu, allow_negative_numbers = true)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority of the loop thread (1..=98), overriding `rt.priority`.
    #[arg(long, value_name = "P", value_parser = clap::value_parser!(u8).range(1..=98))]
    priority: Option<u8>,
    /// Arm by itself, overriding `safety.auto_arm`.
    #[arg(long)]
    auto_arm: bool,
    /// Benchmark: run the loop for S whole seconds (at least 1), print per-phase histograms, then run cyclictest
    /// alike.
    #[arg(long, value_name = "S", value_parser = bench_seconds, allow_negative_numbers = true)]
    bench_seconds: Option<u64>,
    /// Write the run's summary (mode, final torques, contact, timing) as JSON to this file at exit. The file is
    /// created before the run starts (a path that cannot be written is refused at once) and removed again if the
    /// run fails.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// With --bench-seconds: skip cyclictest.
    #[arg(long)]
    no_cyclictest: bool,
    /// IPC service prefix, overriding `ipc.instance` (the same rule: 1 ..= 32 of A-Z a-z 0-9 _ -).
    #[arg(long, value_name = "NAME", value_parser = ipc_instance)]
    ipc_instance: Option<String>,
    /// No IPC services, overriding `ipc.enabled`.
    #[arg(long)]
    no_ipc: bool,
    /// Record every cycle's inputs and outputs to this file (written from a non-real-time thread); `tau replay
    /// FILE --config <this config>` replays it bit for bit.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// The daemon's own: run as its gateway process on this inherited socket (taud::gateway).
    #[arg(long, hide = true, value_name = "FD", requires = "gateway_parent")]
    gateway_fd: Option<i32>,
    /// With --gateway-fd: the daemon's PID.
    #[arg(long, hide = true, value_name = "PID")]
    gateway_parent: Option<u32>,
}

fn code(c: i32) -> ExitCode {
    ExitCode::from(c as u8)
}

/// `--run-seconds`: a positive finite number (clap names the option and the value before the message).
fn run_seconds(s: &str) -> Result<f64, String> {
    const ALLOWED: &str = "a positive finite number of seconds, e.g. 0.5 (leave the option out to run until \
                           SIGINT/SIGTERM)";
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        Ok(x) => Err(format!("{x} is not allowed; give {ALLOWED}")),
        Err(_) => Err(format!("not a number; give {ALLOWED}")),
    }
}

/// `--bench-seconds`: a whole number of seconds, at least 1.
fn bench_seconds(s: &str) -> Result<u64, String> {
    match s.trim().parse::<u64>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err("not allowed; give a whole number of seconds, at least 1, e.g. 60".into()),
    }
}

/// `--cpu`: one of this machine's online CPUs (the same check `rt.cpu` gets below).
fn cpu(s: &str) -> Result<usize, String> {
    let n = s.trim().parse::<usize>().map_err(|_| "not a CPU number; give one of this machine's CPUs, e.g. 1")?;
    taud::rt::check_cpu(n).map(|()| n)
}

/// `--ipc-instance`: the rule of `[ipc] instance`.
fn ipc_instance(s: &str) -> Result<String, String> {
    tau_config::ipc::check_instance(s).map(|()| s.to_string())
}

/// Creates the `--summary-json` file before the run, so that a path that cannot be written is refused at once.
fn create_summary(path: &Path) -> Result<File, String> {
    File::create(path).map_err(|e| {
        format!(
            "--summary-json {}: cannot create the file: {e}; give a path in an existing folder this user can write",
            path.display()
        )
    })
}

fn main() -> ExitCode {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return code(if e.use_stderr() { exit::CONFIG } else { exit::OK });
        }
    };
    logging::init(logging::Output::detect());
    if let (Some(fd), Some(parent)) = (args.gateway_fd, args.gateway_parent) {
        let instance = args.ipc_instance.as_deref().unwrap_or(tau_ipc::services::DEFAULT_INSTANCE);
        return code(taud::gateway::main(fd, parent, instance));
    }
    let mut cfg = match DaemonConfig::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("taud: {e}");
            return code(exit::CONFIG);
        }
    };
    if let Some(cpu) = args.cpu {
        cfg.tau.daemon.rt.cpu = Some(cpu);
    } else if let Some(Err(e)) = cfg.tau.daemon.rt.cpu.map(taud::rt::check_cpu) {
        // The file is valid on some machine (0 ..= 1023), not on this one: refused here, as `--cpu` is.
        eprintln!("taud: {}: `rt.cpu`: {e} (set rt.cpu accordingly, or override it with --cpu)", args.config.display());
        return code(exit::CONFIG);
    }
    if let Some(s) = args.run_seconds
        && s < cfg.period_ns as f64 * 1e-9
    {
        eprintln!(
            "taud: --run-seconds {s} is shorter than one control period ({} s, `[control] period_s`); give at least \
             that, or leave the option out to run until SIGINT/SIGTERM",
            cfg.period_ns as f64 * 1e-9
        );
        return code(exit::CONFIG);
    }
    if let Some(p) = args.priority {
        cfg.tau.daemon.rt.priority = p;
    }
    if let Some(i) = &args.ipc_instance {
        cfg.tau.daemon.ipc.instance = i.clone();
    }
    if args.no_ipc {
        cfg.tau.daemon.ipc.enabled = false;
    }
    if args.check {
        // Everything the run builds before its first cycle (the same `tau_setup::build`) except opening a CAN
        // interface: the gains for the period, the scenario and its hand, the walls, the control cycle, the
        // simulated device.
        let rig = match tau_setup::build(&cfg) {
            Ok(rig) => rig,
            Err(e) => {
                eprintln!("taud: {}: {e}", args.config.display());
                return code(exit::CONFIG);
            }
        };
        // Who may command: a configured group must exist on this machine (the run would refuse to start).
        if cfg.tau.daemon.ipc.enabled
            && let Err(e) = taud::ipc::access(&cfg)
        {
            eprintln!("taud: {e}");
            return code(exit::CONFIG);
        }
        let rt = &cfg.tau.daemon.rt;
        eprintln!(
            "taud: {} is valid (period {} ns, SCHED_FIFO {}, rt.required = {}, auto_arm = {})",
            args.config.display(),
            cfg.period_ns,
            rt.priority,
            rt.required,
            cfg.tau.daemon.safety.auto_arm
        );
        if let DevicePlan::Can(can) = &rig.device {
            let load = can.plan.bus_load();
            eprintln!(
                "taud: device: SocketCAN on {}, {} frames per {:.0} µs cycle, worst-case bus load {:.1} % \
                 (stuff bits included), budget {:.0} %",
                can.interface,
                load.frames_per_cycle(),
                load.period_s * 1e6,
                load.fraction() * 100.0,
                can.bus_load_budget * 100.0
            );
        }
        return code(exit::OK);
    }
    let link = Arc::new(tau_loop::Link::new());
    let wall_period_ns = TimeDilation::new(args.time_dilation).wall_period_ns(cfg.period_ns);
    if let Err(e) = shutdown::install(Arc::clone(&link), shutdown::force_wait(Duration::from_nanos(wall_period_ns))) {
        eprintln!("taud: cannot install the signal handler: {e}");
        return code(exit::FAILURE);
    }
    if let Some(seconds) = args.bench_seconds {
        return match taud::bench::bench(&cfg, seconds, !args.no_cyclictest, link) {
            Ok(_) => code(exit::OK),
            Err(e) => {
                tracing::error!("{e}");
                code(exit::FAILURE)
            }
        };
    }
    let summary = match args.summary_json.as_deref().map(|p| create_summary(p).map(|f| (p, f))).transpose() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("taud: {e}");
            return code(exit::CONFIG);
        }
    };
    // The latched fault survives restarts in the runtime directory (taud::fault).
    let fault_file = match taud::fault::file_for(&cfg.tau.daemon.ipc.instance) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("taud: {e}");
            return code(exit::FAILURE);
        }
    };
    let opts = RunOptions {
        run_seconds: args.run_seconds,
        time_dilation: args.time_dilation,
        auto_arm: args.auto_arm.then_some(true),
        supervisor: None,
        record: args.record.clone(),
        fault_file: Some(fault_file),
    };
    let outcome = taud::daemon::run(&cfg, &opts, link);
    if outcome.is_err()
        && let Some((path, _)) = &summary
    {
        // No summary: no file (rather than an empty one).
        let _ = std::fs::remove_file(path);
    }
    match outcome {
        Ok(o) => {
            if let Some((path, mut file)) = summary {
                let text = serde_json::to_string_pretty(&taud::daemon::summary_json(&o)).unwrap_or_default();
                if let Err(e) = file.write_all((text + "\n").as_bytes()) {
                    tracing::error!("cannot write the summary to {}: {e}", path.display());
                    return code(exit::FAILURE);
                }
            }
            notify::stopping(&format!("stopped in {} after {} cycles", o.mode, o.cycles));
            code(exit::OK)
        }
        Err(RunError::Rt(e @ taud::rt::RtError::Refused(_))) => {
            tracing::error!("{e}");
            code(exit::RT_REFUSED)
        }
        Err(e) => {
            tracing::error!("{e}");
            code(exit::FAILURE)
        }
    }
}
