//! The rendering cycle on G0: entry and the sliding reference, release from the force sign, corners of two
//! walls and of a wall and the boundary, the boundary keeping the reference in the cube, bad measurements.
//!
//! Not here: the state machine in isolation (`contact`), the control law (`tau-law`).

use nalgebra::{Vector3, Vector6};
use proptest::prelude::*;
use tau_haptics::{
    ContactConfig, ContactMode, ContactState, Environment, RenderError, RenderOutput, Renderer, WallSet,
};
use tau_kinematics::{Kinematics, Pose};
use tau_law::{JointReference, JointState};

use crate::support::{at, corner_environment, jacobian_transpose, kin, measure, pose, torque_for_force, workspace};

fn renderer(env: Environment) -> Renderer {
    Renderer::new(env, ContactConfig::default()).expect("valid config")
}

fn twist(v: [f64; 3], w: [f64; 3]) -> Vector6<f64> {
    Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2])
}

/// One step at `tcp` moving with `tw`, with the controller's interaction torque from a TCP force `force_n`.
fn step_at(r: &mut Renderer, k: &Kinematics, tcp: &Pose, tw: &Vector6<f64>, force_n: [f64; 3]) -> RenderOutput {
    let m = measure(k, tcp, tw);
    r.step(k, &m, &torque_for_force(&m, Vector3::from(force_n)))
}

#[test]
fn entry_gives_the_surface_point_and_the_sliding_velocity() {
    let k = kin();
    let mut r = renderer(corner_environment());
    let rpy = [0.05, -0.03, 0.1];
    let w = [0.1, -0.2, 0.3];
    // Above the floor: free; 0.02 mm in: still free (below the 0.03 mm entry threshold).
    for depth in [-0.002, 0.0, 0.2e-4] {
        let out =
            step_at(&mut r, &k, &pose(at([0.0, 0.002, -0.01 - depth]), rpy), &twist([0.05, 0.0, -0.01], w), [0.0; 3]);
        assert_eq!((out.mode, out.reference, out.contact), (ContactMode::Free, None, WallSet::EMPTY), "depth {depth}");
    }
    // 0.15 mm in, sliding along x and y while sinking at 10 mm/s.
    let tcp = pose(at([0.0, 0.002, -0.01015]), rpy);
    let measured = twist([0.05, 0.02, -0.01], w);
    let m = measure(&k, &tcp, &measured);
    let out = r.step(&k, &m, &Vector6::zeros());
    assert_eq!((out.mode, out.entered, out.contact), (ContactMode::Contact, WallSet::of(&[0]), WallSet::of(&[0])));
    assert!(out.error.is_none());
    let reference = out.reference.expect("a reference in contact");
    // The contact point: the penetration removed along the normal; the orientation at entry (the measured one).
    assert!((reference.tcp.position_m - (tcp.position_m + Vector3::new(0.0, 0.0, 0.00015))).amax() < 1e-15);
    assert_eq!(reference.tcp.orientation, tcp.orientation);
    assert_eq!(reference.active, WallSet::of(&[0]));
    // Its joint angles are its inverse kinematics: FK of them gives the contact pose back.
    let fk = k.forward(&reference.q_rad, &tcp).expect("FK");
    assert!((fk.tcp.position_m - reference.tcp.position_m).amax() < 1e-9 && fk.tcp.angle_to(&reference.tcp) < 1e-9);
    // The reference velocity is the measured velocity without its normal component and without rotation (the
    // orientation is held), exactly, at the contact pose.
    let sliding = k.forward_jacobian(&reference.tcp, &reference.q_rad).unwrap() * reference.qd_rad_per_s;
    assert!((sliding - twist([0.05, 0.02, 0.0], [0.0; 3])).amax() < 1e-12, "{sliding:?}");
    // The next cycle the tool has turned by 10 mrad: the reference keeps the entry orientation.
    let turned = pose(at([0.0, 0.0025, -0.01015]), [rpy[0] + 0.01, rpy[1], rpy[2]]);
    let next = r.step(&k, &measure(&k, &turned, &measured), &Vector6::zeros()).reference.expect("still in contact");
    assert!(next.tcp.orientation.angle_to(&tcp.orientation) < 1e-15, "orientation held");
    assert!((next.tcp.position_m.y - 0.0025).abs() < 1e-15, "the position follows the slide");
    // With a purely tangential measured velocity, q̇_ref is the measured q̇ up to the 0.15 mm offset of the
    // Jacobian's evaluation point.
    let tangential = measure(&k, &tcp, &twist([0.05, 0.02, 0.0], [0.0; 3]));
    let mut again = renderer(corner_environment());
    let reference = again.step(&k, &tangential, &Vector6::zeros()).reference.unwrap();
    let relative = (reference.qd_rad_per_s - tangential.qd_rad_per_s).amax() / tangential.qd_rad_per_s.amax();
    eprintln!("entry at 0.15 mm: |q̇_ref − q̇| / |q̇| = {relative:.2e} for a tangential velocity");
    assert!(relative < 1e-2, "relative velocity mismatch {relative:e}");
}

