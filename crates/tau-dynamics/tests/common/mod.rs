//! Shared helpers of the integration tests: models, the note's section-7 parameter set, and an independent
//! kinetic-energy computation by finite differences of body positions through forward kinematics.
//!
//! Not here: assertions (each test file states its own tolerances).

#![allow(dead_code)]

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3, Vector6};
use tau_dynamics::{Dynamics, DynamicsParams, State};
use tau_kinematics::{Geometry, Joints, Kinematics, Pose};

pub fn kin() -> Kinematics {
    Kinematics::new(Geometry::g0()).expect("G0 is valid")
}

pub fn model_with(params: DynamicsParams) -> Dynamics {
    Dynamics::new(kin(), params).expect("valid parameters")
}

pub fn model() -> Dynamics {
    model_with(DynamicsParams::default())
}

/// The defaults without friction.
pub fn frictionless() -> DynamicsParams {
    let mut p = DynamicsParams::default();
    for j in &mut p.joints {
        j.viscous_nm_s_per_rad = 0.0;
        j.coulomb_nm = 0.0;
    }
    p
}

/// The mass assumptions of note section 7: platform 0.20 kg at its origin, lower arms 0.07/0.07/0.05 kg lumped
/// half at E and half at S, upper arms with first mass moment 8 kg·mm along the arm.
pub fn note_section7() -> DynamicsParams {
    let mut p = DynamicsParams::default();
    p.platform.mass_kg = 0.20;
    p.platform.com_m = Vector3::zeros();
    for (c, m) in p.chains.iter_mut().zip([0.07, 0.07, 0.05]) {
        c.lower_arm_mass_kg = m;
        c.lower_arm_elbow_fraction = 0.5;
        c.upper_arm.mass_kg = 0.09;
        c.upper_arm.com_m = Vector3::new(8.0e-3 / 0.09, 0.0, 0.0);
    }
    p
}

/// A pose inside the workspace, offset from home by `dp_m` and rotated by roll–pitch–yaw `rpy_rad`.
pub fn pose_near_home(model: &Dynamics, dp_m: [f64; 3], rpy_rad: [f64; 3]) -> Pose {
    let home = model.home();
    Pose::from_rpy(home.position_m + Vector3::from(dp_m), Vector3::from(rpy_rad))
}

/// The platform pose at joints q, by forward kinematics from home.
pub fn platform_at(model: &Dynamics, q: &Joints) -> Pose {
    let fk = model.kinematics().forward(q, &model.kinematics().geometry().home).expect("FK converges");
    model.platform_pose(&fk.tcp)
}

/// The state with joints q and rates qdot.
pub fn state_at(model: &Dynamics, q: &Joints, qdot: &Vector6<f64>) -> State {
    model.state_from_joints(q, qdot, &model.kinematics().geometry().home).expect("state from joints")
}

fn angular_velocity(plus: &Matrix3<f64>, minus: &Matrix3<f64>, h: f64) -> Vector3<f64> {
    let d = plus * minus.transpose();
    let rot = nalgebra::Rotation3::from_matrix_unchecked(d);
    UnitQuaternion::from_rotation_matrix(&rot).scaled_axis() / (2.0 * h)
}

