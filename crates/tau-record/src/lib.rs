//! The recording file behind `taud --record FILE` and `tau replay FILE`: every cycle's inputs (the encoder
//! sample and how the read went, the loop's requests, the commands applied at the cycle boundary, the timing
//! the cycle saw) and outputs (mode, fault, requested and applied torques), one fixed-size little-endian
//! [`Frame`] per cycle after a [`Header`], each frame with its own checksum. Written from the non-real-time
//! side (a tap on the record ring), so recording never disturbs the loop; replay feeds the inputs through the
//! same cycle code and compares the torques bit for bit ([`first_difference`]).
//!
//! Layout (all little-endian): header 64 bytes — magic `TAUREC\0\0`, format version u32, frame size u32,
//! period_ns u64, config_hash u64, flags u8 (bit 0: the loop armed by itself; bit 1: automatic arming waited for the stillness check, clear in recordings made before it did), 3 zero bytes, time dilation u32
//! (`taud --time-dilation`; 1: none), 24 reserved zero bytes. Frame
//! [`FRAME_BYTES`] bytes — see [`Frame::encode`]. Since format version 3 the file closes with a footer of
//! [`FOOTER_BYTES`] bytes ([`RecordWriter::finish`]): magic `TAUEND\0\0`, the number of frames u64, 8 zero bytes,
//! FNV-1a 64 of bytes 0..24. A version-3 file without its footer was cut (the daemon was killed, or a write
//! failed): at a frame boundary too, and a file that is only a header, which a version-2 file cannot tell from a
//! complete recording ([`RecordReader::detects_cuts`]).
//!
//! The device's side of a cycle is captured by [`RecordingDevice`] (a wrapper the daemon always runs its device
//! in) and played back by [`ReplayDevice`]: what `read` returned, which call failed with which error, and what
//! every `is_enabled` answered — everything the loop's decisions depend on.
//!
//! Not here: the daemon's recorder thread and the replay command (`taud`, `tau`), iceoryx2.

use std::io::{Read, Write};

use tau_loop::{Commands, Telemetry};

mod device;
pub use device::{DeviceCalls, RecordingDevice, ReplayDevice};

/// File magic.
pub const MAGIC: [u8; 8] = *b"TAUREC\0\0";
/// Format version written.
pub const FORMAT_VERSION: u32 = 3;
/// The oldest format version read: version 2, the same header and frames without the footer.
pub const FORMAT_VERSION_MIN: u32 = 2;
/// Footer magic.
pub const FOOTER_MAGIC: [u8; 8] = *b"TAUEND\0\0";
/// Footer size in bytes.
pub const FOOTER_BYTES: usize = 32;
/// Header size in bytes.
pub const HEADER_BYTES: usize = 64;
/// Frame size in bytes.
pub const FRAME_BYTES: usize = 472;
/// Most commands recorded per cycle (the loop takes at most this many per cycle).
pub const COMMANDS_PER_FRAME: usize = 4;
use tau_device::JOINTS;

/// What the file is a recording of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Loop period (ns).
    pub period_ns: u64,
    /// Hash of the configuration the daemon ran with (replay refuses another configuration).
    pub config_hash: u64,
    /// The loop armed by itself (`safety.auto_arm` or `taud --auto-arm`).
    pub auto_arm: bool,
    /// Automatic arming waited for the stillness check (flag bit 1; `false` in recordings made before it did,
    /// which replay with the old rule: arm one `Ready` cycle after `Ready`).
    pub auto_arm_waits_still: bool,
    /// `taud --time-dilation` (1: none; the soft start's wall-clock length depends on it).
    pub time_dilation: u32,
}

/// How the cycle's `Device::read` went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ReadOutcome {
    /// A new sample.
    #[default]
    Fresh,
    /// No new sample.
    Stale,
    /// The read failed with this `DeviceError` code.
    Error(u8),
}

/// The kind codes of a [`RecordedCommand`]: part of the file format (the same numbers as `tau-ipc`'s request
/// kinds, which a test in `taud` checks, so that recordings made before and after stay readable).
pub mod command_kind {
    /// Move wall `index` to (`point_m`, `normal`).
    pub const MOVE_WALL: u32 = 1;
    /// Add a wall (`point_m`, `normal`).
    pub const ADD_WALL: u32 = 2;
    /// Remove wall `index`.
    pub const REMOVE_WALL: u32 = 3;
    /// Set the stiffness scale (`value`).
    pub const SET_STIFFNESS: u32 = 4;
}

