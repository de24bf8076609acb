//! Worst-case bus load of a plan: the time every frame of one cycle occupies the bus, with the most stuff bits
//! its length allows, over the cycle period.
//!
//! Classic frame, 11-bit id, `n` data bytes: 47 + 8n bits (SOF, id, RTR, IDE, r0, DLC, data, CRC 15, CRC
//! delimiter, ACK slot and delimiter, EOF 7, intermission 3), of which 34 + 8n (SOF to the end of the CRC) are
//! subject to stuffing, worst case one stuff bit per four after the first: ⌊(34 + 8n − 1)/4⌋.
//!
//! CAN FD frame, 11-bit id, bit-rate switch, `n` data bytes (a valid FD length):
//! - arbitration phase at the nominal rate: SOF, id 11, RRS, IDE, FDF, res, BRS (17 bits), their worst-case
//!   stuff bits ⌊(17 − 1)/4⌋ = 4, and the tail CRC delimiter, ACK slot and delimiter, EOF 7, intermission 3
//!   (13 bits);
//! - data phase at the data rate: ESI, DLC 4, data 8n, the dynamic stuff bits of SOF…data beyond the 4 already
//!   counted (⌊(22 + 8n − 1)/4⌋ − 4), the stuff count (4 bits), the CRC (17 bits up to 16 data bytes, 21 above)
//!   and its fixed stuff bits, one per four bits of stuff count + CRC: ⌈(4 + CRC)/4⌉ (6 or 7).
//!
//! Not here: the measured load (counted from a candump log by the HIL harness).

use crate::plan::{BusKind, FrameLayout, Plan, SYNC_LEN};

/// Worst-case length of a classic frame with an 11-bit id and `len` data bytes (bits, stuff bits included).
pub fn classic_frame_bits(len: u8) -> u32 {
    let n = u32::from(len.min(8));
    // 47 fixed bits and 8n data bits; the 34 + 8n bits from SOF to the CRC are stuffed, at worst one stuff bit per
    // four after the first: ⌊(33 + 8n) / 4⌋ = 8 + 2n (8n is a multiple of 4). Written as the sum so that no term
    // is a no-op (the `− 1` of the general formula changes nothing here).
    47 + 8 * n + (8 + 2 * n)
}

/// Worst-case bits of a CAN FD frame (11-bit id, bit-rate switch) with `len` data bytes:
/// `(nominal-rate bits, data-rate bits)`.
pub fn fd_frame_bits(len: u8) -> (u32, u32) {
    let n = u32::from(len.min(64));
    // Nominal rate: SOF, the 11-bit id, RRS, IDE, FDF, res, BRS (17 bits, at worst ⌊16 / 4⌋ = 4 stuff bits), then
    // the ACK slot and delimiter, EOF and the 3-bit intermission (13 bits, not stuffed): 34.
    let arbitration = 17 + 4 + 13;
    let crc: u32 = if n <= 16 { 17 } else { 21 };
    let fixed_stuff = (4 + crc).div_ceil(4);
    // Dynamic stuffing runs from SOF to the data's end (22 + 8n bits, ⌊(21 + 8n) / 4⌋ = 5 + 2n at worst); the 4
    // of the arbitration bits are counted above: 1 + 2n in the data phase.
    let dynamic_stuff = 1 + 2 * n;
    let data = 1 + 4 + 8 * n + dynamic_stuff + 4 + crc + fixed_stuff;
    (arbitration, data)
}

/// One frame's share of a cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameLoad {
    /// Identifier.
    pub id: u16,
    /// Data length (bytes).
    pub len: u8,
    /// CAN FD.
    pub fd: bool,
    /// Worst-case bus time (s).
    pub time_s: f64,
}

/// The worst-case load of one cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct BusLoad {
    /// Every frame of a cycle (SYNC, torques, encoders).
    pub frames: Vec<FrameLoad>,
    /// Their total worst-case bus time (s).
    pub cycle_time_s: f64,
    /// The cycle period (s).
    pub period_s: f64,
}

impl BusLoad {
    /// Worst-case fraction of the bus used (0..; above 1 the plan cannot run at all).
    pub fn fraction(&self) -> f64 {
        self.cycle_time_s / self.period_s
    }

    /// Frames per cycle.
    pub fn frames_per_cycle(&self) -> usize {
        self.frames.len()
    }
}

impl Plan {
    /// Worst-case time of one frame of this plan on its bus (s).
    pub fn frame_time_s(&self, len: u8, fd: bool) -> f64 {
        let spec = self.spec();
        let nominal = f64::from(spec.nominal_bitrate_bps);
        if fd {
            let (a, d) = fd_frame_bits(len);
            f64::from(a) / nominal + f64::from(d) / f64::from(spec.data_bitrate_bps)
        } else {
            f64::from(classic_frame_bits(len)) / nominal
        }
    }

    /// The worst-case load of one cycle while enabled (torque frames sent).
    pub fn bus_load(&self) -> BusLoad {
        let mut frames = vec![FrameLoad {
            id: self.spec().sync_id,
            len: SYNC_LEN,
            fd: false,
            time_s: self.frame_time_s(SYNC_LEN, false),
        }];
        let add = |frames: &mut Vec<FrameLoad>, layouts: &[FrameLayout]| {
            for l in layouts {
                frames.push(FrameLoad { id: l.id, len: l.len, fd: l.fd, time_s: self.frame_time_s(l.len, l.fd) });
            }
        };
        add(&mut frames, self.torque_frames());
        add(&mut frames, self.encoder_frames());
        let cycle_time_s = frames.iter().map(|f| f.time_s).sum();
        debug_assert!(self.bus() == BusKind::Fd || frames.iter().all(|f| !f.fd));
        BusLoad { frames, cycle_time_s, period_s: self.spec().period_s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_worst_case_matches_the_textbook_figures() {
        // Davis et al., "CAN schedulability analysis refuted, revisited and revised" (2007): 8 bytes → 135 bits,
        // 0 bytes → 55 bits with the 11-bit id.
        assert_eq!(classic_frame_bits(8), 135);
        assert_eq!(classic_frame_bits(0), 55);
        assert_eq!(classic_frame_bits(1), 65);
        assert_eq!(classic_frame_bits(200), 135, "lengths are capped at 8");
    }

    #[test]
    fn fd_bits_split_into_phases_with_the_longer_crc_above_16_bytes() {
        // 16 bytes: 34 nominal; data 1 + 4 + 128 + (149/4 − 4 = 33) + 4 + 17 + 6 = 193.
        assert_eq!(fd_frame_bits(16), (34, 193));
        // 64 bytes: data 1 + 4 + 512 + (533/4 − 4 = 129) + 4 + 21 + 7 = 678.
        assert_eq!(fd_frame_bits(64), (34, 678));
        // 20 bytes switches to CRC-21 and 7 fixed stuff bits.
        let (_, d16) = fd_frame_bits(16);
        let (_, d20) = fd_frame_bits(20);
        assert_eq!(d20 - d16, 32 + 8 + 4 + 1);
    }
}
