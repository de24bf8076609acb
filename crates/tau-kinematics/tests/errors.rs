//! The refusals: unreachable poses, non-converging or singular forward kinematics, another assembly mode, bad
//! geometry. Each comes back as a value with its reason.
//!
//! Not here: the happy paths (`reference.rs`, `properties.rs`).

use nalgebra::{Unit, Vector3};
use tau_kinematics::{ElbowBranch, FkError, Geometry, Joints, Kinematics, Link, Pose, Reach, SingularityKind};

fn kin() -> Kinematics {
    Kinematics::new(Geometry::g0()).unwrap()
}

#[test]
fn far_pose_is_unreachable_with_chain_and_distance() {
    let k = kin();
    let far = Pose::from_rpy(k.geometry().home.position_m + Vector3::new(0.4, 0.0, 0.0), Vector3::zeros());
    let err = k.inverse(&far, &k.home_joints()).unwrap_err();
    match err.reach {
        Reach::TooFar { excess_m } => assert!(excess_m > 0.05 && excess_m < 0.4, "{excess_m}"),
        other => panic!("expected TooFar, got {other:?}"),
    }
    let text = err.to_string();
    assert!(text.contains(&format!("chain {}", err.chain)) && text.contains("mm beyond its full reach"), "{text}");
}

#[test]
fn pose_at_the_column_is_inside_the_lateral_offset() {
    let k = kin();
    let at_column = Pose::from_rpy(Vector3::new(0.0, 0.0, 0.0), Vector3::zeros());
    let err = k.inverse(&at_column, &k.home_joints()).unwrap_err();
    assert_eq!(err.chain, 1);
    assert!(matches!(err.reach, Reach::InsideLateralOffset { short_m } if short_m > 0.0), "{err:?}");
}

#[test]
fn pose_too_close_to_the_pivot_is_unreachable() {
    let k = kin();
    // Straight up towards the arm pivots: the folded arm cannot bring the joint that close.
    let close = Pose::from_rpy(Vector3::new(0.06, 0.0, 0.14), Vector3::zeros());
    let err = k.inverse(&close, &k.home_joints()).unwrap_err();
    assert!(matches!(err.reach, Reach::TooClose { .. } | Reach::InsideLateralOffset { .. }), "{err:?}");
}

#[test]
fn fk_with_too_few_iterations_does_not_converge() {
    let mut g = Geometry::g0();
    g.solver.fk_max_iterations = 1;
    let k = Kinematics::new(g).unwrap();
    let pose =
        Pose::from_rpy(k.geometry().home.position_m + Vector3::new(0.02, 0.02, -0.02), Vector3::new(0.1, 0.1, 0.1));
    let q = k.inverse(&pose, &k.home_joints()).unwrap();
    match k.forward(&q, &k.geometry().home) {
        Err(FkError::NotConverged { iterations: 1, residual_m }) => assert!(residual_m > 1e-13),
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

#[test]
fn fk_of_inconsistent_joints_is_an_error_not_a_panic() {
    let k = kin();
    // Chains 1 and 2 turned to opposite sides of the column, chain 3 behind it: no platform pose closes them.
    let q = Joints::from_column_slice(&[1.5, 0.0, -1.5, 0.0, 3.0, 1.4]);
    let err = k.forward(&q, &k.geometry().home).unwrap_err();
    assert!(
        matches!(
            err,
            FkError::NotConverged { .. }
                | FkError::SingularStep { .. }
                | FkError::NearSingular { .. }
                | FkError::OtherAssembly { .. }
        ),
        "{err:?}"
    );
    assert!(!err.to_string().is_empty());
    let nan = Joints::repeat(f64::NAN);
    assert_eq!(k.forward(&nan, &k.geometry().home).unwrap_err(), FkError::NonFinite);
}

#[test]
fn fk_refuses_near_singular_configurations_per_config_threshold() {
    let mut g = Geometry::g0();
    // A threshold above G0's home measures must refuse.
    let home = Kinematics::new(Geometry::g0()).unwrap().forward(&Geometry::table3_joints(), &g.home).unwrap();
    let threshold = home.parallel_ratio.max(home.serial_ratio) + 0.01;
    g.solver.singularity_refuse_ratio = threshold;
    g.solver.singularity_warn_ratio = threshold;
    let k = Kinematics::new(g).unwrap();
    match k.forward(&Geometry::table3_joints(), &k.geometry().home) {
        Err(FkError::NearSingular { kind: SingularityKind::Parallel, ratio, threshold: t }) => {
            assert_eq!(ratio, home.parallel_ratio);
            assert_eq!(t, threshold);
        }
        other => panic!("expected a parallel-singularity refusal, got {other:?}"),
    }
}

#[test]
fn fk_reports_ratios_at_home() {
    let k = kin();
    let fk = k.forward(&Geometry::table3_joints(), &k.geometry().home).unwrap();
    // The note's normalised sigma ratios at home are 0.41 (A) and 0.50 (B); the per-cycle measure of A is the
    // Frobenius bound, within [0.41/6, 0.41].
    assert!(fk.parallel_ratio > 0.41 / 6.0 && fk.parallel_ratio <= 0.415, "{}", fk.parallel_ratio);
    assert!((fk.serial_ratio - 0.50).abs() < 0.01, "{}", fk.serial_ratio);
    assert!(!fk.near_singular);
}

#[test]
fn fk_detects_another_assembly_mode() {
    // Joints computed with chain 3's elbow on the other branch close the chains at a pose that G0's branch
    // choice would never produce.
    let mut flipped = Geometry::g0();
    if let Link::Elbow(e) = &mut flipped.chains[2].link {
        e.branch = ElbowBranch::Positive;
    }
    let other = Kinematics::new(flipped).unwrap();
    let pose = other.geometry().home;
    let q = other.inverse(&pose, &Joints::zeros()).unwrap();
    let k = kin();
    match k.forward(&q, &pose) {
        Err(FkError::OtherAssembly { joint, deviation_rad }) => {
            assert!(joint == 5 || joint == 6, "joint {joint}");
            assert!(deviation_rad > 0.1);
        }
        other => panic!("expected OtherAssembly, got {other:?}"),
    }
}

#[test]
fn geometry_without_closed_form_uses_bounded_newton_and_needs_a_seed() {
    let mut g = Geometry::g0();
    // Tilt chain 3's arm axis: no closed form any more.
    g.chains[2].arm_axis_in_revolving = Unit::new_normalize(Vector3::new(0.05, -1.0, 0.0));
    let err = Kinematics::new(g.clone()).unwrap_err();
    assert!(err.message.contains("seed"), "{err}");
    let k = Kinematics::with_home_hint(g, Some(Geometry::table3_joints())).unwrap();
    assert!(!k.has_closed_form(2) && k.has_closed_form(0));
    let pose =
        Pose::from_rpy(k.geometry().home.position_m + Vector3::new(0.01, -0.02, 0.015), Vector3::new(0.1, 0.0, -0.1));
    let q = k.inverse(&pose, &k.home_joints()).unwrap();
    let fk = k.forward(&q, &k.geometry().home).unwrap();
    assert!((fk.tcp.position_m - pose.position_m).amax() < 1e-9);
    assert!(fk.tcp.angle_to(&pose) < 1e-9);
}

#[test]
fn invalid_geometry_is_rejected_with_its_location() {
    let mut g = Geometry::g0();
    if let Link::Elbow(e) = &mut g.chains[1].link {
        e.length_m = -0.18;
    }
    let err = Kinematics::new(g).unwrap_err();
    assert_eq!(err.location, "chain 2: elbow.length_m");
}
