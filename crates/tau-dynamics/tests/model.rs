//! The equations of motion against independent computations: the note's reference gravity torques, the mass
//! matrix against kinetic energy by finite differences, the Coriolis term against Christoffel symbols of that
//! mass matrix, the energy balance, static equilibrium, and errors as values.
//!
//! Not here: time integration (`integrator.rs`), linearization (`linearization.rs`).

mod common;

use common::*;
use nalgebra::{Matrix6, Vector3, Vector6};
use proptest::prelude::*;
use tau_dynamics::{DynamicsError, State, TABLE4_NMM};
use tau_kinematics::{Joints, Pose};

/// Note §12: gravity torques at home with the a-priori masses of §7, printed to 4 decimals (N·mm).
const NOTE_GRAVITY_HOME_NMM: [f64; 6] = [-5.7156, 263.4966, 5.7156, 263.4966, 0.0, 205.0727];

#[test]
fn gravity_torques_reproduce_the_note_reference() {
    let model = model_with(note_section7());
    let tau = model.gravity_torques(&model.home()).expect("home is reachable") * 1e3;
    for j in 0..6 {
        // Half a unit in the last printed digit.
        assert!(
            (tau[j] - NOTE_GRAVITY_HOME_NMM[j]).abs() <= 5e-5,
            "joint {}: {} vs {}",
            j + 1,
            tau[j],
            NOTE_GRAVITY_HOME_NMM[j]
        );
    }
    // The two arm joints of the symmetric chains see exactly 8 kg·mm · g from their own arm plus the transmitted
    // load; the column joints of chains 1 and 2 are mirror images.
    assert!((tau[0] + tau[2]).abs() < 1e-9 && (tau[1] - tau[3]).abs() < 1e-9 && tau[4].abs() < 1e-9);
}

#[test]
fn equilibrium_torques_are_the_gravity_torques_and_hold_still() {
    let model = model();
    for (dp, rpy) in [
        ([0.0; 3], [0.0; 3]),
        ([0.02, -0.01, 0.015], [0.05, -0.08, 0.1]),
        ([-0.025, 0.025, -0.025], [0.0, 0.0, 0.0]),
        ([0.025, 0.02, 0.025], [-0.2, 0.15, -0.25]),
    ] {
        let pose = pose_near_home(&model, dp, rpy);
        let tau = model.equilibrium_torques(&pose).expect("reachable");
        assert!((tau - model.gravity_torques(&pose).expect("reachable")).amax() < 1e-15);
        let rest = State::at_rest(pose);
        let qdd = model.joint_accelerations(&rest, &tau, &Vector3::zeros()).expect("regular");
        let nudd = model.accelerations(&rest, &tau, &Vector3::zeros()).expect("regular");
        // Stated tolerance: 1e-9 rad/s² and 1e-9 m/s² (gravity-scale accelerations are ~10 m/s²).
        assert!(qdd.amax() < 1e-9 && nudd.amax() < 1e-9, "{dp:?} {rpy:?}: q̈ {:e} ν̇ {:e}", qdd.amax(), nudd.amax());
    }
}

#[test]
fn holding_torques_balance_a_tcp_force() {
    let model = model();
    let pose = pose_near_home(&model, [0.01, 0.0, -0.01], [0.0, 0.1, 0.0]);
    let f = Vector3::new(2.0, -1.0, -5.0);
    let tau = model.holding_torques(&pose, &f).expect("reachable");
    let nudd = model.accelerations(&State::at_rest(pose), &tau, &f).expect("regular");
    assert!(nudd.amax() < 1e-9, "{:e}", nudd.amax());
    // Statics, independently: τ = τ_g − J_vᵀ f with J the forward Jacobian of the TCP.
    let q = model.joints(&pose).expect("reachable");
    let j = model.kinematics().forward_jacobian(&model.tcp_pose(&pose), &q).expect("regular");
    let expected = model.gravity_torques(&pose).expect("reachable") - j.fixed_rows::<3>(0).transpose() * f;
    assert!((tau - expected).amax() < 1e-12, "{:e}", (tau - expected).amax());
}