/// A command applied at this cycle's boundary, as plain numbers.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RecordedCommand {
    /// Kind code ([`command_kind`]).
    pub kind: u32,
    /// Wall index.
    pub index: u32,
    /// Wall point (m).
    pub point_m: [f64; 3],
    /// Wall normal (unit).
    pub normal: [f64; 3],
    /// Stiffness scale.
    pub value: f64,
}

/// One cycle: inputs and outputs.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Frame {
    /// Cycle counter.
    pub cycle: u64,
    /// The cycle's deadline (ns).
    pub deadline_ns: u64,
    /// The sample's device time stamp (ns).
    pub sample_t_ns: u64,
    /// The sample's rolling counter.
    pub encoder_counter: u32,
    /// How the read went.
    pub read: ReadOutcome,
    /// The loop's requests this cycle ([`commands_bits`]): bit 0 arm, 1 clear, 2 shutdown, 3 force, 4 disarm.
    pub loop_commands: u8,
    /// The previous cycle overran.
    pub overran: bool,
    /// Overruns since start.
    pub overruns: u64,
    /// Wake-up latency (ns).
    pub wakeup_ns: u64,
    /// The sample's joint angles (rad).
    pub q_rad: [f64; JOINTS],
    /// Commands applied at this cycle's boundary (`commands[..n_commands]`).
    pub commands: [RecordedCommand; COMMANDS_PER_FRAME],
    /// How many of `commands` are used.
    pub n_commands: u8,
    /// Mode code at the end of the cycle.
    pub mode: u8,
    /// Fault cause code.
    pub fault: u8,
    /// Fault detail.
    pub fault_detail: u8,
    /// Torques written (N·m).
    pub torque_nm: [f64; JOINTS],
    /// Torques the cycle function asked for (N·m).
    pub torque_request_nm: [f64; JOINTS],
    /// The device calls' results other than the sample.
    pub calls: DeviceCalls,
}

/// Why a recording could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// I/O.
    #[error("recording: {0}")]
    Io(#[from] std::io::Error),
    /// Not a recording.
    #[error("recording: not a taud recording (magic {found:?}, expected {MAGIC:?})")]
    Magic {
        /// The first 8 bytes.
        found: [u8; 8],
    },
    /// Another format version.
    #[error("recording: format version {found} is not supported (allowed: {FORMAT_VERSION_MIN} ..= {FORMAT_VERSION})")]
    Version {
        /// What the file says.
        found: u32,
    },
    /// Another frame size.
    #[error("recording: frame size {found} bytes (allowed: {FRAME_BYTES})")]
    FrameSize {
        /// What the file says.
        found: u32,
    },
    /// The file ends inside a frame.
    #[error("recording: frame {index} is cut off after {bytes} of {FRAME_BYTES} bytes (byte offset {offset})")]
    Truncated {
        /// Frame index (0-based).
        index: u64,
        /// Bytes present.
        bytes: usize,
        /// Byte offset of the frame in the file.
        offset: u64,
    },
    /// The file ends at a frame boundary without its footer (format version 3 on).
    #[error(
        "recording: ends after {frames} frames (byte offset {offset}) without its footer: the recording was cut \
         there (the daemon was killed or a write failed), so the rest of the run is missing"
    )]
    Cut {
        /// Frames present.
        frames: u64,
        /// Byte offset of the end of the file.
        offset: u64,
    },
    /// The footer is damaged, cut, or says another number of frames than the file holds.
    #[error("recording: the footer at byte offset {offset} {problem}")]
    Footer {
        /// Byte offset of the footer.
        offset: u64,
        /// What is wrong with it.
        problem: String,
    },
    /// A frame's checksum does not match.
    #[error("recording: frame {index} (byte offset {offset}) is corrupt: checksum mismatch")]
    Checksum {
        /// Frame index (0-based).
        index: u64,
        /// Byte offset of the frame in the file.
        offset: u64,
    },
    /// More commands in one cycle than a frame holds.
    #[error("recording: n_commands {found} (allowed: 0 ..= {COMMANDS_PER_FRAME})")]
    Commands {
        /// What the frame says.
        found: u8,
    },
}

