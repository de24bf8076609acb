//! `tau replay FILE`: a recording of `taud --record` fed through the same loop and cycle code offline
//! (`tau_loop::LoopCore` + the [`crate::HapticCycle`] that [`crate::build`] builds for the daemon), over a
//! `tau_record::ReplayDevice` that answers every device call as the live device did, with the recorded loop
//! requests and IPC commands applied at the same cycle boundaries. Every torque written (and the torque asked
//! for, the mode and the fault) must be bit-identical; the first difference is reported with its cycle.
//!
//! Not here: the file format (`tau-record`), the recording (`taud`'s `record.rs`), the command line (`tau`).

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use tau_loop::{CycleInput, LoopCore, ManualClock, Mode};
use tau_record::{Frame, RecordError, RecordReader, ReplayDevice, commands_of, first_difference};

use crate::config::DaemonConfig;
use crate::cycle::CycleCommand;
use crate::dilation::TimeDilation;
use crate::hash::{HashError, config_hash};
use crate::{SetupError, build};

/// What differs first between the recording and the replay.
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    /// The cycle (as recorded).
    pub cycle: u64,
    /// What differs: `torque_nm[j]`, `torque_request_nm[j]`, `mode`.
    pub field: String,
    /// The recorded value.
    pub recorded: String,
    /// The replayed value.
    pub replayed: String,
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cycle {}: {} recorded {}, replayed {}", self.cycle, self.field, self.recorded, self.replayed)
    }
}

/// The outcome of a replay.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// Cycles replayed (up to and including a difference).
    pub cycles: u64,
    /// Cycles whose torques were non-zero (a replay of only zeros proves little).
    pub torque_cycles: u64,
    /// The first difference; `None`: bit-identical.
    pub difference: Option<Difference>,
    /// The recording was cut (the daemon was killed or a write failed): inside a frame, or (format version 3)
    /// at a frame boundary without the footer. The frames before the cut replayed; the run's end is missing.
    pub truncated: Option<String>,
    /// The recording's format cannot tell a cut at a frame boundary from a complete file (version 2, no
    /// footer): what replayed is all the file holds, but maybe not all of the run.
    pub warning: Option<String>,
}

/// Why a recording could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be opened.
    #[error("{path}: cannot open the recording: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a readable recording.
    #[error("{path}: {source}")]
    Format {
        /// The file.
        path: PathBuf,
        /// Why.
        source: RecordError,
    },
    /// Another configuration.
    #[error(
        "{path}: recorded with another configuration (hash {recorded:016x}; {config} and the files it names hash to \
         {now:016x}): pass the configuration the daemon ran with (`--config`), unchanged, with the same gain file \
         and scenario"
    )]
    Config {
        /// The file.
        path: PathBuf,
        /// The configuration given.
        config: PathBuf,
        /// The recording's hash.
        recorded: u64,
        /// This configuration's.
        now: u64,
    },
    /// A frame is missing (the recorder's ring was full).
    #[error(
        "{path}: frame {index} is cycle {found}, expected cycle {expected}: the recorder dropped frames there (its \
         ring was full), so the run cannot be replayed past cycle {last}"
    )]
    Gap {
        /// The file.
        path: PathBuf,
        /// The frame's index.
        index: u64,
        /// Its cycle.
        found: u64,
        /// The cycle expected.
        expected: u64,
        /// The last cycle replayed.
        last: u64,
    },
    /// A recorded command no command has.
    #[error("{path}: frame {index} (cycle {cycle}): command kind {kind} is not a command this daemon knows")]
    Command {
        /// The file.
        path: PathBuf,
        /// The frame's index.
        index: u64,
        /// Its cycle.
        cycle: u64,
        /// The kind code.
        kind: u32,
    },
    /// The cycle could not be built from the configuration.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// A file the hash covers could not be read.
    #[error(transparent)]
    Hash(#[from] HashError),
}

fn bits(x: f64) -> String {
    format!("{x:e} N·m (bits {:#018x})", x.to_bits())
}

