//! The in-process simulated device against the `Device` conformance suite, and its physics: held by its
//! gravity-holding torques it stays still; with zero torque it moves; before any torque the simulated user
//! holds it still.
//!
//! Not here: the plant's integrator accuracy (`tau-dynamics`).

use nalgebra::Vector6;
use tau_device::{Device, EncoderSample, ReadStatus, conformance};
use tau_dynamics::{Dynamics, DynamicsParams, State};
use tau_kinematics::{Geometry, Kinematics};
use tau_sim::{Hand, Plant, PlantSettings, Realism, SimDevice};

fn device(realism: Realism) -> SimDevice {
    let model = Dynamics::new(Kinematics::new(Geometry::g0()).unwrap(), DynamicsParams::default()).unwrap();
    let start = State::at_rest(model.home());
    let settings =
        PlantSettings { period_s: 1e-3, substeps: 10, counts_per_rev: [81_920.0; 6], torque_nm_max: [1.5; 6], realism };
    SimDevice::new(Plant::new(model, settings, start, Hand::default()))
}

#[test]
fn sim_device_conforms() {
    conformance::run_all(|| device(Realism::default()), || {});
}

#[test]
fn holding_torques_keep_it_still_and_zero_torque_lets_it_fall() {
    let ideal = Realism { quantization: false, transport_delay: false, torque_saturation: true };
    let mut dev = device(ideal);
    let hold = dev.plant().model().equilibrium_torques(&dev.plant().model().home()).unwrap();
    let mut hold_nm = [0.0; 6];
    hold_nm.copy_from_slice(hold.as_slice());
    let mut s = EncoderSample::default();
    dev.enable().unwrap();
    dev.write_torques(&hold_nm).unwrap();
    dev.sync().unwrap();
    assert_eq!(dev.read(&mut s).unwrap(), ReadStatus::Fresh);
    let q0 = s.q_rad;
    for _ in 0..200 {
        dev.write_torques(&hold_nm).unwrap();
        dev.sync().unwrap();
        dev.read(&mut s).unwrap();
    }
    let held = (0..6).map(|j| (s.q_rad[j] - q0[j]).abs()).fold(0.0, f64::max);
    assert!(held < 1e-6, "held still to {held:e} rad over 0.2 s");
    // 50 ms without torque: the platform falls (about 12 mm), well inside the model's reach.
    dev.disable().unwrap();
    for _ in 0..50 {
        dev.sync().unwrap();
        dev.read(&mut s).unwrap();
    }
    let fell = (0..6).map(|j| (s.q_rad[j] - q0[j]).abs()).fold(0.0, f64::max);
    assert!(fell > 1e-3, "without torque gravity moves it: {fell:e} rad");
    assert_eq!(Vector6::from_column_slice(&dev.commanded_torques_nm()).amax(), 0.0);
}

#[test]
fn until_torque_is_applied_the_simulated_user_holds_it_still_and_its_clock_stands() {
    let mut dev = device(Realism::default());
    let mut s = EncoderSample::default();
    dev.enable().unwrap();
    dev.sync().unwrap();
    assert_eq!(dev.read(&mut s).unwrap(), ReadStatus::Fresh);
    let (q0, c0) = (s.q_rad, s.counter);
    // 300 periods of zero torque (the loop in Init and Ready): fresh samples, unchanged, no plant time.
    for _ in 0..300 {
        dev.write_torques(&[0.0; 6]).unwrap();
        dev.sync().unwrap();
        assert_eq!(dev.read(&mut s).unwrap(), ReadStatus::Fresh);
    }
    assert_eq!(s.q_rad, q0, "held still");
    assert_eq!(s.counter, c0 + 300, "every sample fresh");
    assert_eq!(dev.plant().time_s(), 0.0, "the scenario's clock has not started");
    assert!(dev.held());
    // The first non-zero torque takes it: from then on the plant runs (and, with too little torque, falls).
    dev.write_torques(&[0.01; 6]).unwrap();
    dev.sync().unwrap();
    assert!(!dev.held());
    for _ in 0..50 {
        dev.write_torques(&[0.0; 6]).unwrap();
        dev.sync().unwrap();
        dev.read(&mut s).unwrap();
    }
    assert!(dev.plant().time_s() > 0.05 - 1e-9, "time runs: {}", dev.plant().time_s());
    let moved = (0..6).map(|j| (s.q_rad[j] - q0[j]).abs()).fold(0.0, f64::max);
    assert!(moved > 1e-4, "released, it moves: {moved:e} rad");
    // With a soft start, the user holds it for that many periods of torque, then lets go.
    let mut dev = device(Realism::default()).release_after(100);
    dev.enable().unwrap();
    for _ in 0..10 {
        dev.sync().unwrap();
    }
    for _ in 0..100 {
        dev.write_torques(&[0.01; 6]).unwrap();
        dev.sync().unwrap();
        assert!(dev.held());
    }
    assert_eq!(dev.plant().time_s(), 0.0);
    dev.write_torques(&[0.01; 6]).unwrap();
    dev.sync().unwrap();
    assert!(!dev.held() && dev.plant().time_s() > 0.0);
}
