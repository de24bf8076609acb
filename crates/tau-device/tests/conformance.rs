//! The loopback device against the `Device` conformance suite.
//!
//! Not here: the suite itself (`src/conformance.rs`).

use tau_device::{LoopbackDevice, LoopbackParams, conformance};

#[test]
fn loopback_device_conforms() {
    conformance::run_all(|| LoopbackDevice::new(LoopbackParams::default()), || {});
}
