//! Shared helpers: G0 kinematics, a measurement at a given pose and twist, a few standard walls, a brute-force
//! reference projection.
//!
//! Not here: assertions; each feature module owns its checks.

use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};
use tau_haptics::{Environment, Measurement, Wall, WallSet};
use tau_kinematics::{Geometry, Kinematics, Pose, Workspace};

/// G0 kinematics.
pub fn kin() -> Kinematics {
    Kinematics::new(Geometry::g0()).expect("G0")
}

/// The G0 workspace cube (centre (143.05, 0, 0) mm, half extent 25 mm).
pub fn workspace() -> Workspace {
    Geometry::g0().workspace
}

/// A point given relative to the workspace centre (m).
pub fn at(offset_m: [f64; 3]) -> Vector3<f64> {
    workspace().center_m + Vector3::from(offset_m)
}

/// A wall through `at(offset_m)` with outward normal `normal`.
pub fn wall(offset_m: [f64; 3], normal: [f64; 3]) -> Wall {
    Wall::new(at(offset_m), Vector3::from(normal)).expect("valid wall")
}

/// The floor: 10 mm below the centre, free space above (index 0 in [`corner_environment`]).
pub fn floor() -> Wall {
    wall([0.0, 0.0, -0.01], [0.0, 0.0, 1.0])
}

/// A side wall 15 mm in +x from the centre, free space towards −x: 90° to the floor (index 1).
pub fn side() -> Wall {
    wall([0.015, 0.0, 0.0], [-1.0, 0.0, 0.0])
}

/// Floor and side wall, plus the boundary.
pub fn corner_environment() -> Environment {
    Environment::new(&[floor(), side()], &workspace()).expect("valid environment")
}

/// The measurement of the TCP at `tcp` moving with twist `(v, ω)`: exact IK, its Jacobians, `q̇ = J⁻¹ twist`.
pub fn measure(kin: &Kinematics, tcp: &Pose, twist: &Vector6<f64>) -> Measurement {
    let q_rad = kin.inverse(tcp, &kin.home_joints()).expect("reachable");
    let forward_jacobian = kin.forward_jacobian(tcp, &q_rad).expect("not singular");
    let qd_rad_per_s = kin.inverse_jacobian(tcp, &q_rad).expect("not singular") * twist;
    Measurement { tcp: *tcp, forward_jacobian, q_rad, qd_rad_per_s }
}

/// A level pose at `position_m`, or tilted by `rpy_rad`.
pub fn pose(position_m: Vector3<f64>, rpy_rad: [f64; 3]) -> Pose {
    Pose::new(position_m, UnitQuaternion::from_euler_angles(rpy_rad[0], rpy_rad[1], rpy_rad[2]))
}

/// The joint torque whose TCP wrench is `(force_n, 0)` at the measured configuration: `τ = Jᵀ w`.
pub fn torque_for_force(m: &Measurement, force_n: Vector3<f64>) -> Vector6<f64> {
    let w = Vector6::new(force_n.x, force_n.y, force_n.z, 0.0, 0.0, 0.0);
    m.forward_jacobian.transpose() * w
}

/// `Jᵀ` of a measurement (for wrench → torque in assertions).
pub fn jacobian_transpose(m: &Measurement) -> Matrix6<f64> {
    m.forward_jacobian.transpose()
}

/// Brute-force reference of the projection: tries every set of at most three planes containing all held
/// ones, projects onto their intersection (least norm), and keeps the candidate that satisfies the KKT
/// conditions (on the held planes, outside every other plane, non-negative multipliers of the half-spaces).
/// `None` when no candidate does (infeasible).
pub fn brute_force_projection(planes: &[Wall], held: WallSet, x: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n = planes.len();
    let held: Vec<usize> = held.iter().filter(|&i| i < n).collect();
    let mut best: Option<Vector3<f64>> = None;
    let subsets = (0u32..(1 << n)).filter(|m| m.count_ones() <= 3);
    for mask in subsets {
        let set: Vec<usize> = (0..n).filter(|i| mask & (1 << i) != 0).collect();
        if !held.iter().all(|h| set.contains(h)) {
            continue;
        }
        let k = set.len();
        let normals: Vec<Vector3<f64>> = set.iter().map(|&i| planes[i].normal().into_inner()).collect();
        let gram = nalgebra::DMatrix::from_fn(k, k, |a, b| normals[a].dot(&normals[b]));
        let rhs = nalgebra::DVector::from_fn(k, |a, _| -planes[set[a]].signed_distance_m(x));
        let Some(lambda) = (if k == 0 { Some(nalgebra::DVector::zeros(0)) } else { gram.lu().solve(&rhs) }) else {
            continue;
        };
        let y = (0..k).fold(*x, |y, a| y + normals[a] * lambda[a]);
        let multipliers_ok = (0..k).all(|a| held.contains(&set[a]) || lambda[a] >= -1e-12);
        let on_held = held.iter().all(|&h| planes[h].signed_distance_m(&y).abs() <= 1e-9);
        let feasible = planes.iter().all(|p| p.signed_distance_m(&y) >= -1e-9);
        if multipliers_ok && on_held && feasible {
            let closer = best.is_none_or(|b| (y - x).norm() < (b - x).norm() - 1e-15);
            if closer {
                best = Some(y);
            }
        }
    }
    best
}
