//! Rolling counters: how a received counter relates to the one expected ([`classify`]), and the assembly of one
//! encoder sample from the cycle's encoder frames ([`SampleAssembler`]), which reports stale, repeated and
//! skipped frames as values.
//!
//! Not here: what the loop does about a missing sample (its stale-encoder detector).

use crate::plan::{AXES, Fields};

/// How a received counter relates to the expected one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CounterStep {
    /// The expected counter.
    Expected,
    /// Newer than expected by `ahead` (some SYNCs were not seen, or the sender runs ahead).
    Ahead {
        /// How many counts ahead (≥ 1).
        ahead: u8,
    },
    /// Older than expected by `behind` (a late or repeated frame of an earlier cycle).
    Behind {
        /// How many counts behind (≥ 1).
        behind: u8,
    },
}

/// Compares `got` with `expected` modulo `2^bits` (`bits` in 1..=8); half the range counts as ahead, the other
/// half as behind.
pub fn classify(expected: u8, got: u8, bits: u8) -> CounterStep {
    let bits = bits.clamp(1, 8);
    let modulus = 1u16 << bits;
    let mask = modulus - 1;
    let delta = (u16::from(got).wrapping_sub(u16::from(expected))) & mask;
    if delta == 0 {
        CounterStep::Expected
    } else if delta < modulus / 2 || modulus == 2 {
        CounterStep::Ahead { ahead: delta as u8 }
    } else {
        CounterStep::Behind { behind: (modulus - delta) as u8 }
    }
}

/// What one encoder frame did to the sample being assembled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Assembly {
    /// Accepted; more frames of this cycle are missing.
    Partial,
    /// Accepted; the sample is complete (read it with [`SampleAssembler::raw`]).
    Complete,
    /// A frame of this cycle that already arrived (repeated): ignored.
    Repeated,
    /// A frame of an earlier cycle (late or replayed): ignored.
    Stale {
        /// Counts behind the expected counter.
        behind: u8,
    },
    /// A frame whose counter is ahead of the last SYNC sent: ignored (no SYNC had asked for it).
    Ahead {
        /// Counts ahead.
        ahead: u8,
    },
}

/// Collects the encoder frames answering one SYNC into one sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleAssembler {
    expected: u8,
    full_mask: u8,
    got_mask: u8,
    done: bool,
    raw: [i64; AXES],
}

impl SampleAssembler {
    /// An assembler for a plan whose encoder frames cover `full_mask` (bit j = joint j; all six: `0x3F`).
    pub fn new(full_mask: u8) -> SampleAssembler {
        SampleAssembler { expected: 0, full_mask, got_mask: 0, done: true, raw: [0; AXES] }
    }

    /// A SYNC with `counter` was sent: from now on frames with that counter make up the sample.
    pub fn start(&mut self, counter: u8) {
        self.expected = counter;
        self.got_mask = 0;
        self.done = false;
    }

    /// The counter of the sample being assembled.
    pub fn expected(&self) -> u8 {
        self.expected
    }

    /// Takes one decoded encoder frame.
    pub fn accept(&mut self, fields: &Fields) -> Assembly {
        match classify(self.expected, fields.counter, fields.counter_bits) {
            CounterStep::Behind { behind } => return Assembly::Stale { behind },
            CounterStep::Ahead { ahead } => return Assembly::Ahead { ahead },
            CounterStep::Expected => {}
        }
        if self.done || self.got_mask & fields.axis_mask != 0 {
            return Assembly::Repeated;
        }
        for j in 0..AXES {
            if fields.axis_mask & (1 << j) != 0 {
                self.raw[j] = fields.raw[j];
            }
        }
        self.got_mask |= fields.axis_mask;
        if self.got_mask & self.full_mask == self.full_mask {
            self.done = true;
            Assembly::Complete
        } else {
            Assembly::Partial
        }
    }

    /// The raw counts of the last complete sample (or of the partial one being assembled).
    pub fn raw(&self) -> &[i64; AXES] {
        &self.raw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_expected_counter_is_the_last_syncs() {
        let mut a = SampleAssembler::new(0x3F);
        for counter in [7, 200, 0, 255] {
            a.start(counter);
            assert_eq!(a.expected(), counter);
        }
    }

    #[test]
    fn counters_classify_modulo_their_width() {
        let cases = [
            (3, 3, 4, CounterStep::Expected),
            (3, 4, 4, CounterStep::Ahead { ahead: 1 }),
            (3, 2, 4, CounterStep::Behind { behind: 1 }),
            (15, 0, 4, CounterStep::Ahead { ahead: 1 }),
            (0, 15, 4, CounterStep::Behind { behind: 1 }),
            // Only the low `bits` bits of an 8-bit SYNC counter are compared.
            (0x13, 0x03, 4, CounterStep::Expected),
            (0x13, 0x0B, 4, CounterStep::Behind { behind: 8 }),
            (0xFF, 0x00, 8, CounterStep::Ahead { ahead: 1 }),
            (10, 138, 8, CounterStep::Behind { behind: 128 }),
        ];
        for (expected, got, bits, want) in cases {
            assert_eq!(classify(expected, got, bits), want, "classify({expected}, {got}, {bits})");
        }
    }

    fn fields(counter: u8, mask: u8, value: i64) -> Fields {
        let mut raw = [0; AXES];
        for (j, r) in raw.iter_mut().enumerate() {
            if mask & (1 << j) != 0 {
                *r = value;
            }
        }
        Fields { frame: 0, counter, counter_bits: 4, raw, axis_mask: mask }
    }

    #[test]
    fn a_sample_completes_when_every_frame_of_the_cycle_arrived_once() {
        let mut a = SampleAssembler::new(0x3F);
        a.start(5);
        assert_eq!(a.accept(&fields(5, 0x07, 11)), Assembly::Partial);
        assert_eq!(a.accept(&fields(5, 0x07, 99)), Assembly::Repeated, "the same frame twice");
        assert_eq!(a.accept(&fields(4, 0x38, 99)), Assembly::Stale { behind: 1 });
        assert_eq!(a.accept(&fields(6, 0x38, 99)), Assembly::Ahead { ahead: 1 });
        assert_eq!(a.accept(&fields(5, 0x38, 22)), Assembly::Complete);
        assert_eq!(a.raw(), &[11, 11, 11, 22, 22, 22]);
        assert_eq!(a.accept(&fields(5, 0x38, 33)), Assembly::Repeated, "after completion");
        assert_eq!(a.raw(), &[11, 11, 11, 22, 22, 22], "a repeat does not change the sample");
    }

    #[test]
    fn a_new_sync_abandons_the_partial_sample() {
        let mut a = SampleAssembler::new(0x3F);
        a.start(1);
        assert_eq!(a.accept(&fields(1, 0x07, 1)), Assembly::Partial);
        a.start(2);
        assert_eq!(a.accept(&fields(2, 0x38, 2)), Assembly::Partial, "half of cycle 1 does not count for cycle 2");
        assert_eq!(a.accept(&fields(2, 0x07, 2)), Assembly::Complete);
    }
}
