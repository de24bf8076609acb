//! A bounded, lock-free, single-producer single-consumer ring of `Copy` values: the real-time loop pushes one
//! [`crate::CycleRecord`] per cycle, the non-real-time side pops them. [`Producer::push`] never blocks and never
//! allocates: when the ring is full the value is dropped and counted. Capacity is fixed at construction.
//!
//! Classic Lamport queue: the producer owns `head`, the consumer owns `tail`; each publishes its index with a
//! `Release` store after touching a slot and reads the other's with an `Acquire` load, so a slot's contents
//! are visible before its index is. Each side caches the other's index and re-reads it only when it seems
//! full (empty), keeping the shared cache lines quiet.
//!
//! This is the crate's only `unsafe` code (slot access through `UnsafeCell`); each block states why it is sound.
//!
//! Not here: multi-producer or multi-consumer use (the handles are not `Clone`; `push`/`pop` take `&mut self`).
#![allow(unsafe_code)]

use std::cell::UnsafeCell;
use std::mem::MaybeUninit;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

/// Keeps each index on its own cache line.
#[repr(align(64))]
struct Padded<T>(T);

struct Shared<T> {
    slots: Box<[UnsafeCell<MaybeUninit<T>>]>,
    mask: usize,
    /// Next slot the producer writes (monotonic, wrapping).
    head: Padded<AtomicUsize>,
    /// Next slot the consumer reads (monotonic, wrapping).
    tail: Padded<AtomicUsize>,
    dropped: Padded<AtomicU64>,
}

// SAFETY: `Shared` is only reachable through one `Producer` and one `Consumer`. A slot is written only by the
// producer while it is outside [tail, head) and read only by the consumer while it is inside, with the
// Release/Acquire pairs on `head` and `tail` ordering those accesses; `T: Copy + Send` has no drop glue and may
// move between threads.
unsafe impl<T: Copy + Send> Sync for Shared<T> {}
// SAFETY: as above; the slots own plain `T: Send` values.
unsafe impl<T: Copy + Send> Send for Shared<T> {}

/// The writing end. Owned by exactly one thread at a time.
pub struct Producer<T> {
    shared: Arc<Shared<T>>,
    head: usize,
    tail_cache: usize,
}

/// The reading end. Owned by exactly one thread at a time.
pub struct Consumer<T> {
    shared: Arc<Shared<T>>,
    tail: usize,
    head_cache: usize,
}

/// Makes a ring holding at least `capacity` values (rounded up to a power of two, at least 2) and returns its
/// two ends. All memory is allocated here.
pub fn ring<T: Copy + Send>(capacity: usize) -> (Producer<T>, Consumer<T>) {
    let capacity = capacity.max(2).next_power_of_two();
    let slots = (0..capacity).map(|_| UnsafeCell::new(MaybeUninit::uninit())).collect();
    let shared = Arc::new(Shared {
        slots,
        mask: capacity - 1,
        head: Padded(AtomicUsize::new(0)),
        tail: Padded(AtomicUsize::new(0)),
        dropped: Padded(AtomicU64::new(0)),
    });
    (Producer { shared: Arc::clone(&shared), head: 0, tail_cache: 0 }, Consumer { shared, tail: 0, head_cache: 0 })
}

impl<T: Copy + Send> Producer<T> {
    /// Appends `value`; returns `false` (and counts a drop) if the ring is full. Never blocks or allocates.
    #[inline]
    pub fn push(&mut self, value: T) -> bool {
        let capacity = self.shared.mask + 1;
        if self.head.wrapping_sub(self.tail_cache) == capacity {
            self.tail_cache = self.shared.tail.0.load(Ordering::Acquire);
            if self.head.wrapping_sub(self.tail_cache) == capacity {
                self.shared.dropped.0.fetch_add(1, Ordering::Relaxed);
                return false;
            }
        }
        let slot = &self.shared.slots[self.head & self.shared.mask];
        // SAFETY: `head − tail < capacity`, so this slot is not in [tail, head): the consumer does not read it
        // until the Release store below publishes it, and it finished reading it before its Release store of
        // `tail` that we Acquire-loaded. We are the only producer.
        unsafe { (*slot.get()).write(value) };
        self.head = self.head.wrapping_add(1);
        self.shared.head.0.store(self.head, Ordering::Release);
        true
    }

    /// Values dropped because the ring was full, since creation.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.0.load(Ordering::Relaxed)
    }

    /// Capacity in values.
    pub fn capacity(&self) -> usize {
        self.shared.mask + 1
    }
}

impl<T: Copy + Send> Consumer<T> {
    /// Takes the oldest value, if any. Never blocks.
    #[inline]
    pub fn pop(&mut self) -> Option<T> {
        if self.tail == self.head_cache {
            self.head_cache = self.shared.head.0.load(Ordering::Acquire);
            if self.tail == self.head_cache {
                return None;
            }
        }
        let slot = &self.shared.slots[self.tail & self.shared.mask];
        // SAFETY: `tail < head` (Acquire-loaded after the producer's Release store), so the slot was fully
        // written and initialised; the producer will not write it again until our Release store of `tail`
        // below. We are the only consumer. `T: Copy`, so reading leaves no obligation behind.
        let value = unsafe { (*slot.get()).assume_init_read() };
        self.tail = self.tail.wrapping_add(1);
        self.shared.tail.0.store(self.tail, Ordering::Release);
        Some(value)
    }

    /// Values dropped by the producer because the ring was full, since creation.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.0.load(Ordering::Relaxed)
    }

    /// Values waiting (a snapshot).
    pub fn len(&self) -> usize {
        self.shared.head.0.load(Ordering::Acquire).wrapping_sub(self.tail)
    }

    /// Whether nothing is waiting (a snapshot).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_order_capacity_and_drops() {
        let (mut tx, mut rx) = ring::<u32>(3);
        assert_eq!(tx.capacity(), 4);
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
        let (mut tx, mut rx) = ring::<u64>(2);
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