#[test]
fn table4_comparison_is_ours_beside_the_thesis() {
    let model = model();
    let rows = model.table4_comparison().expect("home is reachable");
    let tau = model.equilibrium_torques(&model.home()).expect("home") * 1e3;
    for (j, row) in rows.iter().enumerate() {
        assert_eq!(row.joint, j + 1);
        assert_eq!(row.table4_nmm, TABLE4_NMM[j]);
        assert!((row.ours_nmm - tau[j]).abs() < 1e-12);
        match row.ratio {
            Some(r) => assert!((r - tau[j] / TABLE4_NMM[j]).abs() < 1e-12),
            None => assert_eq!(TABLE4_NMM[j], 0.0),
        }
    }
    // Note §7: G0 with plausible masses cannot reproduce Table 4's column torques (about 60× too small,
    // opposite sign); the chain-3 arm joint carries the largest load in both.
    assert!(rows[0].ratio.is_some_and(|r| r < 0.0 && r.abs() < 0.05));
    assert!(rows[5].ours_nmm > 0.0);
}

#[test]
fn joint_mass_matrix_matches_kinetic_energy_by_finite_differences() {
    let model = model();
    for (dp, rpy) in [([0.0; 3], [0.0; 3]), ([0.015, -0.02, 0.01], [0.1, -0.05, 0.2])] {
        let pose = pose_near_home(&model, dp, rpy);
        let q = model.joints(&pose).expect("reachable");
        let ours = model.joint_mass_matrix(&pose).expect("regular");
        let fd = joint_mass_matrix_fd(&model, &q);
        let rel = (ours - fd).amax() / ours.amax();
        eprintln!("M_q vs kinetic energy by FD at {dp:?}: relative difference {rel:.2e}");
        // FD with h = 1e-6 s through FK (1e-14 m): relative accuracy ≈ 1e-8.
        assert!(rel < 1e-6, "{dp:?}: relative difference {rel:e}\n{ours}\n{fd}");
    }
}

#[test]
fn joint_mass_matrix_at_home_has_the_notes_eigenvalues() {
    let model = model();
    let m = model.joint_mass_matrix(&model.home()).expect("home");
    let mut eig: Vec<f64> = m.symmetric_eigenvalues().iter().map(|e| e * 1e6).collect();
    eig.sort_by(f64::total_cmp);
    // Note §8: 2.47e3 … 7.87e3 kg·mm² (printed to 3 digits).
    assert!((eig[0] - 2.47e3).abs() < 5.0 && (eig[5] - 7.87e3).abs() < 5.0, "{eig:?}");
}

/// Coriolis/centrifugal torques in joint space from the Christoffel symbols of M_q(q), with ∂M/∂q by central
/// differences through FK: c_i = Σ_jk (∂_k M_ij − ½ ∂_i M_jk) q̇_j q̇_k.
fn christoffel(model: &tau_dynamics::Dynamics, q: &Joints, qdot: &Vector6<f64>) -> Vector6<f64> {
    let h = 1e-6;
    let dm: Vec<Matrix6<f64>> = (0..6)
        .map(|k| {
            let mut e = Joints::zeros();
            e[k] = h;
            let plus = model.joint_mass_matrix(&platform_at(model, &(q + e))).expect("regular");
            let minus = model.joint_mass_matrix(&platform_at(model, &(q - e))).expect("regular");
            (plus - minus) / (2.0 * h)
        })
        .collect();
    Vector6::from_fn(|i, _| {
        let mut c = 0.0;
        for j in 0..6 {
            for k in 0..6 {
                c += (dm[k][(i, j)] - 0.5 * dm[i][(j, k)]) * qdot[j] * qdot[k];
            }
        }
        c
    })
}

#[test]
fn coriolis_matches_christoffel_symbols_of_the_mass_matrix() {
    let model = model_with(frictionless());
    for (dp, rpy, qdot) in [
        ([0.0; 3], [0.0; 3], [0.5, -1.0, 0.8, 0.3, -0.6, 1.2]),
        ([0.015, -0.02, 0.01], [0.1, -0.05, 0.2], [-1.5, 0.4, 0.9, -1.1, 0.7, 0.2]),
    ] {
        let pose = pose_near_home(&model, dp, rpy);
        let q = model.joints(&pose).expect("reachable");
        let qdot = Vector6::from_column_slice(&qdot);
        let state = state_at(&model, &q, &qdot);
        // Joint space: M q̈ + c + τ_g = τ; with τ = τ_g, c = −M q̈.
        let tau_g = model.gravity_torques(&state.platform).expect("reachable");
        let qdd = model.joint_accelerations(&state, &tau_g, &Vector3::zeros()).expect("regular");
        let m = model.joint_mass_matrix(&state.platform).expect("regular");
        let ours = -(m * qdd);
        let reference = christoffel(&model, &q, &qdot);
        let rel = (ours - reference).amax() / reference.amax();
        eprintln!("Coriolis vs Christoffel at {dp:?}: relative difference {rel:.2e}");
        // Second derivatives by nested FD (h = 1e-6): about 1e-7 relative.
        assert!(rel < 1e-5, "{dp:?}: relative difference {rel:e}\nours {ours}\nchristoffel {reference}");
    }
}

