//! Identities that must hold over the whole workspace, checked on random poses: FK∘IK = id, analytic Jacobians =
//! central finite differences, FK converges from a cold start at the operating point.
//!
//! Poses: TCP anywhere in the 50 mm cube, orientation roll, pitch, yaw each within ±0.2 rad.
//! Not here: the fixed reference vectors (`reference.rs`) and the error paths (`errors.rs`).

use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;
use tau_kinematics::{Geometry, Joints, Kinematics, Pose};

fn kin() -> Kinematics {
    Kinematics::new(Geometry::g0()).expect("G0")
}

/// A TCP pose in the cube with |roll|, |pitch|, |yaw| ≤ 0.2 rad.
fn workspace_pose() -> impl Strategy<Value = Pose> {
    (prop::array::uniform3(-1.0f64..=1.0), prop::array::uniform3(-0.2f64..=0.2)).prop_map(|(u, rpy)| {
        let g = Geometry::g0();
        let p = g.workspace.center_m + g.workspace.half_extent_m.component_mul(&Vector3::from(u));
        Pose::from_rpy(p, Vector3::from(rpy))
    })
}

/// Moves a pose along a twist (v, ω) for time `t`.
fn moved(p: &Pose, twist: &Vector6<f64>, t: f64) -> Pose {
    let v = Vector3::new(twist[0], twist[1], twist[2]);
    let w = Vector3::new(twist[3], twist[4], twist[5]);
    Pose::new(p.position_m + v * t, UnitQuaternion::from_scaled_axis(w * t) * p.orientation)
}

/// The twist that takes `a` to `b` in unit time (first order).
fn twist_between(a: &Pose, b: &Pose) -> Vector6<f64> {
    let v = b.position_m - a.position_m;
    let w = (b.orientation * a.orientation.inverse()).scaled_axis();
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// FK(IK(x)) = x to 1e-9 m and 1e-9 rad, FK cold-started at the operating point.
    #[test]
    fn fk_inverts_ik_from_a_cold_start(pose in workspace_pose()) {
        let k = kin();
        let q = k.inverse(&pose, &k.home_joints()).expect("every pose in the cube is reachable");
        let fk = k.forward(&q, &k.geometry().home).expect("FK converges from the operating point");
        prop_assert!((fk.tcp.position_m - pose.position_m).amax() < 1e-9);
        prop_assert!(fk.tcp.angle_to(&pose) < 1e-9);
        prop_assert!(fk.iterations <= 8, "iterations {}", fk.iterations);
        let kappa = fk.condition(k.geometry().solver.characteristic_length_m);
        prop_assert!(kappa.is_finite() && kappa < 5.0, "kappa {kappa}");
    }

    /// Warm start one 1 ms cycle away (0.1 m/s, 1 rad/s) converges in at most 3 iterations.
    #[test]
    fn fk_warm_start_is_fast(pose in workspace_pose(), dir in prop::array::uniform3(-1.0f64..=1.0)) {
        let k = kin();
        let q = k.inverse(&pose, &k.home_joints()).unwrap();
        let d = Vector3::from(dir);
        let twist = Vector6::new(d.x * 0.1, d.y * 0.1, d.z * 0.1, d.y, d.z, d.x);
        let previous = moved(&pose, &twist, -1e-3);
        let fk = k.forward(&q, &previous).unwrap();
        prop_assert!(fk.iterations <= 3, "iterations {}", fk.iterations);
        prop_assert!((fk.tcp.position_m - pose.position_m).amax() < 1e-9);
    }

    /// A and B against central differences of Φ; relative tolerance 1e-6 of the largest entry.
    #[test]
    fn constraint_jacobians_match_finite_differences(pose in workspace_pose(), dq in prop::array::uniform6(-0.05f64..=0.05)) {
        let k = kin();
        // Evaluate away from the solution too: the Jacobians must hold for any (x, q).
        let q = k.inverse(&pose, &k.home_joints()).unwrap() + Joints::from(dq);
        let jac = k.jacobians(&pose, &q);
        let h = 1e-6;
        let mut a_fd = Matrix6::zeros();
        let mut b_fd = Matrix6::zeros();
        for c in 0..6 {
            let mut e = Vector6::zeros();
            e[c] = 1.0;
            let plus = k.jacobians(&moved(&pose, &e, h), &q).residual_m;
            let minus = k.jacobians(&moved(&pose, &e, -h), &q).residual_m;
            a_fd.set_column(c, &((plus - minus) / (2.0 * h)));
            let plus = k.jacobians(&pose, &(q + e * h)).residual_m;
            let minus = k.jacobians(&pose, &(q - e * h)).residual_m;
            b_fd.set_column(c, &((plus - minus) / (2.0 * h)));
        }
        let tol_a = 1e-6 * jac.a.amax();
        let tol_b = 1e-6 * jac.b.amax();
        prop_assert!((jac.a - a_fd).amax() < tol_a, "A error {:e}", (jac.a - a_fd).amax());
        prop_assert!((jac.b - b_fd).amax() < tol_b, "B error {:e}", (jac.b - b_fd).amax());
    }

    /// Forward Jacobian (q̇ → TCP twist) against central differences of FK, and the inverse Jacobian against
    /// central differences of IK along a twist; relative tolerance 1e-6.
    #[test]
    fn tcp_jacobians_match_finite_differences(pose in workspace_pose()) {
        let k = kin();
        let q = k.inverse(&pose, &k.home_joints()).unwrap();
        let h = 1e-6;
        let forward = k.forward_jacobian(&pose, &q).unwrap();
        let mut forward_fd = Matrix6::zeros();
        for c in 0..6 {
            let mut e = Joints::zeros();
            e[c] = h;
            let plus = k.forward(&(q + e), &pose).unwrap().tcp;
            let minus = k.forward(&(q - e), &pose).unwrap().tcp;
            forward_fd.set_column(c, &(twist_between(&minus, &plus) / (2.0 * h)));
        }
        prop_assert!((forward - forward_fd).amax() < 1e-6 * forward.amax(), "J error {:e}", (forward - forward_fd).amax());

        let inverse = k.inverse_jacobian(&pose, &q).unwrap();
        let mut inverse_fd = Matrix6::zeros();
        for c in 0..6 {
            let mut e = Vector6::zeros();
            e[c] = 1.0;
            let plus = k.inverse(&moved(&pose, &e, h), &q).unwrap();
            let minus = k.inverse(&moved(&pose, &e, -h), &q).unwrap();
            inverse_fd.set_column(c, &((plus - minus) / (2.0 * h)));
        }
        prop_assert!((inverse - inverse_fd).amax() < 1e-6 * inverse.amax(), "J^-1 error {:e}", (inverse - inverse_fd).amax());
        prop_assert!((inverse * forward - Matrix6::identity()).amax() < 1e-9);
    }
}