/// FNV-1a 64 of `bytes`, continuing from `h` (start with [`FNV_OFFSET`]): the frames' checksum, and the
/// configuration hash of the header.
pub fn fnv1a_from(h: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// FNV-1a 64's offset basis.
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

fn fnv1a(bytes: &[u8]) -> u64 {
    fnv1a_from(FNV_OFFSET, bytes)
}

/// The loop's requests of a cycle as the frame's `loop_commands` bits (bit 0 arm, 1 clear, 2 shutdown, 3 force,
/// 4 disarm).
pub fn commands_bits(c: &Commands) -> u8 {
    u8::from(c.arm)
        | u8::from(c.clear) << 1
        | u8::from(c.shutdown) << 2
        | u8::from(c.force) << 3
        | u8::from(c.disarm) << 4
}

/// Inverse of [`commands_bits`].
pub fn commands_of(bits: u8) -> Commands {
    Commands {
        arm: bits & 1 != 0,
        clear: bits & 2 != 0,
        shutdown: bits & 4 != 0,
        force: bits & 8 != 0,
        disarm: bits & 16 != 0,
    }
}

struct Put<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Put<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.u64(x.to_bits());
        }
    }
}

struct Get<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Get<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0; N];
        out.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        out
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        std::array::from_fn(|_| f64::from_bits(self.u64()))
    }
}

impl Frame {
    /// The inputs and outputs a [`Telemetry`] carries. Not in the record (the daemon fills them when it
    /// records, [`Frame::with_device`]): `sample_t_ns`, a read *error*'s code, `calls`, `loop_commands`, and
    /// `commands`.
    pub fn from_telemetry(r: &Telemetry) -> Frame {
        Frame {
            cycle: r.cycle,
            deadline_ns: r.t_ns,
            encoder_counter: r.encoder_counter,
            read: if r.fresh { ReadOutcome::Fresh } else { ReadOutcome::Stale },
            overran: r.overran,
            overruns: u64::from(r.overruns),
            wakeup_ns: u64::from(r.phase_ns[tau_loop::Phase::Wakeup.index()]),
            q_rad: r.q_rad,
            mode: r.mode,
            fault: r.fault,
            fault_detail: r.fault_detail,
            torque_nm: r.torque_nm,
            torque_request_nm: r.torque_request_nm,
            ..Frame::default()
        }
    }

    /// The frame's bytes: cycle u64 @0, deadline_ns u64 @8, sample_t_ns u64 @16, encoder_counter u32 @24,
    /// read u8 @28 (0 fresh, 1 stale, 2 error), read error code u8 @29, loop_commands u8 @30, overran u8 @31,
    /// overruns u64 @32, wakeup_ns u64 @40, q_rad 6×f64 @48, n_commands u8 @96, mode u8 @97, fault u8 @98,
    /// fault_detail u8 @99, enable / write / sync error codes u8 @100..103 (0: no error), is_enabled calls u8
    /// @103, 4 commands × 64 bytes @104 (kind u32, index u32, point_m 3×f64, normal 3×f64, value f64),
    /// torque_nm 6×f64 @360, torque_request_nm 6×f64 @408, is_enabled answers u8 @456 (bit k: call k), 7 zero
    /// bytes, FNV-1a 64 of bytes 0..464 @464. Floats are stored as their bits, so NaN payloads and −0 survive.
    pub fn encode(&self) -> [u8; FRAME_BYTES] {
        let mut buf = [0u8; FRAME_BYTES];
        let mut p = Put { buf: &mut buf, at: 0 };
        p.u64(self.cycle);
        p.u64(self.deadline_ns);
        p.u64(self.sample_t_ns);
        p.u32(self.encoder_counter);
        let (read, code) = match self.read {
            ReadOutcome::Fresh => (0, 0),
            ReadOutcome::Stale => (1, 0),
            ReadOutcome::Error(c) => (2, c),
        };
        p.u8(read);
        p.u8(code);
        p.u8(self.loop_commands);
        p.u8(u8::from(self.overran));
        p.u64(self.overruns);
        p.u64(self.wakeup_ns);
        p.f64s(&self.q_rad);
        p.u8(self.n_commands);
        p.u8(self.mode);
        p.u8(self.fault);
        p.u8(self.fault_detail);
        p.u8(self.calls.enable_error);
        p.u8(self.calls.write_error);
        p.u8(self.calls.sync_error);
        p.u8(self.calls.enabled_calls);
        for c in &self.commands {
            p.u32(c.kind);
            p.u32(c.index);
            p.f64s(&c.point_m);
            p.f64s(&c.normal);
            p.f64s(&[c.value]);
        }
        p.f64s(&self.torque_nm);
        p.f64s(&self.torque_request_nm);
        p.u8(self.calls.enabled_answers);
        p.bytes(&[0; 7]);
        debug_assert_eq!(p.at, FRAME_BYTES - 8);
        let sum = fnv1a(&buf[..FRAME_BYTES - 8]);
        buf[FRAME_BYTES - 8..].copy_from_slice(&sum.to_le_bytes());
        buf
    }