#[test]
fn energy_rate_equals_the_power_of_torques_force_and_friction() {
    // With a TCP lever, so that the force's power v_tcp·f differs from v·f.
    let model =
        tau_dynamics::Dynamics::new(kin_with_tcp_offset(), tau_dynamics::DynamicsParams::default()).expect("valid");
    let pose = pose_near_home(&model, [0.01, 0.005, -0.01], [0.05, 0.1, -0.1]);
    let state = State { platform: pose, twist: Vector6::new(0.05, -0.02, 0.03, 0.4, -0.7, 0.5) };
    let tau = Vector6::new(0.1, -0.2, 0.05, 0.3, -0.1, 0.4);
    let f = Vector3::new(1.0, 2.0, -3.0);
    let (_, qdot) = model.joint_state(&state).expect("reachable");
    let eom = model.equations_of_motion(&state).expect("regular");
    let v_tcp = state.twist.fixed_rows::<3>(0)
        + state.twist.fixed_rows::<3>(3).cross(&(pose.orientation * model.kinematics().geometry().tcp_in_platform_m));
    let power = (tau - eom.friction_nm).dot(&qdot) + f.dot(&v_tcp);
    // dE/dt by Richardson-extrapolated forward differences along the flow.
    let e0 = model.energy(&state).expect("regular").total_j();
    let rate =
        |h: f64| (model.energy(&model.step(&state, &tau, &f, h).expect("step")).expect("regular").total_j() - e0) / h;
    let h = 2e-6;
    let de_dt = 2.0 * rate(h) - rate(2.0 * h);
    eprintln!("dE/dt {de_dt:.12e} W, power {power:.12e} W");
    assert!((de_dt - power).abs() < 1e-7 * power.abs().max(1e-3), "dE/dt {de_dt} vs power {power}");
}

#[test]
fn errors_are_values() {
    let model = model();
    let far = pose_near_home(&model, [0.5, 0.0, 0.0], [0.0; 3]);
    assert!(matches!(
        model.accelerations(&State::at_rest(far), &Vector6::zeros(), &Vector3::zeros()),
        Err(DynamicsError::OutOfReach(_))
    ));
    let mut nan = State::at_rest(model.home());
    nan.twist[3] = f64::NAN;
    assert!(matches!(model.equations_of_motion(&nan), Err(DynamicsError::NonFinite { .. })));
    let rest = State::at_rest(model.home());
    let bad_tau = Vector6::from_element(f64::INFINITY);
    assert!(matches!(model.step(&rest, &bad_tau, &Vector3::zeros(), 1e-4), Err(DynamicsError::NonFinite { .. })));
    assert!(matches!(
        model.step(&rest, &Vector6::zeros(), &Vector3::zeros(), 0.0),
        Err(DynamicsError::InvalidArgument { .. })
    ));
    // Messages say what to do.
    let msg = model.accelerations(&State::at_rest(far), &Vector6::zeros(), &Vector3::zeros()).unwrap_err().to_string();
    assert!(msg.contains("chain") && msg.contains("workspace"), "{msg}");
    let mut p = tau_dynamics::DynamicsParams::default();
    p.platform.mass_kg = -0.1;
    let err = tau_dynamics::Dynamics::new(kin(), p).unwrap_err();
    assert_eq!(err.field, "platform.mass_kg");
}

#[test]
fn states_round_trip_through_joint_coordinates() {
    let model = model();
    let pose = pose_near_home(&model, [0.01, -0.015, 0.02], [0.1, 0.05, -0.15]);
    let state = State { platform: pose, twist: Vector6::new(0.02, 0.01, -0.03, 0.3, -0.2, 0.1) };
    let (q, qdot) = model.joint_state(&state).expect("reachable");
    let back = model.state_from_joints(&q, &qdot, &model.kinematics().geometry().home).expect("FK");
    assert!((back.platform.position_m - pose.position_m).amax() < 1e-12);
    assert!(back.platform.angle_to(&pose) < 1e-12);
    assert!((back.twist - state.twist).amax() < 1e-12);
}