#[test]
fn in_contact_the_torque_projector_keeps_the_normal_force_and_the_moments_only() {
    // On the floor (normal +z) and then in the corner of floor and side wall (normals +z and −x), a joint torque
    // whose TCP wrench has every component maps to one whose force lies along the active normals, with the
    // moments unchanged; in free space there is no projector.
    let k = kin();
    let mut r = renderer(corner_environment());
    let free = step_at(&mut r, &k, &pose(at([0.0, 0.0, -0.005]), [0.0; 3]), &Vector6::zeros(), [0.0; 3]);
    assert_eq!(free.torque_projector, None);
    let cases: [([f64; 3], Vector3<f64>); 2] = [
        ([0.0, 0.002, -0.01015], Vector3::new(0.0, 0.0, 3.0)),
        ([0.01515, 0.002, -0.01015], Vector3::new(-1.0, 0.0, 3.0)),
    ];
    for (offset, kept_force) in cases {
        let tcp = pose(at(offset), [0.05, -0.03, 0.1]);
        let out = step_at(&mut r, &k, &tcp, &Vector6::zeros(), [0.0; 3]);
        assert_eq!(out.mode, ContactMode::Contact, "{offset:?}");
        let p = out.torque_projector.expect("a projector in contact");
        let m = measure(&k, &tcp, &Vector6::zeros());
        let wrench = Vector6::new(-1.0, 2.0, 3.0, 0.1, -0.2, 0.3);
        let tau = jacobian_transpose(&m) * wrench;
        let projected = jacobian_transpose(&m).lu().solve(&(p * tau)).expect("J regular");
        let expected = Vector6::new(kept_force.x, kept_force.y, kept_force.z, 0.1, -0.2, 0.3);
        assert!((projected - expected).amax() < 1e-9, "{offset:?}: {projected:?}");
        // A projector: applying it twice changes nothing.
        assert!((p * p - p).amax() < 1e-9 * p.amax());
    }
}

#[test]
fn entry_torque_step_is_the_penetration_term() {
    // Renderer and control law together: the tool slides along the floor at 50 mm/s and enters at 0.15 mm.
    // At the entry cycle the torque beyond the feed-forward is −L (x̃ − x̃_ref) with a zero integral; its
    // velocity part (q̇ − q̇_ref, from evaluating the Jacobian 0.15 mm away) is negligible next to the position
    // part (the penetration), so the step is what the penetration demands.
    let k = kin();
    let tcp = pose(at([0.0, 0.002, -0.01015]), [0.02, 0.0, 0.0]);
    let m = measure(&k, &tcp, &twist([0.05, 0.0, 0.0], [0.0; 3]));
    let mut r = renderer(corner_environment());
    let out = r.step(&k, &m, &Vector6::zeros());
    assert_eq!(out.entered, WallSet::of(&[0]));
    let reference = out.reference.unwrap();
    let ff = Vector6::new(0.0, 0.12, 0.0, 0.12, 0.0, 0.2);
    let measured = JointState { q_rad: m.q_rad, qd_rad_per_s: m.qd_rad_per_s };
    let mut law = crate::common::control_law_with_limit(100.0);
    let step = law.update(
        &measured,
        Some(&JointReference { q_rad: reference.q_rad, qd_rad_per_s: reference.qd_rad_per_s }),
        &ff,
        1.0,
    );
    assert!(step.saturation.iter().all(|s| *s == tau_law::Saturation::Within));
    // The same entry with the velocity error removed: the position part alone.
    let mut law = crate::common::control_law_with_limit(100.0);
    let position_only =
        law.update(&measured, Some(&JointReference { q_rad: reference.q_rad, qd_rad_per_s: m.qd_rad_per_s }), &ff, 1.0);
    let position_nm = position_only.interaction_nm.amax();
    let velocity_nm = (step.interaction_nm - position_only.interaction_nm).amax();
    eprintln!(
        "entry at 0.15 mm sliding at 50 mm/s: penetration term {position_nm:.3} N·m, velocity term {velocity_nm:.2e} N·m"
    );
    assert!(position_nm > 0.01, "the penetration must demand a torque");
    assert!(velocity_nm < 1e-2 * position_nm, "velocity term {velocity_nm:e} vs penetration term {position_nm:e}");
    // Pushing out of the floor: the force estimated from the entry torque points along +n.
    let force = r.step(&k, &m, &step.interaction_nm).force_n;
    assert!(force.z > 0.0, "the entry torque pushes the tool out of the floor: {force:?}");
}

