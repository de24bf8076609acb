//! The reference vectors of `shared/notes/tau-kinematics.md` section 12 (G0), reproduced to their printed digits.
//!
//! Not here: randomised identities (see `properties.rs`).

use nalgebra::Vector3;
use tau_kinematics::{Geometry, Joints, Kinematics, Pose};

fn kin() -> Kinematics {
    Kinematics::new(Geometry::g0()).expect("G0 is a valid geometry")
}

fn pose_mm_deg(p_mm: [f64; 3], rpy_deg: [f64; 3]) -> Pose {
    Pose::from_rpy(Vector3::from(p_mm) * 1e-3, Vector3::from(rpy_deg).map(f64::to_radians))
}

/// IK of the pose gives the printed joints (deg, 6 decimals ⇒ tolerance 1e-6 deg), and FK of the printed joints
/// (cold start at the operating point) gives the pose back.
fn check(p_mm: [f64; 3], rpy_deg: [f64; 3], q_deg: [f64; 6], tol_deg: f64) {
    let k = kin();
    let pose = pose_mm_deg(p_mm, rpy_deg);
    let q = k.inverse(&pose, &k.home_joints()).expect("reference pose is reachable");
    for i in 0..6 {
        let got = q[i].to_degrees();
        assert!((got - q_deg[i]).abs() < tol_deg, "joint {}: {got} vs {}", i + 1, q_deg[i]);
    }
    let fk = k.forward(&q, &k.geometry().home).expect("FK converges from the operating point");
    assert!((fk.tcp.position_m - pose.position_m).amax() < 1e-11, "{:?}", fk.tcp.position_m);
    assert!(
        fk.tcp.angle_to(&pose) < 1e-11,
        "angle {:e} rpy {:?} iters {} res {:e}",
        fk.tcp.angle_to(&pose),
        fk.tcp.rpy_rad(),
        fk.iterations,
        fk.residual_m
    );
}

#[test]
fn home_matches_table3() {
    check([143.045206, 0.0, 0.0], [0.0; 3], [-49.6425, 0.0, 49.6425, 0.0, 0.0, 24.0], 1e-5);
    // Exact home point: Table 3 to 1e-9 deg.
    let k = kin();
    let q = k.inverse(&k.geometry().home, &Joints::zeros()).unwrap();
    let t3 = Geometry::table3_joints();
    assert!((q - t3).amax().to_degrees() < 1e-9, "{:?}", (q - t3).map(f64::to_degrees));
}

#[test]
fn off_centre_pose() {
    check(
        [163.045206, -10.0, 15.0],
        [5.0, -8.0, 10.0],
        [-43.501471, 3.716198, 45.121655, 9.067197, -10.084359, 29.185364],
        2e-6,
    );
}

#[test]
fn cube_corner() {
    check(
        [168.045206, 25.0, -25.0],
        [0.0; 3],
        [-36.833749, -12.093883, 48.745398, -13.906141, 12.470277, 14.391840],
        2e-6,
    );
}

#[test]
fn fk_at_table3_is_the_level_workspace_centre() {
    let k = kin();
    let fk = k.forward(&Geometry::table3_joints(), &k.geometry().home).unwrap();
    let rpy = fk.tcp.rpy_rad();
    assert!(rpy.x.abs() < 1e-9 && rpy.y.abs() < 1e-9, "{rpy:?}");
    assert!((fk.tcp.position_m - k.geometry().workspace.center_m).amax() < 1e-9);
    // The note's condition number at home with L_c = 55 mm.
    let kappa = fk.condition(k.geometry().solver.characteristic_length_m);
    assert!((kappa - 2.31).abs() < 0.01, "kappa {kappa}");
}