/// The first output of `replayed` that differs from the recorded `frame`.
fn compare(frame: &Frame, replayed: &tau_loop::Telemetry) -> Option<Difference> {
    let at = |field: String, recorded: String, replayed: String| {
        Some(Difference { cycle: frame.cycle, field, recorded, replayed })
    };
    if let Some((j, a, b)) = first_difference(&frame.torque_nm, &replayed.torque_nm) {
        return at(format!("torque_nm[{j}]"), bits(a), bits(b));
    }
    if let Some((j, a, b)) = first_difference(&frame.torque_request_nm, &replayed.torque_request_nm) {
        return at(format!("torque_request_nm[{j}]"), bits(a), bits(b));
    }
    let mode = |m: u8, f: u8, d: u8| Mode::from_codes(m, (f, d)).map_or(format!("code {m}/{f}/{d}"), |m| m.to_string());
    if (frame.mode, frame.fault, frame.fault_detail) != (replayed.mode, replayed.fault, replayed.fault_detail) {
        return at(
            "mode".into(),
            mode(frame.mode, frame.fault, frame.fault_detail),
            mode(replayed.mode, replayed.fault, replayed.fault_detail),
        );
    }
    None
}

/// Replays the recording at `path` with the configuration `cfg` (the one the daemon ran with).
///
/// # Errors
/// [`ReplayError`]: the file, its configuration hash, a gap, an unknown command, the cycle's construction.
pub fn replay(cfg: &DaemonConfig, path: &Path) -> Result<ReplayReport, ReplayError> {
    let file = File::open(path).map_err(|source| ReplayError::Open { path: path.to_path_buf(), source })?;
    let format = |source| ReplayError::Format { path: path.to_path_buf(), source };
    let mut reader = RecordReader::new(BufReader::new(file)).map_err(format)?;
    let header = reader.header();
    let now = config_hash(cfg)?;
    if header.config_hash != now {
        return Err(ReplayError::Config {
            path: path.to_path_buf(),
            config: cfg.tau.source.clone(),
            recorded: header.config_hash,
            now,
        });
    }
    let mut settings = TimeDilation::new(header.time_dilation).loop_settings(cfg.loop_settings());
    settings.auto_arm = header.auto_arm;
    // A recording from before automatic arming waited for the stillness check replays with the rule it ran with.
    settings.auto_arm_without_stillness = !header.auto_arm_waits_still;
    let mut core = LoopCore::new(settings);
    // The cycle function exactly as the daemon builds it for `cfg`'s device (no device is opened).
    let mut cycle = build(cfg)?.cycle;
    let mut dev = ReplayDevice::new();
    let clock = ManualClock::new(0); // only the phase timings read the clock
    let warning = (!reader.detects_cuts()).then(|| {
        format!(
            "{}: format version {} has no footer, so a recording cut at a frame boundary cannot be told from a \
             complete one: the cycles replayed are all the file holds, maybe not the whole run (recordings of \
             format {} and later close with a footer)",
            path.display(),
            reader.version(),
            tau_record::FORMAT_VERSION
        )
    });
    let mut report = ReplayReport { cycles: 0, torque_cycles: 0, difference: None, truncated: None, warning };
    loop {
        // No gap so far: the frame's index in the file is the number of cycles replayed.
        let index = core.cycles();
        let frame = match reader.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e @ (RecordError::Truncated { .. } | RecordError::Cut { .. })) => {
                report.truncated = Some(e.to_string());
                break;
            }
            Err(e) => return Err(format(e)),
        };
        let expected = index + 1;
        if frame.cycle != expected {
            return Err(ReplayError::Gap {
                path: path.to_path_buf(),
                index,
                found: frame.cycle,
                expected,
                last: index,
            });
        }
        for c in &frame.commands[..usize::from(frame.n_commands)] {
            let cmd = CycleCommand::from_recorded(c).ok_or(ReplayError::Command {
                path: path.to_path_buf(),
                index,
                cycle: frame.cycle,
                kind: c.kind,
            })?;
            cycle.apply(cmd);
        }
        dev.play(&frame);
        let input = CycleInput {
            deadline_ns: frame.deadline_ns,
            wakeup_ns: frame.wakeup_ns,
            overran: frame.overran,
            overruns: frame.overruns,
            commands: commands_of(frame.loop_commands),
        };
        let rec = core.cycle(&mut dev, &mut cycle, &clock, &input);
        report.cycles += 1;
        report.torque_cycles += u64::from(rec.torque_nm.iter().any(|t| *t != 0.0));
        if let Some(d) = compare(&frame, rec) {
            report.difference = Some(d);
            break;
        }
    }
    Ok(report)
}
