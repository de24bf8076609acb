//! `tau replay FILE [--config C]`: feeds a `taud --record` recording through the daemon's own loop and cycle
//! code offline (`tau_setup::replay`) and checks that every torque is bit-identical. Prints the outcome as JSON;
//! exit 0 identical, 1 with the first difference (also on stderr), 2 when the file or the configuration is not
//! the recording's, when the file was cut (the frames before the cut are replayed and compared first) or holds
//! no cycle. A recording of format version 2 (no footer) replays with a warning on stderr: a cut at a frame
//! boundary cannot be detected in it.
//!
//! Not here: the replay itself (`tau_setup::replay`), the format (`tau-record`).

use std::path::PathBuf;

use crate::{Failure, print_json};

/// `tau replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The recording (`taud --record FILE`).
    pub file: PathBuf,
    /// The configuration the daemon ran with.
    #[arg(long = "config", value_name = "FILE", default_value = tau_config::DEFAULT_PATH)]
    pub config: PathBuf,
}

/// Runs the replay.
pub fn run(args: ReplayArgs) -> Result<(), Failure> {
    let cfg = tau_setup::DaemonConfig::load(&args.config).map_err(|e| Failure::Input(e.to_string()))?;
    let report = tau_setup::replay::replay(&cfg, &args.file).map_err(|e| Failure::Input(e.to_string()))?;
    print_json(&serde_json::json!({
        "file": args.file,
        "config": args.config,
        "cycles": report.cycles,
        "torque_cycles": report.torque_cycles,
        "bit_identical": report.difference.is_none(),
        "first_difference": report.difference.as_ref().map(|d| serde_json::json!({
            "cycle": d.cycle, "field": d.field, "recorded": d.recorded, "replayed": d.replayed,
        })),
        "truncated": report.truncated,
        "warning": report.warning,
    }))?;
    // The warning first: it qualifies whatever follows, a difference or a cut included.
    if let Some(w) = report.warning.as_ref() {
        #[allow(clippy::print_stderr)]
        {
            eprintln!("tau: warning: {w}");
        }
    }
    if let Some(d) = report.difference {
        return Err(Failure::Other(anyhow::anyhow!(
            "{}: replay differs from the recording at {d} (after {} identical cycles)",
            args.file.display(),
            report.cycles - 1
        )));
    }
    if let Some(cut) = report.truncated {
        return Err(Failure::Input(format!(
            "{}: {cut}; the {} cycles before the cut replay bit-identical, but the run's end cannot be checked \
             (record the run again and stop the daemon with SIGTERM or --run-seconds)",
            args.file.display(),
            report.cycles
        )));
    }
    if report.cycles == 0 {
        return Err(Failure::Input(format!(
            "{}: the recording holds no cycle, so there is nothing to replay (the daemon stopped before its first \
             cycle); record a run of at least one cycle",
            args.file.display()
        )));
    }
    Ok(())
}
