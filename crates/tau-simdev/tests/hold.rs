//! The HIL driver's hold law against the in-process simulator (all realism on): it keeps the device near where
//! it started, also when samples arrive only every few periods (as in the emulated guest).
//!
//! Not here: the bus (the HIL tests).

use tau_device::{Device, EncoderSample, JOINTS, ReadStatus};
use tau_simdev::hold::Hold;

fn setup() -> tau_setup::Setup {
    tau_setup::Setup::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml")).unwrap()
}

fn drift_rad(sample_every: u32) -> f64 {
    let setup = setup();
    let plan = tau_config::can::load_can(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/can-classic.toml"),
    )
    .unwrap()
    .plan;
    let plant = tau_simdev::plant(&setup, None, &plan).unwrap();
    let gravity = setup.model.equilibrium_torques(&setup.model.home()).unwrap();
    let mut hold = Hold::new(std::array::from_fn(|j| gravity[j]), setup.config.torque_nm_max, 1e-3);
    let mut dev = tau_sim::SimDevice::new(plant);
    dev.enable().unwrap();
    let mut s = EncoderSample::default();
    let mut q0 = None;
    let mut worst: f64 = 0.0;
    let mut held_q = [0.0; JOINTS];
    for i in 0..3000u32 {
        dev.sync().unwrap();
        let fresh = dev.read(&mut s).unwrap() == ReadStatus::Fresh && i % sample_every == 0;
        if fresh {
            held_q = s.q_rad;
        }
        let q0 = *q0.get_or_insert(s.q_rad);
        worst = (0..JOINTS).map(|j| (s.q_rad[j] - q0[j]).abs()).fold(worst, f64::max);
        let t = hold.update(&held_q, fresh);
        dev.write_torques(&t).unwrap();
    }
    worst
}

#[test]
fn the_hold_keeps_the_device_still() {
    for every in [1, 3, 8] {
        let d = drift_rad(every);
        eprintln!("sample every {every} periods: drift {d:e} rad");
        assert!(d < 3e-3, "sample every {every}: drifted {d} rad");
    }
}
