//! Criterion bench of recording one duration, as the real-time loop does for each phase of every cycle: our
//! [`tau_loop::Histogram`] against the `hdrhistogram` crate configured for no allocation after construction
//! (`new_with_bounds`, no auto-resize) at the nearest precision that meets ours (2 significant digits: ours
//! is ≤ 1/64, hdrhistogram's 1 digit is 1/16), raw and wrapped in what a drop-in replacement would still keep
//! itself (the overflow count, the exact sum for the mean and the exact min/max: hdrhistogram's are rounded to
//! their bucket). Before the timings it prints each one's memory per histogram and worst relative bucket width
//! over the range 64 ns .. 2²⁷ ns. The measured numbers and the decision are in `src/hist.rs`'s `//!` doc.
//!
//! Not here: quantile accuracy tests (`src/hist.rs`), timing assertions.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tau_loop::{BUCKETS, Histogram};

/// Highest value ours buckets (2²⁷ − 1 ns).
const HIGH: u64 = (1 << 27) - 1;

/// Phase-like durations: log-uniform over 64 ns .. 128 µs, a deterministic xorshift draw.
fn values() -> Vec<u64> {
    let mut x = 0x9E37_79B9_7F4A_7C15_u64;
    (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let octave = 6 + x % 11;
            (1 << octave) + (x >> 8) % (1 << octave)
        })
        .collect()
}

fn hdr(sigfig: u8) -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, HIGH, sigfig).expect("valid bounds")
}

/// What a replacement of ours by hdrhistogram would record: the crate's buckets plus our own exact fields.
struct Wrapped {
    hdr: hdrhistogram::Histogram<u64>,
    overflow: u64,
    count: u64,
    sum_ns: u128,
    min_ns: u64,
    max_ns: u64,
}

impl Wrapped {
    #[inline]
    fn record(&mut self, v: u64) {
        if self.hdr.record(v).is_err() {
            self.overflow += 1;
        }
        self.count += 1;
        self.sum_ns += u128::from(v);
        self.min_ns = self.min_ns.min(v);
        self.max_ns = self.max_ns.max(v);
    }
}

/// Largest (bucket width − 1) / value over 64 ns .. 2²⁷ ns (the error of an upper-edge quantile).
fn worst_width(width: impl Fn(u64) -> u64) -> f64 {
    (6..27)
        .flat_map(|o| (0..512).map(move |k| (1u64 << o) + k * (1 << o) / 512))
        .map(|v| (width(v) - 1) as f64 / v as f64)
        .fold(0.0, f64::max)
}

fn report_memory() {
    let ours = std::mem::size_of::<Histogram>() + BUCKETS * std::mem::size_of::<u64>();
    let width_ours = worst_width(|v| {
        // The bucket of v: its low edge is v with all but the top 7 bits cleared, width 2^(octave − 6).
        1 << (63 - v.leading_zeros()).saturating_sub(6)
    });
    eprintln!("ours: {BUCKETS} buckets, {ours} B per histogram, worst relative width {width_ours:.5}");
    for sigfig in [1, 2] {
        let h = hdr(sigfig);
        let bytes = std::mem::size_of::<hdrhistogram::Histogram<u64>>() + h.distinct_values() * 8;
        let width = worst_width(|v| h.equivalent_range(v));
        eprintln!(
            "hdrhistogram sigfig {sigfig}: {} buckets, {bytes} B per histogram (u64 counts), worst relative width {width:.5}",
            h.distinct_values()
        );
    }
    // What the crate itself reports: values above its range are refused (not counted), the maximum is the top
    // of its bucket, the mean is taken from bucket midpoints.
    let (mut o, mut h) = (Histogram::new(), hdr(2));
    for v in [100, 200, 300, 1 << 30] {
        o.record(v);
        let _ = h.record(v);
    }
    eprintln!(
        "after 100, 200, 300, 2^30 ns: ours count {} max {} p100 {}; hdrhistogram count {} max {} p100 {}",
        o.count(),
        o.max_ns(),
        o.quantile_ns(1.0),
        h.len(),
        h.max(),
        h.value_at_quantile(1.0)
    );
    let (mut o, mut h) = (Histogram::new(), hdr(2));
    for v in [100, 200, 300] {
        o.record(v);
        let _ = h.record(v);
    }
    eprintln!(
        "after 100, 200, 300 ns: ours max {} mean {}; hdrhistogram max {} mean {:.2}",
        o.max_ns(),
        o.mean_ns(),
        h.max(),
        h.mean()
    );
}

fn record(c: &mut Criterion) {
    report_memory();
    let values = values();
    let mut g = c.benchmark_group("hist_record");
    g.throughput(Throughput::Elements(values.len() as u64));
    let mut ours = Histogram::new();
    g.bench_function("ours", |b| b.iter(|| values.iter().for_each(|&v| ours.record(black_box(v)))));
    let mut raw = hdr(2);
    g.bench_function("hdrhistogram_raw", |b| {
        b.iter(|| values.iter().for_each(|&v| black_box(raw.record(black_box(v))).unwrap_or_default()))
    });
    let mut wrapped = Wrapped { hdr: hdr(2), overflow: 0, count: 0, sum_ns: 0, min_ns: u64::MAX, max_ns: 0 };
    g.bench_function("hdrhistogram_wrapped", |b| b.iter(|| values.iter().for_each(|&v| wrapped.record(black_box(v)))));
    g.finish();
    black_box((
        ours.count(),
        raw.len(),
        wrapped.count,
        wrapped.overflow,
        wrapped.sum_ns,
        wrapped.min_ns,
        wrapped.max_ns,
    ));
}

criterion_group!(benches, record);
criterion_main!(benches);
