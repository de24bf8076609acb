//! The linearization at the operating point: step-size agreement, the analytic output map, and the known
//! answer in joint coordinates, `Ã = [[−M⁻¹D, −M⁻¹H], [I, 0]]`, `B̃ = [[M⁻¹], [0]]`, with the joint-space mass
//! matrix M, viscous friction D and gravity stiffness H = ∂τ_g/∂q computed independently (finite differences
//! through forward kinematics).
//!
//! Not here: validation against the nonlinear model over time (`validation.rs`).

mod common;

use common::*;
use nalgebra::{Matrix6, SMatrix};
use tau_dynamics::{LinearModel, LinearizeOptions, linearize, to_joint_coordinates};
use tau_kinematics::Joints;

fn lin() -> (tau_dynamics::Dynamics, LinearModel) {
    let model = model();
    let home = model.home();
    let lin = linearize(&model, &home, &LinearizeOptions::default()).expect("home is an equilibrium");
    (model, lin)
}

fn block(m: &SMatrix<f64, 12, 12>, r: usize, c: usize) -> Matrix6<f64> {
    m.fixed_view::<6, 6>(r, c).into_owned()
}

#[test]
fn step_sizes_agree() {
    let (_, lin) = lin();
    eprintln!("step agreement h vs h/2: {:?}; equilibrium residual {:e}", lin.step_agreement, lin.equilibrium_residual);
    // Stated tolerance: every matrix agrees to 1e-6 relative between h and h/2.
    assert!(lin.step_agreement.max() < 1e-6, "{:?}", lin.step_agreement);
    assert!(lin.equilibrium_residual < 1e-9);
}

#[test]
fn default_steps_are_near_the_best_of_a_sweep() {
    let model = model();
    let home = model.home();
    let mut best = f64::INFINITY;
    for scale in [1e-2, 1e-1, 1.0, 1e1, 1e2] {
        let d = LinearizeOptions::default();
        let opts = LinearizeOptions {
            step_m: d.step_m * scale,
            step_rad: d.step_rad * scale,
            step_m_per_s: d.step_m_per_s * scale,
            step_rad_per_s: d.step_rad_per_s * scale,
            step_nm: d.step_nm * scale,
        };
        let agreement = linearize(&model, &home, &opts).expect("equilibrium").step_agreement.a_tilde;
        eprintln!("steps × {scale:e}: Ã agreement {agreement:.3e}");
        best = best.min(agreement);
    }
    let default = linearize(&model, &home, &LinearizeOptions::default()).expect("equilibrium").step_agreement.a_tilde;
    assert!(default <= 10.0 * best, "default {default:e}, best {best:e}");
}

#[test]
fn output_map_is_the_inverse_jacobian_and_d_is_zero() {
    let (model, lin) = lin();
    let eom = model.equations_of_motion(&tau_dynamics::State::at_rest(model.home())).expect("home");
    let jinv = eom.inverse_jacobian;
    // y = [q̇; q]: q̇ = J⁻¹ ν and δq = J⁻¹ (δp, δθ).
    let scale = jinv.amax();
    assert!((block(&lin.c, 0, 6) - jinv).amax() < 1e-7 * scale);
    assert!((block(&lin.c, 6, 0) - jinv).amax() < 1e-7 * scale);
    assert!(block(&lin.c, 0, 0).amax() == 0.0 && block(&lin.c, 6, 6).amax() == 0.0);
    assert!(lin.d.amax() == 0.0);
    // A's kinematic rows: d/dt (δp, δθ) = (v, ω).
    assert!((block(&lin.a, 0, 6) - Matrix6::identity()).amax() < 1e-12 && block(&lin.a, 0, 0).amax() == 0.0);
}

