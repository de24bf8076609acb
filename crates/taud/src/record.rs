//! `taud --record FILE`: the loop's cycle-boundary hooks ([`LoopHooks`]: IPC commands in, recorded frames out)
//! and the recorder thread ([`Recorder`]) that writes the frames to the file from the non-real-time side.
//!
//! On the real-time thread, after each cycle, [`LoopHooks`] builds the cycle's [`Frame`] on the stack (the
//! record, the device calls noted by `tau_record::RecordingDevice`, the loop's requests, the IPC commands applied
//! at that boundary) and pushes it into an SPSC ring: no allocation, no lock, no system call; a full ring drops
//! the frame and counts it. The recorder thread drains the ring into a buffered file every few milliseconds.
//! A recording with a dropped frame cannot be replayed past it (`tau replay` says where). On a clean stop the
//! recorder closes the file with its footer (`RecordWriter::finish`: the number of frames); after a write error,
//! or when the daemon is killed, the footer is missing and `tau replay` reports the recording as cut.
//!
//! The header's configuration hash (`tau_setup::hash`) covers every file the cycle is built from: the
//! configuration, the gain file and the simulated device's scenario.
//!
//! Not here: the file format (`tau-record`), the replay (`tau_setup::replay`).

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use tau_device::Device;
use tau_loop::ring::{Consumer, Producer};
use tau_loop::{Commands, CycleHooks, CycleInput, Telemetry};
use tau_record::{COMMANDS_PER_FRAME, Frame, Header, RecordWriter, RecordedCommand, RecordingDevice, commands_bits};

use tau_setup::{DaemonConfig, HapticCycle};

use crate::bridge::{COMMANDS_PER_CYCLE_MAX, CommandReceiver};

const _: () = assert!(COMMANDS_PER_CYCLE_MAX <= COMMANDS_PER_FRAME, "a frame holds every command of a cycle");

/// Frames the record ring holds (≈ 8 s at 1 kHz; 472 bytes each).
pub const RECORD_RING: usize = 8192;
/// How long the recorder sleeps when the ring is empty.
const DRAIN_PERIOD: Duration = Duration::from_millis(5);

/// The daemon's hooks at every cycle boundary, on the real-time thread.
pub struct LoopHooks {
    commands: Option<CommandReceiver>,
    record: Option<Producer<Frame>>,
    applied: [RecordedCommand; COMMANDS_PER_FRAME],
    n_applied: u8,
    taken: u64,
}

impl LoopHooks {
    /// Hooks that take IPC commands from `commands` (if any) and push every cycle's frame into `record` (if any).
    pub fn new(commands: Option<CommandReceiver>, record: Option<Producer<Frame>>) -> LoopHooks {
        LoopHooks {
            commands,
            record,
            applied: [RecordedCommand::default(); COMMANDS_PER_FRAME],
            n_applied: 0,
            taken: 0,
        }
    }

    /// IPC commands taken from the queue (all kinds).
    pub fn taken(&self) -> u64 {
        self.taken
    }
}

impl<D: Device> CycleHooks<HapticCycle, RecordingDevice<D>> for LoopHooks {
    fn before(&mut self, c: &mut Commands, f: &mut HapticCycle) {
        self.n_applied = 0;
        let Some(q) = self.commands.as_mut() else { return };
        let (applied, n) = (&mut self.applied, &mut self.n_applied);
        self.taken += q.take(c, |cmd| {
            f.apply(cmd);
            if let Some(slot) = applied.get_mut(usize::from(*n)) {
                *slot = cmd.recorded();
                *n += 1;
            }
        }) as u64;
    }

    fn after(&mut self, rec: &Telemetry, input: &CycleInput, _: &HapticCycle, dev: &RecordingDevice<D>) {
        let Some(tx) = self.record.as_mut() else { return };
        let mut frame = Frame::from_telemetry(rec);
        dev.fill(&mut frame);
        frame.loop_commands = commands_bits(&input.commands);
        frame.commands = self.applied;
        frame.n_commands = self.n_applied;
        tx.push(frame);
    }
}

