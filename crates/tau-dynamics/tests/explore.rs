#![allow(missing_docs, clippy::print_stdout)]
use nalgebra::{Vector3, Vector6};
use tau_dynamics::*;
use tau_kinematics::{Geometry, Kinematics};

fn note_params() -> DynamicsParams {
    let mut p = DynamicsParams::default();
    p.platform.mass_kg = 0.2;
    p.platform.com_m = Vector3::zeros();
    for (k, m) in [0.07, 0.07, 0.05].iter().enumerate() {
        p.chains[k].lower_arm_mass_kg = *m;
        p.chains[k].lower_arm_elbow_fraction = 0.5;
        p.chains[k].upper_arm.mass_kg = 0.09;
        p.chains[k].upper_arm.com_m = Vector3::new(0.008 / 0.09, 0.0, 0.0);
    }
    p
}

#[test]
fn explore() {
    let kin = Kinematics::new(Geometry::g0()).unwrap();
    let model = Dynamics::new(kin.clone(), note_params()).unwrap();
    let home = model.home();
    let g = model.gravity_torques(&home).unwrap();
    println!("note-params gravity torques N·mm: {:?}", (g * 1e3).as_slice());
    let model = Dynamics::new(kin.clone(), DynamicsParams::default()).unwrap();
    let t = model.table4_comparison().unwrap();
    for r in t { println!("{r:?}"); }
    let mj = model.joint_mass_matrix(&home).unwrap();
    println!("Mj eig kg mm2: {:?}", (mj.symmetric_eigenvalues() * 1e6).as_slice());
    println!("Mj diag kg mm2: {:?}", (mj.diagonal() * 1e6).as_slice());
    let lin = linearize(&model, &home, &LinearizeOptions::default()).unwrap();
    println!("agreement {:?} residual {:e}", lin.step_agreement, lin.equilibrium_residual);
    let ev = lin.a_tilde.complex_eigenvalues();
    println!("eig Atilde: {:?}", ev.as_slice());
    let tau = model.equilibrium_torques(&home).unwrap();
    let a = model.accelerations(&State::at_rest(home), &tau, &Vector3::zeros()).unwrap();
    println!("acc at eq {:e}", a.amax());
    let _ = Vector6::<f64>::zeros();
}
