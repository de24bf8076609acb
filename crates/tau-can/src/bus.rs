//! The frame-level boundary under [`crate::CanDevice`]: a [`CanBus`] sends protocol frames and hands back what
//! arrived, without blocking. [`crate::SocketBus`] is SocketCAN; [`crate::MemoryBus`] is an in-memory double the
//! tests (and anyone without a kernel CAN) drive frame by frame.
//!
//! Not here: what the frames mean (`tau-protocol`), which errors are fatal (`error_frame.rs`).

use tau_protocol::Frame;

/// A received data frame, any identifier (standard or extended), classic or FD.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RxData {
    /// Identifier without flags.
    pub id: u32,
    /// A 29-bit identifier.
    pub extended: bool,
    /// A CAN FD frame.
    pub fd: bool,
    /// Data length (bytes, ≤ 64).
    pub len: u8,
    /// Data; bytes past `len` are zero.
    pub bytes: [u8; 64],
}

impl RxData {
    /// A received frame from its parts (data beyond 64 bytes is cut).
    pub fn new(id: u32, extended: bool, fd: bool, data: &[u8]) -> RxData {
        let len = data.len().min(64);
        let mut bytes = [0; 64];
        bytes[..len].copy_from_slice(&data[..len]);
        RxData { id, extended, fd, len: len as u8, bytes }
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }
}

impl From<&Frame> for RxData {
    fn from(f: &Frame) -> RxData {
        RxData::new(u32::from(f.id), false, f.fd, f.data())
    }
}

/// What one receive produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Received {
    /// A data frame.
    Data(RxData),
    /// A remote (RTR) frame: nothing in the plan uses them.
    Remote {
        /// Identifier without flags.
        id: u32,
    },
    /// A kernel error frame: the error class bits of its id (`CAN_ERR_MASK` part) and its eight data bytes.
    Error {
        /// Error class (`linux/can/error.h`, `CAN_ERR_*`).
        class: u32,
        /// Details (controller status in byte 1, protocol error in 2 and 3, counters in 6 and 7).
        data: [u8; 8],
    },
}

/// A send that did not go out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TxError {
    /// The transmit queue is full (`ENOBUFS`, `EAGAIN`): the frame was dropped.
    BufferFull,
    /// The interface is down or gone (`ENETDOWN`, `ENODEV`, `ENXIO`).
    Down,
    /// Refused for another reason (OS error number, 0 if none).
    Other(i32),
}

/// A receive that failed (other than "nothing there").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxError {
    /// The interface is down or gone.
    Down,
    /// Another OS error (number).
    Other(i32),
}

/// Non-blocking frame I/O. Neither method may block or allocate.
pub trait CanBus {
    /// Queues one frame for transmission.
    fn send(&mut self, frame: &Frame) -> Result<(), TxError>;
    /// The next received frame, `Ok(None)` when nothing is waiting.
    fn try_recv(&mut self) -> Result<Option<Received>, RxError>;
}