/// What the recorder did.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecordReport {
    /// The file.
    pub path: PathBuf,
    /// Frames written.
    pub frames: u64,
    /// Frames the full ring dropped (each one ends what can be replayed).
    pub dropped: u64,
    /// The first write error, if any (the recording ends there; the loop ran on).
    pub error: Option<String>,
}

/// Why recording could not start.
#[derive(Debug, thiserror::Error)]
pub enum RecordSetupError {
    /// The file could not be created.
    #[error("--record {path}: cannot create the file: {source} (is the folder there and writable?)")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file the header's hash covers could not be read.
    #[error(transparent)]
    Hash(#[from] tau_setup::hash::HashError),
    /// The header could not be written, or the thread not spawned.
    #[error("--record {path}: {message}")]
    Start {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// The header of a recording of a run of `cfg` with the loop settings `settings` under time dilation `dilation`.
///
/// # Errors
/// A file the configuration hash covers cannot be read.
pub fn header(
    cfg: &DaemonConfig,
    settings: &tau_loop::LoopSettings,
    dilation: u32,
) -> Result<Header, RecordSetupError> {
    Ok(Header {
        period_ns: cfg.period_ns,
        config_hash: tau_setup::hash::config_hash(cfg)?,
        auto_arm: settings.auto_arm,
        auto_arm_waits_still: !settings.auto_arm_without_stillness,
        time_dilation: dilation,
    })
}

/// The recorder thread.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<RecordReport>,
}

impl Recorder {
    /// Creates `path`, writes the header and starts the thread draining `rx` into it.
    ///
    /// # Errors
    /// The file cannot be created or written, or the thread not spawned.
    pub fn start(path: &Path, header: Header, mut rx: Consumer<Frame>) -> Result<Recorder, RecordSetupError> {
        let file = std::fs::File::create(path)
            .map_err(|source| RecordSetupError::Create { path: path.to_path_buf(), source })?;
        let start = |message: String| RecordSetupError::Start { path: path.to_path_buf(), message };
        let mut writer = Some(
            RecordWriter::new(BufWriter::with_capacity(1 << 16, file), header)
                .map_err(|e| start(format!("cannot write the header: {e}")))?,
        );
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = Arc::clone(&stop);
        let mut report = RecordReport { path: path.to_path_buf(), ..RecordReport::default() };
        let thread = std::thread::Builder::new()
            .name("taud-record".into())
            .spawn(move || {
                loop {
                    // Read the flag first: after it is set, one more drain takes everything the loop pushed.
                    let last = stopping.load(Ordering::Acquire);
                    while let Some(frame) = rx.pop() {
                        let Some(w) = writer.as_mut() else { continue };
                        match w.write(&frame) {
                            Ok(()) => report.frames += 1,
                            Err(e) => {
                                tracing::error!("recording to {}: {e}; the recording ends here", report.path.display());
                                report.error = Some(e.to_string());
                                writer = None;
                            }
                        }
                    }
                    if last {
                        break;
                    }
                    std::thread::sleep(DRAIN_PERIOD);
                }
                report.dropped = rx.dropped();
                if let Some(w) = writer
                    && let Err(e) = w.finish()
                {
                    report.error.get_or_insert(e.to_string());
                }
                report
            })
            .map_err(|e| start(format!("cannot spawn the recorder thread: {e}")))?;
        Ok(Recorder { stop, thread })
    }

    /// After the loop ended: writes what is left, closes the file and reports.
    ///
    /// # Errors
    /// The thread panicked.
    pub fn finish(self) -> Result<RecordReport, String> {
        self.stop.store(true, Ordering::Release);
        self.thread.join().map_err(|_| "the recorder thread panicked".to_string())
    }
}