/// With a TCP offset from the platform origin the identities still hold (the offset is part of the model).
#[test]
fn tcp_offset_is_respected() {
    let mut g = Geometry::g0();
    g.tcp_in_platform_m = Vector3::new(0.0, 0.0, 0.04);
    g.home.position_m += Vector3::new(0.0, 0.0, 0.04);
    let k = Kinematics::new(g).unwrap();
    let pose =
        Pose::from_rpy(k.geometry().home.position_m + Vector3::new(0.01, 0.005, -0.01), Vector3::new(0.1, -0.1, 0.05));
    let q = k.inverse(&pose, &k.home_joints()).unwrap();
    let fk = k.forward(&q, &k.geometry().home).unwrap();
    assert!((fk.tcp.position_m - pose.position_m).amax() < 1e-9);
    let j = k.forward_jacobian(&pose, &q).unwrap();
    let ji = k.inverse_jacobian(&pose, &q).unwrap();
    assert!((ji * j - Matrix6::identity()).amax() < 1e-9);
    // Pure rotation about the TCP: the TCP does not move.
    let w = Vector6::new(0.0, 0.0, 0.0, 0.3, -0.2, 0.1);
    let qdot = ji * w;
    let twist = j * qdot;
    assert!((twist - w).amax() < 1e-9);
}

/// FK converges from a cold start at the operating point on a dense grid over the cube (7³ points, level and at
/// ±0.2 rad about each axis).
#[test]
fn fk_cold_start_converges_on_a_grid() {
    let k = kin();
    let g = k.geometry();
    let mut worst_iterations = 0;
    let mut count = 0;
    for ix in 0..7 {
        for iy in 0..7 {
            for iz in 0..7 {
                let u = Vector3::new(ix as f64, iy as f64, iz as f64) / 3.0 - Vector3::repeat(1.0);
                let p = g.workspace.center_m + g.workspace.half_extent_m.component_mul(&u);
                for rpy in [
                    Vector3::zeros(),
                    Vector3::new(0.2, 0.0, 0.0),
                    Vector3::new(0.0, -0.2, 0.0),
                    Vector3::new(0.0, 0.0, 0.2),
                    Vector3::new(-0.2, 0.2, -0.2),
                ] {
                    let pose = Pose::from_rpy(p, rpy);
                    let q = k.inverse(&pose, &k.home_joints()).unwrap();
                    let fk = k.forward(&q, &g.home).unwrap_or_else(|e| panic!("{p:?} {rpy:?}: {e}"));
                    assert!((fk.tcp.position_m - p).amax() < 1e-9);
                    worst_iterations = worst_iterations.max(fk.iterations);
                    count += 1;
                }
            }
        }
    }
    assert_eq!(count, 7 * 7 * 7 * 5);
    assert!(worst_iterations <= 8, "worst {worst_iterations}");
}

/// The per-cycle parallel-singularity measure is the stated bound of the normalised σ_min/σ_max of A
/// (1/κ_F ≤ σ_min/σ_max ≤ 6/κ_F), and the exact condition number matches the note at home.
#[test]
fn singularity_measures_bound_the_svd_ratio() {
    let k = kin();
    let g = k.geometry();
    let lc = g.solver.characteristic_length_m;
    let mut tightest: f64 = 0.0;
    for ix in -2..=2 {
        for iy in -2..=2 {
            for iz in -2..=2 {
                for rpy in [Vector3::zeros(), Vector3::new(0.2, -0.2, 0.2), Vector3::new(-0.2, 0.1, 0.0)] {
                    let u = Vector3::new(ix as f64, iy as f64, iz as f64) / 2.0;
                    let pose = Pose::from_rpy(g.workspace.center_m + g.workspace.half_extent_m.component_mul(&u), rpy);
                    let q = k.inverse(&pose, &k.home_joints()).unwrap();
                    let fk = k.forward(&q, &pose).unwrap();
                    let mut an = k.jacobians(&pose, &q).a;
                    for r in 0..6 {
                        for c in 3..6 {
                            an[(r, c)] /= lc;
                        }
                    }
                    let sv = an.singular_values();
                    let exact = sv.min() / sv.max();
                    assert!(fk.parallel_ratio <= exact * (1.0 + 1e-12), "{} > {exact}", fk.parallel_ratio);
                    assert!(exact <= 6.0 * fk.parallel_ratio, "{exact} > 6 x {}", fk.parallel_ratio);
                    tightest = tightest.max(fk.parallel_ratio / exact);
                    assert!(fk.condition(lc) >= 1.0 && fk.condition(lc) < 5.0);
                }
            }
        }
    }
    assert!(tightest > 0.1, "the bound is informative: {tightest}");
}
