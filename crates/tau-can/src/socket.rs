//! [`SocketBus`]: a raw SocketCAN socket (`CAN_RAW` with CAN FD frames enabled), non-blocking, receiving every
//! kernel error frame. The only place in the workspace that opens a socket.
//!
//! Not here: what to do with the frames (`device.rs`).

use std::io;

use socketcan::id::FdFlags;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, EmbeddedFrame, Frame as _, Socket, SocketOptions, StandardId,
};
use tau_protocol::Frame;

use crate::bus::{CanBus, Received, RxData, RxError, TxError};

/// A SocketCAN interface (`can0`, `vcan0`).
pub struct SocketBus {
    socket: CanFdSocket,
}

impl SocketBus {
    /// Opens `interface` non-blocking, with CAN FD frames and all error frames enabled.
    ///
    /// # Errors
    /// The OS error (no such interface: `ENODEV`; no CAN in the kernel: `EAFNOSUPPORT`).
    pub fn open(interface: &str) -> io::Result<SocketBus> {
        let socket = CanFdSocket::open(interface)?;
        socket.set_nonblocking(true)?;
        socket.set_error_filter_accept_all()?;
        Ok(SocketBus { socket })
    }
}

fn errno(e: &io::Error) -> i32 {
    e.raw_os_error().unwrap_or(0)
}

const ENOBUFS: i32 = 105;
const EAGAIN: i32 = 11;
const ENETDOWN: i32 = 100;
const ENODEV: i32 = 19;
const ENXIO: i32 = 6;

fn tx_error(e: &io::Error) -> TxError {
    match errno(e) {
        ENOBUFS | EAGAIN => TxError::BufferFull,
        ENETDOWN | ENODEV | ENXIO => TxError::Down,
        n => TxError::Other(n),
    }
}

impl CanBus for SocketBus {
    fn send(&mut self, frame: &Frame) -> Result<(), TxError> {
        let id = StandardId::new(frame.id).ok_or(TxError::Other(0))?;
        let r = if frame.fd {
            let f = CanFdFrame::with_flags(id, frame.data(), FdFlags::BRS).ok_or(TxError::Other(0))?;
            self.socket.write_frame(&f)
        } else {
            let f = CanDataFrame::new(id, frame.data()).ok_or(TxError::Other(0))?;
            self.socket.write_frame(&f)
        };
        r.map_err(|e| tx_error(&e))
    }

    fn try_recv(&mut self) -> Result<Option<Received>, RxError> {
        received(self.socket.read_frame())
    }
}

impl SocketBus {
    /// Waits up to `timeout` (rounded up to whole milliseconds, the resolution of `poll`) for a frame. For
    /// non-real-time users (the simulated drives); the device itself never waits.
    pub fn recv_timeout(&mut self, timeout: std::time::Duration) -> Result<Option<Received>, RxError> {
        let ms = timeout.as_nanos().div_ceil(1_000_000).min(u128::from(u32::MAX)) as u64;
        match self.socket.read_frame_timeout(std::time::Duration::from_millis(ms)) {
            Err(e) if e.kind() == io::ErrorKind::TimedOut => Ok(None),
            other => received(other),
        }
    }
}

fn received(r: io::Result<CanAnyFrame>) -> Result<Option<Received>, RxError> {
    match r {
        Ok(CanAnyFrame::Normal(f)) => {
            Ok(Some(Received::Data(RxData::new(f.raw_id(), f.is_extended(), false, f.data()))))
        }
        Ok(CanAnyFrame::Fd(f)) => Ok(Some(Received::Data(RxData::new(f.raw_id(), f.is_extended(), true, f.data())))),
        Ok(CanAnyFrame::Remote(f)) => Ok(Some(Received::Remote { id: f.raw_id() })),
        Ok(CanAnyFrame::Error(f)) => {
            let mut data = [0; 8];
            let n = f.data().len().min(8);
            data[..n].copy_from_slice(&f.data()[..n]);
            Ok(Some(Received::Error { class: f.error_bits(), data }))
        }
        Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
        Err(e) => match errno(&e) {
            ENETDOWN | ENODEV | ENXIO => Err(RxError::Down),
            n => Err(RxError::Other(n)),
        },
    }
}
