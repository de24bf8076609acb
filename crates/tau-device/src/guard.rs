//! [`DisableOnPanic`]: holds the device for the loop and, if the thread unwinds from a panic while holding it,
//! writes zero torque and disables it on the way out — a bug in the loop must not leave torque on.
//!
//! Not here: orderly shutdown (the loop's `SafeStop` mode) or a dead bus (the drives' own timeouts).

use crate::{Device, JOINTS};

/// Borrow of a device that zeroes and disables it when dropped during a panic. Dereferences to the device.
pub struct DisableOnPanic<'a, D: Device>(&'a mut D);

impl<'a, D: Device> DisableOnPanic<'a, D> {
    /// Guards `device` for as long as the guard lives.
    pub fn new(device: &'a mut D) -> DisableOnPanic<'a, D> {
        DisableOnPanic(device)
    }
}

impl<D: Device> std::ops::Deref for DisableOnPanic<'_, D> {
    type Target = D;
    fn deref(&self) -> &D {
        self.0
    }
}

impl<D: Device> std::ops::DerefMut for DisableOnPanic<'_, D> {
    fn deref_mut(&mut self) -> &mut D {
        self.0
    }
}

impl<D: Device> Drop for DisableOnPanic<'_, D> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let _ = self.0.write_torques(&[0.0; JOINTS]);
            let _ = self.0.disable();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LoopbackDevice, LoopbackParams};

    #[test]
    fn a_panic_while_guarded_zeroes_and_disables() {
        let mut dev = LoopbackDevice::new(LoopbackParams::default());
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut guarded = DisableOnPanic::new(&mut dev);
            guarded.enable().unwrap();
            guarded.write_torques(&[0.5; JOINTS]).unwrap();
            panic!("a bug in the loop");
        }));
        assert!(result.is_err());
        assert!(!dev.is_enabled());
        assert_eq!(dev.commanded_torques_nm(), [0.0; JOINTS]);
    }

    #[test]
    fn a_normal_drop_leaves_the_device_alone() {
        let mut dev = LoopbackDevice::new(LoopbackParams::default());
        {
            let mut guarded = DisableOnPanic::new(&mut dev);
            guarded.enable().unwrap();
        }
        assert!(dev.is_enabled());
    }
}
