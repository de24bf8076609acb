//! `tau-monitor`: attaches to a running `taud` through iceoryx2 shared memory (`tau-ipc`) and shows its state:
//! a live terminal view with keys for the commands, `--json` (one JSON object per state on stdout) or
//! `--csv FILE` (every state recorded). Waits for the daemon if it is not up yet and keeps reading across a
//! daemon restart.
//!
//! Not here: anything of the loop or the control code — this binary links `tau-ipc` only (checked by
//! `tests/attach.rs::links_tau_ipc_only`).

mod output;
mod tui;

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use tau_ipc::{Reader, ServiceNames, State};

/// Watch (and steer) a running taud.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The daemon's instance (service prefix).
    #[arg(long, default_value = tau_ipc::services::DEFAULT_INSTANCE)]
    instance: String,
    /// Print every state as one JSON object per line on stdout instead of the terminal view.
    #[arg(long, conflicts_with = "csv")]
    json: bool,
    /// Record every state into FILE as CSV (a header line, then one row per state) instead of the view.
    #[arg(long, value_name = "FILE")]
    csv: Option<std::path::PathBuf>,
    /// Stop after this many states (--json and --csv).
    #[arg(long)]
    count: Option<u64>,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tau-monitor: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let names = ServiceNames::new(&args.instance)?;
    let node = format!("tau-monitor-{}", std::process::id());
    let reader = Reader::<State>::new(names.clone(), &node, 256)?;
    if args.json {
        let out = std::io::stdout().lock();
        stream(reader, args.count, output::Sink::Json(out))
    } else if let Some(path) = &args.csv {
        let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(w, "{}", output::csv_header())?;
        stream(reader, args.count, output::Sink::Csv(w))
    } else {
        tui::run(reader, names, &node)
    }
}

/// Reads states for scripts, waiting for the daemon (and through its restarts), until `count` or a write
/// error (e.g. a closed pipe).
fn stream<W: Write>(mut reader: Reader<State>, count: Option<u64>, mut sink: output::Sink<W>) -> Result<()> {
    let mut written = 0u64;
    let mut waiting_since: Option<Instant> = None;
    loop {
        if !reader.connect()? {
            if waiting_since.is_none() {
                match reader.waiting_for() {
                    Some(why) if why != "DoesNotExist" => {
                        eprintln!("tau-monitor: waiting for the daemon's gateway (its state service: {why})")
                    }
                    _ => eprintln!("tau-monitor: waiting for the daemon (its state service does not exist yet)"),
                }
                waiting_since = Some(Instant::now());
            }
            std::thread::sleep(Duration::from_millis(100));
            continue;
        }
        let mut got = false;
        while let Some(state) = reader.receive()? {
            got = true;
            if sink.write(&state).is_err() {
                return Ok(()); // the reader went away (closed pipe)
            }
            written += 1;
            if count.is_some_and(|n| written >= n) {
                return sink.flush();
            }
        }
        if !got {
            sink.flush()?;
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}