#[test]
fn release_needs_a_sustained_pull_into_the_wall() {
    let k = kin();
    let on_surface = pose(at([0.0, 0.0, -0.01]), [0.0; 3]);
    let enter = |r: &mut Renderer| {
        let out = step_at(r, &k, &pose(at([0.0, 0.0, -0.0102]), [0.0; 3]), &Vector6::zeros(), [0.0; 3]);
        assert_eq!(out.contact, WallSet::of(&[0]));
    };
    let config = ContactConfig::default();
    // Pushing into the wall (force along +n), a pull weaker than the threshold, a flickering pull: held.
    for (name, force) in [("push", [0.0, 0.0, 10.0]), ("weak pull", [3.0, -2.0, -0.4]), ("sideways", [5.0, 5.0, 0.0])] {
        let mut r = renderer(corner_environment());
        enter(&mut r);
        for cycle in 0..200 {
            let out = step_at(&mut r, &k, &on_surface, &Vector6::zeros(), force);
            assert_eq!(out.contact, WallSet::of(&[0]), "{name}, cycle {cycle}");
            assert!((out.force_n - Vector3::from(force)).amax() < 1e-9, "force estimate {:?}", out.force_n);
        }
    }
    let mut r = renderer(corner_environment());
    enter(&mut r);
    for cycle in 0..200_usize {
        let pull = if (cycle / 4).is_multiple_of(2) { -1.0 } else { 1.0 };
        assert_eq!(step_at(&mut r, &k, &on_surface, &Vector6::zeros(), [0.0, 0.0, pull]).mode, ContactMode::Contact);
    }
    // A pull of 1 N along −n: released at the release_cycles-th cycle.
    for cycle in 1..=config.release_cycles {
        let out = step_at(&mut r, &k, &on_surface, &Vector6::zeros(), [0.0, 0.0, -1.0]);
        if cycle < config.release_cycles {
            assert_eq!(out.mode, ContactMode::Contact, "cycle {cycle}");
            assert_eq!(r.states()[0], ContactState::Contact { pulled_cycles: cycle });
        } else {
            assert_eq!((out.mode, out.reference, out.released), (ContactMode::Free, None, WallSet::of(&[0])));
            assert_eq!(out.integral_projector, None, "nothing left to hold");
        }
    }
    // Yanked off the surface by more than the escape distance: released at once, whatever the force.
    let mut r = renderer(corner_environment());
    enter(&mut r);
    let off = pose(at([0.0, 0.0, -0.01 + 1.01 * config.escape_distance_m]), [0.0; 3]);
    assert_eq!(step_at(&mut r, &k, &off, &Vector6::zeros(), [0.0; 3]).released, WallSet::of(&[0]));
}

