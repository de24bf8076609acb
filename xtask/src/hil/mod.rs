//! Hardware-in-the-loop on a kernel with SocketCAN: a qemu guest (software emulation) with Debian's
//! stock kernel, `vcan0`, and the host's root filesystem as its chroot, so host-built binaries
//! (`taud`, `tau-simdev`, cargo test binaries) run against a real CAN stack.
//!
//! Not here: the tests themselves; only `hil-smoke`, which proves the path. Start at `guest`, the
//! public API; `apt`, `kernel`, `initramfs`, `qemu` and `exec` are its parts.

mod apt;
mod exec;
pub mod guest;
mod initramfs;
mod kernel;
mod qemu;
pub mod smoke;
