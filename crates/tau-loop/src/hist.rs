//! Timing statistics that cost nothing to record: [`Histogram`], a preallocated log-linear histogram of
//! nanosecond durations (exact below 64 ns, then 64 buckets per power of two: ≤ 1.6 % relative resolution,
//! up to 2²⁷ ns ≈ 134 ms, an overflow count above), and [`Timing`], one histogram per [`Phase`] of the cycle.
//! Recording is a few integer operations and one increment: no allocation, no branch on data size, no loop.
//!
//! Ours rather than the `hdrhistogram` crate (7.6, weighed for issue #12), measured by `cargo bench -p
//! tau-loop --bench hist` (`benches/hist.rs`; 2-core VM under load, two runs): one `record` costs 3.9–4.0 ns
//! here, 7.5 ns with hdrhistogram (`new_with_bounds`, no auto-resize, so it does not allocate either) and
//! 9.2–9.8 ns for it wrapped in what a replacement would still have to keep itself, on the real-time thread 8
//! times a cycle. A histogram here is 11.3 kB (1408 buckets, relative width ≤ 1/64); hdrhistogram's nearest
//! precision that meets that (2 significant digits, 1/128) is 21.6 kB (2688 buckets), and 1 digit is 1/16.
//! Nor does it keep by itself what the callers read: a value above its range is refused and counted nowhere
//! (recording 100, 200, 300 and 2³⁰ ns gives count 3 and max 301 there, count 4 and max 2³⁰ here), its
//! maximum is the top of a bucket (301 for 300) and its mean is taken from bucket midpoints (200.33 for 100,
//! 200, 300, here 200). A replacement would so keep the count, sum, min, max, overflow and the rank walk of
//! `quantile_ns` and drop only the index arithmetic of `index` and `bucket_range`, for twice the memory and
//! 2.3–2.5× the recording time.
//!
//! Not here: clocks (the caller measures), logging (the non-real-time side reads these).

use std::fmt;

/// Sub-buckets per power of two (and the exact range below it).
const SUB: u64 = 64;
const SUB_BITS: u32 = 6;
/// Values up to `2^TOP_BITS − 1` ns are bucketed; above goes to the overflow count.
const TOP_BITS: u32 = 27;
/// Number of buckets: 64 exact + 64 per octave from 2⁶ to 2²⁷.
pub const BUCKETS: usize = (SUB + SUB * (TOP_BITS - SUB_BITS) as u64) as usize;

/// A fixed-resolution histogram of durations in ns. All memory is allocated by [`Histogram::new`].
#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u64]>,
    overflow: u64,
    count: u64,
    sum_ns: u128,
    min_ns: u64,
    max_ns: u64,
}

impl fmt::Debug for Histogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Histogram").field("count", &self.count).field("max_ns", &self.max_ns).finish_non_exhaustive()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Bucket index of a value (< 2^TOP_BITS).
fn index(v: u64) -> usize {
    if v < SUB {
        return v as usize;
    }
    let octave = 63 - v.leading_zeros(); // ≥ SUB_BITS
    let shift = octave - SUB_BITS;
    let sub = (v >> shift) - SUB; // 0..SUB
    (SUB + u64::from(shift) * SUB + sub) as usize
}

/// Lowest value of a bucket and its width.
fn bucket_range(i: usize) -> (u64, u64) {
    let i = i as u64;
    if i < SUB {
        return (i, 1);
    }
    let shift = (i - SUB) / SUB;
    let sub = (i - SUB) % SUB;
    ((SUB + sub) << shift, 1 << shift)
}

impl Histogram {
    /// An empty histogram (allocates its buckets once).
    pub fn new() -> Histogram {
        Histogram {
            counts: vec![0; BUCKETS].into_boxed_slice(),
            overflow: 0,
            count: 0,
            sum_ns: 0,
            min_ns: u64::MAX,
            max_ns: 0,
        }
    }

    /// Adds one value (ns). Never allocates, never fails: values above the range count as overflow and still
    /// update the maximum.
    #[inline]
    pub fn record(&mut self, v_ns: u64) {
        if v_ns >> TOP_BITS == 0 {
            self.counts[index(v_ns)] += 1;
        } else {
            self.overflow += 1;
        }
        self.count += 1;
        self.sum_ns += u128::from(v_ns);
        self.min_ns = self.min_ns.min(v_ns);
        self.max_ns = self.max_ns.max(v_ns);
    }

