//! The frame plan: which frames one cycle carries, where each field sits, and how counts and torque units map to
//! radians and N·m. Built once from validated settings ([`Plan::new`]); encode and decode only read it and never
//! allocate.
//!
//! One cycle on the bus: the daemon's torque frames (while enabled), then its SYNC; each drive group answers the
//! SYNC with its encoder frame. Every frame carries the SYNC's rolling counter (modulo its own counter width).
//!
//! Not here: sockets (`tau-can`), the bus-load arithmetic (`busload.rs`), the TOML schema (`config.rs`).

use std::fmt;

use crate::bits;

/// Joints (axes) of the TAU.
pub const AXES: usize = 6;
/// Most frames one direction of a cycle may use (one axis per frame).
pub const FRAMES_MAX: usize = AXES;
/// Largest standard (11-bit) identifier.
pub const STANDARD_ID_MAX: u16 = 0x7FF;
/// Data length of the SYNC frame: one byte, the rolling counter.
pub const SYNC_LEN: u8 = 1;
/// Valid CAN FD data lengths (bytes).
pub const FD_LENGTHS: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
/// Width of the rolling counter in FD frames and in the SYNC (bits).
pub const COUNTER_BITS_MAX: u8 = 8;
/// Narrowest rolling counter a classic frame may carry (bits): 16 values.
pub const COUNTER_BITS_MIN: u8 = 4;
/// Narrowest and widest encoder/torque field (bits).
pub const FIELD_BITS_RANGE: (u8, u8) = (8, 32);

/// Classic CAN (8 data bytes, one bit rate) or CAN FD (up to 64 bytes, a faster data phase).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusKind {
    /// ISO 11898-1 classic frames.
    Classic,
    /// CAN FD frames with bit-rate switch.
    Fd,
}

/// One CAN frame as the protocol sees it: a standard id, up to 64 data bytes, classic or FD. `Copy`, fixed size.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    /// Standard (11-bit) identifier.
    pub id: u16,
    /// Data length (bytes); a valid FD length for FD frames, ≤ 8 for classic ones.
    pub len: u8,
    /// A CAN FD frame (sent with bit-rate switch).
    pub fd: bool,
    /// Data; bytes past `len` are zero.
    pub bytes: [u8; 64],
}

impl Frame {
    /// An all-zero frame.
    pub const fn empty(id: u16, len: u8, fd: bool) -> Frame {
        Frame { id, len, fd, bytes: [0; 64] }
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len).min(64)]
    }
}

impl fmt::Debug for Frame {
    /// As `cansend` writes it: `123#0102…` (classic) or `123##1…` (FD with bit-rate switch).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:03X}{}", self.id, if self.fd { "##1" } else { "#" })?;
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// Which way an axis counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Counts and torque units have the sign of the joint angle and torque.
    Forward,
    /// Counts and torque units have the opposite sign.
    Reverse,
}

impl Direction {
    /// +1 or −1.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Forward => 1.0,
            Direction::Reverse => -1.0,
        }
    }
}

/// How one axis's wire values map to SI: `q_rad = sign·(counts − offset_counts)·2π/counts_per_rev`,
/// `torque_nm = sign·units / torque_units_per_nm`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisScaling {
    /// Encoder counts per joint revolution.
    pub counts_per_rev: f64,
    /// The count that reads as zero angle.
    pub offset_counts: i64,
    /// Counting direction (shared by encoder and torque).
    pub direction: Direction,
    /// Torque units per N·m on the wire (1000: mN·m).
    pub torque_units_per_nm: f64,
}

impl AxisScaling {
    /// Joint angle (rad) of an encoder count.
    pub fn counts_to_rad(&self, counts: i64) -> f64 {
        self.direction.sign() * (counts - self.offset_counts) as f64 * std::f64::consts::TAU / self.counts_per_rev
    }

    /// Encoder count (not rounded) of a joint angle.
    pub fn rad_to_counts(&self, q_rad: f64) -> f64 {
        self.direction.sign() * q_rad / std::f64::consts::TAU * self.counts_per_rev + self.offset_counts as f64
    }

    /// Torque units (not rounded) of a torque.
    pub fn nm_to_units(&self, torque_nm: f64) -> f64 {
        self.direction.sign() * torque_nm * self.torque_units_per_nm
    }

    /// Torque (N·m) of wire units.
    pub fn units_to_nm(&self, units: i64) -> f64 {
        self.direction.sign() * units as f64 / self.torque_units_per_nm
    }
}

