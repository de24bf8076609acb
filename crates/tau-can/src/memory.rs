//! [`MemoryBus`]: an in-memory [`CanBus`] with fixed capacities, for tests and for running the protocol without
//! a kernel CAN. Frames sent are kept for inspection; frames to receive are queued by the test; a send can be
//! made to fail.
//!
//! Not here: a simulated drive (the tests script the replies; `tau-simdev` is the drive on a real bus).

use std::collections::VecDeque;

use tau_protocol::Frame;

use crate::bus::{CanBus, Received, RxError, TxError};

/// In-memory bus. Capacities are fixed at construction: pushing beyond them drops the oldest entry.
#[derive(Debug)]
pub struct MemoryBus {
    rx: VecDeque<Received>,
    sent: VecDeque<Frame>,
    capacity: usize,
    /// The next sends fail with this error, one per send, while the count lasts.
    pub fail_sends: Option<(TxError, u32)>,
    /// Receives fail with this error while set.
    pub fail_recv: Option<RxError>,
}

impl MemoryBus {
    /// A bus holding up to `capacity` frames each way.
    pub fn new(capacity: usize) -> MemoryBus {
        MemoryBus {
            rx: VecDeque::with_capacity(capacity),
            sent: VecDeque::with_capacity(capacity),
            capacity,
            fail_sends: None,
            fail_recv: None,
        }
    }

    /// Queues a frame for the device to receive.
    pub fn push_rx(&mut self, r: Received) {
        if self.rx.len() == self.capacity {
            self.rx.pop_front();
        }
        self.rx.push_back(r);
    }

    /// Frames sent so far, oldest first; emptied.
    pub fn take_sent(&mut self) -> Vec<Frame> {
        self.sent.drain(..).collect()
    }

    /// Frames waiting to be received.
    pub fn rx_len(&self) -> usize {
        self.rx.len()
    }
}

impl CanBus for MemoryBus {
    fn send(&mut self, frame: &Frame) -> Result<(), TxError> {
        if let Some((e, n)) = self.fail_sends {
            self.fail_sends = if n > 1 { Some((e, n - 1)) } else { None };
            return Err(e);
        }
        if self.sent.len() == self.capacity {
            self.sent.pop_front();
        }
        self.sent.push_back(*frame);
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<Received>, RxError> {
        if let Some(e) = self.fail_recv {
            return Err(e);
        }
        Ok(self.rx.pop_front())
    }
}