#[test]
fn corner_of_two_walls_holds_the_edge_and_releases_one_wall() {
    let k = kin();
    let mut r = renderer(corner_environment());
    // 0.2 mm into both the floor and the side wall, moving in all directions.
    let tcp = pose(at([0.0152, 0.001, -0.0102]), [0.0; 3]);
    let out = step_at(&mut r, &k, &tcp, &twist([0.01, 0.03, -0.02], [0.0; 3]), [0.0; 3]);
    assert_eq!(out.entered, WallSet::of(&[0, 1]));
    let reference = out.reference.unwrap();
    assert!((reference.tcp.position_m - at([0.015, 0.001, -0.01])).amax() < 1e-15, "{:?}", reference.tcp.position_m);
    let sliding = k.forward_jacobian(&reference.tcp, &reference.q_rad).unwrap() * reference.qd_rad_per_s;
    assert!((sliding - twist([0.0, 0.03, 0.0], [0.0; 3])).amax() < 1e-12, "only the motion along the edge is kept");

    // On the edge, pushing down on the floor while pulling into the side wall (along −n_side = +x).
    let edge = pose(at([0.015, 0.001, -0.01]), [0.0; 3]);
    let n = ContactConfig::default().release_cycles;
    for cycle in 1..=n {
        let out = step_at(&mut r, &k, &edge, &Vector6::zeros(), [1.0, 0.0, 5.0]);
        if cycle < n {
            assert_eq!(out.contact, WallSet::of(&[0, 1]));
            assert_eq!(out.integral_projector, None);
            continue;
        }
        assert_eq!((out.contact, out.released), (WallSet::of(&[0]), WallSet::of(&[1])));
        // The integral projector keeps the torque of a force along the floor's normal, drops a force along the
        // released wall's normal and any moment.
        let m = measure(&k, &edge, &Vector6::zeros());
        let map = out.integral_projector.expect("a wall left while another stays");
        let jt = jacobian_transpose(&m);
        let kept = jt * Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        for (name, wrench, expected) in [
            ("floor force", Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0), kept),
            ("side force", Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0), Vector6::zeros()),
            ("tangential force", Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0), Vector6::zeros()),
            ("moment", Vector6::new(0.0, 0.0, 0.0, 0.3, -0.2, 0.1), Vector6::zeros()),
        ] {
            let got = map * (jt * wrench);
            assert!((got - expected).amax() < 1e-9 * (1.0 + kept.amax()), "{name}: {got:?}");
        }
        // The reference is now on the floor only.
        assert_eq!(out.reference.unwrap().active.intersection(WallSet::of(&[0])), WallSet::of(&[0]));
    }
}

#[test]
fn a_second_wall_acts_before_it_enters_contact_so_entry_is_stepless() {
    let k = kin();
    let mut r = renderer(corner_environment());
    let slide = twist([0.02, 0.0, 0.0], [0.0; 3]);
    step_at(&mut r, &k, &pose(at([0.0, 0.0, -0.0102]), [0.0; 3]), &slide, [0.0; 3]);
    // Sliding on the floor into the side wall: 0.02 mm in (below the entry threshold), then 0.15 mm in.
    let mut previous = None;
    for (depth, entered) in [(0.2e-4, WallSet::EMPTY), (1.5e-4, WallSet::of(&[1]))] {
        let tcp = pose(at([0.015 + depth, 0.004, -0.0101]), [0.0; 3]);
        let out = step_at(&mut r, &k, &tcp, &slide, [0.0, 0.0, 2.0]);
        assert_eq!(out.entered, entered, "depth {depth}");
        let reference = out.reference.unwrap();
        assert_eq!(reference.active, WallSet::of(&[0, 1]), "the side wall constrains the reference at {depth}");
        assert!((reference.tcp.position_m - at([0.015, 0.004, -0.01])).amax() < 1e-15);
        if let Some(p) = previous {
            assert_eq!(reference.tcp.position_m, p, "the reference moved when the side wall entered contact");
        }
        previous = Some(reference.tcp.position_m);
    }
}

#[test]
fn free_space_and_bad_measurements() {
    let k = kin();
    let mut r = renderer(corner_environment());
    let centre = pose(at([0.0; 3]), [0.0; 3]);
    let out = step_at(&mut r, &k, &centre, &twist([0.1, 0.0, 0.0], [0.0; 3]), [3.0, 0.0, -4.0]);
    assert_eq!((out.mode, out.reference, out.force_n), (ContactMode::Free, None, Vector3::zeros()));

    let deep = pose(at([0.0, 0.0, -0.0103]), [0.0; 3]);
    let held = step_at(&mut r, &k, &deep, &twist([0.05, 0.0, 0.0], [0.0; 3]), [0.0; 3]).reference.unwrap();
    let mut m = measure(&k, &deep, &Vector6::zeros());
    m.qd_rad_per_s[2] = f64::NAN;
    let out = r.step(&k, &m, &Vector6::zeros());
    assert_eq!(out.error, Some(RenderError::NonFiniteMeasurement));
    assert!(out.error.is_some_and(|e| e.to_string().contains("not finite")));
    assert_eq!(out.contact, WallSet::of(&[0]), "contact states kept");
    let reference = out.reference.expect("the last reference is held");
    assert_eq!((reference.q_rad, reference.qd_rad_per_s), (held.q_rad, Vector6::zeros()));
    // A reset forgets everything.
    r.reset();
    assert_eq!(r.contact(), WallSet::EMPTY);
}

