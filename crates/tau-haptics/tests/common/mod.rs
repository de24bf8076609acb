//! Shared by the zero-allocation test and the cycle bench: a control law with gains designed by
//! `tau_control::design_lqi` for a decoupled TAU-like joint model, and a scripted tool path through free space,
//! a floor, a corner with a side wall, and the workspace boundary.
//!
//! Not here: assertions about the rendering (`tests/haptics`).

#![allow(dead_code)]

use nalgebra::{DMatrix, UnitQuaternion, Vector3, Vector6};
use tau_haptics::{Environment, Measurement, Wall};
use tau_kinematics::{Geometry, Kinematics, Pose};
use tau_law::{ControlLaw, Gains};

/// Control period (1 kHz).
pub const PERIOD_S: f64 = 1e-3;

/// LQI gains (thesis weights) for six decoupled joints with inertias 2.5e-3 … 7.9e-3 kg·m², 1.5 N·m limits.
pub fn control_law() -> ControlLaw {
    control_law_with_limit(1.5)
}

/// As [`control_law`] with another torque limit on every joint (N·m).
pub fn control_law_with_limit(torque_nm_max: f64) -> ControlLaw {
    let n = 6;
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    let mut b = DMatrix::zeros(2 * n, n);
    for j in 0..n {
        let inertia = 2.5e-3 + 5.4e-3 * j as f64 / 5.0;
        a[(j, j)] = -1e-3 / inertia;
        a[(n + j, j)] = 1.0;
        b[(j, j)] = 1.0 / inertia;
    }
    let plant = tau_control::zoh(&a, &b, PERIOD_S).expect("ZOH");
    let q = DMatrix::from_fn(3 * n, 3 * n, |r, c| if r == c { [1.0, 1e6, 1e8][r / n] } else { 0.0 });
    let mut c_q = DMatrix::zeros(n, 2 * n);
    c_q.view_mut((0, n), (n, n)).fill_with_identity();
    let design = tau_control::design_lqi(&plant.phi, &plant.gamma, &c_q, PERIOD_S, &q, &DMatrix::identity(n, n))
        .expect("LQI design");
    let gains = Gains::from_matrices(&design.l, &design.l_i, &design.l_u, PERIOD_S, [torque_nm_max; 6]).expect("gains");
    ControlLaw::new(&gains).expect("law")
}

/// G0 kinematics.
pub fn kinematics() -> Kinematics {
    Kinematics::new(Geometry::g0()).expect("G0")
}

/// A floor 10 mm below the workspace centre and a side wall 15 mm towards +x (90° to it), plus the boundary.
pub fn environment() -> Environment {
    let c = Geometry::g0().workspace.center_m;
    let floor = Wall::new(c + Vector3::new(0.0, 0.0, -0.01), Vector3::z()).expect("wall");
    let side = Wall::new(c + Vector3::new(0.015, 0.0, 0.0), -Vector3::x()).expect("wall");
    Environment::new(&[floor, side], &Geometry::g0().workspace).expect("environment")
}

/// Way points of the scripted path, relative to the workspace centre (m), one per second: down into the floor,
/// along it into the side wall (the corner), back, up and off the floor, out through the x− face of the cube,
/// back to the centre.
const WAYPOINTS_M: [[f64; 3]; 11] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, -0.0104],
    [0.008, 0.004, -0.0103],
    [0.0153, 0.006, -0.0102],
    [0.0153, -0.004, -0.0102],
    [0.006, -0.004, -0.0102],
    [0.006, 0.0, -0.0102],
    [0.0, 0.0, 0.0],
    [-0.0265, 0.0, 0.005],
    [-0.0262, 0.01, 0.005],
    [0.0, 0.0, 0.0],
];

/// The scripted TCP pose and twist at cycle `k` (piecewise-linear path, one way point per second, a constant
/// small tilt, a slow yaw rate).
pub fn scripted(k: usize) -> (Pose, Vector6<f64>) {
    let t_s = (k % 10_000) as f64 * PERIOD_S;
    let seg = (t_s as usize).min(WAYPOINTS_M.len() - 2);
    let s = t_s - seg as f64;
    let (a, b) = (Vector3::from(WAYPOINTS_M[seg]), Vector3::from(WAYPOINTS_M[seg + 1]));
    let c = Geometry::g0().workspace.center_m;
    let yaw_rate = 0.05;
    let orientation = UnitQuaternion::from_euler_angles(0.03, -0.02, yaw_rate * t_s);
    let v = b - a;
    (Pose::new(c + a + v * s, orientation), Vector6::new(v.x, v.y, v.z, 0.0, 0.0, yaw_rate))
}

/// The measurement of the scripted pose (what FK and the encoders would give): exact IK and Jacobians.
pub fn measure(kin: &Kinematics, tcp: &Pose, twist: &Vector6<f64>) -> Option<Measurement> {
    let q_rad = kin.inverse(tcp, &kin.home_joints()).ok()?;
    let forward_jacobian = kin.forward_jacobian(tcp, &q_rad)?;
    let qd_rad_per_s = kin.inverse_jacobian(tcp, &q_rad)? * twist;
    Some(Measurement { tcp: *tcp, forward_jacobian, q_rad, qd_rad_per_s })
}