/// Kinetic energy at joints q moving at qdot, computed body by body from positions by central differences
/// through FK and the kinematics crate's arm placements, with the parameters' bodies (not the model's
/// composites): independent of the model's Jacobians.
pub fn kinetic_energy_fd(model: &Dynamics, q: &Joints, qdot: &Vector6<f64>) -> f64 {
    let h = 1e-6;
    let kin = model.kinematics();
    let p = model.params();
    let g = kin.geometry();
    let (qp, qm) = (q + qdot * h, q - qdot * h);
    let (pp, pm) = (platform_at(model, &qp), platform_at(model, &qm));
    let (rp, rm) = (*pp.orientation.to_rotation_matrix().matrix(), *pm.orientation.to_rotation_matrix().matrix());
    let point_velocity =
        |local: &Vector3<f64>| ((pp.position_m + rp * local) - (pm.position_m + rm * local)) / (2.0 * h);
    let mut t = 0.0;
    // Platform.
    let w = angular_velocity(&rp, &rm, h);
    let r_mid = *platform_at(model, q).orientation.to_rotation_matrix().matrix();
    let i_w = r_mid * p.platform.inertia_kg_m2 * r_mid.transpose();
    t += 0.5 * p.platform.mass_kg * point_velocity(&p.platform.com_m).norm_squared() + 0.5 * w.dot(&(i_w * w));
    let (ap, am, a0) = (kin.arm_placements(&qp), kin.arm_placements(&qm), kin.arm_placements(q));
    for k in 0..3 {
        let cp = &p.chains[k];
        let (e_arm, s_plat) = match &g.chains[k].link {
            tau_kinematics::Link::Elbow(e) => (e.elbow_in_arm_m, e.s_in_platform_m),
            tau_kinematics::Link::TwoRods(_) => panic!("tests use G0"),
        };
        // Lower arm: lumped at E (arm) and S (platform).
        let m_l = cp.lower_arm_mass_kg;
        let f = cp.lower_arm_elbow_fraction;
        let arm_point_velocity = |x: &Vector3<f64>| (ap[k].point(x) - am[k].point(x)) / (2.0 * h);
        t += 0.5 * m_l * (1.0 - f) * point_velocity(&s_plat).norm_squared();
        t += 0.5 * m_l * f * arm_point_velocity(&e_arm).norm_squared();
        // Upper arm.
        let ua = &cp.upper_arm;
        let wa = angular_velocity(&ap[k].arm_rotation, &am[k].arm_rotation, h);
        let ia = a0[k].arm_rotation * ua.inertia_kg_m2 * a0[k].arm_rotation.transpose();
        t += 0.5 * ua.mass_kg * arm_point_velocity(&ua.com_m).norm_squared() + 0.5 * wa.dot(&(ia * wa));
        // Revolving platform and rotors.
        t += 0.5 * cp.revolving_inertia_kg_m2 * qdot[2 * k] * qdot[2 * k];
    }
    for j in 0..6 {
        t += 0.5 * p.joints[j].rotor_inertia_kg_m2 * qdot[j] * qdot[j];
    }
    t
}

/// Joint-space mass matrix by polarisation of [`kinetic_energy_fd`].
pub fn joint_mass_matrix_fd(model: &Dynamics, q: &Joints) -> Matrix6<f64> {
    let e = |i: usize| Vector6::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
    let mut m = Matrix6::zeros();
    for i in 0..6 {
        m[(i, i)] = 2.0 * kinetic_energy_fd(model, q, &e(i));
        for j in 0..i {
            let both = kinetic_energy_fd(model, q, &(e(i) + e(j)));
            let v = both - 0.5 * (m[(i, i)] + m[(j, j)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
    m
}

/// Gravity torques as a function of joint angles, through FK (N·m).
pub fn gravity_torques_at_joints(model: &Dynamics, q: &Joints) -> Vector6<f64> {
    model.gravity_torques(&platform_at(model, q)).expect("reachable")
}

/// G0 with the tool centre point 50 mm above the platform origin (exercises the TCP lever).
pub fn kin_with_tcp_offset() -> Kinematics {
    let mut g = Geometry::g0();
    g.tcp_in_platform_m = Vector3::new(0.0, 0.0, 0.05);
    g.home.position_m += Vector3::new(0.0, 0.0, 0.05);
    Kinematics::new(g).expect("valid")
}

/// G0 with chain 1 replaced by two rods (variant V2 of the note): one from the elbow centre to the spherical
/// joint, one from a point 40 mm back along the arm to a point 20 mm above the spherical joint, both with the
/// lengths they have at home. Kinematically different from the elbow, assembled at the Table-3 angles.
pub fn kin_with_two_rods() -> Kinematics {
    use tau_kinematics::{Link, Rod};
    let g0 = Geometry::g0();
    let k0 = Kinematics::new(g0.clone()).expect("G0");
    let q = k0.home_joints();
    let arm = k0.arm_placements(&q)[0];
    let Link::Elbow(e) = &g0.chains[0].link else { unreachable!("G0 chains are elbows") };
    let home = g0.home;
    let rot = *home.orientation.to_rotation_matrix().matrix();
    let rod = |u_in_arm_m: Vector3<f64>, s_in_platform_m: Vector3<f64>| {
        let length_m = (home.position_m + rot * s_in_platform_m - arm.point(&u_in_arm_m)).norm();
        Rod { u_in_arm_m, s_in_platform_m, length_m }
    };
    let mut g = g0.clone();
    g.chains[0].link = Link::TwoRods([
        rod(e.elbow_in_arm_m, e.s_in_platform_m),
        rod(e.elbow_in_arm_m - Vector3::new(0.04, 0.0, 0.0), e.s_in_platform_m + Vector3::new(0.0, 0.0, 0.02)),
    ]);
    Kinematics::with_home_hint(g, Some(q)).expect("two-rod variant assembles at home")
}