#[test]
fn pulling_beyond_the_boundary_keeps_the_reference_in_the_cube() {
    // In contact with the floor, the user drags the tool beyond the x+ face of the cube: the face enters too
    // and the reference stays on the cube's face.
    let k = kin();
    let mut r = renderer(corner_environment_without_side());
    step_at(&mut r, &k, &pose(at([0.0, 0.0, -0.0102]), [0.0; 3]), &Vector6::zeros(), [0.0; 3]);
    for x in [0.024, 0.0252, 0.027, 0.03] {
        let out = step_at(&mut r, &k, &pose(at([x, 0.0, -0.0101]), [0.0; 3]), &Vector6::zeros(), [0.0, 0.0, 1.0]);
        let p = out.reference.unwrap().tcp.position_m;
        assert!(workspace().contains(&p, 1e-12), "x = {x}: reference {p:?} outside the cube");
        assert!((p.x - at([x.min(0.025), 0.0, 0.0]).x).abs() < 1e-15);
    }
    assert_eq!(r.contact(), WallSet::of(&[0, 2]), "the floor and the x+ face (boundary faces follow the one wall)");
}

fn corner_environment_without_side() -> Environment {
    Environment::new(&[crate::support::floor()], &workspace()).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// From anywhere within 10 mm around the cube (and tilted), a contact reference is inside the cube and
    /// outside every wall; outside the cube by more than the entry threshold there is always a contact.
    #[test]
    fn boundary_keeps_the_reference_inside_the_cube(
        offset in prop::array::uniform3(-0.035..=0.035_f64),
        rpy in prop::array::uniform3(-0.15..=0.15_f64),
    ) {
        let k = kin();
        let mut r = renderer(corner_environment());
        let x = at(offset);
        let out = step_at(&mut r, &k, &pose(x, rpy), &twist([0.01, -0.02, 0.03], [0.0; 3]), [0.0; 3]);
        let beyond = offset.iter().map(|o| o.abs() - 0.025).fold(f64::MIN, f64::max);
        if beyond > ContactConfig::default().enter_threshold_m {
            prop_assert_eq!(out.mode, ContactMode::Contact);
        }
        prop_assert!(out.error.is_none(), "{:?}", out.error);
        if let Some(reference) = out.reference {
            let p = reference.tcp.position_m;
            prop_assert!(workspace().contains(&p, 1e-12), "reference {:?} outside the cube", p - workspace().center_m);
            for (i, w) in r.environment().planes().iter().enumerate() {
                prop_assert!(w.signed_distance_m(&p) >= -1e-12, "inside plane {}", i);
            }
        }
    }
}

/// A floor with friction (μ_s 0.4, μ_k 0.3) and the side wall, frictionless, as in `corner_environment`.
fn friction_environment() -> Environment {
    let floor = crate::support::floor().with_friction(Some(tau_haptics::Friction::new(0.4, 0.3).expect("valid")));
    Environment::new(&[floor, crate::support::side()], &workspace()).expect("valid environment")
}