    /// Decodes a frame; `index` and `offset` only name it in errors.
    ///
    /// # Errors
    /// [`RecordError::Checksum`], [`RecordError::Commands`].
    pub fn decode(buf: &[u8; FRAME_BYTES], index: u64, offset: u64) -> Result<Frame, RecordError> {
        let sum = u64::from_le_bytes(buf[FRAME_BYTES - 8..].try_into().unwrap_or_default());
        if sum != fnv1a(&buf[..FRAME_BYTES - 8]) {
            return Err(RecordError::Checksum { index, offset });
        }
        let mut g = Get { buf, at: 0 };
        let mut f = Frame {
            cycle: g.u64(),
            deadline_ns: g.u64(),
            sample_t_ns: g.u64(),
            encoder_counter: g.u32(),
            ..Frame::default()
        };
        let (read, code) = (g.u8(), g.u8());
        f.read = match read {
            0 => ReadOutcome::Fresh,
            1 => ReadOutcome::Stale,
            _ => ReadOutcome::Error(code),
        };
        f.loop_commands = g.u8();
        f.overran = g.u8() != 0;
        f.overruns = g.u64();
        f.wakeup_ns = g.u64();
        f.q_rad = g.f64s();
        f.n_commands = g.u8();
        if usize::from(f.n_commands) > COMMANDS_PER_FRAME {
            return Err(RecordError::Commands { found: f.n_commands });
        }
        f.mode = g.u8();
        f.fault = g.u8();
        f.fault_detail = g.u8();
        f.calls.enable_error = g.u8();
        f.calls.write_error = g.u8();
        f.calls.sync_error = g.u8();
        f.calls.enabled_calls = g.u8();
        for c in &mut f.commands {
            *c = RecordedCommand {
                kind: g.u32(),
                index: g.u32(),
                point_m: g.f64s(),
                normal: g.f64s(),
                value: g.f64s::<1>()[0],
            };
        }
        f.torque_nm = g.f64s();
        f.torque_request_nm = g.f64s();
        f.calls.enabled_answers = g.u8();
        Ok(f)
    }
}

/// Writes a recording.
pub struct RecordWriter<W: Write> {
    out: W,
    frames: u64,
}

impl<W: Write> RecordWriter<W> {
    /// Writes the header.
    ///
    /// # Errors
    /// I/O.
    pub fn new(mut out: W, header: Header) -> Result<RecordWriter<W>, RecordError> {
        let mut buf = [0u8; HEADER_BYTES];
        let mut p = Put { buf: &mut buf, at: 0 };
        p.bytes(&MAGIC);
        p.u32(FORMAT_VERSION);
        p.u32(FRAME_BYTES as u32);
        p.u64(header.period_ns);
        p.u64(header.config_hash);
        p.u8(u8::from(header.auto_arm) | (u8::from(header.auto_arm_waits_still) << 1));
        p.bytes(&[0; 3]);
        p.u32(header.time_dilation);
        out.write_all(&buf)?;
        Ok(RecordWriter { out, frames: 0 })
    }

