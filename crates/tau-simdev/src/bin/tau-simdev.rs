//! `tau-simdev`: the six simulated TAU drives on a SocketCAN interface, in real time. Each period the plant
//! advances under the held torques; SYNCs are answered as they arrive. Events (watchdog trips, the plant leaving
//! its model) and, at the end, a summary are printed as `tau-simdev: key=value …` lines.
//!
//! ```text
//! tau-simdev --can config/can-classic.toml --interface vcan0 [--scenario config/scenarios/wall-push-10n.toml]
//!            [--fault drop@500+20]… [--duration-s 10]
//! ```
//!
//! Not here: the drives' logic (`tau_simdev::SimDrive`).

#![allow(clippy::print_stdout, reason = "events and the summary are this program's output")]

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use tau_can::{CanBus, Received, RxError, SocketBus};
use tau_simdev::fault::Fault;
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
    /// Advance the plant one period per SYNC answered instead of in real time (for an emulated machine, whose
    /// clock does not keep up with the plant); the watchdog still runs on the wall clock.
    #[arg(long)]
    lockstep: bool,
    /// The drive-side watchdog (s), overriding the file's `drive_watchdog_s` (an emulated machine's loop may
    /// take longer than the real one between torque frames).
    #[arg(long)]
    watchdog_s: Option<f64>,
    /// Stop after this long (s); without it, run until killed.
    #[arg(long)]
    duration_s: Option<f64>,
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

/// One received frame; in lockstep a SYNC, once answered, advances the plant one period.
fn handle(drive: &mut SimDrive, d: &tau_can::RxData, out: &mut Vec<tau_protocol::Frame>, lockstep: bool, t_s: f64) {
    let syncs = drive.stats().syncs;
    if let Some(e) = drive.on_frame(t_s, d, out) {
        event(t_s, &e);
    }
    if lockstep
        && drive.stats().syncs > syncs
        && let Some(e) = drive.advance()
    {
        event(t_s, &e);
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
    let setup = tau_cosim::Setup::load(&args.config)?;
    let scenario = args.scenario.as_deref().map(tau_cosim::Scenario::load).transpose()?;
    let plant = tau_simdev::plant(&setup, scenario.as_ref(), &settings.plan)?;
    let period_s = settings.plan.spec().period_s;
    let mut drive = SimDrive::new(settings.plan.clone(), plant, settings.drive_watchdog_s, args.faults.clone());
    let mut bus = SocketBus::open(&settings.interface)
        .with_context(|| format!("opening CAN interface `{}`", settings.interface))?;
    println!(
        "tau-simdev: start interface={} period_s={period_s} watchdog_s={} faults={}",
        settings.interface,
        settings.drive_watchdog_s,
        args.faults.len()
    );
    let start = Instant::now();
    let now_s = || start.elapsed().as_secs_f64();
    let mut next_tick_s = period_s;
    let mut out = Vec::with_capacity(4096);
    let (mut sent, mut send_failures, mut late_ticks) = (0u64, 0u64, 0u64);
    // Each pass: take every frame waiting (bounded), send what is due, then one plant period if it is time, else
    // wait for a frame until then. Frames are served between periods even when the plant runs slower than real
    // time (an emulated machine), so SYNCs are always answered promptly.
    loop {
        let now = now_s();
        if args.duration_s.is_some_and(|d| now >= d) {
            break;
        }
        for _ in 0..RECEIVE_BURST_MAX {
            match bus.try_recv() {
                Ok(Some(Received::Data(d))) => handle(&mut drive, &d, &mut out, args.lockstep, now_s()),
                Ok(Some(Received::Error { .. } | Received::Remote { .. })) => {}
                Ok(None) => break,
                Err(RxError::Down) => bail!("interface `{}` went down", settings.interface),
                Err(RxError::Other(n)) => bail!("receive failed (errno {n})"),
            }
        }
        drive.release_delayed(now_s(), &mut out);
        for f in out.drain(..) {
            match bus.send(&f) {
                Ok(()) => sent += 1,
                Err(_) => send_failures += 1,
            }
        }
        let now = now_s();
        if args.lockstep {
            if let Some(e) = drive.watchdog(now) {
                event(now, &e);
            }
        } else if now >= next_tick_s {
            if let Some(e) = drive.tick(now) {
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
        match bus.recv_timeout(wait) {
            Ok(Some(Received::Data(d))) => handle(&mut drive, &d, &mut out, args.lockstep, now_s()),
            Ok(Some(Received::Error { .. } | Received::Remote { .. }) | None) => {}
            Err(RxError::Down) => bail!("interface `{}` went down", settings.interface),
            Err(RxError::Other(n)) => bail!("receive failed (errno {n})"),
        }
    }
    let s = drive.stats();
    println!(
        "tau-simdev: summary t_s={:.3} syncs={} answers={} torque_frames={} stale_torque_frames={} other_frames={} \
         watchdog_trips={} ticks={} late_ticks={late_ticks} sent={sent} send_failures={send_failures}",
        now_s(),
        s.syncs,
        s.answers,
        s.torque_frames,
        s.stale_torque_frames,
        s.other_frames,
        s.watchdog_trips,
        s.ticks
    );
    Ok(())
}