/// Where one frame's fields sit: `axes` consecutive joints from `first_axis`, each a signed little-endian field of
/// `field_bits` from bit `k·field_bits`, then the rolling counter of `counter_bits`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameLayout {
    /// Standard identifier.
    pub id: u16,
    /// First joint (0-based) in the frame.
    pub first_axis: u8,
    /// Joints in the frame.
    pub axes: u8,
    /// Width of each joint's field (bits).
    pub field_bits: u8,
    /// Width of the rolling counter (bits).
    pub counter_bits: u8,
    /// Data length (bytes).
    pub len: u8,
    /// Sent as CAN FD.
    pub fd: bool,
}

impl FrameLayout {
    /// First bit of the counter.
    pub fn counter_start(&self) -> u32 {
        u32::from(self.axes) * u32::from(self.field_bits)
    }

    /// The joints this frame carries.
    pub fn axis_range(&self) -> std::ops::Range<usize> {
        usize::from(self.first_axis)..usize::from(self.first_axis) + usize::from(self.axes)
    }
}

/// What the validated settings ask for; [`Plan::new`] checks it and lays the frames out.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSpec {
    /// Classic or FD.
    pub bus: BusKind,
    /// Arbitration (nominal) bit rate (bit/s).
    pub nominal_bitrate_bps: u32,
    /// Data-phase bit rate (bit/s); equal to the nominal one for classic CAN.
    pub data_bitrate_bps: u32,
    /// Cycle period (s).
    pub period_s: f64,
    /// SYNC identifier.
    pub sync_id: u16,
    /// Encoder frame identifiers, in joint order (one per frame).
    pub encoder_ids: Vec<u16>,
    /// Torque frame identifiers, in joint order (one per frame).
    pub torque_ids: Vec<u16>,
    /// Joints per frame (classic; FD carries all six in one frame).
    pub axes_per_frame: u8,
    /// Encoder field width (bits).
    pub encoder_bits: u8,
    /// Torque field width (bits).
    pub torque_bits: u8,
    /// Per-joint scaling.
    pub axes: [AxisScaling; AXES],
}

/// A [`PlanSpec`] that cannot be laid out: which field (and which element of a list, 0-based) and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlanError {
    /// The spec field (the `[device.can]` key of the same name).
    pub field: &'static str,
    /// Element of a list field, 0-based.
    pub index: Option<usize>,
    /// What is wrong and how to fix it.
    pub message: String,
}

/// The validated frame plan. Immutable after [`Plan::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    spec: PlanSpec,
    encoder: [FrameLayout; FRAMES_MAX],
    torque: [FrameLayout; FRAMES_MAX],
    frames: u8,
}

/// A decoded frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Message {
    /// The daemon's SYNC with its rolling counter.
    Sync {
        /// Rolling counter (8 bits).
        counter: u8,
    },
    /// An encoder frame (drives → daemon).
    Encoder(Fields),
    /// A torque frame (daemon → drives).
    Torque(Fields),
}

/// The fields of one encoder or torque frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fields {
    /// Index of the frame in its direction (0-based).
    pub frame: u8,
    /// Rolling counter, `counter_bits` wide.
    pub counter: u8,
    /// Width of the counter (bits).
    pub counter_bits: u8,
    /// Raw signed values by joint index; only the frame's joints are set, the others are zero.
    pub raw: [i64; AXES],
    /// Which joints the frame carries (bit j = joint j).
    pub axis_mask: u8,
}

/// Why a frame was not decoded. Every byte pattern gives either a [`Message`] or one of these.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// No frame of the plan has this identifier (raw, with the extended flag as given).
    UnknownId {
        /// The identifier.
        id: u32,
        /// It was a 29-bit identifier.
        extended: bool,
    },
    /// The identifier is known but the length is not the plan's.
    WrongLength {
        /// The identifier.
        id: u16,
        /// The plan's length (bytes).
        expected: u8,
        /// The received length (bytes).
        got: usize,
    },
    /// A classic frame where the plan has an FD one, or the other way round.
    WrongFormat {
        /// The identifier.
        id: u16,
        /// The plan sends this id as FD.
        expected_fd: bool,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DecodeError::UnknownId { id, extended: false } => write!(f, "frame id 0x{id:03X} is not in the plan"),
            DecodeError::UnknownId { id, extended: true } => {
                write!(f, "extended frame id 0x{id:08X} is not in the plan")
            }
            DecodeError::WrongLength { id, expected, got } => {
                write!(f, "frame 0x{id:03X} has {got} data bytes, the plan has {expected}")
            }
            DecodeError::WrongFormat { id, expected_fd } => write!(
                f,
                "frame 0x{id:03X} arrived as {}, the plan sends it as {}",
                if expected_fd { "classic CAN" } else { "CAN FD" },
                if expected_fd { "CAN FD" } else { "classic CAN" }
            ),
        }
    }
}

