//! A bounded, lock-free, single-producer single-consumer ring of `Copy` values: the real-time loop pushes one
//! [`crate::Telemetry`] per cycle, the non-real-time side pops them. [`Producer::push`] never blocks and never
//! allocates: when the ring is full the value is dropped and counted. Capacity is fixed at construction.
//!
//! The queue itself is [`rtrb`] (a wait-free Lamport queue with cached indices on padded cache lines, no
//! dependencies, all memory allocated by [`ring`]); this module adds only what the loop needs on top of it: the
//! drop counter both ends can read, and `push`/`pop` shaped as `bool`/`Option`. No `unsafe` here. That a push
//! or pop after construction allocates nothing is proven by `taud`'s counting-allocator test (`cargo test
//! --release -p taud --test daemon -- alloc`), which runs the loop with these rings.
//!
//! Not here: multi-producer or multi-consumer use (the handles are not `Clone`; `push`/`pop` take `&mut self`).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// Keeps the drop counter on its own cache line.
#[repr(align(64))]
struct Padded<T>(T);

/// The writing end. Owned by exactly one thread at a time.
pub struct Producer<T> {
    inner: rtrb::Producer<T>,
    dropped: Arc<Padded<AtomicU64>>,
}

/// The reading end. Owned by exactly one thread at a time.
pub struct Consumer<T> {
    inner: rtrb::Consumer<T>,
    dropped: Arc<Padded<AtomicU64>>,
}

/// Makes a ring holding `capacity` values (at least 1) and returns its two ends. All memory is allocated here.
pub fn ring<T: Copy + Send>(capacity: usize) -> (Producer<T>, Consumer<T>) {
    let (tx, rx) = rtrb::RingBuffer::new(capacity.max(1));
    let dropped = Arc::new(Padded(AtomicU64::new(0)));
    (Producer { inner: tx, dropped: Arc::clone(&dropped) }, Consumer { inner: rx, dropped })
}

impl<T: Copy + Send> Producer<T> {
    /// Appends `value`; returns `false` (and counts a drop) if the ring is full. Never blocks or allocates.
    #[inline]
    pub fn push(&mut self, value: T) -> bool {
        let pushed = self.inner.push(value).is_ok();
        if !pushed {
            self.dropped.0.fetch_add(1, Ordering::Relaxed);
        }
        pushed
    }

    /// Values dropped because the ring was full, since creation.
    pub fn dropped(&self) -> u64 {
        self.dropped.0.load(Ordering::Relaxed)
    }

    /// Capacity in values.
    pub fn capacity(&self) -> usize {
        self.inner.buffer().capacity()
    }
}

impl<T: Copy + Send> Consumer<T> {
    /// Takes the oldest value, if any. Never blocks.
    #[inline]
    pub fn pop(&mut self) -> Option<T> {
        self.inner.pop().ok()
    }

    /// Values dropped by the producer because the ring was full, since creation.
    pub fn dropped(&self) -> u64 {
        self.dropped.0.load(Ordering::Relaxed)
    }

    /// Values waiting (a snapshot).
    pub fn len(&self) -> usize {
        self.inner.slots()
    }

    /// Whether nothing is waiting (a snapshot).
    pub fn is_empty(&self) -> bool {
        self.inner.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_order_capacity_and_drops() {
        let (mut tx, mut rx) = ring::<u32>(4);
        assert_eq!(tx.capacity(), 4);
        assert_eq!(ring::<u32>(0).0.capacity(), 1, "never zero");
        assert_eq!(rx.pop(), None);
        for i in 0..4 {
            assert!(tx.push(i));
        }
        assert!(!tx.push(99), "full: dropped");
        assert_eq!(tx.dropped(), 1);
        assert_eq!(rx.len(), 4);
        assert_eq!(rx.pop(), Some(0));
        assert!(tx.push(4));
        assert_eq!((1..=4).map(|_| rx.pop().unwrap()).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
        assert!(rx.is_empty());
        assert_eq!(rx.dropped(), 1);
    }

    #[test]
    fn indices_wrap_around() {
        let (mut tx, mut rx) = ring::<u64>(3);
        for i in 0..10_000u64 {
            assert!(tx.push(i));
            assert_eq!(rx.pop(), Some(i));
        }
    }

    /// Two threads, a small ring, a payload whose parts must agree (a torn or reordered read would show):
    /// everything received is in order and intact, and received + dropped = sent.
    #[test]
    fn two_thread_stress() {
        const N: u64 = 500_000;
        let (mut tx, mut rx) = ring::<[u64; 8]>(64);
        let producer = std::thread::spawn(move || {
            let mut sent = 0;
            for i in 0..N {
                if tx.push([i; 8]) {
                    sent += 1;
                }
                if i % 1024 == 0 {
                    std::thread::yield_now();
                }
            }
            (sent, tx.dropped())
        });
        let mut received = 0u64;
        let mut last: Option<u64> = None;
        loop {
            match rx.pop() {
                Some(v) => {
                    assert!(v.iter().all(|&x| x == v[0]), "torn value {v:?}");
                    assert!(last.is_none_or(|l| v[0] > l), "out of order: {} after {last:?}", v[0]);
                    last = Some(v[0]);
                    received += 1;
                }
                None if producer.is_finished() && rx.is_empty() => break,
                None => std::hint::spin_loop(),
            }
        }
        let (sent, dropped) = producer.join().unwrap();
        assert_eq!(received, sent);
        assert_eq!(sent + dropped, N);
        assert!(received > 0);
    }
}
