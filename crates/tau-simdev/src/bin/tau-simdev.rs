//! `tau-simdev`: the six simulated TAU drives on a SocketCAN interface, in real time. Each period the plant
//! advances under the held torques; SYNCs are answered as they arrive. Events (watchdog trips, the plant leaving
//! its model) and, at the end, a summary are printed as `tau-simdev: key=value …` lines.
//!
//! ```text
//! tau-simdev --can config/can-classic.toml --interface vcan0 [--scenario config/scenarios/wall-push-10n.toml]
//!            [--fault drop@500+20]… [--duration-s 10] [--lockstep] [--trace FILE]
//! ```
//!
//! In `--lockstep` the plant's periods are timed on the wall clock: every 100 periods an `event=steps` line
//! gives their mean, p99 and maximum so far (how slow the machine is: an emulated one takes tens of ms).
//!
//! Not here: the drives' logic (`tau_simdev::SimDrive`).

#![allow(clippy::print_stdout, reason = "events and the summary are this program's output")]

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use tau_can::{CanBus, Received, RxError, SocketBus};
use tau_simdev::fault::Fault;
use tau_simdev::lockstep::{self, SendCounts, StepTimes};
use tau_simdev::{DriveEvent, SimDrive};

/// The simulated TAU drives on a CAN interface.
#[derive(Parser, Debug)]
#[command(name = "tau-simdev")]
struct Args {
    /// The `[device.can]` file (frame plan, watchdog).
    #[arg(long, default_value = "config/can-classic.toml")]
    can: PathBuf,
    /// Interface, overriding the file's.
    #[arg(long)]
    interface: Option<String>,
    /// The device configuration (model, torque limits).
    #[arg(long, default_value = "config/tau.toml")]
    config: PathBuf,
    /// A co-simulation scenario: its hand pushes on the tool, its start offset places it.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// A fault to inject, `KIND[=VALUE]@FROM[+CYCLES]` (repeatable; see `tau_simdev::fault`).
    #[arg(long = "fault")]
    faults: Vec<Fault>,
    /// Advance the plant exactly one period per SYNC instead of in real time (for an emulated machine, whose
    /// clock does not keep up with the plant): the SYNC's answer goes on the bus first, then the period is
    /// integrated (`tau_simdev::lockstep`); the watchdog still runs on the wall clock.
    #[arg(long)]
    lockstep: bool,
    /// The drive-side watchdog (s), overriding the file's `drive_watchdog_s` (an emulated machine's loop may
    /// take longer than the real one between torque frames).
    #[arg(long)]
    watchdog_s: Option<f64>,
    /// Stop after this long (s); without it, run until killed.
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write `t_s,penetration_m` after every plant period to this file (plant time; the true TCP's penetration
    /// into the deepest of the scenario's walls, as the co-simulation reports it). Needs `--scenario` with walls.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
}

/// Plant periods between two `event=steps` lines.
const STEP_REPORT_EVERY: usize = 100;

/// The `--trace` file: the true penetration after every plant period, one line each, unbuffered (the process is
/// usually killed at the end of a test).
struct Trace {
    file: std::fs::File,
    walls: Vec<tau_haptics::Wall>,
}

impl Trace {
    fn open(path: &std::path::Path, scenario: Option<&tau_setup::Scenario>, setup: &tau_setup::Setup) -> Result<Trace> {
        let scenario = scenario.context("--trace needs --scenario (its walls define the penetration)")?;
        let origin = setup.origin().position_m;
        let walls = scenario
            .wall
            .iter()
            .map(|w| w.to_world(&origin))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow::anyhow!("--scenario {}: wall: {e}", scenario.name))?;
        if walls.is_empty() {
            bail!("--trace: the scenario `{}` has no [[wall]] to measure penetration against", scenario.name);
        }
        let mut file =
            std::fs::File::create(path).with_context(|| format!("--trace: cannot create {}", path.display()))?;
        writeln!(file, "t_s,penetration_m")?;
        Ok(Trace { file, walls })
    }

    fn write(&mut self, drive: &SimDrive) -> Result<()> {
        let p = drive.plant();
        let tcp = p.tcp().position_m;
        let pen = self.walls.iter().map(|w| w.penetration_m(&tcp)).fold(f64::NEG_INFINITY, f64::max);
        writeln!(self.file, "{:.6},{pen:.9e}", p.time_s()).context("--trace: write failed")
    }
}

/// Frames taken per pass before the plant gets its period.
const RECEIVE_BURST_MAX: usize = 256;
/// How far the plant may fall behind real time before it skips ahead (periods).
const LATE_PERIODS_MAX: f64 = 5.0;

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tau-simdev: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn event(t_s: f64, e: &DriveEvent) {
    match e {
        DriveEvent::WatchdogTripped { since_torque_s, held_nm } => println!(
            "tau-simdev: event=watchdog t_s={t_s:.4} since_torque_ms={:.2} held_nm_max={:.4}",
            since_torque_s * 1e3,
            held_nm.iter().fold(0.0f64, |m, t| m.max(t.abs()))
        ),
        DriveEvent::WatchdogReleased => println!("tau-simdev: event=watchdog-released t_s={t_s:.4}"),
        DriveEvent::PlantStopped => println!("tau-simdev: event=plant-stopped t_s={t_s:.4}"),
    }
}

/// What one pass of the loop works with.
struct Server {
    drive: SimDrive,
    bus: SocketBus,
    out: Vec<tau_protocol::Frame>,
    counts: SendCounts,
    lockstep: bool,
    steps: StepTimes,
    trace: Option<Trace>,
}