/// Which joints an encode saturated (bit j = joint j clipped to its field's range).
pub type SaturationMask = u8;

/// Rounds a length up to the next valid CAN FD length (`None` above 64).
pub fn fd_length(len: usize) -> Option<u8> {
    FD_LENGTHS.iter().copied().find(|&l| usize::from(l) >= len)
}

fn err(field: &'static str, index: Option<usize>, message: impl Into<String>) -> PlanError {
    PlanError { field, index, message: message.into() }
}

impl Plan {
    /// Checks `spec` and lays the frames out.
    ///
    /// # Errors
    /// The first problem found, naming the spec field.
    pub fn new(spec: PlanSpec) -> Result<Plan, PlanError> {
        let (lo, hi) = FIELD_BITS_RANGE;
        for (field, bits) in [("encoder_bits", spec.encoder_bits), ("torque_bits", spec.torque_bits)] {
            if !(lo..=hi).contains(&bits) {
                return Err(err(field, None, format!("{bits} bits is outside {lo}..={hi}")));
            }
        }
        if !(spec.period_s > 0.0 && spec.period_s.is_finite()) {
            return Err(err("period_s", None, format!("{} s is not a positive period", spec.period_s)));
        }
        if spec.nominal_bitrate_bps == 0 {
            return Err(err("bitrate_bps", None, "the bit rate must be positive"));
        }
        if spec.data_bitrate_bps < spec.nominal_bitrate_bps {
            return Err(err(
                "data_bitrate_bps",
                None,
                format!(
                    "{} bit/s is below the nominal {} bit/s; the data phase is at least as fast",
                    spec.data_bitrate_bps, spec.nominal_bitrate_bps
                ),
            ));
        }
        let axes_per_frame = match spec.bus {
            BusKind::Classic => spec.axes_per_frame,
            BusKind::Fd => AXES as u8,
        };
        if axes_per_frame == 0 || usize::from(axes_per_frame) > AXES {
            return Err(err("axes_per_frame", None, format!("{axes_per_frame} is outside 1..=6")));
        }
        let frames = AXES.div_ceil(usize::from(axes_per_frame));
        let mut all_ids = vec![(spec.sync_id, "sync_id", None)];
        for (field, ids) in [("encoder_ids", &spec.encoder_ids), ("torque_ids", &spec.torque_ids)] {
            if ids.len() != frames {
                let how = match spec.bus {
                    BusKind::Classic => format!("6 joints at {axes_per_frame} per frame need {frames} frames"),
                    BusKind::Fd => "CAN FD carries the six joints in one frame".to_string(),
                };
                return Err(err(field, None, format!("{} ids given, {how}: give {frames}", ids.len())));
            }
            all_ids.extend(ids.iter().enumerate().map(|(i, id)| (*id, field, Some(i))));
        }
        for (k, &(id, field, index)) in all_ids.iter().enumerate() {
            if id > STANDARD_ID_MAX {
                return Err(err(field, index, format!("0x{id:X} is not a standard 11-bit id (0x000..=0x7FF)")));
            }
            if let Some((_, other, other_index)) = all_ids[..k].iter().find(|(o, _, _)| *o == id) {
                let other = match other_index {
                    Some(i) => format!("{other}[{}]", i + 1),
                    None => other.to_string(),
                };
                return Err(err(
                    field,
                    index,
                    format!("0x{id:03X} is already used by `{other}`; ids must be distinct"),
                ));
            }
        }
        for (j, a) in spec.axes.iter().enumerate() {
            if !(a.counts_per_rev >= 1.0 && a.counts_per_rev.is_finite()) {
                return Err(err("axis.counts_per_rev", Some(j), format!("{} is not ≥ 1", a.counts_per_rev)));
            }
            if !(a.torque_units_per_nm > 0.0 && a.torque_units_per_nm.is_finite()) {
                return Err(err("axis.torque_units_per_nm", Some(j), format!("{} is not > 0", a.torque_units_per_nm)));
            }
            let (min, max) = bits::signed_range(u32::from(spec.encoder_bits));
            if a.offset_counts < min || a.offset_counts > max {
                return Err(err(
                    "axis.offset_counts",
                    Some(j),
                    format!(
                        "{} does not fit a {}-bit encoder field ({min}..={max})",
                        a.offset_counts, spec.encoder_bits
                    ),
                ));
            }
        }
        let layout = |field: &'static str, ids: &[u16], bits: u8| -> Result<[FrameLayout; FRAMES_MAX], PlanError> {
            let mut out =
                [FrameLayout { id: 0, first_axis: 0, axes: 0, field_bits: 0, counter_bits: 0, len: 0, fd: false };
                    FRAMES_MAX];
            for (i, &id) in ids.iter().enumerate() {
                let first = i * usize::from(axes_per_frame);
                let axes = (AXES - first).min(usize::from(axes_per_frame)) as u8;
                let payload = u32::from(axes) * u32::from(bits);
                let (counter_bits, len, fd) = match spec.bus {
                    BusKind::Classic => {
                        let room = 64i64 - i64::from(payload);
                        if room < i64::from(COUNTER_BITS_MIN) {
                            return Err(err(
                                field,
                                Some(i),
                                format!(
                                    "{axes} joints × {bits} bits = {payload} bits leave no room for the \
                                     {COUNTER_BITS_MIN}-bit rolling counter in 8 bytes: use fewer joints per frame \
                                     or narrower fields"
                                ),
                            ));
                        }
                        let counter = room.min(i64::from(COUNTER_BITS_MAX)) as u8;
                        (counter, (payload + u32::from(counter)).div_ceil(8) as u8, false)
                    }
                    BusKind::Fd => {
                        let bytes = (payload + u32::from(COUNTER_BITS_MAX)).div_ceil(8) as usize;
                        // Six fields of at most 32 bits and a counter always fit in 64 bytes.
                        let len = fd_length(bytes).unwrap_or(64);
                        (COUNTER_BITS_MAX, len, true)
                    }
                };
                out[i] = FrameLayout { id, first_axis: first as u8, axes, field_bits: bits, counter_bits, len, fd };
            }
            Ok(out)
        };
        let encoder = layout("encoder_ids", &spec.encoder_ids, spec.encoder_bits)?;
        let torque = layout("torque_ids", &spec.torque_ids, spec.torque_bits)?;
        Ok(Plan { spec, encoder, torque, frames: frames as u8 })
    }

    /// What the plan was made from.
    pub fn spec(&self) -> &PlanSpec {
        &self.spec
    }

    /// Classic or FD.
    pub fn bus(&self) -> BusKind {
        self.spec.bus
    }

    /// The encoder frames (drives → daemon), in joint order.
    pub fn encoder_frames(&self) -> &[FrameLayout] {
        &self.encoder[..usize::from(self.frames)]
    }

    /// The torque frames (daemon → drives), in joint order.
    pub fn torque_frames(&self) -> &[FrameLayout] {
        &self.torque[..usize::from(self.frames)]
    }

    /// Per-joint scaling.
    pub fn axes(&self) -> &[AxisScaling; AXES] {
        &self.spec.axes
    }

    /// The SYNC frame for `counter`.
    pub fn sync_frame(&self, counter: u8) -> Frame {
        let mut f = Frame::empty(self.spec.sync_id, SYNC_LEN, false);
        f.bytes[0] = counter;
        f
    }

    fn encode(layout: &FrameLayout, raw: &[f64; AXES], counter: u8, out: &mut Frame) -> SaturationMask {
        *out = Frame::empty(layout.id, layout.len, layout.fd);
        let (min, max) = bits::signed_range(u32::from(layout.field_bits));
        let mut saturated = 0;
        for (k, j) in layout.axis_range().enumerate() {
            let v = raw[j].round();
            // NaN saturates to zero: the wire never carries a value the caller did not mean.
            let clipped = if v.is_nan() { 0 } else { (v.clamp(min as f64, max as f64)) as i64 };
            if v.is_nan() || v < min as f64 || v > max as f64 {
                saturated |= 1 << j;
            }
            let start = k as u32 * u32::from(layout.field_bits);
            bits::put(&mut out.bytes, start, u32::from(layout.field_bits), clipped as u64);
        }
        let counter_mask = (1u16 << layout.counter_bits) - 1;
        bits::put(
            &mut out.bytes,
            layout.counter_start(),
            u32::from(layout.counter_bits),
            u64::from(u16::from(counter) & counter_mask),
        );
        saturated
    }

    /// Encodes six torques (N·m) into the torque frames with `counter`; saturating at each field's range (and
    /// NaN as zero), reported in the returned mask. `out` must hold at least [`Plan::torque_frames`] frames.
    pub fn encode_torques(&self, torques_nm: &[f64; AXES], counter: u8, out: &mut [Frame]) -> SaturationMask {
        let raw: [f64; AXES] = std::array::from_fn(|j| self.spec.axes[j].nm_to_units(torques_nm[j]));
        Plan::encode_all(self.torque_frames(), &raw, counter, out)
    }

    /// Encodes six joint angles (rad) into the encoder frames with `counter` (the simulated drives' side):
    /// rounded to whole counts, saturating at the field's range.
    pub fn encode_encoders(&self, q_rad: &[f64; AXES], counter: u8, out: &mut [Frame]) -> SaturationMask {
        let raw: [f64; AXES] = std::array::from_fn(|j| self.spec.axes[j].rad_to_counts(q_rad[j]));
        Plan::encode_all(self.encoder_frames(), &raw, counter, out)
    }

    fn encode_all(layouts: &[FrameLayout], raw: &[f64; AXES], counter: u8, out: &mut [Frame]) -> SaturationMask {
        layouts
            .iter()
            .zip(out.iter_mut())
            .fold(0, |saturated, (layout, frame)| saturated | Plan::encode(layout, raw, counter, frame))
    }

    /// The largest torque magnitude (N·m) each joint's torque field carries without saturating, either sign: the
    /// field's largest signed value (`2^(torque_bits−1) − 1` units) over the joint's `torque_units_per_nm`.
    pub fn torque_nm_wire_max(&self) -> [f64; AXES] {
        let (_, max) = bits::signed_range(u32::from(self.spec.torque_bits));
        std::array::from_fn(|j| max as f64 / self.spec.axes[j].torque_units_per_nm)
    }

    /// The torques (N·m) that the torque frames carry for a request: rounded to torque units and saturated.
    pub fn wire_torques_nm(&self, torques_nm: &[f64; AXES]) -> [f64; AXES] {
        let (min, max) = bits::signed_range(u32::from(self.spec.torque_bits));
        std::array::from_fn(|j| {
            let a = &self.spec.axes[j];
            let v = a.nm_to_units(torques_nm[j]).round();
            let units = if v.is_nan() { 0 } else { v.clamp(min as f64, max as f64) as i64 };
            a.units_to_nm(units)
        })
    }

    /// Decodes one received frame. Never panics; anything not in the plan is a [`DecodeError`].
    pub fn decode(&self, id: u32, extended: bool, fd: bool, data: &[u8]) -> Result<Message, DecodeError> {
        if extended || id > u32::from(STANDARD_ID_MAX) {
            return Err(DecodeError::UnknownId { id, extended });
        }
        let id = id as u16;
        if id == self.spec.sync_id {
            if fd {
                return Err(DecodeError::WrongFormat { id, expected_fd: false });
            }
            if data.len() != usize::from(SYNC_LEN) {
                return Err(DecodeError::WrongLength { id, expected: SYNC_LEN, got: data.len() });
            }
            return Ok(Message::Sync { counter: data[0] });
        }
        let find = |layouts: &[FrameLayout]| layouts.iter().position(|l| l.id == id);
        let (index, layout, encoder) = if let Some(i) = find(self.encoder_frames()) {
            (i, &self.encoder[i], true)
        } else if let Some(i) = find(self.torque_frames()) {
            (i, &self.torque[i], false)
        } else {
            return Err(DecodeError::UnknownId { id: u32::from(id), extended: false });
        };
        if fd != layout.fd {
            return Err(DecodeError::WrongFormat { id, expected_fd: layout.fd });
        }
        if data.len() != usize::from(layout.len) {
            return Err(DecodeError::WrongLength { id, expected: layout.len, got: data.len() });
        }
        let mut raw = [0i64; AXES];
        let mut axis_mask = 0u8;
        for (k, j) in layout.axis_range().enumerate() {
            let start = k as u32 * u32::from(layout.field_bits);
            raw[j] = bits::get_signed(data, start, u32::from(layout.field_bits));
            axis_mask |= 1 << j;
        }
        let counter = bits::get(data, layout.counter_start(), u32::from(layout.counter_bits)) as u8;
        let fields = Fields { frame: index as u8, counter, counter_bits: layout.counter_bits, raw, axis_mask };
        Ok(if encoder { Message::Encoder(fields) } else { Message::Torque(fields) })
    }
}
