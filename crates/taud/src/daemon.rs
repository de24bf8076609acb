//! The daemon's run, wired: the device and the control cycle that `tau_setup::build` makes from the configuration
//! (the in-process simulated TAU, or the drives over SocketCAN, whose interface is opened here) →
//! `tau_loop::Driver` on the real-time thread; with `[ipc]
//! enabled` the state publisher on the other end of the ring (tapping all telemetry on to the supervisor) and the
//! command server, whose queue the loop empties at each cycle boundary (`ipc.rs`); without, the supervisor on the
//! ring directly; the real-time report logged once; a summary at the end. `main` and the tests call [`run`].
//!
//! Not here: argument parsing and exit codes (`main.rs`), signal installation (`shutdown.rs`, from `main`).

use std::path::PathBuf;
use std::sync::Arc;

use tau_device::{Device, DisableOnPanic, JOINTS};
use tau_loop::{Clock, Driver, Link, LoopCore, Mode, Phase, StepEnd, Timing};
use tau_record::RecordingDevice;

use tau_protocol::CanSettings;
use tau_setup::{DaemonConfig, DevicePlan, HapticCycle, Rig, SetupError, SimPlan, TimeDilation};

use crate::clock::MonotonicClock;
use crate::ipc::{self, IpcReport};
use crate::lock;
use crate::record::{self, LoopHooks, RecordReport, RecordSetupError, Recorder};
use crate::rt::{self, RtError, RtReport};
use crate::supervisor::{self, SupervisorConfig, SupervisorReport, us};

/// Options of one run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Stop by itself after this long (s); `None`: until a signal.
    pub run_seconds: Option<f64>,
    /// Time dilation for an emulated host (`taud --time-dilation N`; 0 or 1: none): see [`TimeDilation`].
    pub time_dilation: u32,
    /// Override `safety.auto_arm`.
    pub auto_arm: Option<bool>,
    /// Supervisor settings (`None`: defaults).
    pub supervisor: Option<SupervisorConfig>,
    /// Record every cycle to this file (`taud --record`).
    pub record: Option<PathBuf>,
    /// Keep the latched fault in this file across restarts and start latched in the fault it holds
    /// (`taud`: `fault::file_for`; `None`: not kept).
    pub fault_file: Option<PathBuf>,
}