    /// Number of values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Values above the bucketed range (≥ 2²⁷ ns).
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// Largest value (ns); 0 when empty.
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// Smallest value (ns); 0 when empty.
    pub fn min_ns(&self) -> u64 {
        if self.count == 0 { 0 } else { self.min_ns }
    }

    /// Mean (ns); 0 when empty.
    pub fn mean_ns(&self) -> f64 {
        if self.count == 0 { 0.0 } else { self.sum_ns as f64 / self.count as f64 }
    }

    /// The `q`-quantile (0 < q ≤ 1) as the upper edge of its bucket (never above the maximum): the smallest
    /// bucketed value v such that at least ⌈q·count⌉ values are ≤ v. 0 when empty.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let (low, width) = bucket_range(i);
                return (low + width - 1).min(self.max_ns);
            }
        }
        self.max_ns
    }

    /// Adds another histogram's values to this one.
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.overflow += other.overflow;
        self.count += other.count;
        self.sum_ns += other.sum_ns;
        self.min_ns = self.min_ns.min(other.min_ns);
        self.max_ns = self.max_ns.max(other.max_ns);
    }

    /// Empties it (no allocation).
    pub fn clear(&mut self) {
        self.counts.fill(0);
        self.overflow = 0;
        self.count = 0;
        self.sum_ns = 0;
        self.min_ns = u64::MAX;
        self.max_ns = 0;
    }

    /// p50, p99, p99.9 and max, the numbers reported everywhere.
    pub fn summary(&self) -> Summary {
        Summary {
            count: self.count,
            p50_ns: self.quantile_ns(0.5),
            p99_ns: self.quantile_ns(0.99),
            p999_ns: self.quantile_ns(0.999),
            max_ns: self.max_ns,
        }
    }
}

/// The usual quantiles of a [`Histogram`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    /// Number of values.
    pub count: u64,
    /// Median (ns).
    pub p50_ns: u64,
    /// 99th percentile (ns).
    pub p99_ns: u64,
    /// 99.9th percentile (ns).
    pub p999_ns: u64,
    /// Maximum (ns).
    pub max_ns: u64,
}

/// A timed part of the cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// `Device::read`.
    Read,
    /// Forward kinematics (marked by the cycle function).
    Fk,
    /// Collision detection (marked by the cycle function).
    Collide,
    /// Inverse kinematics (marked by the cycle function).
    Ik,
    /// The control law and anything of the cycle function not marked otherwise.
    Control,
    /// `Device::write_torques` + `Device::sync`.
    Write,
    /// The whole cycle, from wake-up to the end of the write.
    Cycle,
    /// Wake-up latency: wake-up time minus deadline.
    Wakeup,
}

impl Phase {
    /// Number of phases.
    pub const COUNT: usize = 8;
    /// All phases, in index order.
    pub const ALL: [Phase; Phase::COUNT] =
        [Phase::Read, Phase::Fk, Phase::Collide, Phase::Ik, Phase::Control, Phase::Write, Phase::Cycle, Phase::Wakeup];

    /// A phase of the cycle function (`fk`, `collide`, `ik`, `control`).
    pub fn is_cycle_fn(self) -> bool {
        matches!(self, Phase::Fk | Phase::Collide | Phase::Ik | Phase::Control)
    }

    /// Index into per-phase arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short name for tables and logs.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Read => "read",
            Phase::Fk => "fk",
            Phase::Collide => "collide",
            Phase::Ik => "ik",
            Phase::Control => "control",
            Phase::Write => "write",
            Phase::Cycle => "cycle",
            Phase::Wakeup => "wakeup",
        }
    }
}

/// One [`Histogram`] per [`Phase`].
#[derive(Clone, Debug, Default)]
pub struct Timing {
    hist: [Histogram; Phase::COUNT],
}

impl Timing {
    /// Empty histograms (allocated here, once).
    pub fn new() -> Timing {
        Timing::default()
    }

    /// Records one cycle's phase times (ns), as in [`crate::Telemetry::phase_ns`]. The cycle function's
    /// phases (`fk`, `collide`, `ik`, `control`) only if it ran, so cycles without it do not count as 0 ns.
    #[inline]
    pub fn record_cycle(&mut self, phase_ns: &[u32; Phase::COUNT], cycle_fn_ran: bool) {
        for (p, &v) in Phase::ALL.iter().zip(phase_ns) {
            if cycle_fn_ran || !p.is_cycle_fn() {
                self.hist[p.index()].record(u64::from(v));
            }
        }
    }