#[test]
fn joint_coordinates_have_the_known_answer() {
    let (model, lin) = lin();
    let q0 = lin.joints_rad;
    // Independent joint-space quantities.
    let m = joint_mass_matrix_fd(&model, &q0);
    let m_inv = m.try_inverse().expect("positive definite");
    let h = 1e-6;
    let mut stiffness = Matrix6::zeros();
    for k in 0..6 {
        let mut e = Joints::zeros();
        e[k] = h;
        let d =
            (gravity_torques_at_joints(&model, &(q0 + e)) - gravity_torques_at_joints(&model, &(q0 - e))) / (2.0 * h);
        stiffness.set_column(k, &d);
    }
    let damping =
        Matrix6::from_diagonal(&nalgebra::Vector6::from_fn(|j, _| model.params().joints[j].viscous_nm_s_per_rad));
    let at = &lin.a_tilde;
    let bt = &lin.b_tilde;
    let rel = |x: Matrix6<f64>, y: Matrix6<f64>| (x - y).amax() / y.amax().max(f64::MIN_POSITIVE);
    // Lower blocks: q̇ is the derivative of q exactly.
    assert!((block(at, 6, 0) - Matrix6::identity()).amax() < 1e-7, "{}", block(at, 6, 0));
    assert!(block(at, 6, 6).amax() < 1e-7, "{}", block(at, 6, 6));
    let e_k = rel(block(at, 0, 6), -(m_inv * stiffness));
    let e_d = rel(block(at, 0, 0), -(m_inv * damping));
    let e_b = rel(bt.fixed_view::<6, 6>(0, 0).into_owned(), m_inv);
    eprintln!("Ã vs independent: stiffness block {e_k:.2e}, damping block {e_d:.2e}, B̃ {e_b:.2e}");
    assert!(e_k < 1e-5 && e_d < 1e-5 && e_b < 1e-6, "{e_k:e} {e_d:e} {e_b:e}");
    assert!(bt.fixed_view::<6, 6>(6, 0).amax() < 1e-12);
    // The gravity stiffness is a Hessian: symmetric.
    assert!((stiffness - stiffness.transpose()).amax() < 1e-6 * stiffness.amax());
    let mk = m * block(at, 0, 6);
    assert!((mk - mk.transpose()).amax() < 1e-5 * mk.amax());
}

#[test]
fn the_change_of_coordinates_keeps_the_eigenvalues() {
    let (_, lin) = lin();
    let sorted = |m: &SMatrix<f64, 12, 12>| {
        let mut e: Vec<(f64, f64)> = m.complex_eigenvalues().iter().map(|c| (c.re, c.im)).collect();
        e.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        e
    };
    let (ea, et) = (sorted(&lin.a), sorted(&lin.a_tilde));
    eprintln!("eigenvalues of Ã at home (1/s): {et:.4?}");
    for (x, y) in ea.iter().zip(&et) {
        assert!((x.0 - y.0).abs() < 1e-6 && (x.1 - y.1).abs() < 1e-6, "{x:?} vs {y:?}");
    }
    // Holding torques alone do not stabilise the device: the open-loop plant has an unstable pole.
    assert!(et.last().is_some_and(|e| e.0 > 1.0));
}

#[test]
fn to_joint_coordinates_on_a_known_system() {
    // A double integrator in a scrambled state: x = T x̃ with T invertible; C = T⁻¹ must give back x̃.
    let mut at = SMatrix::<f64, 12, 12>::zeros();
    let mut bt = SMatrix::<f64, 12, 6>::zeros();
    for i in 0..6 {
        at[(6 + i, i)] = 1.0;
        at[(i, 6 + i)] = -(i as f64 + 1.0);
        bt[(i, i)] = 1.0 / (i as f64 + 2.0);
    }
    let t = SMatrix::<f64, 12, 12>::from_fn(|i, j| if i == j { 2.0 } else { ((i * 5 + j * 3) % 7) as f64 * 0.1 });
    let t_inv = t.try_inverse().expect("invertible");
    let a = t * at * t_inv;
    let b = t * bt;
    let (a2, b2) = to_joint_coordinates(&a, &b, &t_inv).expect("C invertible");
    assert!((a2 - at).amax() < 1e-12 && (b2 - bt).amax() < 1e-12);
}
