//! The in-process simulated device against the `Device` conformance suite, and its physics: held by its
//! gravity-holding torques it stays still; with zero torque it moves.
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