    /// The histogram of one phase.
    pub fn phase(&self, phase: Phase) -> &Histogram {
        &self.hist[phase.index()]
    }

    /// Adds another set of histograms to this one.
    pub fn merge(&mut self, other: &Timing) {
        for (a, b) in self.hist.iter_mut().zip(&other.hist) {
            a.merge(b);
        }
    }

    /// Empties every histogram.
    pub fn clear(&mut self) {
        self.hist.iter_mut().for_each(Histogram::clear);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_tile_the_range_without_gaps() {
        let mut next = 0;
        for i in 0..BUCKETS {
            let (low, width) = bucket_range(i);
            assert_eq!(low, next, "bucket {i}");
            assert_eq!(index(low), i);
            assert_eq!(index(low + width - 1), i);
            assert!(width as f64 / low.max(1) as f64 <= 1.0 / 64.0 + 1e-12 || low < 64);
            next = low + width;
        }
        assert_eq!(next, 1 << TOP_BITS, "the buckets end at 2^27 ns");
        assert!(next > 100_000_000, "the range covers 100 ms");
    }

    fn check_quantiles(values: &[u64]) {
        let mut h = Histogram::new();
        values.iter().for_each(|&v| h.record(v));
        let mut sorted = values.to_vec();
        sorted.sort_unstable();
        for q in [0.01, 0.5, 0.9, 0.99, 0.999, 1.0] {
            let rank = ((q * sorted.len() as f64).ceil() as usize).max(1);
            let exact = sorted[rank - 1];
            let got = h.quantile_ns(q);
            assert!(got >= exact, "q={q}: {got} < exact {exact}");
            assert!(got as f64 <= exact as f64 * (1.0 + 1.0 / 64.0) + 1.0, "q={q}: {got} vs exact {exact}");
        }
        assert_eq!(h.max_ns(), *sorted.last().unwrap());
        assert_eq!(h.min_ns(), sorted[0]);
        assert_eq!(h.count(), values.len() as u64);
    }

    #[test]
    fn quantiles_are_within_the_resolution() {
        // A deterministic spread from 1 ns to ~100 ms (xorshift).
        let mut x = 0x9E37_79B9_7F4A_7C15_u64;
        let values: Vec<u64> = (0..50_000)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let octave = x % 27;
                1 + (x >> 8) % (1 << octave)
            })
            .collect();
        check_quantiles(&values);
        check_quantiles(&[5]);
        check_quantiles(&[0, 63, 64, 65, 127, 128, 1_000_000]);
    }

    #[test]
    fn overflow_is_counted_and_keeps_the_maximum() {
        let mut h = Histogram::new();
        h.record(10);
        h.record(1 << 30);
        assert_eq!(h.overflow(), 1);
        assert_eq!(h.max_ns(), 1 << 30);
        assert_eq!(h.quantile_ns(1.0), 1 << 30);
        assert_eq!(h.quantile_ns(0.5), 10);
    }

    #[test]
    fn merge_and_clear() {
        let (mut a, mut b) = (Histogram::new(), Histogram::new());
        a.record(100);
        b.record(200);
        b.record(300);
        a.merge(&b);
        assert_eq!((a.count(), a.min_ns(), a.max_ns()), (3, 100, 300));
        assert_eq!(a.mean_ns(), 200.0);
        a.clear();
        assert_eq!((a.count(), a.max_ns(), a.quantile_ns(0.5)), (0, 0, 0));
        a.record(7);
        assert_eq!(a.summary(), Summary { count: 1, p50_ns: 7, p99_ns: 7, p999_ns: 7, max_ns: 7 });
    }

    #[test]
    fn phases_index_their_arrays() {
        for (i, p) in Phase::ALL.iter().enumerate() {
            assert_eq!(p.index(), i);
        }
        let mut t = Timing::new();
        let mut ns = [0; Phase::COUNT];
        ns[Phase::Ik.index()] = 42;
        ns[Phase::Read.index()] = 7;
        t.record_cycle(&ns, true);
        assert_eq!(t.phase(Phase::Ik).max_ns(), 42);
        assert_eq!(t.phase(Phase::Fk).max_ns(), 0);
        t.record_cycle(&ns, false);
        assert_eq!(
            (t.phase(Phase::Ik).count(), t.phase(Phase::Read).count()),
            (1, 2),
            "no cycle function, no fk..control"
        );
    }
}