/// What a run did.
#[derive(Debug)]
pub struct RunOutcome {
    /// How the loop ended.
    pub end: StepEnd,
    /// The real-time set-up report.
    pub report: RtReport,
    /// The loop's own per-phase histograms (every cycle).
    pub timing: Timing,
    /// Cycles run.
    pub cycles: u64,
    /// Deadline overruns and periods skipped.
    pub overruns: u64,
    /// Periods skipped by the overrun policy.
    pub skipped: u64,
    /// The mode at the end.
    pub mode: Mode,
    /// Torques the device commanded at the end (zero after a stop).
    pub final_torques_nm: [f64; JOINTS],
    /// Whether the device was enabled at the end.
    pub device_enabled: bool,
    /// The simulated TCP's true penetration into the deepest wall at the end (m); `None` without walls.
    pub true_penetration_m: Option<f64>,
    /// What the supervisor saw.
    pub supervisor: SupervisorReport,
    /// What the inter-process interface did (`None`: `[ipc] enabled = false`).
    pub ipc: Option<IpcReport>,
    /// IPC commands the cycle function applied and refused at cycle boundaries.
    pub commands_applied: (u64, u64),
    /// The virtual walls at the end.
    pub walls_at_end: usize,
    /// What the recorder did (`None`: not recording).
    pub record: Option<RecordReport>,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The real-time set-up was refused or the thread could not be spawned.
    #[error(transparent)]
    Rt(#[from] RtError),
    /// A thread could not be spawned or panicked.
    #[error("{0}")]
    Thread(String),
    /// The device or the control cycle could not be built from the configuration.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The CAN interface could not be opened.
    #[error(
        "{}: [device.can] interface `{interface}`: cannot open it: {source} (is the interface up? `ip link set \
         {interface} up type can bitrate {bitrate_bps}`; in a VM without CAN hardware: `ip link add dev vcan0 type \
         vcan`)",
        file.display()
    )]
    CanOpen {
        /// The configuration file.
        file: PathBuf,
        /// The interface.
        interface: String,
        /// Its nominal bit rate (bit/s).
        bitrate_bps: u32,
        /// Why.
        source: std::io::Error,
    },
    /// The inter-process interface could not be started.
    #[error("[ipc]: {0}")]
    Ipc(#[from] tau_ipc::IpcError),
    /// The recording could not be started.
    #[error(transparent)]
    Record(#[from] RecordSetupError),
    /// The IPC runtime folder is not private, or another daemon holds this instance or device.
    #[error("{0}")]
    Exclusive(String),
    /// The fault file kept from an earlier run could not be read.
    #[error("{0}")]
    FaultFile(String),
}

struct LoopResult<D> {
    end: StepEnd,
    core: LoopCore,
    dev: RecordingDevice<D>,
    cycle: HapticCycle,
    overruns: u64,
    skipped: u64,
}

/// Runs the daemon against the configured device until `link` asks it to stop (or `run_seconds` pass).
pub fn run(cfg: &DaemonConfig, opts: &RunOptions, link: Arc<Link>) -> Result<RunOutcome, RunError> {
    let (locks, lock_dir) = take_locks(cfg)?;
    let Rig { cycle, walls, device } = tau_setup::build(cfg)?;
    match device {
        DevicePlan::Sim(SimPlan { device, scenario }) => {
            match &scenario {
                Some(sc) => tracing::info!(
                    "device: simulated TAU, scenario {} ({}), {} wall(s)",
                    sc.name,
                    sc.description,
                    walls.len()
                ),
                None => tracing::info!("device: simulated TAU, no scenario (no hand), {} wall(s)", walls.len()),
            }
            let out = run_device(cfg, opts, link, device, cycle, move |d| SimPlan::true_penetration_m(d, &walls));
            drop(locks);
            out
        }
        DevicePlan::Can(settings) => {
            let can_lock = lock::acquire(
                &lock_dir.join(format!("can-{}.lock", settings.interface)),
                &format!("CAN interface {}", settings.interface),
            )
            .map_err(RunError::Exclusive)?;
            let device = open_can(cfg, &settings)?;
            let load = settings.plan.bus_load();
            tracing::info!(
                "device: SocketCAN on {}, {} frames per cycle, worst-case bus load {:.1} % (budget {:.0} %), {} wall(s)",
                settings.interface,
                load.frames_per_cycle(),
                load.fraction() * 100.0,
                settings.bus_load_budget * 100.0,
                walls.len()
            );
            let out = run_device(cfg, opts, link, device, cycle, |d: &tau_can::CanDevice<tau_can::SocketBus>| {
                tracing::info!("CAN device counters: {:?}", d.stats());
                None
            });
            drop((locks, can_lock));
            out
        }
    }
}

/// The IPC runtime folder checked (private to the daemon's user and, on purpose, its group) and this instance's
/// lock taken: before anything is built, so that a second daemon fails at once.
fn take_locks(cfg: &DaemonConfig) -> Result<(lock::HeldLock, PathBuf), RunError> {
    let instance = &cfg.tau.daemon.ipc.instance;
    // With IPC, the lock sits beside the command socket (the instance's identity for its clients); without, in
    // the runtime directory (systemd's, or a test's).
    let dir = if cfg.tau.daemon.ipc.enabled {
        let root = tau_ipc::IpcRoot::get();
        root.check_for_daemon().map_err(|e| RunError::Exclusive(format!("[ipc]: {e}")))?;
        root.dir.clone()
    } else {
        crate::runtime_dir::runtime_dir().map_err(RunError::Exclusive)?
    };
    let held = lock::acquire(&dir.join(format!("{instance}.lock")), &format!("IPC instance {instance:?}"))
        .map_err(RunError::Exclusive)?;
    tracing::info!("runtime folder {}: instance {instance:?} locked", dir.display());
    Ok((held, dir))
}

/// Opens the configured CAN interface (the one thing `--check` does not do).
fn open_can(cfg: &DaemonConfig, settings: &CanSettings) -> Result<tau_can::CanDevice<tau_can::SocketBus>, RunError> {
    tau_can::open(settings).map_err(|source| RunError::CanOpen {
        file: cfg.tau.source.clone(),
        interface: settings.interface.clone(),
        bitrate_bps: settings.plan.spec().nominal_bitrate_bps,
        source,
    })
}

/// The run over one device; `after` gives the true penetration (m) from the device once the loop ended (`None`:
/// not known, e.g. real drives).
fn run_device<D: Device + Send + 'static>(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    link: Arc<Link>,
    dev: D,
    mut cycle: HapticCycle,
    after: impl FnOnce(&D) -> Option<f64>,
) -> Result<RunOutcome, RunError> {
    let s = &cfg.tau.daemon;
    let dilation = TimeDilation::new(opts.time_dilation);
    let mut loop_settings = dilation.loop_settings(cfg.loop_settings());
    if let Some(a) = opts.auto_arm {
        loop_settings.auto_arm = a;
    }
    // Every device runs wrapped, so that a recording knows what each call returned (a few byte stores a cycle).
    let mut dev = RecordingDevice::new(dev);
    let record_header = match &opts.record {
        Some(path) => Some((path, record::header(cfg, &loop_settings, dilation.factor())?)),
        None => None,
    };
    let period_ns = cfg.period_ns;
    let period_s = period_ns as f64 * 1e-9;
    // Simulated seconds under time dilation: cycles of the control period.
    let max_cycles = opts.run_seconds.map(|t| (t / period_s).round() as u64);
    let wall_period_ns = dilation.wall_period_ns(period_ns);
    if dilation.factor() > 1 {
        tracing::warn!(
            "time dilation {}: the loop runs every {:.3} ms of wall clock for a {:.3} ms control period \
             (an emulated host only: a real device would see a {} times slower loop)",
            dilation.factor(),
            wall_period_ns as f64 * 1e-6,
            period_s * 1e3,
            dilation.factor()
        );
    }
    // A fault latched by an earlier run: the loop starts in it (fault.rs).
    let restored =
        opts.fault_file.as_deref().map(crate::fault::load).transpose().map_err(RunError::FaultFile)?.flatten();
    let start_in = restored.as_ref().and_then(crate::fault::LatchedFault::fault_cause);
    let mut sup_cfg = opts.supervisor.clone().unwrap_or_default();
    sup_cfg.faults = crate::fault::Keeper::new(opts.fault_file.clone(), restored);
    let (mut tx, rx) = tau_loop::ring::ring(s.rt.ring_capacity);
    // The publisher (and its shared memory) before the loop's mlockall(MCL_CURRENT | MCL_FUTURE): locked too.
    let (ipc, records, cmd_rx) = if s.ipc.enabled {
        let started = ipc::start(cfg, rx, s.rt.ring_capacity, cycle.walls().len())?;
        tracing::info!(
            "ipc: gateway process for {0}/state, {0}/stats, {0}/faults (iceoryx2 0.10.0); commands on {1}",
            s.ipc.instance,
            tau_ipc::IpcRoot::get().command_socket(&s.ipc.instance).display()
        );
        (Some(started.ipc), started.records, Some(started.commands))
    } else {
        tracing::info!("ipc: off ([ipc] enabled = false)");
        (None, rx, None)
    };
    let sup = supervisor::spawn(records, Arc::clone(&link), sup_cfg)
        .map_err(|e| RunError::Thread(format!("cannot spawn the supervisor: {e}")))?;

    let (record_tx, recorder) = match record_header {
        Some((path, header)) => {
            let (tx, rx) = tau_loop::ring::ring(record::RECORD_RING);
            let recorder = match Recorder::start(path, header, rx) {
                Ok(r) => r,
                Err(e) => {
                    link.mark_zeroed(); // nothing ran: let the supervisor go
                    if let Some(i) = ipc {
                        i.stop();
                    }
                    let _ = sup.join();
                    return Err(e.into());
                }
            };
            tracing::info!("recording every cycle to {} (config hash {:016x})", path.display(), header.config_hash);
            (Some(tx), Some(recorder))
        }
        None => (None, None),
    };

    let rt_link = Arc::clone(&link);
    let started = rt::start(&s.rt, move || {
        let clock = MonotonicClock;
        let mut core = match start_in {
            Some(cause) => LoopCore::start_faulted(loop_settings, cause),
            None => LoopCore::new(loop_settings),
        };
        let mut driver = Driver::new(wall_period_ns, clock.now_ns());
        let mut guarded = DisableOnPanic::new(&mut dev);
        // The cycle boundary: queued IPC commands in (at most COMMANDS_PER_CYCLE_MAX), the recorded frame out; no
        // allocation, no lock.
        let mut hooks = LoopHooks::new(cmd_rx, record_tx);
        let end =
            driver.run_with(&mut core, &mut *guarded, &mut cycle, &clock, &rt_link, &mut tx, max_cycles, &mut hooks);
        drop(guarded);
        let (overruns, skipped) = (driver.scheduler().overruns(), driver.scheduler().skipped());
        LoopResult { end, core, dev, cycle, overruns, skipped }
    });
    let thread = match started {
        Ok(t) => t,
        Err(e) => {
            link.mark_zeroed(); // nothing ran: let the supervisor go
            if let Some(i) = ipc {
                i.stop();
            }
            if let Some(r) = recorder {
                let _ = r.finish();
            }
            let _ = sup.join();
            return Err(e.into());
        }
    };
    let report = thread.report.clone();
    if report.complete() {
        tracing::info!("real-time: {report}");
    } else {
        tracing::warn!("real-time set-up incomplete, running degraded (rt.required = false): {}", report.problems());
    }
    let joined = thread.join();
    link.mark_zeroed();
    // After the loop returned: the publisher's final drain feeds the supervisor's tap, then the supervisor ends.
    let ipc = ipc.map(ipc::Ipc::stop);
    let supervisor = sup.join().map_err(|_| RunError::Thread("the supervisor panicked".into()))?;
    let record = recorder.map(Recorder::finish).transpose().map_err(RunError::Thread)?;
    let r = joined.map_err(RunError::Thread)?;
    let outcome = RunOutcome {
        end: r.end,
        report,
        timing: r.core.timing().clone(),
        cycles: r.core.cycles(),
        overruns: r.overruns,
        skipped: r.skipped,
        mode: r.core.mode(),
        final_torques_nm: r.dev.commanded_torques_nm(),
        device_enabled: r.dev.inner().is_enabled(),
        true_penetration_m: after(r.dev.inner()),
        supervisor,
        ipc,
        commands_applied: r.cycle.command_counts(),
        walls_at_end: r.cycle.walls().len(),
        record,
    };
    log_summary(&outcome);
    Ok(outcome)
}