impl Server {
    /// One received frame; in lockstep a SYNC's answer goes on the bus, then the plant takes one period.
    fn handle(&mut self, d: &tau_can::RxData, t_s: f64) -> Result<()> {
        if !self.lockstep {
            if let Some(e) = self.drive.on_frame(t_s, d, &mut self.out) {
                event(t_s, &e);
            }
            return Ok(());
        }
        let (e, step_s) =
            lockstep::lockstep_frame(&mut self.drive, &mut self.bus, d, &mut self.out, t_s, &mut self.counts);
        if let Some(e) = e {
            event(t_s, &e);
        }
        if let Some(s) = step_s {
            self.after_step(s)?;
        }
        Ok(())
    }

    fn after_step(&mut self, step_s: f64) -> Result<()> {
        self.steps.record(step_s);
        if self.steps.len().is_multiple_of(STEP_REPORT_EVERY) {
            println!("tau-simdev: event=steps {}", self.steps.summary());
        }
        if let Some(t) = &mut self.trace {
            t.write(&self.drive)?;
        }
        Ok(())
    }
}

fn run(args: Args) -> Result<()> {
    let mut settings = tau_config::can::load_can(&args.can)?;
    if let Some(i) = args.interface {
        settings.interface = i;
    }
    if let Some(w) = args.watchdog_s {
        if !(w > 0.0 && w <= 10.0) {
            bail!("--watchdog-s {w}: must be in (0, 10] s");
        }
        settings.drive_watchdog_s = w;
    }
    let setup = tau_setup::Setup::load(&args.config)?;
    let scenario = args.scenario.as_deref().map(tau_setup::Scenario::load).transpose()?;
    let plant = tau_simdev::plant(&setup, scenario.as_ref(), &settings.plan)?;
    let period_s = settings.plan.spec().period_s;
    // Held by the simulated user until the first torque (as the in-process simulated device): the daemon's
    // auto_arm needs a still device.
    let drive =
        SimDrive::new(settings.plan.clone(), plant, settings.drive_watchdog_s, args.faults.clone()).held_until_torque();
    let trace = args.trace.as_deref().map(|p| Trace::open(p, scenario.as_ref(), &setup)).transpose()?;
    let bus = SocketBus::open(&settings.interface)
        .with_context(|| format!("opening CAN interface `{}`", settings.interface))?;
    println!(
        "tau-simdev: start interface={} period_s={period_s} watchdog_s={} faults={} lockstep={}",
        settings.interface,
        settings.drive_watchdog_s,
        args.faults.len(),
        args.lockstep
    );
    let mut sv = Server {
        drive,
        bus,
        out: Vec::with_capacity(4096),
        counts: SendCounts::default(),
        lockstep: args.lockstep,
        steps: StepTimes::default(),
        trace,
    };
    let start = Instant::now();
    let now_s = || start.elapsed().as_secs_f64();
    let mut next_tick_s = period_s;
    let mut late_ticks = 0u64;
    // Each pass: take every frame waiting (bounded), send what is due, then one plant period if it is time, else
    // wait for a frame until then. Frames are served between periods even when the plant runs slower than real
    // time (an emulated machine), so SYNCs are always answered promptly.
    loop {
        let now = now_s();
        if args.duration_s.is_some_and(|d| now >= d) {
            break;
        }
        for _ in 0..RECEIVE_BURST_MAX {
            match sv.bus.try_recv() {
                Ok(Some(Received::Data(d))) => sv.handle(&d, now_s())?,
                Ok(Some(Received::Error { .. } | Received::Remote { .. })) => {}
                Ok(None) => break,
                Err(RxError::Down) => bail!("interface `{}` went down", settings.interface),
                Err(RxError::Other(n)) => bail!("receive failed (errno {n})"),
            }
        }
        sv.drive.release_delayed(now_s(), &mut sv.out);
        lockstep::flush(&mut sv.bus, &mut sv.out, &mut sv.counts);
        let now = now_s();
        if args.lockstep {
            if let Some(e) = sv.drive.watchdog(now) {
                event(now, &e);
            }
        } else if now >= next_tick_s {
            if let Some(e) = sv.drive.tick(now) {
                event(now, &e);
            }
            next_tick_s += period_s;
            if now - next_tick_s > LATE_PERIODS_MAX * period_s {
                // Far behind (an emulated machine): skip ahead rather than run the plant in a burst.
                late_ticks += 1;
                next_tick_s = now + period_s;
            }
            continue;
        }
        let wait = if args.lockstep {
            Duration::from_secs_f64(period_s)
        } else {
            Duration::from_secs_f64((next_tick_s - now).clamp(0.0, period_s))
        };
        match sv.bus.recv_timeout(wait) {
            Ok(Some(Received::Data(d))) => sv.handle(&d, now_s())?,
            Ok(Some(Received::Error { .. } | Received::Remote { .. }) | None) => {}
            Err(RxError::Down) => bail!("interface `{}` went down", settings.interface),
            Err(RxError::Other(n)) => bail!("receive failed (errno {n})"),
        }
    }
    let s = sv.drive.stats();
    println!(
        "tau-simdev: summary t_s={:.3} syncs={} answers={} torque_frames={} stale_torque_frames={} other_frames={} \
         watchdog_trips={} ticks={} late_ticks={late_ticks} sent={} send_failures={} {}",
        now_s(),
        s.syncs,
        s.answers,
        s.torque_frames,
        s.stale_torque_frames,
        s.other_frames,
        s.watchdog_trips,
        s.ticks,
        sv.counts.sent,
        sv.counts.failures,
        sv.steps.summary()
    );
    Ok(())
}
