//! The TAU's [`tau_device::Device`] over SocketCAN, classic or FD ([`CanDevice`] on a [`SocketBus`]). The
//! device logic is frame-level and runs on any [`CanBus`]; [`MemoryBus`] drives it in tests without a kernel CAN.
//! Kernel error frames are decoded by [`classify_error_frame`].
//!
//! The only crate of the workspace that opens CAN sockets.
//!
//! Not here: frame layouts and bus load (`tau-protocol`), the loop and its fault detectors (`tau-loop`), the
//! simulated drives (`tau-simdev`).

mod bus;
mod device;
pub mod error_frame;
mod memory;
mod socket;

pub use bus::{CanBus, Received, RxData, RxError, TxError};
pub use device::{CanDevice, CanStats};
pub use error_frame::{ErrorFrameVerdict, classify_error_frame};
pub use memory::MemoryBus;
pub use socket::SocketBus;

/// A [`CanDevice`] on the configured SocketCAN interface.
///
/// # Errors
/// The OS error of opening the interface.
pub fn open(settings: &tau_protocol::CanSettings) -> std::io::Result<CanDevice<SocketBus>> {
    Ok(CanDevice::new(SocketBus::open(&settings.interface)?, settings))
}