/// The run as JSON (`taud --summary-json FILE`): what a test or a script checks after the process ended. Units
/// are in the keys.
pub fn summary_json(o: &RunOutcome) -> serde_json::Value {
    let phase = |s: tau_loop::Summary| serde_json::json!({ "count": s.count, "p50_ns": s.p50_ns, "p99_ns": s.p99_ns, "p999_ns": s.p999_ns, "max_ns": s.max_ns });
    let mut timing = serde_json::Map::new();
    for p in Phase::ALL {
        timing.insert(p.name().to_string(), phase(o.timing.phase(p).summary()));
    }
    timing.insert("compute".into(), phase(o.supervisor.compute.summary()));
    let last = o.supervisor.last_applying;
    serde_json::json!({
        "end": format!("{:?}", o.end),
        "mode": o.mode.to_string(),
        "cycles": o.cycles,
        "overruns": o.overruns,
        "final_torques_nm": o.final_torques_nm,
        "torque_nm_abs_max": o.supervisor.torque_nm_abs_max,
        "device_enabled": o.device_enabled,
        "transitions": o.supervisor.transitions.iter().map(|(c, m)| serde_json::json!([c, m.to_string()])).collect::<Vec<_>>(),
        "contact_window": o.supervisor.contact_window.map(|w| serde_json::json!({
            "cycles": w.cycles, "penetration_m": w.penetration_m, "force_n": w.force_n,
        })),
        "last_applied": last.map(|r| serde_json::json!({
            "cycle": r.cycle, "mode": Mode::from_codes(r.mode, (r.fault, r.fault_detail)).map(|m| m.to_string()),
            "penetration_m": r.penetration_m, "force_n": r.force_n, "torque_nm": r.torque_nm,
        })),
        "true_penetration_m": o.true_penetration_m,
        "records": o.supervisor.records,
        "dropped": o.supervisor.dropped,
        "real_time_complete": o.report.complete(),
        "ipc": o.ipc.map(|i| serde_json::json!({
            "published": i.gateway.publisher.published,
            "publish_failed": i.gateway.publisher.publish_failed,
            "ring_dropped": i.ring_dropped,
            "fault_events": i.gateway.publisher.fault_events,
            "stats_published": i.gateway.publisher.stats_published,
            "gateway_sent": i.gateway.sent,
            "gateway_dropped": i.gateway.dropped,
            "gateway_starts": i.gateway.starts,
            "gateway_deaths": i.gateway.deaths,
            "commands_accepted": i.server.accepted,
            "commands_rejected": i.server.rejected,
            "commands_busy": i.server.busy,
            "command_peers_refused": i.server.refused_peers,
        })),
        "commands_applied": o.commands_applied.0,
        "commands_refused_at_boundary": o.commands_applied.1,
        "walls_at_end": o.walls_at_end,
        "record": o.record,
        "timing": timing,
    })
}

