//! Hardware-in-the-loop on a kernel with SocketCAN: a qemu guest (software emulation) with Debian's
//! stock kernel, `vcan0`, and the host's root filesystem as its chroot, so host-built binaries
//! (`taud`, `tau-simdev`, cargo test binaries) run against a real CAN stack.
//!
//! Start at `guest`, the public API; `apt`, `kernel`, `initramfs`, `qemu` and `exec` are its parts. `suite` is
//! `cargo xtask hil` (the HIL tests); `smoke` is `hil-smoke`, which proves the path.
//!
//! Not here: the binaries under test (`tau-simdev`, `tau-hil-driver`, later `taud`).

mod apt;
mod exec;
pub mod guest;
mod initramfs;
mod kernel;
mod qemu;
pub mod smoke;
pub mod suite;