    /// Appends one frame.
    ///
    /// # Errors
    /// I/O.
    pub fn write(&mut self, frame: &Frame) -> Result<(), RecordError> {
        self.out.write_all(&frame.encode())?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Writes the footer (the number of frames: a reader tells a complete recording from a cut one by it),
    /// flushes and returns the writer.
    ///
    /// # Errors
    /// I/O.
    pub fn finish(mut self) -> Result<W, RecordError> {
        self.out.write_all(&footer(self.frames))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// The footer's bytes for a file of `frames` frames.
fn footer(frames: u64) -> [u8; FOOTER_BYTES] {
    let mut buf = [0u8; FOOTER_BYTES];
    let mut p = Put { buf: &mut buf, at: 0 };
    p.bytes(&FOOTER_MAGIC);
    p.u64(frames);
    p.u64(0);
    let sum = fnv1a(&buf[..FOOTER_BYTES - 8]);
    buf[FOOTER_BYTES - 8..].copy_from_slice(&sum.to_le_bytes());
    buf
}

/// Reads a recording frame by frame.
pub struct RecordReader<R: Read> {
    input: R,
    header: Header,
    version: u32,
    index: u64,
}

impl<R: Read> RecordReader<R> {
    /// Reads and checks the header.
    ///
    /// # Errors
    /// [`RecordError::Magic`], [`RecordError::Version`], [`RecordError::FrameSize`], I/O.
    pub fn new(mut input: R) -> Result<RecordReader<R>, RecordError> {
        let mut buf = [0u8; HEADER_BYTES];
        input.read_exact(&mut buf)?;
        let mut g = Get { buf: &buf, at: 0 };
        let found: [u8; 8] = g.take();
        if found != MAGIC {
            return Err(RecordError::Magic { found });
        }
        let version = g.u32();
        if !(FORMAT_VERSION_MIN..=FORMAT_VERSION).contains(&version) {
            return Err(RecordError::Version { found: version });
        }
        let frame = g.u32();
        if frame as usize != FRAME_BYTES {
            return Err(RecordError::FrameSize { found: frame });
        }
        let (period_ns, config_hash, flags) = (g.u64(), g.u64(), g.u8());
        let _ = g.take::<3>();
        let header = Header {
            period_ns,
            config_hash,
            auto_arm: flags & 1 != 0,
            auto_arm_waits_still: flags & 2 != 0,
            time_dilation: g.u32(),
        };
        Ok(RecordReader { input, header, version, index: 0 })
    }

    /// The header.
    pub fn header(&self) -> Header {
        self.header
    }

    /// The file's format version.
    pub fn version(&self) -> u32 {
        self.version
    }

    /// Whether the format closes with a footer, so that a file cut at a frame boundary (or holding only its
    /// header) is told from a complete one; `false` for version 2, whose end of file may be either.
    pub fn detects_cuts(&self) -> bool {
        self.version >= 3
    }

    /// The next frame; `Ok(None)` at the footer (version 3) or at the end of file (version 2).
    ///
    /// # Errors
    /// [`RecordError::Truncated`], [`RecordError::Checksum`], [`RecordError::Cut`] (version 3: the end of file
    /// without the footer), [`RecordError::Footer`], I/O.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, RecordError> {
        let mut buf = [0u8; FRAME_BYTES];
        let mut filled = 0;
        while filled < FRAME_BYTES {
            match self.input.read(&mut buf[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
        let offset = HEADER_BYTES as u64 + self.index * FRAME_BYTES as u64;
        let footer_at = |problem: String| Err(RecordError::Footer { offset, problem });
        if self.detects_cuts()
            && filled <= FOOTER_BYTES
            && filled > 0
            && buf[..filled.min(8)] == FOOTER_MAGIC[..filled.min(8)]
        {
            if filled < FOOTER_BYTES {
                return footer_at(format!("is cut off after {filled} of {FOOTER_BYTES} bytes"));
            }
            if buf[..FOOTER_BYTES] != footer(u64::from_le_bytes(buf[8..16].try_into().unwrap_or_default())) {
                return footer_at("is corrupt: checksum mismatch".into());
            }
            let said = u64::from_le_bytes(buf[8..16].try_into().unwrap_or_default());
            if said != self.index {
                return footer_at(format!("says {said} frames, the file holds {}", self.index));
            }
            return Ok(None);
        }
        match filled {
            0 if self.detects_cuts() => Err(RecordError::Cut { frames: self.index, offset }),
            0 => Ok(None),
            FRAME_BYTES => {
                let f = Frame::decode(&buf, self.index, offset)?;
                self.index += 1;
                Ok(Some(f))
            }
            bytes => Err(RecordError::Truncated { index: self.index, bytes, offset }),
        }
    }
}

/// The first joint whose torque differs bit for bit: (joint, recorded, replayed).
pub fn first_difference(recorded: &[f64; JOINTS], replayed: &[f64; JOINTS]) -> Option<(usize, f64, f64)> {
    (0..JOINTS).find(|&j| recorded[j].to_bits() != replayed[j].to_bits()).map(|j| (j, recorded[j], replayed[j]))
}
