//! The contract of [`Device`] as executable checks: generic functions that take any implementation and panic
//! with a message when it breaks a rule. Every implementation (the loopback here, the in-process simulator,
//! SocketCAN over vcan) runs [`run_all`] from its own tests.
//!
//! Not here: timing requirements (latency, jitter: measured by `taud --bench-seconds`), or anything specific
//! to one implementation.

use crate::{Device, DeviceError, EncoderSample, JOINTS, ReadStatus};

/// A small torque every implementation must pass through unchanged (N·m).
const SMALL_NM: f64 = 0.01;
/// Tolerance on commanded torques, for devices that quantise them on the wire (N·m).
const TORQUE_TOLERANCE_NM: f64 = 1e-3;

/// One check of the suite.
pub type Check<D> = fn(&mut D, &mut dyn FnMut());

/// Runs every check, each on a fresh device from `make`. `settle` is called after each `sync` and must wait
/// until the sample that sync triggered has arrived (a no-op for in-process devices, a short sleep on a bus).
pub fn run_all<D: Device>(mut make: impl FnMut() -> D, mut settle: impl FnMut()) {
    let checks: [(&str, Check<D>); 9] = [
        ("starts_disabled_with_zero_torque", starts_disabled_with_zero_torque),
        ("one_fresh_sample_per_sync", one_fresh_sample_per_sync),
        ("read_without_new_data_is_stale", read_without_new_data_is_stale),
        ("torque_is_commanded_while_enabled", torque_is_commanded_while_enabled),
        ("disable_zeroes_torque", disable_zeroes_torque),
        ("disabled_accepts_zero_and_refuses_nonzero", disabled_accepts_zero_and_refuses_nonzero),
        ("disable_is_idempotent", disable_is_idempotent),
        ("reenable_after_disable", reenable_after_disable),
        ("non_finite_torque_is_refused", non_finite_torque_is_refused),
    ];
    for (name, check) in checks {
        let mut dev = make();
        eprintln!("conformance: {name}");
        check(&mut dev, &mut settle);
    }
}

fn assert_torques(dev: &impl Device, expected: [f64; JOINTS], what: &str) {
    let got = dev.commanded_torques_nm();
    for j in 0..JOINTS {
        assert!(
            (got[j] - expected[j]).abs() <= TORQUE_TOLERANCE_NM,
            "{what}: joint {} commands {} N·m, expected {} N·m",
            j + 1,
            got[j],
            expected[j]
        );
    }
}

/// A new device is disabled and commands zero torque.
pub fn starts_disabled_with_zero_torque<D: Device>(dev: &mut D, _settle: &mut dyn FnMut()) {
    assert!(!dev.is_enabled(), "a new device must start disabled");
    assert_eq!(dev.commanded_torques_nm(), [0.0; JOINTS], "a new device must command zero torque");
}

/// Each `sync` yields exactly one fresh sample, its counter one more than the last, its angles finite.
pub fn one_fresh_sample_per_sync<D: Device>(dev: &mut D, settle: &mut dyn FnMut()) {
    let mut s = EncoderSample::default();
    dev.sync().expect("sync");
    settle();
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh), "a sync must produce a sample");
    for i in 0..20 {
        let previous = s.counter;
        dev.sync().expect("sync");
        settle();
        assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh), "sync {i} produced no sample");
        assert_eq!(s.counter, previous.wrapping_add(1), "the counter must advance by one per sample");
        assert!(s.q_rad.iter().all(|q| q.is_finite()), "non-finite joint angle {:?}", s.q_rad);
    }
}

/// A read with nothing new reports `Stale` and leaves the output alone.
pub fn read_without_new_data_is_stale<D: Device>(dev: &mut D, settle: &mut dyn FnMut()) {
    let mut s = EncoderSample::default();
    dev.sync().expect("sync");
    settle();
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Fresh));
    let before = s;
    assert_eq!(dev.read(&mut s), Ok(ReadStatus::Stale), "a second read without a sync must be stale");
    assert_eq!(s, before, "a stale read must not touch the output");
}

/// While enabled, a written torque is what the device commands.
pub fn torque_is_commanded_while_enabled<D: Device>(dev: &mut D, settle: &mut dyn FnMut()) {
    dev.enable().expect("enable");
    assert!(dev.is_enabled());
    let t = [SMALL_NM, -SMALL_NM, SMALL_NM, -SMALL_NM, SMALL_NM, -SMALL_NM];
    dev.write_torques(&t).expect("write while enabled");
    dev.sync().expect("sync");
    settle();
    assert_torques(dev, t, "after write + sync");
    dev.disable().expect("disable");
}

/// `disable` zeroes the command at once, without waiting for a sync.
pub fn disable_zeroes_torque<D: Device>(dev: &mut D, settle: &mut dyn FnMut()) {
    dev.enable().expect("enable");
    dev.write_torques(&[SMALL_NM; JOINTS]).expect("write");
    dev.sync().expect("sync");
    settle();
    dev.disable().expect("disable");
    assert!(!dev.is_enabled(), "disable must disable");
    assert_eq!(dev.commanded_torques_nm(), [0.0; JOINTS], "disable must zero the torque");
    dev.sync().expect("sync after disable");
    settle();
    assert_eq!(dev.commanded_torques_nm(), [0.0; JOINTS], "the torque must stay zero after disable");
}

/// While disabled, all-zero torques are accepted and anything else is refused with `NotEnabled`.
pub fn disabled_accepts_zero_and_refuses_nonzero<D: Device>(dev: &mut D, _settle: &mut dyn FnMut()) {
    dev.disable().expect("disable");
    assert_eq!(dev.write_torques(&[0.0; JOINTS]), Ok(()), "zero torque must be accepted while disabled");
    let mut t = [0.0; JOINTS];
    t[3] = SMALL_NM;
    assert_eq!(dev.write_torques(&t), Err(DeviceError::NotEnabled));
    assert_eq!(dev.commanded_torques_nm(), [0.0; JOINTS], "a refused write must not command torque");
}

/// `disable` may be called in any state, repeatedly.
pub fn disable_is_idempotent<D: Device>(dev: &mut D, _settle: &mut dyn FnMut()) {
    dev.disable().expect("disable while disabled");
    dev.disable().expect("disable twice");
    dev.enable().expect("enable");
    dev.disable().expect("disable after enable");
    dev.disable().expect("disable again");
    assert!(!dev.is_enabled());
}

/// A device can be enabled again after a disable, and then commands torque again.
pub fn reenable_after_disable<D: Device>(dev: &mut D, settle: &mut dyn FnMut()) {
    dev.enable().expect("enable");
    dev.disable().expect("disable");
    dev.enable().expect("enable again");
    dev.write_torques(&[SMALL_NM; JOINTS]).expect("write after re-enable");
    dev.sync().expect("sync");
    settle();
    assert_torques(dev, [SMALL_NM; JOINTS], "after re-enable");
    dev.disable().expect("disable");
}

/// A NaN or infinite torque is refused with `InvalidCommand` and the previous command stays.
pub fn non_finite_torque_is_refused<D: Device>(dev: &mut D, _settle: &mut dyn FnMut()) {
    dev.enable().expect("enable");
    dev.write_torques(&[SMALL_NM; JOINTS]).expect("write");
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut t = [0.0; JOINTS];
        t[1] = bad;
        assert_eq!(dev.write_torques(&t), Err(DeviceError::InvalidCommand), "{bad} must be refused");
        assert_torques(dev, [SMALL_NM; JOINTS], "after a refused write");
    }
    dev.disable().expect("disable");
}