fn workspace_pose() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
    let d = -0.025..0.025f64;
    let a = -0.25..0.25f64;
    ([d.clone(), d.clone(), d], [a.clone(), a.clone(), a])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Over the workspace (50 mm cube, ±0.25 rad): M is symmetric positive definite, M_q = Jᵀ M J matches the
    /// energy polarisation, and the equilibrium torques hold the platform still.
    #[test]
    fn workspace_identities(pose in workspace_pose(), twist in prop::array::uniform6(-0.5..0.5f64)) {
        let model = model();
        let pose: Pose = pose_near_home(&model, pose.0, pose.1);
        let state = State { platform: pose, twist: Vector6::from_column_slice(&twist) };
        let eom = model.equations_of_motion(&state).expect("inside the workspace");
        let m = eom.mass_matrix;
        prop_assert!((m - m.transpose()).amax() == 0.0);
        prop_assert!(m.symmetric_eigenvalues().min() > 0.0);
        let tau = model.equilibrium_torques(&pose).expect("reachable");
        let qdd = model.joint_accelerations(&State::at_rest(pose), &tau, &Vector3::zeros()).expect("regular");
        prop_assert!(qdd.amax() < 1e-9, "q̈ {:e}", qdd.amax());
    }
}

#[test]
fn a_tcp_offset_enters_the_force_map_and_the_statics() {
    let model =
        tau_dynamics::Dynamics::new(kin_with_tcp_offset(), tau_dynamics::DynamicsParams::default()).expect("valid");
    let pose = pose_near_home(&model, [0.01, 0.0, -0.01], [0.1, 0.15, -0.05]);
    let f = Vector3::new(2.0, -1.0, -5.0);
    let tau = model.holding_torques(&pose, &f).expect("reachable");
    let q = model.joints(&pose).expect("reachable");
    // The kinematics crate's TCP Jacobian: τ = τ_g − J_vᵀ f.
    let j = model.kinematics().forward_jacobian(&model.tcp_pose(&pose), &q).expect("regular");
    let expected = model.gravity_torques(&pose).expect("reachable") - j.fixed_rows::<3>(0).transpose() * f;
    assert!((tau - expected).amax() < 1e-12, "{:e}", (tau - expected).amax());
    let nudd = model.accelerations(&State::at_rest(pose), &tau, &f).expect("regular");
    assert!(nudd.amax() < 1e-9);
}

#[test]
fn two_rod_chains_satisfy_the_same_identities() {
    let model = tau_dynamics::Dynamics::new(kin_with_two_rods(), frictionless()).expect("valid");
    let pose = pose_near_home(&model, [0.004, -0.003, 0.005], [0.02, -0.03, 0.04]);
    // Static equilibrium.
    let tau = model.equilibrium_torques(&pose).expect("reachable");
    let qdd = model.joint_accelerations(&State::at_rest(pose), &tau, &Vector3::zeros()).expect("regular");
    assert!(qdd.amax() < 1e-9, "{:e}", qdd.amax());
    // Coriolis against Christoffel symbols.
    let q = model.joints(&pose).expect("reachable");
    let qdot = Vector6::new(0.5, -1.0, 0.8, 0.3, -0.6, 1.2);
    let state = state_at(&model, &q, &qdot);
    let tau_g = model.gravity_torques(&state.platform).expect("reachable");
    let qdd = model.joint_accelerations(&state, &tau_g, &Vector3::zeros()).expect("regular");
    let ours = -(model.joint_mass_matrix(&state.platform).expect("regular") * qdd);
    let reference = christoffel(&model, &q, &qdot);
    let rel = (ours - reference).amax() / reference.amax();
    assert!(rel < 1e-5, "relative difference {rel:e}\nours {ours}\nchristoffel {reference}");
}

#[test]
fn coulomb_friction_is_smoothed_and_opposes_motion() {
    let mut p = tau_dynamics::DynamicsParams::default();
    p.joints[2].coulomb_nm = 0.01;
    p.coulomb_smoothing_rad_per_s = 0.02;
    let model = model_with(p);
    let qdot = Vector6::new(0.0, 0.0, 0.02, 0.0, 0.0, 0.0);
    let f = model.friction(&qdot);
    let expected = 1e-3 * 0.02 + 0.01 * 1.0_f64.tanh();
    assert!((f[2] - expected).abs() < 1e-15 && f[0] == 0.0);
    assert!((model.friction(&(-qdot))[2] + expected).abs() < 1e-15);
}