/// The exit summary (info): counts and per-phase quantiles from the loop's own histograms.
pub fn log_summary(o: &RunOutcome) {
    tracing::info!(
        "stopped ({:?}) in {} after {} cycles: {} overruns ({} periods skipped), {} records to the supervisor, {} dropped",
        o.end,
        o.mode,
        o.cycles,
        o.overruns,
        o.skipped,
        o.supervisor.records,
        o.supervisor.dropped
    );
    tracing::info!(
        "final torque command {:?} N·m, device {}",
        o.final_torques_nm,
        if o.device_enabled { "enabled" } else { "disabled" }
    );
    let c = o.supervisor.compute.summary();
    tracing::info!(
        "  {:<8} p50 {:>9} p99 {:>9} p99.9 {:>9} max {:>9}   (cycle less write + sync: the loop's own work)",
        "compute",
        us(c.p50_ns),
        us(c.p99_ns),
        us(c.p999_ns),
        us(c.max_ns)
    );
    for p in Phase::ALL {
        let s = o.timing.phase(p).summary();
        tracing::info!(
            "  {:<8} p50 {:>9} p99 {:>9} p99.9 {:>9} max {:>9}",
            p.name(),
            us(s.p50_ns),
            us(s.p99_ns),
            us(s.p999_ns),
            us(s.max_ns)
        );
    }
}