#[test]
fn on_a_wall_with_friction_the_tool_sticks_breaks_away_slides_and_sticks_again() {
    use tau_haptics::FrictionState;
    let k = kin();
    let mut r = renderer(friction_environment());
    // Entering at rest, pushed down with 10 N: it sticks where it entered; the reference is that point, the
    // reference velocity zero, and the torque is not projected (the wall holds it sideways too).
    let entry = pose(at([0.0, 0.002, -0.01005]), [0.0; 3]);
    let out = step_at(&mut r, &k, &entry, &Vector6::zeros(), [0.0, 0.0, 10.0]);
    let FrictionState::Stick { at_m } = out.friction else { panic!("sticks: {:?}", out.friction) };
    assert!((at_m - at([0.0, 0.002, -0.01])).amax() < 1e-15);
    assert_eq!(out.torque_projector, None);
    assert_eq!(out.friction_torque_nm, None);
    // The tool drifts 0.5 mm along +y under the hand while the device holds it back with 3 N (< 0.4 × 10 N): still
    // stuck at the entry point, the reference does not follow.
    let drifted = pose(at([0.0, 0.0025, -0.01]), [0.0; 3]);
    let out = step_at(&mut r, &k, &drifted, &twist([0.0, 0.002, 0.0], [0.0; 3]), [0.0, -3.0, 10.0]);
    assert!(matches!(out.friction, FrictionState::Stick { .. }), "{:?}", out.friction);
    let reference = out.reference.expect("in contact");
    assert!((reference.tcp.position_m - at_m).amax() < 1e-15, "held at the anchor");
    assert_eq!(reference.qd_rad_per_s, Vector6::zeros());
    // Holding it takes 4.5 N sideways (> 4 N): it breaks away; at the break-away it has no speed yet, so the
    // friction points the way it held it (against the hand): μ_k × 10 N = 3 N along −y, as a joint torque Jᵀ f.
    let out = step_at(&mut r, &k, &drifted, &twist([0.0, 0.002, 0.0], [0.0; 3]), [0.0, -4.5, 10.0]);
    let FrictionState::Slip { force_n } = out.friction else { panic!("slips: {:?}", out.friction) };
    assert!((force_n - Vector3::new(0.0, -3.0, 0.0)).amax() < 1e-12, "{force_n:?}");
    let m = measure(&k, &drifted, &twist([0.0, 0.002, 0.0], [0.0; 3]));
    let torque = out.friction_torque_nm.expect("a friction torque in slip");
    assert!((torque - torque_for_force(&m, force_n)).amax() < 1e-12);
    assert!(out.torque_projector.is_some(), "sliding, the law pushes along the normal only");
    // Slow (2 mm/s) but not yet moving since the break-away: it keeps sliding. Then it gathers speed (30 mm/s,
    // friction against the velocity, now along −y again by the velocity), and the reference follows it.
    assert!(matches!(
        step_at(&mut r, &k, &drifted, &twist([0.0, 0.002, 0.0], [0.0; 3]), [0.0, -1.0, 10.0]).friction,
        FrictionState::Slip { .. }
    ));
    let moving = pose(at([0.0, 0.004, -0.01]), [0.0; 3]);
    let out = step_at(&mut r, &k, &moving, &twist([0.0, 0.03, 0.0], [0.0; 3]), [0.0, -3.0, 8.0]);
    let FrictionState::Slip { force_n } = out.friction else { panic!("slides: {:?}", out.friction) };
    assert!((force_n - Vector3::new(0.0, -0.3 * 8.0, 0.0)).amax() < 1e-12, "μ_k × the normal force: {force_n:?}");
    assert!((out.reference.expect("contact").tcp.position_m - at([0.0, 0.004, -0.01])).amax() < 1e-15);
    // Slowed below the stick speed after moving: sticks again where it is.
    let stopped = pose(at([0.0, 0.006, -0.01]), [0.0; 3]);
    let out = step_at(&mut r, &k, &stopped, &twist([0.0, 0.001, 0.0], [0.0; 3]), [0.0, -1.0, 8.0]);
    let FrictionState::Stick { at_m } = out.friction else { panic!("sticks again: {:?}", out.friction) };
    assert!((at_m - at([0.0, 0.006, -0.01])).amax() < 1e-15);
    // Released: the memory goes with the contact; a fresh touch while sliding fast starts in slip.
    r.reset();
    let out = step_at(
        &mut r,
        &k,
        &pose(at([0.0, 0.0, -0.01005]), [0.0; 3]),
        &twist([0.0, 0.05, 0.0], [0.0; 3]),
        [0.0, 0.0, 5.0],
    );
    assert!(matches!(out.friction, FrictionState::Slip { .. }), "{:?}", out.friction);
    // In the corner with the frictionless side wall, two walls hold the tool: no friction model (frictionless).
    let mut r = renderer(friction_environment());
    let corner = pose(at([0.01505, 0.0, -0.01005]), [0.0; 3]);
    let out = step_at(&mut r, &k, &corner, &Vector6::zeros(), [0.0; 3]);
    assert_eq!(out.contact, WallSet::of(&[0, 1]));
    assert_eq!(out.friction, FrictionState::None);
}

#[test]
fn friction_coefficients_are_checked() {
    use tau_haptics::{Friction, FrictionError};
    assert!(Friction::new(0.4, 0.3).is_ok() && Friction::new(0.0, 0.0).is_ok());
    assert!(matches!(Friction::new(0.3, 0.4), Err(FrictionError::KineticAboveStatic { .. })));
    for (s, k) in [(-0.1, 0.0), (2.5, 0.1), (f64::NAN, 0.1), (0.5, f64::INFINITY)] {
        assert!(matches!(Friction::new(s, k), Err(FrictionError::Range { .. })), "{s} {k}");
    }
    assert!(Friction::new(0.3, 0.4).unwrap_err().to_string().contains("must not exceed the static one"));
}
